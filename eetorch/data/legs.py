"""The legs' points of a run: ``legs.npz`` in a run directory.

The ten standard joints end at the pelvis; a leg exercise (knee raises, marching) is read from
the detector's own shoulders, hips and knees (:func:`eetorch.angles.hip_flexion`). A tracking
run keeps them beside its poses so that its analysis, now or later, counts on the legs:

- ``points``: ``(T, 6, 3)`` float, in :data:`eetorch.angles.LEG_POINTS` order, in the
  detector's own 3-D frame (MediaPipe's world landmarks: metres, origin between the hips,
  camera-aligned axes); NaN where there was no person.
- ``seen``: ``(T, 6)`` bool, where each point was seen (visibility at the detector's
  threshold, :func:`eetorch.detect.mediapipe.leg_points`).
- ``pixels`` (optional): ``(T, 6, 2)`` the same points in the image; where it is there the
  angles are read from it (:func:`eetorch.angles.hip_flexion_image`: a detector's 2-D is
  more reliable than its depth), else from ``points``.
- ``point_names``: the names of ``points``' second axis.
- ``camera_K``, ``camera_R``, ``camera_t``, ``camera_dist`` (optional): the session's camera
  (:class:`eetorch.camera.Camera`'s arrays). Given them and the run's tracked joints,
  :func:`read_leg_angles` reads the angles in 3-D, the 2-D knee on its ray at the thigh's
  length from the hip (:func:`eetorch.angles.hip_flexion_rays`: the camera's tilt and
  perspective read right), the detector's depth only choosing between the ray's two points.
  The analyses do not ask for it: with the tracked trunk it reads worse than the image
  (docs/exercise.md, *The knee on its ray*).

Written atomically (a temporary file beside it, then renamed), as the run's other files.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import torch

from eetorch.angles import LEG_POINTS, hip_flexion, hip_flexion_image, hip_flexion_rays
from eetorch.camera import Camera, camera_arrays, detection_rays
from eetorch.data.sequence import _atomic_write_bytes
from eetorch.errors import writing

log = logging.getLogger(__name__)

LEGS_FILE = "legs.npz"
"""The file's name in a run directory."""


CAMERA_FIELDS = ("camera_K", "camera_R", "camera_t", "camera_dist")
"""The camera's arrays in the file (:func:`eetorch.camera.camera_arrays`' order)."""


def write_legs(
    path: str | Path,
    points: np.ndarray,
    seen: np.ndarray,
    pixels: np.ndarray | None = None,
    camera: Camera | None = None,
) -> Path:
    """Write ``points (T, 6, 3)``, ``seen (T, 6)``, ``pixels (T, 6, 2)`` and the session's
    ``camera`` (see the module) to ``path``."""
    path = Path(path)
    arrays = {
        "points": np.asarray(points, dtype=np.float32),
        "seen": np.asarray(seen, dtype=bool),
        "point_names": np.array(LEG_POINTS),
    }
    T = arrays["points"].shape[:1]
    if arrays["points"].shape[1:] != (len(LEG_POINTS), 3) or arrays["points"].ndim != 3:
        raise ValueError(f"points must be (T, {len(LEG_POINTS)}, 3), got {arrays['points'].shape}")
    if arrays["seen"].shape != (*T, len(LEG_POINTS)):
        raise ValueError(f"seen must be {(*T, len(LEG_POINTS))}, got {arrays['seen'].shape}")
    if pixels is not None:
        arrays["pixels"] = np.asarray(pixels, dtype=np.float32)
        if arrays["pixels"].shape != (*T, len(LEG_POINTS), 2):
            raise ValueError(
                f"pixels must be {(*T, len(LEG_POINTS), 2)}, got {arrays['pixels'].shape}"
            )
    if camera is not None:
        if pixels is None:
            raise ValueError("a camera is kept with the 2-D points (pixels) it saw them in")
        arrays.update(zip(CAMERA_FIELDS, camera_arrays(camera)))
    with writing(path):
        _atomic_write_bytes(path, lambda f: np.savez(f, **arrays))
    return path


def read_leg_angles(
    path: str | Path, joints: np.ndarray | None = None, captured: bool = False
) -> dict[str, np.ndarray] | None:
    """The legs' angles ``{name: (T,)}`` (:data:`eetorch.angles.LEG_ANGLES`, degrees) of a
    ``legs.npz``, or ``None`` where there is none; a file of other points is refused naming it.

    Read in 3-D from the 2-D points on their rays (:func:`eetorch.angles.hip_flexion_rays`)
    where the file has its camera and ``joints`` are given, else from its ``pixels``
    (:func:`eetorch.angles.hip_flexion_image`), else from its ``points``.

    Args:
        path: the file.
        joints: ``(T, 10, 3)`` the run's tracked standard joints (world frame) of the same
            frames, or ``None``.
        captured: the file holds a capture's own legs (a suite's truth, true 3-D, no 2-D):
            read from its points without the warning a detector's file without 2-D earns.
    """
    path = Path(path)
    if not path.is_file():
        return None
    with np.load(path, allow_pickle=False) as z:
        names = tuple(str(n) for n in z["point_names"]) if "point_names" in z.files else ()
        if names != LEG_POINTS or "points" not in z.files or "seen" not in z.files:
            raise ValueError(
                f"{path}: point_names must be {list(LEG_POINTS)} beside points and seen, "
                f"got {list(names)}"
            )
        cam = None
        if set(CAMERA_FIELDS) <= set(z.files):
            cam = Camera.from_arrays(*(z[k] for k in CAMERA_FIELDS), dtype=torch.float64)
        if "pixels" not in z.files and not captured:
            log.warning(
                "%s: no 2-D points (pixels; a run before 2026-12-25): the legs' angles are read "
                "from the detector's 3-D points, which read a raised knee lower", path
            )  # fmt: skip
        px = z["pixels"] if "pixels" in z.files else None
        if joints is not None and cam is not None and px is not None:
            n = np.shape(joints)[0]
            if n != px.shape[0]:
                raise ValueError(f"{path}: pixels has {px.shape[0]} frames, the run's joints {n}")
        return leg_angles(z["points"], z["seen"], px, cam, joints)


def leg_angles(
    points: np.ndarray,
    seen: np.ndarray,
    pixels: np.ndarray | None = None,
    camera: Camera | None = None,
    joints: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """The legs' angles ``{name: (T,)}`` of the detector's legs (see the module), read as well
    as what is given allows: in 3-D on the 2-D points' rays with the camera and the tracked
    ``joints (T, 10, 3)`` (world frame; :func:`eetorch.angles.hip_flexion_rays`), else from
    the 2-D alone (:func:`eetorch.angles.hip_flexion_image`), else from the 3-D points."""
    if pixels is None:
        return hip_flexion(points, seen)
    if camera is None or joints is None:
        return hip_flexion_image(pixels, seen)
    _, R, t, _ = camera_arrays(camera)
    J = np.asarray(joints, dtype=np.float64) @ R.T + t
    return hip_flexion_rays(detection_rays(camera, pixels), J, points, seen)


__all__ = ["CAMERA_FIELDS", "LEGS_FILE", "leg_angles", "read_leg_angles", "write_legs"]
