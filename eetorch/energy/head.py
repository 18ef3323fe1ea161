"""The head's orientation from the detector's face points (nose, eyes, ears).

The standard joints put the head at its centre, which a turn of the head about the neck does
not move: no other term sees a head turn. The face points do. Each is a fixed point of the head
segment, ``F_k(theta) = T_head(theta) (h + f_k)`` with ``h`` the head centre in the head's frame
and ``f_k`` the face point's offset from it (``x`` forward, ``y`` left, ``z`` up: a generic
adult face, :data:`FACE_OFFSETS`, scaled by the subject's head), and the term is their
reprojection error

``r_k = (pi(F_k(theta)) - d_k) / sigma``, one group of two per face point,

with the detector's visibility as confidence and a robust loss (the face points of a cartoon
or a turned head are less certain than the body's joints). Left/right: ``Frame.extra["lr_swap"]``
exchanges the eyes and the ears too. Gate: a face point farther than ``gate`` (fraction of the
image height) from the prediction's projected head counts for nothing.

``moves="head"`` (the default) lets the term move the neck's and the head's joint angles only
(its Jacobian is zero in every other column): a detector's face points are evidence of where
the head looks, not of the trunk's or the arms' pose. ``moves="all"`` lets it move every DOF.
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.keypoints import FACE_POINTS
from eetorch.energy.reprojection import pixel_residuals

__all__ = ["FACE_OFFSETS", "HeadOrientation"]

FACE_OFFSETS: dict[str, tuple[float, float, float]] = {
    "nose": (0.105, 0.0, -0.02),
    "l_eye": (0.085, 0.032, 0.015),
    "r_eye": (0.085, -0.032, 0.015),
    "l_ear": (-0.005, 0.075, 0.0),
    "r_ear": (-0.005, -0.075, 0.0),
}
"""Offsets (m) of the face points from the head centre in the head's frame, for a head whose
centre is 0.10 m above the top of the neck (the model's ``head`` bone); scaled by the
subject's head bone."""

_FACE_SWAP = (0, 2, 1, 4, 3)  # nose, eyes and ears with left and right exchanged
_HEAD = 3  # the head in the standard joints


class HeadOrientation(LeastSquaresTerm):
    """The face-point term (see the module docstring).

    Args:
        body: the subject's body model (the face moves with its head).
        camera: the sequence camera.
        sigma: detection noise of the face points, a fraction of the image height.
        robust: loss name (:data:`eetorch.energy.robust.ROBUST_LOSSES`).
        weight: factor on the term.
        gate: gate radius about the predicted head, a fraction of the image height (0: off).
        head: the subject's head bone (m; neck top to head centre), which scales the face.
        moves: ``"head"`` (the neck's and head's DOFs only) or ``"all"``.
    """

    name = "head"

    def __init__(
        self,
        body,
        camera: Camera,
        sigma: float = 0.02,
        robust: str = "huber",
        weight: float = 1.0,
        gate: float = 0.15,
        head: float = 0.10,
        moves: str = "head",
    ) -> None:
        if moves not in ("head", "all"):
            raise ValueError(f"moves must be 'head' or 'all', got {moves!r}")
        self.camera = camera
        self.sigma_px = float(sigma) * float(camera.image_size[1])
        self.robust, self.weight = robust, float(weight)
        self.gate_px = float(gate) * float(camera.image_size[1])
        kw = {"dtype": body.dtype, "device": body.device}
        off = torch.tensor([FACE_OFFSETS[n] for n in FACE_POINTS], **kw) * (float(head) / 0.10)
        self.face = body.local_offset_points(("head",) * len(FACE_POINTS), off)
        self._index = torch.arange(len(FACE_POINTS), device=body.device)
        self._mask = None
        if moves == "head":
            m = [n.startswith(("neck_", "head_")) for n in body.dof_names]
            self._mask = torch.tensor(m, **kw)

    def points(self, theta: Tensor) -> Tensor:
        """The model's face points ``(P, 5, 3)`` of poses ``theta (P, D)`` (world)."""
        return self.face.points(theta)

    def _detections(self, frame: Frame) -> tuple[Tensor, Tensor]:
        """The face points ``(5, 2)`` or ``(P, 5, 2)`` and confidences, gated, left and right
        read as the frame says (once per frame)."""
        fk = frame.keypoints
        d, c = fk.face, fk.face_confidence
        c = torch.where(torch.isfinite(d).all(-1), c, 0.0)
        gate_at = frame.extra.get("gate_at")
        if gate_at is not None and self.gate_px > 0:
            head = gate_at[..., _HEAD : _HEAD + 1, :]  # (1, 2) or (P, 1, 2)
            near = (torch.nan_to_num(d, nan=1e9) - head).norm(dim=-1) <= self.gate_px
            c = c * near.to(c.dtype)
        d = torch.nan_to_num(d)
        swap = frame.extra.get("lr_swap")
        if swap is not None:
            idx = torch.tensor(_FACE_SWAP, device=d.device)
            jd = d.ndim - 2
            ds, cs = d.index_select(jd, idx), c.index_select(jd, idx)
            if jd == 0:
                d, c, ds, cs = d[None], c[None], ds[None], cs[None]
            m = swap.reshape(-1, 1)
            d, c = torch.where(m[..., None], ds, d), torch.where(m, cs, c)
        return d, c

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        if fk is None or fk.face is None:
            return None
        d, c = frame.cached(self, lambda: self._detections(frame))
        X, JX = kin.points_of(self.face, self._index, jacobian)
        r, J = pixel_residuals(self.camera, X, JX, d, self.sigma_px)
        if J is not None and self._mask is not None:
            J = J * self._mask
        return LeastSquares(r, J, c, self.robust, self.weight)
