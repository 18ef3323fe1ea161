import cv2
import numpy as np
import pytest
import torch

from eetorch.features import STACK_CHANNELS, compute_features, foreground_scale, saturation


def _smooth_image(h=48, w=64, dtype=np.float64):
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    r = 0.5 + 0.4 * np.sin(0.11 * x + 0.05 * y)
    g = 0.5 + 0.4 * np.cos(0.07 * x - 0.13 * y)
    b = 0.5 + 0.3 * np.sin(0.09 * y) * np.cos(0.04 * x)
    return np.stack([r, g, b]).astype(dtype)


def test_saturation_equals_opencv():
    rng = np.random.default_rng(0)
    img = rng.random((3, 40, 50)).astype(np.float32)
    img[:, 0, :5] = 0.0  # black: S = 0
    img[:, 1, :5] = 0.3  # grey: S = 0
    f = compute_features(torch.from_numpy(img))
    hsv = cv2.cvtColor(np.ascontiguousarray(img.transpose(1, 2, 0)), cv2.COLOR_RGB2HSV)
    np.testing.assert_allclose(f.saturation.numpy(), hsv[..., 1], atol=1e-6)
    assert f.saturation[0, :5].abs().max() == 0 and f.saturation[1, :5].abs().max() == 0


def test_saturation_equals_kornia_hsv():
    import kornia

    img = torch.rand(2, 3, 20, 30, dtype=torch.float64)
    img[0, :, :3, :3] = 0.0
    ref = kornia.color.rgb_to_hsv(img)[:, 1]
    torch.testing.assert_close(saturation(img), ref, rtol=0, atol=0)


def test_gradient_equals_sobel_and_central_differences():
    img = _smooth_image()
    f = compute_features(torch.from_numpy(img))
    grey = 0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2]
    # kornia's normalised Sobel = OpenCV's Sobel / 8 (interior; borders differ by padding)
    sx = cv2.Sobel(grey, cv2.CV_64F, 1, 0, ksize=3) / 8.0
    sy = cv2.Sobel(grey, cv2.CV_64F, 0, 1, ksize=3) / 8.0
    inner = (slice(1, -1), slice(1, -1))
    np.testing.assert_allclose(f.gx.numpy()[inner], sx[inner], atol=1e-12)
    np.testing.assert_allclose(f.gy.numpy()[inner], sy[inner], atol=1e-12)
    # = central differences of the image smoothed by [1, 2, 1] / 4 across the derivative
    cx = (grey[:, 2:] - grey[:, :-2]) / 2.0
    cx = (cx[:-2] + 2 * cx[1:-1] + cx[2:]) / 4.0
    cy = (grey[2:] - grey[:-2]) / 2.0
    cy = (cy[:, :-2] + 2 * cy[:, 1:-1] + cy[:, 2:]) / 4.0
    np.testing.assert_allclose(f.gx.numpy()[inner], cx, atol=1e-12)
    np.testing.assert_allclose(f.gy.numpy()[inner], cy, atol=1e-12)
    # and, on this smooth image, plain central differences np.gradient (derivative per pixel)
    gy_np, gx_np = np.gradient(grey)
    np.testing.assert_allclose(f.gx.numpy()[inner], gx_np[inner], atol=2e-3)
    np.testing.assert_allclose(f.gy.numpy()[inner], gy_np[inner], atol=2e-3)
    np.testing.assert_allclose(f.beta.numpy(), np.hypot(f.gx.numpy(), f.gy.numpy()), atol=1e-12)
    np.testing.assert_allclose(f.psi.numpy(), np.arctan2(f.gy.numpy(), f.gx.numpy()), atol=1e-12)


def test_gradient_sign_on_ramp():
    h, w = 20, 30
    x = np.tile(np.arange(w) / w, (h, 1))
    img = np.stack([x, x, x])
    f = compute_features(torch.from_numpy(img))
    np.testing.assert_allclose(f.gx.numpy()[1:-1, 1:-1], 1.0 / w, atol=1e-12)
    np.testing.assert_allclose(f.gy.numpy()[1:-1, 1:-1], 0.0, atol=1e-12)


def test_stack_and_foreground_against_opencv():
    rng = np.random.default_rng(1)
    bg = rng.random((3, 48, 64))
    img = bg.copy()
    img[:, 10:30, 20:44] = rng.random((3, 20, 24))
    f = compute_features(torch.from_numpy(img), torch.from_numpy(bg), 0.2, 0.25)
    assert f.stack.shape == (len(STACK_CHANNELS), 48, 64)
    for i, name in enumerate(STACK_CHANNELS):
        torch.testing.assert_close(f.stack[i], getattr(f, name))
    diff = np.abs(img - bg).max(0)
    small = cv2.resize(diff, (16, 12), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(f.foreground.numpy(), (small > 0.2).astype(np.float64))
    assert f.foreground.sum() > 0 and f.foreground.sum() < f.foreground.numel()
    assert foreground_scale(f) == (0.25, 0.25)
    assert f.image_size == (64, 48)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_dtypes_and_no_background(dtype):
    img = torch.rand(3, 30, 40, dtype=dtype)
    f = compute_features(img)
    assert f.foreground is None
    assert f.stack.dtype == dtype and f.psi.dtype == dtype and f.saturation.dtype == dtype
    g = f.to(dtype=torch.float64 if dtype == torch.float32 else torch.float32)
    assert g.stack.dtype != dtype
    f = compute_features(img, torch.rand(3, 30, 40, dtype=dtype), bg_scale=0.5)
    assert f.foreground.shape == (15, 20) and f.foreground.dtype == dtype


def test_errors():
    with pytest.raises(ValueError, match="3, H, W"):
        compute_features(torch.rand(4, 10, 10))
    with pytest.raises(ValueError, match="background"):
        compute_features(torch.rand(3, 10, 10), torch.rand(3, 10, 11))
    with pytest.raises(TypeError):
        compute_features(torch.zeros(3, 10, 10, dtype=torch.uint8))
