"""The tracker end to end on a short synthetic sequence, in both spaces."""

from pathlib import Path

import numpy as np
import pytest
import torch

from eetorch.body.subject import fit_subject
from eetorch.camera import Camera
from eetorch.data import load_sequence
from eetorch.ik import IKConfig
from eetorch.inference.smc import FilterConfig, limb_segments, track
from eetorch.joints import STANDARD_JOINTS
from eetorch.likelihood import LikelihoodConfig
from eetorch.metrics import mpjpe_2d_per_frame, mpjpe_per_frame
from eetorch.spaces import EndEffectorSpace, FullPoseSpace


def _run(seq, space_name, P, seed=0, frames=None, lik=None):
    body, theta0, _ = fit_subject(seq.initial_joints)
    space = (
        EndEffectorSpace(body, ik=IKConfig(max_iter=5, tol=1e-3))
        if space_name == "ee"
        else FullPoseSpace(body)
    )
    cam = seq.camera.to(dtype=torch.float32)
    T = frames or seq.num_frames
    return track(
        iter(seq.frames),
        T,
        space,
        body,
        cam,
        theta0,
        seq.background,
        lik or LikelihoodConfig(alpha_B=10.0),
        P,
        FilterConfig(),
        seed=seed,
    )


@pytest.mark.slow
@pytest.mark.parametrize("space,P", [("ee", 25), ("fp", 200)])
def test_tracks_short_sequence(short_sequence, space, P):
    """Bounds from measured runs (3 seeds): 2-D 2.3-3.1 px mean, 3-D 79-114 mm mean.

    Standing still at the initial pose would end 25 px / 270 mm off: the arms rise by
    ~60 cm over these frames. The 3-D error is dominated by the wrists' depth, which a
    single camera barely observes.
    """
    seq = load_sequence(short_sequence)
    res = _run(seq, space, P)
    assert res.error is None and np.isfinite(res.theta).all()
    err3 = mpjpe_per_frame(res.joints, seq.gt_joints) * 1e3
    err2 = mpjpe_2d_per_frame(res.joints, seq.gt_joints, seq.camera)
    still = np.repeat(seq.gt_joints[:1], len(err2), 0)
    still2 = mpjpe_2d_per_frame(still, seq.gt_joints, seq.camera)
    assert still2[-1] > 20.0
    assert err2[1:].mean() < 6.0 and err2[-1] < 0.5 * still2[-1]
    assert err3[1:].mean() < 150.0


def test_same_seed_same_poses(short_sequence):
    seq = load_sequence(short_sequence)
    a = _run(seq, "ee", 10, seed=3, frames=6)
    b = _run(seq, "ee", 10, seed=3, frames=6)
    c = _run(seq, "ee", 10, seed=4, frames=6)
    np.testing.assert_array_equal(a.joints, b.joints)
    assert not np.array_equal(a.joints, c.joints)


def test_weights_never_nan_with_vanishing_likelihoods(short_sequence):
    """A temperature of 1e-7 makes every log-likelihood around -1e6: the filter still runs."""
    seq = load_sequence(short_sequence)
    res = _run(seq, "fp", 16, frames=5, lik=LikelihoodConfig(alpha_B=10.0, temperature=1e-7))
    assert res.error is None
    assert np.isfinite(res.joints).all() and np.isfinite(res.ess[1:]).all()


def test_limb_segments_equal_per_particle_projection():
    from eetorch.body import BodyModel

    body = BodyModel(dtype=torch.float64)
    cam = Camera.from_arrays(
        [[300, 0, 160], [0, 300, 120], [0, 0, 1]],
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
        [0, 1.2, 3.0],
        dtype=torch.float64,
    )
    th = body.zero_pose(4) + 0.1 * torch.randn(4, body.dof, dtype=torch.float64)
    th[:, body.dof_index(["root_tz"])] = 1.0
    seg = limb_segments(body, cam, th)
    for p in range(4):
        pts = body.points(th[p : p + 1])[0]
        for n, limb in enumerate(body.limbs):
            for k, name in enumerate((limb.start, limb.end)):
                X = pts[body.point_names.index(name)].numpy()
                xc = cam.R.numpy() @ X + cam.t.numpy()
                uv = (cam.K.numpy() @ xc)[:2] / xc[2]
                np.testing.assert_allclose(seg[p, n, k].numpy(), uv, atol=1e-9)


def test_partial_results_when_frames_run_out(short_sequence):
    seq = load_sequence(short_sequence)
    frames = [seq.frames[i] for i in range(4)]
    body, theta0, _ = fit_subject(seq.initial_joints)
    res = track(
        iter(frames),
        8,
        EndEffectorSpace(body),
        body,
        seq.camera.to(dtype=torch.float32),
        theta0,
        seq.background,
        LikelihoodConfig(),
        8,
    )
    assert res.error is not None and "frame 4" in res.error
    assert np.isfinite(res.joints[:4]).all() and np.isnan(res.joints[4:]).all()


def _pose_model(seq, keypoints=None, space="ee", dtype=torch.float64):
    from eetorch.features import compute_features
    from eetorch.inference.smc import PoseModel, image_to_tensor, train_first_frame

    body, theta0, _ = fit_subject(seq.initial_joints, dtype=dtype)
    sp = EndEffectorSpace(body) if space == "ee" else FullPoseSpace(body)
    cam = seq.camera.to(dtype=dtype)
    lik = LikelihoodConfig(alpha_B=10.0)
    bg = image_to_tensor(seq.background, dtype, "cpu")
    f0 = image_to_tensor(seq.frames[0], dtype, "cpu")
    app = train_first_frame(body, cam, theta0, f0, bg, lik)
    feats = compute_features(image_to_tensor(seq.frames[3], dtype, "cpu"), bg, lik.bg_threshold)
    return PoseModel(sp, body, cam, app, theta0, keypoints), feats


@pytest.mark.parametrize("space", ["ee", "fp"])
@pytest.mark.parametrize("with_keypoints", [False, True])
def test_partition_log_likelihoods_add_up_to_the_joint_one(short_sequence, space, with_keypoints):
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    kp = None
    if with_keypoints:
        uv = project_points(seq.camera, seq.gt_joints)
        conf = np.random.default_rng(0).uniform(0.2, 1.0, uv.shape[:2])
        kp = KeypointTerm(uv + 3.0, conf, sigma=0.03, gate=0.0)
    model, feats = _pose_model(seq, kp, space)
    state = model.initial_state(12, torch.Generator())
    state = model.propagate(state, 3, torch.Generator().manual_seed(0))
    full = model.log_likelihood(state, feats, 3)
    parts = sum(model.log_likelihood(state, feats, 3, part=k) for k in range(3))
    torch.testing.assert_close(parts, full, rtol=1e-10, atol=1e-9)


def test_keypoint_term_is_the_gaussian_log_density_near_the_detections(short_sequence):
    """With an L2 loss the term is -weight/2 sum_j c_j |r_j|^2 / sigma^2 (plain loop)."""
    from eetorch.energy.keypoints import KeypointTerm

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    rng = np.random.default_rng(1)
    uv = rng.uniform(50, 200, (T, 10, 2))
    conf = rng.uniform(0.0, 1.0, (T, 10))
    kp = KeypointTerm(uv, conf, sigma=0.05, robust="l2", weight=0.7, gate=0.0)
    with_kp, feats = _pose_model(seq, kp)
    without, _ = _pose_model(seq)
    state = with_kp.propagate(with_kp.initial_state(5, torch.Generator()), 3, torch.Generator())
    diff = (
        with_kp.log_likelihood(state, feats, 3) - without.log_likelihood(state, feats, 3)
    ).numpy()
    body, cam = with_kp.body, with_kp.camera
    sigma = 0.05 * cam.image_size[1]
    for p in range(5):
        pts = body.points(state["theta"][p : p + 1])[0, body.standard_index].numpy()
        ref = 0.0
        for j in range(10):
            xc = cam.R.numpy() @ pts[j] + cam.t.numpy()
            u = (cam.K.numpy() @ xc)[:2] / xc[2]
            ref += conf[3, j] * np.sum((u - uv[3, j]) ** 2) / sigma**2
        assert diff[p] == pytest.approx(-0.5 * 0.7 * ref, rel=1e-9)


@pytest.mark.slow
def test_keypoints_at_the_truth_pull_the_tracker_to_it(short_sequence):
    """Detections equal to the true projections (no noise, L2 loss) cut the 2-D error of ee10."""
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    body, theta0, _ = fit_subject(seq.initial_joints)
    uv = project_points(seq.camera, seq.gt_joints)
    errs = []
    for kp in (None, KeypointTerm(uv, np.ones(uv.shape[:2]), sigma=0.01, robust="l2")):
        res = track(
            iter(seq.frames),
            seq.num_frames,
            EndEffectorSpace(body, ik=IKConfig(max_iter=5, tol=1e-3)),
            body,
            seq.camera.to(dtype=torch.float32),
            theta0,
            seq.background,
            LikelihoodConfig(alpha_B=10.0),
            10,
            seed=0,
            keypoints=kp,
        )
        errs.append(mpjpe_2d_per_frame(res.joints, seq.gt_joints, seq.camera)[1:].mean())
    assert errs[1] < 0.5 * errs[0], errs


def _gate_setup(short_sequence):
    """The sequence, its true 2-D joints, unit confidences, 8 propagated particles at frame 3,
    the frame's features and the log-likelihood without keypoints."""
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    uv = project_points(seq.camera, seq.gt_joints)
    conf = np.ones(uv.shape[:2])
    without, feats = _pose_model(seq)
    state = without.propagate(without.initial_state(8, torch.Generator()), 3, torch.Generator())
    return seq, uv, conf, state, feats, without.log_likelihood(state, feats, 3)


def test_keypoint_gate_ignores_a_second_person(short_sequence):
    """Detections 100 px away from every particle (another person) change no weight; the same
    detections 3 px away do."""
    from eetorch.energy.keypoints import KeypointTerm

    seq, uv, conf, state, feats, base = _gate_setup(short_sequence)
    far, _ = _pose_model(seq, KeypointTerm(uv + [100.0, 0.0], conf, gate=0.15))
    near, _ = _pose_model(seq, KeypointTerm(uv + [3.0, 0.0], conf, gate=0.15))
    torch.testing.assert_close(far.log_likelihood(state, feats, 3), base)
    assert (near.log_likelihood(state, feats, 3) < base - 1e-3).all()


def test_world_term_against_a_plain_loop(short_sequence):
    """The 3-D pose term: -w/2 sum_j c_j |(X_j - X_pelvis) - W_j|^2 / s^2 with an L2 loss."""
    from dataclasses import replace

    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    rng = np.random.default_rng(2)
    uv = project_points(seq.camera, seq.gt_joints)
    conf = rng.uniform(0.1, 1.0, (T, 10))
    world = rng.normal(scale=0.3, size=(T, 10, 3))
    base = KeypointTerm(uv, conf, robust="l2", gate=0.0, world=world, world_sigma=0.07)
    m0, feats = _pose_model(seq, base)
    m1, _ = _pose_model(seq, replace(base, world_weight=0.6))
    state = m0.propagate(m0.initial_state(4, torch.Generator()), 3, torch.Generator())
    diff = (m1.log_likelihood(state, feats, 3) - m0.log_likelihood(state, feats, 3)).numpy()
    body = m0.body
    for p in range(4):
        X = body.points(state["theta"][p : p + 1])[0, body.standard_index].numpy()
        ref = sum(
            conf[3, j] * np.sum((X[j] - X[0] - world[3, j]) ** 2) / 0.07**2 for j in range(10)
        )
        assert diff[p] == pytest.approx(-0.5 * 0.6 * ref, rel=1e-9)


def test_pelvis_depth_term_against_a_plain_loop(short_sequence):
    """-c/2 ((z_pelvis - z_det) / s)^2 with an L2 loss, z along the camera's optical axis."""
    from dataclasses import replace

    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    uv = project_points(seq.camera, seq.gt_joints)
    conf = np.full(uv.shape[:2], 0.8)
    pelvis = seq.gt_joints[:, 0] + [0.0, 0.3, 0.0]
    base = KeypointTerm(uv, conf, robust="l2", gate=0.0, pelvis=pelvis)
    m0, feats = _pose_model(seq, base)
    m1, _ = _pose_model(seq, replace(base, depth_sigma=0.1))
    state = m0.propagate(m0.initial_state(4, torch.Generator()), 3, torch.Generator())
    diff = (m1.log_likelihood(state, feats, 3) - m0.log_likelihood(state, feats, 3)).numpy()
    R, t = m0.camera.R.numpy(), m0.camera.t.numpy()
    for p in range(4):
        X = m0.body.points(state["theta"][p : p + 1])[0, m0.body.standard_index[0]].numpy()
        z, zd = (R @ X + t)[2], (R @ pelvis[3] + t)[2]
        assert diff[p] == pytest.approx(-0.5 * 0.8 * ((z - zd) / 0.1) ** 2, rel=1e-9)


def test_keypoint_log_likelihood_gradient_matches_finite_differences(short_sequence):
    """The refinement's objective: autograd against central differences (float64)."""
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    rng = np.random.default_rng(3)
    uv = project_points(seq.camera, seq.gt_joints) + rng.normal(0.0, 4.0, (T, 10, 2))
    world = seq.gt_joints - seq.gt_joints[:, :1] + rng.normal(0.0, 0.02, (T, 10, 3))
    kp = KeypointTerm(
        uv, np.full((T, 10), 0.8), robust="huber", gate=0.0, world=world, world_weight=0.5
    )
    model, _ = _pose_model(seq, kp)
    X = torch.as_tensor(seq.gt_joints[3:4] + 0.01, dtype=torch.float64).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda x: model.keypoint_log_likelihood(x, 3), (X,))


def test_refinement_moves_the_estimate_onto_exact_detections(short_sequence):
    """Exact detections, a wide prior: the refined pose's 2-D error is a fraction of the
    start's; no iterations or no detection leave the pose as it was."""
    from dataclasses import replace

    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    model, _ = _pose_model(seq)
    body = model.body
    truth = model.theta0.clone()
    truth[:, body.dof_index(["l_shoulder_abduction", "r_elbow_flexion"])] += 0.4
    X = body.points(truth)[:, body.standard_index].detach().numpy()
    uv = np.repeat(project_points(seq.camera, X), T, axis=0)
    kp = KeypointTerm(uv, np.ones((T, 10)), sigma=0.01, robust="l2", gate=0.0)
    model, _ = _pose_model(seq, kp)
    start = model.theta0
    spread = torch.full((body.dof,), 0.5, dtype=torch.float64)

    def err(th):
        pts = body.points(th)[:, body.standard_index].detach().numpy()
        return np.linalg.norm(project_points(seq.camera, pts) - uv[:1], axis=-1).mean()

    refined = model.refine(start, 3, spread, 30)
    assert err(refined) < 0.2 * err(start), (err(refined), err(start))
    assert torch.all(refined >= body.lower) and torch.all(refined <= body.upper)
    torch.testing.assert_close(model.refine(start, 3, spread, 0), start)
    blind, _ = _pose_model(seq, replace(kp, confidence=np.zeros((T, 10))))
    torch.testing.assert_close(blind.refine(start, 3, spread, 30), start)


@pytest.mark.parametrize("space", ["ee", "fp"])
def test_a_given_root_drives_the_particles_and_nan_leaves_the_dynamics(short_sequence, space):
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.metrics import project_points

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    uv = project_points(seq.camera, seq.gt_joints)
    root = np.full((T, 3), np.nan)
    root[3] = seq.initial_joints[0] + [0.2, 0.1, 0.0]
    model, _ = _pose_model(seq, KeypointTerm(uv, np.ones((T, 10)), root=root), space)
    trans = model.body.dof_index(["root_tx", "root_ty", "root_tz"])
    state = model.initial_state(6, torch.Generator())
    given = model.propagate(state, 3, torch.Generator().manual_seed(0))
    torch.testing.assert_close(given["theta"][:, trans], torch.as_tensor(root[3]).expand(6, -1))
    free = model.propagate(state, 4, torch.Generator().manual_seed(0))
    assert not torch.allclose(free["theta"][:, trans], torch.as_tensor(root[3]).expand(6, -1))


def test_person_gate_rejects_another_person_whole_and_keeps_a_lost_arm(short_sequence):
    """gate_mode=person: all detections 100 px off count for nothing; an arm 100 px off with
    the torso in place counts exactly as without a gate (per joint it would be gated out)."""
    from dataclasses import replace

    from eetorch.energy.keypoints import KeypointTerm

    seq, uv, conf, state, feats, base = _gate_setup(short_sequence)
    person = KeypointTerm(uv + [100.0, 0.0], conf, gate=0.15, gate_mode="person")
    far, _ = _pose_model(seq, person)
    torch.testing.assert_close(far.log_likelihood(state, feats, 3), base)
    arm = uv.copy()
    arm[:, [STANDARD_JOINTS.index("l_elbow"), STANDARD_JOINTS.index("l_wrist")]] += 100.0
    lost = replace(person, uv=arm)
    ungated = replace(person, uv=arm, gate=0.0)
    per_joint = replace(person, uv=arm, gate_mode="joint")
    ll = {k: _pose_model(seq, v)[0].log_likelihood(state, feats, 3) for k, v in
          {"lost": lost, "ungated": ungated, "joint": per_joint}.items()}  # fmt: skip
    torch.testing.assert_close(ll["lost"], ll["ungated"])
    assert (ll["joint"] > ll["lost"] + 1.0).all()  # per joint the far arm is ignored


def test_the_paper_filter_through_the_pipeline_is_the_plain_filter_loop(short_sequence, tmp_path):
    """`+experiment=ee25` (inference=smc) through run_tracking gives, bit for bit, the poses of a
    plain loop over the generic particle filter with the paper's model and settings."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.run  # noqa: F401  (resolvers)
    from eetorch.features import compute_features
    from eetorch.filter.smc import ParticleFilter
    from eetorch.inference.smc import PoseModel, image_to_tensor, train_first_frame
    from eetorch.session.build import build_space, build_subject
    from eetorch.session.pipeline import run_tracking

    conf = str(Path(__file__).resolve().parents[1] / "conf")
    T = 6
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        c = compose("run", overrides=["+experiment=ee25", f"sequence.path={short_sequence}",
                                      f"sequence.max_frames={T}", "outputs.video=false",
                                      "outputs.plots=false", "outputs.progress=false"])  # fmt: skip
    cfg = OmegaConf.to_container(c, resolve=True)
    assert cfg["inference"]["name"] == "smc"
    run_tracking(cfg, tmp_path / "run")
    got = np.load(tmp_path / "run" / "poses.npz")["joints3d"]

    seq = load_sequence(short_sequence)
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    space = build_space(cfg["space"], body, IKConfig(**cfg["ik"]))
    lik = LikelihoodConfig(**cfg["likelihood"])
    cam = seq.camera.to(dtype=body.dtype)
    bg = image_to_tensor(seq.background, body.dtype, "cpu")
    f0 = image_to_tensor(seq.frames[0], body.dtype, "cpu")
    model = PoseModel(space, body, cam, train_first_frame(body, cam, theta0, f0, bg, lik), theta0)
    fc = cfg["filter"]
    pf = ParticleFilter(model, cfg["particles"], resampler=fc["resampler"], t0=1,
                        ess_threshold=fc["ess_threshold"], estimator=fc["estimator"],
                        generator=torch.Generator().manual_seed(cfg["seed"]),
                        partitioned=fc["partitioned"], layers=fc["layers"], beta=fc["beta"],
                        shrink=fc["shrink"])  # fmt: skip
    ref = [seq.initial_joints]
    with torch.no_grad():
        for t in range(1, T):
            img = image_to_tensor(seq.frames[t], body.dtype, "cpu")
            feats = compute_features(img, bg, lik.bg_threshold, lik.bg_scale, lik.gradient)
            est = pf.step(feats).estimate
            ref.append(body.points(est)[0, body.standard_index].double().numpy())
    np.testing.assert_array_equal(got, np.stack(ref))
