"""Gaussian limb apertures, eqs. (17)-(18) of the paper, and their feature samples.

A projected limb segment from ``s`` to ``e`` (pixels) of length ``d = |e - s|`` gets the
Gaussian aperture ``N(mu, Sigma)`` with

    mu = (s + e) / 2,
    Sigma = lambda1 v1 v1^T + lambda2 v2 v2^T,
    v1 = (e - s) / d,  v2 = (-v1_y, v1_x)  (v1 turned by +90 degrees in image axes),
    2.5 sqrt(lambda1) = d / 2,  lambda2 = w_n lambda1,

so the 2.5-sigma ellipse spans the segment exactly and ``w_n`` sets its relative width
(the standard deviation across the limb is ``sqrt(w_n)`` times the one along it).

Degenerate segments: ``d`` is clamped to ``min_length`` (1 pixel by default) in the aperture
size, and a segment of exactly zero length takes ``v1 = (1, 0)``.

Sampling: every aperture is evaluated on a fixed ``S x S`` grid in its principal frame,

    x_ab = mu + a sqrt(lambda1) v1 + b sqrt(lambda2) v2,  a, b in linspace(-2.5, 2.5, S),

with weight ``exp(-(a^2 + b^2) / 2)``. The change of variables from ``(a, b)`` to pixels
multiplies every weight of one aperture by the same ``sqrt(lambda1 lambda2)``; the histograms are
normalised afterwards, so that constant cancels and is left out.

The feature maps are read with one ``torch.nn.functional.grid_sample`` call for all apertures of
all particles (the ``C`` maps as a batch of one-channel images) (bilinear, ``align_corners=True``, so pixel centres sit at integer coordinates,
``x = 0 .. W-1``, as in OpenCV). Points outside the image use ``padding_mode="border"`` for the
feature values and are down-weighted by the analytic bilinear coverage
``clamp(min(x + 1, W - x), 0, 1) * clamp(min(y + 1, H - y), 0, 1)`` (the value that sampling a
map of ones with zero padding would give), so the image border is not smeared into histograms
and points one pixel or more outside count nothing.

Orientation is measured in the aperture's own frame, ``psi' = atan2(g . v2, g . v1)``
(:meth:`ApertureSamples.orientation`), so that the histogram of a limb does not depend on the
limb's orientation in the image. It equals ``atan2(gy, gx) - atan2(v1_y, v1_x)`` modulo the
period, which is how it is computed (one ``atan2`` per sample; circular histograms wrap).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import Tensor

from eetorch.features import FrameFeatures

__all__ = [
    "Apertures",
    "ApertureSamples",
    "limb_apertures",
    "aperture_covariance",
    "sample_grid",
    "sample_points",
    "sample_apertures",
    "sample_features",
    "check_segments",
]

#: Half-extent of the aperture (and of its sample grid) in standard deviations.
EXTENT = 2.5


class Apertures(NamedTuple):
    """Gaussian apertures in principal-axis form.

    Attributes:
        mean: ``(..., L, 2)`` centres ``mu`` in pixels.
        v1: ``(..., L, 2)`` unit direction along the limb.
        v2: ``(..., L, 2)`` unit direction across the limb.
        sd1: ``(..., L)`` ``sqrt(lambda1)``, standard deviation along the limb.
        sd2: ``(..., L)`` ``sqrt(lambda2)``, standard deviation across the limb.
    """

    mean: Tensor
    v1: Tensor
    v2: Tensor
    sd1: Tensor
    sd2: Tensor


class ApertureSamples(NamedTuple):
    """Features read at the aperture sample points (``N = S * S`` per aperture).

    Attributes:
        saturation: ``(P, L, N)`` saturation.
        image_orientation: ``(P, L, N)`` gradient orientation ``atan2(gy, gx)`` in the image frame.
        limb_angle: ``(P, L)`` orientation ``atan2(v1_y, v1_x)`` of each limb in the image.
        magnitude: ``(P, L, N)`` gradient length.
        weight: ``(P, L, N)`` Gaussian weight times in-image coverage.
    """

    saturation: Tensor
    image_orientation: Tensor
    limb_angle: Tensor
    magnitude: Tensor
    weight: Tensor

    def orientation(self, period: float = 2.0 * math.pi) -> Tensor:
        """Gradient orientation in the aperture frame, ``psi' = atan2(g . v2, g . v1)``.

        Computed as ``atan2(gy, gx) - atan2(v1_y, v1_x)`` (one ``atan2`` per sample instead of
        projecting every gradient), wrapped to ``[-pi, pi)`` for ``period = 2 pi`` or to
        ``[0, pi)`` for ``period = pi`` (unsigned orientation); rounding may give the upper end
        of the interval.

        Returns:
            ``(P, L, N)`` angles.
        """
        rel = self.image_orientation - self.limb_angle.unsqueeze(-1)
        if math.isclose(period, 2.0 * math.pi):
            return torch.remainder(rel + math.pi, period) - math.pi
        return torch.remainder(rel, period)


def check_segments(seg: Tensor, width: Tensor) -> None:
    """Raise ``ValueError`` unless ``seg`` is ``(P, L, 2, 2)`` and ``width`` is ``(L,)``."""
    if seg.ndim != 4 or seg.shape[-2:] != (2, 2):
        raise ValueError(f"seg must be (P, L, 2, 2), got {tuple(seg.shape)}")
    if width.shape != (seg.shape[1],):
        raise ValueError(f"width must be (L,) = ({seg.shape[1]},), got {tuple(width.shape)}")


def limb_apertures(seg: Tensor, width: Tensor, min_length: float = 1.0) -> Apertures:
    """Apertures of projected limb segments, eqs. (17)-(18).

    Args:
        seg: ``(..., L, 2, 2)`` pixel endpoints, ``seg[..., n, 0]`` the start, ``[..., n, 1]`` the end.
        width: ``(L,)`` width factors ``w_n = lambda2 / lambda1``.
        min_length: lower bound of the length ``d`` used for the aperture's size (pixels).

    Returns:
        The :class:`Apertures`.

    Example:
        >>> seg = torch.tensor([[[[0.0, 0.0], [10.0, 0.0]]]])
        >>> limb_apertures(seg, torch.tensor([0.25])).sd1
        tensor([[2.]])
    """
    start, end = seg[..., 0, :], seg[..., 1, :]
    mean = 0.5 * (start + end)
    delta = end - start
    length2 = (delta * delta).sum(-1)
    ok = length2 > 0
    safe = torch.sqrt(torch.where(ok, length2, torch.ones_like(length2)))  # finite gradient at 0
    length = torch.where(ok, safe, torch.zeros_like(safe))
    e1 = torch.zeros_like(delta)
    e1[..., 0] = 1.0
    v1 = torch.where(ok.unsqueeze(-1), delta / safe.unsqueeze(-1), e1)
    v2 = torch.stack([-v1[..., 1], v1[..., 0]], dim=-1)
    sd1 = length.clamp_min(min_length) / (2.0 * EXTENT)
    sd2 = sd1 * torch.sqrt(width.to(sd1))
    return Apertures(mean, v1, v2, sd1, sd2)


def aperture_covariance(ap: Apertures) -> Tensor:
    """``Sigma = lambda1 v1 v1^T + lambda2 v2 v2^T`` as ``(..., L, 2, 2)``."""
    l1, l2 = (ap.sd1**2)[..., None, None], (ap.sd2**2)[..., None, None]
    outer = lambda v: v.unsqueeze(-1) * v.unsqueeze(-2)  # noqa: E731
    return l1 * outer(ap.v1) + l2 * outer(ap.v2)


def sample_grid(
    patch: int, dtype: torch.dtype | None = None, device: torch.device | str | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """Principal-frame coordinates and Gaussian weights of the ``S x S`` sample grid.

    Args:
        patch: ``S`` (>= 2).

    Returns:
        ``(a, b, weight)``, each ``(S * S,)``; ``a`` along the limb, ``b`` across, ``b`` fastest.
    """
    if patch < 2:
        raise ValueError(f"patch must be >= 2, got {patch}")
    t = torch.linspace(-EXTENT, EXTENT, patch, dtype=dtype, device=device)
    a, b = torch.meshgrid(t, t, indexing="ij")
    a, b = a.reshape(-1), b.reshape(-1)
    return a, b, torch.exp(-0.5 * (a * a + b * b))


def sample_points(ap: Apertures, patch: int) -> tuple[Tensor, Tensor]:
    """Sample points of every aperture.

    Args:
        ap: apertures with leading shape ``(..., L)``.
        patch: ``S``.

    Returns:
        ``(points, weight)``: ``(..., L, N, 2)`` pixel coordinates and ``(N,)`` Gaussian weights.
    """
    a, b, wgt = sample_grid(patch, ap.mean.dtype, ap.mean.device)
    along = (ap.sd1.unsqueeze(-1) * a).unsqueeze(-1) * ap.v1.unsqueeze(-2)
    across = (ap.sd2.unsqueeze(-1) * b).unsqueeze(-1) * ap.v2.unsqueeze(-2)
    return ap.mean.unsqueeze(-2) + along + across, wgt


def _weights(t: Tensor, M: Tensor, offset: Tensor, gauss: Tensor, W: int, H: int) -> Tensor:
    """Gaussian weight times bilinear in-image coverage, ``(P L, N)``.

    Coverage ``clamp(min(x + 1, W - x), 0, 1)`` per axis is
    ``clamp((W + 1)/2 - |t| (W - 1)/2, 0, 1)`` in normalised coordinates ``t``; it is evaluated
    only for apertures whose sample box leaves the image (``|t| <= 1`` everywhere otherwise).
    """
    ext = offset.abs() + EXTENT * M.abs().sum(-1)  # (P L, 2): max |t| over the grid
    border = (ext > 1.0).any(-1)
    weight = gauss.expand(t.shape[0], -1)
    if not bool(border.any()):
        return weight
    idx = border.nonzero().squeeze(-1)
    half = t.new_tensor([(W - 1) / 2.0, (H - 1) / 2.0]).view(2, 1)
    cover = t[idx].abs_().mul_(-half).add_(half + 1.0).clamp_(0.0, 1.0)
    weight = weight.clone()
    weight[idx] = cover[:, 0] * cover[:, 1] * gauss
    return weight


def sample_apertures(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    patch: int = 14,
    min_length: float = 1.0,
) -> ApertureSamples:
    """Read the frame features at the aperture samples of all particles and limbs at once.

    Args:
        features: the frame's features (``stack`` is ``(C, H, W)``).
        seg: ``(P, L, 2, 2)`` pixel endpoints.
        width: ``(L,)`` width factors.
        patch: ``S``, samples per axis of an aperture.
        min_length: see :func:`limb_apertures`.

    Returns:
        :class:`ApertureSamples` of shape ``(P, L, S * S)``; ``.orientation()`` gives the
        orientation in the aperture frame.
    """
    check_segments(seg, width)
    return sample_features(features, limb_apertures(seg, width.to(seg), min_length), patch)


def sample_features(features: FrameFeatures, ap: Apertures, patch: int = 14) -> ApertureSamples:
    """:func:`sample_apertures` for apertures already built (``ap`` with leading ``(P, L)``)."""
    P, L = ap.sd1.shape
    ref = ap.mean
    stack = features.stack
    if stack.dtype != ref.dtype or stack.device != ref.device:
        stack = stack.to(ref)
    C, H, W = stack.shape
    if H < 2 or W < 2:
        raise ValueError(f"feature maps must be at least 2 x 2, got {H} x {W}")
    a, b, gauss = sample_grid(patch, ref.dtype, ref.device)
    N = a.shape[0]
    # grid_sample's normalised coordinates t = x * 2 / (W - 1) - 1 (align_corners=True) by one
    # matmul, laid out (P L, 2, N): t = M @ [a, b]^T + offset with M = scale * [sd1 v1, sd2 v2]
    scale = ref.new_tensor([2.0 / (W - 1), 2.0 / (H - 1)])
    M = torch.stack([ap.sd1.unsqueeze(-1) * ap.v1, ap.sd2.unsqueeze(-1) * ap.v2], dim=-1)
    M = (scale.unsqueeze(-1) * M).reshape(P * L * 2, 2)
    offset = (ap.mean * scale - 1.0).reshape(P * L * 2, 1)
    t = torch.addmm(offset, M, torch.stack([a, b])).view(P * L, 2, N)
    # the maps as a batch of C one-channel images: much faster than one C-channel image with
    # PyTorch's CPU kernel (and parallel over channels), same values
    out = F.grid_sample(
        stack.unsqueeze(1),
        t.transpose(1, 2).unsqueeze(0).expand(C, -1, -1, -1),
        mode="bilinear",
        padding_mode="border",
        align_corners=True,
    ).view(C, P, L, N)
    sat, gx, gy, beta = out[0], out[1], out[2], out[3]
    weight = _weights(t, M.view(P * L, 2, 2), offset.view(P * L, 2), gauss, W, H).view(P, L, N)
    if gx.requires_grad:  # atan2(0, 0) has a NaN gradient: keep flat pixels out of the graph
        zero = (gx == 0) & (gy == 0)
        gx = torch.where(zero, torch.ones_like(gx), gx)
        gy = torch.where(zero, torch.zeros_like(gy), gy)
    psi = torch.atan2(gy, gx)
    theta = torch.atan2(ap.v1[..., 1], ap.v1[..., 0])
    return ApertureSamples(sat, psi, theta, beta, weight)
