"""Full-pose state space: the state is every joint angle (the paper's baseline).

Prediction is eq. (9): ``theta_t ~ N(theta_{t-1} + (theta_{t-1} - theta_{t-2}), sigma^2 I)``
with one sigma for rotations (radians) and one for the root translation (metres). The
draw is then brought back inside the joint limits, by reflection at the bounds (default:
keeps the predictive spread near a bound instead of piling particles on it) or by
clamping.

Partitions (partitioned sampling, as in :mod:`eetorch.spaces.end_effector`): the torso
(root, spine, neck and head DOFs), the left arm and the right arm (clavicle to wrist);
``propagate(state, g, part=k)`` draws new angles for partition ``k`` only.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.filter.dynamics import second_order_predict


def reflect(x: Tensor, lower: Tensor, upper: Tensor) -> Tensor:
    """Reflect ``x (P, D)`` into ``[lower, upper]`` (mirror at the bounds, repeatedly)."""
    span = upper - lower
    y = torch.remainder(x - lower, 2 * span)
    return lower + torch.where(y > span, 2 * span - y, y)


@dataclass
class FullPoseSpace:
    """All joint angles as the state.

    Args:
        body: the body model.
        sigma_rot: noise std of every rotational DOF per frame (radians).
        sigma_trans: noise std of the root translation per frame (metres).
        damping: weight of the velocity term (1 = eq. (9); 0 = random walk).
        limits: ``"reflect"`` or ``"clamp"``.
        estimate: ``"pose"``: weighted mean of the joint angles (the paper's mean).
    """

    body: BodyModel
    sigma_rot: float = 0.03
    sigma_trans: float = 0.005
    damping: float = 0.5
    limits: str = "reflect"
    estimate_mode: str = "pose"

    def __post_init__(self) -> None:
        if self.limits not in ("reflect", "clamp"):
            raise ValueError(f"limits must be 'reflect' or 'clamp', got {self.limits!r}")
        b = self.body
        self.sigma = torch.full((b.dof,), self.sigma_rot, dtype=b.dtype, device=b.device)
        self._trans = b.dof_index(["root_tx", "root_ty", "root_tz"])
        self.sigma[self._trans] = self.sigma_trans

    @property
    def partitions(self) -> tuple[str, ...]:
        """Names of the partitions in sampling order: ``torso``, ``l_arm``, ``r_arm``."""
        return ("torso", "l_arm", "r_arm")

    def _mask(self, part: int) -> Tensor:
        name = self.partitions[part]
        names = self.body.dof_names
        if name == "torso":
            sel = [not (n.startswith("l_") or n.startswith("r_")) for n in names]
        else:
            sel = [n.startswith(name[0] + "_") for n in names]
        return torch.tensor(sel, dtype=torch.bool, device=self.body.device)

    def initial_state(self, theta0: Tensor, num_particles: int) -> dict[str, Tensor]:
        """Every particle at the known initial pose ``theta0 (1, D)``, at rest."""
        th = theta0.expand(num_particles, -1).clone()
        return {"theta": th, "theta_prev": th.clone()}

    def propagate(
        self,
        state: dict[str, Tensor],
        generator: torch.Generator,
        part: int | None = None,
        root_position: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Second-order prediction in joint-angle space, then the joint limits.

        ``part``: ``None`` (all DOFs) or the index of the one partition to propagate.
        ``root_position``: ``(3,)`` a given pelvis position of this frame (e.g. by
        :mod:`eetorch.energy.root`), which replaces the root translation's dynamics.
        """
        th, prev = state["theta"], state["theta_prev"]
        new = second_order_predict(th, prev, self.sigma, generator, damping=self.damping)
        lo, hi = self.body.lower, self.body.upper
        new = reflect(new, lo, hi) if self.limits == "reflect" else self.body.clamp(new)
        if root_position is not None:
            new[:, self._trans] = root_position.to(new)
        if part is None:
            return {"theta": new, "theta_prev": th}
        m = self._mask(part)
        return {"theta": torch.where(m, new, th), "theta_prev": torch.where(m, th, prev)}

    def diffuse(
        self,
        state: dict[str, Tensor],
        generator: torch.Generator,
        scale: float,
        part: int | None = None,
        root_position: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Perturb the angles by ``scale`` times the dynamics' noise (annealing layers); a
        given ``root_position`` ``(3,)`` stays."""
        th = state["theta"]
        z = torch.randn(th.shape, generator=generator, dtype=th.dtype, device=th.device)
        new = th + z * (self.sigma * scale)
        lo, hi = self.body.lower, self.body.upper
        new = reflect(new, lo, hi) if self.limits == "reflect" else self.body.clamp(new)
        if root_position is not None:
            new[:, self._trans] = root_position.to(new)
        if part is not None:  # the other partitions keep their angles exactly
            new = torch.where(self._mask(part), new, th)
        return {**state, "theta": new}

    def estimate(self, state: dict[str, Tensor], weights: Tensor) -> Tensor:
        """Weighted mean of the particles' joint angles ``(1, D)``."""
        return (weights[:, None] * state["theta"]).sum(0, keepdim=True)
