"""2-D keypoints: the detector's joints against the projected model joints.

``r_j = (pi(X_j(theta) + o_j(theta)) - d_j) / sigma``, one group of two per standard joint,
with confidence ``c_j`` (the detector's visibility times the joint's reliability) and a robust
loss: near the detections ``-E/2`` is the Gaussian log-density of the detections. ``o_j`` is an
optional offset of where the detector puts joint ``j`` from the model's joint centre, fixed in
the joint's own limb frame (the frame-0 calibration of :mod:`eetorch.energy.calibration`);
without it the detections are taken at the joint centres.

Gate: a detection farther than ``gate`` (fraction of the image height) from ``gate_at`` (the
prediction's projection, :attr:`Frame.extra` ``"gate_at"`` ``(10, 2)``) counts for nothing (a
second person, a jump). ``gate_mode="person"`` gates the detected person instead of each joint,
as the particle filter's keypoint term does (``keypoints.gate_mode``): every detection counts
where the median distance of the detected torso's joints (pelvis, thorax, neck, head,
shoulders) to the prediction's is within the gate, none where it is not (without a torso
detection: each joint on its own); an arm that moves faster than the prediction then stays in
the evidence while another person's body stays out. ``gate_mode="track"`` keeps the joint gate
and lets a detection outside it count where the detected torso is within the gate (as
``person``) and the joint's detection moved by less than the gate since the frame before
(``Frame.extra["previous_uv"]`` ``(10, 2)``, NaN where that detection was not confident): a fast
arm the detector follows steadily stays in the evidence, a detection that jumps (a glitch, the
other arm) does not. Left/right: ``Frame.extra["lr_swap"]`` ``(P,)`` bool scores pose ``p``
against the detections with every left and right joint exchanged (the detector's front/back
confusion, one hypothesis of the fit).
"""

from __future__ import annotations

import torch
from torch import Tensor

from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.robust import _LR_SWAP
from eetorch.errors import ConfigError

__all__ = [
    "GATE_MODES",
    "MIRROR_DEPTH_MODES",
    "Reprojection",
    "depth_reflected",
    "lr_mirrored",
    "lr_swapped",
    "mirror_depth_mode",
    "pixel_residuals",
]

_TORSO = [0, 1, 2, 3, 4, 5]  # pelvis, thorax, neck, head, shoulders (STANDARD_JOINTS)


def lr_swapped(x: Tensor, swap: Tensor, vector: bool = True) -> Tensor:
    """Evidence of the standard joints ``x`` with left and right exchanged for the poses where
    ``swap (P,)`` is true: ``(10, k)`` or ``(P, 10, k)`` (``vector``), ``(10,)`` or ``(P, 10)``
    (not ``vector``) -> the batched shape."""
    jd = x.ndim - (2 if vector else 1)
    sw = x.index_select(jd, torch.tensor(_LR_SWAP, device=x.device))
    if jd == 0:  # one frame's evidence for every pose
        x, sw = x.unsqueeze(0), sw.unsqueeze(0)
    m = swap.reshape((-1,) + (1,) * (x.ndim - 1))
    return torch.where(m, sw, x)


def depth_reflected(x: Tensor, view: Tensor) -> Tensor:
    """Vectors ``x (..., 3)`` reflected across the plane normal to ``view (3,)`` (the camera's
    optical axis in world axes; normalised here): ``x - 2 (x . a) a``."""
    a = view.to(x) / view.norm()
    return x - 2.0 * (x @ a)[..., None] * a


def lr_mirrored(
    x: Tensor, swap: Tensor, view: Tensor | None = None, mirror: Tensor | None = None
) -> Tensor:
    """The detector's 3-D evidence of the standard joints ``x`` (``(10, 3)`` or ``(P, 10, 3)``
    vectors in world axes, e.g. joints relative to its pelvis) read with left and right
    exchanged where ``swap (P,)`` is true: :func:`lr_swapped`, and with ``view`` (``(3,)``
    the camera's optical axis in world axes) each vector then reflected across the plane
    normal to it (:func:`depth_reflected`). A detector that takes a person facing the camera for their back labels the
    sides the other way and, its 3-D being a body seen from the back, puts every limb's depth
    the other way too: exchanging the labels alone leaves a mirror image in depth.
    ``view=None``: the labels alone (:func:`lr_swapped`). ``mirror (P,)`` bool: reflect only
    these poses' readings (default: every exchanged one). Returns ``(P, 10, 3)``."""
    out = lr_swapped(x, swap)
    if view is None:
        return out
    m = swap if mirror is None else mirror
    return torch.where(m.reshape(-1, 1, 1), depth_reflected(out, view), out)


MIRROR_DEPTH_MODES: tuple[str, ...] = ("false", "true", "both")
"""``energy.mirror_depth``: the exchanged left/right reading of the detector's 3-D as labels
only, always reflected in depth too (:func:`lr_mirrored`), or both, each a hypothesis of the
online fit."""


def mirror_depth_mode(value) -> str:
    """``energy.mirror_depth`` (``false``, ``true``, ``both``; YAML's booleans read as the first
    two) as one of :data:`MIRROR_DEPTH_MODES`; anything else refused naming the setting."""
    mode = ("true" if value else "false") if isinstance(value, bool) else str(value).lower()
    if mode not in MIRROR_DEPTH_MODES:
        raise ConfigError(
            f"energy.mirror_depth={value} is invalid: must be one of {', '.join(MIRROR_DEPTH_MODES)}"
        )
    return mode


def pixel_residuals(
    camera: Camera, X: Tensor, JX: Tensor | None, detected: Tensor, sigma_px: float
) -> tuple[Tensor, Tensor | None]:
    """Residuals ``(u(X) - detected) / sigma_px`` ``(P, K, 2)`` of the projections ``u`` of
    points ``X (P, K, 3)`` against detections ``(K, 2)`` or ``(P, K, 2)``, and their Jacobian
    ``(P, K, 2, D)`` from the points' ``JX (P, K, 3, D)`` (``None``: no Jacobian)."""
    if JX is None:
        uv, J = camera.project(X), None
    else:
        uv, Ju = camera.project_and_jacobian(X)  # (P, K, 2), (P, K, 2, 3)
        J = torch.einsum("pjab,pjbd->pjad", Ju, JX) / sigma_px
    return (uv - detected) / sigma_px, J


GATE_MODES = ("joint", "person", "track")
"""The reprojection gate's modes (module docstring)."""


class Reprojection(LeastSquaresTerm):
    """The 2-D keypoint term (see the module docstring).

    Args:
        camera: the sequence camera.
        sigma: detection noise, a fraction of the image height.
        robust: loss name (:data:`eetorch.energy.robust.ROBUST_LOSSES`).
        weight: factor on the term.
        gate: gate radius as a fraction of the image height (0: off).
        min_confidence: detections below it count for nothing.
        gate_mode: ``"joint"`` (each detection against its own predicted joint),
            ``"person"`` (the detected torso against the predicted one) or ``"track"`` (the
            joint gate, opened for a detection that moved steadily; module docstring).
    """

    name = "reprojection"

    def __init__(
        self,
        camera: Camera,
        sigma: float = 0.02,
        robust: str = "huber",
        weight: float = 1.0,
        gate: float = 0.15,
        min_confidence: float = 0.0,
        gate_mode: str = "joint",
    ) -> None:
        if gate_mode not in GATE_MODES:
            raise ValueError(f"gate_mode must be one of {GATE_MODES}, got {gate_mode!r}")
        self.gate_mode = gate_mode
        self.camera = camera
        self.sigma_px = float(sigma) * float(camera.image_size[1])
        self.robust, self.weight = robust, float(weight)
        self.gate_px = float(gate) * float(camera.image_size[1])
        self.min_confidence = float(min_confidence)
        self.markers = None  # FusedKinematics of the calibrated detector points, or None

    def calibrate(self, body, theta0: Tensor, offsets: Tensor, fk0=None, X0=None) -> None:
        """Compare the detections with the standard joints moved by ``offsets (10, 3)`` (world,
        at the pose ``theta0 (1, D)``; :func:`eetorch.energy.calibration.detector_offsets`),
        fixed in the joints' limb frames."""
        from eetorch.joints import STANDARD_JOINTS

        self.markers = body.offset_points(STANDARD_JOINTS, theta0, offsets)
        self._index = torch.arange(10, device=offsets.device)

    def _detections(self, frame: Frame) -> tuple[Tensor, Tensor]:
        """The detections ``(10, 2)`` or ``(P, 10, 2)`` and confidences the term compares with:
        gated, left and right read as the frame says (computed once per frame)."""
        fk = frame.keypoints
        d, c = fk.uv, fk.confidence
        c = torch.where(torch.isfinite(d).all(-1) & (c >= self.min_confidence), c, 0.0)
        swap = frame.extra.get("lr_swap")
        prev = frame.extra.get("previous_uv")
        if swap is not None:  # each pose's reading first: its gate compares its own joints
            d, c = lr_swapped(d, swap), lr_swapped(c, swap, vector=False)
            if prev is not None:
                prev = lr_swapped(prev, swap)
        gate_at = frame.extra.get("gate_at")
        if gate_at is not None and self.gate_px > 0:
            dist = (torch.nan_to_num(d, nan=1e9) - gate_at).norm(dim=-1)  # (..., 10)
            near = dist <= self.gate_px
            if self.gate_mode != "joint":
                torso = dist[..., _TORSO].masked_fill(c[..., _TORSO] <= 0, float("nan"))
                med = torso.nanmedian(dim=-1).values  # NaN: no torso detection
                whole = (med <= self.gate_px).unsqueeze(-1).expand_as(dist)
            if self.gate_mode == "person":
                near = torch.where(torch.isnan(med).unsqueeze(-1), near, whole)
            elif self.gate_mode == "track" and prev is not None:
                moved = (torch.nan_to_num(d, nan=1e9) - torch.nan_to_num(prev, nan=-1e9)).norm(
                    dim=-1
                )
                near = near | (whole & (moved <= self.gate_px))
            c = c * near.to(c.dtype)
        return torch.nan_to_num(d), c

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        if frame.keypoints is None:
            return None
        d, c = frame.cached(self, lambda: self._detections(frame))
        X, JX = kin.X, kin.JX
        if self.markers is not None:  # the calibrated detector points
            if jacobian:
                X, JX = self.markers.points_and_jacobian(kin.theta.detach(), self._index)
            else:
                X = self.markers.points(kin.theta)
        r, J = pixel_residuals(self.camera, X, JX if jacobian else None, d, self.sigma_px)
        return LeastSquares(r, J, c, self.robust, self.weight)
