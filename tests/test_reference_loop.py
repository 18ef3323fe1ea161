"""The per-particle numpy/OpenCV reference loop (experiments/reference_loop.py) against the
batched path, on a tiny case: the same FK, the same IK result per particle, the same features
and the same energies (within the stated tolerances), and a working tracker."""

from itertools import islice

import numpy as np
import pytest
import torch
from helpers import load_experiment

from eetorch.body.subject import fit_subject
from eetorch.data import load_sequence
from eetorch.features import compute_features
from eetorch.ik import IKConfig
from eetorch.inference.smc import image_to_tensor, limb_segments
from eetorch.likelihood import LikelihoodConfig, energy_terms, train_appearance
from eetorch.spaces import EndEffectorSpace

rl = load_experiment("reference_loop")


@pytest.fixture(scope="module")
def case(short_sequence):
    """Subject (float64), camera, the first frames and background of the short sequence."""
    seq = load_sequence(short_sequence)
    body, theta0, _ = fit_subject(seq.initial_joints, dtype=torch.float64)
    frames = list(islice(iter(seq.frames), 4))
    return seq, body, theta0, frames


def _poses(body, theta0, n, scale, seed):
    g = torch.Generator().manual_seed(seed)
    return body.clamp(theta0 + scale * torch.randn(n, body.dof, generator=g, dtype=body.dtype))


def test_fk_and_jacobian_match_batched(case):
    _, body, theta0, _ = case
    tree = rl.tree_from_body(body)
    th = _poses(body, theta0, 6, 0.3, 0)
    p_all = body.points(th).numpy()
    p_ee, J_ee = body.points_and_jacobian(th, body.end_effector_index)
    for i in range(th.shape[0]):
        pts, _, _ = rl.forward_kinematics(tree, th[i].numpy())
        np.testing.assert_allclose(pts, p_all[i], atol=1e-12)
        p, J = rl.points_and_jacobian(tree, th[i].numpy(), tree.ee_index)
        np.testing.assert_allclose(p, p_ee[i].numpy(), atol=1e-12)
        np.testing.assert_allclose(J, J_ee[i].numpy(), atol=1e-12)


@pytest.mark.parametrize("method,iters", [("lm", 5), ("gp", 30)])
def test_ik_per_particle_matches_batched(case, method, iters):
    """The loop solves each particle's problem alone; the batched solver all at once."""
    _, body, theta0, _ = case
    cfg = IKConfig(method=method, max_iter=iters, tol=1e-3)
    space = EndEffectorSpace(body, ik=cfg)
    g = torch.Generator().manual_seed(1)
    P = 5
    warm = _poses(body, theta0, P, 0.05, 2)
    s0 = space.initial_state(theta0, P)["s"]
    goals = s0 + 0.04 * torch.randn(P, 9, generator=g, dtype=torch.float64)
    res = space.solve_ik(goals, warm)
    tree = rl.tree_from_body(body)
    stiff = rl.stiffness_vector(tree, space.stiffness)
    ik_cfg = {k: getattr(cfg, k) for k in cfg.__dataclass_fields__}
    moved = 0.0
    for p in range(P):
        out = rl.solve_ik(
            tree, rl._ee_goals(goals[p].numpy()), warm[p].numpy(), tree.ee_index, ik_cfg, stiff
        )
        np.testing.assert_allclose(out.theta, res.theta[p].numpy(), atol=1e-9)
        assert out.iterations == int(res.iterations[p])
        assert out.error == pytest.approx(float(res.error[p]), abs=1e-9)
        moved = max(moved, float(np.abs(out.theta - warm[p].numpy()).max()))
    assert moved > 1e-3  # the solvers did move the poses


@pytest.fixture(scope="module")
def likelihood_case(case):
    seq, body, theta0, frames = case
    cfg = LikelihoodConfig(alpha_B=10.0)
    camera = seq.camera.to(dtype=torch.float64)
    img = image_to_tensor(frames[0], torch.float64, "cpu")
    bg = image_to_tensor(seq.background, torch.float64, "cpu")
    feats = compute_features(img, bg, cfg.bg_threshold, cfg.bg_scale)
    model = train_appearance(feats, limb_segments(body, camera, theta0), body.limb_widths(), cfg)
    ref_feats = rl.features(frames[0], seq.background, cfg.__dict__)
    return seq, body, theta0, camera, cfg, feats, model, ref_feats


def test_features_match_opencv(likelihood_case):
    *_, feats, _, ref = likelihood_case
    np.testing.assert_allclose(ref.stack, feats.stack.permute(1, 2, 0).numpy(), atol=1e-5)
    np.testing.assert_array_equal(ref.fg, feats.foreground.numpy().astype(np.uint8))
    assert 0 < ref.fg.mean() < 0.5  # the subject is in the foreground, most of the scene not


def test_appearance_model_matches(likelihood_case):
    _, body, theta0, camera, cfg, _, model, ref = likelihood_case
    tree = rl.tree_from_body(body)
    cam = rl.PinholeCamera.from_camera(camera)
    seg0 = rl.limb_segments(tree, cam, rl.forward_kinematics(tree, theta0[0].numpy())[0])
    np.testing.assert_allclose(seg0, limb_segments(body, camera, theta0)[0].numpy(), atol=1e-6)
    m = rl.train(ref, seg0, tree.limb_width, cfg.__dict__)
    np.testing.assert_allclose(m.sat, model.sat.numpy(), atol=1e-4)
    np.testing.assert_allclose(m.tex, model.tex.numpy(), atol=1e-4)
    np.testing.assert_allclose(m.alpha_T, model.alpha_T.numpy(), atol=1e-4)


def test_energies_per_particle_match_batched(likelihood_case):
    """Limb terms agree to 1e-4 (cv2.remap reads with 1/32-pixel fixed-point weights); the
    background distance to 3 % of the mask pixels (cv2.ellipse fills a polygon inscribed in the
    ellipse, the batched path counts pixel centres exactly), hence the total to
    ``alpha_B * 0.03``."""
    _, body, theta0, camera, cfg, feats, model, ref = likelihood_case
    tree = rl.tree_from_body(body)
    cam = rl.PinholeCamera.from_camera(camera)
    ref_model = rl.Appearance(
        model.sat.numpy(), model.tex.numpy(), model.alpha_T.numpy(), model.alpha_C.numpy()
    )
    th = _poses(body, theta0, 6, 0.08, 3)
    et = energy_terms(feats, limb_segments(body, camera, th), body.limb_widths(), model)
    totals = []
    for p in range(th.shape[0]):
        seg = rl.limb_segments(tree, cam, rl.forward_kinematics(tree, th[p].numpy())[0])
        e = rl.energy(ref, seg, tree.limb_width, ref_model, cfg.__dict__)
        np.testing.assert_allclose(e["limbs"], et.limbs[p].numpy(), atol=1e-4)
        np.testing.assert_allclose(e["emd_colour"], et.emd_colour[p].numpy(), atol=1e-4)
        np.testing.assert_allclose(e["emd_texture"], et.emd_texture[p].numpy(), atol=1e-4)
        assert e["background"] == pytest.approx(float(et.background[p]), abs=0.03)
        assert e["total"] == pytest.approx(float(et.total[p]), abs=cfg.alpha_B * 0.03 + 1e-4)
        totals.append(e["total"])
    assert np.ptp(totals) > 0.05  # the poses differ in energy: the comparison means something


@pytest.mark.parametrize("space", ["ee", "fp"])
def test_reference_tracker_runs(case, space):
    seq, body, theta0, frames = case
    space_cfg = (
        {"sigma": [0.005, 0.03], "damping": 0.5, "stiffness": {"root": 100.0, "spine": 10.0}}
        if space == "ee"
        else {"sigma_rot": 0.03, "sigma_trans": 0.005, "damping": 0.5}
    )
    T = len(frames)
    res = rl.track_reference(
        frames,
        T,
        space,
        body,
        seq.camera,
        theta0,
        seq.background,
        {"alpha_B": 10.0, "temperature": 0.05},
        space_cfg,
        {"method": "lm", "max_iter": 5, "tol": 1e-3},
        num_particles=4,
        seed=0,
    )
    assert res.joints.shape == (T, 10, 3) and np.isfinite(res.joints).all()
    np.testing.assert_allclose(res.joints[0], seq.initial_joints, atol=0.01)
    assert (res.frame_seconds[1:] > 0).all() and (res.ess[1:] >= 1.0 - 1e-9).all()
    err = np.linalg.norm(res.joints - seq.gt_joints[:T], axis=-1).mean(-1)
    assert err[1:].max() < 0.15  # a few frames in, the estimate stays near the truth
    # poses inside the limits
    tree = rl.tree_from_body(body)
    assert ((res.theta >= tree.lower - 1e-9) & (res.theta <= tree.upper + 1e-9)).all()
