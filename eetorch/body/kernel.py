"""A fused forward-kinematics kernel for the upper-body tree (the fast path).

pytorch-kinematics composes one 4x4 transform per URDF frame, level by level (65 frames,
42 levels for the default tree). Here each ball joint's rotation is built directly from
its one to three axis angles (Rodrigues' formula for all D axes at once), and the tree
is walked over ball joints only (22 for the default tree), with 3x3 rotations and
translations kept apart. The same pass yields every DOF's world axis and origin, hence
the geometric Jacobian. It is plain differentiable torch code; tests check it against
the pytorch-kinematics chain it replaces, which stays selectable (``fk_backend``).

Two walks compute the same transforms (``FusedKinematics(..., walk=...)``):

* ``"levels"`` (default): every ball joint is split into chunks of at most three axes; all
  tensors are laid out *components first*, ``(3, 3, C, P)`` for the rotations of ``C`` chunks,
  so that a batch of 3x3 products is a handful of elementwise operations on contiguous
  ``P``-vectors instead of a batched matrix multiply over tiny matrices (which is several
  times slower on a CPU). The local rotations and translations of all chunks come from one
  Rodrigues evaluation; the tree is then walked one depth level at a time (11 levels for the
  default tree, all chunks of a level at once).
* ``"balls"``: the straightforward walk, ball joint by ball joint and axis by axis, with
  batched 3x3 matrix products (the original kernel).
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


def _mm(A: Tensor, B: Tensor) -> Tensor:
    """Products of 3x3 matrices laid out ``(3, 3, ...)``: ``(3, 3, ...) x (3, 3, ...)``."""
    return (A.unsqueeze(2) * B.unsqueeze(0)).sum(1)


def _mv(A: Tensor, v: Tensor) -> Tensor:
    """``(3, 3, ...) x (3, ...)`` matrix-vector products."""
    return (A * v.unsqueeze(0)).sum(1)


def _cross(a: Tensor, b: Tensor) -> Tensor:
    """Cross products of vectors laid out ``(3, ...)``."""
    return torch.stack(
        [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    )


WALKS = ("levels", "balls")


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
        walk: ``"levels"`` (components-first, one depth level at a time) or ``"balls"`` (one
            ball joint at a time); the same results up to rounding. The attribute may be
            changed after construction.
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
        if value not in WALKS:
            raise ValueError(f"walk must be one of {WALKS}, got {value!r}")
        self._walk_name = value

    def points(self, theta: Tensor) -> Tensor:
        """Body points ``(P, J, 3)``."""
        if self._walk_name == "levels":
            o, R, _ = self._walk_levels(theta)
            pts = o[:, self._lv_point] + _mv(R[:, :, self._lv_point], self._lv_point_off)
            return pts.permute(2, 1, 0).contiguous()
        return self._points_balls(theta)

    def points_and_jacobian(self, theta: Tensor, index: Tensor) -> tuple[Tensor, Tensor]:
        """Points ``(P, K, 3)`` and geometric Jacobian ``(P, K, 3, D)`` of points ``index``."""
        if self._walk_name == "balls":
            return self._points_and_jacobian_balls(theta, index)
        return self.points_and_jacobian_from(self._walk_levels(theta), index)

    def shares_walk(self, other: FusedKinematics) -> bool:
        """Whether ``other``'s level walk (:meth:`walk_state`) serves this kernel too: the same
        tree and axes (e.g. :meth:`BodyModel.local_offset_points` of the same body), only the
        points differ."""
        return (
            self._walk_name == "levels"
            and other._walk_name == "levels"
            and (self.balls is other.balls and self.axes is other.axes or self is other)
        )

    def walk_state(self, theta: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """The level walk of ``theta (P, D)`` (origins, rotations, DOF axes; see
        :meth:`points_and_jacobian_from`), to compute several point sets from one walk."""
        if self._walk_name != "levels":
            raise ValueError("walk_state needs the level walk")
        return self._walk_levels(theta)

    def points_and_jacobian_from(
        self, state: tuple[Tensor, Tensor, Tensor], index: Tensor
    ) -> tuple[Tensor, Tensor]:
        """:meth:`points_and_jacobian` of points ``index`` from a :meth:`walk_state` of this
        kernel or of one it :meth:`shares_walk` with."""
        o, R, axis = state  # (3, C, P), (3, 3, C, P), (3, D, P)
        ch = self._lv_point[index]
        p = o[:, ch] + _mv(R[:, :, ch], self._lv_point_off[:, index])  # (3, K, P)
        origin = o[:, self._lv_dof_chunk]  # (3, D, P): through the DOF's ball joint's origin
        lever = p.unsqueeze(2) - origin.unsqueeze(1)  # (3, K, D, P)
        # revolute: axis x lever; prismatic: the axis itself
        col = _cross((axis * self._lv_revolute).unsqueeze(1), lever)
        col = (col + (axis * self._lv_prismatic).unsqueeze(1)) * self._lv_moves[:, index]
        return p.permute(2, 1, 0).contiguous(), col.permute(3, 1, 0, 2).contiguous()

    # ------------------------------------------------------------------ the level walk
    def _build_levels(self) -> None:
        """Chunk and level tables of the level walk (built once)."""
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
        dof_chunk = [0] * D
        for c in order:
            i = new[c]
            _, off, dofs = chunks[c]
            offsets[i] = off
            for k, d in enumerate(dofs):
                slot_dof[i, k], real[i, k], is_prism[i, k] = d, True, bool(prism[d])
        # a DOF's axis passes through the origin of its ball joint (after all its translations)
        for b, (_, _, dofs) in enumerate(self.balls):
            for d in dofs:
                dof_chunk[d] = new[last_chunk[b]]
        rot = (real & ~is_prism).to(dev)
        ax = self.axes[slot_dof.to(dev)] * real.to(dev, dt)[..., None]  # (C, 3 slots, 3)
        K = _skew(ax.reshape(-1, 3)) * rot.reshape(-1).to(dt)[:, None, None]  # 0: identity
        # components first: (3, 3, 3C, 1) for the slots' Rodrigues terms
        self._lv_slot_dof = slot_dof.reshape(-1).to(dev)
        self._lv_K = K.permute(1, 2, 0).unsqueeze(-1).contiguous()
        self._lv_K2 = (K @ K).permute(1, 2, 0).unsqueeze(-1).contiguous()
        self._lv_axes = ax.permute(1, 2, 0).unsqueeze(-1).contiguous()  # (3 slots, 3, C, 1)
        self._lv_prism = (is_prism & real).to(dev, dt).unsqueeze(-1)  # (C, 3 slots, 1)
        self._lv_offsets = offsets.T.contiguous().unsqueeze(-1)  # (3, C, 1)
        self._lv_affine_row = torch.zeros(1, 4, 1, 1, dtype=dt, device=dev)  # (0 0 0 1)
        self._lv_affine_row[0, 3] = 1.0
        self._lv_dof_chunk = torch.tensor(dof_chunk, dtype=torch.long, device=dev)
        # world axis of DOF d is the (slot) axis of its chunk rotated by the chunk's parent
        dof_slot = [0] * D
        for i in range(C):
            for k in range(3):
                if real[i, k]:
                    dof_slot[int(slot_dof[i, k])] = 3 * i + k
        self._lv_dof_slot = torch.tensor(dof_slot, dtype=torch.long, device=dev)
        ball_chunk = [new[c] for c in last_chunk]
        self._lv_point = torch.tensor(
            [ball_chunk[int(b)] for b in self.point_ball], dtype=torch.long, device=dev
        )
        self._lv_point_off = self.point_offset.T.contiguous().unsqueeze(-1)  # (3, J, 1)
        self._lv_prismatic = self.prismatic.to(dt).view(1, -1, 1)  # (1, D, 1)
        self._lv_revolute = 1.0 - self._lv_prismatic
        self._lv_moves = self.moves.T.to(dt).unsqueeze(0).unsqueeze(-1)  # (1, J, D, 1)
        levels = []  # (start, end, parent gather): None same layout, "bcast" a single parent
        for lvl in range(max(depth) + 1):
            members = [new[c] for c in order if depth[c] == lvl]
            start, end = members[0], members[-1] + 1
            if lvl == 0:
                levels.append((start, end, None))
                continue
            pstart, pend = levels[-1][0], levels[-1][1]
            par = [new[chunks[order[i]][0]] - pstart for i in range(start, end)]
            if pend - pstart == 1:
                gather = "bcast"
            elif par == list(range(pend - pstart)):
                gather = None
            else:
                gather = torch.tensor(par, dtype=torch.long, device=dev)
            levels.append((start, end, gather))
        self._levels = levels

    def _walk_levels(self, theta: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """World origins ``(3, C, P)``, rotations ``(3, 3, C, P)`` of every chunk and world
        axes ``(3, D, P)`` of every DOF, components first."""
        P = theta.shape[0]
        C = self._lv_offsets.shape[1]
        th = theta.index_select(1, self._lv_slot_dof).T.contiguous()  # (3C, P)
        eye = torch.eye(3, dtype=theta.dtype, device=theta.device).view(3, 3, 1, 1)
        R = eye + torch.sin(th) * self._lv_K + (1 - torch.cos(th)) * self._lv_K2  # (3, 3, 3C, P)
        R = R.view(3, 3, C, 3, P)
        R1, R2, R3 = R[:, :, :, 0], R[:, :, :, 1], R[:, :, :, 2]
        pre2 = _mm(R1, R2)
        rloc = _mm(pre2, R3)  # (3, 3, C, P) local rotation of every chunk
        a = self._lv_axes  # (3 slots, 3, C, 1)
        # the slots' axes in the chunk's parent frame: a0, R1 a1, R1 R2 a2  -> (3, C, 3 slots, P)
        u = torch.stack([a[0].expand(3, C, P), _mv(R1, a[1]), _mv(pre2, a[2])], 2)
        shift = (u * (th.view(C, 3, P) * self._lv_prism)).sum(2)
        shift = shift + self._lv_offsets  # (3, C, P) origin of each chunk in its parent frame
        # each chunk's local transform as one affine (3, 4, C, P), translation the 4th column;
        # (4, 4, C, P) with the row (0 0 0 1) to compose: a level is then one product whose
        # sum runs over the rotation's three terms and then the parent's origin, the same
        # operations in the same order as rotating and translating apart (bit for bit)
        loc = torch.cat([rloc, shift.unsqueeze(1)], 1)
        loc4 = torch.cat([loc, self._lv_affine_row.expand(1, 4, C, P)], 0)
        As, Wps = [], []
        A_prev = None
        for start, end, gather in self._levels:
            n = end - start
            if A_prev is None:  # the root level hangs off the world
                A = loc[:, :, start:end]
                Wps.append(eye.expand(3, 3, n, P))
            else:
                if gather is None:
                    Ap = A_prev
                elif isinstance(gather, str):
                    Ap = A_prev.expand(3, 4, n, P)
                else:
                    Ap = A_prev[:, :, gather]
                A = (Ap.unsqueeze(2) * loc4[:, :, start:end].unsqueeze(0)).sum(1)
                Wps.append(Ap[:, :3])
            As.append(A)
            A_prev = A
        A_all, Wpar = torch.cat(As, 2), torch.cat(Wps, 2)  # (3, 4, C, P), (3, 3, C, P)
        axis = _mv(Wpar.unsqueeze(3), u).reshape(3, 3 * C, P)  # (3, 3C, P), chunk-major
        return A_all[:, 3], A_all[:, :3], axis[:, self._lv_dof_slot]

    # ------------------------------------------------------------------ the ball walk
    def _walk(self, theta: Tensor):
        """World rotation (P, B, 3, 3), origin (P, B, 3) of every ball; world axis (P, D, 3)."""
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

    def _points_balls(self, theta: Tensor) -> Tensor:
        R, o, _ = self._walk(theta)
        Rb = R[:, self.point_ball]
        return o[:, self.point_ball] + (Rb @ self.point_offset[..., None])[..., 0]

    def _points_and_jacobian_balls(self, theta: Tensor, index: Tensor) -> tuple[Tensor, Tensor]:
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
