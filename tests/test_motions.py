"""Exercise motions (eetorch.synth.motions): limits, smoothness, rest pose, what each one moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from eetorch.body import BodyModel
from eetorch.synth.motions import (
    EXERCISES,
    PRIMARY_DOFS,
    bump,
    make_motion,
    plateau,
    repetitions_profile,
    rest_pose,
    smoothstep,
)

NAMES = (
    "shoulder_abduction",
    "shoulder_flexion",
    "elbow_flexion",
    "arm_circles",
    "reach_across",
    "trunk_rotation",
    "head_turn",
    "alternating_arm_raises",
    "waving",
)


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=torch.float64)


@pytest.fixture(scope="module")
def motions(body):
    """Every exercise with defaults, facing world +x at the origin (body frame = world)."""
    return {n: make_motion(n, body, yaw=0.0) for n in NAMES}


def pts(body, theta):
    """Standard joints and extras as a name -> (T, 3) numpy dict."""
    p = body.points(theta).numpy()
    return {n: p[:, k] for k, n in enumerate(body.point_names)}


def test_registry():
    assert set(EXERCISES) == set(NAMES)
    assert set(PRIMARY_DOFS) == set(NAMES)
    with pytest.raises(KeyError, match="unknown exercise"):
        make_motion("jumping_jacks", BodyModel())


def test_profiles_against_finite_differences():
    u = np.linspace(-0.5, 1.5, 4001)
    h = u[1] - u[0]
    for f in (smoothstep, bump):
        y = f(u)
        dy = np.gradient(y, h)
        assert abs(dy[np.argmin(abs(u))]) < 1e-2 and abs(dy[np.argmin(abs(u - 1))]) < 1e-2
        assert np.all(np.abs(np.diff(dy)) < 0.05)  # continuous slope
    assert smoothstep(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 0.5, 1.0])
    assert bump(np.array([0.0, 0.5, 1.0])) == pytest.approx([0.0, 1.0, 0.0])
    t = np.linspace(0, 10, 1001)
    p = plateau(t, 2.0, 8.0, 1.0)
    assert p[t < 2].max() == 0 and p[(t >= 3) & (t <= 7)].min() == pytest.approx(1.0)
    k, prof = repetitions_profile(t, 1.0, 9.0, 4)
    peaks = np.flatnonzero((prof[1:-1] > prof[:-2]) & (prof[1:-1] >= prof[2:])) + 1
    assert len(peaks) == 4 and np.allclose(t[peaks], [2.0, 4.0, 6.0, 8.0], atol=0.01)
    assert list(np.unique(k)) == [0, 1, 2, 3]


@pytest.mark.parametrize("name", NAMES)
def test_limits_rest_and_smoothness(body, motions, name):
    th = motions[name]
    assert th.shape == (200, body.dof) and th.dtype == body.dtype
    assert torch.all(th >= body.lower) and torch.all(th <= body.upper)
    # frame 0 is the rest pose, reached with zero velocity
    torch.testing.assert_close(th[0], rest_pose(body, yaw=0.0)[0])
    assert (th[1] - th[0]).abs().max() < 1e-3
    # no jumps: per-frame joint steps and accelerations of the body points stay human
    d = th.numpy()
    assert np.abs(np.diff(d, axis=0)).max() < math.radians(15)
    p = body.points(th).numpy()
    acc = np.linalg.norm(np.diff(p, 2, axis=0), axis=-1) * 25.0**2  # m/s^2
    assert acc.max() < 20.0
    # without secondary motion it returns to the rest pose at the end
    th0 = make_motion(name, body, yaw=0.0, secondary=0.0)
    torch.testing.assert_close(th0[-1], rest_pose(body, yaw=0.0)[0], atol=1e-9, rtol=0)


@pytest.mark.parametrize("name", NAMES)
def test_primary_dofs_move(body, motions, name):
    th = motions[name]
    idx = body.dof_index(PRIMARY_DOFS[name])
    ranges = np.degrees((th[:, idx].max(0).values - th[:, idx].min(0).values).numpy())
    assert np.all(ranges > 10.0), dict(zip(PRIMARY_DOFS[name], ranges))


def test_shoulder_abduction_raises_wrists_sideways(body, motions):
    th = motions["shoulder_abduction"]
    p = pts(body, th)
    k = int(th[:, body.dof_names.index("l_shoulder_abduction")].argmax())
    for s, sign in (("l", 1.0), ("r", -1.0)):
        assert p[f"{s}_wrist"][k, 2] > p[f"{s}_shoulder"][k, 2] + 0.3
        # on the way up, at 90 degrees, the arm points sideways (body y)
        a = th[:, body.dof_names.index(f"{s}_shoulder_abduction")].numpy()
        m = int(np.argmin(np.abs(a[:k] - math.pi / 2)))
        arm = p[f"{s}_wrist"][m] - p[f"{s}_shoulder"][m]
        assert sign * arm[1] / np.linalg.norm(arm) > 0.9


def test_shoulder_flexion_raises_wrists_forward(body, motions):
    th = motions["shoulder_flexion"]
    p = pts(body, th)
    f = th[:, body.dof_names.index("l_shoulder_flexion")].numpy()
    k = int(f.argmax())
    m = int(np.argmin(np.abs(f[:k] - math.pi / 2)))
    for s in ("l", "r"):
        assert p[f"{s}_wrist"][k, 2] > p[f"{s}_shoulder"][k, 2] + 0.3
        arm = p[f"{s}_wrist"][m] - p[f"{s}_shoulder"][m]
        assert arm[0] / np.linalg.norm(arm) > 0.9  # forward = body +x


def test_elbow_flexion_brings_wrists_up(body, motions):
    p = pts(body, motions["elbow_flexion"])
    for s in ("l", "r"):
        d = np.linalg.norm(p[f"{s}_wrist"] - p[f"{s}_shoulder"], axis=-1)
        assert d.min() < 0.6 * d[0]
        k = int(d.argmin())
        assert p[f"{s}_wrist"][k, 2] > p[f"{s}_elbow"][k, 2] + 0.15


def test_arm_circles_wind_around_their_centre(body):
    reps, elev, fwd = 4, 65.0, 25.0
    th = make_motion("arm_circles", body, yaw=0.0, secondary=0.0, repetitions=reps)
    p = pts(body, th)
    # the upper arm's direction in the shoulder girdle's frame (the clavicle's, which
    # elevates a little during the exercise)
    tf = body.transforms(th).numpy()
    girdle = tf[body.chain.frame_to_idx["l_shoulder"], :, :3, :3]
    arm = np.einsum("tji,tj->ti", girdle, p["l_elbow"] - p["l_shoulder"])
    arm /= np.linalg.norm(arm, axis=-1, keepdims=True)
    a, b = math.radians(elev), math.radians(fwd)
    c = np.array([math.sin(b) * math.sin(a), math.cos(b) * math.sin(a), -math.cos(a)])
    e1 = np.cross(c, [0.0, 0.0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(c, e1)
    x, y = arm @ e1, arm @ e2
    r = np.hypot(x, y)
    on = r > math.radians(0.5)  # the circle window (radius faded in and out)
    ang = np.unwrap(np.arctan2(y[on], x[on]))
    turns = abs(ang[-1] - ang[0]) / (2 * math.pi)
    assert abs(turns - reps) < 0.3
    # an 18-degree circle, squeezed to 18 sin(65) across by the (raise, swing) parametrisation
    mid = np.degrees(r[len(r) // 3 : 2 * len(r) // 3])  # full radius
    assert mid.max() == pytest.approx(18.0, abs=1.0)
    assert mid.min() == pytest.approx(18.0 * math.sin(a), abs=1.0)
    # mirror image on the right side
    np.testing.assert_allclose(p["r_wrist"][:, 1], -p["l_wrist"][:, 1], atol=1e-9)


def test_reach_across_crosses_the_midline(body, motions):
    th = motions["reach_across"]
    p = pts(body, th)
    rot = th[:, body.dof_names.index("spine_1_rotation")].numpy()
    # right hand reaches to the subject's left (+y), trunk turned left, and vice versa
    k_r, k_l = int(rot.argmax()), int(rot.argmin())
    assert p["r_wrist"][k_r, 1] > p["pelvis"][k_r, 1] + 0.05
    assert p["l_wrist"][k_l, 1] < p["pelvis"][k_l, 1] - 0.05
    assert p["r_wrist"][k_r, 0] > 0.3 and p["l_wrist"][k_l, 0] > 0.3  # in front


def test_trunk_rotation_turns_the_shoulders(body, motions):
    th = motions["trunk_rotation"]
    p = pts(body, th)
    line = p["l_shoulder"] - p["r_shoulder"]
    ang = np.degrees(np.arctan2(-line[:, 0], line[:, 1]))  # 0 facing +x, + to the left
    assert ang.max() > 0.9 * 35 - 3 and ang.min() < -(0.9 * 35 - 3)
    # the pelvis does not turn
    yaw = th[:, body.dof_names.index("root_yaw")]
    assert float(yaw.abs().max()) == 0.0


def test_head_turn_turns_the_face(body, motions):
    th = motions["head_turn"]
    tf = body.transforms(th)
    fi = body.chain.frame_to_idx["head"]
    face = tf[fi, :, :3, 0].numpy()  # the skull's forward axis
    ang = np.degrees(np.arctan2(face[:, 1], face[:, 0]))
    assert ang.max() == pytest.approx(50.0, abs=4.0)
    assert ang.min() == pytest.approx(-50.0, abs=4.0)
    assert int(np.argmax(ang)) < int(np.argmin(ang))  # left first


def test_alternating_arm_raises_take_turns(body, motions):
    p = pts(body, motions["alternating_arm_raises"])
    zl, zr = p["l_wrist"][:, 2], p["r_wrist"][:, 2]
    kl, kr = int(zl.argmax()), int(zr.argmax())
    assert kl < kr  # left first
    assert zl[kl] > p["l_shoulder"][kl, 2] + 0.3 and zr[kr] > p["r_shoulder"][kr, 2] + 0.3
    assert zr[kl] < p["r_shoulder"][kl, 2] and zl[kr] < p["l_shoulder"][kr, 2]


def test_waving_holds_the_hand_up_and_swings_it(body):
    reps = 6
    th = make_motion("waving", body, yaw=0.0, secondary=0.0, repetitions=reps)
    p = pts(body, th)
    up = p["r_wrist"][:, 2] > p["r_shoulder"][:, 2] + 0.1
    assert up.sum() > 0.5 * len(up)
    assert np.all(p["r_wrist"][up, 2] > p["r_elbow"][up, 2])
    lateral = p["r_wrist"][up, 1] - p["r_elbow"][up, 1]
    crossings = np.count_nonzero(np.diff(np.sign(lateral - np.median(lateral))) != 0)
    assert crossings >= 2 * reps - 2
    # the left arm stays at rest
    np.testing.assert_allclose(p["l_wrist"], p["l_wrist"][:1].repeat(len(th), 0), atol=1e-9)


def test_determinism_and_secondary_motion(body):
    a = make_motion("head_turn", body, seed=3)
    b = make_motion("head_turn", body, seed=3)
    c = make_motion("head_turn", body, seed=4)
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)
    s0 = make_motion("head_turn", body, seed=3, secondary=0.0)
    s1 = make_motion("head_turn", body, seed=4, secondary=0.0)
    assert torch.equal(s0, s1)
    sway = (a[:, :2] - s0[:, :2]).abs().max()  # root translation
    assert 1e-3 < float(sway) < 0.03


def test_placement_and_timing(body):
    th = make_motion(
        "shoulder_flexion",
        body,
        position=(1.5, -2.0),
        pelvis_height=0.95,
        yaw=270.0,
        frames=50,
        fps=30.0,
    )
    assert th.shape == (50, body.dof)
    p = pts(body, th)
    np.testing.assert_allclose(p["pelvis"][0], [1.5, -2.0, 0.95], atol=1e-12)
    tf = body.transforms(th[:1])
    fwd = tf[body.chain.frame_to_idx["pelvis"], 0, :3, 0].numpy()
    np.testing.assert_allclose(fwd, [0.0, -1.0, 0.0], atol=1e-9)  # 270 deg = -90 deg
    assert make_motion("head_turn", body, duration=2.0, fps=25.0).shape[0] == 50
    with pytest.raises(ValueError):
        make_motion("head_turn", body, frames=1)
    with pytest.raises(TypeError):
        make_motion("head_turn", body, speeed=2.0)


def test_float32_body_and_spine_segments():
    b = BodyModel(spine_segments=3)
    th = make_motion("trunk_rotation", b)
    assert th.dtype == torch.float32 and th.shape == (200, b.dof)
    assert torch.all(th >= b.lower) and torch.all(th <= b.upper)
    total = th[:, b.dof_index([f"spine_{k}_rotation" for k in (1, 2, 3)])].sum(1)
    assert math.degrees(float(total.max())) == pytest.approx(35.0, abs=0.5)
