"""BVH import: retarget motion capture onto eetorch's body model.

The clip's ten standard joints (:func:`eetorch.data.bvh.bvh_standard_joints`, world metres,
``z`` up) are resampled to the target frame rate; the subject's model is built from frame
0 (:func:`eetorch.body.subject.fit_subject`: bone lengths, then IK on all ten joints), and every
later frame is solved by Levenberg-Marquardt IK on all ten joints, warm-started from the
previous frame's solution extrapolated with its velocity. Frames depend on each other
through the warm start, so they are solved one after the other (a handful of LM
iterations each).

The mocap skeleton is not the body model (e.g. CMU's neck and collar joints move the
shoulders against the thorax, and its spine stretches), so a residual remains; it is
returned per frame and joint.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.body.subject import fit_subject
from eetorch.data.bvh import bvh_standard_joints, parse_bvh, resample
from eetorch.ik import IKConfig, solve


@dataclass(frozen=True)
class Retargeted:
    """A retargeted clip.

    Unpacks as ``body, theta, joints = retarget_bvh(...)``.

    Attributes:
        body: the subject's model (float64, CPU).
        theta: joint angles ``(T, D)``.
        joints: the clip's standard joints ``(T, 10, 3)`` (the IK targets), world metres.
        fitted: the model's standard joints ``(T, 10, 3)`` at ``theta``.
        residual_mm: ``(T, 10)`` distance between ``fitted`` and ``joints``, millimetres.
        fps: frame rate of ``theta`` and ``joints``.
        source: the BVH file.
    """

    body: BodyModel
    theta: Tensor
    joints: np.ndarray
    fitted: np.ndarray
    residual_mm: np.ndarray
    fps: float
    source: Path | None = None

    def __iter__(self):
        return iter((self.body, self.theta, self.joints))

    @property
    def mean_mm(self) -> float:
        """Mean residual over frames and joints, millimetres."""
        return float(self.residual_mm.mean())

    @property
    def max_mm(self) -> float:
        """Largest residual, millimetres."""
        return float(self.residual_mm.max())

    @property
    def per_frame_mm(self) -> np.ndarray:
        """Mean residual of every frame ``(T,)``, millimetres."""
        return self.residual_mm.mean(axis=1)


def retarget_joints(
    joints: np.ndarray,
    fps: float,
    ik: IKConfig | None = None,
    spine_segments: int = 5,
    extrapolate: bool = True,
) -> Retargeted:
    """Retarget a standard-joint trajectory onto a body model fitted to its first frame.

    Args:
        joints: ``(T, 10, 3)`` standard joints, world metres, all finite.
        fps: their frame rate.
        ik: per-frame IK settings (default LM, 12 iterations, 0.5 mm tolerance).
        spine_segments: spine segments of the model.
        extrapolate: warm-start frame ``t`` from ``2 theta_{t-1} - theta_{t-2}`` (else
            ``theta_{t-1}``).

    Returns:
        A :class:`Retargeted` (``source`` is ``None``).
    """
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[1:] != (10, 3) or j.shape[0] < 1:
        raise ValueError(f"joints must be (T, 10, 3) with T >= 1, got {j.shape}")
    if not np.all(np.isfinite(j)):
        raise ValueError("joints must be finite (a frame with a missing joint cannot be fitted)")
    body, theta0, _ = fit_subject(j[0], spine_segments=spine_segments, dtype=torch.float64)
    cfg = ik or IKConfig(method="lm", max_iter=12, tol=5e-4)
    idx = body.standard_index
    goals = torch.as_tensor(j, dtype=torch.float64)

    def pj(th):
        return body.points_and_jacobian(th, idx)

    def pf(th):
        return body.points(th)[:, idx]

    T = j.shape[0]
    theta = torch.empty(T, body.dof, dtype=torch.float64)
    theta[0] = theta0[0]
    for t in range(1, T):
        start = theta[t - 1 : t]
        if extrapolate and t >= 2:
            start = body.clamp(2.0 * theta[t - 1 : t] - theta[t - 2 : t - 1])
        res = solve(pj, pf, goals[t : t + 1], start, body.lower, body.upper, cfg)
        theta[t] = res.theta[0]
    with torch.no_grad():
        fitted = pf(theta).numpy()
    resid = 1000.0 * np.linalg.norm(fitted - j, axis=-1)
    return Retargeted(body, theta, j, fitted, resid, float(fps))


def retarget_bvh(
    path: str | os.PathLike,
    fps: float = 25.0,
    max_frames: int | None = None,
    scale: float | None = None,
    ik: IKConfig | None = None,
    spine_segments: int = 5,
) -> Retargeted:
    """Read a BVH clip and retarget it onto the subject's body model.

    Args:
        path: the ``.bvh`` file (a skeleton :func:`~eetorch.data.bvh.bvh_standard_joints`
            knows, e.g. the CMU conversions).
        fps: target frame rate (the clip is resampled linearly in time).
        max_frames: keep only the first ``max_frames`` frames at ``fps``.
        scale: metres per BVH unit (``None``: the unit of the file's naming convention,
            :func:`~eetorch.data.bvh.bvh_standard_joints`).
        ik: per-frame IK settings (see :func:`retarget_joints`).
        spine_segments: spine segments of the model.

    Returns:
        A :class:`Retargeted`; ``body, theta, joints = retarget_bvh(...)`` gives the model,
        joint angles ``(T, D)`` and the clip's standard joints ``(T, 10, 3)``.
    """
    bvh = parse_bvh(path)
    j = resample(bvh_standard_joints(bvh, scale), bvh.fps, fps)
    if max_frames is not None:
        if max_frames < 1:
            raise ValueError(f"max_frames must be >= 1, got {max_frames}")
        j = j[: int(max_frames)]
    r = retarget_joints(j, fps, ik=ik, spine_segments=spine_segments)
    return Retargeted(r.body, r.theta, r.joints, r.fitted, r.residual_mm, r.fps, Path(path))


__all__ = ["Retargeted", "retarget_bvh", "retarget_joints"]
