"""The pelvis's orientation from the detector's hips.

The standard joints put the pelvis at one point, which a turn of the pelvis about the vertical
does not move, so without this term only the shoulders see the body's heading, and a turn of
the trunk (the thorax against the pelvis, the trunk-rotation exercise) is shared at random
between the root's yaw and the spine. The detector's hip line sees it: per frame the unit
direction ``u^det`` from its right hip to its left hip in the world frame
(:func:`eetorch.detect.mediapipe.hip_directions`), against the model's

    r = L (u(theta) - u^det) / sigma,    u = (H_l - H_r) / |H_l - H_r|,

a group of three with the hips' confidence and a robust loss, ``H_l``, ``H_r`` two points of
the pelvis segment ``L / 2`` to its left and right (``L`` the hip width), so ``sigma`` is in
metres at a hip. Jacobian: ``L / sigma (I - u u^T) / |v| (J_l - J_r)``, as the bone directions'
(:func:`eetorch.energy.bones.direction_residuals`). Left/right: ``Frame.extra["lr_swap"]`` reverses the detected
direction for the poses read with the sides exchanged (and, with ``mirror_depth``, reflects it
in depth: :func:`eetorch.energy.reprojection.lr_mirrored`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.bones import direction_residuals
from eetorch.energy.reprojection import depth_reflected

__all__ = ["PelvisOrientation"]


class PelvisOrientation(LeastSquaresTerm):
    """The hip-line term (see the module docstring).

    Args:
        body: the subject's body model (the hips move with its pelvis).
        sigma: noise of the direction, metres at a hip.
        robust: loss name (:data:`eetorch.energy.robust.ROBUST_LOSSES`).
        weight: factor on the term.
        width: the hip width ``L`` (m, between the hip joints' centres).
        view: ``(3,)`` the camera's optical axis in world axes, needed for a reflected reading
            (``mirror_depth``, or a frame's ``extra["lr_mirror"]``).
        mirror_depth: the exchanged reading also reflects the direction across the plane
            normal to ``view``; ``False``: reversed only.
    """

    name = "pelvis"

    def __init__(
        self, body, sigma: float = 0.08, robust: str = "huber", weight: float = 1.0,
        width: float = 0.18, view: Tensor | None = None, mirror_depth: bool = False,
    ) -> None:  # fmt: skip
        kw = {"dtype": body.dtype, "device": body.device}
        off = torch.tensor([[0.0, 0.5 * width, 0.0], [0.0, -0.5 * width, 0.0]], **kw)
        self.hips = body.local_offset_points(("pelvis", "pelvis"), off)
        self._index = torch.arange(2, device=body.device)
        self.scale = float(width) / float(sigma)
        self.robust, self.weight = robust, float(weight)
        if mirror_depth and view is None:
            raise ValueError("mirror_depth needs the camera's optical axis (view)")
        self._view = None if view is None else torch.as_tensor(view, **kw)
        self.mirror_depth = bool(mirror_depth)

    def _detected(self, frame: Frame) -> tuple[Tensor, Tensor]:
        """The detected direction ``(1, 3)`` or ``(P, 1, 3)`` and confidence, read as the
        frame's left/right says (once per frame)."""
        fk = frame.keypoints
        u, c = fk.hips, fk.hips_confidence
        ok = torch.isfinite(u).all(-1)
        u, c = torch.nan_to_num(u)[..., None, :], torch.where(ok, c, 0.0)[..., None]
        swap = frame.extra.get("lr_swap")
        if swap is not None:
            v = -u.expand(len(swap), *u.shape[-2:])
            mirror = frame.extra.get("lr_mirror", swap if self.mirror_depth else None)
            if mirror is not None:
                if self._view is None:
                    raise ValueError("a mirrored reading (lr_mirror) needs the pelvis term's view")
                v = torch.where(mirror.reshape(-1, 1, 1), depth_reflected(v, self._view), v)
            u = torch.where(swap.reshape(-1, 1, 1), v, u)
        return u, c

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        if fk is None or fk.hips is None:
            return None
        ud, c = frame.cached(self, lambda: self._detected(frame))
        H, JH = kin.points_of(self.hips, self._index, jacobian)
        v = (H[:, 0] - H[:, 1])[:, None]  # (P, 1, 3)
        dv = None if JH is None else (JH[:, 0] - JH[:, 1])[:, None]  # (P, 1, 3, D)
        r, J = direction_residuals(v, dv, ud, self.scale)
        return LeastSquares(r, J, c, self.robust, self.weight)
