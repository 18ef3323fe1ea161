"""Whether the camera sees the exercise's bend: a warning where an elbow bends towards it.

A single camera reads a bending limb best when the limb bends across its view. On the mocap
benchmark (docs/results.md, *What MediaPipe's 3-D errors are made of*) the tracked elbow
flexion's error grows with the angle between the arm's bending plane (upper arm and forearm)
and the image plane: about 10 deg where the plane faces the camera, 18-19 deg where the
forearm bends towards or away from it. :func:`view_check` measures that angle on the session's
own poses, over the frames where the elbow is bent, for every elbow-flexion carrier, and says
where the median is beyond ``max_plane_deg``: the report and the log then advise another
camera position (docs/exercise.md, *Where to put the camera*).

Shapes: ``T`` frames, standard joints ``(T, 10, 3)`` in the world frame.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from eetorch.exercise.catalogue import Exercise
from eetorch.joints import STANDARD_JOINTS

__all__ = ["bending_plane_angle", "view_check"]

_SIDES = {"l": "left", "r": "right"}


def bending_plane_angle(joints: np.ndarray, side: str, camera_R: np.ndarray) -> np.ndarray:
    """The angle ``(T,)`` in degrees between the arm's bending plane (the plane of the upper
    arm, elbow minus shoulder, and the forearm, wrist minus elbow) and the image plane: 0
    where the elbow bends across the view, 90 where the forearm bends towards or away from the
    camera. NaN where a joint is unknown or the arm is straight (no plane).

    Args:
        joints: ``(T, 10, 3)`` standard joints, world frame.
        side: ``"l"`` or ``"r"``.
        camera_R: ``(3, 3)`` the world-to-camera rotation (the optical axis is its last row).
    """
    X = np.asarray(joints, dtype=np.float64)
    s, e, w = (STANDARD_JOINTS.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
    n = np.cross(X[:, e] - X[:, s], X[:, w] - X[:, e])
    norm = np.linalg.norm(n, axis=-1)
    axis = np.asarray(camera_R, dtype=np.float64)[2]
    # the angle between the plane's normal and the optical axis, folded into 0..90 deg
    out = np.degrees(np.arctan2(np.linalg.norm(np.cross(n, axis), axis=-1), np.abs(n @ axis)))
    lengths = np.linalg.norm(X[:, e] - X[:, s], axis=-1) * np.linalg.norm(
        X[:, w] - X[:, e], axis=-1
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        straight = ~(norm > np.sin(np.radians(5.0)) * lengths)  # bent by less than 5 deg
    out[straight] = np.nan
    return out


def view_check(
    joints: np.ndarray,
    angles: dict[str, np.ndarray],
    exercise: Exercise,
    camera_R: np.ndarray | None,
    min_flexion: float = 15.0,
    max_plane_deg: float = 60.0,
) -> dict[str, Any] | None:
    """The bending plane of each elbow-flexion carrier of ``exercise`` against the view.

    Args:
        joints: ``(T, 10, 3)`` the session's standard joints.
        angles: its clinical angles (``{name: (T,)}``, degrees).
        exercise: the catalogue entry.
        camera_R: ``(3, 3)`` the world-to-camera rotation, or ``None`` (nothing to say).
        min_flexion: frames where the elbow is bent more than this count.
        max_plane_deg: a median bending plane farther than this from the image plane gets
            the advice.

    Returns:
        ``None`` when no carrier is an elbow flexion (or no camera), else ``{carrier:
        {"plane_deg": median or None, "frames": n, "advice": str or None}}``.
    """
    carriers = [c for c in exercise.carriers() if c.endswith("elbow_flexion")]
    if camera_R is None or not carriers:
        return None
    out: dict[str, Any] = {}
    for c in carriers:
        side = c[0]
        bent = np.asarray(angles[c], dtype=np.float64) > min_flexion
        plane = bending_plane_angle(joints, side, camera_R)[bent]
        plane = plane[np.isfinite(plane)]
        med = float(np.median(plane)) if plane.size else None
        advice = None
        if med is not None and med > max_plane_deg:
            advice = (
                f"The {_SIDES[side]} elbow bent towards the camera (its bending plane "
                f"{med:.0f} deg from the image plane, median of {plane.size} frames): from this "
                "view elbow flexion reads low; film it from that arm's side, or at 30-45 "
                "degrees for both arms."
            )
        out[c] = {"plane_deg": med, "frames": int(plane.size), "advice": advice}
    return out
