import cv2
import numpy as np
import ot
import pytest
import torch

from eetorch.emd import emd_1d, emd_circular


def _random_hists(rng, n, k, sparse=False):
    p = rng.random((n, k)) ** 3
    if sparse:
        p[rng.random((n, k)) < 0.4] = 0.0
        p[:, 0] += 1e-3
    return p / p.sum(-1, keepdims=True)


@pytest.mark.parametrize("k", [5, 16, 33])
def test_linear_against_pot(k):
    rng = np.random.default_rng(k)
    p, q = _random_hists(rng, 20, k), _random_hists(rng, 20, k, sparse=True)
    got = emd_1d(torch.tensor(p), torch.tensor(q)).numpy()
    x = (np.arange(k) + 0.5) / k
    ref = np.array([ot.wasserstein_1d(x, x, p[i], q[i], p=1) for i in range(20)])
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("k", [5, 16, 33])
def test_circular_against_pot(k):
    rng = np.random.default_rng(100 + k)
    p, q = _random_hists(rng, 20, k), _random_hists(rng, 20, k, sparse=True)
    got = emd_circular(torch.tensor(p), torch.tensor(q)).numpy()
    x = (np.arange(k) + 0.5) / k  # positions on the unit-circumference circle
    ref = np.array([ot.wasserstein_circle(x, x, p[i], q[i], p=1)[0] for i in range(20)])
    np.testing.assert_allclose(got, ref, rtol=1e-10, atol=1e-12)


def _cv2_emd(p, q, cost=None, positions=None):
    if cost is None:
        s1 = np.column_stack([p, positions]).astype(np.float32)
        s2 = np.column_stack([q, positions]).astype(np.float32)
        return cv2.EMD(s1, s2, cv2.DIST_L1)[0]
    s1, s2 = p[:, None].astype(np.float32), q[:, None].astype(np.float32)
    return cv2.EMD(s1, s2, cv2.DIST_USER, cost=cost.astype(np.float32))[0]


@pytest.mark.parametrize("k", [8, 16])
def test_against_opencv(k):
    # cv2.EMD solves the transport problem in float32; it still agrees to < 1e-5
    rng = np.random.default_rng(200 + k)
    p, q = _random_hists(rng, 10, k), _random_hists(rng, 10, k)
    x = (np.arange(k) + 0.5) / k
    i = np.arange(k)
    ring = np.abs(i[:, None] - i[None, :])
    circ_cost = np.minimum(ring, k - ring) / k
    lin = emd_1d(torch.tensor(p), torch.tensor(q)).numpy()
    circ = emd_circular(torch.tensor(p), torch.tensor(q)).numpy()
    for j in range(10):
        np.testing.assert_allclose(lin[j], _cv2_emd(p[j], q[j], positions=x), rtol=1e-5)
        np.testing.assert_allclose(circ[j], _cv2_emd(p[j], q[j], cost=circ_cost), rtol=1e-5)


def test_units_and_simple_values():
    p = torch.tensor([1.0, 0, 0, 0], dtype=torch.float64)
    q = torch.tensor([0, 0, 0, 1.0], dtype=torch.float64)
    assert emd_1d(p, q).item() == pytest.approx(0.75)
    assert emd_1d(p, q, bin_width=1.0).item() == pytest.approx(3.0)
    assert emd_circular(p, q).item() == pytest.approx(0.25)
    assert emd_circular(p, q, bin_width=1.0).item() == pytest.approx(1.0)
    assert emd_circular(p, p).item() == 0.0
    # rotation invariance of the circular distance
    rng = np.random.default_rng(5)
    a, b = (torch.tensor(h) for h in _random_hists(rng, 2, 9))
    assert emd_circular(a.roll(3), b.roll(3)).item() == pytest.approx(emd_circular(a, b).item())


def test_broadcast_and_shape_error():
    p = torch.softmax(torch.randn(6, 4, 10), -1)
    q = torch.softmax(torch.randn(4, 10), -1)
    assert emd_1d(p, q).shape == (6, 4)
    assert emd_circular(p, q).shape == (6, 4)
    with pytest.raises(ValueError, match="bins"):
        emd_1d(p, torch.rand(4, 9))


def test_gradcheck():
    g = torch.Generator().manual_seed(0)
    p = torch.softmax(torch.randn(3, 9, generator=g, dtype=torch.float64), -1).requires_grad_()
    q = torch.softmax(torch.randn(3, 9, generator=g, dtype=torch.float64), -1).requires_grad_()
    assert torch.autograd.gradcheck(emd_1d, (p, q))
    assert torch.autograd.gradcheck(emd_circular, (p, q))
    # even number of bins: the lower median is a minimiser, its gradient the envelope gradient
    p8 = torch.softmax(torch.randn(3, 8, generator=g, dtype=torch.float64), -1).requires_grad_()
    q8 = torch.softmax(torch.randn(3, 8, generator=g, dtype=torch.float64), -1)
    assert torch.autograd.gradcheck(lambda a: emd_circular(a, q8), (p8,))
