"""A fused forward-kinematics kernel for the upper-body tree (the fast path).

pytorch-kinematics composes one 4x4 transform per URDF frame, level by level (65 frames,
42 levels for the default tree). Here each ball joint's rotation is built directly from
its one to three axis angles (Rodrigues' formula for all D axes at once), and the tree
is walked over ball joints only (22 for the default tree), with 3x3 rotations and
translations kept apart. The same pass yields every DOF's world axis and origin, hence
the geometric Jacobian. It is plain differentiable torch code; tests check it against
the pytorch-kinematics chain it replaces, which stays selectable (``fk_backend``).

Two walks compute the same transforms (``FusedKinematics(..., walk=...)``):

* ``"levels"`` (default): every ball joint is split into chunks of at most three axes; the
  local rotation and translation of all chunks come from one batched Rodrigues evaluation and
  two batched 3x3 products, and the tree is then walked one *depth level* at a time (11 levels
  for the default tree, the chunks of a level in one batched product). About half the tensor
  operations of the per-ball walk, which is what costs time for small batches (the
  end-effector tracker's IK calls it a dozen times per frame for 25 particles).
* ``"balls"``: the straightforward walk, ball joint by ball joint and axis by axis.
"""

from __future__ import annotations

import torch
from torch import Tensor


def _skew(a: Tensor) -> Tensor:
    """(D, 3) -> (D, 3, 3) cross-product matrices."""
    z = torch.zeros_like(a[:, 0])
    return torch.stack(
        [
            torch.stack([z, -a[:, 2], a[:, 1]], -1),
            torch.stack([a[:, 2], z, -a[:, 0]], -1),
            torch.stack([-a[:, 1], a[:, 0], z], -1),
        ],
        -2,
    )


class FusedKinematics:
    """Forward kinematics and Jacobian of a tree of ball joints.

    Args:
        balls: per ball joint, ``(parent ball index or -1, offset (3,) of its origin in
            the parent ball's frame, list of DOF indices)``, parents before children.
        axes: ``(D, 3)`` unit axes in the ball frames.
        prismatic: ``(D,)`` bool.
        point_ball: ``(J,)`` ball index carrying each body point.
        point_offset: ``(J, 3)`` offset of each point in its ball's frame.
        moves: ``(D, J)`` bool, DOF moves point.
        walk: ``"levels"`` (batched over the chunks of each tree depth) or ``"balls"`` (one ball
            joint at a time); same results up to rounding. May be changed after construction.
    """

    def __init__(self, balls, axes, prismatic, point_ball, point_offset, moves, walk="levels"):
        self.balls = balls
        self.axes = axes
        self.prismatic = prismatic
        self.point_ball = point_ball
        self.point_offset = point_offset
        self.moves = moves
        self._K = _skew(axes)
        self._K2 = self._K @ self._K
        self._dof_ball = torch.empty(axes.shape[0], dtype=torch.long, device=axes.device)
        for b, (_, _, dofs) in enumerate(balls):
            self._dof_ball[dofs] = b
        self.walk = walk
        self._build_levels()

    def to(self, device=None, dtype=None) -> FusedKinematics:
        f = lambda x: x.to(device=device, dtype=dtype) if x.is_floating_point() else x.to(device)  # noqa: E731
        balls = [(p, f(o), d) for p, o, d in self.balls]
        return FusedKinematics(
            balls,
            f(self.axes),
            f(self.prismatic),
            f(self.point_ball),
            f(self.point_offset),
            f(self.moves),
            walk=self.walk,
        )

    @property
    def walk(self) -> str:
        """``"levels"`` or ``"balls"`` (see the module docstring)."""
        return self._walk_name

    @walk.setter
    def walk(self, value: str) -> None:
        if value not in ("levels", "balls"):
            raise ValueError(f"walk must be 'levels' or 'balls', got {value!r}")
        self._walk_name = value

    def _build_levels(self) -> None:
        """Chunk tables of the level walk (built once)."""
        dev, dt = self.axes.device, self.axes.dtype
        D = self.axes.shape[0]
        prism = self.prismatic.tolist()
        # chunks of <= 3 axes: (parent chunk or -1, offset, dofs); a ball's first chunk carries
        # its offset, the others hang off the previous chunk with a zero offset
        chunks: list[tuple[int, Tensor, list[int]]] = []
        last_chunk: list[int] = []
        for parent, offset, dofs in self.balls:
            par = -1 if parent < 0 else last_chunk[parent]
            off = offset
            for i in range(0, max(len(dofs), 1), 3):
                chunks.append((par, off, list(dofs[i : i + 3])))
                par, off = len(chunks) - 1, torch.zeros_like(offset)
            last_chunk.append(len(chunks) - 1)
        depth: list[int] = []
        for par, _, _ in chunks:
            depth.append(0 if par < 0 else depth[par] + 1)
        order = sorted(range(len(chunks)), key=lambda c: (depth[c], c))  # levels contiguous
        new = {c: i for i, c in enumerate(order)}
        C = len(chunks)
        slot_dof = torch.zeros(C, 3, dtype=torch.long)
        real = torch.zeros(C, 3, dtype=torch.bool)
        is_prism = torch.zeros(C, 3, dtype=torch.bool)
        offsets = torch.zeros(C, 3, dtype=dt, device=dev)
        dof_slot = [0] * D
        for c in order:
            i = new[c]
            _, off, dofs = chunks[c]
            offsets[i] = off
            for k, d in enumerate(dofs):
                slot_dof[i, k], real[i, k], is_prism[i, k] = d, True, bool(prism[d])
                dof_slot[d] = 3 * i + k
        rot = (real & ~is_prism).to(dev)
        ax = self.axes[slot_dof.to(dev)] * real.to(dev, dt)[..., None]  # (C, 3, 3): slot, xyz
        K = _skew(ax.reshape(-1, 3)) * rot.reshape(-1).to(dt)[:, None, None]  # identity if not
        self._lv_slot_dof = slot_dof.reshape(-1).to(dev)
        self._lv_K = K
        self._lv_K2 = K @ K
        self._lv_axes = ax
        self._lv_prism = (is_prism & real).to(dev, dt)  # (C, 3)
        self._lv_offsets = offsets
        self._lv_dof_slot = torch.tensor(dof_slot, dtype=torch.long, device=dev)
        self._lv_ball = torch.tensor([new[c] for c in last_chunk], dtype=torch.long, device=dev)
        levels = []  # (start, end, parent gather): None = same layout, "bcast" = one parent
        for lvl in range(max(depth) + 1):
            members = [new[c] for c in order if depth[c] == lvl]
            start, end = members[0], members[-1] + 1
            if lvl == 0:
                levels.append((start, end, None))
                continue
            pstart = levels[-1][0]
            par = [new[chunks[order[i]][0]] - pstart for i in range(start, end)]
            prev_n = levels[-1][1] - levels[-1][0]
            if prev_n == 1:
                gather = "bcast"
            elif par == list(range(prev_n)) and end - start == prev_n:
                gather = None
            else:
                gather = torch.tensor(par, dtype=torch.long, device=dev)
            levels.append((start, end, gather))
        self._levels = levels

    def _walk(self, theta: Tensor):
        """World rotation (P, B, 3, 3), origin (P, B, 3) of every ball; world axis (P, D, 3)."""
        if self._walk_name == "levels":
            return self._walk_levels(theta)
        return self._walk_balls(theta)

    def _walk_levels(self, theta: Tensor):
        P = theta.shape[0]
        C = self._lv_offsets.shape[0]
        th = theta.index_select(1, self._lv_slot_dof)  # (P, 3C)
        s, c = torch.sin(th)[..., None, None], torch.cos(th)[..., None, None]
        eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
        R = (eye + s * self._lv_K + (1 - c) * self._lv_K2).view(P, C, 3, 3, 3)
        R1, R2, R3 = R.unbind(2)
        pre2 = R1 @ R2
        rloc = pre2 @ R3  # (P, C, 3, 3) local rotation of each chunk
        a = self._lv_axes  # (C, 3, 3)
        # axis of each slot in the chunk's parent frame: a0, R1 a1, R1 R2 a2
        u = torch.stack(
            [
                a[:, 0].expand(P, C, 3),
                (R1 @ a[:, 1, :, None])[..., 0],
                (pre2 @ a[:, 2, :, None])[..., 0],
            ],
            2,
        )  # (P, C, 3, 3)
        shift = (u * (th.view(P, C, 3) * self._lv_prism)[..., None]).sum(2) + self._lv_offsets
        Ws, os, Wps = [], [], []
        W_prev = o_prev = None
        for start, end, gather in self._levels:
            if W_prev is None:
                W, o = rloc[:, start:end], shift[:, start:end]
                Wp = eye.expand(P, end - start, 3, 3)
            else:
                if gather is None:
                    Wp, op = W_prev, o_prev
                elif isinstance(gather, str):
                    Wp = W_prev.expand(P, end - start, 3, 3)
                    op = o_prev.expand(P, end - start, 3)
                else:
                    Wp, op = W_prev.index_select(1, gather), o_prev.index_select(1, gather)
                o = op + (Wp @ shift[:, start:end, :, None])[..., 0]
                W = Wp @ rloc[:, start:end]
            Ws.append(W)
            os.append(o)
            Wps.append(Wp)
            W_prev, o_prev = W, o
        W_all, o_all, Wpar = torch.cat(Ws, 1), torch.cat(os, 1), torch.cat(Wps, 1)
        axis_w = (Wpar[:, :, None] @ u[..., None])[..., 0].reshape(P, 3 * C, 3)
        b = self._lv_ball
        return W_all[:, b], o_all[:, b], axis_w[:, self._lv_dof_slot]

    def _walk_balls(self, theta: Tensor):
        P = theta.shape[0]
        s, c = torch.sin(theta), torch.cos(theta)
        eye = torch.eye(3, dtype=theta.dtype, device=theta.device)
        Rd = eye + s[..., None, None] * self._K + (1 - c)[..., None, None] * self._K2  # (P,D,3,3)
        Rd = torch.where(self.prismatic[None, :, None, None], eye, Rd)
        rots: list[Tensor] = []
        origins: list[Tensor] = []
        axis_w: list[Tensor | None] = [None] * theta.shape[1]
        for parent, offset, dofs in self.balls:
            if parent < 0:
                W = eye.expand(P, 3, 3)
                o = offset.expand(P, 3)
            else:
                W = rots[parent]
                o = origins[parent] + W @ offset
            for d in dofs:
                axis_w[d] = W @ self.axes[d]
                if bool(self.prismatic[d]):
                    o = o + axis_w[d] * theta[:, d : d + 1]
                else:
                    W = W @ Rd[:, d]
            rots.append(W)
            origins.append(o)
        return torch.stack(rots, 1), torch.stack(origins, 1), torch.stack(axis_w, 1)

    def points(self, theta: Tensor) -> Tensor:
        """Body points ``(P, J, 3)``."""
        R, o, _ = self._walk(theta)
        Rb = R[:, self.point_ball]
        return o[:, self.point_ball] + (Rb @ self.point_offset[..., None])[..., 0]

    def points_and_jacobian(self, theta: Tensor, index: Tensor) -> tuple[Tensor, Tensor]:
        """Points ``(P, K, 3)`` and geometric Jacobian ``(P, K, 3, D)`` of points ``index``."""
        R, o, a = self._walk(theta)
        pb = self.point_ball[index]
        p = o[:, pb] + (R[:, pb] @ self.point_offset[index][..., None])[..., 0]
        origin = o[:, self._dof_ball]  # (P, D, 3): a DOF's axis passes through its ball's origin
        lever = p[:, :, None, :] - origin[:, None, :, :]  # (P, K, D, 3)
        ax = a[:, None].expand_as(lever)
        col = torch.where(
            self.prismatic[None, None, :, None], ax, torch.linalg.cross(ax, lever, dim=-1)
        )
        col = col * self.moves[:, index].T[None, :, :, None].to(col.dtype)
        return p, col.permute(0, 1, 3, 2)
