"""The online fit: the Levenberg-Marquardt solver, the depth-flip hypotheses, the engine."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from scipy.optimize import least_squares

from eetorch.body import BodyModel
from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.energy.bones import BoneDirections, bone_lengths
from eetorch.energy.keypoints import KeypointTerm
from eetorch.energy.prior import TemporalPrior
from eetorch.energy.reprojection import Reprojection
from eetorch.energy.robust import _LR_SWAP
from eetorch.energy.root import RootPosition
from eetorch.inference.fit import FitConfig, FitTracker
from eetorch.inference.hypotheses import ARMS, arm_flips, other_intersection
from eetorch.inference.solver import SolverConfig, normal_equations, solve

DT = torch.float64


def _camera() -> Camera:
    R = torch.tensor([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    K = [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]]
    return Camera.from_arrays(K, R, [0.0, 1.1, 3.0], None, (320, 240), dtype=DT)


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=DT)


def _pose(body, seed=0, scale=0.25):
    g = torch.Generator().manual_seed(seed)
    th = body.zero_pose(1) + scale * torch.randn((1, body.dof), generator=g, dtype=DT)
    th[:, :3] = torch.tensor([0.1, -0.2, 1.0], dtype=DT)
    el = [body.dof_names.index(f"{s}_elbow_flexion") for s in "lr"]
    th[:, el] = 1.0  # bent elbows: the flips exist
    return body.clamp(th)


class _Goal(LeastSquaresTerm):
    """Linear residuals ``A theta - b`` (a least-squares problem with a known answer)."""

    name = "goal"

    def __init__(self, A, b, robust="l2"):
        self.A, self.b, self.robust = A, b, robust

    def residuals(self, kin, frame, jacobian):
        r = (kin.theta @ self.A.T - self.b)[..., None]
        J = self.A[None, :, None, :].expand(kin.P, -1, 1, -1) if jacobian else None
        return LeastSquares(r, J, torch.ones(self.A.shape[0], dtype=DT), self.robust, 1.0)


def test_solver_finds_the_linear_least_squares_solution_within_bounds(body):
    """A linear problem with a box: the solution equals scipy's bounded least squares."""
    g = torch.Generator().manual_seed(3)
    D = body.dof
    A = torch.randn((60, D), generator=g, dtype=DT)
    b = torch.randn(60, generator=g, dtype=DT) * 2.0
    term = _Goal(A, b)
    cfg = SolverConfig(iterations=60, damping=1e-6)
    res = solve([term], body, body.zero_pose(2), Frame(1), cfg)
    lo, hi = body.fit_lower.numpy(), body.fit_upper.numpy()  # the root's yaw is free
    ref = least_squares(
        lambda x: A.numpy() @ x - b.numpy(), np.clip(np.zeros(D), lo, hi), bounds=(lo, hi),
        xtol=1e-14, ftol=1e-14, gtol=1e-14,
    )  # fmt: skip
    lo_t, hi_t = body.fit_lower - 1e-12, body.fit_upper + 1e-12
    assert (res.theta >= lo_t).all() and (res.theta <= hi_t).all()
    np.testing.assert_allclose(res.theta[0].numpy(), ref.x, atol=1e-5)
    np.testing.assert_allclose(res.energy[0].item(), 2 * ref.cost, rtol=1e-6)


def test_normal_equations_give_half_the_gradient(body):
    """g = J^T W r is half the gradient of the robust energy (autograd)."""
    cam = _camera()
    th = _pose(body)
    X = body.points(th)[0, body.standard_index]
    from eetorch.energy.keypoints import FrameKeypoints

    fk = FrameKeypoints(cam.project(X) + 7.0, torch.ones(10, dtype=DT), world=(X - X[0]) * 1.1)
    fr = Frame(1, fk, prediction=th + 0.1)
    terms = [
        Reprojection(cam, robust="cauchy", gate=0.0),
        BoneDirections(bone_lengths(X), robust="huber"),
        TemporalPrior(torch.full((body.dof,), 0.3, dtype=DT)),
    ]
    theta = th + 0.05
    _, g = normal_equations(terms, Kinematics(body, theta), fr)
    x = theta.clone().requires_grad_(True)

    def energy(x):
        kin = Kinematics.__new__(Kinematics)
        kin.body, kin.theta = body, x
        kin.X, kin.JX = body.points(x)[:, body.standard_index], None
        return sum(t.residuals(kin, fr, False).energy() for t in terms).sum()

    (grad,) = torch.autograd.grad(energy(x), x)
    torch.testing.assert_close(g, 0.5 * grad, rtol=1e-8, atol=1e-8)


def test_depth_flips_keep_every_projection_and_bone_length(body):
    cam = _camera()
    X = body.points(_pose(body))[0, body.standard_index]
    C = cam.center
    uv = cam.project(X)
    for side in "lr":
        s, e, w = ARMS[side]
        flips = arm_flips(X, C, side)
        assert flips.shape == (3, 10, 3)
        for f in flips:
            if not torch.isfinite(f).all():
                continue
            torch.testing.assert_close(cam.project(f), uv, rtol=0, atol=1e-9)
            for a, bb in ((s, e), (e, w)):
                assert (f[a] - f[bb]).norm().item() == pytest.approx(
                    (X[a] - X[bb]).norm().item(), abs=1e-9
                )
            assert not torch.allclose(f, X)  # a different pose, in depth
        # wrist-only flip keeps the elbow; elbow flips move it
        torch.testing.assert_close(flips[0, e], X[e])
        assert (flips[1, e] - X[e]).norm() > 1e-3


def test_other_intersection_is_the_second_root():
    C = torch.zeros(3, dtype=DT)
    centre = torch.tensor([0.0, 0.0, 5.0], dtype=DT)
    P = torch.tensor([0.0, 0.0, 4.0], dtype=DT)  # on the sphere of radius 1, near side
    torch.testing.assert_close(
        other_intersection(C, P, centre), torch.tensor([0.0, 0.0, 6.0], dtype=DT)
    )


def _synthetic(body, T=12, swap_at=()):
    """A moving pose and its exact 2-D and 3-D evidence (left/right swapped at ``swap_at``)."""
    cam = _camera()
    th0 = _pose(body, seed=4, scale=0.15)
    steps = torch.linspace(0, 1, T, dtype=DT)[:, None]
    arm = [body.dof_names.index(n) for n in ("l_shoulder_abduction", "r_shoulder_flexion")]
    theta = th0.repeat(T, 1)
    theta[:, arm] += 0.8 * steps
    X = body.points(theta)[:, body.standard_index]
    uv = cam.project(X).numpy()
    world = (X - X[:, :1]).numpy()
    for t in swap_at:
        uv[t], world[t] = uv[t][list(_LR_SWAP)], world[t][list(_LR_SWAP)]
    kp = KeypointTerm(uv, np.ones((T, 10)), world=world, world_weight=1.0, root=X[:, 0].numpy())
    return cam, theta, X, kp


def _fit(body, cam, theta0, kp, X0, **cfg):
    terms = [
        Reprojection(cam, sigma=0.01, robust="huber", gate=0.3),
        BoneDirections(bone_lengths(X0), sigma=0.05, robust="huber"),
        TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT)),
        RootPosition(cam, sigma=0.02, sigma_depth=0.02),
    ]
    return FitTracker(body, cam, theta0, terms, kp, FitConfig(**cfg))


def test_fit_follows_exact_evidence(body):
    cam, theta, X, kp = _synthetic(body)
    fit = _fit(body, cam, theta[:1], kp, X[0], flips=False)
    fit.start(np.zeros((240, 320, 3), np.uint8))
    errs = []
    for t in range(1, len(theta)):
        est = fit.step(np.zeros((240, 320, 3), np.uint8)).theta
        Xe = body.points(est)[0, body.standard_index]
        errs.append((Xe - X[t]).norm(dim=-1).mean().item())
    assert max(errs) < 0.01, errs  # within 1 cm of the truth every frame


def test_fit_follows_a_subject_who_turns_past_the_yaws_range(body):
    """A subject turning from 150 to 300 deg of heading: the root's yaw is periodic, so the fit
    keeps turning past 180 deg (the URDF range's end) and stays on the truth. With the yaw
    stopped at 180 deg (the same fit on the URDF's limits) the spine's and clavicles' axial
    rotation take the rest of the turn until they too reach their limits, and the fit falls
    behind."""

    def run(b):
        cam, theta, X, kp = _synthetic(b, T=31)
        yaw = b.dof_names.index("root_yaw")
        theta[:, yaw] = torch.deg2rad(torch.linspace(150.0, 300.0, len(theta), dtype=DT))
        X = b.points(theta)[:, b.standard_index]
        kp = KeypointTerm(cam.project(X).numpy(), np.ones((len(X), 10)),
                          world=(X - X[:, :1]).numpy(), world_weight=1.0, root=X[:, 0].numpy())  # fmt: skip
        fit = _fit(b, cam, theta[:1], kp, X[0], flips=False, mirror=False)
        fit.start(np.zeros((240, 320, 3), np.uint8))
        est = torch.cat([theta[:1]] + [fit.step(np.zeros((240, 320, 3), np.uint8)).theta
                                       for _ in range(1, len(theta))])  # fmt: skip
        err = (b.points(est)[:, b.standard_index] - X).norm(dim=-1).mean(-1)
        return err, float(torch.rad2deg(est[-1, yaw]))

    err, yaw = run(body)
    assert err.max() < 0.01, err
    assert yaw > 200.0
    stopped = BodyModel(dtype=DT)
    stopped.fit_lower, stopped.fit_upper = stopped.lower, stopped.upper
    err_stopped, yaw_stopped = run(stopped)
    assert yaw_stopped <= 180.0 + 1e-9 and err_stopped[-1] > 0.03, err_stopped


def test_mirror_hypothesis_undoes_a_swapped_detection(body):
    """Frames whose detections have left and right exchanged: with the mirror hypothesis the
    fit stays on the truth; without it, the swapped frame pulls it away."""
    swap_at = (5, 6)
    cam, theta, X, kp = _synthetic(body, swap_at=swap_at)
    errors = {}
    for mirror in (True, False):
        fit = _fit(body, cam, theta[:1], kp, X[0], mirror=mirror, flips=False)
        fit.start(np.zeros((240, 320, 3), np.uint8))
        e = []
        for t in range(1, len(theta)):
            est = fit.step(np.zeros((240, 320, 3), np.uint8)).theta
            e.append((body.points(est)[0, body.standard_index] - X[t]).norm(dim=-1).mean().item())
        errors[mirror] = e
    assert max(errors[True]) < 0.01
    assert max(errors[False][4:6]) > 3 * max(errors[True][4:6])


def test_flip_hypotheses_are_poses_that_project_alike(body):
    """The fit's flip hypotheses are poses within the joint limits (found by IK) whose joints
    project within a few pixels of the original's, with the flipped arm in another depth."""
    cam, theta, X, kp = _synthetic(body, T=3)
    fit = _fit(body, cam, theta[:1], kp, X[0], mirror=False)
    poses = fit._flips(theta[:1], ("l",))
    assert poses is not None and 1 <= poses.shape[0] <= 3
    assert (poses >= body.lower - 1e-9).all() and (poses <= body.upper + 1e-9).all()
    std = body.standard_index
    Xf = body.points(poses)[:, std]
    assert ((cam.project(Xf) - cam.project(X[0])).norm(dim=-1).amax(-1) < 5.0).all()
    depth = cam.depth(Xf[:, 8]) - cam.depth(X[0, 8])  # the left wrist moved in depth
    assert (depth.abs() > 0.03).all()
    torch.testing.assert_close(Xf[:, 9], X[0, 9].expand(len(poses), 3), atol=2e-3, rtol=0)


def test_only_disputed_arms_are_flipped(body):
    """With a threshold, an arm's flips are proposed only where the detector's 3-D direction of
    its upper arm or forearm differs from the pose's by more than the threshold."""
    cam, theta, X, kp = _synthetic(body, T=3)
    world = kp.world.copy()
    world[1, 8] = world[1, 6] + (world[1, 6] - world[1, 8])  # left forearm reversed
    from dataclasses import replace

    kp2 = replace(kp, world=world)
    fit = _fit(body, cam, theta[:1], kp2, X[0], flip_threshold=30.0)
    fk = kp2.frame(1, DT)
    assert fit._disputed(theta[1:2], fk, False) == ["l"]
    assert fit._disputed(theta[1:2], kp.frame(1, DT), False) == []
    fit0 = _fit(body, cam, theta[:1], kp2, X[0], flip_threshold=0.0)
    assert fit0._disputed(theta[1:2], fk, False) == ["l", "r"]


def test_a_close_second_hypothesis_marks_the_step_unsure(body):
    """`depth_flip` (the reliability mark): set where another hypothesis comes within
    `ambiguity` of the best energy; the mirror of exact, asymmetric evidence is far off."""
    cam, theta, X, kp = _synthetic(body, T=3)
    steps = {}
    for amb in (2.0, 1e12):
        fit = _fit(body, cam, theta[:1], kp, X[0], flips=False, ambiguity=amb)
        fit.start(None)
        steps[amb] = fit.step(None)
    assert not steps[2.0].depth_flip and steps[1e12].depth_flip
    alone = _fit(body, cam, theta[:1], kp, X[0], flips=False, mirror=False, ambiguity=1e12)
    alone.start(None)
    assert not alone.step(None).depth_flip  # one hypothesis: nothing to be unsure between


def test_frame0_calibration_recovers_a_planted_detector_offset(body):
    """Detections of points 4 cm off every joint, fixed in the joints' limb frames (a detector
    that marks the shoulder's outline, not its centre): the offsets measured at frame 0, where the
    pose is known, equal the planted ones across the view, and calibrated the fit stays on the
    truth in later frames while uncalibrated it follows the offset points."""
    from eetorch.energy.calibration import detector_offsets
    from eetorch.joints import STANDARD_JOINTS

    cam, theta, X, _ = _synthetic(body, T=6)
    g = torch.Generator().manual_seed(5)
    # at the joint's depth (in the camera's image plane at frame 0: what a 2-D detection shows)
    xy = torch.randn((10, 2), generator=g, dtype=DT)
    planted = torch.cat(
        [0.04 * xy / xy.norm(dim=-1, keepdim=True), torch.zeros(10, 1, dtype=DT)], -1
    )
    planted = planted @ cam.R  # camera axes -> world
    markers = body.offset_points(STANDARD_JOINTS, theta[:1], planted)
    moved = markers.points(theta)  # (T, 10, 3): the offset points in every frame
    uv = cam.project(moved).numpy()
    kp = KeypointTerm(uv, np.ones((6, 10)), world=(X - X[:, :1]).numpy(), world_weight=1.0,
                      root=X[:, 0].numpy())  # fmt: skip
    off = detector_offsets(cam, X[0], kp.frame(0, DT))
    torch.testing.assert_close(off, planted, atol=1e-6, rtol=0)
    errors = {}
    for calibrate in (1.0, 0.0):
        fit = _fit(body, cam, theta[:1], kp, X[0], flips=False, mirror=False, calibrate=calibrate)
        fit.start(None)
        e = []
        for t in range(1, 6):
            est = fit.step(None).theta
            e.append((body.points(est)[0, body.standard_index] - X[t]).norm(dim=-1).mean().item())
        errors[calibrate] = max(e)
    assert errors[1.0] < 0.01 and errors[0.0] > 2 * errors[1.0], errors


def test_3d_calibration_is_chosen_only_where_frame_0s_bias_holds(body):
    """A detector whose left forearm points 30 deg off in frame 0. Where the bias persists,
    the fit reads the corrected directions (``calibrated``) and stays on the truth; where it
    was frame 0's alone, the raw reading wins the frames after it, and the fit stays on the
    truth, while a fit forced to the correction (``calibrate_3d_raw=False``) is pulled away."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    cam, theta, X, kp = _synthetic(body, T=6)
    R = Rotation.from_rotvec(np.radians(30.0) * np.array([0.0, 0.6, 0.8])).as_matrix()

    def biased(frames):
        world = kp.world.copy()
        for t in frames:  # l_wrist about l_elbow
            world[t, 8] = world[t, 6] + R @ (world[t, 8] - world[t, 6])
        return replace(kp, world=world)

    def run(kpb, **cfg):
        fit = _fit(body, cam, theta[:1], kpb, X[0], flips=False, mirror=False,
                   calibrate_3d=True, **cfg)  # fmt: skip
        fit.start(None)
        e = []  # the left forearm's direction error, degrees
        for t in range(1, 6):
            Xe = body.points(fit.step(None).theta)[0, body.standard_index]
            u, v = Xe[8] - Xe[6], X[t, 8] - X[t, 6]
            e.append(np.degrees(np.arccos(float(u @ v / (u.norm() * v.norm())))))
        return max(e), fit.calibrated

    err, chosen = run(biased(range(6)))
    assert chosen == [True] * 6 and err < 2.0, (err, chosen)
    err, chosen = run(biased([0]))
    assert chosen == [True] + [False] * 5 and err < 2.0, (err, chosen)
    forced, chosen = run(biased([0]), calibrate_3d_raw=False)
    assert chosen is None and forced > 3 * err, (forced, err)


def test_the_other_3d_reading_marks_a_step_unsure_only_where_it_moves_a_joint(body):
    """With both 3-D readings and every alternative counted as close (ambiguity 1e12), the
    other reading marks the step unsure only where its pose puts a joint farther than
    ``ambiguity_m`` from the best one: never where the detector is exact (the readings are
    the same), with a 30 deg forearm bias at a threshold of 0.1 mm, and not at 5 cm, where the
    exact 2-D keeps both readings' poses together."""
    from dataclasses import replace

    from scipy.spatial.transform import Rotation

    cam, theta, X, kp = _synthetic(body, T=3)
    R = Rotation.from_rotvec(np.radians(30.0) * np.array([0.0, 0.6, 0.8])).as_matrix()
    world = kp.world.copy()
    for t in range(3):
        world[t, 8] = world[t, 6] + R @ (world[t, 8] - world[t, 6])
    marks = {}
    for name, k, m in (("exact", kp, 1e-4), ("biased", replace(kp, world=world), 1e-4),
                       ("biased_5cm", replace(kp, world=world), 0.05)):  # fmt: skip
        fit = _fit(body, cam, theta[:1], k, X[0], flips=False, mirror=False, calibrate_3d=True,
                   ambiguity=1e12, ambiguity_m=m)  # fmt: skip
        fit.start(None)
        marks[name] = fit.step(None).depth_flip
    assert marks == {"exact": False, "biased": True, "biased_5cm": False}, marks


def test_fit_reads_the_silhouette_of_each_frame(body):
    """Frames that show only the subject's silhouette (its limbs drawn against a plain
    background) and no detections: the fit with the silhouette term follows the raised arms
    (the term's evidence is prepared from each frame), the prior alone does not."""
    from eetorch.energy.silhouette import Silhouette

    cam, theta, X, _ = _synthetic(body)
    bg = np.full((240, 320, 3), 90, np.uint8)

    def render(t):
        return _render_limbs(cam, X[t], bg, 7)

    errs = {}
    for name, extra in (("prior", []), ("silhouette", [Silhouette(cam, bg, cover=10.0)])):
        terms = [TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT))] + extra
        fit = FitTracker(body, cam, theta[:1], terms, None, FitConfig(flips=False))
        fit.start(render(0))
        e = []
        for t in range(1, len(theta)):
            est = fit.step(render(t)).theta
            Xe = body.points(est)[0, body.standard_index]
            e.append((cam.project(Xe) - cam.project(X[t])).norm(dim=-1).max().item())
        errs[name] = e
    # the silhouette does not fix where a joint lies along its limb: the fit lags, but at a
    # third of the prior's lag (the largest projected joint error, px)
    assert all(s < 0.5 * p for s, p in zip(errs["silhouette"][3:], errs["prior"][3:])), errs
    assert errs["silhouette"][-1] < 0.4 * errs["prior"][-1], errs


def test_image_term_in_the_solve_has_the_gradient_of_its_energy(short_sequence):
    """The paper's likelihood as a least-squares term (``solve=True``): ``w r^2`` is
    ``-2 w log l`` of its smooth form, its Jacobian matches central finite differences of the
    residual, and a few solver steps from a perturbed pose (with a temporal prior about it)
    lower the image energy."""
    from eetorch.body import BodyModel
    from eetorch.data import load_sequence
    from eetorch.energy.base import Frame, Kinematics
    from eetorch.energy.image import ImageLikelihood
    from eetorch.inference.solver import SolverConfig, solve
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.synth.motions import make_motion

    body = BodyModel(dtype=DT)
    theta = make_motion("shoulder_abduction", body, fps=25.0)[:40]
    seq = load_sequence(short_sequence)
    cam = seq.camera.to(dtype=DT)
    from eetorch.inference.smc import image_to_tensor

    bg = image_to_tensor(seq.background, DT, body.device)
    term = ImageLikelihood(body, cam, LikelihoodConfig(), bg, weight=0.5, solve=True)
    term.learn(seq.frames[0], theta[:1])
    t = 20
    fr = Frame(t, image=term.features(seq.frames[t]))
    g = torch.Generator().manual_seed(0)
    arm = [
        body.dof_names.index(n)
        for n in ("l_shoulder_abduction", "l_elbow_flexion", "spine_1_rotation")
    ]
    th = theta[t : t + 1].repeat(2, 1)
    th[:, arm] += 0.15 * torch.randn((2, len(arm)), generator=g, dtype=DT)
    th = body.clamp(th)
    ls = term.residuals(Kinematics(body, th), fr, jacobian=True)
    torch.testing.assert_close(
        ls.energy(), -2.0 * term.log_density(Kinematics(body, th, False), fr)
    )
    h = 1e-6
    for d in arm:
        e = torch.zeros_like(th)
        e[:, d] = h
        rp = term.residuals(Kinematics(body, th + e, False), fr, jacobian=False).r
        rm = term.residuals(Kinematics(body, th - e, False), fr, jacobian=False).r
        torch.testing.assert_close(ls.J[..., d], (rp - rm) / (2 * h), rtol=1e-3, atol=1e-4)
    # the solve sees one residual per pose: with the temporal prior beside it (as in the fit)
    # its normal equations are regular
    fr.prediction = th
    prior = TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT))
    res = solve([term, prior], body, th, fr, SolverConfig(iterations=5))
    e0 = term.residuals(Kinematics(body, th, False), fr, jacobian=False).energy()
    e1 = term.residuals(Kinematics(body, res.theta, False), fr, jacobian=False).energy()
    assert bool((e1 < e0).all()), (e0, e1)


def _off_start(body, T=10):
    """The truth moving, its exact 2-D and placed 3-D detections, and a first pose 1 m to the
    side of it (a fit that has left the person: its projection ~100 px from every detection,
    beyond the reprojection gate of 72 px). No latched root: nothing else pulls it back."""
    cam, theta, X, _ = _synthetic(body, T=T)
    kp = KeypointTerm(cam.project(X).numpy(), np.ones((T, 10)), world=(X - X[:, :1]).numpy(),
                      world_weight=1.0, pelvis=X[:, 0].numpy())  # fmt: skip
    off = theta[:1].clone()
    off[:, 0] += 1.0
    return cam, theta, X, kp, off


def _track(body, cam, theta0, kp, X0, T, **cfg):
    fit = _fit(body, cam, theta0, kp, X0, flips=False, mirror=False, **cfg)
    fit.start(np.zeros((240, 320, 3), np.uint8))
    steps = [fit.step(np.zeros((240, 320, 3), np.uint8)) for _ in range(1, T)]
    est = torch.cat([theta0] + [s.theta for s in steps])
    return body.points(est)[:, body.standard_index], steps, fit


def test_a_fit_off_the_evidence_comes_back_to_the_detector_s_pose(body):
    """Off the person, the gate hides every detection from the fit and the prior holds it
    where it is: it stays a metre off. With ``recover`` the check fires at the first frame, the
    detector's placed pose wins, and the fit is on the truth from then on."""
    T = 10
    cam, theta, X, kp, off = _off_start(body, T)
    Xe, steps, _ = _track(body, cam, off, kp, X[0], T)
    err = (Xe - X).norm(dim=-1).mean(-1)
    assert err[1:].min() > 0.5, err  # lost for good
    assert not any(s.recovered for s in steps)
    Xe, steps, fit = _track(body, cam, off, kp, X[0], T, recover=0.1)
    err = (Xe - X).norm(dim=-1).mean(-1)
    assert steps[0].recovered and fit.off_evidence[1], err
    assert err[1:].max() < 0.02, (
        err
    )  # back within 2 cm from the first frame on (no root: depth free)
    assert not any(s.recovered for s in steps[2:])  # and no longer off


def test_the_recovery_check_leaves_a_fit_on_the_evidence_alone(body):
    """On the evidence the check never fires: the poses equal those without it, bit for bit."""
    cam, theta, X, kp = _synthetic(body)
    a, _, _ = _track(body, cam, theta[:1], kp, X[0], len(theta))
    b, steps, fit = _track(body, cam, theta[:1], kp, X[0], len(theta), recover=0.05)
    assert torch.equal(a, b) and not any(fit.off_evidence)


def test_recovery_needs_confident_keypoints_and_a_placed_pose(body):
    """Too few confident keypoints: no check; no placed 3-D pose: nothing to recover to."""
    T = 4
    cam, theta, X, kp, off = _off_start(body, T)
    kp.confidence[:, 3:] = 0.2  # 3 confident keypoints of 10, fewer than recover_min_joints
    _, steps, fit = _track(body, cam, off, kp, X[0], T, recover=0.1)
    assert not any(fit.off_evidence) and not any(s.recovered for s in steps)
    cam, theta, X, kp, off = _off_start(body, T)
    kp = dataclasses.replace(kp, pelvis=None)
    _, steps, fit = _track(body, cam, off, kp, X[0], T, recover=0.1)
    assert all(fit.off_evidence[1:]) and not any(s.recovered for s in steps)


def test_an_arm_off_its_detections_comes_back_onto_their_rays(body):
    """One arm off (its shoulder flexed by 2 rad more: the elbow 58 px and the wrist 97 px
    from their detections, beyond the default gate of 36 px), the rest on the truth, only 2-D
    evidence (no 3-D directions, no placed pose): the gate hides the arm's detections and it
    stays off. With ``recover_from=("rays",)`` the arm is put on its detections' viewing rays
    at its own depth, and the fit is back on the truth from the first frame on."""
    T = 8
    cam, theta, X, _ = _synthetic(body, T=T)
    kp = KeypointTerm(cam.project(X).numpy(), np.ones((T, 10)), root=X[:, 0].numpy())
    off = theta[:1].clone()
    off[:, body.dof_names.index("r_shoulder_flexion")] += 2.0
    off = body.fit_clamp(off)
    terms = [
        Reprojection(cam, sigma=0.01, robust="huber", gate=0.15),
        TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT)),
        RootPosition(cam, sigma=0.02, sigma_depth=0.02),
    ]
    arm = list(ARMS["r"][1:])

    def track(**cfg):
        fit = FitTracker(body, cam, off, terms, kp, FitConfig(flips=False, mirror=False, **cfg))
        fit.start(np.zeros((240, 320, 3), np.uint8))
        steps = [fit.step(np.zeros((240, 320, 3), np.uint8)) for _ in range(1, T)]
        est = torch.cat([off] + [st.theta for st in steps])
        return body.points(est)[:, body.standard_index], steps

    Xe, steps = track()
    assert (Xe[1:, arm] - X[1:, arm]).norm(dim=-1).min() > 0.2  # the arm stays off
    Xe, steps = track(recover=0.1, recover_from=("rays",))
    assert steps[0].recovered and not any(st.recovered for st in steps[2:])
    err = (Xe[1:] - X[1:]).norm(dim=-1).amax(-1)
    assert err[0] < 0.01 and err.max() < 0.03, err  # 2-D alone: an arm's depth within 3 cm


def _render_limbs(cam, X, bg, thickness: int = 9):
    """The limbs of joints ``X (10, 3)`` drawn ``thickness`` px thick against ``bg``: a
    subject's silhouette."""
    import cv2

    from eetorch.energy.silhouette import SEGMENTS
    from eetorch.joints import STANDARD_JOINTS

    uv = cam.project(X).numpy()
    img = bg.copy()
    for a, e in SEGMENTS:
        pa, pe = uv[STANDARD_JOINTS.index(a)], uv[STANDARD_JOINTS.index(e)]
        cv2.line(img, tuple(int(round(v)) for v in pa), tuple(int(round(v)) for v in pe),
                 (230, 200, 180), thickness)  # fmt: skip
    return img


def test_the_image_as_the_recoverys_witness(body):
    """The recovery cannot tell whose error it is; the silhouette can. A subject standing still,
    the fit on the truth. (a) The detector puts the right arm elsewhere (its shoulder flexed
    2 rad more): the recovery moves the fit's arm onto those detections; with the silhouette
    as the witness (``recover_witness``) it refuses, and the arm stays on the person. (b) The
    fit's arm off and the detections right (the test above): with the witness the recovery
    still brings it back. (In (a) the held arm costs 128 in the detections counted without the
    gate, the detected arm 86 a unit of the witness's weight in the silhouette.)"""
    from eetorch.energy.silhouette import Silhouette

    T = 6
    cam, theta, X, _ = _synthetic(body, T=T)
    theta, X = theta[:1].repeat(T, 1), X[:1].repeat(T, 1, 1)  # standing still
    bg = np.full((240, 320, 3), 90, np.uint8)
    frame = _render_limbs(cam, X[0], bg)
    wrong = theta[:1].clone()
    wrong[:, body.dof_names.index("r_shoulder_flexion")] += 2.0
    Xw = body.points(body.fit_clamp(wrong))[0, body.standard_index]
    arm = list(ARMS["r"][1:])
    uv_wrong = cam.project(X).numpy()
    uv_wrong[:, arm] = cam.project(Xw).numpy()[arm]
    terms = [
        Reprojection(cam, sigma=0.01, robust="huber", gate=0.15),
        TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT)),
        RootPosition(cam, sigma=0.02, sigma_depth=0.02),
    ]

    def track(start, uv, witness):
        kp = KeypointTerm(uv, np.ones((T, 10)), root=X[:, 0].numpy())
        cfg = FitConfig(flips=False, mirror=False, recover=0.1, recover_from=("rays",),
                        recover_witness=3.0 if witness else 0.0)  # fmt: skip
        w = Silhouette(cam, bg, weight=3.0) if witness else None  # the arm's 86 x 3 > 128
        fit = FitTracker(body, cam, start, terms, kp, cfg, witness=w)
        fit.start(frame)
        steps = [fit.step(frame) for _ in range(1, T)]
        est = torch.cat([start] + [st.theta for st in steps])
        return (body.points(est)[:, body.standard_index] - X).norm(dim=-1)[1:, arm].amax(), steps

    err, steps = track(theta[:1], uv_wrong, witness=False)  # (a) the detector believed
    assert steps[0].recovered and err > 0.2, err
    err, steps = track(theta[:1], uv_wrong, witness=True)  # ... the image disagrees
    assert not any(st.recovered for st in steps) and err < 0.03, err
    off = theta[:1].clone()  # (b) the fit's arm off, the detections right
    off[:, body.dof_names.index("r_shoulder_flexion")] += 2.0
    err, steps = track(body.fit_clamp(off)[:, :], cam.project(X).numpy(), witness=True)
    assert steps[0].recovered and err < 0.03, err


def test_a_trunk_off_the_evidence_comes_back_with_its_own_shape(body):
    """``recover_from=("root",)``: the fit a metre off is moved whole onto the detector's placed
    pelvis, its own shape kept: back on the truth from the first frame; an arm alone off (the
    trunk on its detections) gets no such hypothesis."""
    T = 6
    cam, theta, X, kp, off = _off_start(body, T)
    Xe, steps, fit = _track(body, cam, off, kp, X[0], T, recover=0.1, recover_from=("root",))
    err = (Xe - X).norm(dim=-1).mean(-1)
    assert steps[0].recovered and err[1:].max() < 0.02, err
    arm = theta[:1].clone()
    arm[:, body.dof_names.index("r_shoulder_flexion")] += 2.0
    _, steps, fit = _track(body, cam, body.fit_clamp(arm), kp, X[0], T, recover=0.1,
                           recover_from=("root",))  # fmt: skip
    assert not any(s.recovered for s in steps)


def test_both_readings_undo_a_detector_that_took_the_front_for_the_back(body):
    """Frames where the detector read the subject's back (its 2-D with left and right exchanged,
    its 3-D the pose reflected in depth with the sides exchanged) beside frames of a plain label
    swap (2-D and 3-D exchanged, depth right): with both readings of the exchanged 3-D as
    hypotheses (``mirror_depth="both"``) the fit stays on the truth in all of them and says which
    reading it chose; with the labels alone the back-read frames cost it the arms' depth."""
    back_at, swap_at = (4, 5, 6), (9,)
    cam, theta, X, _ = _synthetic(body)
    view = cam.R[2].numpy()
    uv = cam.project(X).numpy()
    world = (X - X[:, :1]).numpy()
    for t in back_at:
        uv[t] = uv[t][list(_LR_SWAP)]
        w = world[t] - 2.0 * (world[t] @ view)[:, None] * view
        world[t] = w[list(_LR_SWAP)]
    for t in swap_at:
        uv[t], world[t] = uv[t][list(_LR_SWAP)], world[t][list(_LR_SWAP)]
    kp = KeypointTerm(uv, np.ones((len(X), 10)), world=world, world_weight=1.0,
                      root=X[:, 0].numpy())  # fmt: skip

    def run(**cfg):
        terms = [
            Reprojection(cam, sigma=0.01, robust="huber", gate=0.3),
            BoneDirections(bone_lengths(X[0]), sigma=0.05, robust="huber", view=cam.R[2]),
            TemporalPrior(torch.full((body.dof,), 0.2, dtype=DT)),
            RootPosition(cam, sigma=0.02, sigma_depth=0.02),
        ]
        fit = FitTracker(body, cam, theta[:1], terms, kp, FitConfig(flips=False, **cfg))
        fit.start(np.zeros((240, 320, 3), np.uint8))
        e = [0.0]
        for t in range(1, len(theta)):
            est = fit.step(np.zeros((240, 320, 3), np.uint8)).theta
            e.append((body.points(est)[0, body.standard_index] - X[t]).norm(dim=-1).mean().item())
        return np.array(e), fit

    both, fit = run(mirror_depth="both")
    labels, fit_labels = run()
    assert both.max() < 0.01, both
    assert [fit.mirrored[t] for t in (*back_at, *swap_at)] == [True] * len(back_at) + [False]
    assert [fit.swapped[t] for t in (*back_at, *swap_at)] == [True] * (len(back_at) + 1)
    assert labels[list(back_at)].max() > 3 * both[list(back_at)].max(), (labels, both)
    # always reflected ("true", the exercise commands'): the fit records each frame's reading as
    # the terms read it, every exchanged frame reflected, so the smoother reads it so too
    always, fit_true = run(mirror_depth="true")
    assert fit_true.mirrored == fit_true.swapped and any(fit_true.mirrored)
    assert always[list(back_at)].max() < 0.01, always
    assert not any(fit_labels.mirrored)  # labels only: no frame reflected
