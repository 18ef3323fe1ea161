"""The detector's 3-D pose shape as bone directions.

A learnt 3-D detector (MediaPipe's world landmarks) knows which way a limb points in depth,
which the image hardly tells, but its size changes from frame to frame: its directions are
reliable, its lengths are not. Per bone ``b = (a -> e)`` of :data:`BONES`,

    r_b = L_b (u_b(theta) - u_b^det) / sigma,    u = (X_e - X_a) / |X_e - X_a|,

a group of three, ``L_b`` the bone's length in the initial pose (so ``sigma`` is in metres at
the bone's end; the trunk's bones and the arms' have their own), ``u^det`` the detector's direction (world axes), confidence the smaller of the
two joints' 2-D confidences. Jacobian: ``L_b / sigma (I - u u^T) / |v| (J_e - J_a)``.
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.reprojection import lr_swapped
from eetorch.joints import STANDARD_JOINTS

__all__ = ["BONES", "BoneDirections"]

BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "thorax"),
    ("thorax", "head"),
    ("thorax", "l_shoulder"),
    ("thorax", "r_shoulder"),
    ("l_shoulder", "l_elbow"),
    ("r_shoulder", "r_elbow"),
    ("l_elbow", "l_wrist"),
    ("r_elbow", "r_wrist"),
)
"""The bones whose directions the term compares (standard joints; the neck, an approximation
of the detector's, is left out: thorax -> head spans it)."""

_A = [STANDARD_JOINTS.index(a) for a, _ in BONES]
_E = [STANDARD_JOINTS.index(e) for _, e in BONES]


class BoneDirections(LeastSquaresTerm):
    """The 3-D shape term (see the module docstring).

    Args:
        lengths: ``(B,)`` the bones' lengths (metres), e.g. :func:`bone_lengths` of the
            initial pose.
        sigma: noise of a direction, metres at the bone's end (the trunk's bones: pelvis ->
            thorax, thorax -> head, the clavicles).
        robust, weight: loss and factor.
        sigma_arms: the same for the upper arms and forearms (default ``sigma``): a learnt
            detector's trunk orientation is far more reliable than its forearms' depth.
    """

    name = "bones"

    def __init__(
        self,
        lengths: Tensor,
        sigma: float = 0.08,
        robust: str = "huber",
        weight: float = 1.0,
        sigma_arms: float | None = None,
    ) -> None:
        self.lengths = lengths
        arms = torch.tensor(["shoulder" in a or "elbow" in a for a, _ in BONES])
        s_arm = float(sigma if sigma_arms is None else sigma_arms)
        self.sigma = torch.where(arms, s_arm, float(sigma)).to(lengths)  # (B,)
        self.robust, self.weight = robust, float(weight)

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        if fk is None or fk.world is None:
            return None
        W, conf = fk.world, fk.confidence
        swap = frame.extra.get("lr_swap")
        if swap is not None:
            W, conf = lr_swapped(W, swap), lr_swapped(conf, swap, vector=False)
        vd = W[..., _E, :] - W[..., _A, :]  # (B, 3) or (P, B, 3)
        nd = vd.norm(dim=-1, keepdim=True)
        ok = torch.isfinite(vd).all(-1) & (nd[..., 0] > 1e-6)
        ud = torch.nan_to_num(vd / nd.clamp_min(1e-9))
        c = torch.minimum(conf[..., _A], conf[..., _E])
        c = torch.where(ok, torch.nan_to_num(c), 0.0)
        v = kin.X[:, _E] - kin.X[:, _A]  # (P, B, 3)
        n = v.norm(dim=-1, keepdim=True).clamp_min(1e-9)
        u = v / n
        scale = (self.lengths / self.sigma)[:, None]  # (B, 1)
        r = scale * (u - ud)
        J = None
        if jacobian:
            proj = torch.eye(3, dtype=u.dtype, device=u.device) - u[..., :, None] * u[..., None, :]
            dv = kin.JX[:, _E] - kin.JX[:, _A]  # (P, B, 3, D)
            J = (scale / n)[..., None] * (proj @ dv)
        return LeastSquares(r, J, c, self.robust, self.weight)


def bone_lengths(joints: Tensor) -> Tensor:
    """Lengths ``(..., B)`` of :data:`BONES` in standard joints ``(..., 10, 3)``."""
    return (joints[..., _E, :] - joints[..., _A, :]).norm(dim=-1)
