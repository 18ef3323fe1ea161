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
all particles (bilinear, ``align_corners=True``, so pixel centres sit at integer coordinates,
``x = 0 .. W-1``, as in OpenCV). Points outside the image use ``padding_mode="border"`` for the
feature values and are down-weighted by the analytic bilinear coverage
``clamp(min(x + 1, W - x), 0, 1) * clamp(min(y + 1, H - y), 0, 1)`` (the value that sampling a
map of ones with zero padding would give), so the image border is not smeared into histograms
and points one pixel or more outside count nothing.

Orientation is measured in the aperture's own frame, ``psi' = atan2(g . v2, g . v1)``, so that the
histogram of a limb does not depend on the limb's orientation in the image.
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
        orientation: ``(P, L, N)`` gradient orientation in the aperture frame, in
            ``(-pi, pi]`` (period ``2 pi``) or ``[0, pi)`` (period ``pi``).
        magnitude: ``(P, L, N)`` gradient length.
        weight: ``(P, L, N)`` Gaussian weight times in-image coverage.
    """

    saturation: Tensor
    orientation: Tensor
    magnitude: Tensor
    weight: Tensor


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


def _coverage(x: Tensor, size: int) -> Tensor:
    """Bilinear coverage of a point by an image of ``size`` pixels along one axis."""
    return torch.minimum(x + 1.0, size - x).clamp(0.0, 1.0)


def sample_apertures(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    patch: int = 14,
    min_length: float = 1.0,
    orientation_period: float = 2.0 * math.pi,
) -> ApertureSamples:
    """Read the frame features at the aperture samples of all particles and limbs at once.

    Args:
        features: the frame's features (``stack`` is ``(C, H, W)``).
        seg: ``(P, L, 2, 2)`` pixel endpoints.
        width: ``(L,)`` width factors.
        patch: ``S``, samples per axis of an aperture.
        min_length: see :func:`limb_apertures`.
        orientation_period: ``2 pi`` for signed gradient orientation, ``pi`` for unsigned.

    Returns:
        :class:`ApertureSamples` of shape ``(P, L, S * S)``.
    """
    check_segments(seg, width)
    stack = features.stack
    if stack.dtype != seg.dtype or stack.device != seg.device:
        stack = stack.to(seg)
    _, H, W = stack.shape
    if H < 2 or W < 2:
        raise ValueError(f"feature maps must be at least 2 x 2, got {H} x {W}")
    P, L = seg.shape[:2]
    ap = limb_apertures(seg, width, min_length)
    pts, wgt = sample_points(ap, patch)  # (P, L, N, 2)
    N = pts.shape[-2]
    x, y = pts[..., 0], pts[..., 1]
    scale = pts.new_tensor([2.0 / (W - 1), 2.0 / (H - 1)])
    grid = (pts * scale - 1.0).reshape(1, P * L, N, 2)
    out = F.grid_sample(
        stack.unsqueeze(0), grid, mode="bilinear", padding_mode="border", align_corners=True
    ).reshape(stack.shape[0], P, L, N)
    sat, gx, gy, beta = out[0], out[1], out[2], out[3]
    weight = wgt * _coverage(x, W) * _coverage(y, H)
    v1 = ap.v1.unsqueeze(-2)  # (P, L, 1, 2)
    g1 = gx * v1[..., 0] + gy * v1[..., 1]
    g2 = gy * v1[..., 0] - gx * v1[..., 1]  # g . v2 with v2 = (-v1_y, v1_x)
    zero = (g1 == 0) & (g2 == 0)  # atan2(0, 0) has a NaN gradient: keep it out of the graph
    psi = torch.atan2(torch.where(zero, torch.zeros_like(g2), g2), torch.where(zero, 1.0, g1))
    if orientation_period != 2.0 * math.pi:
        psi = torch.remainder(psi, orientation_period)
    return ApertureSamples(sat, psi, beta, weight)
