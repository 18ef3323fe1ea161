"""Tests of eetorch.filter.resampling: counts against each scheme's definition."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eetorch.filter import RESAMPLERS, get_resampler
from eetorch.filter.resampling import multinomial, residual, stratified, systematic

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])
NAMES = sorted(RESAMPLERS)


def _gen(seed=0, device="cpu"):
    return torch.Generator(device=device).manual_seed(seed)


def _counts(idx: torch.Tensor, P: int) -> np.ndarray:
    return np.bincount(idx.cpu().numpy(), minlength=P)


def test_registry():
    assert RESAMPLERS == {
        "multinomial": multinomial,
        "residual": residual,
        "stratified": stratified,
        "systematic": systematic,
    }
    assert all(get_resampler(n) is RESAMPLERS[n] for n in NAMES)
    with pytest.raises(ValueError, match="multinomial, residual, stratified, systematic"):
        get_resampler("bootstrap")


@pytest.mark.parametrize("name", NAMES)
def test_unbiased_counts(name):
    """E[N_i] = n w_i: over R repetitions the mean count is within 5 standard errors.

    The standard error is the empirical standard deviation of N_i over the repetitions divided by
    sqrt(R); when N_i never varies (n w_i an integer for the low-variance schemes) the mean must
    be n w_i itself. For multinomial the variance must also be n w_i (1 - w_i).
    """
    w = torch.tensor([0.03, 0.17, 0.0, 0.25, 0.05, 0.3, 0.2], dtype=torch.float64)
    n, R = 9, 20000
    fn, g = RESAMPLERS[name], _gen(1)
    counts = np.stack([_counts(fn(w, n, g), len(w)) for _ in range(R)])
    assert np.all(counts.sum(1) == n)
    expected = n * w.numpy()
    se = counts.std(0, ddof=1) / np.sqrt(R)
    assert np.all(np.abs(counts.mean(0) - expected) <= 5 * se + 1e-12), (counts.mean(0), expected)
    assert np.all(counts[:, 2] == 0)
    if name == "multinomial":
        var = n * w.numpy() * (1 - w.numpy())
        # The sample variance of R draws has relative standard error about sqrt(2 / R) = 1 %
        # (a bit more for skewed counts); allow 6 %.
        nz = var > 0
        assert np.all(np.abs(counts.var(0, ddof=1)[nz] / var[nz] - 1) < 0.06)
    else:
        # The low-variance schemes must beat multinomial on every particle.
        assert np.all(counts.var(0) <= n * w.numpy() * (1 - w.numpy()) + 1e-12)


def _random_weights(rng: np.random.Generator, P: int) -> torch.Tensor:
    w = rng.dirichlet(np.full(P, 0.3))
    w[rng.random(P) < 0.2] = 0.0  # some exact zeros, possibly trailing
    if w.sum() == 0:
        w[0] = 1.0
    return torch.as_tensor(w / w.sum())


def test_systematic_counts_are_floor_or_ceil():
    rng, g = np.random.default_rng(0), _gen(2)
    for _ in range(300):
        P, n = int(rng.integers(1, 40)), int(rng.integers(1, 100))
        w = _random_weights(rng, P)
        c, nw = _counts(systematic(w, n, g), P), n * w.numpy()
        assert np.all(np.abs(c - nw) < 1 + 1e-9), (c, nw)


def test_stratified_counts_within_two():
    # One uniform per stratum: an interval of length n w_i (in strata) holds at least
    # ceil(n w_i) - 2 full strata and meets at most ceil(n w_i) + 1.
    rng, g = np.random.default_rng(1), _gen(3)
    worst = 0.0
    for _ in range(300):
        P, n = int(rng.integers(1, 40)), int(rng.integers(1, 100))
        w = _random_weights(rng, P)
        c, nw = _counts(stratified(w, n, g), P), n * w.numpy()
        assert np.all(np.abs(c - nw) < 2 + 1e-9), (c, nw)
        worst = max(worst, np.abs(c - nw).max())
    assert worst > 1  # unlike systematic, stratified does leave the floor/ceil band


def test_residual_keeps_the_integer_parts():
    rng, g = np.random.default_rng(2), _gen(4)
    for _ in range(300):
        P, n = int(rng.integers(1, 40)), int(rng.integers(1, 100))
        w = _random_weights(rng, P)
        c, floors = _counts(residual(w, n, g), P), np.floor(n * w.numpy() + 1e-9)
        assert np.all(c >= floors) and c.sum() == n
        assert np.all(c - floors <= n - floors.sum())
        assert np.all(c[w.numpy() == 0] == 0)


@pytest.mark.parametrize("name", NAMES)
def test_zero_weights_never_drawn(name):
    # Trailing zeros are the risky case for cumulative sums that end slightly below one.
    w = torch.tensor([1e-8, 0.3, 0.0, 0.7 - 1e-8, 0.0, 0.0], dtype=torch.float32)
    w = w / w.sum()
    idx = torch.cat([RESAMPLERS[name](w, 1000, _gen(s)) for s in range(50)])
    assert set(idx.unique().tolist()) <= {0, 1, 3}


@pytest.mark.parametrize("name", NAMES)
def test_one_hot_weights(name):
    w = torch.zeros(5, dtype=torch.float64)
    w[3] = 1.0
    assert torch.equal(RESAMPLERS[name](w, 11, _gen()), torch.full((11,), 3))


@pytest.mark.parametrize("name", NAMES)
@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_shape_dtype_device_and_determinism(name, device, dtype):
    w = torch.softmax(torch.randn(64, generator=_gen(0), dtype=torch.float64), 0)
    w = w.to(device=device, dtype=dtype)
    fn = get_resampler(name)
    for n in (0, 1, 64, 150):
        idx = fn(w, n, _gen(5, device))
        assert idx.shape == (n,) and idx.dtype == torch.long and idx.device == w.device
        assert n == 0 or (0 <= int(idx.min()) and int(idx.max()) < 64)
    a, b, c = (fn(w, 500, _gen(s, device)) for s in (5, 5, 6))
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


@pytest.mark.parametrize("name", NAMES)
def test_input_validation(name):
    fn = RESAMPLERS[name]
    with pytest.raises(ValueError, match=r"\(P,\)"):
        fn(torch.ones(2, 2) / 4, 3, _gen())
    with pytest.raises(ValueError, match="non-negative"):
        fn(torch.ones(4) / 4, -1, _gen())
    with pytest.raises(TypeError, match="floating"):
        fn(torch.ones(4, dtype=torch.long), 3, _gen())
