"""The subject's silhouette: every limb of the model inside the foreground of the frame.

Background subtraction against the empty scene gives the subject's silhouette ``S`` (a 0/1
mask at full resolution, opened by one pixel against sensor noise), and its distance
transform ``d_S(u)``: for every pixel the distance (px) to the nearest foreground pixel, zero
inside ``S`` (OpenCV's exact Euclidean ``distanceTransform``). The term samples ``K`` points
along each limb of :data:`SEGMENTS` (the standard joints ``a -> e``,
``p_s = (1 - s) X_a + s X_e``, ``s`` in ``[0, 1]``) and asks each projection to lie inside
the silhouette:

    r_s = d_S(pi(p_s(theta))) / sigma,

one group of one per sample, a robust loss (a limb in front of a background of its own
colour leaves a hole in the mask). This is the one-sided chamfer distance of the model's
skeleton to the silhouette: it fixes where the limbs are in the image more densely than the
detector's keypoints (the whole forearm, not its two ends), and says nothing of the parts of
the silhouette the model leaves uncovered (the legs, which the model has not). Its Jacobian
is ``grad d_S (d pi / d X) ((1 - s) J_a + s J_e) / sigma``, with ``grad d_S`` the central
differences of the map, both bilinearly interpolated.

The other direction (``cover > 0``): every silhouette pixel of the upper body should be covered
by a limb. The mask's foreground pixels ``q_n`` on a grid of ``stride`` px (those within
``gate`` of the prediction's projected limbs, which leaves out clutter and a second person,
and not below the prediction's pelvis along its trunk, which leaves out the legs the model has
not) each give

    r_n = max(0, min_g (|q_n - c_g(q_n)| - rho_g)) / sigma,

with ``c_g`` the point of limb ``g``'s projected segment nearest ``q_n`` and ``rho_g`` the
limb's projected radius (:data:`RADII` m at its depth); its Jacobian moves the nearest limb's
end points, ``-n ((1 - s) J_a + s J_e)`` with ``n`` the unit direction to ``q_n`` and ``s`` the
nearest point's place along the segment, less the radius's change with the limb's depth.
Each pixel has the confidence ``cover / N`` (the whole coverage counts as ``cover`` groups,
however many pixels the silhouette has): a silhouette that reaches farther than the model's
arm pulls the arm out, which the one-sided distance cannot (an arm drawn too short, pointing
in depth, lies inside the silhouette).

Evidence per frame: :meth:`Silhouette.prepare` (the map and its gradient, ``(3, H, W)``, and
the foreground pixels), which the fit stores in ``Frame.extra["silhouette"]``; in a frame
without it, or without a background, the term measures nothing.

Off by default (``energy.silhouette.weight: 0``): on the mocap benchmark it aligns the limbs in
the image but does not tell which way they point in depth, an arm folded within the
silhouette's mass costs it nothing, and the angle error rises (docs/notebook/online-fit.md).
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.bones import BONES
from eetorch.joints import STANDARD_JOINTS

__all__ = ["RADII", "SEGMENTS", "Silhouette", "distance_map"]

SEGMENTS: tuple[tuple[str, str], ...] = BONES
"""The limbs sampled (standard joints): the bones of the detector's 3-D shape (the trunk,
the head, the clavicles, the upper arms and the forearms)."""

RADII: tuple[float, ...] = (0.13, 0.08, 0.06, 0.06, 0.05, 0.05, 0.04, 0.04)
"""Radius (m) of each limb of :data:`SEGMENTS` as the silhouette shows it (the trunk's half
width, the head's, the arms' with clothing and the hand)."""


def distance_map(frame: np.ndarray, background: np.ndarray, threshold: float = 0.1,
                 open_px: int = 1) -> np.ndarray | None:  # fmt: skip
    """The distance transform of the frame's silhouette and its gradient.

    Args:
        frame, background: ``(H, W, 3)`` uint8 images of the same size.
        threshold: a pixel is foreground where ``max_c |frame - background| / 255`` exceeds it.
        open_px: radius of the morphological opening of the mask (0: none).

    Returns:
        ``(3, H, W)`` float32: the distance (px) to the nearest foreground pixel, its derivative
        along ``x`` (columns) and along ``y`` (rows); ``None`` where the mask is empty.
    """
    import cv2

    if frame.shape != background.shape:
        raise ValueError(f"frame {frame.shape} and background {background.shape} differ in size")
    diff = cv2.absdiff(frame, background).max(axis=-1)
    mask = (diff > threshold * 255.0).astype(np.uint8)
    if open_px > 0:
        k = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * open_px + 1, 2 * open_px + 1))
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, k)
    if not mask.any():
        return None
    d = cv2.distanceTransform(1 - mask, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    gy, gx = np.gradient(d)
    return np.stack([d, gx, gy]).astype(np.float32)


class Silhouette(LeastSquaresTerm):
    """The silhouette term (see the module docstring).

    Args:
        camera: the sequence camera.
        background: ``(H, W, 3)`` uint8 image of the empty scene, or ``None`` (the term then
            measures nothing).
        threshold: background-subtraction threshold (fraction of the grey range).
        sigma: noise of the distance, a fraction of the image height.
        robust: loss name (:data:`eetorch.energy.robust.ROBUST_LOSSES`).
        weight: factor on the term.
        samples: points per limb ``K`` (evenly from its start to its end).
        open_px: opening radius of the mask (px).
        cover: weight of the coverage of the silhouette by the limbs, in groups (0: off).
        stride: grid of the silhouette pixels of the coverage (px).
        gate: silhouette pixels farther than this from the prediction's limbs (fraction of
            the image height) are not the subject's.
        parts: ``"all"`` (every limb of :data:`SEGMENTS` is sampled) or ``"arms"`` (the upper
            arms and forearms only; the coverage still takes the nearest of all limbs).
    """

    name = "silhouette"

    def __init__(
        self,
        camera: Camera,
        background: np.ndarray | None,
        threshold: float = 0.1,
        sigma: float = 0.02,
        robust: str = "huber",
        weight: float = 1.0,
        samples: int = 4,
        open_px: int = 1,
        cover: float = 0.0,
        stride: int = 4,
        gate: float = 0.1,
        parts: str = "all",
    ) -> None:
        self.camera, self.background = camera, background
        self.threshold, self.open_px = float(threshold), int(open_px)
        self.sigma_px = float(sigma) * float(camera.image_size[1])
        self.robust, self.weight = robust, float(weight)
        self.cover, self.stride = float(cover), int(stride)
        self.gate_px = float(gate) * float(camera.image_size[1])
        K = camera.K
        s = torch.linspace(0.0, 1.0, int(samples), dtype=K.dtype, device=K.device)
        ia = [STANDARD_JOINTS.index(a) for a, _ in SEGMENTS]
        ie = [STANDARD_JOINTS.index(e) for _, e in SEGMENTS]
        # (S, 10) weights of the samples on the standard joints
        if parts not in ("all", "arms"):
            raise ValueError(f"parts must be 'all' or 'arms', got {parts!r}")
        sampled = range(len(SEGMENTS)) if parts == "all" else range(4, len(SEGMENTS))
        W = torch.zeros(len(sampled), int(samples), len(STANDARD_JOINTS), dtype=K.dtype,
                        device=K.device)  # fmt: skip
        for i, g in enumerate(sampled):
            W[i, :, ia[g]] += 1.0 - s
            W[i, :, ie[g]] += s
        self._W = W.reshape(-1, len(STANDARD_JOINTS))
        self._ia = torch.tensor(ia, device=K.device)
        self._ie = torch.tensor(ie, device=K.device)
        self._radii = torch.tensor(RADII, dtype=K.dtype, device=K.device)

    def prepare(self, frame: np.ndarray) -> tuple[Tensor, Tensor] | None:
        """The frame's evidence: the map ``(3, H, W)`` (:func:`distance_map`) and the
        foreground pixels on the coverage's grid ``(N, 2)``; or ``None``."""
        if self.background is None or self.weight == 0:
            return None
        m = distance_map(np.asarray(frame), self.background, self.threshold, self.open_px)
        if m is None:
            return None
        K = self.camera.K
        o = self.stride // 2
        ys, xs = np.nonzero(m[0, o :: self.stride, o :: self.stride] == 0)
        q = np.stack([xs, ys], -1) * self.stride + o
        return (torch.from_numpy(m).to(dtype=K.dtype, device=K.device),
                torch.from_numpy(q).to(dtype=K.dtype, device=K.device))  # fmt: skip

    def sample(self, uv: Tensor, dmap: Tensor) -> Tensor:
        """The map's channels at pixels ``uv (P, S, 2)`` -> ``(P, S, 3)`` (bilinear, the border
        value outside the image)."""
        H, W = dmap.shape[-2:]
        g = torch.stack(
            [uv[..., 0] * (2.0 / (W - 1)) - 1.0, uv[..., 1] * (2.0 / (H - 1)) - 1.0], -1
        )
        v = F.grid_sample(dmap[None].to(uv.dtype), g.reshape(1, 1, -1, 2), mode="bilinear",
                          padding_mode="border", align_corners=True)  # fmt: skip
        return v[0, :, 0].T.reshape(*uv.shape[:-1], dmap.shape[0])

    def _covered(self, frame: Frame, q: Tensor) -> Tensor:
        """The silhouette pixels ``(N', 2)`` of the subject's upper body: within the gate of
        the prediction's projected limbs (``Frame.extra["gate_at"]`` ``(10, 2)``) and not
        below its pelvis along its trunk."""
        at = frame.extra.get("gate_at")
        if at is None:
            return q
        d, _, _ = _segment_distance(q, at[self._ia][None], at[self._ie][None])
        near = d[0].amin(0) <= self.gate_px
        up = at[1] - at[0]
        above = (q - at[0]) @ up >= -0.25 * float(up @ up)
        return q[near & above]

    def _coverage(self, kin: Kinematics, frame: Frame, q: Tensor, jacobian: bool):
        """The coverage's residuals ``(P, N, 1)`` and Jacobian ``(P, N, 1, D)`` (or ``None``)."""
        if jacobian:
            uv, Ju = self.camera.project_and_jacobian(kin.X)  # (P, 10, 2), (P, 10, 2, 3)
        else:
            uv = self.camera.project(kin.X)
        A, B = uv[:, self._ia], uv[:, self._ie]  # (P, G, 2)
        xc = self.camera.world_to_camera(0.5 * (kin.X[:, self._ia] + kin.X[:, self._ie]))
        z = xc[..., 2].clamp_min(1e-3)
        rho = self._radii * self.camera.K[0, 0] / z  # (P, G)
        dist, s, diff = _segment_distance(q, A, B)  # (P, G, N), (P, G, N), (P, G, N, 2)
        e, g = (dist - rho[..., None]).min(1)  # (P, N)
        r = e.clamp_min(0.0)[..., None] / self.sigma_px
        if not jacobian:
            return r, None
        sel = g[:, None, :, None].expand(-1, 1, -1, 2)
        n = -diff.gather(1, sel)[:, 0] / dist.gather(1, g[:, None])[:, 0, :, None].clamp_min(1e-9)
        sg = s.gather(1, g[:, None])[:, 0]  # (P, N)
        Juv = torch.einsum("pjab,pjbd->pjad", Ju, kin.JX)  # (P, 10, 2, D)
        ia, ie = self._ia[g], self._ie[g]  # (P, N)
        Ja = Juv.gather(1, ia[..., None, None].expand(-1, -1, 2, Juv.shape[-1]))
        Je = Juv.gather(1, ie[..., None, None].expand(-1, -1, 2, Juv.shape[-1]))
        Jc = (1.0 - sg)[..., None, None] * Ja + sg[..., None, None] * Je  # (P, N, 2, D)
        # the radius's change with the limb's depth: d rho = -rho / z  R_z (J_a + J_e) / 2
        Jz = 0.5 * torch.einsum(
            "c,pgcd->pgd", self.camera.R[2], kin.JX[:, self._ia] + kin.JX[:, self._ie]
        )
        Jrho = (-rho / z)[..., None] * Jz  # (P, G, D)
        Jrho = Jrho.gather(1, g[..., None].expand(-1, -1, Jrho.shape[-1]))  # (P, N, D)
        J = (torch.einsum("pna,pnad->pnd", n, Jc) - Jrho) * (e > 0)[..., None].to(n.dtype)
        return r, J[:, :, None] / self.sigma_px

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        ev = frame.extra.get("silhouette")
        if ev is None:
            return None
        dmap, q = ev
        Wt = self._W.to(kin.X)
        pts = torch.einsum("sj,pjc->psc", Wt, kin.X)  # (P, S, 3)
        if jacobian:
            uv, Ju = self.camera.project_and_jacobian(pts)  # (P, S, 2), (P, S, 2, 3)
            v = self.sample(uv, dmap)
            Jp = torch.einsum("sj,pjcd->pscd", Wt, kin.JX)  # (P, S, 3, D)
            grad = torch.einsum("psa,psac->psc", v[..., 1:], Ju)  # (P, S, 3)
            J = torch.einsum("psc,pscd->psd", grad, Jp)[:, :, None] / self.sigma_px
        else:
            v, J = self.sample(self.camera.project(pts), dmap), None
        r = v[..., :1] / self.sigma_px
        c = r.new_ones(r.shape[1])
        if self.cover > 0:
            q = frame.cached(self, lambda: self._covered(frame, q))
            if q.shape[0] > 0:
                rc, Jc = self._coverage(kin, frame, q, jacobian)
                r = torch.cat([r, rc], 1)
                J = None if J is None else torch.cat([J, Jc], 1)
                c = torch.cat([c, c.new_full((q.shape[0],), self.cover / q.shape[0])])
        return LeastSquares(r, J, c, self.robust, self.weight)


def _segment_distance(q: Tensor, A: Tensor, B: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Distances of points ``q (N, 2)`` to segments ``A -> B`` ``(P, G, 2)``: ``(P, G, N)``,
    the nearest point's place ``s`` in ``[0, 1]`` along each ``(P, G, N)``, and ``q`` minus
    the nearest point ``(P, G, N, 2)``."""
    AB = B - A
    AQ = q[None, None] - A[:, :, None]  # (P, G, N, 2)
    s = (AQ * AB[:, :, None]).sum(-1) / AB.square().sum(-1, keepdim=True).clamp_min(1e-9)
    s = s.clamp(0.0, 1.0)
    diff = AQ - s[..., None] * AB[:, :, None]
    return diff.norm(dim=-1), s, diff
