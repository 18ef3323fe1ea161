"""Robust losses and the confidence-weighted 2-D reprojection energy of detected joints.

:data:`ROBUST_LOSSES` maps a name (``conf/keypoints`` ``robust``) to ``rho(s)`` of the squared
normalised residual; :func:`keypoint_energy` is the reprojection term the keypoint terms of
:mod:`eetorch.energy.keypoints` are built on, batched over particles.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor

from eetorch.joints import LR_SWAP, STANDARD_JOINTS

__all__ = ["ROBUST_DERIVATIVES", "ROBUST_LOSSES", "keypoint_energy"]


def _rho_l2(s: Tensor) -> Tensor:
    return s


def _rho_huber(s: Tensor) -> Tensor:
    # quadratic up to r = sigma, linear beyond; sqrt of a clamped value keeps the unused
    # branch's gradient finite at s = 0
    return torch.where(s <= 1.0, s, 2.0 * torch.sqrt(s.clamp(min=1.0)) - 1.0)


def _rho_cauchy(s: Tensor) -> Tensor:
    return torch.log1p(s)


def _rho_geman_mcclure(s: Tensor) -> Tensor:
    return s / (1.0 + s)


ROBUST_LOSSES: dict[str, Callable[[Tensor], Tensor]] = {
    "l2": _rho_l2,
    "huber": _rho_huber,
    "cauchy": _rho_cauchy,
    "geman_mcclure": _rho_geman_mcclure,
}
"""Robust losses ``rho(s)`` of the squared normalised residual ``s = |r|^2 / sigma^2``.

All satisfy ``rho(s) = s + O(s^2)`` near 0 (Gaussian there):
``l2: s``; ``huber: s (s <= 1), 2 sqrt(s) - 1 (s > 1)``; ``cauchy: log(1 + s)``;
``geman_mcclure: s / (1 + s)`` (bounded by 1: an outlier costs at most one inlier at
``r = sigma``)."""


ROBUST_DERIVATIVES: dict[str, Callable[[Tensor], Tensor]] = {
    "l2": lambda s: torch.ones_like(s),
    "huber": lambda s: torch.where(s <= 1.0, torch.ones_like(s), s.clamp(min=1.0).rsqrt()),
    "cauchy": lambda s: 1.0 / (1.0 + s),
    "geman_mcclure": lambda s: 1.0 / (1.0 + s).square(),
}
"""``rho'(s)`` of every loss of :data:`ROBUST_LOSSES` (the IRLS weights of Gauss-Newton)."""


def keypoint_energy(
    uv_model: Tensor,
    uv_det: Tensor | np.ndarray,
    confidence: Tensor | np.ndarray,
    sigma_px: float | Tensor = 5.0,
    *,
    robust: str = "geman_mcclure",
    normalize: bool = False,
    lr_symmetric: bool = False,
) -> Tensor:
    """Confidence-weighted robust reprojection energy of projected joints against detections.

    ``E = sum_j c_j rho(|uv_model_j - uv_det_j|^2 / sigma_j^2)``, with ``rho`` from
    :data:`ROBUST_LOSSES`. Near the detections ``rho(s) ~ s``, so with ``c_j = 1`` the energy
    is ``-2 log N(uv_det; uv_model, sigma^2 I) + const``: a likelihood adds ``-E / 2`` to the
    log-weights (scale it by a temperature as the other terms). With ``normalize=True``,
    ``E`` is divided by ``sum_j c_j`` (a confidence-weighted mean per joint, in ``[0, 1]``
    for ``geman_mcclure``), 0 where no joint counts. With ``lr_symmetric=True`` (ten
    standard joints only), ``E`` is the smaller of the energies against the detections and
    against them with every left and right joint exchanged: MediaPipe mistakes front for
    back now and then (on the synthetic arm raises, with the arms overhead), which swaps the
    sides. Joints whose detection is NaN or whose confidence is 0 or NaN contribute nothing
    (value and gradient). Differentiable in ``uv_model``; device and dtype follow
    ``uv_model``; no host-device synchronisation unless ``sigma_px`` is a CPU value.

    Args:
        uv_model: ``(*, J, 2)`` projected model joints in pixels, e.g. ``(P, J, 2)`` for P
            particles (:meth:`eetorch.camera.Camera.project` of each particle's joints).
        uv_det: ``(J, 2)`` detected joints in pixels (or broadcastable to ``uv_model``, e.g.
            ``(P, J, 2)``); NaN where unknown. A numpy array is accepted
            (``Keypoints.uv[t]``).
        confidence: ``(J,)`` (or broadcastable to ``(*, J)``) weights ``>= 0``
            (``Keypoints.confidence[t]``).
        sigma_px: detection noise in pixels, a float or ``(J,)`` per joint.
        robust: a name of :data:`ROBUST_LOSSES`.
        normalize: divide by the sum of the counted confidences.
        lr_symmetric: the minimum over the detections and their left-right mirror
            (:data:`~eetorch.joints.STANDARD_JOINTS` order, ``J = 10``).

    Returns:
        ``(*,)`` energy, e.g. ``(P,)``.

    Example:
        >>> uv = torch.zeros(25, 10, 2)
        >>> keypoint_energy(uv, torch.ones(10, 2), torch.ones(10), 2.0).shape
        torch.Size([25])
    """
    if robust not in ROBUST_LOSSES:
        raise ValueError(f"robust must be one of {sorted(ROBUST_LOSSES)}, got {robust!r}")
    if not torch.is_tensor(uv_model) or uv_model.ndim < 2 or uv_model.shape[-1] != 2:
        shape = tuple(uv_model.shape) if hasattr(uv_model, "shape") else type(uv_model)
        raise ValueError(f"uv_model must be a tensor of shape (*, J, 2), got {shape}")
    J = uv_model.shape[-2]
    kw = {"dtype": uv_model.dtype, "device": uv_model.device}
    det = torch.as_tensor(np.array(uv_det) if isinstance(uv_det, np.ndarray) else uv_det, **kw)
    conf = torch.as_tensor(
        np.array(confidence) if isinstance(confidence, np.ndarray) else confidence, **kw
    )
    if det.ndim < 2 or det.shape[-2:] != (J, 2):
        raise ValueError(f"uv_det must have shape (*, {J}, 2), got {tuple(det.shape)}")
    if conf.ndim < 1 or conf.shape[-1] != J:
        raise ValueError(f"confidence must have shape (*, {J}), got {tuple(conf.shape)}")
    sigma = torch.as_tensor(sigma_px, **kw)
    on_host = not torch.is_tensor(sigma_px) or sigma_px.device.type == "cpu"
    bad_shape = sigma.ndim > 1 or (sigma.ndim == 1 and sigma.shape[0] != J)
    if bad_shape or (on_host and bool((sigma <= 0).any())):
        raise ValueError(f"sigma_px must be a positive float or ({J},) tensor, got {sigma_px}")
    if lr_symmetric:
        if J != len(STANDARD_JOINTS):
            raise ValueError(
                f"lr_symmetric needs the {len(STANDARD_JOINTS)} standard joints, J={J}"
            )
        e = _energy(uv_model, det, conf, sigma, robust, normalize)
        sw = list(_LR_SWAP)
        return torch.minimum(
            e, _energy(uv_model, det[..., sw, :], conf[..., sw], sigma, robust, normalize)
        )
    return _energy(uv_model, det, conf, sigma, robust, normalize)


_LR_SWAP = LR_SWAP  # the standard joints' left/right permutation (eetorch.joints.LR_SWAP)


def _energy(uv_model, det, conf, sigma, robust, normalize) -> Tensor:
    kw = {"dtype": uv_model.dtype, "device": uv_model.device}
    valid = torch.isfinite(det).all(-1) & torch.isfinite(conf) & (conf > 0)  # (*, J)
    w = torch.where(valid, conf, torch.zeros((), **kw))
    diff = torch.where(valid[..., None], uv_model - torch.nan_to_num(det, nan=0.0), 0.0)
    s = diff.square().sum(-1) / sigma.square()
    e = (w * ROBUST_LOSSES[robust](s)).sum(-1)
    if normalize:
        total = w.sum(-1)
        e = torch.where(total > 0, e / total.clamp(min=torch.finfo(e.dtype).tiny), 0.0)
    return e
