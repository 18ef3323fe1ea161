"""Tracking at a lower resolution than the video's (``sequence.max_size``).

A phone records 1080p or 4K; the likelihood's features cost in proportion to the pixels,
while its apertures sample a fixed number of points per limb. :func:`tracking_view` gives a
view of a sequence whose longer side is at most ``max_size`` pixels: frames and background
resized with OpenCV's area interpolation, the camera scaled to match
(:meth:`eetorch.camera.Camera.scaled`, OpenCV's pixel-centre convention). Everything in the
world frame (initial pose, ground truth, the tracker's estimates) is unchanged, so results
and metrics are the same files as at full resolution; 2-D errors are computed with the
original camera.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import cv2
import numpy as np

from eetorch.data.sequence import FrameSource, Sequence

__all__ = ["ResizedFrames", "resize_keypoints", "tracking_view"]


def _size(image_size: tuple[int, int], factor: float) -> tuple[int, int]:
    return round(image_size[0] * factor), round(image_size[1] * factor)


class ResizedFrames(FrameSource):
    """Frames of ``source`` resized by ``factor`` (``(H', W', 3)`` uint8 RGB, lazily).

    Args:
        source: the full-resolution frames.
        factor: the resize factor (< 1 shrinks).
    """

    def __init__(self, source: FrameSource, factor: float):
        super().__init__(len(source), _size(source.image_size, factor))
        self.source, self.factor = source, float(factor)

    def _resize(self, img: np.ndarray) -> np.ndarray:
        return cv2.resize(img, self.image_size, interpolation=cv2.INTER_AREA)

    def __getitem__(self, i: int) -> np.ndarray:
        return self._resize(self.source[i])

    def __iter__(self):
        for img in self.source:
            yield self._resize(img)

    def close(self) -> None:
        self.source.close()


def tracking_view(seq: Sequence, max_size: int | None) -> tuple[Sequence, float]:
    """The sequence as the tracker sees it: longer side at most ``max_size`` pixels.

    Args:
        seq: the loaded sequence.
        max_size: the largest width or height to track at; ``None`` or a size the frames do
            not exceed: ``seq`` itself.

    Returns:
        ``(view, factor)``: the view (resized frames and background, scaled camera, the same
        joints) and the resize factor (1.0 when unchanged).
    """
    if not max_size or max(seq.image_size) <= int(max_size):
        return seq, 1.0
    factor = int(max_size) / float(max(seq.image_size))
    frames = ResizedFrames(seq.frames, factor)
    bg = seq.background
    if bg is not None:
        bg = cv2.resize(bg, frames.image_size, interpolation=cv2.INTER_AREA)
    view = replace(
        seq,
        image_size=frames.image_size,
        camera=seq.camera.scaled(factor),
        frames=frames,
        background=bg,
    )
    return view, factor


def resize_keypoints(kp: Any, factor: float) -> Any:
    """Detections ``kp`` (:class:`eetorch.detect.mediapipe.Keypoints`, pixels of the full frames) in
    the pixels of frames resized by ``factor``: ``u' = (u + 0.5) factor - 0.5``; MediaPipe's
    relative depth (``landmarks_px[..., 2]``, in the units of x) scales by ``factor``."""
    if factor == 1.0:
        return kp
    px = kp.landmarks_px.copy()
    px[..., :2] = (px[..., :2] + 0.5) * factor - 0.5
    px[..., 2] = px[..., 2] * factor
    return replace(
        kp,
        uv=(kp.uv + 0.5) * factor - 0.5,
        landmarks_px=px,
        image_size=_size(tuple(kp.image_size), factor),
    )
