"""End-effector state space, eq. (10): head position and both hands relative to the head.

The state ``s = (h, l - h, r - h)`` in R^9 follows the second-order model of eq. (11)
(with ``thorax=True`` also ``t - h``, the top of the spine, in R^12);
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
* Root (``root="ik"`` or ``"state"``). With ``"ik"`` (the paper) the root is one more set
  of joints the IK may move, held back by its stiffness; the subject can then hardly
  walk, lean or turn. With ``"state"`` the root DOFs named by ``root_dofs`` (default the
  pelvis position and yaw) are part of the state with their own second-order dynamics
  and noise ``root_sigma`` (metres, radians per frame); the IK keeps them exactly where
  the prediction put them, and the head is filtered relative to the pelvis, so
  ``s = (h - pelvis, l - h, r - h)``: a step of the pelvis carries the whole body.

Partitions (partitioned sampling, MacCormick & Isard 2000; Sec. 3.2 of the paper allows
treating the end-effectors separately): :attr:`EndEffectorSpace.partitions` names the
torso (root and head), the left hand and the right hand. ``propagate(state, g, part=k)``
applies the dynamics to partition ``k`` only and keeps the other coordinates of the state
where they are (the IK then re-solves the pose for the new goals).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.filter.dynamics import second_order_predict
from eetorch.ik import IKConfig, IKResult, solve

#: Partitions of the end-effector state: name -> the end-effectors it owns (``torso`` also
#: owns the optional thorax end-effector).
EE_PARTITIONS: dict[str, tuple[str, ...]] = {
    "torso": ("head", "thorax"),
    "l_arm": ("l_wrist",),
    "r_arm": ("r_wrist",),
}


def ee_state_from_points(ee: Tensor, anchor: Tensor | None = None) -> Tensor:
    """End-effector positions ``(P, K, 3)`` (head first) to the state ``(P, 3K)``.

    The state is the head, then every other end-effector relative to the head.

    Args:
        ee: head, left and right wrist (and optionally thorax) positions.
        anchor: ``(P, 3)`` the point the head is measured from (the pelvis), or ``None``.
    """
    h = ee[:, 0]
    h0 = h if anchor is None else h - anchor
    return torch.cat([h0, *(ee[:, k] - h for k in range(1, ee.shape[1]))], dim=-1)


def ee_goals_from_state(s: Tensor, anchor: Tensor | None = None) -> Tensor:
    """State ``(P, 3K)`` to end-effector goals ``(P, K, 3)`` (inverse of :func:`ee_state_from_points`)."""
    h = s[:, :3] if anchor is None else anchor + s[:, :3]
    K = s.shape[1] // 3
    return torch.stack([h, *(h + s[:, 3 * k : 3 * k + 3] for k in range(1, K))], dim=1)


@dataclass
class EndEffectorSpace:
    """Head and hands as the state; poses by IK.

    Args:
        body: the body model.
        ik: IK settings (warm-started, so few iterations suffice).
        sigma: noise std per frame (metres) of the head position and of each hand's
            position relative to the head: one number for all nine coordinates, or
            ``(head, hands)``.
        damping: weight of the velocity term (1 = eq. (11); 0.5 by default, see
            docs/notebook/paper-synthetic.md).
        project_state: replace the state by the reached end-effector positions.
        estimate_mode: ``"state"`` or ``"pose"`` (see the module docstring).
        stiffness: per-DOF-prefix IK damping weights, e.g. ``{"root": 10.0}``.
        root: ``"ik"`` (the root is solved by IK) or ``"state"`` (see the module docstring).
        root_dofs: the root DOFs filtered in the state when ``root="state"``.
        root_sigma: ``(translation m, rotation rad)`` noise std per frame of ``root_dofs``.
        root_damping: velocity weight of the root's second-order model.
        thorax: add the thorax (top of the spine) as a fourth end-effector, relative to the
            head, with noise ``sigma[2]``: the filter then chooses how the trunk leans, which
            the IK alone leaves to its stiffness (a bent neck and a leaning trunk put the head
            in the same place).
    """

    body: BodyModel
    ik: IKConfig = field(default_factory=lambda: IKConfig(method="lm", max_iter=5, tol=1e-3))
    sigma: float | tuple[float, float] = (0.005, 0.03)
    damping: float = 0.5
    project_state: bool = True
    estimate_mode: str = "state"
    stiffness: dict[str, float] = field(default_factory=lambda: {"root": 1e4, "spine": 10.0})
    root: str = "ik"
    root_dofs: tuple[str, ...] = ("root_tx", "root_ty", "root_tz", "root_yaw")
    root_sigma: tuple[float, float] = (0.02, 0.03)
    root_damping: float = 0.5
    thorax: bool = False

    def __post_init__(self) -> None:
        if self.estimate_mode not in ("state", "pose"):
            raise ValueError(f"estimate_mode must be 'state' or 'pose', got {self.estimate_mode!r}")
        if self.root not in ("ik", "state"):
            raise ValueError(f"root must be 'ik' or 'state', got {self.root!r}")
        b = self.body
        self.end_effectors: tuple[str, ...] = ("head", "l_wrist", "r_wrist") + (
            ("thorax",) if self.thorax else ()
        )
        self._idx = b.point_index(list(self.end_effectors))
        self._pelvis = int(b.point_index(["pelvis"])[0])
        st = torch.ones(b.dof, dtype=b.dtype, device=b.device)
        for prefix, value in self.stiffness.items():
            sel = [i for i, n in enumerate(b.dof_names) if n.startswith(prefix)]
            if not sel:
                raise ValueError(f"stiffness prefix {prefix!r} matches no DOF of the body")
            st[sel] = float(value)
        self._stiff = st
        sig = (self.sigma,) * 3 if isinstance(self.sigma, (int, float)) else tuple(self.sigma)
        if len(sig) == 2:
            sig = (*sig, sig[0])  # the thorax moves like the head unless told otherwise
        if len(sig) != 3:
            raise ValueError(
                f"sigma must be a number, (head, hands) or (head, hands, thorax); got {self.sigma!r}"
            )
        per = {"head": sig[0], "l_wrist": sig[1], "r_wrist": sig[1], "thorax": sig[2]}
        self._sigma = torch.tensor(
            [per[n] for n in self.end_effectors for _ in range(3)], dtype=b.dtype, device=b.device
        )
        unknown = [n for n in self.root_dofs if n not in b.dof_names or not n.startswith("root")]
        if self.root == "state" and (unknown or not self.root_dofs):
            raise ValueError(f"root_dofs must be root DOFs of the body, got {list(self.root_dofs)}")
        self._root = b.dof_index(list(self.root_dofs)) if self.root == "state" else None
        self._trans = b.dof_index(["root_tx", "root_ty", "root_tz"])
        # DOFs the IK holds where the state put them: the filtered root, and with a given
        # root position also its translation
        state_root = [] if self._root is None else self._root.tolist()
        self._held = {
            False: state_root,
            True: sorted(set(state_root) | set(self._trans.tolist())),
        }
        if self._root is not None:
            rs = [
                float(self.root_sigma[0] if n.startswith("root_t") else self.root_sigma[1])
                for n in self.root_dofs
            ]
            self._root_sigma = torch.tensor(rs, dtype=b.dtype, device=b.device)
        self.last_ik: IKResult | None = None

    @property
    def partitions(self) -> tuple[str, ...]:
        """Names of the partitions, in sampling order (torso first, see the module docstring)."""
        return tuple(EE_PARTITIONS)

    def _anchor(self, theta: Tensor) -> Tensor | None:
        """The pelvis ``(P, 3)`` the head is measured from, or ``None`` (``root="ik"``)."""
        if self._root is None:
            return None
        return self.body.points(theta)[:, self._pelvis]

    def _bounds(self, theta: Tensor, hold_position: bool = False) -> tuple[Tensor, Tensor]:
        """Joint limits ``(D,)``, or ``(P, D)`` with the filtered root DOFs (and with
        ``hold_position`` the root's translation) held at ``theta``."""
        lo, hi = self.body.lower, self.body.upper
        held = self._held[bool(hold_position)]
        if not held:
            return lo, hi
        lo = lo.expand_as(theta).clone()
        hi = hi.expand_as(theta).clone()
        lo[:, held] = theta[:, held]
        hi[:, held] = theta[:, held]
        return lo, hi

    def solve_ik(self, s: Tensor, theta0: Tensor, hold_position: bool = False) -> IKResult:
        """Poses reaching the states ``s (P, 3K)``, warm-started from ``theta0 (P, D)``.

        With ``root="state"`` the filtered root DOFs stay at those of ``theta0``; with
        ``hold_position`` the root's translation does too (a given root position).
        """
        b = self.body
        theta0 = b.clamp(theta0)
        lo, hi = self._bounds(theta0, hold_position)
        return solve(
            lambda th: b.points_and_jacobian(th, self._idx),
            lambda th: b.points(th)[:, self._idx],
            ee_goals_from_state(s, self._anchor(theta0)),
            theta0,
            lo,
            hi,
            self.ik,
            stiffness=self._stiff,
        )

    def state_of(self, theta: Tensor) -> Tensor:
        """The end-effector state ``(P, 3K)`` of poses ``theta (P, D)``."""
        pts = self.body.points(theta)
        anchor = None if self._root is None else pts[:, self._pelvis]
        return ee_state_from_points(pts[:, self._idx], anchor)

    def initial_state(self, theta0: Tensor, num_particles: int) -> dict[str, Tensor]:
        """Every particle at the known initial pose ``theta0 (1, D)``, at rest."""
        th = theta0.expand(num_particles, -1).clone()
        s = self.state_of(th)
        state = {"s": s, "s_prev": s.clone(), "theta": th}
        if self._root is not None:
            state["root_prev"] = th[:, self._root].clone()
        return state

    @property
    def dim(self) -> int:
        """Dimension of the state (9, or 12 with the thorax)."""
        return 3 * len(self.end_effectors)

    def _mask(self, part: int | None) -> Tensor | None:
        if part is None:
            return None
        own = EE_PARTITIONS[self.partitions[part]]
        sel = [n in own for n in self.end_effectors for _ in range(3)]
        return torch.tensor(sel, dtype=torch.bool, device=self.body.device)

    def propagate(
        self,
        state: dict[str, Tensor],
        generator: torch.Generator,
        part: int | None = None,
        adjust: Callable[[Tensor, int | None], Tensor] | None = None,
        root_position: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Second-order prediction of the state, then IK from each particle's own pose.

        Args:
            state: the particles.
            generator: random generator.
            part: ``None`` (the whole state) or the index of the partition to propagate
                (the others keep their state coordinates; the root moves with the torso).
            adjust: an optional change of the predicted end-effector goals before the IK,
                ``adjust(goals (P, K, 3), part) -> goals`` (world positions of
                :attr:`end_effectors`), e.g. a data-driven proposal (:mod:`eetorch.inference.smc`).
            root_position: ``(3,)`` the pelvis position of this frame, given (e.g. by
                :mod:`eetorch.energy.root`): it replaces the root translation's own dynamics and the
                IK holds it; with ``root="ik"`` the head moves with it.
        """
        s, prev, theta = state["s"], state["s_prev"], state["theta"]
        new = second_order_predict(s, prev, self._sigma, generator, damping=self.damping)
        mask = self._mask(part)
        if mask is not None:
            new = torch.where(mask, new, s)
            s_prev = torch.where(mask, s, prev)
        else:
            s_prev = s
        out: dict[str, Tensor] = {}
        if self._root is not None:
            root, root_prev = theta[:, self._root], state["root_prev"]
            if part is None or self.partitions[part] == "torso":
                r = second_order_predict(
                    root, root_prev, self._root_sigma, generator, damping=self.root_damping
                )
                theta = theta.clone()
                theta[:, self._root] = r
                out["root_prev"] = root
            else:
                out["root_prev"] = root_prev
        if root_position is not None:
            theta, new = self._place_root(theta, new, root_position)
        if adjust is not None:
            anchor = self._anchor(self.body.clamp(theta))
            new = ee_state_from_points(adjust(ee_goals_from_state(new, anchor), part), anchor)
        res = self.solve_ik(new, theta, hold_position=root_position is not None)
        self.last_ik = res
        if self.project_state:  # the IK's own evaluation of the reached end-effectors
            if self._root is None and res.points is not None:
                new = ee_state_from_points(res.points)
            else:
                new = self.state_of(res.theta)
        out.update({"s": new, "s_prev": s_prev, "theta": res.theta})
        return out

    def diffuse(
        self,
        state: dict[str, Tensor],
        generator: torch.Generator,
        scale: float,
        part: int | None = None,
        root_position: Tensor | None = None,
    ) -> dict[str, Tensor]:
        """Perturb the state by ``scale`` times the dynamics' noise, then IK (annealing layers).

        The previous states (``s_prev``, ``root_prev``) stay, so the next prediction's velocity
        includes the correction. A given ``root_position`` ``(3,)`` stays where it is.
        """
        s, theta = state["s"], state["theta"]
        noise = torch.randn(s.shape, generator=generator, dtype=s.dtype, device=s.device)
        step = noise * (self._sigma * scale)
        mask = self._mask(part)
        new = s + (step if mask is None else step * mask)
        if self._root is not None and (part is None or self.partitions[part] == "torso"):
            r = theta[:, self._root]
            z = torch.randn(r.shape, generator=generator, dtype=r.dtype, device=r.device)
            theta = theta.clone()
            theta[:, self._root] = r + z * (self._root_sigma * scale)
        if root_position is not None:
            theta, new = self._place_root(theta, new, root_position)
        res = self.solve_ik(new, theta, hold_position=root_position is not None)
        self.last_ik = res
        if self.project_state:
            new = self.state_of(res.theta)
        return {**state, "s": new, "theta": res.theta}

    def _place_root(self, theta: Tensor, s: Tensor, position: Tensor) -> tuple[Tensor, Tensor]:
        """Poses ``theta (P, D)`` with the root translation at ``position (3,)``, and the
        state ``s (P, 3K)`` with the head carried along when it is absolute (``root="ik"``)."""
        theta = theta.clone()
        old = theta[:, self._trans]
        theta[:, self._trans] = position.to(theta)
        if self._root is None:
            s = s.clone()
            s[:, :3] = s[:, :3] + (theta[:, self._trans] - old)
        return theta, s

    def estimate(self, state: dict[str, Tensor], weights: Tensor) -> Tensor:
        """The estimated pose ``(1, D)`` (see the module docstring)."""
        mean_theta = (weights[:, None] * state["theta"]).sum(0, keepdim=True)
        if self.estimate_mode == "pose":
            return mean_theta
        mean_s = (weights[:, None] * state["s"]).sum(0, keepdim=True)
        return self.solve_ik(mean_s, self.body.clamp(mean_theta)).theta
