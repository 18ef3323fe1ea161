"""The live session's per-frame sinks: the overlay drawn on each frame, shown in a window and
recorded (``live.mp4``).

:class:`Screen` draws the feedback (:func:`eetorch.exercise.overlay.draw_feedback`) on each
tracked frame of :class:`eetorch.exercise.live.LiveSession`, shows it in a window and records it
(:class:`eetorch.data.encode.VideoWriter`); :func:`display_settings` reads ``display`` and
``record`` from the configuration.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from eetorch.exercise.overlay import draw_feedback

__all__ = ["Screen", "display_available", "display_settings"]


def display_available() -> bool:
    """Whether a window can be shown (a display, and an OpenCV with its GUI)."""
    import cv2

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        return False
    try:  # opencv-python-headless has no GUI
        cv2.namedWindow("eetorch")
        return True
    except cv2.error:
        return False


def display_settings(cfg: Mapping[str, Any]) -> tuple[bool, bool, bool]:
    """``(show a window, mirror, record live.mp4)`` from ``display`` (a group
    ``{window, mirror}``, or ``display=false`` / ``true`` / ``auto``) and ``record``."""
    d = cfg.get("display", "auto")
    d = dict(d) if isinstance(d, Mapping) else {"window": d}
    show = d.get("window", "auto")
    show = display_available() if str(show) == "auto" else bool(show)
    record = cfg.get("record", "auto")
    record = (not show) if str(record) == "auto" else bool(record)
    return show, bool(d.get("mirror", False)), record


class Screen:
    """The frame's sinks in the loop: the overlay (:func:`eetorch.exercise.overlay.draw_feedback`)
    drawn on it, shown in a window and/or recorded to ``path`` (``live.mp4``,
    :class:`eetorch.data.encode.VideoWriter`: fragmented MP4, it survives any stop up to its
    last second). :meth:`close` closes the recording (``WriteError`` where its last fragment
    cannot be written) and the window."""

    def __init__(self, session, window: bool, mirror: bool, record: bool, path, fps):
        """``session``: the :class:`eetorch.exercise.live.LiveSession` whose frames are shown
        (its camera, exercise and prescription); ``path``: the recording; ``fps`` its rate."""
        from eetorch.data.encode import VideoWriter  # before the first frame is tracked

        self._writer_type = VideoWriter
        self.session, self.window, self.mirror, self.record = session, window, mirror, record
        self.path, self.fps = Path(path), float(fps)
        self.writer = None
        self.encode_s: list[float] = []  # the recording's time per frame
        self.overlay_s: list[float] = []  # the overlay's drawing time per frame

    def show(self, out, elapsed: float) -> bool:
        """Draw, show and record one frame (a :class:`eetorch.exercise.live.LiveFrame`)
        ``elapsed`` seconds into the loop; ``True`` when the patient quits (q or Esc in the
        window)."""
        import cv2

        s = self.session
        rate = (out.t + 1) / elapsed if elapsed > 0 else None
        t0 = time.perf_counter()
        img = draw_feedback(
            out.image, out, s.camera, s.exercise, s.prescription, mirror=self.mirror, fps=rate
        )
        self.overlay_s.append(time.perf_counter() - t0)
        if self.window:
            cv2.imshow("eetorch", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            if cv2.waitKey(1) & 0xFF in (27, ord("q")):
                return True
        if self.record:
            t1 = time.perf_counter()
            if self.writer is None:
                h, w = img.shape[:2]
                self.writer = self._writer_type(self.path, self.fps, (w, h))
            self.writer.write(img)
            self.encode_s.append(time.perf_counter() - t1)
        return False

    def close(self) -> None:
        try:
            if self.writer is not None:
                self.writer.close()
        finally:
            if self.window:
                import cv2

                cv2.destroyAllWindows()
