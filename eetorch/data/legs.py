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

Written atomically (a temporary file beside it, then renamed), as the run's other files.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from eetorch.angles import LEG_POINTS, hip_flexion, hip_flexion_image
from eetorch.data.sequence import _atomic_write_bytes
from eetorch.errors import writing

log = logging.getLogger(__name__)

LEGS_FILE = "legs.npz"
"""The file's name in a run directory."""


def write_legs(
    path: str | Path, points: np.ndarray, seen: np.ndarray, pixels: np.ndarray | None = None
) -> Path:
    """Write ``points (T, 6, 3)``, ``seen (T, 6)`` and ``pixels (T, 6, 2)`` (see the module)
    to ``path``."""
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
    with writing(path):
        _atomic_write_bytes(path, lambda f: np.savez(f, **arrays))
    return path


def read_leg_angles(path: str | Path) -> dict[str, np.ndarray] | None:
    """The legs' angles ``{name: (T,)}`` (:data:`eetorch.angles.LEG_ANGLES`, degrees) of a
    ``legs.npz`` (from its ``pixels`` where it has them, else its ``points``), or ``None``
    where there is none; a file of other points is refused naming it."""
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
        if "pixels" in z.files:
            return hip_flexion_image(z["pixels"], z["seen"])
        log.warning(
            "%s: no 2-D points (pixels; a run before 2026-12-25): the legs' angles are read from "
            "the detector's 3-D points, which read a raised knee lower", path
        )  # fmt: skip
        return hip_flexion(z["points"], z["seen"])


__all__ = ["LEGS_FILE", "read_leg_angles", "write_legs"]
