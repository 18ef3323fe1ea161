"""Resampling schemes of the particle filter, in one registry.

Every scheme has the signature ``fn(weights, n, generator) -> indices``: ``weights`` are the
normalised weights ``(P,)``, ``n`` the number of draws and ``indices`` an ``(n,)`` long tensor on
the device of ``weights``, each ``N_i = #{k : indices_k = i}`` with ``E[N_i] = n w_i``.
All schemes invert the cumulative sum with ``torch.searchsorted``; the cumulative sum is divided
by its last entry so that it ends at exactly one and particles of zero weight are never drawn.
The generator must live on the device of ``weights``.

- ``multinomial``: ``n`` independent draws (the scheme of the paper).
- ``stratified``: one uniform in each stratum ``[k/n, (k+1)/n)``; ``|N_i - n w_i| < 2``.
- ``systematic``: one uniform shifted over all strata; ``N_i`` is ``floor(n w_i)`` or
  ``ceil(n w_i)``.
- ``residual``: ``floor(n w_i)`` copies of each particle, the remaining draws multinomial on the
  fractional parts; ``N_i >= floor(n w_i)``.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import Tensor

__all__ = [
    "RESAMPLERS",
    "Resampler",
    "get_resampler",
    "multinomial",
    "residual",
    "stratified",
    "systematic",
]

Resampler = Callable[[Tensor, int, torch.Generator], Tensor]


def _check(weights: Tensor, n: int) -> None:
    if not isinstance(weights, Tensor) or weights.ndim != 1 or weights.shape[0] < 1:
        shape = tuple(weights.shape) if isinstance(weights, Tensor) else type(weights).__name__
        raise ValueError(f"weights must have shape (P,) with P >= 1, got {shape}")
    if not weights.is_floating_point():
        raise TypeError(f"weights must be floating point, got {weights.dtype}")
    if int(n) != n or n < 0:
        raise ValueError(f"number of draws n must be a non-negative integer, got {n!r}")


def _invert_cdf(weights: Tensor, u: Tensor) -> Tensor:
    """Indices ``i`` with ``C_{i-1} <= u < C_i`` for uniforms ``u`` in ``[0, 1)``, ``(n,)``."""
    cdf = torch.cumsum(weights, dim=0)
    cdf = cdf / cdf[-1]  # ends at exactly 1; trailing zero weights become exactly 1 too
    idx = torch.searchsorted(cdf, u, right=True)
    return idx.clamp_(max=weights.shape[0] - 1)


def _uniforms(weights: Tensor, m: int, generator: torch.Generator) -> Tensor:
    """``m`` uniforms in ``[0, 1)`` ``(m,)``, of the dtype and on the device of ``weights``."""
    return torch.rand(m, generator=generator, dtype=weights.dtype, device=weights.device)


def _strata(weights: Tensor, n: int, u: Tensor) -> Tensor:
    """Indices ``(n,)`` drawn at ``(k + u_k) / n``, ``k = 0 .. n-1``, for ``u`` ``(n,)`` or
    ``(1,)`` in ``[0, 1)``: in increasing order."""
    k = torch.arange(n, dtype=weights.dtype, device=weights.device)
    return _invert_cdf(weights, (k + u) / n)


def multinomial(weights: Tensor, n: int, generator: torch.Generator) -> Tensor:
    """``n`` independent draws from the categorical distribution ``weights``.

    Args:
        weights: normalised weights ``(P,)``.
        n: number of draws.
        generator: random generator on the device of ``weights``.

    Returns:
        Ancestor indices ``(n,)``, long.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> multinomial(torch.tensor([0.2, 0.8]), 5, g).shape
        torch.Size([5])
    """
    _check(weights, n)
    return _invert_cdf(weights, _uniforms(weights, n, generator))


def stratified(weights: Tensor, n: int, generator: torch.Generator) -> Tensor:
    """Stratified resampling: ``u_k = (k + U_k) / n`` with independent ``U_k ~ U[0, 1)``.

    Args and returns as :func:`multinomial`; the ancestor indices ``(n,)`` in increasing order.
    """
    _check(weights, n)
    return _strata(weights, n, _uniforms(weights, n, generator))


def systematic(weights: Tensor, n: int, generator: torch.Generator) -> Tensor:
    """Systematic resampling: ``u_k = (k + U) / n`` with a single ``U ~ U[0, 1)``.

    Args and returns as :func:`multinomial`; the ancestor indices ``(n,)`` in increasing order.
    """
    _check(weights, n)
    return _strata(weights, n, _uniforms(weights, 1, generator))


def residual(weights: Tensor, n: int, generator: torch.Generator) -> Tensor:
    """Residual resampling: ``floor(n w_i)`` copies, then multinomial on the remainders.

    The number of remaining draws ``R = n - sum_i floor(n w_i)`` is read back from the device.
    Args and returns as :func:`multinomial`; the ancestor indices ``(n,)``: the deterministic
    copies first, in increasing order, then the ``R`` multinomial draws.
    """
    _check(weights, n)
    w = weights / weights.sum()
    nw = n * w
    floors = torch.floor(nw)
    copies = floors.long()
    det = torch.repeat_interleave(torch.arange(w.shape[0], device=w.device), copies)[:n]
    rest = n - det.shape[0]
    if rest == 0:
        return det
    remainder = (nw - floors).clamp_(min=0)
    if not bool(remainder.any()):  # rounding left draws but no fractional mass
        remainder = w
    return torch.cat([det, multinomial(remainder, rest, generator)])


RESAMPLERS: dict[str, Resampler] = {
    "multinomial": multinomial,
    "residual": residual,
    "stratified": stratified,
    "systematic": systematic,
}


def get_resampler(name: str) -> Resampler:
    """The resampling function registered under ``name`` in :data:`RESAMPLERS`.

    Raises:
        ValueError: ``name`` is not registered; the message lists the valid names.
    """
    try:
        return RESAMPLERS[name]
    except (KeyError, TypeError):
        valid = ", ".join(sorted(RESAMPLERS))
        raise ValueError(f"unknown resampler {name!r}; valid names: {valid}") from None
