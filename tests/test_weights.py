"""Tests of eetorch.filter.weights.LogWeights against scipy and plain numpy."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from scipy.special import log_softmax, logsumexp, softmax

from eetorch.filter import DegenerateWeightsError, InvalidWeightsError, LogWeights

DTYPES = [torch.float32, torch.float64]


@pytest.mark.parametrize("dtype", DTYPES)
def test_against_scipy(dtype):
    lw_np = np.random.default_rng(0).normal(scale=5.0, size=50)
    w = LogWeights(torch.as_tensor(lw_np, dtype=dtype))
    tol = {"rtol": 1e-5, "atol": 1e-6} if dtype == torch.float32 else {"rtol": 1e-12, "atol": 0}
    ref = softmax(lw_np)
    np.testing.assert_allclose(w.normalized.numpy(), ref, **tol)
    np.testing.assert_allclose(w.log_normalized.numpy(), log_softmax(lw_np), **tol)
    np.testing.assert_allclose(float(w.ess), 1.0 / np.sum(ref**2), **tol)
    np.testing.assert_allclose(float(w.log_sum), logsumexp(lw_np), **tol)
    np.testing.assert_allclose(float(w.log_mean), logsumexp(lw_np) - np.log(50), **tol)
    assert w.max_index == int(np.argmax(lw_np))
    assert w.normalized.dtype == dtype and w.ess.dtype == dtype and w.num_particles == 50


@pytest.mark.parametrize("dtype", DTYPES)
def test_very_negative_weights_do_not_underflow(dtype):
    # exp(-1e30) is 0 in any float: linear-scale normalisation would give 0/0.
    lw = torch.full((8,), -1e30, dtype=dtype)
    w = LogWeights(lw)
    assert torch.isfinite(w.normalized).all() and torch.isfinite(w.log_normalized).all()
    torch.testing.assert_close(w.normalized, torch.full((8,), 1 / 8, dtype=dtype))
    torch.testing.assert_close(w.log_normalized, torch.full((8,), -math.log(8), dtype=dtype))
    assert float(w.ess) == pytest.approx(8.0)
    assert float(w.log_mean) == pytest.approx(-1e30, rel=1e-6)

    # Differences survive an enormous offset: same as the shifted weights.
    d = torch.tensor([0.0, -1.0, -2.0, -30.0, float("-inf")], dtype=torch.float64)
    w = LogWeights((d - 1e6).to(dtype))
    np.testing.assert_allclose(w.normalized.double().numpy(), softmax(d.numpy()), rtol=1e-4)


def test_partial_minus_inf():
    lw = torch.tensor([0.0, float("-inf"), math.log(3.0), float("-inf")], dtype=torch.float64)
    w = LogWeights(lw)
    torch.testing.assert_close(w.normalized, torch.tensor([0.25, 0.0, 0.75, 0.0], dtype=lw.dtype))
    assert w.log_normalized[1] == float("-inf")
    assert float(w.ess) == pytest.approx(1 / (0.25**2 + 0.75**2))
    assert float(w.log_mean) == pytest.approx(math.log(4 / 4))
    assert w.max_index == 2


def test_all_minus_inf_raises_named_error():
    with pytest.raises(DegenerateWeightsError, match="all 5"):
        LogWeights(torch.full((5,), float("-inf")))
    assert issubclass(DegenerateWeightsError, ValueError)


def test_nan_and_plus_inf_raise_with_counts():
    lw = torch.zeros(10)
    lw[[1, 4]] = float("nan")
    lw[7] = float("inf")
    with pytest.raises(InvalidWeightsError, match=r"2 NaN and 1 \+inf among 10"):
        LogWeights(lw)
    with pytest.raises(InvalidWeightsError, match=r"0 NaN and 1 \+inf"):
        LogWeights(torch.tensor([0.0, float("inf")]))


@pytest.mark.parametrize(
    ("lw", "error"),
    [
        (torch.zeros(2, 3), ValueError),
        (torch.zeros(0), ValueError),
        (torch.zeros(()), ValueError),
        (torch.zeros(3, dtype=torch.long), TypeError),
        (np.zeros(3), TypeError),
    ],
)
def test_bad_inputs(lw, error):
    with pytest.raises(error):
        LogWeights(lw)


def test_immutable_and_cached():
    w = LogWeights(torch.tensor([0.0, 1.0]))
    with pytest.raises(dataclasses.FrozenInstanceError):
        w.lw = torch.zeros(2)
    assert w.normalized is w.normalized


def test_uniform_and_single_particle():
    u = LogWeights.uniform(4, dtype=torch.float64)
    assert float(u.ess) == pytest.approx(4.0) and float(u.log_sum) == pytest.approx(0.0)
    one = LogWeights(torch.tensor([-123.0]))
    assert float(one.normalized[0]) == 1.0 and float(one.ess) == 1.0
    assert float(one.log_mean) == -123.0 and one.max_index == 0


def test_degenerate_weight_has_ess_one():
    w = LogWeights(torch.tensor([0.0, -1e4, -1e4, -1e4]))
    assert float(w.ess) == pytest.approx(1.0)
