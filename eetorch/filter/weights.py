"""Log-scale importance weights of a particle filter.

Weights are kept as unnormalised log-weights ``lw`` of shape ``(P,)`` and everything else is
derived in the log domain (softmax with the maximum subtracted), so nothing underflows even when
every particle's log-likelihood is around ``-1e30``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import torch
from torch import Tensor

__all__ = ["DegenerateWeightsError", "InvalidWeightsError", "LogWeights"]


class InvalidWeightsError(ValueError):
    """Raised when log-weights contain NaN or ``+inf`` entries."""


class DegenerateWeightsError(ValueError):
    """Raised when every log-weight is ``-inf`` (no particle explains the observation)."""


@dataclass(frozen=True)
class LogWeights:
    """Immutable unnormalised log-weights of ``P`` particles.

    Construction validates the weights: ``lw`` must be a floating tensor of shape ``(P,)`` with
    ``P >= 1``, no NaN and no ``+inf`` entries (:class:`InvalidWeightsError`, giving the counts),
    and at least one entry above ``-inf`` (:class:`DegenerateWeightsError`). Validation reads a few
    scalars back from the device once per object. Derived quantities are cached.

    Attributes:
        lw: unnormalised log-weights ``(P,)``.

    Example:
        >>> w = LogWeights(torch.tensor([-1e30, -1e30 + 1e24, float("-inf")]))
        >>> w.normalized.shape
        torch.Size([3])
    """

    lw: Tensor

    def __post_init__(self) -> None:
        lw = self.lw
        if not isinstance(lw, Tensor):
            raise TypeError(f"LogWeights expects a torch.Tensor, got {type(lw).__name__}")
        if lw.ndim != 1 or lw.shape[0] < 1:
            raise ValueError(f"LogWeights expects shape (P,) with P >= 1, got {tuple(lw.shape)}")
        if not lw.is_floating_point():
            raise TypeError(f"LogWeights expects a floating dtype, got {lw.dtype}")
        counts = torch.stack(
            [torch.isnan(lw).sum(), torch.isposinf(lw).sum(), torch.isneginf(lw).sum()]
        ).tolist()
        n_nan, n_posinf, n_neginf = counts
        if n_nan or n_posinf:
            raise InvalidWeightsError(
                f"log-weights must not be NaN or +inf: {n_nan} NaN and {n_posinf} +inf "
                f"among {lw.shape[0]} particles"
            )
        if n_neginf == lw.shape[0]:
            raise DegenerateWeightsError(
                f"all {lw.shape[0]} log-weights are -inf: no particle has positive likelihood"
            )

    @classmethod
    def uniform(
        cls,
        num_particles: int,
        dtype: torch.dtype | None = None,
        device: torch.device | str | None = None,
    ) -> LogWeights:
        """Equal, normalised weights: ``lw = -log P`` everywhere, shape ``(P,)``."""
        lw = torch.full((num_particles,), -math.log(num_particles), dtype=dtype, device=device)
        return cls(lw)

    @property
    def num_particles(self) -> int:
        """Number of particles ``P``."""
        return self.lw.shape[0]

    @cached_property
    def log_normalized(self) -> Tensor:
        """Normalised log-weights ``(P,)``: ``lw - logsumexp(lw)``."""
        return torch.log_softmax(self.lw, dim=0)

    @cached_property
    def normalized(self) -> Tensor:
        """Normalised weights ``(P,)`` summing to one (softmax of ``lw``)."""
        return torch.softmax(self.lw, dim=0)

    @cached_property
    def log_sum(self) -> Tensor:
        """``log sum_i exp(lw_i)`` as a 0-dim tensor."""
        return torch.logsumexp(self.lw, dim=0)

    @cached_property
    def log_mean(self) -> Tensor:
        """``log (1/P) sum_i exp(lw_i)`` as a 0-dim tensor.

        When ``lw`` are the log-likelihoods of equally weighted particles this is the
        log-evidence increment ``log p(y_t | y_{1:t-1})``.
        """
        return self.log_sum - math.log(self.num_particles)

    @cached_property
    def ess(self) -> Tensor:
        """Effective sample size ``1 / sum_i w_i^2`` as a 0-dim tensor, in ``[1, P]``."""
        return 1.0 / self.normalized.square().sum()

    @cached_property
    def max_index(self) -> int:
        """Index of the particle with the largest weight (the first one on ties)."""
        return int(torch.argmax(self.lw).item())
