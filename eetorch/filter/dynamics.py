"""Predictive distributions of the particle filter (Sec. 3, eqs. (9) and (11) of the paper).

The paper propagates every particle with a second-order auto-regressive Gaussian:
``s_t ~ N(s_{t-1} + (s_{t-1} - s_{t-2}), sigma^2 I)``. A ``damping`` factor ``d`` scales the
velocity term, ``s_t ~ N(s_{t-1} + d (s_{t-1} - s_{t-2}), diag(sigma^2))``; ``d = 0`` gives the
first-order random walk ``s_t ~ N(s_{t-1}, diag(sigma^2))``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["first_order_predict", "predictive_mean", "second_order_predict"]


def _check_state(x: Tensor, name: str) -> None:
    if not isinstance(x, Tensor) or x.ndim != 2:
        shape = tuple(x.shape) if isinstance(x, Tensor) else type(x).__name__
        raise ValueError(f"{name} must have shape (P, D), got {shape}")
    if not x.is_floating_point():
        raise TypeError(f"{name} must be floating point, got {x.dtype}")


def _as_sigma(sigma: float | Tensor, x: Tensor) -> Tensor:
    if not isinstance(sigma, Tensor):
        if not sigma >= 0:  # also rejects NaN
            raise ValueError(f"sigma must be non-negative, got {sigma!r}")
        return torch.as_tensor(sigma, dtype=x.dtype, device=x.device)
    s = sigma.to(dtype=x.dtype, device=x.device)
    if s.ndim > 1 or (s.ndim == 1 and s.shape[0] != x.shape[1]):
        raise ValueError(
            f"sigma must be a scalar or have shape (D,) = ({x.shape[1]},), got {tuple(s.shape)}"
        )
    if not bool((s >= 0).all()):  # also rejects NaN
        raise ValueError("sigma must be non-negative")
    return s


def predictive_mean(x: Tensor, x_prev: Tensor, damping: float = 1.0) -> Tensor:
    """Mean of the second-order prediction, ``x + damping * (x - x_prev)``.

    Args:
        x: states at ``t - 1``, ``(P, D)``.
        x_prev: states at ``t - 2``, ``(P, D)``.
        damping: factor on the velocity term; 0 ignores ``x_prev``.

    Returns:
        Predicted means ``(P, D)``.
    """
    _check_state(x, "x")
    _check_state(x_prev, "x_prev")
    if x_prev.shape != x.shape:
        raise ValueError(
            f"x_prev must have the shape of x {tuple(x.shape)}, got {tuple(x_prev.shape)}"
        )
    if damping == 0:
        return x.clone()
    return x + damping * (x - x_prev)


def second_order_predict(
    x: Tensor,
    x_prev: Tensor,
    sigma: float | Tensor,
    generator: torch.Generator,
    damping: float = 1.0,
) -> Tensor:
    """Draw ``s_t ~ N(x + damping * (x - x_prev), diag(sigma^2))`` for every particle.

    Args:
        x: states at ``t - 1``, ``(P, D)``.
        x_prev: states at ``t - 2``, ``(P, D)``.
        sigma: noise standard deviation, a scalar or per dimension ``(D,)``.
        generator: random generator on the device of ``x``.
        damping: factor on the velocity term (1 in the paper; 0 gives a random walk).

    Returns:
        Predicted states ``(P, D)``, dtype and device of ``x``.

    Example:
        >>> g = torch.Generator().manual_seed(0)
        >>> x = torch.zeros(4, 3)
        >>> second_order_predict(x, x, 0.1, g).shape
        torch.Size([4, 3])
    """
    mean = predictive_mean(x, x_prev, damping)
    s = _as_sigma(sigma, x)
    noise = torch.randn(x.shape, generator=generator, dtype=x.dtype, device=x.device)
    return mean + noise * s


def first_order_predict(x: Tensor, sigma: float | Tensor, generator: torch.Generator) -> Tensor:
    """Draw ``s_t ~ N(x, diag(sigma^2))`` (the random walk, ``damping = 0``).

    Args:
        x: states at ``t - 1``, ``(P, D)``.
        sigma: noise standard deviation, a scalar or per dimension ``(D,)``.
        generator: random generator on the device of ``x``.

    Returns:
        Predicted states ``(P, D)``.
    """
    return second_order_predict(x, x, sigma, generator, damping=0.0)
