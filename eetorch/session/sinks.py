"""A session's pose sinks: what a run and a live session both write of their poses.

``python -m eetorch.run`` (and a video, and ``python -m eetorch.exercise``) and the live
session (``python -m eetorch.live``) go through one loop (:mod:`eetorch.session.stream`) and
write their poses through :func:`write_poses`, so the files of a run directory mean the same
whoever wrote them (``../shared/sequence-format.md``, docs/record.md):

- ``poses.npz``: ``joints3d (T, 10, 3)``, ``joint_names``: the session's poses (the smoothed
  ones where the session smoother ran). A run writes it with its ``metrics.json``
  (:func:`eetorch.data.write_results`), a live session here.
- ``poses_online.npz``: the causal poses beside the smoothed ones (only where smoothed).
- ``angles.npz``: ``theta (T, D)``, ``dof_names``: the joint angles of ``poses.npz``.
- ``legs.npz``: the detector's legs (:mod:`eetorch.data.legs`), where there was a detector.

Each file is written under a temporary name and renamed (:func:`eetorch.sweep.atomic_path`):
a session stopped at any moment leaves whole files or none, never a torn one; a full disk is
a :class:`~eetorch.errors.WriteError` naming the file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from eetorch.data.legs import LEGS_FILE, write_legs
from eetorch.joints import STANDARD_JOINTS
from eetorch.sweep import atomic_path

__all__ = ["detector_legs", "write_poses"]


def detector_legs(detections, num_frames: int | None = None):
    """``(points (T, 6, 3), seen (T, 6), pixels (T, 6, 2))``: the legs of the detector's
    :class:`~eetorch.detect.mediapipe.Keypoints` (their first ``num_frames``), as
    :func:`eetorch.data.legs.write_legs` takes them."""
    from eetorch.detect.mediapipe import leg_pixels, leg_points

    n = len(detections) if num_frames is None else int(num_frames)
    pts, seen = leg_points(detections.landmarks_world[:n], detections.visibility[:n])
    return pts, seen, leg_pixels(detections.landmarks_px[:n])


def write_poses(
    outdir: str | Path,
    theta: np.ndarray,
    dof_names,
    *,
    joints: np.ndarray | None = None,
    online: np.ndarray | None = None,
    legs: tuple[np.ndarray, np.ndarray, np.ndarray | None] | None = None,
    camera=None,
) -> Path:
    """Write a session's pose files into ``outdir`` (see the module), each atomically.

    Args:
        outdir: the run directory (created if needed).
        theta: ``(T, D)`` the joint angles of the session's poses.
        dof_names: ``(D,)`` their names.
        joints: ``(T, 10, 3)`` the session's poses for ``poses.npz`` (written last), or ``None``
            (a run writes ``poses.npz`` with its metrics).
        online: ``(T, 10, 3)`` the causal poses where the session smoother ran, or ``None``.
        legs: ``(points, seen, pixels)`` (:func:`detector_legs`), or ``None`` (no detector).
        camera: the session's :class:`~eetorch.camera.Camera`, kept beside the legs (their
            2-D is then read on its rays, :func:`eetorch.data.legs.leg_angles`), or ``None``.

    Returns:
        ``outdir`` as a :class:`~pathlib.Path`.
    """
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    names = np.array(STANDARD_JOINTS)
    if online is not None:
        with atomic_path(out / "poses_online.npz") as tmp:
            np.savez(tmp, joints3d=online, joint_names=names)
    with atomic_path(out / "angles.npz") as tmp:
        np.savez(tmp, theta=theta, dof_names=np.array(list(dof_names)))
    if legs is not None:
        write_legs(out / LEGS_FILE, *legs, camera=None if legs[2] is None else camera)
    if joints is not None:
        with atomic_path(out / "poses.npz") as tmp:
            np.savez(tmp, joints3d=joints, joint_names=names)
    return out
