"""Body model: FK against an independent numpy tree, Jacobians, fitting."""

import math

import numpy as np
import pytest
import torch

from eetorch.body import STANDARD_JOINTS, BodyModel, BoneLengths, ball_joints, fit_subject
from eetorch.body.model import _point_parents


def rodrigues(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    Kx = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * Kx + (1 - math.cos(angle)) * Kx @ Kx


def numpy_fk(theta: np.ndarray, bones: BoneLengths, n_spine: int) -> dict[str, np.ndarray]:
    """Plain recursive FK from the skeleton description (no URDF, no pytorch-kinematics)."""
    joints = ball_joints(n_spine)
    pts = _point_parents(bones, n_spine)
    frames = {"world": (np.eye(3), np.zeros(3))}  # point/ball name -> (R, p)
    i = 0
    out = {}
    for j in joints:
        R, p = frames[j.at] if j.at != "world" else frames["world"]
        for a in j.axes:
            if a.prismatic:
                p = p + R @ (np.asarray(a.axis) * theta[i])
            else:
                R = R @ rodrigues(a.axis, theta[i])
            i += 1
        frames[j.name] = (R, p)
        for name, (ball, off) in pts.items():
            if ball == j.name:
                out[name] = p + R @ np.asarray(off)
                frames[name] = (R, out[name])
    return out


def random_poses(body, n, gen, trans=1.0):
    lo, hi = body.lower.clone(), body.upper.clone()
    lo[:3], hi[:3] = -trans, trans
    u = torch.rand(n, body.dof, generator=gen, dtype=body.dtype)
    return lo + u * (hi - lo)


def test_dof_count_and_limits():
    body = BodyModel()
    assert body.dof == 47
    assert len(body.dof_names) == len(set(body.dof_names))
    assert torch.all(body.lower < body.upper)
    # elbow flexion 0..150 degrees (AAOS)
    i = body.dof_names.index("l_elbow_flexion")
    assert body.lower[i].item() == pytest.approx(0.0)
    assert body.upper[i].item() == pytest.approx(math.radians(150), rel=1e-6)


def test_fk_matches_numpy_tree():
    bones = BoneLengths(spine=0.47, l_upper_arm=0.31, r_forearm=0.24)
    body = BodyModel(bones, dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    th = random_poses(body, 64, g)
    got = body.points(th).numpy()
    for b in range(th.shape[0]):
        ref = numpy_fk(th[b].numpy(), bones, 5)
        for k, name in enumerate(body.point_names):
            np.testing.assert_allclose(got[b, k], ref[name], atol=1e-5)


@pytest.mark.parametrize("n_spine", [1, 3])
def test_fk_other_spine_counts(n_spine):
    body = BodyModel(spine_segments=n_spine, dtype=torch.float64)
    assert body.dof == 47 - 3 * (5 - n_spine)
    th = random_poses(body, 8, torch.Generator().manual_seed(1))
    got = body.points(th).numpy()
    for b in range(8):
        ref = numpy_fk(th[b].numpy(), body.bones, n_spine)
        np.testing.assert_allclose(got[b, 3], ref["head"], atol=1e-5)


def test_zero_pose_anatomy():
    body = BodyModel(dtype=torch.float64)
    p = dict(zip(body.point_names, body.points(body.zero_pose())[0].numpy()))
    assert p["head"][2] > p["neck"][2] > p["thorax"][2] > p["pelvis"][2]
    assert p["l_shoulder"][1] > 0 > p["r_shoulder"][1]  # +y is the subject's left
    assert p["l_wrist"][2] < p["l_elbow"][2] < p["l_shoulder"][2]  # arms hang


@pytest.mark.parametrize(
    "dof,point,direction",
    [
        ("l_shoulder_flexion", "l_elbow", (1, 0, 0)),  # forward raise moves the arm forward
        ("l_shoulder_abduction", "l_elbow", (0, 1, 0)),  # lateral raise: to the left
        ("r_shoulder_abduction", "r_elbow", (0, -1, 0)),
        ("l_elbow_flexion", "l_wrist", (1, 0, 0)),
        ("spine_1_flexion", "head", (1, 0, 0)),
        ("spine_1_lateral", "head", (0, 1, 0)),
    ],
)
def test_axes_signs_are_anatomical(dof, point, direction):
    body = BodyModel(dtype=torch.float64)
    th = body.zero_pose()
    p0 = body.points(th)[0, body.point_names.index(point)]
    th[0, body.dof_names.index(dof)] += 0.2
    p1 = body.points(th)[0, body.point_names.index(point)]
    assert torch.dot(p1 - p0, torch.tensor(direction, dtype=th.dtype)) > 0.01


@pytest.mark.parametrize("backend", ["pk", "fused"])
def test_geometric_jacobian_matches_autograd_and_finite_differences(backend):
    body = BodyModel(dtype=torch.float64, fk_backend=backend)
    th = random_poses(body, 3, torch.Generator().manual_seed(2))
    _, J = body.points_and_jacobian(th)  # (P, J, 3, D)
    for b in range(th.shape[0]):

        def f(t):
            T = body.chain.forward_kinematics_tensor(t[None], analytical_grad=False)
            return T[body._point_frames, 0, :3, 3]

        if backend == "pk":  # autograd through pytorch-kinematics' own transforms
            Ja = torch.autograd.functional.jacobian(f, th[b])  # (J, 3, D)
            torch.testing.assert_close(J[b], Ja, atol=1e-10, rtol=1e-8)
        else:  # autograd through the fused kernel

            def f(t):
                return body.points(t[None])[0]

            Ja = torch.autograd.functional.jacobian(f, th[b])
            torch.testing.assert_close(J[b], Ja, atol=1e-10, rtol=1e-8)
        eps = 1e-6
        for d in range(0, body.dof, 5):
            e = torch.zeros_like(th[b])
            e[d] = eps
            fd = (f(th[b] + e) - f(th[b] - e)) / (2 * eps)
            torch.testing.assert_close(J[b, :, :, d], fd, atol=1e-7, rtol=1e-6)


def test_batch_shapes_and_float32(dtype):
    body = BodyModel(dtype=dtype)
    for P in (1, 7):
        th = body.zero_pose(P)
        pts = body.points(th)
        assert pts.shape == (P, len(body.point_names), 3) and pts.dtype == dtype
        p, J = body.points_and_jacobian(th, body.end_effector_index)
        assert p.shape == (P, 3, 3) and J.shape == (P, 3, 3, body.dof)
    with pytest.raises(ValueError, match="theta must be"):
        body.points(torch.zeros(2, 5, dtype=dtype))


def test_limb_tables():
    body = BodyModel()
    li = body.limb_index()
    assert li.shape == (len(body.limbs), 2)
    assert body.limb_widths().shape == (len(body.limbs),)
    assert (body.limb_widths() > 0).all()


def test_fit_subject_reaches_reachable_pose():
    bones = BoneLengths(spine=0.52, neck=0.09, l_upper_arm=0.33, r_upper_arm=0.32, l_forearm=0.27)
    truth = BodyModel(bones, dtype=torch.float64)
    g = torch.Generator().manual_seed(3)
    th = truth.zero_pose()
    th[0, :3] = torch.tensor([0.4, -0.2, 1.0], dtype=torch.float64)
    th[0, 3] = 2.5  # yaw: facing away from +x
    th = th + 0.15 * torch.randn(1, truth.dof, generator=g, dtype=torch.float64)
    th[0, :3] = torch.tensor([0.4, -0.2, 1.0], dtype=torch.float64)
    th = truth.clamp(th)
    joints = truth.points(th)[0, truth.standard_index].numpy()
    body, theta, res = fit_subject(joints)
    assert body.bones.l_upper_arm == pytest.approx(
        0.33, abs=1e-6
    )  # pk parses URDF offsets in float32
    assert res.error.item() < 0.01
    fitted = body.points(theta)[0, body.standard_index].detach().numpy()
    assert np.abs(fitted - joints).max() < 0.01
    assert len(STANDARD_JOINTS) == 10


def test_fit_rejects_nan():
    with pytest.raises(ValueError, match="finite"):
        fit_subject(np.full((10, 3), np.nan))


@pytest.mark.parametrize("n_spine", [2, 5])
def test_fused_kernel_matches_pytorch_kinematics(n_spine):
    """The fast FK path equals the pytorch-kinematics chain it replaces."""
    fused = BodyModel(spine_segments=n_spine, dtype=torch.float64, fk_backend="fused")
    ref = BodyModel(spine_segments=n_spine, dtype=torch.float64, fk_backend="pk")
    th = random_poses(fused, 32, torch.Generator().manual_seed(4))
    torch.testing.assert_close(fused.points(th), ref.points(th), atol=1e-6, rtol=0)
    p1, J1 = fused.points_and_jacobian(th)
    p2, J2 = ref.points_and_jacobian(th)
    torch.testing.assert_close(J1, J2, atol=1e-6, rtol=0)


def test_fused_kernel_is_differentiable():
    body = BodyModel(dtype=torch.float64, fk_backend="fused")
    th = random_poses(body, 2, torch.Generator().manual_seed(5)).requires_grad_(True)
    idx = body.end_effector_index
    (body.points(th)[:, idx] ** 2).sum().backward()
    _, J = body.points_and_jacobian(th.detach(), idx)
    p = body.points(th.detach())[:, idx]
    expected = 2 * torch.einsum("pki,pkid->pd", p, J)
    torch.testing.assert_close(th.grad, expected, atol=1e-8, rtol=1e-6)


def test_unknown_fk_backend():
    with pytest.raises(ValueError, match="fk_backend"):
        BodyModel(fk_backend="mujoco")


def test_all_fk_backends_agree():
    th = random_poses(BodyModel(dtype=torch.float64), 8, torch.Generator().manual_seed(6))
    ref = BodyModel(dtype=torch.float64, fk_backend="pk").points(th)
    for backend in ("fused", "fused_balls"):
        body = BodyModel(dtype=torch.float64, fk_backend=backend)
        assert body._fused.walk == ("balls" if backend == "fused_balls" else "levels")
        torch.testing.assert_close(body.points(th), ref, atol=1e-6, rtol=0)
