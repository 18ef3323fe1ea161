"""The energy's terms: residuals, Jacobians (against autograd and finite differences), robust
weights, the camera's projection Jacobian."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from eetorch.body import BodyModel
from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares, energy_of, robust_weights
from eetorch.energy.bones import BONES, BoneDirections, bone_lengths
from eetorch.energy.head import FACE_OFFSETS, HeadOrientation
from eetorch.energy.keypoints import FrameKeypoints
from eetorch.energy.pelvis import PelvisOrientation
from eetorch.energy.prior import TemporalPrior, sigma_by_prefix
from eetorch.energy.reprojection import Reprojection, lr_mirrored, lr_swapped
from eetorch.energy.robust import _LR_SWAP, ROBUST_DERIVATIVES, ROBUST_LOSSES
from eetorch.energy.root import PelvisDepth, RootPosition

DT = torch.float64


def _camera(dist=(0.0,) * 5) -> Camera:
    R = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # looking along +y
    return Camera.from_arrays(
        [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]],
        R,
        [0.0, 1.1, 3.0],
        dist,
        (320, 240),
        dtype=DT,
    )


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=DT)


def _poses(body, P=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    th = body.zero_pose(P)
    th = th + 0.3 * torch.randn(th.shape, generator=g, dtype=DT)
    th[:, :3] = torch.tensor([0.1, -0.2, 1.0], dtype=DT)
    return body.clamp(th)


def _frame(body, cam, theta, seed=1, world=True, pelvis=True, root=True):
    """Evidence near (not at) the pose ``theta (1, D)``."""
    g = torch.Generator().manual_seed(seed)
    X = body.points(theta)[0, body.standard_index]
    uv = cam.project(X) + 4.0 * torch.randn((10, 2), generator=g, dtype=DT)
    conf = torch.rand(10, generator=g, dtype=DT) * 0.8 + 0.2
    W = X - X[0] + 0.05 * torch.randn((10, 3), generator=g, dtype=DT) if world else None
    F = HeadOrientation(body, cam).points(theta)[0]
    face = cam.project(F) + 3.0 * torch.randn((5, 2), generator=g, dtype=DT)
    fk = FrameKeypoints(
        uv,
        conf,
        world=W,
        pelvis=X[0] + 0.1 if pelvis else None,
        root=X[0] + 0.02 if root else None,
        face=face,
        face_confidence=torch.rand(5, generator=g, dtype=DT) * 0.8 + 0.2,
        hips=torch.nn.functional.normalize(torch.randn(3, generator=g, dtype=DT), dim=0),
        hips_confidence=torch.tensor(0.7, dtype=DT),
    )
    return Frame(t=3, keypoints=fk, prediction=theta + 0.05)


class _GroundRoot(RootPosition):
    """The root term in the ground's axes, under a name of its own for the parametrised tests."""

    name = "root_ground"


class _BonesDepth(BoneDirections):
    """The bones' term with the trunk's own noise along the view (sigma_trunk_depth)."""

    name = "bones_depth"


def _terms(body, cam, robust="cauchy"):
    X0 = body.points(body.zero_pose(1))[0, body.standard_index]
    return [
        Reprojection(cam, sigma=0.02, robust=robust, weight=0.7, gate=0.0),
        BoneDirections(bone_lengths(X0), sigma=0.08, robust=robust, weight=1.3),
        _BonesDepth(
            bone_lengths(X0),
            sigma=0.08,
            robust=robust,
            weight=1.3,
            sigma_trunk_depth=0.3,
            view=cam.R[2],
        ),  # fmt: skip
        TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT), weight=0.5),
        RootPosition(cam, sigma=0.05, sigma_depth=0.2),
        _GroundRoot(cam, sigma=0.05, sigma_depth=0.2, sigma_vertical=0.1),
        PelvisDepth(cam, sigma=0.1, robust=robust),
        HeadOrientation(body, cam, sigma=0.015, robust=robust, weight=0.9, gate=0.0, moves="all"),
        PelvisOrientation(body, sigma=0.1, robust=robust, weight=1.1),
    ]


@pytest.mark.parametrize("dist", [(0.0,) * 5, (0.1, -0.05, 0.01, -0.02, 0.03)])
def test_projection_jacobian_against_autograd(dist):
    cam = _camera(dist)
    X = torch.tensor([[0.1, 0.2, 1.0], [-0.4, 0.5, 1.6], [0.3, -0.3, 0.7]], dtype=DT)
    uv, J = cam.project_and_jacobian(X)
    torch.testing.assert_close(uv, cam.project(X))
    for i in range(3):
        ref = torch.autograd.functional.jacobian(lambda x: cam.project(x), X[i])
        torch.testing.assert_close(J[i], ref, rtol=1e-9, atol=1e-9)


def test_arms_in_trunk_ignore_a_detector_tilted_as_a_whole(body):
    """arms_in_trunk: where the detector's 3-D pose is the pose itself turned as a whole (its
    trunk tilted with the arms), the arms' residuals vanish, and do not without it; the trunk's
    are the same either way. The pose's trunk axes are a target of the step: the Jacobian is
    autograd's with them held, and the differences' for a DOF that does not move the trunk."""

    cam = _camera((0.0,) * 5)
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    R = torch.as_tensor(Rotation.from_rotvec([0.25, -0.1, 0.05]).as_matrix(), dtype=DT)
    fk = FrameKeypoints(cam.project(X), torch.ones(10, dtype=DT), world=(X - X[0]) @ R.T + X[0])
    frame = Frame(t=3, keypoints=fk, prediction=theta)
    X0 = body.points(body.zero_pose(1))[0, body.standard_index]
    arms = torch.tensor(["shoulder" in a or "elbow" in a for a, _ in BONES])
    plain = BoneDirections(bone_lengths(X0), robust="l2")
    rel = BoneDirections(bone_lengths(X0), robust="l2", arms_in_trunk=True)
    kin = Kinematics(body, theta)
    a = plain.residuals(kin, frame, jacobian=False).r[0]
    ls = rel.residuals(kin, frame, jacobian=True)
    assert a[arms].abs().max() > 0.1
    torch.testing.assert_close(ls.r[0, arms], torch.zeros_like(a[arms]), atol=1e-9, rtol=0)
    torch.testing.assert_close(ls.r[0, ~arms], a[~arms])

    def r_of(th):
        k = Kinematics.__new__(Kinematics)
        k.body, k.theta = body, th
        k.X, k.JX = body.points(th)[:, body.standard_index], None
        return rel.residuals(k, frame, jacobian=False).r

    auto = torch.autograd.functional.jacobian(lambda th: r_of(th[None])[0], theta[0])
    torch.testing.assert_close(ls.J[0], auto, rtol=1e-7, atol=1e-7)
    dof, h = body.dof_names.index("l_elbow_flexion"), 1e-6
    e = torch.zeros_like(theta)
    e[:, dof] = h
    fd = (r_of(theta + e) - r_of(theta - e)) / (2 * h)
    torch.testing.assert_close(ls.J[..., dof], fd, rtol=1e-5, atol=1e-6)


def test_trunk_depth_noise_scales_only_the_trunks_residual_along_the_view(body):
    """sigma_trunk_depth: the trunk bones' residual along the optical axis is the isotropic
    one times sigma / sigma_trunk_depth, across the view unchanged; the arms' unchanged."""

    cam = _camera((0.0,) * 5)
    theta = _poses(body, 2)
    frame = _frame(body, cam, theta[:1])
    X0 = body.points(body.zero_pose(1))[0, body.standard_index]
    iso = BoneDirections(bone_lengths(X0), sigma=0.08, robust="l2")
    ani = BoneDirections(bone_lengths(X0), sigma=0.08, robust="l2", sigma_trunk_depth=0.32,
                         view=cam.R[2])  # fmt: skip
    kin = Kinematics(body, theta)
    a = iso.residuals(kin, frame, jacobian=False).r
    b = ani.residuals(kin, frame, jacobian=False).r
    d = cam.R[2] / cam.R[2].norm()
    arms = torch.tensor(["shoulder" in x or "elbow" in x for x, _ in BONES])
    torch.testing.assert_close(b[:, arms], a[:, arms])
    along_a, along_b = (a * d).sum(-1), (b * d).sum(-1)
    torch.testing.assert_close(along_b[:, ~arms], along_a[:, ~arms] * 0.08 / 0.32)
    across_a = a - along_a[..., None] * d
    across_b = b - along_b[..., None] * d
    torch.testing.assert_close(across_b, across_a)
    with pytest.raises(ValueError, match="optical axis"):
        BoneDirections(bone_lengths(X0), sigma_trunk_depth=0.3)


@pytest.mark.parametrize(
    "name",
    ["reprojection", "bones", "bones_depth", "prior", "root", "root_ground", "depth", "head",
     "pelvis"],
)  # fmt: skip
def test_term_jacobian_against_autograd_and_finite_differences(body, name):
    """Each term's analytic Jacobian (through the body's geometric Jacobian) equals autograd
    of its residuals, and central finite differences."""
    cam = _camera((0.05, -0.01, 0.0, 0.0, 0.0))
    theta = _poses(body, 2)
    frame = _frame(body, cam, theta[:1])
    term = next(t for t in _terms(body, cam) if t.name == name)
    ls = term.residuals(Kinematics(body, theta), frame, jacobian=True)
    assert ls.J.shape == ls.r.shape + (body.dof,)

    def r_of(th):
        kin = Kinematics.__new__(Kinematics)
        kin.body, kin.theta = body, th
        kin.X, kin.JX = body.points(th)[:, body.standard_index], None
        return term.residuals(kin, frame, jacobian=False).r

    for p in range(2):
        auto = torch.autograd.functional.jacobian(lambda th: r_of(th[None])[0], theta[p])
        torch.testing.assert_close(ls.J[p], auto, rtol=1e-7, atol=1e-7)
    h, d = 1e-6, 7  # a spine DOF, an arm DOF and the head's turn, by central differences
    for dof in (d, body.dof_names.index("l_elbow_flexion"), body.dof_names.index("head_rotation")):
        e = torch.zeros_like(theta)
        e[:, dof] = h
        fd = (r_of(theta + e) - r_of(theta - e)) / (2 * h)
        torch.testing.assert_close(ls.J[..., dof], fd, rtol=1e-5, atol=1e-6)


def test_reprojection_is_a_plain_loop(body):
    """r_j = (pi(X_j) - d_j) / sigma_px, energy w sum_j c_j rho(|r_j|^2): a numpy loop."""
    cam = _camera()
    theta = _poses(body, 2)
    frame = _frame(body, cam, theta[:1])
    term = Reprojection(cam, sigma=0.03, robust="huber", weight=0.6, gate=0.0)
    E = term.residuals(Kinematics(body, theta, jacobian=False), frame, False).energy()
    K, R, t = cam.K.numpy(), cam.R.numpy(), cam.t.numpy()
    fk = frame.keypoints
    for p in range(2):
        X = body.points(theta[p : p + 1])[0, body.standard_index].numpy()
        ref = 0.0
        for j in range(10):
            xc = R @ X[j] + t
            u = (K @ xc)[:2] / xc[2]
            s = np.sum((u - fk.uv[j].numpy()) ** 2) / (0.03 * 240) ** 2
            rho = s if s <= 1 else 2 * np.sqrt(s) - 1
            ref += fk.confidence[j].item() * rho
        assert E[p].item() == pytest.approx(0.6 * ref, rel=1e-10)


def test_reprojection_gate_and_left_right_swap(body):
    cam = _camera()
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    uv = cam.project(X)
    fk = FrameKeypoints(uv + 2.0, torch.ones(10, dtype=DT))
    term = Reprojection(cam, sigma=0.02, robust="l2", gate=0.15)
    kin = Kinematics(body, theta, jacobian=False)
    near = term.residuals(kin, Frame(1, fk, extra={"gate_at": uv}), False)
    far = term.residuals(kin, Frame(1, fk, extra={"gate_at": uv + 100.0}), False)
    assert near.energy().item() > 0 and far.energy().item() == 0.0
    # the detections with left and right exchanged: scoring the swapped detections of a pose
    # equals scoring the pose's own detections mirrored
    swapped = FrameKeypoints(uv[list(_LR_SWAP)], torch.ones(10, dtype=DT))
    fr = Frame(1, swapped, extra={"lr_swap": torch.tensor([True])})
    assert term.residuals(kin, fr, False).energy().item() == pytest.approx(0.0, abs=1e-18)
    assert term.residuals(kin, Frame(1, swapped), False).energy().item() > 1.0
    # the gate reads each pose's own left/right first: around the prediction (the pose itself),
    # the exchanged reading of swapped detections keeps every joint and scores a pose whose arm
    # moved (within the gate); the detections as they came lose the joints whose sides lie
    # farther apart than the gate
    tight = Reprojection(cam, sigma=0.02, robust="l2", gate=0.04)
    both = {"gate_at": uv, "lr_swap": torch.tensor([False, True])}
    _, c = tight._detections(Frame(1, swapped, extra=both))
    assert c[1].min().item() == 1.0, c
    lateral = [j for j in range(10) if (uv[j] - uv[_LR_SWAP[j]]).norm() > tight.gate_px]
    assert lateral and (c[0, lateral] == 0.0).all(), (lateral, c)
    moved = theta.clone()
    moved[0, body.dof_names.index("r_elbow_flexion")] += 0.1
    one = Frame(1, swapped, extra={"gate_at": uv, "lr_swap": torch.tensor([True])})
    e = tight.residuals(Kinematics(body, moved, jacobian=False), one, False).energy().item()
    assert e > 0.1, e


def test_the_person_gate_keeps_a_fast_arm_and_drops_another_person(body):
    """``gate_mode="person"``: a wrist detected 80 px from its predicted place (beyond the joint
    gate of 36 px) counts while the detected torso is where the prediction's is; a whole
    person 100 px away counts for nothing, as with the joint gate; without a torso detection
    each joint is gated on its own."""
    cam = _camera()
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    uv = cam.project(X)
    kin = Kinematics(body, theta, jacobian=False)
    fast = uv.clone()
    fast[9] += torch.tensor([80.0, 0.0], dtype=DT)  # the right wrist moved faster
    fk = FrameKeypoints(fast, torch.ones(10, dtype=DT))
    by_joint = Reprojection(cam, sigma=0.02, robust="l2", gate=0.15)
    by_body = Reprojection(cam, sigma=0.02, robust="l2", gate=0.15, gate_mode="person")
    e_joint = by_joint.residuals(kin, Frame(1, fk, extra={"gate_at": uv}), False).energy()
    e_body = by_body.residuals(kin, Frame(1, fk, extra={"gate_at": uv}), False).energy()
    assert e_joint.item() == pytest.approx(0.0, abs=1e-18)  # the wrist gated out
    assert e_body.item() == pytest.approx((80.0 / (0.02 * 240)) ** 2, rel=1e-9)  # ... kept
    other = FrameKeypoints(uv + 100.0, torch.ones(10, dtype=DT))
    fr = Frame(1, other, extra={"gate_at": uv})
    assert by_body.residuals(kin, fr, False).energy().item() == 0.0
    no_torso = FrameKeypoints(fast, torch.tensor([0.0] * 6 + [1.0] * 4, dtype=DT))
    fr = Frame(1, no_torso, extra={"gate_at": uv})
    assert by_body.residuals(kin, fr, False).energy().item() == pytest.approx(0.0, abs=1e-18)
    with pytest.raises(ValueError, match="gate_mode"):
        Reprojection(cam, gate_mode="body")


def test_the_track_gate_keeps_a_steady_fast_arm_and_drops_a_jump(body):
    """``gate_mode="track"``: a wrist 80 px from its predicted place (beyond the joint gate of
    36 px) counts where the detector had it within the gate in the frame before and the torso
    is in place; the same wrist counts for nothing where it jumped there (its previous
    detection far, or not confident), where the torso is elsewhere, or without the previous
    frame (the joint gate)."""
    cam = _camera()
    theta = _poses(body, 1)
    uv = cam.project(body.points(theta)[0, body.standard_index])
    kin = Kinematics(body, theta, jacobian=False)
    fast = uv.clone()
    fast[9] += torch.tensor([80.0, 0.0], dtype=DT)
    fk = FrameKeypoints(fast, torch.ones(10, dtype=DT))
    term = Reprojection(cam, sigma=0.02, robust="l2", gate=0.15, gate_mode="track")
    kept = (80.0 / (0.02 * 240)) ** 2

    def energy(prev, frame_kp=fk):
        extra = {"gate_at": uv} if prev is None else {"gate_at": uv, "previous_uv": prev}
        return term.residuals(kin, Frame(1, frame_kp, extra=extra), False).energy().item()

    steady = fast.clone()
    steady[9] -= torch.tensor([30.0, 0.0], dtype=DT)  # 30 px the frame before: within 36
    jumped = fast.clone()
    jumped[9] -= torch.tensor([40.0, 0.0], dtype=DT)  # 40 px: beyond the gate
    unseen = fast.clone()
    unseen[9] = float("nan")
    assert energy(steady) == pytest.approx(kept, rel=1e-9)
    assert energy(jumped) == pytest.approx(0.0, abs=1e-18)
    assert energy(unseen) == pytest.approx(0.0, abs=1e-18)
    assert energy(None) == pytest.approx(0.0, abs=1e-18)
    elsewhere = FrameKeypoints(uv + 100.0, torch.ones(10, dtype=DT))  # another person, steady
    assert energy(uv + 100.0, elsewhere) == 0.0


def test_lr_swapped_exchanges_sides_per_pose():
    x = torch.arange(10.0)[:, None].repeat(1, 2)
    c = lr_swapped(x[:, 0], torch.tensor([True]), vector=False)
    assert c.shape == (1, 10) and c[0, 4] == 5.0
    batched = lr_swapped(x.expand(3, 10, 2), torch.tensor([True, False, True]))
    assert batched[0, 4, 0] == 5.0 and batched[1, 4, 0] == 4.0
    out = lr_swapped(x, torch.tensor([False, True]))
    assert out.shape == (2, 10, 2)
    torch.testing.assert_close(out[0], x)
    torch.testing.assert_close(out[1], x[list(_LR_SWAP)])
    assert out[1, 4, 0] == 5.0  # l_shoulder <- r_shoulder


def test_lr_mirrored_reflects_the_exchanged_reading_in_depth():
    """The exchanged reading of 3-D evidence: the labels exchanged (lr_swapped) and every vector
    reflected across the plane normal to the view (numpy's Householder matrix I - 2 a a^T); the
    poses read as detected stay; without a view the labels alone."""
    rng = np.random.default_rng(4)
    x = torch.as_tensor(rng.normal(size=(10, 3)))
    a = np.array([0.3, 0.9, -0.2])
    a /= np.linalg.norm(a)
    swap = torch.tensor([False, True])
    out = lr_mirrored(x, swap, torch.as_tensor(a))
    H = np.eye(3) - 2.0 * np.outer(a, a)
    np.testing.assert_allclose(out[0].numpy(), x.numpy())
    np.testing.assert_allclose(out[1].numpy(), x.numpy()[list(_LR_SWAP)] @ H.T, atol=1e-12)
    torch.testing.assert_close(lr_mirrored(x, swap), lr_swapped(x, swap))


def test_bone_directions_read_a_detector_that_saw_the_back_with_mirror_depth(body):
    """A detector that takes the subject for their back labels the sides the other way and puts
    every limb's depth the other way (its 3-D: the pose reflected in depth, sides exchanged).
    The exchanged reading with mirror_depth scores the true pose at zero; the labels alone
    do not (the arms and clavicles point the wrong way in depth)."""
    cam = _camera()
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    view = cam.R[2]
    rel = X - X[0]
    seen = (rel - 2.0 * (rel @ view)[:, None] * view)[list(_LR_SWAP)]  # the back, sides exchanged
    fk = FrameKeypoints(cam.project(X)[list(_LR_SWAP)], torch.ones(10, dtype=DT), world=seen)
    fr = Frame(1, fk, extra={"lr_swap": torch.tensor([True])})
    kin = Kinematics(body, theta, False)
    mirrored = BoneDirections(bone_lengths(X), robust="l2", view=view, mirror_depth=True)
    labels = BoneDirections(bone_lengths(X), robust="l2")
    assert mirrored.residuals(kin, fr, False).energy().item() == pytest.approx(0.0, abs=1e-18)
    assert labels.residuals(kin, fr, False).energy().item() > 1.0
    with pytest.raises(ValueError, match="view"):
        BoneDirections(bone_lengths(X), mirror_depth=True)
    # per pose (the online fit's readings): the frame's lr_mirror says which reading is
    # reflected; replacing it on the same frame reads the evidence anew
    per_pose = BoneDirections(bone_lengths(X), robust="l2", view=view)
    fr.extra["lr_mirror"] = torch.tensor([True])
    assert per_pose.residuals(kin, fr, False).energy().item() == pytest.approx(0.0, abs=1e-18)
    fr.extra["lr_mirror"] = torch.tensor([False])
    assert per_pose.residuals(kin, fr, False).energy().item() > 1.0


def test_bone_directions_vanish_at_the_detectors_shape_of_any_size(body):
    """Directions, not lengths: the detector's shape scaled by any factor costs nothing."""
    cam = _camera()
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    for scale in (0.7, 1.0, 1.6):
        fk = FrameKeypoints(cam.project(X), torch.ones(10, dtype=DT), world=scale * (X - X[0]))
        term = BoneDirections(bone_lengths(X), sigma=0.08, robust="l2")
        ls = term.residuals(Kinematics(body, theta, False), Frame(1, fk), False)
        assert ls.energy().item() == pytest.approx(0.0, abs=1e-20)
    assert len(BONES) == ls.r.shape[1]


def test_robust_derivatives_against_autograd():
    s = torch.linspace(0.0, 9.0, 37, dtype=DT)[1:].requires_grad_(True)
    for name, rho in ROBUST_LOSSES.items():
        (g,) = torch.autograd.grad(rho(s).sum(), s)
        torch.testing.assert_close(ROBUST_DERIVATIVES[name](s.detach()), g, msg=name)
    ls = LeastSquares(
        torch.ones(2, 3, 2, dtype=DT), None, torch.tensor([1.0, 0.5, 0.0], dtype=DT), "cauchy", 2.0
    )
    w = robust_weights(ls)  # 2 c / (1 + 2)
    torch.testing.assert_close(w, torch.tensor([[2 / 3, 1 / 3, 0.0]] * 2, dtype=DT))


def test_energy_is_minus_two_log_density(body):
    cam = _camera()
    theta = _poses(body, 3)
    frame = _frame(body, cam, theta[:1])
    terms = _terms(body, cam)
    kin = Kinematics(body, theta, jacobian=False)
    total = sum(-2.0 * t.log_density(kin, frame) for t in terms)
    torch.testing.assert_close(energy_of(terms, kin, frame), total)


def test_terms_measure_nothing_without_evidence(body):
    cam = _camera()
    kin = Kinematics(body, _poses(body, 2), jacobian=False)
    empty = Frame(1)
    assert all(t.residuals(kin, empty, False) is None for t in _terms(body, cam))
    torch.testing.assert_close(energy_of(_terms(body, cam), kin, empty), torch.zeros(2, dtype=DT))


def test_sigma_by_prefix_takes_the_longest_match():
    names = ["root_tx", "root_yaw", "spine_1_flexion", "l_elbow_flexion", "r_elbow_pronation", "x"]
    s = sigma_by_prefix(
        names, {"root_t": 0.01, "root": 0.02, "elbow": 0.3, "elbow_pronation": 0.1}, 9.0, dtype=DT
    )
    assert s.tolist() == [0.01, 0.02, 9.0, 0.3, 0.1, 9.0]


def test_the_frame_cache_is_recomputed_when_the_reading_changes(body):
    """A term's view of the evidence is computed once per frame, and again (not a stale copy)
    once the frame's left/right reading or gate centre is replaced."""
    cam = _camera()
    theta = _poses(body, 2)
    frame = _frame(body, cam, theta[:1])
    term = Reprojection(cam, sigma=0.02, robust="l2", gate=0.0)
    kin = Kinematics(body, theta, jacobian=False)
    calls = []
    orig = term._detections
    term._detections = lambda fr: calls.append(1) or orig(fr)
    e0 = term.residuals(kin, frame, False).energy()
    torch.testing.assert_close(term.residuals(kin, frame, False).energy(), e0)
    assert len(calls) == 1  # the second evaluation reused the frame's view
    frame.extra["lr_swap"] = torch.tensor([True, True])
    e1 = term.residuals(kin, frame, False).energy()
    fresh = Frame(frame.t, frame.keypoints, extra={"lr_swap": torch.tensor([True, True])})
    torch.testing.assert_close(
        e1, Reprojection(cam, 0.02, "l2", gate=0.0).residuals(kin, fresh, False).energy()
    )
    assert len(calls) == 2 and not torch.allclose(e0, e1)


def test_face_points_turn_with_the_head(body):
    """The face points are the head centre plus the face's offsets in the head's frame: at
    rest the offsets themselves; a head turn of a about the vertical rotates them by a."""
    cam = _camera()
    term = HeadOrientation(body, cam, head=float(body.bones.head))
    theta = body.zero_pose(2)
    a = 0.4
    theta[1, body.dof_names.index("head_rotation")] = a
    F = term.points(theta)
    H = body.points(theta)[:, body.point_index(("head",))]  # (2, 1, 3)
    off = torch.tensor(list(FACE_OFFSETS.values()), dtype=DT) * (body.bones.head / 0.10)
    torch.testing.assert_close(F[0] - H[0], off)
    Rz = torch.tensor([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]], dtype=DT)
    torch.testing.assert_close(F[1] - H[1], off @ Rz.T)


def test_head_term_sees_a_head_turn_and_reads_left_and_right(body):
    """Exact face points of a turned head: the term vanishes at the turned pose and not at the
    straight one; with left and right exchanged, the mirror reading has the eyes and ears
    exchanged."""
    cam = _camera()
    term = HeadOrientation(body, cam, sigma=0.01, robust="l2", gate=0.0)
    theta = body.zero_pose(2)
    theta[:, :3] = torch.tensor([0.0, 0.0, 1.0], dtype=DT)
    theta[0, body.dof_names.index("head_rotation")] = 0.35
    face = cam.project(term.points(theta[:1]))[0]
    fk = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.zeros(10, dtype=DT), face=face,
                        face_confidence=torch.ones(5, dtype=DT))  # fmt: skip
    ls = term.residuals(Kinematics(body, theta, jacobian=False), Frame(1, fk), False)
    e = (ls.r**2).sum((-1, -2))
    assert float(e[0]) < 1e-18 and float(e[1]) > 1.0  # 20 deg: 2-5 px at 3 m, f = 300 px
    sw = Frame(1, fk, extra={"lr_swap": torch.tensor([False, True])})
    d, _ = term._detections(sw)
    torch.testing.assert_close(d[1], face[[0, 2, 1, 4, 3]])
    torch.testing.assert_close(d[0], face)


def test_head_term_moves_only_the_neck_and_head_by_default(body):
    """``moves="head"``: the Jacobian is the full one in the neck's and head's columns and
    zero elsewhere; the residuals are the same."""
    cam = _camera()
    theta = _poses(body, 2)
    frame = _frame(body, cam, theta[:1])
    kin = Kinematics(body, theta)
    full = HeadOrientation(body, cam, gate=0.0, moves="all").residuals(kin, frame, True)
    head = HeadOrientation(body, cam, gate=0.0).residuals(kin, frame, True)
    torch.testing.assert_close(head.r, full.r)
    cols = [i for i, n in enumerate(body.dof_names) if n.startswith(("neck_", "head_"))]
    rest = [i for i in range(body.dof) if i not in cols]
    assert len(cols) == 6
    torch.testing.assert_close(head.J[..., cols], full.J[..., cols])
    assert float(head.J[..., rest].abs().max()) == 0.0 and float(full.J[..., rest].abs().max()) > 0


def _calibrated(body, pose_gate: float):
    """A detector whose left forearm direction is off by a planted 30 deg rotation (fixed in the
    trunk's axes), calibrated at frame 0 where the true pose is known."""
    from scipy.spatial.transform import Rotation

    from eetorch.energy.bones import torso_frame

    cam = _camera()
    theta = _poses(body, 1)
    X = body.points(theta)[0, body.standard_index]
    lengths = bone_lengths(X)
    fore = BONES.index(("l_elbow", "l_wrist"))
    axis = np.array([0.3, -0.5, 0.8])
    bias = torch.tensor(
        Rotation.from_rotvec(math.radians(30.0) * axis / np.linalg.norm(axis)).as_matrix()
    )
    F0 = torso_frame(X)

    def detector(Xt):
        W = (Xt - Xt[0]).clone()
        F = torso_frame(Xt)
        d = Xt[8] - Xt[6]  # l_wrist - l_elbow
        W[8] = W[6] + F @ bias @ F.T @ d
        return FrameKeypoints(cam.project(Xt), torch.ones(10, dtype=DT), world=W)

    term = BoneDirections(lengths, sigma=0.08, robust="l2", pose_gate=pose_gate)
    fk0 = detector(X)
    term.calibrate(body, theta, None, fk0, X)
    return term, detector, theta, X, fore, F0


def test_3d_calibration_removes_a_planted_bias_and_the_pose_gate_limits_it(body):
    """Frame 0's rotation of the detected forearm onto the true one undoes a bias the detector
    keeps in the trunk's axes: the same pose later (the whole body turned by 20 deg) has no
    residual. With a pose gate the correction is whole where the forearm points as in frame 0
    and none where its detected direction is farther away than the gate."""
    for gate in (0.0, 20.0):
        term, detector, theta, X, fore, _ = _calibrated(body, gate)
        turned = theta.clone()
        turned[0, body.dof_names.index("root_yaw")] += math.radians(20.0)
        ls = term.residuals(Kinematics(body, turned, False), Frame(1, detector(
            body.points(turned)[0, body.standard_index])), False)  # fmt: skip
        assert ls.r[0, fore].abs().max().item() < 1e-9
    # the gate's rotation at full weight (the forearm as in frame 0) is frame 0's correction
    term, detector, theta, X, fore, _ = _calibrated(body, 20.0)
    ud, _ = term._detected(Frame(1, detector(X)))
    ungated, _ = _calibrated(body, 0.0)[0]._detected(Frame(1, detector(X)))
    torch.testing.assert_close(ud, ungated)
    torch.testing.assert_close(ud[fore], (X[8] - X[6]) / (X[8] - X[6]).norm())
    # the forearm bent elsewhere: with the gate the detector's (biased) direction is kept
    term, detector, theta, X, fore, _ = _calibrated(body, 20.0)
    bent = theta.clone()
    i = body.dof_names.index("l_elbow_flexion")
    bent[0, i] += math.radians(60.0)
    bent = body.clamp(bent)
    Xb = body.points(bent)[0, body.standard_index]
    fk = detector(Xb)
    ud, _ = term._detected(Frame(1, fk))
    raw = fk.world[8] - fk.world[6]
    torch.testing.assert_close(ud[fore], raw / raw.norm())


def test_one_kinematic_walk_serves_the_face_points_too(body):
    """The head term's face points from the batch's own walk equal a walk of their own, and
    the standard joints equal BodyModel.points_and_jacobian."""
    cam = _camera()
    theta = _poses(body, P=4, seed=3)
    kin = Kinematics(body, theta)
    X, JX = body.points_and_jacobian(theta, body.standard_index)
    torch.testing.assert_close(kin.X, X, rtol=0, atol=1e-12)
    torch.testing.assert_close(kin.JX, JX, rtol=0, atol=1e-12)
    face = HeadOrientation(body, cam).face
    idx = torch.arange(5)
    F, JF = kin.points_and_jacobian_of(face, idx)
    F0, JF0 = face.points_and_jacobian(theta, idx)
    torch.testing.assert_close(F, F0, rtol=0, atol=1e-12)
    torch.testing.assert_close(JF, JF0, rtol=0, atol=1e-12)
    assert face.shares_walk(body.fused_kinematics)
    other = BodyModel(body.bones, dtype=body.dtype).fused_kinematics
    assert not face.shares_walk(other)


def test_silhouette_jacobian_against_autograd_and_finite_differences(body):
    """On a linear distance map (where the map's central differences are its exact gradient
    and bilinear interpolation is exact) the silhouette term's analytic Jacobian equals
    autograd through ``grid_sample`` and central finite differences."""
    from eetorch.energy.silhouette import Silhouette

    cam = _camera((0.05, -0.01, 0.0, 0.0, 0.0))
    theta = _poses(body, 2)
    term = Silhouette(cam, None, sigma=0.02, robust="huber", samples=3, cover=10.0)
    H, W = 240, 320
    yy, xx = torch.meshgrid(torch.arange(H, dtype=DT), torch.arange(W, dtype=DT), indexing="ij")
    d = 0.3 * xx - 0.2 * yy + 80.0
    dmap = torch.stack([d, torch.full_like(d, 0.3), torch.full_like(d, -0.2)])
    # silhouette pixels for the coverage: some beyond the limbs, some on them
    q = torch.tensor([[20.0, 30.0], [300.0, 200.0], [160.0, 60.0], [100.0, 120.0]], dtype=DT)
    frame = Frame(t=3, extra={"silhouette": (dmap, q)})
    ls = term.residuals(Kinematics(body, theta), frame, jacobian=True)
    assert ls.r.shape == (2, 28, 1) and ls.J.shape == (2, 28, 1, body.dof)
    assert bool((ls.r[:, 24:] > 0).any())

    def r_of(th):
        kin = Kinematics.__new__(Kinematics)
        kin.body, kin.theta = body, th
        kin.X, kin.JX = body.points(th)[:, body.standard_index], None
        return term.residuals(kin, frame, jacobian=False).r

    uv = cam.project(body.points(theta)[:, body.standard_index])
    assert bool(
        ((uv[..., 0] > 0) & (uv[..., 0] < W - 1) & (uv[..., 1] > 0) & (uv[..., 1] < H - 1)).all()
    )
    for p in range(2):
        auto = torch.autograd.functional.jacobian(lambda th: r_of(th[None])[0], theta[p])
        torch.testing.assert_close(ls.J[p], auto, rtol=1e-7, atol=1e-7)
    h = 1e-6
    for dof in (7, body.dof_names.index("l_elbow_flexion")):
        e = torch.zeros_like(theta)
        e[:, dof] = h
        fd = (r_of(theta + e) - r_of(theta - e)) / (2 * h)
        torch.testing.assert_close(ls.J[..., dof], fd, rtol=1e-5, atol=1e-6)


def test_silhouette_distance_map_against_scipy():
    """The map is the Euclidean distance to the nearest foreground pixel (scipy's exact
    transform), zero on the silhouette; nothing where the frame equals the background."""
    from scipy import ndimage

    from eetorch.energy.silhouette import distance_map

    rng = np.random.default_rng(0)
    bg = rng.integers(0, 200, (60, 80, 3), dtype=np.uint8)
    frame = bg.copy()
    frame[20:40, 30:45] = 255  # the subject
    frame[5, 70] = 255  # one pixel of noise: opened away
    m = distance_map(frame, bg, threshold=0.1, open_px=1)
    fg = np.zeros((60, 80), bool)
    fg[20:40, 30:45] = True
    ref = ndimage.distance_transform_edt(~fg)
    assert np.all(m[0][fg] == 0)
    np.testing.assert_allclose(m[0], ref, atol=0.05)
    gy, gx = np.gradient(ref)
    np.testing.assert_allclose(m[1], gx, atol=0.05)
    np.testing.assert_allclose(m[2], gy, atol=0.05)
    assert distance_map(bg, bg) is None


def test_silhouette_pulls_a_limb_back_into_the_subjects_silhouette(body):
    """A rendered silhouette of a pose (its limbs drawn thick) and a start with the left arm
    raised out of it: the solver on the silhouette term alone (both ways) and a weak prior
    brings the forearm back inside, and its energy falls to near zero; the frame's evidence
    comes from :meth:`Silhouette.prepare` of a frame against its background."""
    import cv2

    from eetorch.energy.silhouette import SEGMENTS, Silhouette
    from eetorch.inference.solver import SolverConfig, solve
    from eetorch.joints import STANDARD_JOINTS

    cam = _camera()
    true = _poses(body, 1, seed=4)
    a = body.dof_names.index("l_shoulder_abduction")
    true[0, a] = 1.3  # the left arm out to the side
    true = body.clamp(true)
    uv = cam.project(body.points(true)[0, body.standard_index]).numpy()
    bg = np.full((240, 320, 3), 90, np.uint8)
    frame = bg.copy()
    for j, e in SEGMENTS:
        pa, pe = uv[STANDARD_JOINTS.index(j)], uv[STANDARD_JOINTS.index(e)]
        cv2.line(frame, tuple(int(round(v)) for v in pa), tuple(int(round(v)) for v in pe),
                 (230, 200, 180), 7)  # fmt: skip
    term = Silhouette(cam, bg, sigma=0.02, robust="huber", cover=10.0, gate=0.4)
    start = true.clone()
    start[0, a] = 2.0  # ... started higher, out of the silhouette
    start = body.clamp(start)
    ev = term.prepare(frame)
    fr = Frame(t=1, prediction=start, extra={"silhouette": ev})
    e0 = term.residuals(Kinematics(body, start), fr, jacobian=False).energy()
    prior = TemporalPrior(torch.full((body.dof,), 1.0, dtype=DT), weight=1.0)
    res = solve([term, prior], body, start, fr, SolverConfig(iterations=15))
    e1 = term.residuals(Kinematics(body, res.theta), fr, jacobian=False).energy()
    assert float(e0) > 5.0 and float(e1) < 0.1 * float(e0)
    w = body.standard_index[STANDARD_JOINTS.index("l_wrist")]
    d0 = (cam.project(body.points(start)[0, w]) - cam.project(body.points(true)[0, w])).norm()
    d1 = (cam.project(body.points(res.theta)[0, w]) - cam.project(body.points(true)[0, w])).norm()
    assert float(d1) < 0.5 * float(d0)


def test_pelvis_term_sees_the_pelvis_turn_and_reads_left_and_right(body):
    """The hip line turns with the root's yaw, not with the spine's rotation: at the true pose
    the residual vanishes; a turned trunk on a still pelvis keeps it zero, a turned root does
    not; the left/right-swapped reading scores the reversed line."""
    theta = body.zero_pose(1)
    term = PelvisOrientation(body, sigma=0.08)
    H = term.hips.points(theta)[0]
    u = (H[0] - H[1]) / (H[0] - H[1]).norm()
    fk = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.ones(10, dtype=DT), hips=u,
                        hips_confidence=torch.tensor(1.0, dtype=DT))  # fmt: skip
    trunk = theta.clone()
    for n in body.dof_names:
        if n.startswith("spine_") and n.endswith("_rotation"):
            trunk[0, body.dof_names.index(n)] = 0.2
    root = theta.clone()
    root[0, body.dof_names.index("root_yaw")] = 0.3
    poses = torch.cat([theta, body.clamp(trunk), root])
    e = term.residuals(Kinematics(body, poses, False), Frame(1, fk), jacobian=False).energy()
    # a yaw of 0.3 rad: |r| = (L / sigma) 2 sin(0.15) = 0.67
    assert float(e[0]) < 1e-20 and float(e[1]) < 1e-20 and float(e[2]) > 0.4
    fr = Frame(1, fk, extra={"lr_swap": torch.tensor([True])})
    e_sw = term.residuals(Kinematics(body, theta, False), fr, jacobian=False).energy()
    assert float(e_sw[0]) > 5.0  # the reversed line: |r| = 2 L / sigma = 4.5 (Huber: 8)
    # mirror_depth: the exchanged reading also reflects the line in depth; a detector that saw
    # the back of a turned pelvis gives the reversed line reflected, which it reads as the pose's
    view = torch.tensor([0.0, 1.0, 0.0], dtype=DT)
    turned = term.hips.points(root)[0]
    ut = (turned[0] - turned[1]) / (turned[0] - turned[1]).norm()
    back = -(ut - 2.0 * (ut @ view) * view)
    fk_back = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.ones(10, dtype=DT), hips=back,
                             hips_confidence=torch.tensor(1.0, dtype=DT))  # fmt: skip
    fr_back = Frame(1, fk_back, extra={"lr_swap": torch.tensor([True])})
    kin_root = Kinematics(body, root, False)
    mirrored = PelvisOrientation(body, sigma=0.08, view=view, mirror_depth=True)
    assert float(mirrored.residuals(kin_root, fr_back, False).energy()[0]) < 1e-20
    assert float(term.residuals(kin_root, fr_back, False).energy()[0]) > 0.4


@pytest.mark.parametrize("pitch_deg", [0.0, -25.0])
def test_root_in_the_grounds_axes_is_a_plain_decomposition(body, pitch_deg):
    """With ``sigma_vertical`` the root term's residual is the pelvis's offset from the root
    split, with numpy, into the horizontal across the view, the horizontal along it and the
    vertical, each over its own noise: a vertical offset costs only the vertical noise, however
    the camera is pitched (the camera's axes would charge a pitched camera's depth noise)."""
    a = math.radians(pitch_deg)
    Rx = np.array(
        [[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)], [0.0, math.sin(a), math.cos(a)]]
    )
    R = Rx @ np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # looking along +y
    cam = Camera.from_arrays([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]], R,
                             [0.0, 1.1, 3.0], (0.0,) * 5, (320, 240), dtype=DT)  # fmt: skip
    term = RootPosition(cam, sigma=0.05, sigma_depth=0.2, sigma_vertical=0.1)
    theta = _poses(body, 2)
    X = body.points(theta)[:, body.standard_index]
    root = X[0, 0] + torch.tensor([0.03, -0.04, 0.05], dtype=DT)
    fk = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.zeros(10, dtype=DT), root=root)
    ls = term.residuals(Kinematics(body, theta, jacobian=False), Frame(t=1, keypoints=fk), False)
    view = R[2] * np.array([1.0, 1.0, 0.0])  # the optical axis, horizontal
    view /= np.linalg.norm(view)
    across = np.cross([0.0, 0.0, 1.0], view)
    for p in range(2):
        d = (X[p, 0] - root).numpy()
        ref = [d @ across / 0.05, d @ view / 0.2, d[2] / 0.1]
        np.testing.assert_allclose(ls.r[p, 0].numpy(), ref, rtol=1e-12, atol=1e-12)
    # a purely vertical offset costs (dz / sigma_vertical)^2 and nothing else
    up = X[:1, 0] - torch.tensor([0.0, 0.0, 0.2], dtype=DT)
    fk = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.zeros(10, dtype=DT), root=up[0])
    kin = Kinematics(body, theta[:1], jacobian=False)
    r = term.residuals(kin, Frame(t=1, keypoints=fk), False).r[0, 0]
    torch.testing.assert_close(r, torch.tensor([0.0, 0.0, 2.0], dtype=DT), rtol=0, atol=1e-12)


def test_trunk_calibration_takes_out_frame_0s_depth_tilt_of_the_detectors_trunk(body):
    """A detector whose trunk leans 10 deg away from the camera in every frame (its whole upper
    body rotated about the axis across the view, about the pelvis): frame 0's tilt, measured
    against the known pose, is undone in the trunk bones of a later, other pose (residual 0),
    the arms' directions are left to their own calibration; a tilt beyond MAX_TRUNK_TILT_DEG is not taken
    (a wrong detection); without the camera's axis it is refused."""
    from eetorch.energy.bones import MAX_TRUNK_TILT_DEG

    cam = _camera()
    view = cam.R[2]
    theta = _poses(body, 2, seed=5)
    X0 = body.points(theta[:1])[0, body.standard_index]
    X1 = body.points(theta[1:])[0, body.standard_index]
    trunk = X0[3] - X0[0]  # pelvis to head
    axis = torch.linalg.cross(trunk, view, dim=-1)
    axis = (axis / axis.norm()).numpy()

    def detector(Xt, deg):
        tilt = torch.tensor(Rotation.from_rotvec(math.radians(deg) * axis).as_matrix())
        W = (Xt - Xt[0]) @ tilt.T
        return FrameKeypoints(cam.project(Xt), torch.ones(10, dtype=DT), world=W)

    arms = torch.tensor(["shoulder" in a or "elbow" in a for a, _ in BONES])
    for deg, taken in ((10.0, True), (MAX_TRUNK_TILT_DEG + 5.0, False)):
        term = BoneDirections(bone_lengths(X0), robust="l2", view=view, calibrate_trunk=True)
        term.calibrate(body, theta[:1], None, detector(X0, deg), X0)
        assert (term.trunk_tilt is not None) == taken
        fk1 = detector(X1, deg)
        ls = term.residuals(Kinematics(body, theta[1:], False), Frame(1, fk1), False)
        if taken:
            assert ls.r[0, ~arms].abs().max().item() < 1e-9
            plain = BoneDirections(bone_lengths(X0), robust="l2")  # the arms' own calibration
            plain.calibrate(body, theta[:1], None, detector(X0, deg), X0)
            ud, _ = term._detected(Frame(1, fk1))
            torch.testing.assert_close(ud[arms], plain._detected(Frame(1, fk1))[0][arms])
        else:
            assert ls.r[0, ~arms].abs().max().item() > 1e-3
    with pytest.raises(ValueError, match="optical axis"):
        BoneDirections(bone_lengths(X0), calibrate_trunk=True)
