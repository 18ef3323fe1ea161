"""Evaluation metrics of a tracking run (numpy, pure functions).

All positions are in metres in the world frame; reported errors are in millimetres,
pixels and, for the clinical angles (:data:`EVALUATED_ANGLES`), degrees. Ground truth may
hold NaN for unknown joints: a joint counts in a frame only where its ground-truth position
is finite. Frame 0 is the known initial pose, so the summary errors average over frames
``1..T-1``; per-frame lists include frame 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from eetorch.angles import elbow_flexion, shoulder_elevation, trunk_inclination
from eetorch.camera import Camera, project_points
from eetorch.camera import camera_arrays as _camera_arrays
from eetorch.data.sequence import STANDARD_JOINTS, to_jsonable
from eetorch.joints import to_standard

__all__ = [
    "ARM_JOINTS",
    "EVALUATED_ANGLES",
    "angle_errors_per_frame",
    "angle_mae",
    "depth_plane_error",
    "error_metrics",
    "evaluated_angles",
    "jitter",
    "pelvis_aligned_per_frame",
    "mpjpe_2d_per_frame",
    "mpjpe_per_frame",
    "pa_mpjpe_per_frame",
    "procrustes_align",
    "per_joint_error",
    "project_points",
    "to_jsonable",
    "tracking_metrics",
]


def _check_pair(est: np.ndarray, gt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    est = np.asarray(est, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if est.ndim != 3 or est.shape[-1] != 3:
        raise ValueError(f"est must have shape (T, J, 3), got {est.shape}")
    if gt.shape != est.shape:
        raise ValueError(f"gt must have the shape of est {est.shape}, got {gt.shape}")
    return est, gt


def _masked_mean(values: np.ndarray, mask: np.ndarray, axis: int) -> np.ndarray:
    """Mean of ``values`` where ``mask`` along ``axis``; NaN where nothing is masked in."""
    cnt = mask.sum(axis=axis)
    tot = np.where(mask, values, 0.0).sum(axis=axis)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)


def _present(gt: np.ndarray) -> np.ndarray:
    """``(T, J)`` mask of joints whose ground truth is finite."""
    return np.all(np.isfinite(gt), axis=-1)


def mpjpe_per_frame(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Mean per-joint position error of every frame.

    Args:
        est: ``(T, J, 3)`` estimated joints.
        gt: ``(T, J, 3)`` ground truth, NaN where unknown.

    Returns:
        ``(T,)`` mean Euclidean distance over the joints present in ``gt`` (same unit as the
        inputs); NaN for frames without any ground-truth joint, and where the estimate of a
        present joint is NaN.
    """
    est, gt = _check_pair(est, gt)
    mask = _present(gt)
    d = np.linalg.norm(np.where(mask[..., None], est - gt, 0.0), axis=-1)
    d = np.where(mask & ~np.all(np.isfinite(est), axis=-1), np.nan, d)
    return _masked_mean(d, mask, axis=1)


def per_joint_error(est: np.ndarray, gt: np.ndarray, frames: slice = slice(1, None)) -> np.ndarray:
    """Mean error of every joint over the given frames (default ``1..``).

    Args:
        est: ``(T, J, 3)``; gt: ``(T, J, 3)`` with NaN where unknown.
        frames: the frames to average over.

    Returns:
        ``(J,)`` mean Euclidean distance where ``gt`` is known; NaN for joints never known.
    """
    est, gt = _check_pair(est, gt)
    e, g = est[frames], gt[frames]
    mask = _present(g)
    d = np.linalg.norm(np.where(mask[..., None], e - g, 0.0), axis=-1)
    return _masked_mean(d, mask, axis=0)


def mpjpe_2d_per_frame(
    est: np.ndarray, gt: np.ndarray, camera: Camera | Mapping[str, Any]
) -> np.ndarray:
    """Mean 2-D distance in pixels between projected estimated and true joints.

    Args:
        est: ``(T, J, 3)``; gt: ``(T, J, 3)`` with NaN where unknown; camera: the camera.

    Returns:
        ``(T,)`` mean pixel distance over the joints present in ``gt``; NaN for frames
        without ground truth, and for frames where an estimated joint lies behind the
        camera (its projection is undefined; such a frame is far off in 3-D anyway).
    """
    est, gt = _check_pair(est, gt)
    mask = _present(gt)
    ue = project_points(camera, est)
    ug = project_points(camera, np.where(mask[..., None], gt, 0.0))
    d = np.linalg.norm(ue - ug, axis=-1)
    out = _masked_mean(d, mask, axis=1)
    behind = (_depth(camera, est) <= 0) & mask
    return np.where(behind.any(axis=1), np.nan, out)


def _depth(camera: Camera | Mapping[str, Any], X: np.ndarray) -> np.ndarray:
    """Depth along the optical axis of world points ``(..., 3)`` -> ``(...)``."""
    if isinstance(camera, Camera):
        R, t = camera.R.detach().cpu().double().numpy(), camera.t.detach().cpu().double().numpy()
    else:
        R, t = np.asarray(camera["R"], float), np.asarray(camera["t"], float)
    return np.nan_to_num(X, nan=0.0) @ R[2] + t[2]


ARM_JOINTS: tuple[str, ...] = tuple(j for j in STANDARD_JOINTS if j.startswith(("l_", "r_")))
"""The joints of the pelvis-aligned arm error."""


def pelvis_aligned_per_frame(
    est: np.ndarray,
    gt: np.ndarray,
    joints: Sequence[str] = ARM_JOINTS,
    joint_names: Sequence[str] = STANDARD_JOINTS,
) -> np.ndarray:
    """Mean error of ``joints`` after moving each frame's estimate so its pelvis is the truth's.

    Args:
        est, gt: ``(T, J, 3)``, ``joint_names`` order (``gt`` NaN where unknown).

    Returns:
        ``(T,)`` metres; NaN where the pelvis or every selected joint is unknown.
    """
    est, gt = _check_pair(est, gt)
    p = list(joint_names).index("pelvis")
    sel = [list(joint_names).index(n) for n in joints]
    shifted = est[:, sel] - est[:, p : p + 1] + gt[:, p : p + 1]
    return mpjpe_per_frame(shifted, gt[:, sel])


def depth_plane_error(
    camera: Camera | Mapping[str, Any], est: np.ndarray, gt: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-joint error split along the camera's optical axis and across it.

    Args:
        camera: the sequence camera (its rotation ``R`` defines the axes).
        est, gt: ``(T, J, 3)`` world metres.

    Returns:
        ``(depth, plane)``, each ``(T, J)`` metres: ``|d_z|`` and ``|(d_x, d_y)|`` of the error
        vector ``d = R (est - gt)`` in camera axes (NaN where ``gt`` is unknown).
    """
    est, gt = _check_pair(est, gt)
    R = _camera_arrays(camera)[1]
    d = (est - gt) @ R.T
    return np.abs(d[..., 2]), np.linalg.norm(d[..., :2], axis=-1)


EVALUATED_ANGLES: tuple[str, ...] = (
    "l_elbow_flexion",
    "r_elbow_flexion",
    "l_shoulder_elevation",
    "r_shoulder_elevation",
    "trunk_inclination",
)
"""The clinical angles whose errors every evaluation reports (:func:`angle_errors_per_frame`)."""


def evaluated_angles(
    joints: np.ndarray, joint_names: Sequence[str] = STANDARD_JOINTS
) -> dict[str, np.ndarray]:
    """The clinical angles of :data:`EVALUATED_ANGLES` of every frame, in degrees.

    One definition per angle, those of :mod:`eetorch.angles`: elbow flexion
    (:func:`~eetorch.angles.elbow_flexion`, the angle between the upper arm, elbow
    minus shoulder, and the forearm, wrist minus elbow; 0 straight), shoulder elevation (the
    ISB thoraco-humeral elevation :func:`~eetorch.angles.shoulder_elevation`, the
    angle between the upper arm and the trunk's downward axis, pelvis minus thorax) and
    trunk inclination (:func:`~eetorch.angles.trunk_inclination`, the angle between
    thorax minus pelvis and the world's ``+z``).

    Args:
        joints: ``(T, J, 3)`` joints in metres, world frame, ``+z`` up, ``joint_names`` order.
        joint_names: ``(J,)`` names; standard joints that are absent count as unknown.

    Returns:
        ``{name: (T,)}`` in :data:`EVALUATED_ANGLES` order; NaN where a joint the angle needs
        is unknown (NaN) or a segment has zero length.
    """
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim != 3 or j.shape[-1] != 3 or j.shape[1] != len(joint_names):
        raise ValueError(f"joints must have shape (T, {len(joint_names)}, 3), got {j.shape}")
    j = to_standard(j, joint_names)
    return {
        "l_elbow_flexion": elbow_flexion(j, "l"),
        "r_elbow_flexion": elbow_flexion(j, "r"),
        "l_shoulder_elevation": shoulder_elevation(j, "l"),
        "r_shoulder_elevation": shoulder_elevation(j, "r"),
        "trunk_inclination": trunk_inclination(j),
    }


def angle_errors_per_frame(
    est: np.ndarray, gt: np.ndarray, joint_names: Sequence[str] = STANDARD_JOINTS
) -> dict[str, np.ndarray]:
    """Absolute error in degrees of each clinical angle of :data:`EVALUATED_ANGLES`, per frame.

    Args:
        est: ``(T, J, 3)`` estimated joints; gt: ``(T, J, 3)`` ground truth, NaN where
            unknown; both in ``joint_names`` order (see :func:`evaluated_angles`).

    Returns:
        ``{name: (T,)}`` ``|angle(est) - angle(gt)|``; NaN in frames where the angle of the
        estimate or of the truth is not finite.

    Example:
        >>> e = angle_errors_per_frame(est, gt)
        >>> e["l_elbow_flexion"].shape
        (T,)
    """
    est, gt = _check_pair(est, gt)
    a, b = evaluated_angles(est, joint_names), evaluated_angles(gt, joint_names)
    return {k: np.abs(a[k] - b[k]) for k in EVALUATED_ANGLES}


def angle_mae(errors: Mapping[str, np.ndarray], frames: slice = slice(1, None)) -> dict[str, Any]:
    """The clinical-angle keys of ``metrics.json`` from :func:`angle_errors_per_frame`.

    Args:
        errors: ``{name: (T,)}`` absolute errors in degrees of :data:`EVALUATED_ANGLES`.
        frames: the frames to average over (default ``1..``).

    Returns:
        ``angle_mae_per_angle_deg`` (``{name: mean over the frames where the error is
        finite}``), ``elbow_flexion_mae_deg`` (the mean of the left and right elbows') and
        ``angle_mae_deg`` (the mean of the per-angle errors); a mean leaves out the angles
        that are never finite and is ``None`` when none is left.
    """
    per = {k: _nanmean_or_none(np.asarray(errors[k], dtype=np.float64)[frames]) for k in errors}

    def mean(keys) -> float | None:
        return _nanmean_or_none(np.array([per[k] for k in keys if per.get(k) is not None]))

    return {
        "angle_mae_deg": mean(EVALUATED_ANGLES),
        "elbow_flexion_mae_deg": mean(("l_elbow_flexion", "r_elbow_flexion")),
        "angle_mae_per_angle_deg": per,
    }


def jitter(est: np.ndarray) -> float:
    """Mean joint acceleration: mean norm of the second difference of the joints over time.

    Args:
        est: ``(T, J, 3)`` estimated joints.

    Returns:
        Mean over frames ``1..T-2`` and joints of ``|X[t+1] - 2 X[t] + X[t-1]|`` (input unit
        per frame squared), skipping non-finite terms; NaN when none is left (e.g. ``T < 3``).
    """
    est = np.asarray(est, dtype=np.float64)
    if est.ndim != 3 or est.shape[-1] != 3:
        raise ValueError(f"est must have shape (T, J, 3), got {est.shape}")
    if est.shape[0] < 3:
        return math.nan
    acc = np.linalg.norm(est[2:] - 2.0 * est[1:-1] + est[:-2], axis=-1)
    acc = acc[np.isfinite(acc)]  # NaN estimates are skipped
    return float(acc.mean()) if acc.size else math.nan


def _nanmean_or_none(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else None


def tracking_metrics(
    est: np.ndarray,
    gt: np.ndarray | None,
    camera: Camera | Mapping[str, Any] | None,
    *,
    sequence: str,
    space: str,
    particles: int,
    seed: int,
    seconds_per_frame: float,
    lost_threshold_mm: float = 150.0,
    joint_names: Sequence[str] = STANDARD_JOINTS,
) -> dict[str, Any]:
    """The ``metrics.json`` dictionary of one tracking run.

    Args:
        est: ``(T, J, 3)`` estimated joints in metres (frame 0 is the initial pose).
        gt: ``(T, J, 3)`` ground truth in metres with NaN where unknown, or ``None``.
        camera: the sequence's camera (for ``mpjpe_2d_px``), or ``None``.
        sequence, space, particles, seed: run identification.
        seconds_per_frame: wall-clock tracking time per frame.
        lost_threshold_mm: a frame is lost when its mean 3-D error exceeds this.
        joint_names: ``(J,)`` names for ``per_joint_mpjpe_mm``.

    Returns:
        JSON-serialisable dict with the format's keys (``sequence, space, particles, seed,
        num_frames, seconds_per_frame, mpjpe_mm, per_frame_mpjpe_mm, mpjpe_2d_px,
        lost_frames``) followed by the other keys of :func:`error_metrics` (jitter, per-joint,
        PA-MPJPE, pelvis-aligned and depth/image-plane errors, and the clinical-angle errors
        ``angle_mae_deg``, ``elbow_flexion_mae_deg``, ``angle_mae_per_angle_deg`` in
        degrees). Error keys are ``None`` without ground truth.
    """
    est = np.asarray(est, dtype=np.float64)
    if est.ndim != 3 or est.shape[-1] != 3:
        raise ValueError(f"est must have shape (T, J, 3), got {est.shape}")
    out: dict[str, Any] = {
        "sequence": str(sequence),
        "space": str(space),
        "particles": int(particles),
        "seed": int(seed),
        "num_frames": int(est.shape[0]),
        "seconds_per_frame": float(seconds_per_frame),
    }
    out.update(
        error_metrics(est, gt, camera, lost_threshold_mm=lost_threshold_mm, joint_names=joint_names)
    )
    return out


def error_metrics(
    est: np.ndarray,
    gt: np.ndarray | None,
    camera: Camera | Mapping[str, Any] | None,
    *,
    lost_threshold_mm: float = 150.0,
    joint_names: Sequence[str] = STANDARD_JOINTS,
) -> dict[str, Any]:
    """Every key of ``metrics.json`` computed from the poses: the errors and the jitter.

    :func:`tracking_metrics` adds the run's identification; ``experiments/rescore.py``
    recomputes these keys of finished runs.

    Args:
        est: ``(T, J, 3)`` estimated joints in metres (frame 0 is the initial pose).
        gt: ``(T, J, 3)`` ground truth in metres with NaN where unknown, or ``None``.
        camera: the sequence's camera (for the 2-D error and the depth split), or ``None``.
        lost_threshold_mm: a frame is lost when its mean 3-D error exceeds this.
        joint_names: ``(J,)`` names, for ``per_joint_mpjpe_mm`` and the angles.

    Returns:
        JSON-serialisable dict: ``mpjpe_mm``, ``per_frame_mpjpe_mm``, ``mpjpe_2d_px``,
        ``lost_frames``, ``jitter_mm_per_frame2`` (mean joint acceleration of the estimate),
        ``per_joint_mpjpe_mm`` (``{name: mm}``), the clinical-angle errors of
        :func:`angle_mae` (``angle_mae_deg``, ``elbow_flexion_mae_deg``,
        ``angle_mae_per_angle_deg``: degrees, :data:`EVALUATED_ANGLES`), and, with ground
        truth, ``pa_mpjpe_mm``, ``arm_pelvis_aligned_mm`` (when the pelvis and
        :data:`ARM_JOINTS` are named) and, with a camera too, ``depth_error_mm`` and
        ``plane_error_mm``. Summaries average over frames ``1..``; error keys are ``None``
        without ground truth (``mpjpe_2d_px`` also without a camera); NaN becomes ``None``.
    """
    est = np.asarray(est, dtype=np.float64)
    if est.ndim != 3 or est.shape[-1] != 3:
        raise ValueError(f"est must have shape (T, J, 3), got {est.shape}")
    if len(joint_names) != est.shape[1]:
        raise ValueError(f"joint_names has {len(joint_names)} names, est has J={est.shape[1]}")
    out: dict[str, Any] = {
        "mpjpe_mm": None,
        "per_frame_mpjpe_mm": None,
        "mpjpe_2d_px": None,
        "lost_frames": None,
        "jitter_mm_per_frame2": 1000.0 * jitter(est),
        "per_joint_mpjpe_mm": None,
        "angle_mae_deg": None,
        "elbow_flexion_mae_deg": None,
        "angle_mae_per_angle_deg": None,
    }
    if gt is not None:
        est, gt = _check_pair(est, gt)
        per_frame = 1000.0 * mpjpe_per_frame(est, gt)
        later = per_frame[1:]
        out["per_frame_mpjpe_mm"] = per_frame
        out["mpjpe_mm"] = _nanmean_or_none(later)
        out["lost_frames"] = int(np.sum(np.isfinite(later) & (later > lost_threshold_mm)))
        pj = 1000.0 * per_joint_error(est, gt)
        out["per_joint_mpjpe_mm"] = {str(n): pj[j] for j, n in enumerate(joint_names)}
        out.update(angle_mae(angle_errors_per_frame(est, gt, joint_names)))
        out["pa_mpjpe_mm"] = _nanmean_or_none(1000.0 * pa_mpjpe_per_frame(est, gt)[1:])
        if "pelvis" in joint_names and all(n in joint_names for n in ARM_JOINTS):
            arms = 1000.0 * pelvis_aligned_per_frame(est, gt, ARM_JOINTS, joint_names)
            out["arm_pelvis_aligned_mm"] = _nanmean_or_none(arms[1:])
        if camera is not None:
            out["mpjpe_2d_px"] = _nanmean_or_none(mpjpe_2d_per_frame(est, gt, camera)[1:])
            depth, plane = depth_plane_error(camera, est, gt)
            out["depth_error_mm"] = _nanmean_or_none(1000.0 * depth[1:].ravel())
            out["plane_error_mm"] = _nanmean_or_none(1000.0 * plane[1:].ravel())
    return to_jsonable(out)


def procrustes_align(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Similarity (scale, rotation, translation) that best maps ``est`` onto ``gt``, applied.

    Least squares over the joints where both are finite (Umeyama 1991): minimises
    ``sum_j |s R est_j + t - gt_j|^2`` with ``R`` a proper rotation (no reflection).

    Args:
        est: ``(J, 3)`` estimated joints; gt: ``(J, 3)`` with NaN where unknown.

    Returns:
        ``(J, 3)`` aligned ``est`` (NaN where ``est`` is NaN); all NaN when fewer than three
        joints are known in both.
    """
    est = np.asarray(est, dtype=np.float64)
    gt = np.asarray(gt, dtype=np.float64)
    if est.ndim != 2 or est.shape[-1] != 3 or gt.shape != est.shape:
        raise ValueError(f"est and gt must both have shape (J, 3), got {est.shape}, {gt.shape}")
    m = np.all(np.isfinite(est), -1) & np.all(np.isfinite(gt), -1)
    if m.sum() < 3:
        return np.full_like(est, np.nan)
    a, b = est[m], gt[m]
    mu_a, mu_b = a.mean(0), b.mean(0)
    A, B = a - mu_a, b - mu_b
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))  # cross-covariance gt x est
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U) * np.linalg.det(Vt)) or 1.0
    R = U @ D @ Vt
    var_a = (A**2).sum() / len(a)
    s = float(np.trace(np.diag(S) @ D) / var_a) if var_a > 0 else 1.0
    return s * (est - mu_a) @ R.T + mu_b


def pa_mpjpe_per_frame(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Procrustes-aligned mean per-joint position error (PA-MPJPE) of every frame.

    Each frame's estimate is first aligned to its ground truth by the least-squares
    similarity transform of :func:`procrustes_align` (scale, rotation, translation, over the
    joints known in both), then :func:`mpjpe_per_frame` is taken. It measures the pose's
    shape alone: global position, orientation and size errors are removed.

    Args:
        est: ``(T, J, 3)``; gt: ``(T, J, 3)`` with NaN where unknown.

    Returns:
        ``(T,)`` mean Euclidean distance after alignment (input unit); NaN for frames with
        fewer than three joints known in both, or with a NaN estimate of a present joint.
    """
    est, gt = _check_pair(est, gt)
    aligned = np.stack([procrustes_align(e, g) for e, g in zip(est, gt)]) if len(est) else est
    return mpjpe_per_frame(aligned, gt)
