"""Whether the camera sees the exercise's bend: a warning where an arm bends towards it.

A single camera reads a bending limb best when the limb bends across its view. On the mocap
benchmark (docs/results.md, *What MediaPipe's 3-D errors are made of*) the tracked elbow
flexion's error grows with the angle between the arm's bending plane (upper arm and forearm)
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

import math
from collections import deque
from typing import Any

import numpy as np

from eetorch.exercise.catalogue import Exercise
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "ViewMonitor",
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


def _cross(a, b) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


class ViewMonitor:
    """:func:`view_check` frame by frame, for a live session: the median plane of each
    carrier over its last ``window`` frames above ``min_flexion``, and a short hint for the
    screen while it is beyond ``max_plane_deg`` (after at least ``min_frames`` such frames).
    The median is taken every ``every`` frames (the hint holds in between); one frame's plane
    is plain arithmetic (no array calls), so that the live loop hardly notices it.

    Args:
        exercise: the catalogue entry (no carrier of :func:`view_check`'s: never a hint).
        camera_R: ``(3, 3)`` the world-to-camera rotation.
        window: frames of the running median (3 s at 25 fps).
        min_frames: frames a carrier must have been above ``min_flexion`` before a hint.
        every: frames between two medians.
        min_flexion, max_plane_deg: as :func:`view_check`.
    """

    _SEGMENTS = {  # the plane's two segments as (from, to) joint pairs, per carrier angle
        "elbow_flexion": (("shoulder", "elbow"), ("elbow", "wrist")),
        "shoulder_flexion": (("thorax", "pelvis"), ("shoulder", "elbow")),
    }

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
        self.axis = tuple(float(x) for x in np.asarray(camera_R, dtype=np.float64)[2])
        self.carriers = [c for c in exercise.carriers() if c[2:] in _PLANES]
        self.min_frames, self.min_flexion = int(min_frames), float(min_flexion)
        self.every, self.max_plane_deg = max(1, int(every)), float(max_plane_deg)
        self._planes = {c: deque(maxlen=int(window)) for c in self.carriers}
        self._index = {}
        for c in self.carriers:
            (a0, a1), (b0, b1) = self._SEGMENTS[c[2:]]
            name = lambda j, side=c[0]: j if j in ("thorax", "pelvis") else f"{side}_{j}"  # noqa: E731
            self._index[c] = tuple(STANDARD_JOINTS.index(name(j)) for j in (a0, a1, b0, b1))
        self._n, self._hint = 0, None

    def _plane(self, X: np.ndarray, c: str) -> float:
        i0, i1, j0, j1 = self._index[c]
        p = X.tolist()
        a = [p[i1][k] - p[i0][k] for k in range(3)]
        b = [p[j1][k] - p[j0][k] for k in range(3)]
        n = _cross(a, b)
        nn = math.sqrt(n[0] ** 2 + n[1] ** 2 + n[2] ** 2)
        la = math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
        lb = math.sqrt(b[0] ** 2 + b[1] ** 2 + b[2] ** 2)
        if not nn > math.sin(math.radians(5.0)) * la * lb:
            return math.nan
        ax = _cross(n, self.axis)
        s = math.sqrt(ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
        return math.degrees(math.atan2(s, abs(sum(n[k] * self.axis[k] for k in range(3)))))

    def update(self, joints: np.ndarray, angles: dict[str, float]) -> str | None:
        """Add one frame (standard joints ``(10, 3)``, its clinical angles); the hint, or
        ``None``."""
        X = np.asarray(joints, dtype=np.float64)
        for c in self.carriers:
            if angles.get(c, math.nan) > self.min_flexion:
                a = self._plane(X, c)
                if a == a:  # not NaN
                    self._planes[c].append(a)
        self._n += 1
        if self._n % self.every == 0 or self._n == 1:
            self._hint = None
            for c in self.carriers:
                q = self._planes[c]
                if len(q) >= self.min_frames and float(np.median(q)) > self.max_plane_deg:
                    side = _SIDES[c[0]]
                    self._hint = f"Turn your {side} side to the camera: the bend is hard to see"
                    break
        return self._hint
