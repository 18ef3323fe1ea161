"""The upper-body model: URDF generated from bone lengths, loaded by pytorch-kinematics.

Forward kinematics maps joint angles ``(P, D)`` to body points ``(P, J, 3)``; the
geometric Jacobian of those points (Fig. 2 of the paper: rotation axis cross vector
to the point) comes from the same pass.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import pytorch_kinematics as pk
import torch
from torch import Tensor

from eetorch.body.kernel import FusedKinematics
from eetorch.body.skeleton import (
    END_EFFECTORS,
    POINTS,
    STANDARD_JOINTS,
    BallJoint,
    BoneLengths,
    Limb,
    ball_joints,
    default_limbs,
)


def _point_parents(bones: BoneLengths, spine_segments: int) -> dict[str, tuple[str, tuple]]:
    """For every body point: (ball joint whose frame carries it, offset in that frame)."""
    n = spine_segments
    ls = bones.spine / n
    pts: dict[str, tuple[str, tuple]] = {"pelvis": ("root", (0.0, 0.0, 0.0))}
    for k in range(1, n):
        pts[f"spine_{k}"] = (f"spine_{k}", (0.0, 0.0, ls))
    pts["thorax"] = (f"spine_{n}", (0.0, 0.0, ls))
    pts["neck"] = ("neck", (0.0, 0.0, bones.neck))
    pts["head"] = ("head", (0.0, 0.0, bones.head))
    pts["head_top"] = ("head", (0.0, 0.0, bones.head + bones.head_top))
    for side, s in (("l", 1.0), ("r", -1.0)):
        pts[f"{side}_shoulder"] = (
            f"{side}_clavicle",
            (0.0, s * getattr(bones, f"{side}_clavicle"), 0.0),
        )
        pts[f"{side}_elbow"] = (
            f"{side}_shoulder",
            (0.0, 0.0, -getattr(bones, f"{side}_upper_arm")),
        )
        pts[f"{side}_wrist"] = (f"{side}_elbow", (0.0, 0.0, -getattr(bones, f"{side}_forearm")))
        pts[f"{side}_hand"] = (f"{side}_wrist", (0.0, 0.0, -getattr(bones, f"{side}_hand")))
    return pts


def _dof_moves_point(
    parents: Sequence[int],
    dofs: Sequence[Sequence[int]],
    point_ball: Sequence[int],
    num_dofs: int,
) -> list[list[bool]]:
    """``[d][k]``: whether DOF ``d`` moves body point ``k``, i.e. whether the ball joint of ``d``
    is the ball joint that carries ``k`` or one of its ancestors.

    Args:
        parents: per ball joint, its parent's index (-1 at the root).
        dofs: per ball joint, the indices of its DOFs.
        point_ball: per body point, the index of the ball joint that carries it.
        num_dofs: the number of DOFs D.
    """
    anc = []
    for i in range(len(parents)):
        chain, j = {i}, i
        while parents[j] >= 0:
            j = parents[j]
            chain.add(j)
        anc.append(chain)
    dof_ball = [0] * num_dofs
    for i, ds in enumerate(dofs):
        for d in ds:
            dof_ball[d] = i
    return [[dof_ball[d] in anc[b] for b in point_ball] for d in range(num_dofs)]


def _ball_link(j: BallJoint) -> str:
    return f"{j.name}__{j.axes[-1].name}"


def make_urdf(bones: BoneLengths, spine_segments: int = 5) -> str:
    """URDF text of the upper-body tree for the given bone lengths.

    Args:
        bones: the subject's segment lengths.
        spine_segments: number of 3-DOF spine segments.

    Returns:
        A URDF document. Every body point of :data:`POINTS` is a link of that name.
    """
    joints = ball_joints(spine_segments)
    pts = _point_parents(bones, spine_segments)
    links = ["world"]
    xml = []
    for j in joints:
        parent = j.at
        for a in j.axes:
            child = f"{j.name}__{a.name}"
            links.append(child)
            kind = "prismatic" if a.prismatic else "revolute"
            scale = 1.0 if a.prismatic else math.pi / 180.0
            xml.append(
                f'<joint name="{j.name}_{a.name}" type="{kind}"><parent link="{parent}"/>'
                f'<child link="{child}"/><origin xyz="0 0 0" rpy="0 0 0"/>'
                f'<axis xyz="{a.axis[0]} {a.axis[1]} {a.axis[2]}"/>'
                f'<limit lower="{a.lower * scale!r}" upper="{a.upper * scale!r}" effort="1" '
                f'velocity="1"/></joint>'
            )
            parent = child
        # body points carried by this ball joint
        for p, (ball, off) in pts.items():
            if ball == j.name:
                links.append(p)
                xml.append(
                    f'<joint name="{p}_point" type="fixed"><parent link="{parent}"/>'
                    f'<child link="{p}"/><origin xyz="{off[0]!r} {off[1]!r} {off[2]!r}" '
                    f'rpy="0 0 0"/></joint>'
                )
    body = "".join(f'<link name="{n}"/>' for n in links) + "".join(xml)
    return f'<?xml version="1.0"?><robot name="eetorch_upper_body">{body}</robot>'


# "fused": the fused kernel walked level by level (fast path); "fused_balls": the same
# kernel walked ball joint by ball joint; "pk": the pytorch-kinematics chain.
FK_BACKENDS = ("fused", "fused_balls", "pk")

# DOFs whose range is a representation's, not a joint limit (see ``BodyModel.fit_lower``)
PERIODIC_DOFS = ("root_yaw",)


@dataclass
class BodyModel:
    """Batched kinematics of the upper body.

    Attributes:
        bones: the segment lengths the tree was built from.
        spine_segments: number of spine segments.
        chain: the pytorch-kinematics chain.
        dof_names: names of the D degrees of freedom, in state order.
        lower, upper: joint limits ``(D,)`` (radians, metres for the root translation).
        fit_lower, fit_upper: the same with the root's yaw unbounded ``(D,)``: a heading is
            periodic, and its URDF range (-180..180 deg) is a representation's, not a joint's.
            The optimisers (:mod:`eetorch.inference`) use these, so that a subject who spins
            past the range's end keeps turning; the paper's filters keep ``lower``/``upper``.
        limbs: limbs of the image model.
        point_names: names of the J body points returned by :meth:`points`.
    """

    bones: BoneLengths = field(default_factory=BoneLengths)
    spine_segments: int = 5
    limbs: tuple[Limb, ...] = field(default_factory=default_limbs)
    dtype: torch.dtype = torch.float32
    device: torch.device | str = "cpu"
    fk_backend: str = "fused"

    def __post_init__(self) -> None:
        if self.fk_backend not in FK_BACKENDS:
            raise ValueError(f"fk_backend must be one of {FK_BACKENDS}, got {self.fk_backend!r}")
        self.urdf = make_urdf(self.bones, self.spine_segments)
        self.chain = pk.build_chain_from_urdf(self.urdf).to(dtype=self.dtype, device=self.device)
        self.dof_names: list[str] = list(self.chain.get_joint_parameter_names())
        lo, hi = self.chain.get_joint_limits()
        self.lower = torch.as_tensor(lo, dtype=self.dtype, device=self.device)
        self.upper = torch.as_tensor(hi, dtype=self.dtype, device=self.device)
        heading = torch.tensor([n in PERIODIC_DOFS for n in self.dof_names], device=self.device)
        inf = torch.full_like(self.lower, float("inf"))
        self.fit_lower = torch.where(heading, -inf, self.lower)
        self.fit_upper = torch.where(heading, inf, self.upper)
        self.point_names: tuple[str, ...] = POINTS
        f2i = self.chain.frame_to_idx
        name_of_frame = {self._frame_key(k): v for k, v in f2i.items()}
        self._point_frames = torch.tensor(
            [name_of_frame[p] for p in POINTS], dtype=torch.long, device=self.device
        )
        # frame index and local axis of every DOF, and which points each DOF moves
        joint_idx = self.chain.joint_indices.tolist()
        dof_frame = [0] * self.dof
        for fi, ji in enumerate(joint_idx):
            if ji >= 0:
                dof_frame[ji] = fi
        self._dof_frames = torch.tensor(dof_frame, dtype=torch.long, device=self.device)
        self._axes = self.chain.axes.to(dtype=self.dtype, device=self.device)
        types = self.chain.joint_type_indices.tolist()
        prism = pk.frame.Joint.TYPES.index("prismatic")
        self._prismatic = torch.tensor(
            [types[f] == prism for f in dof_frame], dtype=torch.bool, device=self.device
        )
        parents = [p.tolist() for p in self.chain.parents_indices]
        mask = torch.zeros(self.dof, len(POINTS), dtype=torch.bool)
        for k, pf in enumerate(self._point_frames.tolist()):
            ancestors = set(parents[pf])
            for d, f in enumerate(dof_frame):
                mask[d, k] = f in ancestors
        self._moves = mask.to(self.device)
        self._fused = self._build_fused()

    @property
    def fused_kinematics(self) -> FusedKinematics | None:
        """The fused kernel behind :meth:`points` and :meth:`points_and_jacobian` (``None`` with
        ``fk_backend="pk"``)."""
        return None if self.fk_backend == "pk" else self._fused

    def _build_fused(self) -> FusedKinematics:
        pts = _point_parents(self.bones, self.spine_segments)
        balls = ball_joints(self.spine_segments)
        bidx = {b.name: i for i, b in enumerate(balls)}
        kw = {"dtype": self.dtype, "device": self.device}
        table = []
        axes = torch.zeros(self.dof, 3, **kw)
        prismatic = torch.zeros(self.dof, dtype=torch.bool, device=self.device)
        for b in balls:
            if b.at == "world":
                parent, off = -1, (0.0, 0.0, 0.0)
            else:
                parent, off = bidx[pts[b.at][0]], pts[b.at][1]
            dofs = [self.dof_names.index(f"{b.name}_{a.name}") for a in b.axes]
            for d, a in zip(dofs, b.axes):
                axes[d] = torch.tensor(a.axis, **kw)
                prismatic[d] = a.prismatic
            table.append((parent, torch.tensor(off, **kw), dofs))
        carriers = [bidx[pts[p][0]] for p in POINTS]
        point_ball = torch.tensor(carriers, device=self.device)
        point_off = torch.tensor([pts[p][1] for p in POINTS], **kw)
        moves = torch.tensor(
            _dof_moves_point([t[0] for t in table], [t[2] for t in table], carriers, self.dof),
            device=self.device,
        )
        walk = "balls" if self.fk_backend == "fused_balls" else "levels"
        return FusedKinematics(table, axes, prismatic, point_ball, point_off, moves, walk=walk)

    def offset_points(
        self, names: tuple[str, ...], theta0: Tensor, offsets: Tensor
    ) -> FusedKinematics:
        """Kinematics of body points ``names`` each moved by ``offsets (K, 3)`` (world frame)
        at the pose ``theta0 (1, D)``, the offset fixed in the frame of the ball joint that
        carries the point (so it moves with its limb).

        Returns:
            A :class:`FusedKinematics` of the ``K`` moved points (``points(theta) (P, K, 3)``,
            ``points_and_jacobian(theta, arange(K))``); at ``theta0`` they are the points plus
            ``offsets``.
        """
        f = self._fused
        idx = self.point_index(names)
        ball, local = f.point_ball[idx], f.point_offset[idx]  # (K,), (K, 3)
        K = len(names)
        eye = torch.eye(3, dtype=self.dtype, device=self.device)
        # each ball's rotation at theta0: its point plus the unit vectors, in the world
        probe_ball = ball.repeat_interleave(4)
        probe_off = (local[:, None, :] + torch.cat([torch.zeros(1, 3, **_kw(self)), eye])).reshape(
            -1, 3
        )
        probe = FusedKinematics(f.balls, f.axes, f.prismatic, probe_ball, probe_off,
                                f.moves[:, idx].repeat_interleave(4, dim=1), walk=f.walk)  # fmt: skip
        pts = probe.points(theta0.detach()).reshape(K, 4, 3)
        R = (pts[:, 1:] - pts[:, :1]).transpose(1, 2)  # (K, 3, 3) columns: the ball's axes
        new = local + (R.transpose(1, 2) @ offsets.to(local)[..., None])[..., 0]
        return FusedKinematics(
            f.balls, f.axes, f.prismatic, ball, new, f.moves[:, idx], walk=f.walk
        )

    def local_offset_points(self, names: tuple[str, ...], offsets: Tensor) -> FusedKinematics:
        """Kinematics of body points ``names`` each moved by ``offsets (K, 3)`` given in the
        frame of the ball joint that carries the point (e.g. the face about the head centre:
        ``x`` forward, ``y`` left, ``z`` up in the rest pose).

        Returns:
            A :class:`FusedKinematics` of the ``K`` moved points, as :meth:`offset_points`.
        """
        f = self._fused
        idx = self.point_index(names)
        new = f.point_offset[idx] + offsets.to(f.point_offset)
        return FusedKinematics(
            f.balls, f.axes, f.prismatic, f.point_ball[idx], new, f.moves[:, idx], walk=f.walk
        )

    @staticmethod
    def _frame_key(name: str) -> str:
        return name[: -len("_frame")] if name.endswith("_frame") else name

    # ------------------------------------------------------------------ sizes / lookups
    @property
    def dof(self) -> int:
        """Number of degrees of freedom D."""
        return len(self.dof_names)

    def point_index(self, names: tuple[str, ...] | list[str]) -> Tensor:
        """Indices into :attr:`point_names` of the given point names ``(len(names),)``."""
        try:
            return torch.tensor([self.point_names.index(n) for n in names], device=self.device)
        except ValueError as e:
            raise KeyError(f"unknown body point in {list(names)}; known: {self.point_names}") from e

    @property
    def standard_index(self) -> Tensor:
        """Indices of the ten standard joints among the body points ``(10,)``."""
        return self.point_index(STANDARD_JOINTS)

    @property
    def end_effector_index(self) -> Tensor:
        """Indices of head, left wrist and right wrist among the body points ``(3,)``."""
        return self.point_index(END_EFFECTORS)

    def limb_index(self) -> Tensor:
        """Start and end point index of each limb ``(L, 2)``."""
        return torch.stack([self.point_index([lb.start, lb.end]) for lb in self.limbs])

    def limb_widths(self) -> Tensor:
        """Width factors ``w_n`` of the limbs ``(L,)``."""
        return torch.tensor([lb.width for lb in self.limbs], dtype=self.dtype, device=self.device)

    def dof_index(self, names: list[str] | tuple[str, ...]) -> Tensor:
        """Indices of named degrees of freedom in the state vector."""
        return torch.tensor([self.dof_names.index(n) for n in names], device=self.device)

    def zero_pose(self, batch: int = 1) -> Tensor:
        """The zero pose (inside the limits) ``(batch, D)``."""
        th = torch.zeros(batch, self.dof, dtype=self.dtype, device=self.device)
        return self.clamp(th)

    def clamp(self, theta: Tensor) -> Tensor:
        """Project joint angles ``(P, D)`` onto the joint limits."""
        return torch.maximum(torch.minimum(theta, self.upper), self.lower)

    def fit_clamp(self, theta: Tensor) -> Tensor:
        """Project joint angles ``(P, D)`` onto the joint limits, the root's yaw left free
        (``fit_lower``/``fit_upper``)."""
        return torch.maximum(torch.minimum(theta, self.fit_upper), self.fit_lower)

    def to(self, device=None, dtype=None) -> BodyModel:
        """A copy of the model on another device / dtype."""
        return BodyModel(
            self.bones,
            self.spine_segments,
            self.limbs,
            dtype=dtype or self.dtype,
            device=device or self.device,
            fk_backend=self.fk_backend,
        )

    # ------------------------------------------------------------------ kinematics
    def transforms(self, theta: Tensor) -> Tensor:
        """World transforms of every frame of the chain ``(F, P, 4, 4)`` for ``theta (P, D)``."""
        if theta.ndim != 2 or theta.shape[1] != self.dof:
            raise ValueError(f"theta must be (P, {self.dof}), got {tuple(theta.shape)}")
        return self.chain.forward_kinematics_tensor(theta)

    def points(self, theta: Tensor) -> Tensor:
        """Positions of all body points ``(P, J, 3)`` for joint angles ``theta (P, D)``.

        Differentiable with respect to ``theta`` (pytorch-kinematics' analytical backward).
        """
        self._check(theta)
        if self.fk_backend != "pk":
            return self._fused.points(theta)
        T = self.transforms(theta)
        return T[self._point_frames, :, :3, 3].transpose(0, 1)

    def _check(self, theta: Tensor) -> None:
        if theta.ndim != 2 or theta.shape[1] != self.dof:
            raise ValueError(f"theta must be (P, {self.dof}), got {tuple(theta.shape)}")

    def points_and_jacobian(
        self, theta: Tensor, index: Tensor | None = None
    ) -> tuple[Tensor, Tensor]:
        """Body points and their geometric Jacobian from one forward pass.

        For a revolute DOF ``i`` with world axis ``a_i`` through ``o_i`` that is an ancestor
        of point ``k``: ``d p_k / d theta_i = a_i x (p_k - o_i)`` (Fig. 2 of the paper); for
        a prismatic DOF it is ``a_i``; zero when the DOF does not move the point.

        Args:
            theta: joint angles ``(P, D)``.
            index: optional point indices ``(K,)`` (default: all J points).

        Returns:
            points ``(P, K, 3)`` and Jacobian ``(P, K, 3, D)``.
        """
        self._check(theta)
        if index is None:
            index = torch.arange(len(self.point_names), device=self.device)
        if self.fk_backend != "pk":
            return self._fused.points_and_jacobian(theta.detach(), index)
        T = self.transforms(theta.detach())
        pf = self._point_frames[index]
        p = T[pf, :, :3, 3].transpose(0, 1)  # (P, K, 3)
        Tj = T[self._dof_frames]  # (D, P, 4, 4)
        axis_w = torch.einsum("dpij,dj->pdi", Tj[..., :3, :3], self._axes)  # (P, D, 3)
        origin = Tj[..., :3, 3].transpose(0, 1)  # (P, D, 3)
        lever = p[:, :, None, :] - origin[:, None, :, :]  # (P, K, D, 3)
        rev = torch.linalg.cross(axis_w[:, None].expand_as(lever), lever, dim=-1)
        col = torch.where(
            self._prismatic[None, None, :, None], axis_w[:, None].expand_as(lever), rev
        )
        col = col * self._moves[:, index].T[None, :, :, None].to(col.dtype)
        return p, col.permute(0, 1, 3, 2)


def _kw(body: BodyModel) -> dict:
    return {"dtype": body.dtype, "device": body.device}


def rest_points_numpy(bones: BoneLengths, spine_segments: int = 5) -> dict[str, np.ndarray]:
    """Body points of the zero pose in the body frame (a small independent helper)."""
    pts = _point_parents(bones, spine_segments)
    ball_of = {j.name: j for j in ball_joints(spine_segments)}
    out: dict[str, np.ndarray] = {}

    def pos(name: str) -> np.ndarray:
        if name == "world":
            return np.zeros(3)
        if name in out:
            return out[name]
        ball, off = pts[name]
        base = pos(ball_of[ball].at) if ball != "root" else np.zeros(3)
        out[name] = base + np.asarray(off)
        return out[name]

    for p in pts:
        pos(p)
    return out
