"""Fitting the body model to a subject from the known initial pose.

Bone lengths come from the ten standard joints of the first frame; the initial joint
angles are then found by IK on all ten joints, started from a rigid (Kabsch) alignment
of the zero pose's torso to the subject's.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.body.skeleton import STANDARD_JOINTS, BoneLengths, Limb
from eetorch.ik import IKConfig, IKResult, solve


def bone_lengths_from_joints(
    joints: np.ndarray, hand_ratio: float = 0.7, head_top_ratio: float = 1.2
) -> BoneLengths:
    """The subject's segment lengths from standard joints ``(10, 3)`` (canonical order).

    The hand (wrist -> hand tip) and crown (head centre -> top) are not standard joints:
    they are ``hand_ratio`` times the forearm and ``head_top_ratio`` times neck -> head.
    """
    j = np.asarray(joints, dtype=np.float64)
    if j.shape != (len(STANDARD_JOINTS), 3) or not np.isfinite(j).all():
        raise ValueError(f"joints must be finite (10, 3) in STANDARD_JOINTS order, got {j.shape}")
    p = dict(zip(STANDARD_JOINTS, j))

    def d(a: str, b: str) -> float:
        return float(np.linalg.norm(p[a] - p[b]))

    head = d("neck", "head")
    return BoneLengths(
        spine=d("pelvis", "thorax"),
        neck=d("thorax", "neck"),
        head=head,
        l_clavicle=d("thorax", "l_shoulder"),
        r_clavicle=d("thorax", "r_shoulder"),
        l_upper_arm=d("l_shoulder", "l_elbow"),
        r_upper_arm=d("r_shoulder", "r_elbow"),
        l_forearm=d("l_elbow", "l_wrist"),
        r_forearm=d("r_elbow", "r_wrist"),
        l_hand=hand_ratio * d("l_elbow", "l_wrist"),
        r_hand=hand_ratio * d("r_elbow", "r_wrist"),
        head_top=head_top_ratio * head,
    )


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R (3, 3)`` and translation ``t (3,)`` minimising ``||R src + t - dst||``."""
    cs, cd = src.mean(0), dst.mean(0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    s = np.sign(np.linalg.det(Vt.T @ U.T))
    R = Vt.T @ np.diag([1.0, 1.0, s]) @ U.T
    return R, cd - R @ cs


def euler_zyx(R: np.ndarray) -> tuple[float, float, float]:
    """Yaw, pitch, roll with ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (the root's joint order)."""
    pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    yaw = math.atan2(R[1, 0], R[0, 0])
    roll = math.atan2(R[2, 1], R[2, 2])
    return yaw, pitch, roll


def rigid_initial_guess(body: BodyModel, joints: np.ndarray) -> Tensor:
    """Zero pose moved rigidly so that its torso best matches ``joints (10, 3)`` -> ``(1, D)``."""
    torso = ["pelvis", "thorax", "l_shoulder", "r_shoulder", "neck"]
    ti = [STANDARD_JOINTS.index(n) for n in torso]
    zero = body.zero_pose(1)
    src = body.points(zero)[0, body.point_index(torso)].detach().cpu().double().numpy()
    R, t = kabsch(src, np.asarray(joints, dtype=np.float64)[ti])
    yaw, pitch, roll = euler_zyx(R)
    theta = zero.clone()
    root = body.dof_index(["root_tx", "root_ty", "root_tz", "root_yaw", "root_pitch", "root_roll"])
    # the pelvis sits at the root's origin, so the translation is R @ 0 + t
    theta[0, root] = torch.tensor(
        [*t.tolist(), yaw, pitch, roll], dtype=theta.dtype, device=theta.device
    )
    return body.clamp(theta)


def fit_subject(
    joints: np.ndarray,
    spine_segments: int = 5,
    limbs: tuple[Limb, ...] | None = None,
    hand_ratio: float = 0.7,
    head_top_ratio: float = 1.2,
    ik: IKConfig | None = None,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str = "cpu",
    fk_backend: str = "fused",
) -> tuple[BodyModel, Tensor, IKResult]:
    """Build the subject's model and find its initial joint angles.

    Args:
        joints: the initial pose, standard joints ``(10, 3)`` in world coordinates.
        spine_segments, limbs, hand_ratio, head_top_ratio: model settings.
        ik: IK settings for the fit (default: LM, 100 iterations, 0.1 mm tolerance).
        dtype, device, fk_backend: of the returned model (the fit itself runs in float64).

    Returns:
        ``(body, theta (1, D), ik_result)``; ``ik_result.error`` is the largest
        distance (m) between model and given joints.
    """
    bones = bone_lengths_from_joints(joints, hand_ratio, head_top_ratio)
    kw = {} if limbs is None else {"limbs": limbs}
    fit_body = BodyModel(bones, spine_segments, dtype=torch.float64, **kw)
    theta0 = rigid_initial_guess(fit_body, joints)
    goals = torch.as_tensor(np.asarray(joints), dtype=torch.float64)[None]
    idx = fit_body.standard_index
    cfg = ik or IKConfig(method="lm", max_iter=100, tol=1e-4)
    res = solve(
        lambda th: fit_body.points_and_jacobian(th, idx),
        lambda th: fit_body.points(th)[:, idx],
        goals,
        theta0,
        fit_body.lower,
        fit_body.upper,
        cfg,
    )
    body = BodyModel(bones, spine_segments, fit_body.limbs, dtype, device, fk_backend)
    res = replace(res, theta=res.theta.to(device=device, dtype=dtype))
    return body, res.theta, res
