"""The image likelihood of Sec. 4: aperture histograms compared by EMD plus background subtraction.

For a particle with projected limb segments ``seg`` (``L`` limbs), the energy, eq. (16), is

    E = sum_n [ alpha_T,n EMD_circ(t_n, T_n) + alpha_C,n EMD(c_n, C_n) ] + alpha_B d_B,

with ``t_n`` / ``c_n`` the orientation (texture) and saturation (colour) histograms of limb ``n``'s
Gaussian aperture (:mod:`eetorch.apertures`, :mod:`eetorch.histograms`), ``T_n`` / ``C_n`` the model
histograms learnt in the first frame, and ``d_B`` the background-subtraction distance below. The
limbs are independent (eqs. (12)-(15)), so their terms add. The log-likelihood is
``-E / temperature``.

Histograms: saturation on ``[0, 1]`` (not circular), weighted by the aperture weight; orientation
in the aperture frame on one period (circular), weighted by the aperture weight times the
gradient length. EMDs are in units of the histogram range (bin width ``1 / K``, see
:mod:`eetorch.emd`): the colour term is in ``[0, 1]``, the texture term in ``[0, 1/2]``.

Feature weights, eq. (21): with ``H_T,n`` and ``H_C,n`` the entropies (nats) of limb ``n``'s model
texture and colour histograms, ``alpha_T,n = H_C,n / (H_T,n + H_C,n)`` and
``alpha_C,n = H_T,n / (H_T,n + H_C,n)``: the feature whose model histogram has the lower entropy
(is more informative) gets the larger weight, and the two weights of a limb sum to 1 (both are 0
in the degenerate case of two zero entropies).

Background distance ``d_B``: the silhouette of the apertures is rendered at the foreground
mask's resolution; a mask pixel (centre ``u'``, full-resolution point ``u = (u' + 0.5) / s - 0.5``)
is inside if its Mahalanobis distance to at least one limb's aperture is at most
``bg_mahalanobis`` (2.5, the aperture's own extent). ``d_B`` is the number of mask pixels where
silhouette and foreground disagree divided by the number of mask pixels ``h * w`` (in ``[0, 1]``).
The hard version is computed exactly per mask row from the ellipses' row spans (union of
intervals, prefix sums of the mask), ``O(P L h)`` instead of ``O(P L h w)``; it is piecewise
constant in ``seg``. The soft version replaces "inside" by
``1 - prod_n (1 - sigmoid((bg_mahalanobis - m_n) / bg_softness))`` with ``m_n`` the Mahalanobis
distance to limb ``n`` and counts ``|silhouette - foreground|``; it is differentiable but costs
``O(P L h w)`` time and (under autograd) memory, so it is meant for gradients of few particles.
Without a background image the term is zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import torch
from torch import Tensor

from eetorch.apertures import Apertures, check_segments, limb_apertures, sample_features
from eetorch.emd import emd_1d, emd_circular
from eetorch.features import FrameFeatures, foreground_scale
from eetorch.histograms import entropy, soft_histogram

__all__ = [
    "LikelihoodConfig",
    "AppearanceModel",
    "EnergyTerms",
    "limb_histograms",
    "train_appearance",
    "background_distance",
    "energy_terms",
    "energy",
    "log_likelihood",
]


@dataclass(frozen=True)
class LikelihoodConfig:
    """Tunables of the likelihood.

    Attributes:
        bins: histogram bins ``K`` (both features).
        patch: samples per aperture axis ``S`` (``S * S`` samples per limb).
        kernel: soft-histogram kernel, ``"triangular"`` or ``"gaussian"``.
        bandwidth: kernel width in bin widths (1 with the triangular kernel is linear
            interpolation between bin centres, the fast path).
        orientation_period: ``2 pi`` (signed gradient orientation) or ``pi`` (unsigned).
        min_length: minimum projected limb length in pixels used for the aperture size.
        bg_threshold: foreground threshold of ``max_c |frame - background|`` (intensities in [0, 1]).
        bg_scale: resolution factor of the foreground mask and the silhouette.
        bg_mahalanobis: Mahalanobis radius of a limb's silhouette.
        bg_softness: sigmoid width (Mahalanobis units) of the soft silhouette.
        alpha_B: weight of the background distance in the energy.
        temperature: ``log_likelihood = -energy / temperature``.
        chunk: particles processed at once (bounds memory; results do not depend on it).
        eps: normalisation guard of the histograms.
        gradient: image-gradient implementation of :func:`eetorch.features.compute_features`,
            ``"direct"`` (fast) or ``"kornia"`` (the straightforward path); same values.
    """

    bins: int = 16
    patch: int = 14
    kernel: str = "triangular"
    bandwidth: float = 1.0
    orientation_period: float = 2.0 * math.pi
    min_length: float = 1.0
    bg_threshold: float = 0.1
    bg_scale: float = 0.25
    bg_mahalanobis: float = 2.5
    bg_softness: float = 0.25
    alpha_B: float = 1.0
    temperature: float = 0.05
    chunk: int = 256
    eps: float = 1e-8
    gradient: str = "direct"

    def __post_init__(self) -> None:
        if not (
            math.isclose(self.orientation_period, 2 * math.pi)
            or math.isclose(self.orientation_period, math.pi)
        ):
            raise ValueError(
                f"orientation_period must be 2*pi or pi, got {self.orientation_period}"
            )
        if self.chunk < 1 or self.bins < 2 or self.patch < 2:
            raise ValueError(f"need chunk >= 1, bins >= 2, patch >= 2: {self}")
        if self.temperature <= 0 or self.bg_softness <= 0:
            raise ValueError("temperature and bg_softness must be > 0")
        if self.gradient not in ("direct", "kornia"):
            raise ValueError(f"gradient must be 'direct' or 'kornia', got {self.gradient!r}")


@dataclass
class AppearanceModel:
    """Per-limb appearance learnt in the first frame.

    Attributes:
        sat: ``(L, K)`` model saturation (colour) histograms.
        tex: ``(L, K)`` model orientation (texture) histograms.
        alpha_T: ``(L,)`` texture weights, eq. (21).
        alpha_C: ``(L,)`` colour weights, eq. (21).
        alpha_B: weight of the background distance.
        temperature: energy-to-log-likelihood scale.
        config: the configuration the histograms were built with.
    """

    sat: Tensor
    tex: Tensor
    alpha_T: Tensor
    alpha_C: Tensor
    alpha_B: float
    temperature: float
    config: LikelihoodConfig = field(default_factory=LikelihoodConfig)

    @property
    def num_limbs(self) -> int:
        """``L``."""
        return self.sat.shape[0]

    def to(self, device=None, dtype=None) -> AppearanceModel:
        """Move the histograms and weights."""
        f = lambda x: x.to(device=device, dtype=dtype)  # noqa: E731
        return AppearanceModel(
            f(self.sat),
            f(self.tex),
            f(self.alpha_T),
            f(self.alpha_C),
            self.alpha_B,
            self.temperature,
            self.config,
        )


class EnergyTerms(NamedTuple):
    """Energy of every particle with its parts.

    Attributes:
        total: ``(P,)`` energy, eq. (16).
        limbs: ``(P, L)`` ``alpha_T,n EMD_T,n + alpha_C,n EMD_C,n`` per limb.
        emd_texture: ``(P, L)`` unweighted texture EMDs.
        emd_colour: ``(P, L)`` unweighted colour EMDs.
        background: ``(P,)`` unweighted background distance ``d_B``.
    """

    total: Tensor
    limbs: Tensor
    emd_texture: Tensor
    emd_colour: Tensor
    background: Tensor


def limb_histograms(
    features: FrameFeatures, seg: Tensor, width: Tensor, cfg: LikelihoodConfig
) -> tuple[Tensor, Tensor]:
    """Saturation and orientation histograms of every aperture.

    Args:
        features: frame features.
        seg: ``(P, L, 2, 2)`` pixel endpoints.
        width: ``(L,)`` width factors.
        cfg: configuration.

    Returns:
        ``(sat, tex)``, each ``(P, L, K)`` and normalised.
    """
    check_segments(seg, width)
    return _histograms(features, limb_apertures(seg, width.to(seg), cfg.min_length), cfg)


def _histograms(features: FrameFeatures, ap: Apertures, cfg: LikelihoodConfig):
    s = sample_features(features, ap, cfg.patch)
    signed = math.isclose(cfg.orientation_period, 2 * math.pi)
    lo, hi = (-math.pi, math.pi) if signed else (0.0, math.pi)
    kw = dict(bandwidth=cfg.bandwidth, kernel=cfg.kernel, eps=cfg.eps)
    sat = soft_histogram(s.saturation, s.weight, cfg.bins, 0.0, 1.0, circular=False, **kw)
    # orientation relative to the limb; the circular histogram does the wrapping
    rel = s.image_orientation - s.limb_angle.unsqueeze(-1)
    tex = soft_histogram(rel, s.weight * s.magnitude, cfg.bins, lo, hi, circular=True, **kw)
    return sat, tex


def train_appearance(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    cfg: LikelihoodConfig | None = None,
) -> AppearanceModel:
    """Learn the per-limb model histograms and feature weights at a known pose.

    Args:
        features: features of the first frame.
        seg: ``(1, L, 2, 2)`` pixel endpoints at the known initial pose.
        width: ``(L,)`` width factors.
        cfg: configuration (defaults if ``None``).

    Returns:
        The :class:`AppearanceModel` (detached).
    """
    cfg = LikelihoodConfig() if cfg is None else cfg
    check_segments(seg, width)
    if seg.shape[0] != 1:
        raise ValueError(
            f"train_appearance needs one pose, seg (1, L, 2, 2); got {tuple(seg.shape)}"
        )
    with torch.no_grad():
        sat, tex = limb_histograms(features, seg, width, cfg)
        sat, tex = sat[0], tex[0]
        h_c, h_t = entropy(sat), entropy(tex)
        tot = (h_c + h_t).clamp_min(torch.finfo(sat.dtype).tiny)
        alpha_t, alpha_c = h_c / tot, h_t / tot
    return AppearanceModel(sat, tex, alpha_t, alpha_c, cfg.alpha_B, cfg.temperature, cfg)


def _mask_frame(
    ap: Apertures, sx: float, sy: float
) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor]:
    """Centres and inverse-covariance entries of the apertures in mask pixel coordinates.

    Returns:
        ``(mx, my, A, B, C)``, each ``(..., L)``, with ``Sigma'^-1 = [[A, B], [B, C]]``.
    """
    mx = (ap.mean[..., 0] + 0.5) * sx - 0.5
    my = (ap.mean[..., 1] + 0.5) * sy - 0.5
    i1, i2 = 1.0 / ap.sd1**2, 1.0 / ap.sd2**2
    v1x, v1y, v2x, v2y = ap.v1[..., 0], ap.v1[..., 1], ap.v2[..., 0], ap.v2[..., 1]
    A = (v1x * v1x * i1 + v2x * v2x * i2) / (sx * sx)
    B = (v1x * v1y * i1 + v2x * v2y * i2) / (sx * sy)
    C = (v1y * v1y * i1 + v2y * v2y * i2) / (sy * sy)
    return mx, my, A, B, C


def _hard_background(ap: Apertures, fg: Tensor, sx: float, sy: float, radius: float) -> Tensor:
    """Exact pixel count of ``silhouette XOR foreground`` / (h w) from ellipse row spans: ``(P,)``.

    Row ``y`` of limb ``n``'s ellipse ``[dx, dy] Q [dx, dy]^T <= r^2`` (``Q = [[A, B], [B, C]]``)
    is the span ``x_c +- sqrt(A r^2 - det(Q) dy^2) / A`` with ``x_c = m_x - B dy / A``; rows that
    miss the ellipse get the signed root ``-sqrt(|.|)``, i.e. an empty span ``a > b``. Per
    particle and row the spans are sorted by start; span ``i`` adds the integer pixels of
    ``[a_i, b_i]`` beyond the running maximum of the earlier ends (the union of sorted intervals),
    read off the row's prefix sums of ``1 - 2 fg``. Then
    ``#(sil XOR fg) = sum_sil (1 - 2 fg) + #fg``.
    """
    h, w = fg.shape
    mx, my, A, B, C = (x.unsqueeze(-2) for x in _mask_frame(ap, sx, sy))  # (P, 1, L)
    rows = torch.arange(h, dtype=mx.dtype, device=mx.device).view(h, 1)
    dy = rows - my  # (P, h, L)
    disc = (A * (radius * radius)) - (A * C - B * B) * dy * dy
    half = torch.sqrt(disc.abs()).copysign_(disc).div_(A)  # negative: the row misses
    xc = mx - (B / A) * dy
    a, order = (xc - half).sort(dim=-1)
    b = (xc + half).gather(-1, order)
    reach = b.cummax(dim=-1).values
    # new integer pixels of span i: those in [a_i, b_i] beyond the earlier spans' reach
    prev = torch.cat([torch.full_like(reach[..., :1], -1.0), reach[..., :-1]], dim=-1)
    lo = torch.maximum(a.ceil(), prev.floor_().add_(1.0)).clamp_(0, w).long()
    hi = b.floor_().clamp_(-1, w - 1).long()
    g = 1.0 - 2.0 * fg.to(mx.dtype)  # +1 where background, -1 where foreground
    csum = torch.nn.functional.pad(g.cumsum(-1), (1, 0)).reshape(-1)  # (h * (w + 1),)
    base = (torch.arange(h, device=mx.device) * (w + 1)).view(h, 1)
    gain = (csum[base + hi + 1] - csum[base + lo]) * (hi >= lo)
    return (gain.sum((-1, -2)) + fg.sum().to(mx.dtype)) / (h * w)


def _soft_background(
    ap: Apertures, fg: Tensor, sx: float, sy: float, radius: float, softness: float
) -> Tensor:
    """Soft ``mean |silhouette - foreground|`` over mask pixels: ``(P,)``."""
    h, w = fg.shape
    mx, my, A, B, C = _mask_frame(ap, sx, sy)  # (P, L)
    xs = torch.arange(w, dtype=mx.dtype, device=mx.device)
    ys = torch.arange(h, dtype=mx.dtype, device=mx.device)
    fg = fg.to(mx.dtype)
    outside = None
    for n in range(mx.shape[-1]):  # loop over limbs, not particles
        dx = (xs - mx[:, n, None])[:, None, :]  # (P, 1, w)
        dy = (ys - my[:, n, None])[:, :, None]  # (P, h, 1)
        m2 = (
            A[:, n, None, None] * dx * dx
            + 2.0 * B[:, n, None, None] * dx * dy
            + C[:, n, None, None] * dy * dy
        )
        s = torch.sigmoid((radius - torch.sqrt(m2 + 1e-12)) / softness)
        outside = 1.0 - s if outside is None else outside * (1.0 - s)
    sil = 1.0 - outside
    return (sil * (1.0 - 2.0 * fg)).mean((-1, -2)) + fg.mean()


def background_distance(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    cfg: LikelihoodConfig | None = None,
    soft: bool = False,
) -> Tensor:
    """Background-subtraction distance ``d_B`` of every particle (see the module docstring).

    Args:
        features: frame features (zero distance if ``features.foreground`` is ``None``).
        seg: ``(P, L, 2, 2)`` pixel endpoints.
        width: ``(L,)`` width factors.
        cfg: configuration (defaults if ``None``).
        soft: differentiable sigmoid silhouette instead of the exact hard count.

    Returns:
        ``(P,)`` fraction of mask pixels where silhouette and foreground disagree.
    """
    cfg = LikelihoodConfig() if cfg is None else cfg
    check_segments(seg, width)
    return _background(features, limb_apertures(seg, width.to(seg), cfg.min_length), cfg, soft)


def _background(features: FrameFeatures, ap: Apertures, cfg: LikelihoodConfig, soft: bool):
    if features.foreground is None:
        return ap.sd1.new_zeros(ap.sd1.shape[0])
    fg = features.foreground.to(device=ap.sd1.device)
    sx, sy = foreground_scale(features)
    if soft:
        return _soft_background(ap, fg, sx, sy, cfg.bg_mahalanobis, cfg.bg_softness)
    return _hard_background(ap, fg, sx, sy, cfg.bg_mahalanobis)


def energy_terms(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    model: AppearanceModel,
    soft: bool = False,
    chunk: int | None = None,
) -> EnergyTerms:
    """Energy, eq. (16), of every particle, with per-limb and background parts.

    Args:
        features: frame features (computed once per frame).
        seg: ``(P, L, 2, 2)`` pixel endpoints of every particle's limbs.
        width: ``(L,)`` width factors.
        model: the appearance model (its ``config`` gives the tunables).
        soft: use the differentiable background term.
        chunk: particles per chunk (``None``: ``model.config.chunk``); does not change results.

    Returns:
        :class:`EnergyTerms`.
    """
    check_segments(seg, width)
    cfg = model.config
    if seg.shape[1] != model.num_limbs:
        raise ValueError(f"seg has {seg.shape[1]} limbs, the model {model.num_limbs}")
    chunk = cfg.chunk if chunk is None else int(chunk)
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    width = width.to(seg)
    m = model.to(device=seg.device, dtype=seg.dtype)
    parts = []
    for i in range(0, seg.shape[0], chunk):  # chunks of particles bound the memory
        ap = limb_apertures(seg[i : i + chunk], width, cfg.min_length)
        sat, tex = _histograms(features, ap, cfg)
        e_c = emd_1d(sat, m.sat)
        e_t = emd_circular(tex, m.tex)
        limbs = m.alpha_T * e_t + m.alpha_C * e_c
        d_b = _background(features, ap, cfg, soft)
        parts.append((limbs.sum(-1) + m.alpha_B * d_b, limbs, e_t, e_c, d_b))
    return EnergyTerms(*(torch.cat(p, dim=0) for p in zip(*parts)))


def energy(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    model: AppearanceModel,
    soft: bool = False,
    chunk: int | None = None,
) -> Tensor:
    """Energy, eq. (16), ``(P,)``; see :func:`energy_terms`."""
    return energy_terms(features, seg, width, model, soft, chunk).total


def log_likelihood(
    features: FrameFeatures,
    seg: Tensor,
    width: Tensor,
    model: AppearanceModel,
    soft: bool = False,
    chunk: int | None = None,
) -> Tensor:
    """``-energy / temperature``, ``(P,)``."""
    return -energy(features, seg, width, model, soft, chunk) / model.temperature
