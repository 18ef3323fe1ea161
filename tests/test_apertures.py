import math

import cv2
import numpy as np
import pytest
import torch
from helpers import numpy_bilinear

from eetorch.apertures import (
    aperture_covariance,
    limb_apertures,
    sample_apertures,
    sample_grid,
    sample_points,
)
from eetorch.features import compute_features


def test_covariance_eqs_17_18():
    rng = np.random.default_rng(0)
    seg = torch.tensor(rng.uniform(0, 100, size=(5, 3, 2, 2)))
    width = torch.tensor([0.1, 0.3, 1.0], dtype=torch.float64)
    ap = limb_apertures(seg, width)
    cov = aperture_covariance(ap).numpy()
    s, e = seg[..., 0, :].numpy(), seg[..., 1, :].numpy()
    np.testing.assert_allclose(ap.mean.numpy(), (s + e) / 2)
    d = np.linalg.norm(e - s, axis=-1)
    for p in range(5):
        for n in range(3):
            evals, evecs = np.linalg.eigh(cov[p, n])  # ascending
            lam1 = (d[p, n] / 2 / 2.5) ** 2
            lam2 = width[n].item() * lam1
            np.testing.assert_allclose(sorted(evals), sorted([lam1, lam2]), rtol=1e-12)
            u = (e[p, n] - s[p, n]) / d[p, n]
            np.testing.assert_allclose(cov[p, n] @ u, lam1 * u, atol=1e-9)
    assert 2.5 * ap.sd1[0, 0].item() == pytest.approx(d[0, 0] / 2)


def test_zero_length_guard():
    seg = torch.zeros(1, 1, 2, 2, dtype=torch.float64, requires_grad=True)
    ap = limb_apertures(seg, torch.tensor([0.5], dtype=torch.float64), min_length=1.0)
    np.testing.assert_allclose(ap.v1.detach().numpy(), [[[1.0, 0.0]]])
    np.testing.assert_allclose(ap.sd1.detach().numpy(), [[1.0 / 5.0]])
    (ap.sd1.sum() + ap.v1.sum()).backward()
    assert torch.isfinite(seg.grad).all()


def test_sample_points_in_principal_frame():
    seg = torch.tensor([[[[10.0, 20.0], [40.0, 60.0]]]], dtype=torch.float64)
    ap = limb_apertures(seg, torch.tensor([0.2], dtype=torch.float64))
    pts, wgt = sample_points(ap, 5)
    a, b, w = sample_grid(5, torch.float64)
    rel = pts[0, 0] - ap.mean[0, 0]
    torch.testing.assert_close(rel @ ap.v1[0, 0] / ap.sd1[0, 0], a)
    torch.testing.assert_close(rel @ ap.v2[0, 0] / ap.sd2[0, 0], b)
    torch.testing.assert_close(wgt, torch.exp(-(a**2 + b**2) / 2))
    # the extreme samples along the limb are the segment's endpoints
    torch.testing.assert_close(pts[0, 0, 2], seg[0, 0, 0])
    torch.testing.assert_close(pts[0, 0, -3], seg[0, 0, 1])


def test_sampling_matches_explicit_bilinear_and_remap():
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.random((40, 50, 3)), (0, 0), 2.0).transpose(2, 0, 1)
    f = compute_features(torch.tensor(img))
    # one segment inside, one crossing the left border, one fully outside
    seg = torch.tensor(
        [[[[10.0, 10.0], [30.0, 25.0]], [[-4.0, 20.0], [8.0, 22.0]], [[-90.0, 5], [-60, 9]]]],
        dtype=torch.float64,
    )
    width = torch.tensor([0.3, 0.5, 0.2], dtype=torch.float64)
    s = sample_apertures(f, seg, width, patch=9)
    pts, wgt = sample_points(limb_apertures(seg, width), 9)
    x, y = pts[..., 0].numpy(), pts[..., 1].numpy()
    sat = numpy_bilinear(f.saturation.numpy(), x, y)
    np.testing.assert_allclose(s.saturation.numpy(), sat, atol=1e-12)
    np.testing.assert_allclose(s.magnitude.numpy(), numpy_bilinear(f.beta.numpy(), x, y))
    # OpenCV remap agrees (it quantises the fractional position to 1/32 pixel)
    remap = cv2.remap(
        f.saturation.numpy().astype(np.float32),
        x[0].astype(np.float32),
        y[0].astype(np.float32),
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_REPLICATE,
    )
    np.testing.assert_allclose(s.saturation[0].numpy(), remap, atol=5e-3)
    cover = np.clip(np.minimum(x + 1, 50 - x), 0, 1) * np.clip(np.minimum(y + 1, 40 - y), 0, 1)
    np.testing.assert_allclose(s.weight.numpy(), wgt.numpy() * cover, atol=1e-12)
    assert s.weight[0, 0].min() > 0 and s.weight[0, 2].max() == 0
    assert 0 < (s.weight[0, 1] == 0).sum() < s.weight.shape[-1]


def test_gradients_through_border_coverage():
    f = compute_features(torch.rand(3, 30, 40, dtype=torch.float64))
    seg = torch.tensor(
        [[[[-3.0, 10.0], [12.0, 14.0]], [[20.0, 10.0], [25.0, 20.0]]]], dtype=torch.float64
    )
    seg = (seg + 0.137).requires_grad_()  # off the pixel grid, where bilinear sampling has kinks
    width = torch.tensor([0.4, 0.3], dtype=torch.float64)
    s = sample_apertures(f, seg, width, 5)
    assert s.weight[0, 0].min() < s.weight[0, 0].max() * 1e-3  # some samples outside
    for name in ("weight", "saturation", "magnitude"):
        fn = lambda x, name=name: getattr(sample_apertures(f, x, width, 5), name)  # noqa: E731
        assert torch.autograd.gradcheck(fn, (seg,))


def test_orientation_in_aperture_frame_on_ramp():
    h, w = 40, 40
    ramp = np.tile(np.arange(w, dtype=np.float64) / w, (h, 1))
    f = compute_features(torch.tensor(np.stack([ramp] * 3)))
    seg = torch.tensor(
        [[[[10.0, 20.0], [30.0, 20.0]], [[20.0, 10.0], [20.0, 30.0]], [[30.0, 20.0], [10.0, 20]]]],
        dtype=torch.float64,
    )
    s = sample_apertures(f, seg, torch.full((3,), 0.1, dtype=torch.float64), patch=6)
    # gradient +x: along limb 0, at -90 degrees from limb 1 (v1 = +y), opposite to limb 2
    psi = s.orientation()
    np.testing.assert_allclose(psi[0, 0].numpy(), 0.0, atol=1e-12)
    np.testing.assert_allclose(psi[0, 1].numpy(), -math.pi / 2, atol=1e-12)
    np.testing.assert_allclose(np.cos(psi[0, 2].numpy()), -1.0, atol=1e-12)  # +-pi
    assert psi.min() >= -math.pi and psi.max() <= math.pi
    unsigned = s.orientation(math.pi)
    np.testing.assert_allclose(unsigned[0, 1].numpy(), math.pi / 2, atol=1e-12)
    np.testing.assert_allclose(np.sin(unsigned[0, 2].numpy()), 0.0, atol=1e-12)


def test_orientation_equals_projected_gradient_angle():
    rng = np.random.default_rng(5)
    img = cv2.GaussianBlur(rng.random((40, 50, 3)), (0, 0), 1.5).transpose(2, 0, 1)
    f = compute_features(torch.tensor(img))
    seg = torch.tensor(rng.uniform(0, 40, size=(3, 4, 2, 2)))
    width = torch.full((4,), 0.3, dtype=torch.float64)
    s = sample_apertures(f, seg, width, patch=7)
    pts, _ = sample_points(limb_apertures(seg, width), 7)
    x, y = pts[..., 0].numpy(), pts[..., 1].numpy()
    gx = numpy_bilinear(f.gx.numpy(), x, y)
    gy = numpy_bilinear(f.gy.numpy(), x, y)
    d = (seg[:, :, 1] - seg[:, :, 0]).numpy()
    v1 = d / np.linalg.norm(d, axis=-1, keepdims=True)
    g1 = gx * v1[..., None, 0] + gy * v1[..., None, 1]
    g2 = -gx * v1[..., None, 1] + gy * v1[..., None, 0]
    ref = np.arctan2(g2, g1)
    got = s.orientation().numpy()
    diff = np.angle(np.exp(1j * (got - ref)))  # circular difference
    np.testing.assert_allclose(diff, 0.0, atol=1e-10)


def test_rotation_invariance():
    """Rotating image and segment by 90 degrees leaves every aperture sample unchanged."""
    rng = np.random.default_rng(2)
    img = cv2.GaussianBlur(rng.random((40, 60, 3)), (0, 0), 1.5)
    rot = np.ascontiguousarray(np.rot90(img, 1))  # new[i, j] = old[j, W - 1 - i]
    f0 = compute_features(torch.tensor(img.transpose(2, 0, 1).copy()))
    f1 = compute_features(torch.tensor(rot.transpose(2, 0, 1).copy()))
    seg = torch.tensor(rng.uniform([10, 10], [50, 30], size=(2, 3, 2, 2)))
    seg_rot = torch.stack([seg[..., 1], 59 - seg[..., 0]], dim=-1)  # (x, y) -> (y, W - 1 - x)
    width = torch.tensor([0.2, 0.4, 0.3], dtype=torch.float64)
    s0 = sample_apertures(f0, seg, width, patch=8)
    s1 = sample_apertures(f1, seg_rot, width, patch=8)
    for name in ("saturation", "magnitude", "weight"):
        torch.testing.assert_close(getattr(s0, name), getattr(s1, name))
    diff = torch.remainder(s0.orientation() - s1.orientation() + math.pi, 2 * math.pi) - math.pi
    torch.testing.assert_close(diff, torch.zeros_like(diff), atol=1e-9, rtol=0)


def test_batch_equals_loop_and_dtypes():
    f = compute_features(torch.rand(3, 30, 40, dtype=torch.float64))
    seg = torch.rand(4, 3, 2, 2, dtype=torch.float64) * 35
    width = torch.tensor([0.2, 0.3, 0.5], dtype=torch.float64)
    s = sample_apertures(f, seg, width, patch=7)
    for p in range(4):
        sp = sample_apertures(f, seg[p : p + 1], width, patch=7)
        for a, b in zip(s, sp):
            torch.testing.assert_close(a[p : p + 1], b)
    s32 = sample_apertures(f, seg.float(), width.float(), patch=7)
    assert s32.saturation.dtype == torch.float32
    torch.testing.assert_close(s32.weight.double(), s.weight, atol=1e-5, rtol=1e-5)


def test_shape_errors():
    f = compute_features(torch.rand(3, 10, 10))
    with pytest.raises(ValueError, match="P, L, 2, 2"):
        sample_apertures(f, torch.rand(3, 2, 2), torch.rand(3))
    with pytest.raises(ValueError, match="width"):
        sample_apertures(f, torch.rand(1, 3, 2, 2), torch.rand(2))
