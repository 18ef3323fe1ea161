"""Earth mover's distance between normalised 1-D histograms, batched and differentiable.

Units: positions are measured as fractions of the histogram range, so by default the bin width
is ``1 / K`` (bin ``k`` sits at ``(k + 1/2) / K``). The linear EMD is then in ``[0, 1]`` and the
circular EMD (circumference 1) in ``[0, 1/2]`` whatever the feature's range, which keeps the
saturation and orientation terms of the likelihood on the same scale. Pass ``bin_width=1`` for
distances in bins, or ``(hi - lo) / K`` for the feature's own units.

Both inputs must be normalised to the same mass (the histograms of :mod:`eetorch.histograms`).

References:
    M. Werman, S. Peleg, A. Rosenfeld, "A distance metric for multidimensional histograms",
    CVGIP 32 (1985): the closed forms below. Y. Rubner, C. Tomasi, L. Guibas, "The earth mover's
    distance as a metric for image retrieval", IJCV 40 (2000).
"""

from __future__ import annotations

from torch import Tensor

__all__ = ["emd_1d", "emd_circular"]


def _check(p: Tensor, q: Tensor) -> None:
    if p.shape[-1] != q.shape[-1]:
        raise ValueError(f"p and q need the same number of bins, got {p.shape} and {q.shape}")


def emd_1d(p: Tensor, q: Tensor, bin_width: float | None = None) -> Tensor:
    """EMD between histograms on a line: ``sum_k |F_p(k) - F_q(k)| * bin_width``.

    ``F`` is the cumulative sum over the bins; the last term (zero for equal masses) is left out.

    Args:
        p: ``(..., K)`` normalised histograms.
        q: ``(..., K)`` normalised histograms (broadcast against ``p``).
        bin_width: distance between adjacent bins; ``None`` means ``1 / K``.

    Returns:
        ``(...)`` distances.

    Example:
        >>> emd_1d(torch.tensor([1.0, 0, 0, 0]), torch.tensor([0, 0, 0, 1.0]))
        tensor(0.7500)
    """
    _check(p, q)
    k = p.shape[-1]
    h = 1.0 / k if bin_width is None else bin_width
    d = (p - q).cumsum(-1)[..., :-1]
    return d.abs().sum(-1) * h


def emd_circular(p: Tensor, q: Tensor, bin_width: float | None = None) -> Tensor:
    """EMD between histograms on a circle of ``K`` equally spaced bins.

    With ``D_k = F_p(k) - F_q(k)``, the circular EMD is ``min_c sum_k |D_k - c| * bin_width``
    (Werman et al.); the minimiser ``c`` is a median of ``D`` (all bins have the same width, so
    the plain median is the bin-width-weighted one). ``torch.median`` takes the lower median,
    which is a minimiser for even ``K`` too, so the value is exact and autograd gives the
    gradient of the minimum (envelope theorem) wherever the ``D_k`` are distinct.

    Args:
        p: ``(..., K)`` normalised histograms.
        q: ``(..., K)`` normalised histograms (broadcast against ``p``).
        bin_width: distance between adjacent bins; ``None`` means ``1 / K`` (circumference 1).

    Returns:
        ``(...)`` distances.

    Example:
        >>> emd_circular(torch.tensor([1.0, 0, 0, 0]), torch.tensor([0, 0, 0, 1.0]))
        tensor(0.2500)
    """
    _check(p, q)
    k = p.shape[-1]
    h = 1.0 / k if bin_width is None else bin_width
    d = (p - q).cumsum(-1)
    c = d.median(-1, keepdim=True).values
    return (d - c).abs().sum(-1) * h
