"""The session smoother: all frames of a session fitted jointly, for the statistics.

A physiotherapist's statistics are computed after the session, so every frame can use the
frames after it too. The smoother minimises, over the poses ``theta_1..T`` at once,

    E = sum_t E_data(theta_t; frame t)  +  sum_t |(theta_{t-1} - 2 theta_t + theta_{t+1}) / sigma_a|^2

where ``E_data`` is the online fit's least-squares terms of each frame (2-D keypoints, bone
directions, root, depth; robust, with the hypotheses' left/right choice of the online result)
and the second sum an acceleration prior per degree of freedom (``sigma_a (D,)``; with the
optional velocity prior ``sigma_v`` a damped motion rather than free constant velocity), within the
joint limits. Frame 0 (the known first pose) is held. Started from the online result, it runs
iteratively reweighted Gauss-Newton with Levenberg-Marquardt damping on the whole trajectory:
the data terms give one ``D x D`` block per frame, the prior couples each frame with the two
before and after it, so the normal equations are banded (bandwidth ``3 D``) and are solved by a
banded Cholesky factorisation (LAPACK ``pbsv`` through :func:`scipy.linalg.solveh_banded`) in
``O(T D^3)``. Long sessions are solved in overlapping windows of ``window`` frames (each held at
its start by the frames already solved), so memory stays ``O(window D^2)``.

On a linear-Gaussian problem (linear residuals, an L2 loss) one step is the exact MAP of the
trajectory, which is the Rauch-Tung-Striebel smoother's mean (tested).

Shapes: ``T`` frames, ``D`` degrees of freedom.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.linalg import solveh_banded
from threadpoolctl import threadpool_limits
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.energy.base import Frame, Kinematics, energy_of
from eetorch.inference.solver import normal_equations

__all__ = ["SmootherConfig", "acceleration_energy", "smooth"]


@dataclass(frozen=True)
class SmootherConfig:
    """Settings of :func:`smooth` (``conf/smoother/sequence.yaml``).

    Attributes:
        iterations: Gauss-Newton iterations per window.
        damping: initial Levenberg-Marquardt damping (relative to the diagonal).
        window: frames solved at once (overlapping windows beyond it).
        overlap: frames of a window re-solved by the next one.
    """

    iterations: int = 6
    damping: float = 1e-3
    window: int = 600
    overlap: int = 30


def acceleration_energy(theta: Tensor, sigma: Tensor, sigma_v: Tensor | None = None) -> Tensor:
    """``sum_t |(theta_{t-1} - 2 theta_t + theta_{t+1}) / sigma|^2`` of ``theta (T, D)``, plus
    ``sum_t |(theta_t - theta_{t-1}) / sigma_v|^2`` where ``sigma_v`` is given."""
    e = theta.new_zeros(())
    if theta.shape[0] >= 3:
        e = e + ((theta[:-2] - 2 * theta[1:-1] + theta[2:]) / sigma).square().sum()
    if sigma_v is not None and theta.shape[0] >= 2:
        e = e + ((theta[1:] - theta[:-1]) / sigma_v).square().sum()
    return e


def _velocity_bands(T: int, sigma_v: np.ndarray) -> np.ndarray:
    """``B^T B`` of the velocity prior ``(theta_t - theta_{t-1}) / sigma_v`` in the band storage
    of :func:`_prior_bands` (tridiagonal per DOF)."""
    D = sigma_v.shape[0]
    w = 1.0 / sigma_v**2
    diag = np.full(T, 2.0)
    diag[0] = diag[-1] = 1.0
    bands = np.zeros((2 * D + 1, T * D))
    bands[0] = (diag[:, None] * w).ravel()
    bands[D, : (T - 1) * D] = np.tile(-w, T - 1)
    return bands


def _prior_bands(T: int, sigma: np.ndarray) -> np.ndarray:
    """``A^T A`` of the acceleration prior in LAPACK's lower band storage ``(2 D + 1, T D)``,
    time-major (index ``t D + d``): per DOF a pentadiagonal ``T x T`` matrix, scaled by
    ``1 / sigma_d^2``; band ``k D`` holds the coupling of frames ``t`` and ``t + k``."""
    D = sigma.shape[0]
    w = 1.0 / sigma**2
    diag, off1, off2 = np.zeros(T), np.zeros(T), np.zeros(T)
    for t in range(1, T - 1):  # residual t: theta_{t-1} - 2 theta_t + theta_{t+1}
        for i, ci in ((t - 1, 1.0), (t, -2.0), (t + 1, 1.0)):
            diag[i] += ci * ci
        off1[t - 1] += 1.0 * -2.0  # (t-1, t)
        off1[t] += -2.0 * 1.0  # (t, t+1)
        off2[t - 1] += 1.0  # (t-1, t+1)
    bands = np.zeros((2 * D + 1, T * D))
    bands[0] = (diag[:, None] * w).ravel()
    bands[D, : (T - 1) * D] = (off1[: T - 1, None] * w).ravel()
    bands[2 * D, : (T - 2) * D] = (off2[: T - 2, None] * w).ravel() if T > 2 else 0.0
    return bands


def _data_bands(H: np.ndarray) -> np.ndarray:
    """Block-diagonal ``H (T, D, D)`` in the lower band storage of :func:`_prior_bands`."""
    T, D, _ = H.shape
    bands = np.zeros((2 * D + 1, T * D))
    for k in range(D):
        bands[k, : T * D - k] = _block_diag_band(H, k)
    return bands


def _block_diag_band(H: np.ndarray, k: int) -> np.ndarray:
    """Band ``k`` (entries ``(i + k, i)``) of the block-diagonal matrix of ``H (T, D, D)``,
    zero across blocks, length ``T D - k``."""
    T, D, _ = H.shape
    out = np.zeros((T, D))
    out[:, : D - k] = np.diagonal(H, -k, axis1=1, axis2=2)  # H[t, d + k, d]
    return out.ravel()[: T * D - k]


def _window(terms, body, theta: Tensor, frame: Frame, sigma: Tensor, sigma_v: Tensor | None,
            held: int, cfg: SmootherConfig) -> Tensor:  # fmt: skip
    """Smooth ``theta (T, D)`` (the first ``held`` frames fixed) on one window's ``frame``."""
    T, D = theta.shape
    lo, hi = body.fit_lower, body.fit_upper  # the root's yaw free, as in the online fit
    s_np = sigma.detach().cpu().double().numpy()
    prior = _prior_bands(T, s_np)
    v_np = None if sigma_v is None else sigma_v.detach().cpu().double().numpy()
    if v_np is not None:
        prior = prior + _velocity_bands(T, v_np)
    lam = float(cfg.damping)

    def total(th: Tensor) -> float:
        e = energy_of(terms, Kinematics(body, th, jacobian=False), frame).sum()
        return float(e + acceleration_energy(th, sigma, sigma_v))

    E = total(theta)
    for _ in range(int(cfg.iterations)):
        H, g = normal_equations(terms, Kinematics(body, theta), frame)
        Hn = H.detach().cpu().double().numpy()
        # the prior's gradient (half): A^T a
        th = theta.detach().cpu().double().numpy()
        grad = g.detach().cpu().double().numpy()
        if T >= 3:
            a = (th[:-2] - 2 * th[1:-1] + th[2:]) / s_np**2
            grad[:-2] += a
            grad[1:-1] += -2 * a
            grad[2:] += a
        if v_np is not None:
            v = (th[1:] - th[:-1]) / v_np**2
            grad[1:] += v
            grad[:-1] -= v
        bands = prior + _data_bands(Hn)
        diag = bands[0].copy()
        bands[0] = diag + lam * (diag + 1e-9)
        # held frames: identity rows, no coupling, zero step
        n_held = held * D
        if n_held:
            for k in range(1, 2 * D + 1):
                bands[k, :n_held] = 0.0
            bands[0, :n_held] = 1.0
            grad[:held] = 0.0
        with threadpool_limits(limits=1, user_api="blas"):  # threads only contend on a band solve
            step = -solveh_banded(bands, grad.ravel(), lower=True).reshape(T, D)
        trial = theta + torch.as_tensor(step, dtype=theta.dtype, device=theta.device)
        trial = torch.maximum(torch.minimum(trial, hi), lo)
        E_new = total(trial)
        if E_new < E:
            theta, E, lam = trial, E_new, lam * 0.3
        else:
            lam = lam * 10.0
    return theta


def smooth(
    terms,
    body: BodyModel,
    theta: Tensor,
    frames,
    sigma: Tensor,
    config: SmootherConfig = SmootherConfig(),
    hold_first: bool = True,
    sigma_v: Tensor | None = None,
) -> Tensor:
    """The smoothed trajectory ``(T, D)`` from the online result ``theta (T, D)``.

    Args:
        terms: the least-squares terms (those without residuals are ignored).
        body: the subject's body model.
        theta: the online estimate, frame 0 first (finite rows only).
        frames: ``frames(t0, t1) -> Frame`` the batched evidence of frames ``t0..t1-1`` (one
            pose per frame: :meth:`eetorch.energy.keypoints.KeypointTerm.frames`).
        sigma: ``(D,)`` the acceleration prior's noise per frame^2.
        sigma_v: ``(D,)`` a velocity prior's noise per frame (``None``: none); with it the
            prior is that of a damped motion, not free constant velocity.
        config: :class:`SmootherConfig`.
        hold_first: frame 0 is the known first pose: not changed.
    """
    T = theta.shape[0]
    out = theta.detach().clone()
    lsq = [t for t in terms if getattr(t, "least_squares", True)]
    W, ov = max(int(config.window), 8), max(int(config.overlap), 2)
    start = 0
    while True:
        end = min(T, start + W)
        held = (1 if hold_first else 0) if start == 0 else min(2, end - start)
        out[start:end] = _window(
            lsq, body, out[start:end], frames(start, end), sigma, sigma_v, held, config
        )
        if end >= T:
            break
        start = end - ov
    return out
