"""Batched inverse kinematics with box constraints (eq. (2)-(4) of the paper).

Solves, independently for every problem ``p`` of a batch (one per particle),

    min_theta  1/2 sum_k w_k || g_k - F_k(theta) ||^2     subject to  lower <= theta <= upper,

warm-started from each problem's own ``theta0``. Two methods share one interface:

* ``"gp"`` — the paper's gradient projection with a backtracking (Armijo) line search,
  started at the Cauchy step of the local quadratic model.
* ``"lm"`` — projected Levenberg-Marquardt: damped Gauss-Newton steps on the free
  variables (those not held at a bound by the gradient), projected onto the box, with
  per-problem adaptive damping. The damping term ``lambda * diag(stiffness)`` makes each
  step the smallest (stiffness-weighted) joint motion that reduces the residual, so in
  the redundant end-effector problem the pose does not drift along the null space.

Both stop per problem when the largest goal distance falls below ``tol`` or the
iteration cap is reached; joint limits hold exactly at every iterate; an unreachable
goal returns the nearest reachable pose found (never NaN).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch import Tensor

# theta (P, D) -> (points (P, K, 3), jacobian (P, K, 3, D))
PointsAndJacobian = Callable[[Tensor], tuple[Tensor, Tensor]]
# theta (P, D) -> points (P, K, 3)
PointsFn = Callable[[Tensor], Tensor]


@dataclass(frozen=True)
class IKResult:
    """Result of a batched IK solve.

    Attributes:
        theta: solutions ``(P, D)``, inside the limits.
        converged: ``(P,)`` bool, largest goal distance below ``tol``.
        error: ``(P,)`` largest goal distance (metres) at the solution.
        iterations: ``(P,)`` iterations used by each problem.
        points: ``(P, K, 3)`` the end-effector points ``F(theta)`` at the solutions (what the
            solver last evaluated there, so callers need not run forward kinematics again).
    """

    theta: Tensor
    converged: Tensor
    error: Tensor
    iterations: Tensor
    points: Tensor | None = None


@dataclass(frozen=True)
class IKConfig:
    """Settings of the IK solver (mapped from ``conf/ik``)."""

    method: str = "lm"
    max_iter: int = 20
    tol: float = 1e-4
    # Levenberg-Marquardt
    damping: float = 1e-3
    damping_up: float = 4.0
    damping_down: float = 0.3
    damping_min: float = 1e-9
    # gradient projection
    armijo: float = 1e-4
    backtracks: int = 12


def _clamp(theta: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    return torch.maximum(torch.minimum(theta, upper), lower)


def _objective(points: Tensor, goals: Tensor, w: Tensor) -> Tensor:
    """1/2 sum_k w_k ||g_k - p_k||^2 -> (P,)."""
    return 0.5 * (w * ((goals - points) ** 2).sum(-1)).sum(-1)


def _max_dist(points: Tensor, goals: Tensor) -> Tensor:
    return (goals - points).norm(dim=-1).amax(-1)


def solve(
    points_and_jacobian: PointsAndJacobian,
    points_fn: PointsFn,
    goals: Tensor,
    theta0: Tensor,
    lower: Tensor,
    upper: Tensor,
    config: IKConfig = IKConfig(),
    goal_weights: Tensor | None = None,
    stiffness: Tensor | None = None,
) -> IKResult:
    """Solve a batch of box-constrained IK problems.

    Args:
        points_and_jacobian: ``theta (P, D) -> (points (P, K, 3), J (P, K, 3, D))``.
        points_fn: ``theta (P, D) -> points (P, K, 3)`` (cheaper, for line searches).
        goals: end-effector goals ``(P, K, 3)``.
        theta0: warm starts ``(P, D)``; projected onto the limits first.
        lower, upper: joint limits ``(D,)``.
        config: solver settings.
        goal_weights: per-goal weights ``(K,)`` (default ones).
        stiffness: per-DOF damping weights ``(D,)`` for ``"lm"`` (default ones); a large
            value makes a DOF move less.

    Returns:
        An :class:`IKResult`.
    """
    if goals.ndim != 3 or goals.shape[-1] != 3:
        raise ValueError(f"goals must be (P, K, 3), got {tuple(goals.shape)}")
    if theta0.ndim != 2 or theta0.shape[0] != goals.shape[0]:
        raise ValueError(
            f"theta0 must be (P, D) with P={goals.shape[0]}, got {tuple(theta0.shape)}"
        )
    K = goals.shape[1]
    w = goal_weights if goal_weights is not None else goals.new_ones(K)
    if config.method == "lm":
        return _solve_lm(points_and_jacobian, goals, theta0, lower, upper, config, w, stiffness)
    if config.method == "gp":
        return _solve_gp(points_and_jacobian, points_fn, goals, theta0, lower, upper, config, w)
    raise ValueError(f"unknown IK method {config.method!r}; choose 'lm' or 'gp'")


def _free_mask(theta: Tensor, grad: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    """Variables not held at a bound by the (descent direction of the) gradient ``(P, D)``."""
    eps = 1e-9
    at_lo = (theta <= lower + eps) & (grad > 0)
    at_hi = (theta >= upper - eps) & (grad < 0)
    return ~(at_lo | at_hi)


def _solve_lm(pj, goals, theta0, lower, upper, cfg, w, stiffness) -> IKResult:
    P, D = theta0.shape
    K = goals.shape[1]
    dt = theta0.dtype
    theta = _clamp(theta0.detach(), lower, upper)
    stiff = stiffness if stiffness is not None else theta.new_ones(D)
    sw = w.sqrt().repeat_interleave(3)  # (3K,)
    lam = theta.new_full((P,), cfg.damping)
    iters = torch.zeros(P, dtype=torch.long, device=theta.device)
    active = torch.ones(P, dtype=torch.bool, device=theta.device)
    pts, J = pj(theta)
    f = _objective(pts, goals, w)
    err = _max_dist(pts, goals)
    active &= err >= cfg.tol
    eye3k = torch.eye(3 * K, dtype=dt, device=theta.device)
    for _ in range(cfg.max_iter):
        if not bool(active.any()):
            break
        r = ((goals - pts).reshape(P, 3 * K)) * sw  # (P, 3K)
        Jf = J.reshape(P, 3 * K, D) * sw[:, None]  # (P, 3K, D)
        grad = -(Jf.transpose(1, 2) @ r[..., None])[..., 0]  # (P, D) gradient of f
        free = _free_mask(theta, grad, lower, upper).to(dt)
        Jm = Jf * free[:, None, :]
        if 3 * K <= D:
            # dual form: delta = S^-1 J^T (J S^-1 J^T + lam I)^-1 r
            JS = Jm / stiff
            A = JS @ Jm.transpose(1, 2) + lam[:, None, None] * eye3k
            y = torch.linalg.solve(A, r[..., None])
            delta = (JS.transpose(1, 2) @ y)[..., 0]
        else:
            A = Jm.transpose(1, 2) @ Jm + lam[:, None, None] * torch.diag(stiff)
            delta = torch.linalg.solve(A, (Jm.transpose(1, 2) @ r[..., None]))[..., 0]
        delta = delta * free
        cand = _clamp(theta + delta, lower, upper)
        pts_c, J_c = pj(cand)
        f_c = _objective(pts_c, goals, w)
        ok = (f_c < f) & active & torch.isfinite(f_c)
        okf = ok[:, None]
        theta = torch.where(okf, cand, theta)
        pts = torch.where(okf[..., None], pts_c, pts)
        J = torch.where(okf[..., None, None], J_c, J)
        f = torch.where(ok, f_c, f)
        lam = torch.where(
            ok,
            (lam * cfg.damping_down).clamp_min(cfg.damping_min),
            torch.where(active, lam * cfg.damping_up, lam),
        )
        iters = iters + active.long()
        err = _max_dist(pts, goals)
        # stop: converged, or the damping blew up (no descent possible: a local minimum)
        active = active & (err >= cfg.tol) & (lam < 1e10)
    err = _max_dist(pts, goals)
    return IKResult(theta, err < cfg.tol, err, iters, pts)


def _solve_gp(pj, pf, goals, theta0, lower, upper, cfg, w) -> IKResult:
    P, D = theta0.shape
    theta = _clamp(theta0.detach(), lower, upper)
    iters = torch.zeros(P, dtype=torch.long, device=theta.device)
    pts, J = pj(theta)
    f = _objective(pts, goals, w)
    err = _max_dist(pts, goals)
    active = err >= cfg.tol
    for _ in range(cfg.max_iter):
        if not bool(active.any()):
            break
        wr = (goals - pts) * w[:, None]  # (P, K, 3)
        grad = -torch.einsum("pki,pkid->pd", wr, J)  # (P, D)
        # Cauchy step of the quadratic model along the projected gradient
        free = _free_mask(theta, grad, lower, upper).to(theta.dtype)
        g = grad * free
        Jg = torch.einsum("pkid,pd->pki", J, g)
        curv = (w[:, None] * Jg**2).sum((-1, -2))
        alpha = (g**2).sum(-1) / curv.clamp_min(1e-30)
        accepted = ~active
        new_theta, new_f = theta.clone(), f.clone()
        for _ in range(cfg.backtracks):
            cand = _clamp(theta - alpha[:, None] * grad, lower, upper)
            f_c = _objective(pf(cand), goals, w)
            armijo = f_c <= f + cfg.armijo * (grad * (cand - theta)).sum(-1)
            take = armijo & ~accepted & torch.isfinite(f_c)
            new_theta = torch.where(take[:, None], cand, new_theta)
            new_f = torch.where(take, f_c, new_f)
            accepted = accepted | take
            if bool(accepted.all()):
                break
            alpha = torch.where(accepted, alpha, alpha * 0.5)
        moved = accepted & active
        theta = torch.where(moved[:, None], new_theta, theta)
        iters = iters + active.long()
        pts, J = pj(theta)
        f = _objective(pts, goals, w)
        err = _max_dist(pts, goals)
        # a problem whose line search failed is at a (constrained) stationary point
        active = active & moved & (err >= cfg.tol)
    return IKResult(theta, err < cfg.tol, err, iters, pts)
