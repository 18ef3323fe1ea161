"""Whether the camera sees the exercise's bend: a warning where an arm bends towards it.

A single camera reads a bending limb best when the limb bends across its view. On the mocap
benchmark (docs/notebook/root-and-heading.md, *What MediaPipe's 3-D errors are made of*) the
tracked elbow flexion's error grows with the angle between the arm's bending plane (upper arm and forearm)
and the image plane: about 10 deg where the plane faces the camera, 18-19 deg where the
forearm bends towards or away from it; on the exercise renders a forward arm raise filmed from
the front reads backwards (docs/exercise.md, *Where to put the camera*). :func:`view_check`
measures that angle on the session's own poses, over the frames where the carrier angle is
above ``min_flexion``, for every elbow-flexion and shoulder-flexion carrier (for the shoulder,
the plane of the trunk's axis and the upper arm), and says where the median is beyond
``max_plane_deg``: the report and the log then advise another camera position.

Shapes: ``T`` frames, standard joints ``(T, 10, 3)`` in the world frame.
"""

from __future__ import annotations

from collections import deque
from typing import Any

import numpy as np

from eetorch.catalogue import Exercise
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "ViewMonitor",
    "check_session",
    "bending_plane_angle",
    "plane_angle",
    "raising_plane_angle",
    "view_check",
]

_SIDES = {"l": "left", "r": "right"}


def plane_angle(a: np.ndarray, b: np.ndarray, camera_R: np.ndarray) -> np.ndarray:
    """The angle ``(T,)`` in degrees between the plane of two segments ``a``, ``b`` ``(T, 3)``
    (world) and the image plane: 0 where they open across the view, 90 where the plane holds
    the optical axis (the last row of the world-to-camera rotation ``camera_R``). NaN where a
    segment is unknown or the two are within 5 deg of parallel (no plane)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    n = np.cross(a, b)
    norm = np.linalg.norm(n, axis=-1)
    axis = np.asarray(camera_R, dtype=np.float64)[2]
    # the angle between the plane's normal and the optical axis, folded into 0..90 deg
    out = np.degrees(np.arctan2(np.linalg.norm(np.cross(n, axis), axis=-1), np.abs(n @ axis)))
    lengths = np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)
    with np.errstate(invalid="ignore"):
        flat = ~(norm > np.sin(np.radians(5.0)) * lengths)
    out[flat] = np.nan
    return out


def bending_plane_angle(joints: np.ndarray, side: str, camera_R: np.ndarray) -> np.ndarray:
    """:func:`plane_angle` of the arm's bending plane (the upper arm, elbow minus shoulder, and
    the forearm, wrist minus elbow): 0 where the elbow bends across the view, 90 where the
    forearm bends towards or away from the camera; NaN where the arm is straight.

    Args:
        joints: ``(T, 10, 3)`` standard joints, world frame.
        side: ``"l"`` or ``"r"``.
        camera_R: ``(3, 3)`` the world-to-camera rotation.
    """
    X = np.asarray(joints, dtype=np.float64)
    s, e, w = (STANDARD_JOINTS.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
    return plane_angle(X[:, e] - X[:, s], X[:, w] - X[:, e], camera_R)


def raising_plane_angle(joints: np.ndarray, side: str, camera_R: np.ndarray) -> np.ndarray:
    """:func:`plane_angle` of the plane the upper arm is raised in (the trunk's downward axis,
    pelvis minus thorax, and the upper arm): 0 for a raise to the side seen from the front, 90
    for a raise forwards seen from the front; NaN with the arm along the trunk."""
    X = np.asarray(joints, dtype=np.float64)
    p, t = STANDARD_JOINTS.index("pelvis"), STANDARD_JOINTS.index("thorax")
    s, e = (STANDARD_JOINTS.index(f"{side}_{j}") for j in ("shoulder", "elbow"))
    return plane_angle(X[:, p] - X[:, t], X[:, e] - X[:, s], camera_R)


_PLANES = {
    "elbow_flexion": (bending_plane_angle, "elbow bent", "elbow flexion reads low"),
    "shoulder_flexion": (raising_plane_angle, "arm rose", "shoulder flexion may read backwards"),
}


def view_check(
    joints: np.ndarray,
    angles: dict[str, np.ndarray],
    exercise: Exercise,
    camera_R: np.ndarray | None,
    min_flexion: float = 15.0,
    max_plane_deg: float = 70.0,
) -> dict[str, Any] | None:
    """The plane of each elbow-flexion or shoulder-flexion carrier of ``exercise`` against the
    view (:func:`bending_plane_angle`, :func:`raising_plane_angle`).

    Args:
        joints: ``(T, 10, 3)`` the session's standard joints.
        angles: its clinical angles (``{name: (T,)}``, degrees).
        exercise: the catalogue entry.
        camera_R: ``(3, 3)`` the world-to-camera rotation, or ``None`` (nothing to say).
        min_flexion: frames where the carrier angle is above this count.
        max_plane_deg: a median plane farther than this from the image plane gets the advice.

    Returns:
        ``None`` when no carrier is one of those (or no camera), else ``{carrier:
        {"plane_deg": median or None, "frames": n, "advice": str or None}}``.
    """
    carriers = [c for c in exercise.carriers() if c[2:] in _PLANES]
    if camera_R is None or not carriers:
        return None
    out: dict[str, Any] = {}
    for c in carriers:
        side = c[0]
        measure, moved, what = _PLANES[c[2:]]
        bent = np.asarray(angles[c], dtype=np.float64) > min_flexion
        plane = measure(joints, side, camera_R)[bent]
        plane = plane[np.isfinite(plane)]
        med = float(np.median(plane)) if plane.size else None
        advice = None
        if med is not None and med > max_plane_deg:
            advice = (
                f"The {_SIDES[side]} {moved} towards the camera (its plane {med:.0f} deg from the "
                f"image plane, median of {plane.size} frames): from this view {what}; film it "
                "from that arm's side, or at 30-45 degrees for both arms."
            )
        out[c] = {"plane_deg": med, "frames": int(plane.size), "advice": advice}
    return out


def check_session(session, camera_R: np.ndarray | None, log=None) -> dict[str, Any] | None:
    """:func:`view_check` of an analysed session (:class:`eetorch.exercise.analysis.Session`)
    into its ``meta["view"]`` (the report and ``summary.json`` read it there), each advice also
    a warning on ``log``; returns it."""
    view = view_check(session.joints, session.angles, session.exercise, camera_R)
    session.meta["view"] = view
    for v in (view or {}).values():
        if v["advice"] and log is not None:
            log.warning("%s", v["advice"])
    return view


class ViewMonitor:
    """:func:`view_check` frame by frame, for a live session: the median plane of each
    carrier over its last ``window`` frames above ``min_flexion``, and a short hint for the
    screen while it is beyond ``max_plane_deg`` (after at least ``min_frames`` such frames).
    The frames are kept and measured together every ``every`` frames (one call of the array
    functions for all of them; the hint holds in between), so that the live loop hardly
    notices it.

    Args:
        exercise: the catalogue entry (no carrier of :func:`view_check`'s: never a hint).
        camera_R: ``(3, 3)`` the world-to-camera rotation.
        window: frames of the running median (3 s at 25 fps).
        min_frames: frames a carrier must have been above ``min_flexion`` before a hint.
        every: frames between two medians.
        min_flexion, max_plane_deg: as :func:`view_check`.
    """

    def __init__(
        self,
        exercise: Exercise,
        camera_R: np.ndarray,
        window: int = 75,
        min_frames: int = 25,
        every: int = 5,
        min_flexion: float = 15.0,
        max_plane_deg: float = 70.0,
    ) -> None:
        self.R = np.asarray(camera_R, dtype=np.float64)
        self.carriers = [c for c in exercise.carriers() if c[2:] in _PLANES]
        self.min_frames, self.min_flexion = int(min_frames), float(min_flexion)
        self.every, self.max_plane_deg = max(1, int(every)), float(max_plane_deg)
        self._planes = {c: deque(maxlen=int(window)) for c in self.carriers}
        self._new: dict[str, list[np.ndarray]] = {c: [] for c in self.carriers}
        self._n, self._hint = 0, None

    def update(self, joints: np.ndarray, angles: dict[str, float]) -> str | None:
        """Add one frame (standard joints ``(10, 3)``, its clinical angles); the hint, or
        ``None``."""
        for c in self.carriers:
            if angles.get(c, float("nan")) > self.min_flexion:
                self._new[c].append(np.asarray(joints, dtype=np.float64))
        self._n += 1
        if self._n % self.every and self._n != 1:
            return self._hint
        self._hint = None
        for c in self.carriers:
            if self._new[c]:
                plane = _PLANES[c[2:]][0](np.stack(self._new[c]), c[0], self.R)
                self._planes[c].extend(plane[np.isfinite(plane)].tolist())
                self._new[c].clear()
            q = self._planes[c]
            if (
                self._hint is None
                and len(q) >= self.min_frames
                and np.median(q) > self.max_plane_deg
            ):
                side = _SIDES[c[0]]
                self._hint = f"Turn your {side} side to the camera: the bend is hard to see"
        return self._hint
