"""Whether the camera sees the bend (eetorch.exercise.view): the arm's bending plane against the
image plane, from planted arms whose plane is built at a known angle."""

import numpy as np
import pytest

from eetorch.angles import clinical_angles
from eetorch.catalogue import get_exercise
from eetorch.exercise.view import (
    ViewMonitor,
    bending_plane_angle,
    raising_plane_angle,
    view_check,
)
from eetorch.joints import STANDARD_JOINTS

# the camera looks along the world's +y (its rows: image x, image y, optical axis)
R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def arms(plane_deg, flexion_deg, T=40):
    """Standard joints ``(T, 10, 3)``: both upper arms hanging, the forearms bent by
    ``flexion_deg (T,)`` in a vertical plane turned by ``plane_deg`` about the vertical from
    the image plane (0: the forearm swings sideways across the view, 90: towards the camera)."""
    J = {n: i for i, n in enumerate(STANDARD_JOINTS)}
    X = np.zeros((T, 10, 3))
    X[:, J["pelvis"]] = [0.0, 0.0, 1.0]
    X[:, J["thorax"]] = [0.0, 0.0, 1.45]
    X[:, J["neck"]] = [0.0, 0.0, 1.5]
    X[:, J["head"]] = [0.0, 0.0, 1.65]
    flex = np.radians(np.broadcast_to(flexion_deg, (T,)))
    turn = _rot_z(np.radians(plane_deg))
    for side, x in (("l", -0.2), ("r", 0.2)):
        sh = np.array([x, 0.0, 1.4])
        el = sh + [0.0, 0.0, -0.3]
        # in the plane x-z (the image plane) the forearm turns from straight down towards +x
        fore = np.stack([np.sin(flex), np.zeros(T), -np.cos(flex)], axis=1) * 0.25
        X[:, J[f"{side}_shoulder"]] = sh
        X[:, J[f"{side}_elbow"]] = el
        X[:, J[f"{side}_wrist"]] = el + fore @ turn.T
    return X


@pytest.mark.parametrize("plane", [0.0, 30.0, 45.0, 72.0, 90.0])
def test_bending_plane_angle_is_the_planted_one(plane):
    X = arms(plane, np.linspace(20.0, 120.0, 40))
    for side in ("l", "r"):
        np.testing.assert_allclose(bending_plane_angle(X, side, R), plane, atol=1e-6)
    # the angle is the view's: the same arm seen by a camera turned by 30 deg about the
    # vertical reads 30 deg less (or more), as the plain geometry says
    turned = R @ _rot_z(np.radians(30.0)).T
    got = bending_plane_angle(X, "r", turned)
    ref = abs(((plane - 30.0) + 90.0) % 180.0 - 90.0)
    np.testing.assert_allclose(got, ref, atol=1e-6)


def test_a_straight_arm_has_no_plane():
    X = arms(90.0, np.r_[np.zeros(5), np.full(5, 40.0)], T=10)
    a = bending_plane_angle(X, "l", R)
    assert np.isnan(a[:5]).all() and np.isfinite(a[5:]).all()


def test_view_check_advises_a_side_view_only_where_the_elbow_bends_towards_the_camera():
    flexion = 20.0 + 50.0 * (1 - np.cos(np.linspace(0, 6 * np.pi, 120)))
    ex = get_exercise("elbow_flexion")
    towards = arms(85.0, flexion, T=120)
    res = view_check(towards, clinical_angles(towards), ex, R)
    assert set(res) == {"l_elbow_flexion", "r_elbow_flexion"}
    for v in res.values():
        assert v["plane_deg"] == pytest.approx(85.0, abs=1e-6)
        assert v["frames"] == 120 and "side" in v["advice"]
    across = arms(20.0, flexion, T=120)
    res = view_check(across, clinical_angles(across), ex, R)
    assert all(v["advice"] is None and v["plane_deg"] == pytest.approx(20.0) for v in res.values())
    # frames with the elbow nearly straight do not count
    few = view_check(towards, {**clinical_angles(towards), "l_elbow_flexion": np.zeros(120)}, ex, R)
    assert few["l_elbow_flexion"]["frames"] == 0 and few["l_elbow_flexion"]["advice"] is None


def raised(plane_deg, elevation_deg, T=40):
    """Standard joints ``(T, 10, 3)``: both arms straight, raised by ``elevation_deg (T,)``
    from hanging in a vertical plane turned by ``plane_deg`` from the image plane (0: raised
    sideways, as in abduction seen from the front; 90: forwards towards the camera)."""
    X = arms(0.0, np.zeros(T), T)
    J = {n: i for i, n in enumerate(STANDARD_JOINTS)}
    lift = np.radians(np.broadcast_to(elevation_deg, (T,)))
    turn = _rot_z(np.radians(plane_deg))
    for side, sign in (("l", -1.0), ("r", 1.0)):
        up = np.stack([sign * np.sin(lift), np.zeros(T), -np.cos(lift)], axis=1) @ turn.T
        sh = X[:, J[f"{side}_shoulder"]]
        X[:, J[f"{side}_elbow"]] = sh + 0.3 * up
        X[:, J[f"{side}_wrist"]] = sh + 0.55 * up
    return X


@pytest.mark.parametrize("plane", [0.0, 40.0, 90.0])
def test_raising_plane_angle_is_the_planted_one(plane):
    X = raised(plane, np.linspace(20.0, 150.0, 40))
    for side in ("l", "r"):
        np.testing.assert_allclose(raising_plane_angle(X, side, R), plane, atol=1e-6)
    hanging = raised(plane, np.zeros(5), T=5)
    assert np.isnan(raising_plane_angle(hanging, "l", R)).all()


def test_view_check_advises_a_side_view_for_a_forward_raise_seen_from_the_front():
    lift = 20.0 + 60.0 * (1 - np.cos(np.linspace(0, 4 * np.pi, 100)))
    ex = get_exercise("shoulder_flexion")
    front = raised(88.0, lift, T=100)
    angles = {"l_shoulder_flexion": lift, "r_shoulder_flexion": lift}
    res = view_check(front, angles, ex, R)
    assert all(
        "side" in v["advice"] and v["plane_deg"] == pytest.approx(88.0) for v in res.values()
    )
    seen_side_on = view_check(raised(10.0, lift, T=100), angles, ex, R)
    assert all(v["advice"] is None for v in seen_side_on.values())


def test_view_check_has_nothing_to_say_without_a_camera_or_an_elbow_carrier():
    X = arms(85.0, np.full(30, 60.0), T=30)
    angles = clinical_angles(X)
    assert view_check(X, angles, get_exercise("elbow_flexion"), None) is None
    assert view_check(X, angles, get_exercise("shoulder_abduction"), R) is None


def test_view_monitor_hints_live_once_enough_bent_frames_point_at_the_camera():
    ex = get_exercise("elbow_flexion")
    flexion = np.r_[np.full(10, 5.0), np.full(40, 80.0)]  # 10 straight frames, then bent
    towards, across = arms(85.0, flexion, T=50), arms(10.0, flexion, T=50)
    for X, expect in ((towards, True), (across, False)):
        mon = ViewMonitor(ex, R, window=30, min_frames=20, every=1)
        angles = clinical_angles(X)
        hints = [mon.update(X[t], {k: v[t] for k, v in angles.items()}) for t in range(50)]
        if expect:  # the first bent frames do not count; the 20th bent frame (t = 29) does
            assert all(h is None for h in hints[:29]) and all(h for h in hints[29:])
            assert "left side" in hints[-1]
        else:
            assert all(h is None for h in hints)
    # the running median follows a change of view: turned side-on, the hint goes
    mon = ViewMonitor(ex, R, window=30, min_frames=20)
    X = np.concatenate([towards, across])
    angles = clinical_angles(X)
    hints = [mon.update(X[t], {k: v[t] for k, v in angles.items()}) for t in range(100)]
    assert hints[49] and hints[-1] is None
    assert view_check(towards, clinical_angles(towards), ex, R)["l_elbow_flexion"]["advice"]


def test_view_monitor_planes_equal_the_array_functions_on_random_poses():
    # the monitor measures its frames in batches: every bent frame's plane, in order, as the
    # array function gives it for the whole session
    rng = np.random.default_rng(4)
    X = rng.normal(size=(53, 10, 3))
    turned = R @ _rot_z(0.7).T
    for name, fn in (
        ("elbow_flexion", bending_plane_angle),
        ("shoulder_flexion", raising_plane_angle),
    ):
        ex = get_exercise(name)
        mon = ViewMonitor(ex, turned, window=100, every=5)
        angles = {c: rng.uniform(0.0, 60.0, 53) for c in mon.carriers}
        for t in range(53):
            mon.update(X[t], {c: a[t] for c, a in angles.items()})
        mon.update(
            X[0], {c: 0.0 for c in mon.carriers}
        )  # frame 54, none bent: the batch is measured
        mon.update(X[0], {c: 0.0 for c in mon.carriers})  # frame 55: ... on the 5th frame
        for c in mon.carriers:
            ref = fn(X, c[0], turned)[angles[c] > 15.0]
            np.testing.assert_allclose(list(mon._planes[c]), ref[np.isfinite(ref)], atol=1e-12)
