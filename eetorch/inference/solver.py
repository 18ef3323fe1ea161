"""Batched, box-constrained Levenberg-Marquardt over the energy's least-squares terms.

Minimises, independently for every pose ``p`` of a batch (hypotheses, particles),

    E(theta) = sum_k w_k sum_g c_kg rho_k(|r_kg(theta)|^2)   subject to  lower <= theta <= upper

by iteratively reweighted Gauss-Newton: per iteration the normal equations
``(J^T W J + lambda (diag(J^T W J) + eps)) delta = -J^T W r`` with the IRLS weights
``W = w c rho'`` (:func:`eetorch.energy.base.robust_weights`), on the free variables only (a
variable at a bound whose gradient pushes outward is held for the step, as in
:mod:`eetorch.ik`), the step projected onto the box, accepted where the true robust energy
decreases (then ``lambda`` shrinks) and rejected elsewhere (``lambda`` grows). Terms without
residuals (the image likelihood) are not part of the solve. The terms' Jacobians are analytic
(through :meth:`BodyModel.points_and_jacobian`); no autograd in the loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.energy.base import Frame, Kinematics, robust_weights

__all__ = ["SolverConfig", "SolveResult", "normal_equations", "solve"]


@dataclass(frozen=True)
class SolverConfig:
    """Settings of :func:`solve` (``conf/inference/fit.yaml`` ``solver``): at most ``iterations``
    steps, fewer when every pose's last step moved no DOF by more than ``tolerance`` (rad, m)."""

    iterations: int = 8
    damping: float = 1e-3
    damping_up: float = 10.0
    damping_down: float = 0.3
    damping_max: float = 1e8
    eps: float = 1e-6
    tolerance: float = 1e-4


@dataclass(frozen=True)
class SolveResult:
    """Result of :func:`solve`.

    Attributes:
        theta: ``(P, D)`` solutions, inside the limits.
        energy: ``(P,)`` their energy.
        iterations: iterations run.
    """

    theta: Tensor
    energy: Tensor
    iterations: int


def normal_equations(terms, kin: Kinematics, frame: Frame) -> tuple[Tensor, Tensor]:
    """``H = sum J^T W J`` ``(P, D, D)`` and ``g = sum J^T W r`` ``(P, D)`` of the
    least-squares ``terms`` at ``kin`` (half the robust energy's gradient is ``g``)."""
    H, g, _ = _linearise(terms, kin, frame)
    return H, g


def _linearise(terms, kin: Kinematics, frame: Frame) -> tuple[Tensor, Tensor, Tensor]:
    """:func:`normal_equations` and the least-squares energy ``(P,)`` from one evaluation of
    every term's residuals and Jacobian."""
    P, D = kin.theta.shape
    H = kin.theta.new_zeros(P, D, D)
    g = kin.theta.new_zeros(P, D)
    E = kin.theta.new_zeros(P)
    for term in terms:
        if not getattr(term, "least_squares", True):
            continue
        ls = term.residuals(kin, frame, jacobian=True)
        if ls is None:
            continue
        E = E + ls.energy()
        w = robust_weights(ls)  # (P, G) or (G,)
        w = w.expand(ls.r.shape[:2])[..., None, None]  # (P, G, 1, 1)
        J = ls.J.reshape(P, -1, D)  # (P, G k, D)
        wJ = (w * ls.J).reshape(P, -1, D)
        H = H + wJ.transpose(1, 2) @ J
        g = g + (wJ * ls.r.reshape(P, -1, 1)).sum(1)
    return H, g, E


def _free(theta: Tensor, g: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    eps = 1e-9
    return ~(((theta <= lower + eps) & (g > 0)) | ((theta >= upper - eps) & (g < 0)))


def solve(
    terms,
    body: BodyModel,
    theta0: Tensor,
    frame: Frame,
    config: SolverConfig = SolverConfig(),
    lower: Tensor | None = None,
    upper: Tensor | None = None,
) -> SolveResult:
    """Minimise the energy of ``terms`` from ``theta0 (P, D)`` (see the module docstring).

    ``lower``/``upper`` ``(D,)`` or ``(P, D)`` default to the body's joint limits with the
    root's yaw free (:attr:`eetorch.body.model.BodyModel.fit_lower`).
    """
    lo = body.fit_lower if lower is None else lower
    hi = body.fit_upper if upper is None else upper
    theta = torch.maximum(torch.minimum(theta0.detach(), hi), lo)
    P, D = theta.shape
    terms = [t for t in terms if getattr(t, "least_squares", True)]
    # every evaluation linearises: an accepted trial's Jacobian is the next iteration's
    H, g, E = _linearise(terms, Kinematics(body, theta), frame)
    lam = theta.new_full((P,), float(config.damping))
    eye = torch.eye(D, dtype=theta.dtype, device=theta.device)
    done = 0
    for _ in range(int(config.iterations)):
        free = _free(theta, g, lo, hi).to(theta.dtype)  # (P, D)
        F = free[:, :, None] * free[:, None, :]
        diag = torch.diagonal(H, dim1=1, dim2=2)
        A = F * H + torch.diag_embed(lam[:, None] * (diag + config.eps)) * F
        A = A + eye * (1.0 - free)[:, :, None]  # held variables: identity rows
        L, info = torch.linalg.cholesky_ex(A)
        step = -torch.cholesky_solve((free * g)[..., None], L)[..., 0]
        bad = info != 0  # not positive definite: no step (no sync needed)
        step = torch.where(bad[:, None], torch.zeros_like(step), step)
        trial = torch.maximum(torch.minimum(theta + step * free, hi), lo)
        H_new, g_new, E_new = _linearise(terms, Kinematics(body, trial), frame)
        better = (E_new < E) & ~bad
        theta = torch.where(better[:, None], trial, theta)
        E = torch.where(better, E_new, E)
        H = torch.where(better[:, None, None], H_new, H)
        g = torch.where(better[:, None], g_new, g)
        up = torch.clamp(lam * config.damping_up, max=config.damping_max)
        lam = torch.where(better, lam * config.damping_down, up)
        done += 1
        moved = torch.where(better[:, None], step * free, torch.zeros_like(step)).abs().amax()
        if bool((moved < config.tolerance) & better.all()):  # one sync per iteration
            break
    return SolveResult(theta, E, done)
