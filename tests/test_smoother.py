"""The session smoother: the exact Rauch-Tung-Striebel smoother on a linear-Gaussian problem, and
a lower error than a noisy online result on a rendered sequence."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from eetorch.body import BodyModel
from eetorch.energy.base import Frame, LeastSquares, LeastSquaresTerm
from eetorch.inference.smoother import SmootherConfig, _prior_bands, acceleration_energy, smooth

DT = torch.float64


class _Observed(LeastSquaresTerm):
    """Every DOF observed directly: ``r_t = (theta_t - y_t) / s`` (linear, Gaussian)."""

    name = "observed"

    def __init__(self, s):
        self.s = s

    def residuals(self, kin, frame, jacobian):
        y = frame.extra["y"]
        r = ((kin.theta - y) / self.s)[..., None]
        P, D = kin.theta.shape
        J = None
        if jacobian:
            J = (torch.eye(D, dtype=DT) / self.s)[None, :, None, :].expand(P, D, 1, D)
        return LeastSquares(r, J, torch.ones(D, dtype=DT), "l2", 1.0)


def _rts(y: np.ndarray, x0: float, s_obs: float, s_acc: float) -> np.ndarray:
    """Kalman filter + Rauch-Tung-Striebel smoother of theta_1..T (one DOF) under
    theta_{t+1} = 2 theta_t - theta_{t-1} + w, w ~ N(0, s_acc^2), y_t = theta_t + v,
    v ~ N(0, s_obs^2), theta_0 = x0 known, theta_1 diffuse. State (theta_t, theta_{t-1})."""
    F = np.array([[2.0, -1.0], [1.0, 0.0]])
    Q = np.diag([s_acc**2, 0.0])
    Hm = np.array([[1.0, 0.0]])
    m, P = np.array([x0, x0]), np.diag([1e4, 1e-14])  # state at t = 1 before its observation
    ms, Ps, mp, Pp = [], [], [], []
    for t, yt in enumerate(y):
        if t > 0:
            m, P = F @ m, F @ P @ F.T + Q
        mp.append(m), Pp.append(P)
        S = Hm @ P @ Hm.T + s_obs**2
        K = P @ Hm.T / S
        m = m + (K * (yt - Hm @ m)).ravel()
        P = P - K @ Hm @ P
        ms.append(m), Ps.append(P)
    out = [ms[-1]]
    for t in range(len(y) - 2, -1, -1):
        G = Ps[t] @ F.T @ np.linalg.inv(Pp[t + 1])
        out.append(ms[t] + G @ (out[-1] - mp[t + 1]))
    return np.array(out[::-1])[:, 0]


def _mid_range(body: BodyModel) -> np.ndarray:
    """The middle of every DOF's range ``(D,)``, the root translations at 0."""
    mid = 0.5 * (body.lower + body.upper).numpy()
    mid[:3] = 0.0
    return mid


def test_one_step_is_the_rts_smoother_on_a_linear_gaussian_problem():
    body = BodyModel(dtype=DT)
    T, D = 40, body.dof
    rng = np.random.default_rng(0)
    mid = _mid_range(body)
    truth = mid + 0.05 * np.sin(np.linspace(0, 3, T))[:, None] * rng.uniform(0.5, 1, D)
    y = truth + 0.02 * rng.standard_normal((T, D))
    s_obs, s_acc = 0.02, 0.01
    Y = torch.as_tensor(y, dtype=DT)
    init = torch.as_tensor(y, dtype=DT).clone()
    init[0] = torch.as_tensor(truth[0])
    frames = lambda a, b: Frame(a, extra={"y": Y[a:b]})  # noqa: E731
    sig = torch.full((D,), s_acc, dtype=DT)
    out = smooth(
        [_Observed(s_obs)], body, init, frames, sig, SmootherConfig(iterations=1, damping=0.0)
    )
    for d in (0, 7, 33):
        ref = _rts(y[1:, d], truth[0, d], s_obs, s_acc)
        np.testing.assert_allclose(out[1:, d].numpy(), ref, atol=1e-6)
    torch.testing.assert_close(out[0], init[0])  # frame 0 held


def test_windows_give_nearly_the_same_trajectory():
    body = BodyModel(dtype=DT)
    T, D = 90, body.dof
    rng = np.random.default_rng(1)
    mid = _mid_range(body)
    y = mid + 0.02 * rng.standard_normal((T, D))
    Y = torch.as_tensor(y, dtype=DT)
    frames = lambda a, b: Frame(a, extra={"y": Y[a:b]})  # noqa: E731
    sig = torch.full((D,), 0.01, dtype=DT)
    whole = smooth([_Observed(0.02)], body, Y.clone(), frames, sig, SmootherConfig(iterations=2))
    parts = smooth([_Observed(0.02)], body, Y.clone(), frames, sig,
                   SmootherConfig(iterations=2, window=40, overlap=15))  # fmt: skip
    assert (whole - parts).abs().max().item() < 2e-3
    assert acceleration_energy(whole, sig) < acceleration_energy(Y, sig)


def test_the_roots_yaw_is_smoothed_past_its_range():
    """A heading observed from 150 to 250 deg: the root's yaw is periodic, so the smoothed
    trajectory follows it past 180 deg (a clamped yaw would stop there, 70 deg short)."""
    body = BodyModel(dtype=DT)
    T, D = 40, body.dof
    yaw = body.dof_names.index("root_yaw")
    Y = body.zero_pose(T).clone()
    Y[:, yaw] = torch.deg2rad(torch.linspace(150.0, 250.0, T, dtype=DT))
    frames = lambda a, b: Frame(a, extra={"y": Y[a:b]})  # noqa: E731
    sig = torch.full((D,), 0.01, dtype=DT)
    out = smooth([_Observed(0.02)], body, Y.clone(), frames, sig, SmootherConfig(iterations=2))
    np.testing.assert_allclose(torch.rad2deg(out[:, yaw]).numpy(),
                               torch.rad2deg(Y[:, yaw]).numpy(), atol=0.5)  # fmt: skip


@pytest.mark.parametrize("T", [3, 5])
def test_prior_bands_are_the_normal_matrix_of_second_differences(T):
    sigma = np.array([0.5, 2.0])
    D = 2
    A = np.zeros(((T - 2) * D, T * D))
    for t in range(1, T - 1):
        for d in range(D):
            for i, c in ((t - 1, 1.0), (t, -2.0), (t + 1, 1.0)):
                A[(t - 1) * D + d, i * D + d] = c / sigma[d]
    M = A.T @ A
    bands = _prior_bands(T, sigma)
    for k in range(2 * D + 1):
        np.testing.assert_allclose(bands[k, : T * D - k], np.diagonal(M, -k), atol=1e-12)


FIT_CFG = {
    "body": {"spine_segments": 5, "hand_ratio": 0.7, "head_top_ratio": 1.2},
    "dtype": "float64",
    "inference": {"name": "fit", "mirror": False, "solver": {"iterations": 4}},
    "energy": {
        "reprojection": {"weight": 1.0, "sigma": 0.02, "gate": 0.0},
        "bones": {"weight": 1.0, "sigma": 0.08},
        "prior": {"weight": 1.0, "default": 0.15},
        "root": {"weight": 1.0, "sigma": 0.05, "sigma_depth": 0.05},
    },
    "smoother": {"name": "sequence", "iterations": 6, "default": 0.03, "velocity_weight": 1.0},
}
"""The online fit and the session smoother of the rendered-sequence tests below."""


def test_smoother_lowers_the_error_of_a_noisy_online_fit_on_a_rendered_sequence(short_sequence):
    """Noisy detections of a rendered exercise (3 px, 3 cm of 3-D noise): the session smoother
    (through the pipeline's run_smoother) is nearer the truth than the online fit it starts from."""
    from eetorch.data import load_sequence
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.inference.online import run_online
    from eetorch.metrics import mpjpe_per_frame, project_points
    from eetorch.session.build import build_fit, build_subject, run_smoother

    seq = load_sequence(short_sequence)
    T = seq.num_frames
    gt = seq.gt_joints
    rng = np.random.default_rng(0)
    uv = project_points(seq.camera, gt) + rng.normal(0, 3.0, (T, 10, 2))
    world = gt - gt[:, :1] + rng.normal(0, 0.03, (T, 10, 3))
    kp = KeypointTerm(uv, np.ones((T, 10)), world=world, world_weight=1.0, root=gt[:, 0].copy())
    cfg = FIT_CFG
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    cam = seq.camera.to(dtype=body.dtype)
    engine = build_fit(cfg, body, cam, theta0, None, kp, seq.initial_joints)
    online = run_online(engine, iter(seq.frames), T, body)
    smoothed, secs = run_smoother(cfg, body, cam, online, kp, engine)
    with torch.no_grad():
        js = body.points(torch.as_tensor(smoothed))[:, body.standard_index].numpy()
    e_on = mpjpe_per_frame(online.joints, gt)[1:].mean()
    e_sm = mpjpe_per_frame(js, gt)[1:].mean()
    assert e_sm < 0.85 * e_on, (e_on, e_sm)
    np.testing.assert_allclose(smoothed[0], online.theta[0])  # frame 0 held


def test_a_found_start_is_smoothed_a_known_one_held(short_sequence):
    """The online fit started from a wrong first pose (every arm DOF 0.3 rad off, as a start
    found by the detector may be): with ``known_start=False`` the smoother moves frame 0 towards
    the truth the later frames' evidence tells; with the default it keeps it exactly."""
    from eetorch.data import load_sequence
    from eetorch.energy.keypoints import KeypointTerm
    from eetorch.inference.online import run_online
    from eetorch.metrics import mpjpe_per_frame, project_points
    from eetorch.session.build import build_fit, build_subject, run_smoother

    seq = load_sequence(short_sequence)
    T, gt = seq.num_frames, seq.gt_joints
    uv = project_points(seq.camera, gt)
    kp = KeypointTerm(uv, np.ones((T, 10)), world=gt - gt[:, :1], world_weight=1.0,
                      root=gt[:, 0].copy())  # fmt: skip
    cfg = FIT_CFG
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    arms = [i for i, n in enumerate(body.dof_names) if n[2:].startswith(("shoulder", "elbow"))]
    wrong = theta0.clone()
    wrong[0, arms] += 0.3
    wrong = body.fit_clamp(wrong)
    cam = seq.camera.to(dtype=body.dtype)
    engine = build_fit(cfg, body, cam, wrong, None, kp, seq.initial_joints, known_start=False)
    online = run_online(engine, iter(seq.frames), T, body)
    held, _ = run_smoother(cfg, body, cam, online, kp, engine)
    free, _ = run_smoother(cfg, body, cam, online, kp, engine, known_start=False)
    np.testing.assert_allclose(held[0], online.theta[0])
    with torch.no_grad():
        j_free = body.points(torch.as_tensor(free))[:, body.standard_index].numpy()
    e_start = mpjpe_per_frame(online.joints[:1], gt[:1])[0]
    e_free = mpjpe_per_frame(j_free[:1], gt[:1])[0]
    assert e_free < 0.7 * e_start, (e_start, e_free)
