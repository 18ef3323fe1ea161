"""Each optimised path against the straightforward path it replaces (which stays selectable):
the components-first FK walk vs the per-ball walk, the direct Sobel vs kornia's, the IK's
reached points vs a second FK pass, and the whole tracker, optimised vs straightforward."""

from itertools import islice

import cv2
import numpy as np
import pytest
import torch

from eetorch.body import BodyModel
from eetorch.body.subject import fit_subject
from eetorch.data import load_sequence
from eetorch.features import compute_features, sobel
from eetorch.ik import IKConfig
from eetorch.inference.smc import FilterConfig, track
from eetorch.likelihood import LikelihoodConfig
from eetorch.spaces import EndEffectorSpace, FullPoseSpace


def _poses(body, n, seed):
    g = torch.Generator().manual_seed(seed)
    lo, hi = body.lower.clone(), body.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    return lo + torch.rand(n, body.dof, generator=g, dtype=body.dtype) * (hi - lo)


@pytest.mark.parametrize("n_spine", [1, 3, 5])
@pytest.mark.parametrize("P", [1, 17])
def test_level_walk_equals_ball_walk(dtype, n_spine, P):
    body = BodyModel(spine_segments=n_spine, dtype=dtype)
    th = _poses(body, P, n_spine)
    tol = 1e-12 if dtype == torch.float64 else 1e-5
    fk = body._fused
    assert fk.walk == "levels"  # the default
    p1 = body.points(th)
    q1, J1 = body.points_and_jacobian(th, body.end_effector_index)
    a1, B1 = body.points_and_jacobian(th)
    fk.walk = "balls"
    p2 = body.points(th)
    q2, J2 = body.points_and_jacobian(th, body.end_effector_index)
    a2, B2 = body.points_and_jacobian(th)
    for x, y in ((p1, p2), (q1, q2), (J1, J2), (a1, a2), (B1, B2)):
        assert x.shape == y.shape and x.dtype == dtype
        torch.testing.assert_close(x, y, atol=tol, rtol=0)
    assert J1.abs().amax() > 0.1 and (J1 == 0).any()  # non-trivial, with structural zeros


def _walk_apart(fk, theta):
    """The level walk with rotations and translations composed apart (``o = o_p + W_p s``,
    ``W = W_p R``): the straightforward form of the kernel's affine products."""
    from eetorch.body.kernel import _mm, _mv

    P, C = theta.shape[0], fk._lv_offsets.shape[1]
    th = theta.index_select(1, fk._lv_slot_dof).T.contiguous()
    eye = torch.eye(3, dtype=theta.dtype).view(3, 3, 1, 1)
    R = (eye + torch.sin(th) * fk._lv_K + (1 - torch.cos(th)) * fk._lv_K2).view(3, 3, C, 3, P)
    pre2 = _mm(R[:, :, :, 0], R[:, :, :, 1])
    rloc = _mm(pre2, R[:, :, :, 2])
    a = fk._lv_axes
    u = torch.stack([a[0].expand(3, C, P), _mv(R[:, :, :, 0], a[1]), _mv(pre2, a[2])], 2)
    shift = (u * (th.view(C, 3, P) * fk._lv_prism)).sum(2) + fk._lv_offsets
    Os, Ws, Wps, W, o = [], [], [], None, None
    for start, end, gather in fk._levels:
        n = end - start
        if W is None:
            W, o, Wp = rloc[:, :, start:end], shift[:, start:end], eye.expand(3, 3, n, P)
        else:
            if gather is None:
                Wp, op = W, o
            elif isinstance(gather, str):
                Wp, op = W.expand(3, 3, n, P), o.expand(3, n, P)
            else:
                Wp, op = W[:, :, gather], o[:, gather]
            o, W = op + _mv(Wp, shift[:, start:end]), _mm(Wp, rloc[:, :, start:end])
        Os.append(o), Ws.append(W), Wps.append(Wp)
    axis = _mv(torch.cat(Wps, 2).unsqueeze(3), u).reshape(3, 3 * C, P)
    return torch.cat(Os, 1), torch.cat(Ws, 2), axis[:, fk._lv_dof_slot]


@pytest.mark.parametrize("P", [1, 4, 25, 100])
def test_level_walks_affine_products_equal_composing_apart_bit_for_bit(dtype, P):
    """The kernel composes each level as one affine product; its origins, rotations and axes
    equal rotating and translating apart bit for bit (the paper's runs do not change)."""
    body = BodyModel(dtype=dtype)
    th = _poses(body, P, P)
    for got, want in zip(body._fused._walk_levels(th), _walk_apart(body._fused, th)):
        assert got.shape == want.shape and torch.equal(got, want)


def test_level_walk_gradient_and_moves():
    body = BodyModel(dtype=torch.float64)
    th = _poses(body, 3, 7).requires_grad_(True)
    idx = body.end_effector_index
    (body.points(th)[:, idx] ** 2).sum().backward()
    p, J = body.points_and_jacobian(th.detach(), idx)
    torch.testing.assert_close(th.grad, 2 * torch.einsum("pki,pkid->pd", p, J), atol=1e-9, rtol=0)
    fk = body._fused.to(dtype=torch.float32)
    assert fk.walk == "levels"
    with pytest.raises(ValueError, match="walk"):
        body._fused.walk = "doubling"


def test_direct_sobel_equals_kornia_and_opencv():
    g = torch.Generator().manual_seed(0)
    img = torch.rand(3, 37, 52, generator=g, dtype=torch.float64)
    bg = torch.rand(3, 37, 52, generator=g, dtype=torch.float64)
    a = compute_features(img, bg, gradient="direct")
    b = compute_features(img, bg, gradient="kornia")
    torch.testing.assert_close(a.stack, b.stack, atol=1e-12, rtol=0)
    torch.testing.assert_close(a.foreground, b.foreground)
    grey = (0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2]).numpy()
    for k, (dx, dy) in enumerate(((1, 0), (0, 1))):
        ref = cv2.Sobel(grey, cv2.CV_64F, dx, dy, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8
        np.testing.assert_allclose(sobel(torch.from_numpy(grey))[k].numpy(), ref, atol=1e-12)
    with pytest.raises(ValueError, match="gradient"):
        compute_features(img, bg, gradient="scharr")
    with pytest.raises(ValueError, match="gradient"):
        LikelihoodConfig(gradient="scharr")


@pytest.mark.parametrize("method", ["lm", "gp"])
def test_ik_points_are_the_fk_of_the_solution(method):
    body = BodyModel(dtype=torch.float64)
    space = EndEffectorSpace(body, ik=IKConfig(method=method, max_iter=5, tol=1e-3))
    th0 = body.clamp(_poses(body, 6, 3) * 0.3)
    s = space.initial_state(th0[:1], 6)["s"]
    goals = s + 0.05 * torch.randn(6, 9, generator=torch.Generator().manual_seed(4), dtype=s.dtype)
    res = space.solve_ik(goals, th0)
    ref = body.points(res.theta)[:, body.end_effector_index]
    torch.testing.assert_close(res.points, ref, atol=1e-12, rtol=0)
    assert (res.theta - th0).abs().amax() > 1e-3


def _track(seq, body, theta0, space, lik, frames=4, P=6):
    return track(
        islice(iter(seq.frames), frames),
        frames,
        space,
        body,
        seq.camera.to(dtype=body.dtype),
        theta0,
        seq.background,
        lik,
        P,
        FilterConfig(),
        seed=1,
    )


@pytest.mark.parametrize("space_name", ["ee", "fp"])
def test_optimised_tracker_equals_straightforward(short_sequence, space_name):
    """In float64 both paths agree to rounding, so the filter makes the same choices."""
    seq = load_sequence(short_sequence)
    body, theta0, _ = fit_subject(seq.initial_joints, dtype=torch.float64)

    def space():
        if space_name == "ee":
            return EndEffectorSpace(body, ik=IKConfig(max_iter=5, tol=1e-3))
        return FullPoseSpace(body)

    fast = _track(seq, body, theta0, space(), LikelihoodConfig(alpha_B=10.0))
    body._fused.walk = "balls"
    slow = _track(seq, body, theta0, space(), LikelihoodConfig(alpha_B=10.0, gradient="kornia"))
    assert fast.error is None and slow.error is None
    np.testing.assert_allclose(fast.theta, slow.theta, atol=1e-8)
    np.testing.assert_allclose(fast.ess, slow.ess, rtol=1e-8)
    assert np.abs(fast.theta[-1] - fast.theta[0]).max() > 1e-3  # the pose did change
