import numpy as np
import pytest
import torch

from eetorch.histograms import entropy, soft_histogram


def _linear_reference(values, weights, bins, lo, hi, circular):
    """Plain loop: each value split linearly between its two nearest bin centres."""
    h = np.zeros(bins)
    width = (hi - lo) / bins
    for v, w in zip(values, weights):
        pos = (v - lo) / width - 0.5
        if circular:
            pos = pos % bins
        else:
            pos = min(max(pos, 0.0), bins - 1)
        i0 = int(np.floor(pos))
        f = pos - i0
        i1 = (i0 + 1) % bins if circular else min(i0 + 1, bins - 1)
        h[i0 % bins] += w * (1 - f)
        h[i1] += w * f
    return h / h.sum()


@pytest.mark.parametrize("circular", [False, True])
def test_bin_centres_equal_numpy_histogram(circular):
    rng = np.random.default_rng(0)
    K, lo, hi = 12, -1.0, 2.0
    centres = lo + (np.arange(K) + 0.5) * (hi - lo) / K
    v = rng.choice(centres, size=(4, 200))
    w = rng.random((4, 200))
    got = soft_histogram(torch.tensor(v), torch.tensor(w), K, lo, hi, circular=circular).numpy()
    for i in range(4):
        ref, _ = np.histogram(v[i], bins=K, range=(lo, hi), weights=w[i])
        np.testing.assert_allclose(got[i], ref / ref.sum(), atol=1e-12)


@pytest.mark.parametrize("kernel", ["gaussian", "triangular"])
@pytest.mark.parametrize("circular", [False, True])
def test_tiny_bandwidth_is_hard_histogram(kernel, circular):
    rng = np.random.default_rng(1)
    K, lo, hi = 10, 0.0, 1.0
    # keep values away from bin edges so that the nearest centre is the containing bin
    idx = rng.integers(0, K, size=(3, 300))
    v = (idx + 0.5 + rng.uniform(-0.4, 0.4, size=idx.shape)) / K
    w = rng.random(idx.shape)
    got = soft_histogram(
        torch.tensor(v),
        torch.tensor(w),
        K,
        lo,
        hi,
        circular=circular,
        bandwidth=1e-3,
        kernel=kernel,
    ).numpy()
    for i in range(3):
        ref, _ = np.histogram(v[i], bins=K, range=(lo, hi), weights=w[i])
        np.testing.assert_allclose(got[i], ref / ref.sum(), atol=1e-9)


@pytest.mark.parametrize("circular", [False, True])
def test_linear_kernel_equals_loop(circular):
    rng = np.random.default_rng(2)
    K, lo, hi = 8, -np.pi, np.pi
    v = rng.uniform(-4.5, 4.5, size=(3, 50))  # includes values beyond the range
    w = rng.random((3, 50))
    fast = soft_histogram(torch.tensor(v), torch.tensor(w), K, lo, hi, circular=circular)
    # the dense path with the same (triangular, width 1) kernel
    dense = soft_histogram(
        torch.tensor(v), torch.tensor(w), K, lo, hi, circular=circular, bandwidth=1.0 + 1e-15
    )
    for i in range(3):
        ref = _linear_reference(v[i], w[i], K, lo, hi, circular)
        np.testing.assert_allclose(fast[i].numpy(), ref, atol=1e-12)
        np.testing.assert_allclose(dense[i].numpy(), ref, atol=1e-12)


def test_circular_wrap():
    K = 4
    # lo is halfway between the last and the first bin centre
    x = torch.tensor([[0.0]], dtype=torch.float64)
    h = soft_histogram(x, None, K, 0.0, 1.0, circular=True, eps=0.0)
    np.testing.assert_allclose(h[0].numpy(), [0.5, 0, 0, 0.5], atol=1e-12)
    h = soft_histogram(x, None, K, 0.0, 1.0, eps=0.0)
    np.testing.assert_allclose(h[0].numpy(), [1.0, 0, 0, 0], atol=1e-12)
    # a full period changes nothing, a shift by one bin rolls the histogram
    rng = np.random.default_rng(3)
    v = torch.tensor(rng.uniform(0, 1, size=(2, 40)))
    for kernel, bw in [("triangular", 1.0), ("gaussian", 0.7), ("triangular", 2.5)]:
        kw = dict(circular=True, kernel=kernel, bandwidth=bw)
        h0 = soft_histogram(v, None, K, 0.0, 1.0, **kw)
        torch.testing.assert_close(soft_histogram(v + 3.0, None, K, 0.0, 1.0, **kw), h0)
        # far from the base period (the remainder path of the linear kernel)
        torch.testing.assert_close(soft_histogram(v - 40.0, None, K, 0.0, 1.0, **kw), h0)
        torch.testing.assert_close(
            soft_histogram(v + 1.0 / K, None, K, 0.0, 1.0, **kw), h0.roll(1, -1)
        )


def test_normalised_and_empty_is_uniform():
    v = torch.rand(5, 30, dtype=torch.float64)
    w = torch.rand(5, 30, dtype=torch.float64)
    w[2] = 0.0
    h = soft_histogram(v, w, 7, 0.0, 1.0, kernel="gaussian")
    torch.testing.assert_close(h.sum(-1), torch.ones(5, dtype=torch.float64))
    torch.testing.assert_close(h[2], torch.full((7,), 1 / 7, dtype=torch.float64))
    assert torch.all(h >= 0)


@pytest.mark.parametrize(
    "kernel,bw,circular",
    [("triangular", 1.0, False), ("triangular", 1.0, True), ("gaussian", 0.8, True)],
)
def test_gradcheck(kernel, bw, circular):
    g = torch.Generator().manual_seed(4)
    v = (torch.rand(2, 20, generator=g, dtype=torch.float64) * 0.9 + 0.05).requires_grad_()
    w = torch.rand(2, 20, generator=g, dtype=torch.float64).requires_grad_()
    f = lambda v, w: soft_histogram(v, w, 6, 0.0, 1.0, circular, bw, kernel)  # noqa: E731
    assert torch.autograd.gradcheck(f, (v, w), eps=1e-7, atol=1e-6)
    out = f(v, w)
    out[:, 1].sum().backward()
    assert torch.isfinite(v.grad).all() and torch.isfinite(w.grad).all()
    assert v.grad.abs().sum() > 0


def test_float32_and_errors():
    h = soft_histogram(torch.rand(3, 10), torch.rand(3, 10), 5, 0.0, 1.0)
    assert h.dtype == torch.float32 and h.shape == (3, 5)
    with pytest.raises(ValueError, match="kernel"):
        soft_histogram(torch.rand(3), None, 5, 0.0, 1.0, kernel="box")
    with pytest.raises(ValueError, match="hi > lo"):
        soft_histogram(torch.rand(3), None, 5, 1.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        soft_histogram(torch.tensor([0.5, float("nan")]), None, 5, 0.0, 1.0)
    assert soft_histogram(torch.zeros(2, 0), None, 4, 0.0, 1.0).shape == (2, 4)


def test_entropy_against_scipy():
    from scipy.stats import entropy as sp_entropy

    p = torch.softmax(torch.randn(4, 9, dtype=torch.float64), -1)
    p[0, :4] = 0.0
    p[0] /= p[0].sum()
    np.testing.assert_allclose(entropy(p).numpy(), sp_entropy(p.numpy(), axis=-1), rtol=1e-12)
