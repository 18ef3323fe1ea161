"""Tests of the evaluation metrics (eetorch.metrics)."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from eetorch.camera import Camera
from eetorch.data import REQUIRED_METRIC_KEYS, STANDARD_JOINTS
from eetorch.metrics import (
    jitter,
    mpjpe_2d_per_frame,
    mpjpe_per_frame,
    pa_mpjpe_per_frame,
    per_joint_error,
    procrustes_align,
    project_points,
    to_jsonable,
    tracking_metrics,
)


def _camera(rng: np.random.Generator, dist: bool = True) -> dict:
    R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    return {
        "K": np.array([[310.0, 0.0, 158.0], [0.0, 305.0, 121.0], [0.0, 0.0, 1.0]]),
        "R": R,
        "t": np.array([0.1, -0.2, 4.0]),
        "dist": np.array([0.05, -0.01, 0.002, -0.001, 0.003]) if dist else np.zeros(5),
    }


def _in_front(rng: np.random.Generator, cam: dict, shape: tuple[int, ...]) -> np.ndarray:
    """World points about 4 m in front of the camera."""
    xc = rng.uniform([-1.0, -1.0, 3.0], [1.0, 1.0, 5.0], size=(*shape, 3))
    return (xc - cam["t"]) @ cam["R"]  # R^T (xc - t)


def _cv2_project(cam: dict, X: np.ndarray) -> np.ndarray:
    rvec, _ = cv2.Rodrigues(cam["R"])
    uv, _ = cv2.projectPoints(X.reshape(-1, 1, 3), rvec, cam["t"], cam["K"], cam["dist"])
    return uv.reshape(*X.shape[:-1], 2)


# ---------------------------------------------------------------------------------------
# 3-D errors
# ---------------------------------------------------------------------------------------


def test_mpjpe_hand_example():
    gt = np.zeros((2, 3, 3))
    gt[1, 2] = np.nan  # joint 2 unknown in frame 1
    est = np.zeros((2, 3, 3))
    est[0] = [[3.0, 4.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]  # 5, 1, 0 -> mean 2
    est[1] = [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [7.0, 7.0, 7.0]]  # 1, 2, (ignored) -> 1.5
    np.testing.assert_allclose(mpjpe_per_frame(est, gt), [2.0, 1.5])
    # per joint over frames 1.. : 1, 2, none known
    np.testing.assert_allclose(per_joint_error(est, gt), [1.0, 2.0, np.nan])
    np.testing.assert_allclose(per_joint_error(est, gt, frames=slice(None)), [3.0, 1.5, 0.0])


def test_mpjpe_matches_loop_and_nan_rules():
    rng = np.random.default_rng(0)
    est, gt = rng.normal(size=(2, 7, 5, 3))
    gt[rng.random((7, 5)) < 0.3] = np.nan
    gt[4] = np.nan  # a frame without ground truth
    est[5, 1] = np.nan
    ref = []
    for t in range(7):
        ds = [
            np.sqrt(np.sum((est[t, j] - gt[t, j]) ** 2))
            for j in range(5)
            if np.isfinite(gt[t, j]).all()
        ]
        ref.append(np.mean(ds) if ds else np.nan)
    out = mpjpe_per_frame(est, gt)
    np.testing.assert_allclose(out[[0, 1, 2, 3, 6]], np.array(ref)[[0, 1, 2, 3, 6]])
    assert np.isnan(out[4])
    assert np.isnan(out[5]) == np.isfinite(gt[5, 1]).all()  # NaN estimate of a known joint


def test_shape_errors():
    with pytest.raises(ValueError, match=r"gt must have the shape of est \(2, 3, 3\)"):
        mpjpe_per_frame(np.zeros((2, 3, 3)), np.zeros((2, 4, 3)))
    with pytest.raises(ValueError, match=r"est must have shape \(T, J, 3\)"):
        mpjpe_per_frame(np.zeros((2, 3)), np.zeros((2, 3)))


def test_jitter_matches_loop():
    rng = np.random.default_rng(1)
    est = rng.normal(size=(6, 4, 3))
    acc = [
        np.linalg.norm(est[t + 1, j] - 2 * est[t, j] + est[t - 1, j])
        for t in range(1, 5)
        for j in range(4)
    ]
    assert jitter(est) == pytest.approx(np.mean(acc))
    lin = np.arange(5.0)[:, None, None] * np.ones((5, 2, 3))  # constant velocity: no jitter
    assert jitter(lin) == pytest.approx(0.0, abs=1e-12)
    assert np.isnan(jitter(est[:2]))


# ---------------------------------------------------------------------------------------
# Projection
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dist", [False, True])
def test_project_points_matches_opencv(dist):
    rng = np.random.default_rng(2)
    cam = _camera(rng, dist)
    X = _in_front(rng, cam, (4, 10))
    np.testing.assert_allclose(project_points(cam, X), _cv2_project(cam, X), atol=1e-6)


def test_project_points_matches_camera_class():
    rng = np.random.default_rng(3)
    cam = _camera(rng)
    X = _in_front(rng, cam, (3, 10))
    c = Camera.from_arrays(cam["K"], cam["R"], cam["t"], cam["dist"], dtype=torch.float64)
    ref = c.project(torch.from_numpy(X)).numpy()
    np.testing.assert_allclose(project_points(c, X), ref, atol=1e-9)
    np.testing.assert_allclose(project_points(cam, X), ref, atol=1e-9)


def test_mpjpe_2d_against_opencv():
    rng = np.random.default_rng(4)
    cam = _camera(rng)
    gt = _in_front(rng, cam, (5, 10))
    est = gt + rng.normal(scale=0.05, size=gt.shape)
    gt[2, 3] = np.nan
    ue, ug = _cv2_project(cam, est), _cv2_project(cam, np.nan_to_num(gt))
    ref = []
    for t in range(5):
        known = [j for j in range(10) if np.isfinite(gt[t, j]).all()]
        ref.append(np.mean([np.linalg.norm(ue[t, j] - ug[t, j]) for j in known]))
    np.testing.assert_allclose(mpjpe_2d_per_frame(est, gt, cam), ref, atol=1e-5)


# ---------------------------------------------------------------------------------------
# tracking_metrics
# ---------------------------------------------------------------------------------------


def _run_kw() -> dict:
    return dict(sequence="toy", space="ee", particles=25, seed=3, seconds_per_frame=0.031)


def test_tracking_metrics_hand_example():
    rng = np.random.default_rng(5)
    cam = _camera(rng)
    gt = np.repeat(_in_front(rng, cam, (1, 10)), 4, axis=0)  # a static pose
    shift = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.12, 0.16], [0.0, 0.0, 0.05]])
    est = gt + shift[:, None, :]  # every joint off by 0, 100, 200, 50 mm
    m = tracking_metrics(est, gt, cam, **_run_kw())
    assert list(m)[: len(REQUIRED_METRIC_KEYS)] == list(REQUIRED_METRIC_KEYS)
    assert (m["sequence"], m["space"], m["particles"], m["seed"], m["num_frames"]) == (
        "toy",
        "ee",
        25,
        3,
        4,
    )
    np.testing.assert_allclose(m["per_frame_mpjpe_mm"], [0.0, 100.0, 200.0, 50.0], atol=1e-9)
    assert m["mpjpe_mm"] == pytest.approx(350.0 / 3)  # frames 1..
    assert m["lost_frames"] == 1  # only 200 mm > 150 mm
    assert set(m["per_joint_mpjpe_mm"]) == set(STANDARD_JOINTS)
    assert m["per_joint_mpjpe_mm"]["r_wrist"] == pytest.approx(350.0 / 3)
    ue, ug = _cv2_project(cam, est), _cv2_project(cam, gt)
    px = np.linalg.norm(ue - ug, axis=-1).mean(axis=1)
    assert m["mpjpe_2d_px"] == pytest.approx(px[1:].mean(), abs=1e-5)
    # second differences of the shifts (the pose itself is static): (-0.2, 0.12, 0.16) and
    # (0.1, -0.24, -0.27) -> norms sqrt(0.08) and sqrt(0.1405)
    assert m["jitter_mm_per_frame2"] == pytest.approx(1000.0 * (0.08**0.5 + 0.1405**0.5) / 2)
    assert m["angle_mae_deg"] == pytest.approx(0.0, abs=1e-5)  # translations keep the angles
    assert max(m["angle_mae_per_angle_deg"].values()) == pytest.approx(0.0, abs=1e-5)
    strict = tracking_metrics(est, gt, cam, **_run_kw(), lost_threshold_mm=40.0)
    assert strict["lost_frames"] == 3
    json.dumps(m, allow_nan=False)  # plain JSON
    assert all(type(v) in (float, int) for v in m["per_frame_mpjpe_mm"])


def test_tracking_metrics_without_ground_truth():
    est = np.random.default_rng(6).normal(size=(5, 10, 3))
    m = tracking_metrics(est, None, None, **_run_kw())
    for k in ("mpjpe_mm", "per_frame_mpjpe_mm", "mpjpe_2d_px", "lost_frames", "per_joint_mpjpe_mm"):
        assert m[k] is None
    assert m["angle_mae_deg"] is None and m["elbow_flexion_mae_deg"] is None
    assert m["angle_mae_per_angle_deg"] is None
    assert m["num_frames"] == 5 and m["jitter_mm_per_frame2"] > 0
    assert json.loads(json.dumps(m, allow_nan=False)) == m


def test_tracking_metrics_nan_becomes_null():
    rng = np.random.default_rng(7)
    gt = rng.normal(size=(3, 10, 3))
    gt[1] = np.nan  # frame 1 unknown
    gt[:, 0] = np.nan  # pelvis never known
    m = tracking_metrics(gt.copy(), gt, None, **_run_kw())
    assert m["per_frame_mpjpe_mm"][1] is None and m["per_frame_mpjpe_mm"][2] == 0.0
    assert m["mpjpe_mm"] == 0.0 and m["lost_frames"] == 0 and m["mpjpe_2d_px"] is None
    assert m["per_joint_mpjpe_mm"]["pelvis"] is None
    json.dumps(m, allow_nan=False)
    one = tracking_metrics(gt[:1], gt[:1], None, **_run_kw())
    assert one["mpjpe_mm"] is None and one["jitter_mm_per_frame2"] is None


def test_to_jsonable():
    x = {
        "a": np.float32(1.5),
        "b": np.array([1, 2]),
        "c": [np.inf, np.int64(3)],
        "d": torch.tensor(2.0),
    }
    assert to_jsonable(x) == {"a": 1.5, "b": [1, 2], "c": [None, 3], "d": 2.0}


def test_2d_error_undefined_behind_the_camera():
    from eetorch.camera import Camera
    from eetorch.metrics import mpjpe_2d_per_frame

    cam = Camera.from_arrays(
        [[300, 0, 160], [0, 300, 120], [0, 0, 1]], np.eye(3), [0, 0, 3.0], dtype=torch.float64
    )
    gt = np.zeros((2, 10, 3))
    gt[..., 0] = np.linspace(-0.3, 0.3, 10)
    est = gt.copy()
    est[1, 4, 2] = -4.0  # one joint of frame 1 behind the camera (depth -1 m)
    d = mpjpe_2d_per_frame(est, gt, cam)
    assert d[0] == 0.0 and np.isnan(d[1])


def _similarity_fit_scipy(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Reference: least-squares (log-scale, rotation vector, translation) by scipy."""
    from scipy.optimize import least_squares

    def apply(p):
        return np.exp(p[0]) * Rotation.from_rotvec(p[1:4]).apply(est) + p[4:]

    x0 = np.zeros(7)
    x0[4:] = gt.mean(0) - est.mean(0)
    res = least_squares(lambda p: (apply(p) - gt).ravel(), x0, xtol=1e-15, ftol=1e-15, gtol=1e-15)
    return apply(res.x)


def test_procrustes_align_matches_least_squares():
    rng = np.random.default_rng(7)
    gt = rng.normal(scale=0.3, size=(10, 3))
    R = Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    est = 0.8 * (gt + rng.normal(scale=0.03, size=gt.shape)) @ R.T + np.array([1.0, 2.0, 0.5])
    np.testing.assert_allclose(procrustes_align(est, gt), _similarity_fit_scipy(est, gt), atol=1e-7)
    # an exact similarity of gt aligns to zero error; a mirrored estimate does not (no reflection)
    exact = 1.3 * gt @ R.T - 0.4
    np.testing.assert_allclose(procrustes_align(exact, gt), gt, atol=1e-10)
    mirrored = gt * np.array([-1.0, 1.0, 1.0])
    assert np.abs(procrustes_align(mirrored, gt) - gt).max() > 1e-3


def test_pa_mpjpe_per_frame():
    rng = np.random.default_rng(8)
    gt = rng.normal(scale=0.3, size=(4, 10, 3))
    est = gt + rng.normal(scale=0.02, size=gt.shape)
    R = Rotation.random(4, random_state=3).as_matrix()
    moved = 1.2 * np.einsum("fij,flj->fli", R, est) + rng.normal(size=(4, 1, 3))
    gt[2, 3] = np.nan  # unknown joint: left out of the fit and the mean
    pa = pa_mpjpe_per_frame(moved, gt)
    for f in range(4):
        m = np.isfinite(gt[f]).all(-1)
        ref = _similarity_fit_scipy(moved[f][m], gt[f][m])
        np.testing.assert_allclose(pa[f], np.linalg.norm(ref - gt[f][m], axis=-1).mean(), atol=1e-7)
    assert np.all(pa <= mpjpe_per_frame(moved, gt))  # alignment never hurts here
    few = np.full_like(gt, np.nan)
    few[:, :2] = gt[:, :2]
    assert np.isnan(pa_mpjpe_per_frame(moved, few)).all()  # < 3 joints: undefined


def test_pelvis_aligned_arm_error_ignores_a_global_shift():
    from eetorch.metrics import ARM_JOINTS, pelvis_aligned_per_frame

    rng = np.random.default_rng(0)
    gt = rng.normal(size=(5, 10, 3))
    est = gt + np.array([0.3, -0.2, 0.1])  # the whole body displaced
    np.testing.assert_allclose(pelvis_aligned_per_frame(est, gt), 0.0, atol=1e-12)
    est2 = est.copy()
    est2[:, STANDARD_JOINTS.index("l_wrist")] += [0.0, 0.0, 0.06]  # one arm joint off by 6 cm
    ref = [np.mean([0.06 if n == "l_wrist" else 0.0 for n in ARM_JOINTS])] * 5
    np.testing.assert_allclose(pelvis_aligned_per_frame(est2, gt), ref, atol=1e-12)


def test_depth_plane_split_is_in_camera_axes():
    from eetorch.metrics import depth_plane_error

    a = np.deg2rad(30.0)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]]) @ np.array(
        [[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]
    )
    cam = {"K": np.eye(3), "R": R, "t": np.zeros(3)}
    gt = np.zeros((1, 10, 3))
    d_cam = np.array([0.03, -0.04, 0.12])  # in camera axes
    est = gt + R.T @ d_cam
    depth, plane = depth_plane_error(cam, est, gt)
    np.testing.assert_allclose(depth, 0.12, atol=1e-12)
    np.testing.assert_allclose(plane, 0.05, atol=1e-12)


def test_tracking_metrics_report_the_new_errors():
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(6, 10, 3)) + [0, 0, 5.0]
    est = gt + rng.normal(scale=0.02, size=gt.shape)
    cam = {"K": [[300, 0, 160], [0, 300, 120], [0, 0, 1]], "R": np.eye(3), "t": [0, 0, 0]}
    m = tracking_metrics(
        est, gt, cam, sequence="s", space="ee", particles=1, seed=0, seconds_per_frame=0.1
    )
    from eetorch.metrics import pa_mpjpe_per_frame

    assert m["pa_mpjpe_mm"] == pytest.approx(1000 * pa_mpjpe_per_frame(est, gt)[1:].mean())
    assert m["pa_mpjpe_mm"] < m["mpjpe_mm"]
    d = est - gt
    assert m["depth_error_mm"] == pytest.approx(1000 * np.abs(d[1:, :, 2]).mean())
    assert m["plane_error_mm"] == pytest.approx(1000 * np.linalg.norm(d[1:, :, :2], axis=-1).mean())
    assert 0 < m["arm_pelvis_aligned_mm"] < 100


# ---------------------------------------------------------------------------------------
# Clinical angles
# ---------------------------------------------------------------------------------------

_J = {n: i for i, n in enumerate(STANDARD_JOINTS)}
_ANGLE_KEYS = ("angle_mae_deg", "elbow_flexion_mae_deg", "angle_mae_per_angle_deg")


def _upright_pose() -> np.ndarray:
    """Standing, facing -y, left arm hanging with the elbow bent 90 degrees forward, right arm
    held out sideways (horizontal) and straight: standard joints (10, 3)."""
    p = np.zeros((10, 3))
    p[_J["pelvis"]] = [0.2, 0.1, 1.0]
    p[_J["thorax"]] = [0.2, 0.1, 1.5]
    p[_J["neck"]] = [0.2, 0.1, 1.6]
    p[_J["head"]] = [0.2, 0.1, 1.7]
    p[_J["l_shoulder"]] = [0.4, 0.1, 1.45]
    p[_J["l_elbow"]] = [0.4, 0.1, 1.15]
    p[_J["l_wrist"]] = [0.4, -0.15, 1.15]  # forearm forward: 90 degrees of flexion
    p[_J["r_shoulder"]] = [0.0, 0.1, 1.45]
    p[_J["r_elbow"]] = [-0.3, 0.1, 1.45]  # upper arm horizontal: 90 degrees of elevation
    p[_J["r_wrist"]] = [-0.55, 0.1, 1.45]  # straight elbow
    return p


def _arccos_angle(a: np.ndarray, b: np.ndarray) -> float:
    """Reference: the angle in degrees between two 3-vectors, by the textbook formula (NaN
    where either is unknown)."""
    c = np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def _reference_angles(p: np.ndarray) -> dict[str, float]:
    """The five evaluated angles of one pose (10, 3), from the definitions, NaN if unknown."""
    j = {n: p[i] for n, i in _J.items()}
    down = j["pelvis"] - j["thorax"]
    return {
        "l_elbow_flexion": _arccos_angle(
            j["l_elbow"] - j["l_shoulder"], j["l_wrist"] - j["l_elbow"]
        ),
        "r_elbow_flexion": _arccos_angle(
            j["r_elbow"] - j["r_shoulder"], j["r_wrist"] - j["r_elbow"]
        ),
        "l_shoulder_elevation": _arccos_angle(j["l_elbow"] - j["l_shoulder"], down),
        "r_shoulder_elevation": _arccos_angle(j["r_elbow"] - j["r_shoulder"], down),
        "trunk_inclination": _arccos_angle(-down, np.array([0.0, 0.0, 1.0])),
    }


def test_evaluated_angles_of_a_hand_built_pose():
    from eetorch.metrics import EVALUATED_ANGLES, evaluated_angles

    p = _upright_pose()
    tilted = p.copy()  # the trunk tilted by 30 degrees towards (1, 1, 0)/sqrt(2), arms kept
    d = np.radians(30.0)
    tilted[_J["thorax"]] = p[_J["pelvis"]] + 0.5 * np.array(
        [np.sin(d) / 2**0.5, np.sin(d) / 2**0.5, np.cos(d)]
    )
    a = evaluated_angles(np.stack([p, tilted]))
    assert tuple(a) == EVALUATED_ANGLES
    np.testing.assert_allclose(a["l_elbow_flexion"], [90.0, 90.0], atol=1e-9)
    np.testing.assert_allclose(a["r_elbow_flexion"], [0.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(a["l_shoulder_elevation"][0], 0.0, atol=1e-5)  # hanging
    np.testing.assert_allclose(a["r_shoulder_elevation"][0], 90.0, atol=1e-9)  # sideways
    np.testing.assert_allclose(a["trunk_inclination"], [0.0, 30.0], atol=1e-5)
    # the elevation is against the (now tilted) trunk axis, not against the vertical
    down = p[_J["pelvis"]] - tilted[_J["thorax"]]
    up_arm = p[_J["l_elbow"]] - p[_J["l_shoulder"]]
    assert a["l_shoulder_elevation"][1] == pytest.approx(_arccos_angle(up_arm, down), abs=1e-9)
    assert a["l_shoulder_elevation"][1] > 1.0


def test_angle_errors_of_a_hand_built_pose():
    gt = np.stack([_upright_pose()] * 3)
    est = gt + np.array([0.3, -0.2, 0.05])  # displaced: no angle changes
    p = est[1]
    p[_J["l_wrist"]] = p[_J["l_elbow"]] + [0.0, 0.0, -0.25]  # left elbow straight: 90 off
    p[_J["r_elbow"]] = p[_J["r_shoulder"]] + [0.0, 0.0, -0.3]  # right arm hanging: 90 off
    p[_J["r_wrist"]] = p[_J["r_elbow"]] + [0.0, 0.0, -0.25]  # ... and still straight
    est[2, _J["thorax"]] = est[2, _J["pelvis"]] + 0.5 * np.array(
        [0.0, -np.sin(np.radians(20.0)), np.cos(np.radians(20.0))]
    )  # frame 2: trunk leaning 20 degrees forward
    est[0] += 5.0 * np.random.default_rng(0).normal(size=(10, 3))  # frame 0: not counted

    from eetorch.metrics import angle_errors_per_frame

    e = angle_errors_per_frame(est, gt)
    np.testing.assert_allclose(e["l_elbow_flexion"][1:], [90.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(e["r_shoulder_elevation"][1:], [90.0, 0.0], atol=1e-5)
    np.testing.assert_allclose(e["trunk_inclination"][1:], [0.0, 20.0], atol=1e-5)

    m = tracking_metrics(est, gt, None, **_run_kw())
    per = m["angle_mae_per_angle_deg"]
    assert list(per) == [
        "l_elbow_flexion",
        "r_elbow_flexion",
        "l_shoulder_elevation",
        "r_shoulder_elevation",
        "trunk_inclination",
    ]
    assert per["l_elbow_flexion"] == pytest.approx(45.0, abs=1e-5)  # (90 + 0) / 2
    assert per["r_elbow_flexion"] == pytest.approx(0.0, abs=1e-5)
    assert per["r_shoulder_elevation"] == pytest.approx(45.0, abs=1e-5)
    assert per["trunk_inclination"] == pytest.approx(10.0, abs=1e-5)
    # the tilted trunk moves the downward axis the left elevation is measured against
    lean_elev = _arccos_angle(
        est[2, _J["l_elbow"]] - est[2, _J["l_shoulder"]],
        est[2, _J["pelvis"]] - est[2, _J["thorax"]],
    )
    assert per["l_shoulder_elevation"] == pytest.approx(lean_elev / 2, abs=1e-5)
    assert m["elbow_flexion_mae_deg"] == pytest.approx(22.5, abs=1e-5)
    assert m["angle_mae_deg"] == pytest.approx(
        (45.0 + 0.0 + lean_elev / 2 + 45.0 + 10.0) / 5, abs=1e-5
    )
    json.dumps(m, allow_nan=False)


def test_angle_errors_match_arccos_of_normalised_dot_products_with_nan():
    from eetorch.metrics import EVALUATED_ANGLES, angle_errors_per_frame

    rng = np.random.default_rng(11)
    T = 12
    gt = rng.normal(size=(T, 10, 3))
    est = gt + rng.normal(scale=0.1, size=gt.shape)
    gt[3, _J["l_wrist"]] = np.nan  # l elbow unknown in frame 3
    gt[5, _J["thorax"]] = np.nan  # both elevations and the trunk unknown in frame 5
    est[7, _J["r_shoulder"]] = np.nan  # the estimate's r elbow and r elevation lost in 7
    gt[:, _J["head"]] = np.nan  # not used by any of the five angles
    errors = angle_errors_per_frame(est, gt)
    ref = np.array(
        [
            [
                abs(_reference_angles(est[t])[k] - _reference_angles(gt[t])[k])
                for k in EVALUATED_ANGLES
            ]
            for t in range(T)
        ]
    )  # (T, 5), NaN where either is unknown
    got = np.stack([errors[k] for k in EVALUATED_ANGLES], axis=1)
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert np.isnan(got[3, 0]) and np.isnan(got[5, 2:]).all() and np.isnan(got[7, [1, 3]]).all()
    assert np.isfinite(np.delete(got, [3, 5, 7], axis=0)).all()

    m = tracking_metrics(est, gt, None, **_run_kw())
    for i, k in enumerate(EVALUATED_ANGLES):
        col = ref[1:, i]
        assert m["angle_mae_per_angle_deg"][k] == pytest.approx(col[np.isfinite(col)].mean())
    per = [m["angle_mae_per_angle_deg"][k] for k in EVALUATED_ANGLES]
    assert m["angle_mae_deg"] == pytest.approx(np.mean(per))
    assert m["elbow_flexion_mae_deg"] == pytest.approx(np.mean(per[:2]))


def test_angle_errors_follow_the_joint_names():
    """Another joint order gives the same angles; joints not named are unknown."""
    from eetorch.metrics import angle_errors_per_frame

    rng = np.random.default_rng(12)
    gt = rng.normal(size=(4, 10, 3))
    est = gt + rng.normal(scale=0.1, size=gt.shape)
    order = rng.permutation(10)
    names = [STANDARD_JOINTS[i] for i in order]
    want = angle_errors_per_frame(est, gt)
    got = angle_errors_per_frame(est[:, order], gt[:, order], names)
    for k in want:
        np.testing.assert_allclose(got[k], want[k], atol=1e-12)
    m = tracking_metrics(est[:, order], gt[:, order], None, **_run_kw(), joint_names=names)
    assert m["angle_mae_deg"] == pytest.approx(
        tracking_metrics(est, gt, None, **_run_kw())["angle_mae_deg"]
    )

    keep = [n for n in STANDARD_JOINTS if n != "l_wrist"]  # a data set without the left wrist
    sel = [STANDARD_JOINTS.index(n) for n in keep]
    m = tracking_metrics(est[:, sel], gt[:, sel], None, **_run_kw(), joint_names=keep)
    per = m["angle_mae_per_angle_deg"]
    assert per["l_elbow_flexion"] is None and per["r_elbow_flexion"] is not None
    assert m["elbow_flexion_mae_deg"] == pytest.approx(per["r_elbow_flexion"])
    assert m["angle_mae_deg"] == pytest.approx(np.mean([v for v in per.values() if v is not None]))


def test_angle_errors_none_without_ground_truth_or_known_frames():
    est = np.stack([_upright_pose()] * 3)
    m = tracking_metrics(est, None, None, **_run_kw())
    assert all(k in m and m[k] is None for k in _ANGLE_KEYS)
    gt = est.copy()
    gt[1:, _J["thorax"]] = np.nan  # frame 0 only: the elevations and the trunk never count
    gt[1:, _J["l_elbow"]] = np.nan
    m = tracking_metrics(est, gt, None, **_run_kw())
    per = m["angle_mae_per_angle_deg"]
    assert per["r_elbow_flexion"] == pytest.approx(0.0, abs=1e-5)
    assert [k for k, v in per.items() if v is None] == [
        "l_elbow_flexion",
        "l_shoulder_elevation",
        "r_shoulder_elevation",
        "trunk_inclination",
    ]
    assert m["angle_mae_deg"] == m["elbow_flexion_mae_deg"] == per["r_elbow_flexion"]
    gt[1:] = np.nan
    m = tracking_metrics(est, gt, None, **_run_kw())
    assert m["angle_mae_deg"] is None and m["elbow_flexion_mae_deg"] is None
    assert set(m["angle_mae_per_angle_deg"].values()) == {None}
    json.dumps(m, allow_nan=False)
