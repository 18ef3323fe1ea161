"""State spaces: dynamics against their definitions, limits, IK warm starts, estimates."""

import math

import pytest
import torch

from eetorch.body import BodyModel
from eetorch.filter import ParticleFilter
from eetorch.ik import IKConfig
from eetorch.spaces import EndEffectorSpace, FullPoseSpace, ee_state_from_points, reflect
from eetorch.spaces.end_effector import ee_goals_from_state


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=torch.float64)


def standing(body, P=1):
    th = body.zero_pose(P)
    th[:, body.dof_index(["root_tz"])] = 1.0
    th[:, body.dof_index(["l_shoulder_abduction", "r_shoulder_abduction"])] = 0.3
    th[:, body.dof_index(["l_elbow_flexion", "r_elbow_flexion"])] = 0.5
    return body.clamp(th)


def test_reflect_matches_mirror_definition():
    lo, hi = torch.tensor([-1.0, 0.0]), torch.tensor([1.0, 2.0])
    x = torch.tensor([[0.5, 1.0], [1.5, -0.5], [-3.5, 4.5], [1.0, 2.0]])
    y = reflect(x, lo, hi)
    # by hand: 1.5 -> 0.5; -0.5 -> 0.5; -3.5 -> (-1 - (-3.5 + 1) = 1.5 ... mirrored twice) -> 0.5;
    # 4.5 -> 2 - 2.5 = -0.5 -> 0.5
    expected = torch.tensor([[0.5, 1.0], [0.5, 0.5], [0.5, 0.5], [1.0, 2.0]])
    torch.testing.assert_close(y, expected)
    z = reflect(torch.randn(1000, 2) * 10, lo, hi)
    assert torch.all(z >= lo) and torch.all(z <= hi)


def test_full_pose_prediction_mean_and_spread(body):
    space = FullPoseSpace(body, sigma_rot=0.01, sigma_trans=0.002, damping=0.5, limits="clamp")
    th = standing(body)
    prev = th.clone()
    prev[:, body.dof_index(["l_elbow_flexion"])] -= 0.02  # elbow flexing at 0.02 rad / frame
    P = 20000
    state = {"theta": th.expand(P, -1).clone(), "theta_prev": prev.expand(P, -1).clone()}
    new = space.propagate(state, torch.Generator().manual_seed(0))
    e = body.dof_index(["l_elbow_flexion"]).item()
    tz = body.dof_index(["root_tz"]).item()
    mean_e = new["theta"][:, e].mean().item()
    assert mean_e == pytest.approx(th[0, e].item() + 0.5 * 0.02, abs=4 * 0.01 / math.sqrt(P))
    assert new["theta"][:, e].std().item() == pytest.approx(0.01, rel=0.03)
    assert new["theta"][:, tz].std().item() == pytest.approx(0.002, rel=0.03)
    assert torch.all(new["theta"] >= body.lower) and torch.all(new["theta"] <= body.upper)
    torch.testing.assert_close(new["theta_prev"], state["theta"])


def test_full_pose_reflects_at_limits(body):
    space = FullPoseSpace(body, sigma_rot=0.2, limits="reflect")
    th = body.zero_pose(5000)  # elbows at their 0 lower bound
    new = space.propagate({"theta": th, "theta_prev": th.clone()}, torch.Generator().manual_seed(1))
    e = body.dof_index(["l_elbow_flexion"]).item()
    assert torch.all(new["theta"][:, e] >= 0)
    # reflection, not clamping: no mass piles up on the bound
    assert (new["theta"][:, e] == 0).float().mean() < 0.01


def test_ee_state_round_trip():
    ee = torch.randn(7, 3, 3, dtype=torch.float64)
    s = ee_state_from_points(ee)
    torch.testing.assert_close(s[:, 3:6], ee[:, 1] - ee[:, 0])
    torch.testing.assert_close(ee_goals_from_state(s), ee)


def test_ee_initial_state_and_propagation(body):
    space = EndEffectorSpace(body, ik=IKConfig(max_iter=10, tol=1e-4), sigma=(0.005, 0.02))
    th0 = standing(body)
    state = space.initial_state(th0, 64)
    idx = body.end_effector_index
    torch.testing.assert_close(
        state["s"], ee_state_from_points(body.points(state["theta"])[:, idx])
    )
    new = space.propagate(state, torch.Generator().manual_seed(2))
    assert torch.all(new["theta"] >= body.lower) and torch.all(new["theta"] <= body.upper)
    # project_state: the state is what the pose reaches
    torch.testing.assert_close(new["s"], ee_state_from_points(body.points(new["theta"])[:, idx]))
    # the prediction moved the hands by about sigma and IK followed from each particle's pose
    moved = (new["s"] - state["s"])[:, 3:].norm(dim=-1).mean()
    assert 0.01 < moved < 0.08
    assert space.last_ik.converged.float().mean() > 0.9


def test_ee_without_projection_keeps_predicted_state(body):
    space = EndEffectorSpace(body, project_state=False)
    th0 = standing(body)
    state = space.initial_state(th0, 8)
    state["s"] = state["s"].clone()
    state["s"][:, 3] += 5.0  # an unreachable hand
    new = space.propagate(state, torch.Generator().manual_seed(3))
    assert torch.all(new["s"][:, 3] > 4.0)
    assert torch.isfinite(new["theta"]).all()


def test_ee_estimates(body):
    space = EndEffectorSpace(body, ik=IKConfig(max_iter=20, tol=1e-5))
    th0 = standing(body)
    state = space.propagate(space.initial_state(th0, 32), torch.Generator().manual_seed(4))
    w = torch.rand(32, dtype=torch.float64)
    w = w / w.sum()
    space.estimate_mode = "pose"
    torch.testing.assert_close(space.estimate(state, w), (w[:, None] * state["theta"]).sum(0)[None])
    space.estimate_mode = "state"
    est = space.estimate(state, w)
    mean_s = (w[:, None] * state["s"]).sum(0, keepdim=True)
    reached = ee_state_from_points(body.points(est)[:, body.end_effector_index])
    assert (reached - mean_s).abs().max() < 2e-3


def test_resampling_carries_each_particles_pose(body):
    """Through the filter, a particle's IK warm start (theta) follows its state."""

    class Model:
        def __init__(self):
            self.space = EndEffectorSpace(body)

        def initial_state(self, n, g):
            return self.space.initial_state(standing(body), n)

        def propagate(self, state, t, g):
            return self.space.propagate(state, g)

        def log_likelihood(self, state, obs, t):
            return -100.0 * (state["s"][:, 3] - obs) ** 2

        def estimate(self, state, w):
            return (w[:, None] * state["s"]).sum(0)

    pf = ParticleFilter(Model(), 16, generator=torch.Generator().manual_seed(5))
    x0 = pf.state["s"][0, 3].item()
    for t in range(3):
        pf.step(torch.tensor(x0 + 0.01 * (t + 1), dtype=torch.float64))
        st = pf.state
        reached = ee_state_from_points(body.points(st["theta"])[:, body.end_effector_index])
        torch.testing.assert_close(reached, st["s"])


def test_bad_space_settings(body):
    with pytest.raises(ValueError, match="limits"):
        FullPoseSpace(body, limits="wrap")
    with pytest.raises(ValueError, match="estimate_mode"):
        EndEffectorSpace(body, estimate_mode="median")
    with pytest.raises(ValueError, match="matches no DOF"):
        EndEffectorSpace(body, stiffness={"tail": 2.0})


def test_ee_root_state_carries_the_body(body):
    """root="state": the filtered root DOFs follow their own dynamics, the IK keeps them, and
    the head is measured from the pelvis (a pelvis step carries head and hands)."""
    space = EndEffectorSpace(
        body,
        ik=IKConfig(max_iter=10, tol=1e-4),
        sigma=(0.0, 0.0),
        root="state",
        root_sigma=(0.05, 0.0),
        root_damping=0.0,
    )
    th0 = standing(body)
    P = 4000
    state = space.initial_state(th0, P)
    r = body.dof_index(list(space.root_dofs))
    new = space.propagate(state, torch.Generator().manual_seed(7))
    d = new["theta"][:, r] - th0[:, r]
    # translations spread by root_sigma, yaw by 0; IK did not move them
    assert d[:, :3].std(0).sub(0.05).abs().max() < 0.003
    assert d[:, 3].abs().max() < 1e-12
    torch.testing.assert_close(new["root_prev"], state["theta"][:, r])
    # zero EE noise: the head and hands keep their place relative to the moved pelvis
    torch.testing.assert_close(new["s"], state["s"], atol=2e-4, rtol=0)
    pts = body.points(new["theta"])
    moved = pts[:, body.end_effector_index] - body.points(th0)[:, body.end_effector_index]
    torch.testing.assert_close(moved, d[:, None, :3].expand_as(moved), atol=2e-4, rtol=0)
    # the state is the end-effectors relative to the pelvis
    torch.testing.assert_close(new["s"][:, :3], (pts[:, 3] - pts[:, 0]), atol=1e-9, rtol=0)


def test_ee_partitions_move_only_their_coordinates(body):
    space = EndEffectorSpace(body, ik=IKConfig(max_iter=10, tol=1e-4), sigma=0.02)
    state = space.initial_state(standing(body), 64)
    g = torch.Generator().manual_seed(8)
    for k, name in enumerate(space.partitions):
        new = space.propagate(state, g, part=k)
        # median over particles: a head goal straight up is out of reach of a pinned pelvis
        moved = (new["s"] - state["s"]).reshape(64, 3, 3).norm(dim=-1).median(0).values
        own = ["torso", "l_arm", "r_arm"].index(name)
        assert moved[own] > 1e-2
        assert all(moved[j] < 1e-3 for j in range(3) if j != own), (name, moved)
        c = slice(3 * own, 3 * own + 3)
        torch.testing.assert_close(new["s_prev"][:, c], state["s"][:, c])


def test_full_pose_partitions(body):
    space = FullPoseSpace(body, sigma_rot=0.05)
    th = standing(body, 8)
    g = torch.Generator().manual_seed(9)
    names = body.dof_names
    new = space.propagate({"theta": th, "theta_prev": th.clone()}, g, part=1)  # l_arm
    changed = (new["theta"] != th).any(0)
    assert all(changed[i] == n.startswith("l_") for i, n in enumerate(names))


def test_ee_thorax_end_effector(body):
    """thorax=True: a 12-D state whose fourth point is the thorax relative to the head; moving
    only the thorax goal leans the trunk while head and hands stay."""
    space = EndEffectorSpace(
        body, ik=IKConfig(max_iter=20, tol=1e-4), sigma=(0.0, 0.0, 0.01), thorax=True
    )
    assert space.end_effectors == ("head", "l_wrist", "r_wrist", "thorax") and space.dim == 12
    th0 = standing(body)
    state = space.initial_state(th0, 200)
    pts = body.points(th0)
    names = body.point_names
    torch.testing.assert_close(
        state["s"][0, 9:], pts[0, names.index("thorax")] - pts[0, names.index("head")]
    )
    new = space.propagate(state, torch.Generator().manual_seed(10))
    d = (new["s"] - state["s"]).reshape(200, 4, 3).norm(dim=-1).median(0).values
    assert d[3] > 5e-3 and d[:3].max() < 0.3 * d[3], d
    ee = ee_state_from_points(torch.randn(5, 4, 3, dtype=torch.float64))
    torch.testing.assert_close(ee_state_from_points(ee_goals_from_state(ee)), ee)


def test_ee_diffuse_moves_the_state_and_keeps_the_previous_one(body):
    """diffuse: the state spreads by scale x sigma, s_prev stays (the next velocity includes the
    correction), and the pose reaches the diffused state."""
    space = EndEffectorSpace(body, ik=IKConfig(max_iter=20, tol=1e-5), sigma=(0.0, 0.02))
    state = space.initial_state(standing(body), 3000)
    new = space.diffuse(state, torch.Generator().manual_seed(12), 0.5)
    d = new["s"] - state["s"]
    assert d[:, :3].abs().max() < 1e-3  # head noise 0
    assert d[:, 3:].std(0).sub(0.01).abs().max() < 0.002  # 0.5 x 0.02
    torch.testing.assert_close(new["s_prev"], state["s_prev"])
    torch.testing.assert_close(new["s"], space.state_of(new["theta"]))
    part = space.diffuse(state, torch.Generator().manual_seed(13), 1.0, part=1)  # l_arm only
    moved = (part["s"] - state["s"]).reshape(3000, 3, 3).norm(dim=-1).median(0).values
    assert moved[1] > 0.01 and moved[0] < 1e-3 and moved[2] < 1e-3


def test_full_pose_diffuse_stays_in_the_limits_and_in_its_partition(body):
    space = FullPoseSpace(body, sigma_rot=0.2)
    th = standing(body, 500)
    new = space.diffuse({"theta": th, "theta_prev": th.clone()}, torch.Generator(), 0.5, part=2)
    assert torch.all(new["theta"] >= body.lower) and torch.all(new["theta"] <= body.upper)
    changed = (new["theta"] != th).any(0)
    assert all(changed[i] == n.startswith("r_") for i, n in enumerate(body.dof_names))
    torch.testing.assert_close(new["theta_prev"], th)
