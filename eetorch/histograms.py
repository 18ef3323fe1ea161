"""Soft (differentiable) histograms, eqs. (19)-(20) of the paper.

A histogram of ``K`` bins on ``[lo, hi)`` has bin width ``h = (hi - lo) / K`` and bin centres
``c_k = lo + (k + 1/2) h``. Every value ``x`` with weight ``w`` is spread over the bins by a
kernel of the distance to the bin centres, normalised per value so that it deposits exactly ``w``
(a partition of unity), and the histogram is normalised to sum 1:

    hist_k = (sum_i w_i a_k(x_i) + eps / K) / (sum_i w_i + eps)

The ``eps`` guard makes an empty histogram (all weights zero, e.g. an aperture entirely outside
the image) the uniform one instead of ``0 / 0``; for non-empty histograms its effect is ``O(eps)``.

Kernels (``bandwidth`` ``b`` is given in bin widths, so it does not depend on the value range):

* ``"triangular"``: ``a_k(x) ~ max(0, 1 - |x - c_k| / (b h))``. With ``b = 1`` (the default) this is
  linear interpolation between the two nearest bin centres, computed by two scatter-adds in
  ``O(N)``; other bandwidths use the dense ``O(N K)`` path.
* ``"gaussian"``: ``a_k(x) ~ exp(-(x - c_k)^2 / (2 (b h)^2))`` (dense, ``O(N K)``; a softmax over the
  bins, so tiny bandwidths tend to the hard histogram without underflow).

Non-circular histograms clamp values to ``[c_0, c_{K-1}]`` in the triangular fast path (values
beyond the outer bin centres go wholly to the outer bin), which is what the dense kernels give
after per-value normalisation as well. Circular histograms measure distances modulo ``hi - lo``.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

__all__ = ["soft_histogram", "entropy"]

KERNELS = ("triangular", "gaussian")


def soft_histogram(
    values: Tensor,
    weights: Tensor | None,
    bins: int,
    lo: float,
    hi: float,
    circular: bool = False,
    bandwidth: float = 1.0,
    kernel: str = "triangular",
    eps: float = 1e-8,
) -> Tensor:
    """Weighted soft histogram over the last dimension, normalised to sum 1.

    Args:
        values: ``(..., N)`` samples.
        weights: ``(..., N)`` non-negative weights (broadcastable to ``values``), or ``None`` for 1.
        bins: number of bins ``K`` (>= 2).
        lo: lower end of the range.
        hi: upper end of the range (for circular histograms ``hi - lo`` is the period).
        circular: wrap around the range (orientation histograms).
        bandwidth: kernel width in bin widths (``> 0``).
        kernel: ``"triangular"`` or ``"gaussian"``.
        eps: guard of the normalisation (see the module docstring).

    Returns:
        ``(..., K)`` histograms, each summing to 1.

    Example:
        >>> soft_histogram(torch.rand(5, 100), None, 8, 0.0, 1.0).shape
        torch.Size([5, 8])
    """
    if bins < 2:
        raise ValueError(f"bins must be >= 2, got {bins}")
    if not hi > lo:
        raise ValueError(f"need hi > lo, got lo={lo}, hi={hi}")
    if kernel not in KERNELS:
        raise ValueError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    if not bandwidth > 0:
        raise ValueError(f"bandwidth must be > 0, got {bandwidth}")
    if weights is None:
        weights = torch.ones_like(values)
    else:
        weights = torch.broadcast_to(weights, values.shape)
    width = (hi - lo) / bins
    if kernel == "triangular" and bandwidth == 1.0:
        hist = _linear_histogram(values, weights, bins, lo, hi, circular)
    else:
        # position in bin units, bin centre k at position k
        pos = (values - (lo + 0.5 * width)).mul_(1.0 / width)
        centres = torch.arange(bins, dtype=values.dtype, device=values.device)
        dist = pos.unsqueeze(-1) - centres  # (..., N, K)
        if circular:
            dist = torch.remainder(dist + 0.5 * bins, bins) - 0.5 * bins
        if kernel == "gaussian":
            assign = torch.softmax(-0.5 * (dist / bandwidth) ** 2, dim=-1)
        else:
            tri = (1.0 - dist.abs() / bandwidth).clamp_min(0.0)
            # a value farther than the bandwidth from every centre goes to the nearest bin
            nearest = torch.nn.functional.one_hot(dist.abs().argmin(-1), bins).to(tri.dtype)
            tri = torch.where(tri.sum(-1, keepdim=True) > 0, tri, nearest)
            assign = tri / tri.sum(-1, keepdim=True).clamp_min(torch.finfo(tri.dtype).tiny)
        hist = torch.einsum("...n,...nk->...k", weights, assign)
    total = hist.sum(-1, keepdim=True)
    return (hist + eps / bins) / (total + eps)


def _linear_histogram(
    values: Tensor, weights: Tensor, bins: int, lo: float, hi: float, circular: bool
) -> Tensor:
    """Linear interpolation onto bin centres, ``(..., N)`` -> ``(..., K)`` (unnormalised).

    The positions ``pos`` (bin units, centre ``k`` at ``k``) are shifted by a whole number of
    bins (circular: of periods) so that they are non-negative; each value is then split between
    the spare-padded bins ``floor(pos)`` and ``floor(pos) + 1`` by two scatter-adds on the same
    index, and the spare bins are folded back: into the edge bins (not circular, the same as
    clamping to the outer bin centres) or modulo ``K`` (circular). This avoids per-sample
    wrapping, clamping and index arithmetic in the hot path; the value range costs one
    ``aminmax`` and one host sync per call.
    """
    width = (hi - lo) / bins
    if values.numel() == 0:
        return torch.zeros(values.shape[:-1] + (bins,), dtype=values.dtype, device=values.device)
    vmin, vmax = (float(v) for v in torch.aminmax(values.detach()))
    if not (math.isfinite(vmin) and math.isfinite(vmax)):
        raise ValueError("soft_histogram: values must be finite")
    p_min, p_max = (vmin - lo) / width - 0.5, (vmax - lo) / width - 0.5
    if circular:
        shift = math.ceil((0.5 - p_min) / bins) * bins  # whole periods, pos >= 0.5
        if (p_max + shift) / bins > 16:  # values spread over many periods: wrap them
            values = lo + torch.remainder(values - lo, hi - lo)
            p_max, shift = bins - 0.5, bins
    else:
        if p_min < -1.0 or p_max > bins:  # beyond the outer centres all mass goes to edge bins
            values = values.clamp(lo - 0.5 * width, hi + 0.5 * width)
            p_max = min(p_max, bins)
        shift = 1  # spare bin below bin 0
    pos = (values - (lo + (0.5 - shift) * width)).mul_(1.0 / width)
    i0 = pos.detach().long()  # pos >= 0 (up to rounding): truncation is the floor
    w1 = weights * pos.frac()
    w0 = weights - w1
    nbuf = int(p_max + shift) + 3  # > largest i0 + 1, with a margin for rounding
    if circular:
        nbuf = -(-nbuf // bins) * bins  # whole periods
    else:
        nbuf = max(nbuf, bins + 2)
    shape = pos.shape[:-1] + (nbuf,)
    b0 = torch.zeros(shape, dtype=pos.dtype, device=pos.device).scatter_add_(-1, i0, w0)
    b1 = torch.zeros(shape, dtype=pos.dtype, device=pos.device).scatter_add_(-1, i0, w1)
    hist = torch.cat([b0[..., :1], b0[..., 1:] + b1[..., :-1]], dim=-1)  # b1[-1] is empty
    if circular:
        return hist.reshape(pos.shape[:-1] + (nbuf // bins, bins)).sum(-2)  # shift: whole periods
    # spare bin 0 is below the first centre, bins K + 1 .. are above the last one
    first = hist[..., :2].sum(-1, keepdim=True)
    last = hist[..., bins:].sum(-1, keepdim=True)
    return torch.cat([first, hist[..., 2:bins], last], dim=-1)


def entropy(p: Tensor, eps: float = 1e-12) -> Tensor:
    """Shannon entropy (nats) of normalised histograms ``(..., K)`` -> ``(...)``."""
    return -(p * torch.log(p.clamp_min(eps))).sum(-1)
