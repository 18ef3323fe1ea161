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

import math

import torch
from kornia.geometry.conversions import axis_angle_to_rotation_matrix
from torch import Tensor

from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.reprojection import lr_mirrored, lr_swapped
from eetorch.joints import STANDARD_BONES, STANDARD_JOINTS

__all__ = ["BONES", "MAX_TRUNK_TILT_DEG", "BoneDirections", "direction_residuals"]

BONES: tuple[tuple[str, str], ...] = (
    STANDARD_BONES[0],
    ("thorax", "head"),
    *(b for b in STANDARD_BONES[1:] if "neck" not in b),
)
"""The bones whose directions the term compares: :data:`eetorch.joints.STANDARD_BONES` with
thorax -> head in place of the neck's two (the neck, an approximation of the detector's, is
left out)."""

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
        max_turn: degrees; frame 0's correction (:meth:`calibrate`) holds while the detector's
            trunk has turned by less than this from frame 0's.
        pose_gate: degrees (0: off); the correction of a bone is scaled down, from all of it
            where the bone's detected direction in the detector's trunk axes is frame 0's to
            none where it is ``pose_gate`` away: the detector's error is a bias of the pose
            it was measured in, not of every pose.
        sigma_trunk_depth: the trunk bones' noise along the camera's optical axis ``view``
            (metres at the bone's end; ``None``: ``sigma``, isotropic). A single camera sees
            the trunk's forward tilt only in depth, where a learnt detector's trunk follows
            its arms' errors; across the view ``sigma`` holds. The residual is then
            ``L_b W (u_b - u_b^det)``, ``W = (I - d d^T) / sigma + d d^T / sigma_trunk_depth``.
        view: ``(3,)`` the camera's optical axis in world axes (needed with
            ``sigma_trunk_depth``).
        arms_in_trunk: compare the upper arms' and forearms' directions in the trunk's axes
            (:func:`torso_frame`): the detector's arm direction in its own trunk axes, put into
            the pose's current trunk axes (held fixed within a step, as a target), so that an
            arm the detector reads wrong in depth pulls on the arm's joints and not on the
            trunk's (issue 28: no coupling of the arms' errors into the trunk).
        calibrate_trunk: frame 0's depth tilt of the detector's trunk undone (needs ``view``).
        mirror_depth: the left/right-exchanged reading (``Frame.extra["lr_swap"]``) also
            reflects the detector's directions in depth, across the plane normal to ``view``
            (:func:`eetorch.energy.reprojection.lr_mirrored`: a detector that read the back for
            the front); ``False``: the labels alone. Either way a frame's
            ``extra["lr_mirror"]`` (``(P,)`` bool, the online fit's reading per hypothesis) says per
            pose which readings are reflected (needs ``view``).
    """

    name = "bones"

    def __init__(
        self,
        lengths: Tensor,
        sigma: float = 0.08,
        robust: str = "huber",
        weight: float = 1.0,
        sigma_arms: float | None = None,
        max_turn: float = 45.0,
        pose_gate: float = 0.0,
        sigma_trunk_depth: float | None = None,
        view: Tensor | None = None,
        arms_in_trunk: bool = False,
        calibrate_trunk: bool = False,
        mirror_depth: bool = False,
    ) -> None:
        self.lengths = lengths
        arms = torch.tensor(["shoulder" in a or "elbow" in a for a, _ in BONES])
        self._arms = arms
        s_arm = float(sigma if sigma_arms is None else sigma_arms)
        self.sigma = torch.where(arms, s_arm, float(sigma)).to(lengths)  # (B,)
        self.robust, self.weight = robust, float(weight)
        self.correction: Tensor | None = None  # (B, 3, 3): frame 0's rotation of each direction
        self.max_turn = float(max_turn)  # degrees: the correction holds near frame 0's view
        self.pose_gate = float(pose_gate)
        self.arms_in_trunk = bool(arms_in_trunk)
        self._trunk_key = object()  # the frame's cache key of the detector's trunk axes
        self.weights: Tensor | None = None  # (B, 3, 3): W of each bone (sigma_trunk_depth)
        if calibrate_trunk and view is None:
            raise ValueError("calibrate_trunk needs the camera's optical axis (view)")
        self.calibrate_trunk = bool(calibrate_trunk)
        self._view = None if view is None else _unit(torch.as_tensor(view).to(lengths))
        if mirror_depth and view is None:
            raise ValueError("mirror_depth needs the camera's optical axis (view)")
        self.mirror_depth = bool(mirror_depth)  # every exchanged reading reflected in depth
        self.trunk_tilt: Tensor | None = None  # (3, 3): frame 0's depth tilt of the trunk, undone
        if sigma_trunk_depth is not None:
            if view is None:
                raise ValueError("sigma_trunk_depth needs the camera's optical axis (view)")
            d = self._view
            dd = d[:, None] * d[None, :]
            eye = torch.eye(3, dtype=lengths.dtype, device=lengths.device)
            trunk = (eye - dd) / float(sigma) + dd / float(sigma_trunk_depth)
            W = (eye / self.sigma[:, None, None]).clone()
            W[~arms] = trunk
            self.weights = W

    def calibrate(self, body, theta0: Tensor, offsets: Tensor, fk0=None, X0: Tensor | None = None):
        """Frame 0's rotation of each detected direction onto the true one (where the first
        pose is known), for the upper arms and forearms (a corrected trunk would turn the whole
        body), applied to the detector's directions of later frames, in the detector's
        trunk axes and only while the trunk has turned by less than :attr:`max_turn` from frame
        0's (a bias of the detector for this subject and view). Needs ``fk0`` (frame 0's
        evidence with ``world``) and ``X0`` ``(10, 3)`` the true joints of frame 0."""
        if fk0 is None or fk0.world is None or X0 is None:
            return
        u = _unit(X0[_E] - X0[_A])
        v = _unit(fk0.world[_E] - fk0.world[_A])
        ok = torch.isfinite(v).all(-1) & torch.isfinite(torso_frame(fk0.world)).all()
        ok = ok & self._arms.to(ok.device)  # the arms only: the trunk's directions set its turn
        R = rotation_between(torch.nan_to_num(v), u)  # (B, 3, 3) v -> u, world axes
        F0 = torch.nan_to_num(torso_frame(fk0.world))  # in the detector's trunk axes: it turns
        C = F0.transpose(-1, -2) @ R @ F0  # with the subject in later frames
        eye = torch.eye(3, dtype=u.dtype, device=u.device).expand_as(R)
        self.correction = torch.where(ok[:, None, None], C, eye)
        self._F0 = F0
        # for the pose gate: frame 0's detected directions and the corrections' axes and
        # angles, all in the detector's trunk axes
        self._v0 = _unit(torch.nan_to_num(v) @ F0)  # (B, 3): F0^T v
        axis = torch.linalg.cross(torch.nan_to_num(v), u, dim=-1)
        angle = torch.atan2(axis.norm(dim=-1), (torch.nan_to_num(v) * u).sum(-1))
        self._axis0 = _unit(axis) @ F0
        self._angle0 = torch.where(ok, angle, 0.0)
        if self.calibrate_trunk:
            self.trunk_tilt = _trunk_tilt(X0, fk0.world, self._view)

    def _detected(self, frame: Frame) -> tuple[Tensor, Tensor]:
        """The detector's unit directions ``(B, 3)`` or ``(P, B, 3)`` (left and right read as
        the frame says, frame 0's correction applied where ``extra["calibrated"]`` (``(P,)``
        bool, default all) says so) and their confidences (once per frame)."""
        fk = frame.keypoints
        W, conf = fk.world, fk.confidence
        swap = frame.extra.get("lr_swap")
        if swap is not None:
            W, conf = self._exchanged(W, swap, frame), lr_swapped(conf, swap, vector=False)
        vd = W[..., _E, :] - W[..., _A, :]  # (B, 3) or (P, B, 3)
        if self.trunk_tilt is not None:  # frame 0's depth tilt of the trunk, in the world
            trunk = ~self._arms.to(vd.device)
            vd = torch.where(trunk[:, None], vd @ self.trunk_tilt.transpose(-1, -2), vd)
        if self.correction is not None:  # frame 0's rotation, in the detector's trunk axes
            F = torso_frame(W)  # (3, 3) or (P, 3, 3)
            good = torch.isfinite(F).all(-1).all(-1)
            F = torch.nan_to_num(F)
            # only for views near frame 0's, where the bias was measured: the trunk turned by
            # less than max_turn (the cosine of the rotation angle of F0^T F)
            cos = (torch.diagonal(self._F0.transpose(-1, -2) @ F, dim1=-2, dim2=-1).sum(-1) - 1) / 2
            good = good & (cos >= math.cos(math.radians(self.max_turn)))
            use = frame.extra.get("calibrated")  # (P,) per hypothesis: read with the correction
            if use is not None:
                good = good & use
            good = good[..., None, None]
            if self.pose_gate > 0:  # scaled by the bone's nearness to its frame-0 direction
                vt = _unit(torch.nan_to_num(vd) @ F)  # F^T vd, trunk axes
                ang = torch.rad2deg(torch.acos((vt * self._v0).sum(-1).clamp(-1.0, 1.0)))
                w = (1.0 - ang / self.pose_gate).clamp(0.0, 1.0)  # (B,) or (P, B)
                C = axis_angle_to_rotation_matrix(self._axis0 * (w * self._angle0)[..., None])
            else:
                C = self.correction
            Rt = F[..., None, :, :] @ C @ F[..., None, :, :].transpose(-1, -2)
            eye = torch.eye(3, dtype=vd.dtype, device=vd.device)
            Rt = torch.where(good[..., None, :, :] if good.ndim > 2 else good, Rt, eye)
            vd = (Rt @ vd[..., None])[..., 0]
        nd = vd.norm(dim=-1, keepdim=True)
        ok = torch.isfinite(vd).all(-1) & (nd[..., 0] > 1e-6)
        ud = torch.nan_to_num(vd / nd.clamp_min(1e-9))
        c = torch.minimum(conf[..., _A], conf[..., _E])
        return ud, torch.where(ok, torch.nan_to_num(c), 0.0)

    def _arms_in_trunk(self, ud: Tensor, frame: Frame, X: Tensor) -> Tensor:
        """``ud`` with the arms' directions moved from the detector's trunk axes into the
        pose's ``X (P, 10, 3)`` current ones (a constant of the step: no derivative), ``(P, B, 3)``;
        unchanged where either trunk frame is not finite."""
        Fd = frame.cached(self._trunk_key, lambda: self._detector_trunk(frame))
        Fm = torso_frame(X.detach())  # (P, 3, 3)
        ok = torch.isfinite(Fd).all() & torch.isfinite(Fm).all(-1).all(-1)  # (P,)
        R = torch.nan_to_num(Fm) @ torch.nan_to_num(Fd).transpose(-1, -2)  # detector -> pose
        rel = (R[:, None] @ ud.expand(X.shape[0], *ud.shape[-2:])[..., None])[..., 0]
        use = ok[:, None, None] & self._arms.to(ud.device)[None, :, None]
        return torch.where(use, rel, ud)

    def _exchanged(self, W: Tensor, swap: Tensor, frame: Frame) -> Tensor:
        """The detector's 3-D joints ``W`` read as each pose's left/right says (``swap``),
        reflected in depth where the frame's ``extra["lr_mirror"]`` says so, else (with
        ``mirror_depth``) wherever exchanged (:func:`~eetorch.energy.reprojection.lr_mirrored`)."""
        mirror = frame.extra.get("lr_mirror")
        if mirror is None and not self.mirror_depth:
            return lr_swapped(W, swap)
        if self._view is None:
            raise ValueError("a mirrored reading (lr_mirror) needs the bones term's view")
        return lr_mirrored(W, swap, self._view, mirror)

    def _detector_trunk(self, frame: Frame) -> Tensor:
        """The detector's trunk axes ``(3, 3)`` (:func:`torso_frame` of its world joints, left
        and right as the frame reads them) or ``(P, 3, 3)`` per hypothesis."""
        W = frame.keypoints.world
        swap = frame.extra.get("lr_swap")
        if swap is not None:
            W = self._exchanged(W, swap, frame)
        return torso_frame(W)

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        if fk is None or fk.world is None:
            return None
        ud, c = frame.cached(self, lambda: self._detected(frame))
        if self.arms_in_trunk:
            ud = self._arms_in_trunk(ud, frame, kin.X)
        v = kin.X[:, _E] - kin.X[:, _A]  # (P, B, 3)
        dv = kin.JX[:, _E] - kin.JX[:, _A] if jacobian else None  # (P, B, 3, D)
        if self.weights is None:
            r, J = direction_residuals(v, dv, ud, (self.lengths / self.sigma)[:, None])
        else:  # anisotropic: L W (u - ud)
            r, J = direction_residuals(v, dv, ud, self.lengths[:, None])
            r = (self.weights @ r[..., None])[..., 0]
            J = None if J is None else self.weights @ J
        return LeastSquares(r, J, c, self.robust, self.weight)


def direction_residuals(
    v: Tensor, dv: Tensor | None, ud: Tensor, scale: Tensor | float
) -> tuple[Tensor, Tensor | None]:
    """Residuals ``scale (u - ud)`` ``(P, G, 3)`` of the directions ``u = v / |v|`` of vectors
    ``v (P, G, 3)`` against unit directions ``ud`` (broadcast), and their Jacobian
    ``scale / |v| (I - u u^T) dv`` ``(P, G, 3, D)`` from ``dv (P, G, 3, D)`` (``None``: none)."""
    n = v.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    u = v / n
    r = scale * (u - ud)
    if dv is None:
        return r, None
    proj = torch.eye(3, dtype=u.dtype, device=u.device) - u[..., :, None] * u[..., None, :]
    return r, (scale / n)[..., None] * (proj @ dv)


MAX_TRUNK_TILT_DEG = 20.0
"""The largest depth tilt of the detector's trunk that frame 0 corrects (``calibrate_trunk``):
beyond it the detection of frame 0 is taken as wrong, not as a bias."""


def _trunk_tilt(X0: Tensor, W0: Tensor, view: Tensor) -> Tensor | None:
    """``(3, 3)`` the rotation about the axis across the true trunk (pelvis to head of ``X0
    (10, 3)``) and the optical axis ``view (3,)`` taking the detector's trunk (of ``W0``) onto
    the true one in that plane; ``None`` where either is missing or the tilt exceeds
    :data:`MAX_TRUNK_TILT_DEG`."""
    p, h = STANDARD_JOINTS.index("pelvis"), STANDARD_JOINTS.index("head")
    u, v = X0[h] - X0[p], W0[h] - W0[p]
    if not (torch.isfinite(u).all() and torch.isfinite(v).all()):
        return None
    axis = _unit(torch.linalg.cross(u, view, dim=-1))
    up, vp = _unit(u - (u @ axis) * axis), _unit(v - (v @ axis) * axis)
    angle = torch.atan2(torch.linalg.cross(vp, up, dim=-1) @ axis, vp @ up)
    if not torch.isfinite(angle) or abs(float(angle)) > math.radians(MAX_TRUNK_TILT_DEG):
        return None
    return axis_angle_to_rotation_matrix((axis * angle)[None])[0]


def torso_frame(X: Tensor) -> Tensor:
    """Trunk axes ``(..., 3, 3)`` (columns: forward, left, up) of standard joints ``(..., 10, 3)``:
    up from the pelvis to the thorax, left along the shoulders made orthogonal to it."""
    z = _unit(X[..., 1, :] - X[..., 0, :])
    y = X[..., 4, :] - X[..., 5, :]
    y = _unit(y - (y * z).sum(-1, keepdim=True) * z)
    x = torch.linalg.cross(y, z, dim=-1)
    return torch.stack([x, y, z], dim=-1)


def _unit(v: Tensor) -> Tensor:
    return v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)


def rotation_between(a: Tensor, b: Tensor) -> Tensor:
    """The smallest rotations ``(..., 3, 3)`` taking unit vectors ``a`` onto ``b`` ``(..., 3)``
    (Rodrigues; the identity where they are parallel, a half turn about a normal where opposite)."""
    v = torch.linalg.cross(a, b, dim=-1)
    c = (a * b).sum(-1)
    z = torch.zeros_like(c)
    K = torch.stack(
        [
            torch.stack([z, -v[..., 2], v[..., 1]], -1),
            torch.stack([v[..., 2], z, -v[..., 0]], -1),
            torch.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )
    eye = torch.eye(3, dtype=a.dtype, device=a.device).expand_as(K)
    R = eye + K + (K @ K) / (1.0 + c).clamp_min(1e-9)[..., None, None]
    # opposite vectors: a half turn about any axis normal to a
    n = torch.linalg.cross(a, torch.where(a[..., :1].abs() < 0.9, eye[..., 0], eye[..., 1]), dim=-1)
    n = _unit(n)
    half = 2.0 * n[..., :, None] * n[..., None, :] - eye
    return torch.where((c < -1 + 1e-9)[..., None, None], half, R)


def bone_lengths(joints: Tensor) -> Tensor:
    """Lengths ``(..., B)`` of :data:`BONES` in standard joints ``(..., 10, 3)``."""
    return (joints[..., _E, :] - joints[..., _A, :]).norm(dim=-1)
