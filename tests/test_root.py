"""The latched root (eetorch.energy.root) and a given root position in both state spaces."""

import numpy as np
import pytest
import torch

from eetorch.body import BodyModel
from eetorch.energy.root import RootFollowConfig, RootFollower, follow_root, session_root
from eetorch.ik import IKConfig
from eetorch.joints import STANDARD_JOINTS
from eetorch.spaces import EndEffectorSpace, FullPoseSpace

X0 = np.array([0.1, 0.2, 0.95])


def test_stays_at_the_initial_pelvis_while_detections_stay_within_the_threshold():
    rng = np.random.default_rng(0)
    obs = X0 + rng.normal(0.0, 0.05, size=(80, 3)).clip(-0.12, 0.12)  # |noise| < 0.21 m
    root, latched = follow_root(obs, X0, RootFollowConfig(threshold=0.3))
    assert latched is None
    np.testing.assert_array_equal(root, np.broadcast_to(X0, root.shape))


def test_follows_a_walk_with_the_line_through_the_recent_detections():
    T, w = 60, 5
    t = np.arange(T, dtype=np.float64)
    walk = X0 + np.outer(t, [0.0, 0.03, 0.0])  # 3 cm per frame away from the start
    rng = np.random.default_rng(1)
    obs = walk + rng.normal(0.0, 0.01, size=walk.shape)
    obs[0] = X0  # frame 0's detection agrees with the known pose
    cfg = RootFollowConfig(threshold=0.3, window=w, ramp=1)
    root, latched = follow_root(obs, X0, cfg)
    assert latched is not None and 10 <= latched <= 16  # the median of 5 passes 0.3 m at ~12
    for f in range(latched, T):  # plain reference: numpy's degree-1 fit at frame f
        ts = np.arange(max(1, f - w + 1), f + 1)
        ref = np.array([np.polyval(np.polyfit(ts, obs[ts, k], 1), f) for k in range(3)])
        np.testing.assert_allclose(root[f], ref, atol=1e-9)
    assert np.abs(root[latched + 5 :] - walk[latched + 5 :]).max() < 0.05


def test_session_root_is_the_centred_median_after_the_latch_and_less_noisy_than_the_causal():
    T, h = 90, 6
    t = np.arange(T, dtype=np.float64)
    walk = X0 + np.outer(t, [0.0, 0.03, 0.0])
    rng = np.random.default_rng(2)
    obs = walk + rng.standard_t(3, size=walk.shape) * 0.04  # heavy-tailed placement noise
    obs[0] = X0
    obs[50] = np.nan  # a frame without a detection
    cfg = RootFollowConfig(threshold=0.3, window=5, ramp=3)
    root, latched = follow_root(obs, X0, cfg)
    late = session_root(obs, root, latched, half_window=h, ramp=cfg.ramp)
    start = latched - h  # the look-ahead median departs half a window earlier
    np.testing.assert_array_equal(late[:start], root[:start])  # before: the initial pelvis
    for f in range(start + cfg.ramp, T):  # plain reference: the median of the finite rows
        w = obs[max(start, f - h) : f + h + 1]
        ref = np.median(w[~np.isnan(w).any(axis=1)], axis=0)
        np.testing.assert_allclose(late[f], ref, atol=1e-12)
    after = slice(start + cfg.ramp, T - h)
    err_late = np.linalg.norm(late[after] - walk[after], axis=1).mean()
    err_causal = np.linalg.norm(root[after] - walk[after], axis=1).mean()
    assert err_late < 0.7 * err_causal
    still, never = follow_root(X0 + 0.01 * rng.normal(size=(40, 3)), X0, cfg)
    assert never is None
    np.testing.assert_array_equal(session_root(obs[:40], still, never), still)


def test_another_person_in_frame_zero_is_never_followed():
    obs = np.repeat((X0 + [1.0, 0.0, 0.0])[None], 30, axis=0)  # 1 m away throughout
    root, latched = follow_root(obs, X0, RootFollowConfig(identity=0.3))
    assert latched is None
    np.testing.assert_array_equal(root, np.broadcast_to(X0, root.shape))


def test_frames_without_a_detection_hold_the_last_root():
    f = RootFollower(X0, RootFollowConfig(threshold=0.1, window=1, ramp=1), first=X0)
    f.update(None)  # frame 0
    a = f.update(X0 + [0.0, 0.5, 0.0])
    assert np.allclose(a, X0 + [0.0, 0.5, 0.0])
    b = f.update(np.full(3, np.nan))
    np.testing.assert_array_equal(a, b)


def test_config_rejects_bad_settings():
    with pytest.raises(ValueError, match="threshold"):
        RootFollowConfig(threshold=0.0)
    with pytest.raises(ValueError, match="window"):
        RootFollowConfig(window=0)


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=torch.float64)


def standing(body, P):
    th = body.zero_pose(P)
    th[:, body.dof_index(["root_tz"])] = 1.0
    th[:, body.dof_index(["l_elbow_flexion", "r_elbow_flexion"])] = 0.5
    return body.clamp(th)


@pytest.mark.parametrize("root", ["ik", "state"])
def test_end_effector_space_places_a_given_root_and_carries_the_body(body, root):
    space = EndEffectorSpace(body, ik=IKConfig(max_iter=30), sigma=(0.002, 0.002), root=root)
    P = 8
    state = space.initial_state(standing(body, 1), P)
    trans = body.dof_index(["root_tx", "root_ty", "root_tz"])
    given = state["theta"][0, trans] + torch.tensor([0.3, -0.2, 0.05], dtype=torch.float64)
    out = space.propagate(state, torch.Generator().manual_seed(0), root_position=given)
    torch.testing.assert_close(out["theta"][:, trans], given.expand(P, -1))
    # the head follows the pelvis (small noise only), instead of the spine bending to stay
    head = body.points(out["theta"])[:, body.standard_index][:, STANDARD_JOINTS.index("head")]
    head0 = body.points(state["theta"])[:, body.standard_index][:, STANDARD_JOINTS.index("head")]
    moved = (head - head0 - (given - state["theta"][0, trans])).norm(dim=-1)
    assert moved.max().item() < 0.03
    d = space.diffuse(out, torch.Generator().manual_seed(1), 1.0, root_position=given)
    torch.testing.assert_close(d["theta"][:, trans], given.expand(P, -1))


def test_full_pose_space_places_a_given_root(body):
    space = FullPoseSpace(body, sigma_rot=0.01, sigma_trans=0.05)
    P = 16
    th = standing(body, P)
    state = {"theta": th, "theta_prev": th.clone()}
    trans = body.dof_index(["root_tx", "root_ty", "root_tz"])
    given = torch.tensor([0.5, 0.5, 1.0], dtype=torch.float64)
    out = space.propagate(state, torch.Generator().manual_seed(0), root_position=given)
    torch.testing.assert_close(out["theta"][:, trans], given.expand(P, -1))
    other = [i for i in range(body.dof) if i not in trans.tolist()]
    assert out["theta"][:, other].std(0).max().item() > 1e-3  # the rest keeps its dynamics
    d = space.diffuse(out, torch.Generator().manual_seed(1), 1.0, root_position=given)
    torch.testing.assert_close(d["theta"][:, trans], given.expand(P, -1))


def test_depth_noise_does_not_latch_but_a_walk_towards_the_camera_does():
    """With the camera's rotation the latch tells depth (noisy) from across the view: 0.45 m
    of detector depth wander stays, a 1 m walk along the optical axis latches once it passes
    depth_threshold, and the same 0.45 m across the view latches."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # world y = optical axis
    cfg = RootFollowConfig(threshold=0.3, depth_threshold=0.6, window=1, ramp=1)
    T = 40
    along = X0 + np.outer(np.r_[0.0, np.full(T - 1, 0.45)], [0.0, 1.0, 0.0])
    assert follow_root(along, X0, cfg, camera_R=R)[1] is None
    assert follow_root(along, X0, cfg)[1] == 1  # isotropic: 0.45 > 0.3
    across = X0 + np.outer(np.r_[0.0, np.full(T - 1, 0.45)], [1.0, 0.0, 0.0])
    assert follow_root(across, X0, cfg, camera_R=R)[1] == 1
    walk = X0 + np.outer(np.linspace(0.0, 1.0, T), [0.0, 1.0, 0.0])
    latched = follow_root(walk, X0, cfg, camera_R=R)[1]
    assert latched == int(np.argmax(np.linspace(0.0, 1.0, T) > 0.6))


def test_hold_depth_follows_a_squat_across_the_view_and_holds_its_runaway_depth():
    """``hold_depth``: a subject who squats (0.5 m down, across the view) while the
    detector's depth of the pelvis runs 0.4 m away: the root follows the drop and keeps the
    initial depth; one latch (the default) follows the depth too; a walk of 1 m along the axis
    still latches the depth once it passes depth_threshold, the across part staying put."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # world y = optical axis
    T = 40
    s = np.r_[0.0, np.linspace(0.0, 1.0, T - 1)]
    squat = X0 + np.outer(s, [0.0, 0.4, -0.5])  # down 0.5 m, 0.4 m away in the detector's depth
    held = RootFollowConfig(threshold=0.3, depth_threshold=0.6, window=1, ramp=1, hold_depth=True)
    f = RootFollower(X0, held, first=X0, camera_R=R)
    root = f.run(squat)
    assert f.across_at is not None and f.depth_at is None and f.latched_at == f.across_at
    np.testing.assert_allclose(root[:, 1], X0[1])  # the depth (world y) held
    np.testing.assert_allclose(root[f.across_at :, 2], squat[f.across_at :, 2])  # the drop followed
    one, latched = follow_root(squat, X0, RootFollowConfig(threshold=0.3, window=1, ramp=1), R)
    assert latched == f.across_at
    np.testing.assert_allclose(one[latched:, 1], squat[latched:, 1])  # one latch: depth runs away
    walk = X0 + np.outer(np.r_[0.0, np.linspace(0.0, 1.0, T - 1)], [0.0, 1.0, 0.0])
    g = RootFollower(X0, held, first=X0, camera_R=R)
    groot = g.run(walk)
    assert g.across_at is None and g.depth_at == int(np.argmax(walk[:, 1] - X0[1] > 0.6))
    np.testing.assert_allclose(groot[g.depth_at :, 1], walk[g.depth_at :, 1])
    np.testing.assert_allclose(groot[:, [0, 2]], np.broadcast_to(X0[[0, 2]], (T, 2)))
    # without the camera one latch holds, as without hold_depth
    np.testing.assert_array_equal(
        RootFollower(X0, held, first=X0).run(squat),
        follow_root(
            squat, X0, RootFollowConfig(threshold=0.3, depth_threshold=0.6, window=1, ramp=1)
        )[0],
    )


def test_hold_depth_session_root_takes_each_part_from_its_own_latch():
    """The session smoother's root under ``hold_depth``: across the view the centred median
    from before the across latch, in depth the causal root's held depth (no depth latch)."""
    R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    rng = np.random.default_rng(3)
    T, h = 60, 4
    s = np.r_[0.0, np.linspace(0.0, 1.0, T - 1)]
    obs = X0 + np.outer(s, [0.0, 0.4, -0.5]) + rng.normal(0.0, 0.01, size=(T, 3))
    cfg = RootFollowConfig(threshold=0.3, depth_threshold=0.6, window=3, ramp=2, hold_depth=True)
    f = RootFollower(X0, cfg, first=obs[0], camera_R=R)
    root = f.run(obs)
    late = f.session(obs, root, h)
    np.testing.assert_allclose(late[:, 1], X0[1])
    ref = session_root(obs, root, f.across_at, half_window=h, ramp=cfg.ramp)
    np.testing.assert_allclose(late[:, [0, 2]], ref[:, [0, 2]])
    assert np.abs(late[f.across_at :, 2] - obs[f.across_at :, 2]).max() < 0.05
