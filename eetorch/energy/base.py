"""One interface for every cost term: a batch of poses at frame ``t`` in, its energy out.

The energy of poses ``theta (P, D)`` in frame ``t`` is a weighted sum of terms,

    E(theta) = sum_k  w_k  sum_g  c_kg  rho_k(|r_kg(theta)|^2),

where each term ``k`` owns its whitened residuals ``r_kg`` (groups ``g`` of ``k`` components:
a 2-D keypoint is a group of two, a bone direction a group of three), their confidences
``c_kg >= 0``, a robust loss ``rho_k`` of :data:`eetorch.energy.robust.ROBUST_LOSSES` and a
weight ``w_k``. Its log-density is ``-E / 2`` (what the particle filter weighs); its residuals
and their Jacobian ``(P, G, k, D)`` are what Gauss-Newton needs (:mod:`eetorch.inference.solver`).
A term that is not a least-squares term (the paper's image likelihood) gives its log-density only.

Every term reads the poses through :class:`Kinematics`: the standard joints and their Jacobian,
computed once per pose batch and shared by all terms. A frame's evidence (the detections, the
prediction of the dynamics) comes in a :class:`Frame`.

Shapes: ``P`` poses (particles or hypotheses), ``D`` degrees of freedom, ``J`` = 10 standard
joints, ``G`` residual groups, ``k`` components per group.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.energy.keypoints import FrameKeypoints
from eetorch.energy.robust import ROBUST_DERIVATIVES, ROBUST_LOSSES

__all__ = [
    "Frame",
    "Kinematics",
    "LeastSquares",
    "LeastSquaresTerm",
    "Term",
    "energy_of",
    "robust_weights",
]


class Kinematics:
    """The standard joints of a batch of poses, and (on demand) their Jacobian.

    Args:
        body: the subject's body model.
        theta: ``(P, D)`` joint angles.
        jacobian: compute ``JX`` too (one forward pass yields both).

    Attributes:
        theta: ``(P, D)``.
        X: ``(P, 10, 3)`` standard joints (world, metres).
        JX: ``(P, 10, 3, D)`` their geometric Jacobian, or ``None``.
    """

    def __init__(self, body: BodyModel, theta: Tensor, jacobian: bool = True) -> None:
        self.body, self.theta = body, theta
        idx = body.standard_index
        self._state = None  # the kinematic walk, shared with other point sets
        fused = body.fused_kinematics
        if jacobian and fused is not None and fused.walk == "levels":
            body._check(theta)
            self._state = fused.walk_state(theta.detach())
            self.X, self.JX = fused.points_and_jacobian_from(self._state, idx)
        elif jacobian:
            self.X, self.JX = body.points_and_jacobian(theta, idx)
        else:
            self.X, self.JX = body.points(theta)[:, idx], None

    def points_and_jacobian_of(self, kernel, index: Tensor) -> tuple[Tensor, Tensor]:
        """Points ``(P, K, 3)`` and Jacobian ``(P, K, 3, D)`` of ``kernel``'s points ``index``
        (a :class:`~eetorch.body.kernel.FusedKinematics` of the same body, such as
        :meth:`BodyModel.local_offset_points`) at these poses: from this batch's own
        kinematic walk where the kernel shares it, else from a walk of its own."""
        fused = self.body.fused_kinematics
        if self._state is not None and kernel.shares_walk(fused):
            return kernel.points_and_jacobian_from(self._state, index)
        return kernel.points_and_jacobian(self.theta.detach(), index)

    def points_of(self, kernel, index: Tensor, jacobian: bool) -> tuple[Tensor, Tensor | None]:
        """``kernel``'s points ``index`` ``(P, K, 3)`` at these poses, with their Jacobian
        (:meth:`points_and_jacobian_of`) where ``jacobian``, else with ``None`` (the points then
        follow ``theta``'s autograd graph)."""
        if jacobian:
            return self.points_and_jacobian_of(kernel, index)
        return kernel.points(self.theta)[:, index], None

    @property
    def P(self) -> int:
        return int(self.theta.shape[0])


@dataclass
class Frame:
    """The evidence of one frame that the terms read.

    Attributes:
        t: frame index.
        keypoints: the detector's evidence (:class:`FrameKeypoints`), or ``None``.
        prediction: ``(P, D)`` or ``(1, D)`` the dynamics' prediction of the pose, or ``None``.
        image: the frame's image features (:class:`eetorch.features.FrameFeatures`), or ``None``.
        extra: anything else a term needs (e.g. a gate centre), by name.
    """

    t: int
    keypoints: FrameKeypoints | None = None
    prediction: Tensor | None = None
    image: Any = None
    extra: dict[str, Any] = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def cached(self, owner: object, compute):
        """``compute()`` once per frame for ``owner`` (a term's view of the evidence: gated,
        left/right read, its detected directions), not once per solver iteration; computed
        anew when ``extra``'s ``gate_at``, ``lr_swap``, ``lr_mirror`` or ``calibrated`` is
        replaced by another object."""
        deps = tuple(self.extra.get(k) for k in ("gate_at", "lr_swap", "lr_mirror", "calibrated"))
        hit = self._cache.get(id(owner))
        if hit is not None and all(a is b for a, b in zip(hit[0], deps)):
            return hit[1]
        value = compute()
        self._cache[id(owner)] = (deps, value)  # deps kept alive: their ids cannot be reused
        return value


@dataclass
class LeastSquares:
    """The whitened residuals of one term for a batch of poses.

    Attributes:
        r: ``(P, G, k)`` residuals (divided by their noise).
        J: ``(P, G, k, D)`` their Jacobian, or ``None``.
        c: ``(P, G)`` or ``(G,)`` confidences ``>= 0`` (0: the group does not count).
        robust: the loss's name in :data:`ROBUST_LOSSES`.
        weight: the term's factor ``w``.
    """

    r: Tensor
    J: Tensor | None
    c: Tensor
    robust: str = "l2"
    weight: float = 1.0

    def energy(self) -> Tensor:
        """``w sum_g c_g rho(|r_g|^2)`` per pose ``(P,)``."""
        s = self.r.square().sum(-1)
        return self.weight * (self.c * ROBUST_LOSSES[self.robust](s)).sum(-1)


class Term(Protocol):
    """A cost term (see the module docstring)."""

    name: str

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        """The term's residuals in ``frame`` (``None``: nothing to measure in this frame)."""
        ...

    def log_density(self, kin: Kinematics, frame: Frame) -> Tensor:
        """``-E_k / 2`` per pose ``(P,)``."""
        ...


def robust_weights(ls: LeastSquares) -> Tensor:
    """IRLS weights ``w c_g rho'(|r_g|^2)`` ``(P, G)`` of a term's groups.

    Gauss-Newton on ``sum_g c_g rho(|r_g|^2)`` with these weights on ``|r_g|^2`` has the same
    gradient as the robust energy (``d rho(s) = rho'(s) ds``; :data:`ROBUST_DERIVATIVES`).
    """
    return ls.weight * ls.c * ROBUST_DERIVATIVES[ls.robust](ls.r.square().sum(-1))


def energy_of(terms, kin: Kinematics, frame: Frame) -> Tensor:
    """The total energy ``(P,)`` of ``terms``: a least-squares term its :meth:`LeastSquares.energy`
    (0 in a frame where it measures nothing), any other term ``-2 x`` its log-density."""
    total = kin.X.new_zeros(kin.P)
    for term in terms:
        if getattr(term, "least_squares", True):
            ls = term.residuals(kin, frame, jacobian=False)
            if ls is not None:
                total = total + ls.energy()
        else:
            total = total - 2.0 * term.log_density(kin, frame)
    return total


class LeastSquaresTerm:
    """Base of the least-squares terms: the log-density from the residuals.

    Subclasses set :attr:`name` and implement :meth:`residuals`."""

    name = "term"
    least_squares = True

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        raise NotImplementedError

    def log_density(self, kin: Kinematics, frame: Frame) -> Tensor:
        ls = self.residuals(kin, frame, jacobian=False)
        return kin.X.new_zeros(kin.P) if ls is None else -0.5 * ls.energy()
