"""A fused forward-kinematics kernel for the upper-body tree (the fast path).

pytorch-kinematics composes one 4x4 transform per URDF frame, level by level (65 frames,
42 levels for the default tree). Here each ball joint's rotation is built directly from
its one to three axis angles (Rodrigues' formula for all D axes at once), and the tree
is walked over ball joints only (22 for the default tree), with 3x3 rotations and
translations kept apart. The same pass yields every DOF's world axis and origin, hence
the geometric Jacobian. It is plain differentiable torch code; tests check it against
the pytorch-kinematics chain it replaces, which stays selectable (``fk_backend``).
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
    """

    def __init__(self, balls, axes, prismatic, point_ball, point_offset, moves):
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
        )

    def _walk(self, theta: Tensor):
        """World rotation (P, B, 3, 3), origin (P, B, 3) of every ball; world axis of every DOF."""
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
