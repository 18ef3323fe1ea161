import math

import cv2
import numpy as np
import ot
import pytest
import torch
from helpers import numpy_bilinear
from scipy.stats import entropy as sp_entropy

from eetorch.features import compute_features
from eetorch.likelihood import (
    LikelihoodConfig,
    background_distance,
    energy,
    energy_terms,
    log_likelihood,
    train_appearance,
)

# ----------------------------------------------------------------------------- synthetic scene


def _scene(h=240, w=320, seed=0):
    """A textured background and thick, coloured, striped bars (the limbs), drawn with OpenCV.

    Returns:
        frame, background ``(3, H, W)`` float64 in [0, 1], segments ``(1, L, 2, 2)``, widths ``(L,)``.
    """
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.random((h, w, 3)), (0, 0), 2.0)
    bg = np.clip(0.45 + 0.6 * (noise - 0.5) + 0.05 * rng.random((h, w, 3)), 0, 1)
    bars = [  # start, end, thickness, hue (degrees), saturation, stripe angle, stripe period
        ((160, 40), (160, 150), 40, 20, 0.85, 0.0, 8),
        ((135, 60), (80, 110), 18, 120, 0.55, 0.9, 6),
        ((80, 110), (60, 180), 14, 220, 0.35, 2.0, 5),
        ((185, 60), (250, 90), 18, 300, 0.7, 2.6, 7),
        ((250, 90), (280, 160), 14, 60, 0.95, 0.4, 4),
    ]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    frame = bg.copy()
    segs, widths = [], []
    for s, e, t, hue, sat, ang, period in bars:
        s, e = np.array(s, float), np.array(e, float)
        d = np.linalg.norm(e - s)
        n = np.array([-(e - s)[1], (e - s)[0]]) / d
        poly = np.array([s + n * t / 2, e + n * t / 2, e - n * t / 2, s - n * t / 2])
        mask = np.zeros((h, w), np.uint8)
        cv2.fillPoly(mask, [np.round(poly).astype(np.int32)], 1)
        hsv = np.array([[[hue, sat, 1.0]]], np.float32)
        colour = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0].astype(np.float64)
        phase = (xx * math.cos(ang) + yy * math.sin(ang)) * 2 * math.pi / period
        stripes = 0.55 + 0.45 * (np.sin(phase) > 0)
        tex = colour[None, None, :] * stripes[..., None]
        frame = np.where(mask[..., None] > 0, tex, frame)
        segs.append([s, e])
        widths.append((t / d) ** 2)  # 2.5 sigma across the limb = half its thickness
    to_t = lambda a: torch.tensor(np.ascontiguousarray(a.transpose(2, 0, 1)))  # noqa: E731
    return to_t(frame), to_t(bg), torch.tensor(np.array([segs])), torch.tensor(widths)


# ----------------------------------------------------------------------------- numpy reference


def _hist(values, weights, k, lo, hi, circular, eps):
    out = np.zeros(k)
    width = (hi - lo) / k
    for v, wt in zip(values, weights):
        pos = (v - lo) / width - 0.5
        pos = pos % k if circular else min(max(pos, 0.0), k - 1)
        i0 = int(np.floor(pos))
        f = pos - i0
        i1 = (i0 + 1) % k if circular else min(i0 + 1, k - 1)
        out[i0 % k] += wt * (1 - f)
        out[i1] += wt * f
    return (out + eps / k) / (out.sum() + eps)


def _reference_limb(feats, s, e, wn, cfg):
    """Histograms of one limb, written out from eqs. (17)-(20)."""
    d = np.linalg.norm(e - s)
    v1 = (e - s) / d if d > 0 else np.array([1.0, 0.0])
    v2 = np.array([-v1[1], v1[0]])
    sd1 = max(d, cfg.min_length) / 5.0
    sd2 = sd1 * np.sqrt(wn)
    t = np.linspace(-2.5, 2.5, cfg.patch)
    a, b = np.meshgrid(t, t, indexing="ij")
    a, b = a.ravel(), b.ravel()
    mu = (s + e) / 2
    x = mu[0] + a * sd1 * v1[0] + b * sd2 * v2[0]
    y = mu[1] + a * sd1 * v1[1] + b * sd2 * v2[1]
    H, W = feats["sat"].shape
    cover = np.clip(np.minimum(x + 1, W - x), 0, 1) * np.clip(np.minimum(y + 1, H - y), 0, 1)
    wgt = np.exp(-(a**2 + b**2) / 2) * cover
    sat = numpy_bilinear(feats["sat"], x, y)
    gx, gy, beta = (numpy_bilinear(feats[c], x, y) for c in ("gx", "gy", "beta"))
    psi = np.arctan2(gx * v2[0] + gy * v2[1], gx * v1[0] + gy * v1[1])
    hs = _hist(sat, wgt, cfg.bins, 0.0, 1.0, False, cfg.eps)
    ht = _hist(psi, wgt * beta, cfg.bins, -np.pi, np.pi, True, cfg.eps)
    return hs, ht, (mu, v1, v2, sd1, sd2)


def _reference_background(fg, shapes, H, W):
    h, w = fg.shape
    sx, sy = w / W, h / H
    jj, ii = np.meshgrid(np.arange(w), np.arange(h))
    u, v = (jj + 0.5) / sx - 0.5, (ii + 0.5) / sy - 0.5  # mask pixel centres in full resolution
    inside = np.zeros((h, w), bool)
    for mu, v1, v2, sd1, sd2 in shapes:
        cov = sd1**2 * np.outer(v1, v1) + sd2**2 * np.outer(v2, v2)
        ic = np.linalg.inv(cov)
        du, dv = u - mu[0], v - mu[1]
        m2 = ic[0, 0] * du * du + 2 * ic[0, 1] * du * dv + ic[1, 1] * dv * dv
        inside |= m2 <= 2.5**2
    return np.mean(inside != (fg > 0.5))


def _circular_emd_brute_force(p, q):
    """min over the shift c of sum_k |D_k - c| / K; the minimum of this convex, piecewise-linear
    function of c lies at one of the D_k. (POT 0.9.7's ot.wasserstein_circle, a binary search,
    returns 0.906 > 1/2 on one of these pairs, so it is not used here; cv2.EMD agrees with this.)"""
    d = np.cumsum(p - q)
    return min(np.abs(d - c).sum() for c in d) / len(p)


def _reference_energy(f, seg, width, cfg):
    feats = {k: getattr(f, k).numpy() for k in ("gx", "gy", "beta")}
    feats["sat"] = f.saturation.numpy()
    seg, width = seg.numpy(), width.numpy()
    P, L = seg.shape[:2]
    K = cfg.bins
    x = (np.arange(K) + 0.5) / K
    model = [_reference_limb(feats, seg[0, n, 0], seg[0, n, 1], width[n], cfg) for n in range(L)]
    h_c = np.array([sp_entropy(m[0]) for m in model])
    h_t = np.array([sp_entropy(m[1]) for m in model])
    a_t, a_c = h_c / (h_c + h_t), h_t / (h_c + h_t)
    H, W = f.saturation.shape
    total, limbs, bgd = np.zeros(P), np.zeros((P, L)), np.zeros(P)
    for p in range(P):
        shapes = []
        for n in range(L):
            hs, ht, shape = _reference_limb(feats, seg[p, n, 0], seg[p, n, 1], width[n], cfg)
            shapes.append(shape)
            emd_c = ot.wasserstein_1d(x, x, hs, model[n][0], p=1)
            emd_t = _circular_emd_brute_force(ht, model[n][1])
            limbs[p, n] = a_t[n] * emd_t + a_c[n] * emd_c
        bgd[p] = _reference_background(f.foreground.numpy(), shapes, H, W)
        total[p] = limbs[p].sum() + cfg.alpha_B * bgd[p]
    return total, limbs, bgd, (a_t, a_c)


# ----------------------------------------------------------------------------- tests


@pytest.fixture(scope="module")
def scene():
    frame, bg, seg, width = _scene()
    cfg = LikelihoodConfig()
    f = compute_features(frame, bg, cfg.bg_threshold, cfg.bg_scale)
    return f, seg, width, cfg


def test_batched_equals_reference_loop(scene):
    f, seg0, width, _ = scene
    cfg = LikelihoodConfig(bins=12, patch=8, alpha_B=2.0)
    g = torch.Generator().manual_seed(0)
    seg = seg0 + 6.0 * torch.randn(6, *seg0.shape[1:], generator=g, dtype=torch.float64)
    seg[0] = seg0[0]
    seg[1, 0] = torch.tensor([[-30.0, 10.0], [20.0, 30.0]])  # partly outside the image
    seg[2, 1, 1] = seg[2, 1, 0]  # a zero-length limb
    model = train_appearance(f, seg0, width, cfg)
    got = energy_terms(f, seg, width, model)
    total, limbs, bgd, (a_t, a_c) = _reference_energy(f, seg, width, cfg)
    np.testing.assert_allclose(model.alpha_T.numpy(), a_t, rtol=1e-12)
    np.testing.assert_allclose(model.alpha_C.numpy(), a_c, rtol=1e-12)
    np.testing.assert_allclose(got.limbs.numpy(), limbs, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(got.background.numpy(), bgd, rtol=0, atol=1e-12)
    np.testing.assert_allclose(got.total.numpy(), total, rtol=1e-9, atol=1e-12)
    assert 0 < bgd.min() and got.limbs[0].abs().max() < 1e-6  # trained pose: EMDs vanish


def test_true_pose_scores_best_and_ordering_is_monotone(scene):
    f, seg0, width, cfg = scene
    model = train_appearance(f, seg0, width, cfg)
    g = torch.Generator().manual_seed(1)
    n = 150
    means, parts = [], []
    e0 = energy_terms(f, seg0, width, model)
    for delta in (3.0, 5.0, 10.0):
        ang = torch.rand(n, *seg0.shape[1:3], generator=g, dtype=torch.float64) * 2 * math.pi
        shift = delta * torch.stack([ang.cos(), ang.sin()], dim=-1)  # every endpoint moves delta px
        t = energy_terms(f, seg0 + shift, width, model)
        means.append(t.total.mean().item())
        parts.append((t.limbs.sum(-1).mean().item(), t.background.mean().item()))
        assert (t.total > e0.total).float().mean() > 0.95
    assert e0.total.item() < means[0] < means[1] < means[2]
    # both terms are ordered on their own
    app = [p[0] for p in parts]
    bgd = [p[1] for p in parts]
    assert e0.limbs.sum().item() < app[0] < app[1] < app[2]
    assert e0.background.item() < bgd[0] < bgd[1] < bgd[2]


def test_hard_background_equals_dense_rendering(scene):
    f, seg0, width, cfg = scene
    g = torch.Generator().manual_seed(2)
    seg = seg0 + 15.0 * torch.randn(20, *seg0.shape[1:], generator=g, dtype=torch.float64)
    seg[3] *= 3.0  # limbs far outside
    got = background_distance(f, seg, width, cfg).numpy()
    H, W = f.saturation.shape
    from eetorch.apertures import limb_apertures

    ap = limb_apertures(seg, width, cfg.min_length)
    for p in range(20):
        shapes = [
            tuple(x[p, n].numpy() for x in (ap.mean, ap.v1, ap.v2, ap.sd1, ap.sd2))
            for n in range(seg.shape[1])
        ]
        ref = _reference_background(f.foreground.numpy(), shapes, H, W)
        assert got[p] == pytest.approx(ref, abs=1e-12)
    # the sharp soft silhouette tends to the hard one
    soft = background_distance(f, seg, width, LikelihoodConfig(bg_softness=1e-4), soft=True)
    np.testing.assert_allclose(soft.numpy(), got, atol=1e-3)


def test_gradients_agree_with_finite_differences():
    frame, bg, seg0, width = _scene(h=48, w=64, seed=3)
    seg0 = seg0 / 5.0
    frame = torch.tensor(cv2.GaussianBlur(frame.numpy().transpose(1, 2, 0), (0, 0), 1.0))
    frame = frame.permute(2, 0, 1).contiguous()
    cfg = LikelihoodConfig(bins=8, patch=6, kernel="gaussian", bandwidth=0.8, bg_scale=0.5)
    f = compute_features(frame, bg, cfg.bg_threshold, cfg.bg_scale)
    model = train_appearance(f, seg0[:, :3], width[:3], cfg)
    g = torch.Generator().manual_seed(4)
    seg = seg0[:, :3] + 1.5 * torch.randn(2, 3, 2, 2, generator=g, dtype=torch.float64)
    seg.requires_grad_()
    fn = lambda s: energy(f, s, width[:3], model, soft=True)  # noqa: E731
    assert torch.autograd.gradcheck(fn, (seg,), eps=1e-6, atol=1e-5, rtol=1e-3)
    fn(seg).sum().backward()
    assert torch.isfinite(seg.grad).all() and seg.grad.abs().max() > 0
    # default (triangular) kernel: finite gradients, and the soft background alone is smooth
    cfg_t = LikelihoodConfig(bins=8, patch=6, bg_scale=0.5)
    m_t = train_appearance(f, seg0[:, :3], width[:3], cfg_t)
    s2 = seg.detach().clone().requires_grad_()
    energy(f, s2, width[:3], m_t, soft=True).sum().backward()
    assert torch.isfinite(s2.grad).all()
    bgfn = lambda s: background_distance(f, s, width[:3], cfg_t, soft=True)  # noqa: E731
    assert torch.autograd.gradcheck(bgfn, (seg,), eps=1e-6, atol=1e-6, rtol=1e-3)


@pytest.mark.parametrize("soft", [False, True])
def test_chunking_gives_identical_results(scene, soft):
    f, seg0, width, cfg = scene
    model = train_appearance(f, seg0, width, cfg)
    g = torch.Generator().manual_seed(5)
    seg = seg0 + 4.0 * torch.randn(11, *seg0.shape[1:], generator=g, dtype=torch.float64)
    ref = energy_terms(f, seg, width, model, soft=soft, chunk=1000)
    for chunk in (1, 4):
        got = energy_terms(f, seg, width, model, soft=soft, chunk=chunk)
        for a, b in zip(got, ref):
            torch.testing.assert_close(a, b, rtol=1e-13, atol=1e-15)


def test_float32_and_float64(scene):
    f64, seg0, width, cfg = scene
    model = train_appearance(f64, seg0, width, cfg)
    seg = seg0 + torch.linspace(-3, 3, 5, dtype=torch.float64).view(5, 1, 1, 1)
    e64 = energy(f64, seg, width, model)
    f32 = type(f64)(*(None if t is None else t.float() for t in f64))
    model32 = train_appearance(f32, seg0.float(), width.float(), cfg)
    e32 = energy(f32, seg.float(), width.float(), model32)
    assert e32.dtype == torch.float32 and e64.dtype == torch.float64
    torch.testing.assert_close(e32.double(), e64, atol=2e-4, rtol=1e-4)
    # a float64 model with float32 segments follows the segments' dtype
    assert energy(f64, seg.float(), width, model).dtype == torch.float32


def test_log_likelihood_weights_and_errors(scene):
    f, seg0, width, cfg = scene
    model = train_appearance(f, seg0, width, LikelihoodConfig(temperature=0.2, alpha_B=3.0))
    torch.testing.assert_close(model.alpha_T + model.alpha_C, torch.ones_like(model.alpha_T))
    seg = seg0.repeat(3, 1, 1, 1) + 2.0
    t = energy_terms(f, seg, width, model)
    torch.testing.assert_close(t.total, t.limbs.sum(-1) + 3.0 * t.background)
    torch.testing.assert_close(log_likelihood(f, seg, width, model), -t.total / 0.2)
    no_bg = f._replace(foreground=None)
    torch.testing.assert_close(energy(no_bg, seg, width, model), t.limbs.sum(-1))
    with pytest.raises(ValueError, match="one pose"):
        train_appearance(f, seg, width)
    with pytest.raises(ValueError, match="limbs"):
        energy(f, seg[:, :2], width[:2], model)
    with pytest.raises(ValueError, match="orientation_period"):
        LikelihoodConfig(orientation_period=1.0)


def test_unsigned_orientation_runs_and_orders(scene):
    f, seg0, width, _ = scene
    cfg = LikelihoodConfig(orientation_period=math.pi)
    model = train_appearance(f, seg0, width, cfg)
    e = energy(f, torch.cat([seg0, seg0 + 8.0]), width, model)
    assert e[0] < e[1]
