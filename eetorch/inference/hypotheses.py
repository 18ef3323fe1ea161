"""Depth hypotheses of an arm: kinematic jumps (Sminchisescu & Triggs, CVPR 2003).

A single camera sees where the elbow and the wrist project, not how far they are: the
elbow on its viewing ray at the upper arm's length from the shoulder has two solutions
(the ray crosses the sphere of radius ``|E - S|`` about the shoulder twice), and so has the
wrist about its elbow. :func:`arm_flips` returns, for each arm of a pose's joints, the
other solutions: the wrist flipped about the same elbow, and the elbow flipped with either
wrist solution about the new elbow. Every hypothesis projects onto exactly the same pixels
and keeps every bone length; a ray that misses a sphere (the flip does not exist) gives no
hypothesis. The poses are then found by IK within the joint limits (the fit drops those it
cannot reach).

Shapes: ``(..., 3)`` points in the world frame; ``C`` the camera centre ``(3,)``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.joints import STANDARD_JOINTS

__all__ = ["ARMS", "arm_flips", "other_intersection", "ray_sphere"]

ARMS: dict[str, tuple[int, int, int]] = {
    side: tuple(STANDARD_JOINTS.index(f"{side}_{j}") for j in ("shoulder", "elbow", "wrist"))
    for side in ("l", "r")
}
"""Standard-joint indices of (shoulder, elbow, wrist) of each arm."""


def ray_sphere(C: Tensor, d: Tensor, centre: Tensor, radius: Tensor) -> tuple[Tensor, Tensor]:
    """Distances ``s`` along unit rays ``C + s d`` to a sphere: ``(near, far)`` ``(...)``, NaN
    where the ray misses it."""
    b = (d * (centre - C)).sum(-1)
    c = (centre - C).square().sum(-1) - radius.square()
    disc = b.square() - c
    root = torch.sqrt(disc.clamp_min(0.0))
    miss = disc < 0
    nan = torch.full_like(b, float("nan"))
    return torch.where(miss, nan, b - root), torch.where(miss, nan, b + root)


def other_intersection(C: Tensor, P: Tensor, centre: Tensor) -> Tensor:
    """The second point where the ray from ``C`` through ``P`` crosses the sphere about
    ``centre`` on which ``P`` lies (``P`` itself where the ray is tangent)."""
    v = P - C
    s = v.norm(dim=-1, keepdim=True)
    d = v / s
    b = (d * (centre - C)).sum(-1, keepdim=True)
    return C + (2.0 * b - s) * d


def arm_flips(X: Tensor, C: Tensor, side: str) -> Tensor:
    """The depth hypotheses of arm ``side`` of standard joints ``X (10, 3)``: ``(3, 10, 3)``
    joint sets (wrist flipped; elbow flipped with the wrist's near and far solutions about
    it), NaN rows where a flip does not exist; the other joints as in ``X``."""
    s, e, w = ARMS[side]
    S, E, W = X[s], X[e], X[w]
    W1 = other_intersection(C, W, E)  # the wrist's other depth, same elbow
    E2 = other_intersection(C, E, S)  # the elbow's other depth
    dW = (W - C) / (W - C).norm()
    near, far = ray_sphere(C, dW, E2, (W - E).norm())
    out = X.unsqueeze(0).repeat(3, 1, 1)
    out[0, w] = W1
    out[1, e], out[1, w] = E2, C + near * dW
    out[2, e], out[2, w] = E2, C + far * dW
    return out
