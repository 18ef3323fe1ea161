"""Tests of eetorch.filter.dynamics: moments and shape of the predictive distributions."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy import stats

from eetorch.filter import first_order_predict, predictive_mean, second_order_predict

N = 20000  # draws; standard errors below are for this many


def _gen(seed=0):
    return torch.Generator().manual_seed(seed)


@pytest.mark.parametrize("damping", [1.0, 0.5, 0.0])
@pytest.mark.parametrize("sigma", [0.3, torch.tensor([0.1, 0.5, 2.0], dtype=torch.float64)])
def test_moments_against_definition(damping, sigma):
    rng = np.random.default_rng(1)
    x_np, xp_np = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    x, xp = torch.as_tensor(x_np), torch.as_tensor(xp_np)
    s = second_order_predict(x, xp, sigma, _gen(), damping=damping).numpy()
    sd = np.broadcast_to(np.asarray(sigma, dtype=float), (3,))
    # Residuals from the definition, computed in numpy: N(0, diag(sd^2)) independent of the rows.
    r = s - (x_np + damping * (x_np - xp_np))
    # Mean: standard error sd / sqrt(N); 5 standard errors.
    assert np.all(np.abs(r.mean(0)) < 5 * sd / np.sqrt(N))
    # Covariance entries: SE of a sample covariance is sd_i sd_j sqrt((1 + [i == j]) / N).
    cov = np.cov(r, rowvar=False)
    se = np.outer(sd, sd) * np.sqrt((1 + np.eye(3)) / N)
    assert np.all(np.abs(cov - np.diag(sd**2)) < 5 * se)
    # Gaussian shape, and no dependence on the state.
    for d in range(3):
        assert stats.kstest(r[:, d] / sd[d], "norm").pvalue > 1e-3
    assert np.abs(np.corrcoef(r[:, 0], x_np[:, 0])[0, 1]) < 5 / np.sqrt(N)


def test_mean_of_one_state_many_draws():
    x = torch.tensor([[1.0, -2.0]]).repeat(N, 1)
    xp = torch.tensor([[0.5, -1.0]]).repeat(N, 1)
    s = second_order_predict(x, xp, 0.2, _gen(3))
    expected = torch.tensor([1.5, -3.0])  # x + (x - x_prev)
    assert torch.all((s.mean(0) - expected).abs() < 5 * 0.2 / N**0.5)
    assert torch.all((s.std(0) - 0.2).abs() < 5 * 0.2 / (2 * N) ** 0.5)


def test_zero_noise_is_the_mean_exactly():
    x, xp = torch.randn(5, 4, generator=_gen(1)), torch.randn(5, 4, generator=_gen(2))
    assert torch.equal(second_order_predict(x, xp, 0.0, _gen()), x + (x - xp))
    assert torch.equal(predictive_mean(x, xp, 0.0), x)
    assert torch.equal(predictive_mean(x, xp, 0.5), x + 0.5 * (x - xp))


def test_first_order_ignores_previous_state():
    x = torch.randn(7, 3, generator=_gen(1))
    a = first_order_predict(x, 0.1, _gen(5))
    b = second_order_predict(x, torch.full_like(x, 1e6), 0.1, _gen(5), damping=0.0)
    assert torch.equal(a, b)
    assert not torch.equal(a, x)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtype_device_and_determinism(dtype):
    x = torch.zeros(6, 2, dtype=dtype)
    a = second_order_predict(x, x, torch.tensor([0.1, 0.2]), _gen(9))
    b = second_order_predict(x, x, torch.tensor([0.1, 0.2]), _gen(9))
    c = second_order_predict(x, x, torch.tensor([0.1, 0.2]), _gen(10))
    assert a.dtype == dtype and a.device == x.device and a.shape == (6, 2)
    assert torch.equal(a, b) and not torch.equal(a, c)


@pytest.mark.parametrize(
    ("x", "xp", "sigma", "error", "match"),
    [
        (torch.zeros(4), torch.zeros(4), 0.1, ValueError, r"\(P, D\)"),
        (torch.zeros(4, 3), torch.zeros(5, 3), 0.1, ValueError, "x_prev"),
        (torch.zeros(4, 3), torch.zeros(4, 3), torch.ones(2), ValueError, r"\(3,\)"),
        (torch.zeros(4, 3), torch.zeros(4, 3), -0.1, ValueError, "non-negative"),
        (torch.zeros(4, 3), torch.zeros(4, 3), torch.tensor([0.1, -1, 0]), ValueError, "non-neg"),
        (torch.zeros(4, 3, dtype=torch.long), torch.zeros(4, 3), 0.1, TypeError, "floating"),
    ],
)
def test_errors(x, xp, sigma, error, match):
    with pytest.raises(error, match=match):
        second_order_predict(x, xp, sigma, _gen())
