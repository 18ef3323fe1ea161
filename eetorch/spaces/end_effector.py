"""End-effector state space, eq. (10): head position and both hands relative to the head.

The state ``s = (h, l - h, r - h)`` in R^9 follows the second-order model of eq. (11);
each particle's full pose comes from the box-constrained IK of :mod:`eetorch.ik`,
warm-started from that particle's own previous joint angles (carried in the state, so
resampling carries them along). The likelihood then measures that pose exactly as in
full-pose space.

Choices the paper leaves open:

* ``project_state``: after IK the state is replaced by the end-effector positions the
  pose actually reaches (default on). Without it an unreachable prediction keeps a
  state that no pose explains, and its velocity keeps pushing it further away.
* Estimate: ``"state"`` — the weighted mean state, turned into a pose by IK
  warm-started from the weighted mean of the particles' joint angles (the paper's
  "mean of the particles" in the space that is filtered); ``"pose"`` — the weighted
  mean of the particles' joint angles.
* IK stiffness: a per-DOF weight of the damping term; the default makes the root and
  the spine move less than the limbs for the same end-effector displacement.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.filter.dynamics import second_order_predict
from eetorch.ik import IKConfig, IKResult, solve


def ee_state_from_points(ee: Tensor) -> Tensor:
    """End-effector positions ``(P, 3, 3)`` (head, l_wrist, r_wrist) to the state ``(P, 9)``."""
    h = ee[:, 0]
    return torch.cat([h, ee[:, 1] - h, ee[:, 2] - h], dim=-1)


def ee_goals_from_state(s: Tensor) -> Tensor:
    """State ``(P, 9)`` to end-effector goals ``(P, 3, 3)``."""
    h = s[:, :3]
    return torch.stack([h, h + s[:, 3:6], h + s[:, 6:9]], dim=1)


@dataclass
class EndEffectorSpace:
    """Head and hands as the state; poses by IK.

    Args:
        body: the body model.
        ik: IK settings (warm-started, so few iterations suffice).
        sigma: noise std per frame (metres) of the head position and of each hand's
            position relative to the head: one number for all nine coordinates, or
            ``(head, hands)``.
        damping: weight of the velocity term (1 = eq. (11); 0.5 by default, see docs/results.md).
        project_state: replace the state by the reached end-effector positions.
        estimate_mode: ``"state"`` or ``"pose"`` (see the module docstring).
        stiffness: per-DOF-prefix IK damping weights, e.g. ``{"root": 10.0}``.
    """

    body: BodyModel
    ik: IKConfig = field(default_factory=lambda: IKConfig(method="lm", max_iter=5, tol=1e-3))
    sigma: float | tuple[float, float] = (0.005, 0.03)
    damping: float = 0.5
    project_state: bool = True
    estimate_mode: str = "state"
    stiffness: dict[str, float] = field(default_factory=lambda: {"root": 1e4, "spine": 10.0})

    def __post_init__(self) -> None:
        if self.estimate_mode not in ("state", "pose"):
            raise ValueError(f"estimate_mode must be 'state' or 'pose', got {self.estimate_mode!r}")
        b = self.body
        self._idx = b.end_effector_index
        st = torch.ones(b.dof, dtype=b.dtype, device=b.device)
        for prefix, value in self.stiffness.items():
            sel = [i for i, n in enumerate(b.dof_names) if n.startswith(prefix)]
            if not sel:
                raise ValueError(f"stiffness prefix {prefix!r} matches no DOF of the body")
            st[sel] = float(value)
        self._stiff = st
        sig = (self.sigma, self.sigma) if isinstance(self.sigma, (int, float)) else self.sigma
        if len(sig) != 2:
            raise ValueError(f"sigma must be a number or (head, hands), got {self.sigma!r}")
        self._sigma = torch.tensor([sig[0]] * 3 + [sig[1]] * 6, dtype=b.dtype, device=b.device)
        self.last_ik: IKResult | None = None

    def solve_ik(self, s: Tensor, theta0: Tensor) -> IKResult:
        """Poses reaching the states ``s (P, 9)``, warm-started from ``theta0 (P, D)``."""
        b = self.body
        return solve(
            lambda th: b.points_and_jacobian(th, self._idx),
            lambda th: b.points(th)[:, self._idx],
            ee_goals_from_state(s),
            theta0,
            b.lower,
            b.upper,
            self.ik,
            stiffness=self._stiff,
        )

    def initial_state(self, theta0: Tensor, num_particles: int) -> dict[str, Tensor]:
        """Every particle at the known initial pose ``theta0 (1, D)``, at rest."""
        th = theta0.expand(num_particles, -1).clone()
        s = ee_state_from_points(self.body.points(th)[:, self._idx])
        return {"s": s, "s_prev": s.clone(), "theta": th}

    def propagate(self, state: dict[str, Tensor], generator: torch.Generator) -> dict[str, Tensor]:
        """Second-order prediction of the state, then IK from each particle's own pose."""
        s, prev = state["s"], state["s_prev"]
        new = second_order_predict(s, prev, self._sigma, generator, damping=self.damping)
        res = self.solve_ik(new, state["theta"])
        self.last_ik = res
        if self.project_state:  # the IK's own evaluation of the reached end-effectors
            reached = (
                res.points if res.points is not None else self.body.points(res.theta)[:, self._idx]
            )
            new = ee_state_from_points(reached)
        return {"s": new, "s_prev": s, "theta": res.theta}

    def estimate(self, state: dict[str, Tensor], weights: Tensor) -> Tensor:
        """The estimated pose ``(1, D)`` (see the module docstring)."""
        mean_theta = (weights[:, None] * state["theta"]).sum(0, keepdim=True)
        if self.estimate_mode == "pose":
            return mean_theta
        mean_s = (weights[:, None] * state["s"]).sum(0, keepdim=True)
        return self.solve_ik(mean_s, self.body.clamp(mean_theta)).theta
