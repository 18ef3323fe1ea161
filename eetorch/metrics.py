"""Evaluation metrics of a tracking run (numpy, pure functions).

All positions are in metres in the world frame; reported errors are in millimetres and
pixels. Ground truth may hold NaN for unknown joints: a joint counts in a frame only where
its ground-truth position is finite. Frame 0 is the known initial pose, so the summary
errors average over frames ``1..T-1``; per-frame lists include frame 0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from eetorch.camera import Camera
from eetorch.data.sequence import STANDARD_JOINTS

__all__ = [
    "ARM_JOINTS",
    "depth_plane_error",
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


def _camera_arrays(camera: Camera | Mapping[str, Any]) -> tuple[np.ndarray, ...]:
    def arr(x):
        if hasattr(x, "detach"):
            x = x.detach().cpu().numpy()
        return np.asarray(x, dtype=np.float64)

    if isinstance(camera, Mapping):
        dist = camera.get("dist")
        return (
            arr(camera["K"]).reshape(3, 3),
            arr(camera["R"]).reshape(3, 3),
            arr(camera["t"]).reshape(3),
            np.zeros(5) if dist is None else arr(dist).reshape(5),
        )
    return arr(camera.K), arr(camera.R), arr(camera.t), arr(camera.dist)


def project_points(camera: Camera | Mapping[str, Any], X: np.ndarray) -> np.ndarray:
    """Project world points to pixels, as :meth:`eetorch.camera.Camera.project` does.

    ``x_c = R X + t``, normalised coordinates ``x_c[:2] / max(x_c[2], 1e-6)``, OpenCV
    distortion ``(k1, k2, p1, p2, k3)``, then ``K``.

    Args:
        camera: a :class:`~eetorch.camera.Camera` or a dict with ``K, R, t`` (and ``dist``).
        X: ``(..., 3)`` world points.

    Returns:
        ``(..., 2)`` pixel coordinates.
    """
    K, R, t, dist = _camera_arrays(camera)
    X = np.asarray(X, dtype=np.float64)
    if X.shape[-1] != 3:
        raise ValueError(f"X must have shape (..., 3), got {X.shape}")
    xc = X @ R.T + t
    xn = xc[..., :2] / np.maximum(xc[..., 2:3], 1e-6)
    if np.any(dist != 0):
        k1, k2, p1, p2, k3 = dist
        x, y = xn[..., 0], xn[..., 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        xn = np.stack(
            [
                x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
            ],
            axis=-1,
        )
    return xn @ K[:2, :2].T + K[:2, 2]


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


ARM_JOINTS: tuple[str, ...] = (
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)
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


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays to plain python, non-finite floats to ``None``."""
    if isinstance(x, Mapping):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x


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
        lost_frames``) plus ``jitter_mm_per_frame2`` (mean joint acceleration of the
        estimate) and ``per_joint_mpjpe_mm`` (``{name: mm}``). Summaries average over frames
        ``1..``; error keys are ``None`` without ground truth (``mpjpe_2d_px`` also without a
        camera); NaN becomes ``None``.
    """
    est = np.asarray(est, dtype=np.float64)
    if est.ndim != 3 or est.shape[-1] != 3:
        raise ValueError(f"est must have shape (T, J, 3), got {est.shape}")
    if len(joint_names) != est.shape[1]:
        raise ValueError(f"joint_names has {len(joint_names)} names, est has J={est.shape[1]}")
    T = est.shape[0]
    out: dict[str, Any] = {
        "sequence": str(sequence),
        "space": str(space),
        "particles": int(particles),
        "seed": int(seed),
        "num_frames": int(T),
        "seconds_per_frame": float(seconds_per_frame),
        "mpjpe_mm": None,
        "per_frame_mpjpe_mm": None,
        "mpjpe_2d_px": None,
        "lost_frames": None,
        "jitter_mm_per_frame2": 1000.0 * jitter(est),
        "per_joint_mpjpe_mm": None,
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
