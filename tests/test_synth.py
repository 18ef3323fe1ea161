"""Benchmark sequences (eetorch.synth.figure, suite, default, __main__)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from system import SHARED_BVH

from eetorch.body import STANDARD_JOINTS, BodyModel, BoneLengths
from eetorch.data import load_sequence
from eetorch.synth import EXERCISES, PART_IDS, build_figure, look_at, make_motion, rest_pose
from eetorch.synth.default import default_key, default_sequence
from eetorch.synth.suite import find_bvh, render_sequence, write_suite

REPO = Path(__file__).resolve().parents[1]
BVH = SHARED_BVH / "cmu_131_01.bvh"
W, H = 320, 240


def project_cv2(seq, X: np.ndarray) -> np.ndarray:
    """World points (N, 3) -> pixels (N, 2) with OpenCV (independent of eetorch.camera)."""
    c = seq.camera_dict
    rvec, _ = cv2.Rodrigues(np.asarray(c["R"], dtype=np.float64))
    uv, _ = cv2.projectPoints(
        X.reshape(-1, 1, 3), rvec, np.asarray(c["t"]), np.asarray(c["K"]), np.asarray(c["dist"])
    )
    return uv.reshape(-1, 2)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    """A 12-frame lateral raise without noise or drift, with its label maps."""
    out = tmp_path_factory.mktemp("synth") / "abd"
    render_sequence(
        out,
        "shoulder_abduction",
        width=W,
        height=H,
        frames=12,
        seed=5,
        noise_sigma=0.0,
        illumination_drift=False,
        save_labels=True,
        progress=False,
    )
    return out


# ----------------------------------------------------------------------------- figure


def point_in_figure(fig, i: int, X: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N,) bool: inside some capsule or ellipsoid of frame i (plain numpy)."""
    a, b, r = fig.cap_a[i], fig.cap_b[i], fig.cap_radius
    inside = np.zeros(len(X), dtype=bool)
    for k in range(len(r)):
        ab = b[k] - a[k]
        s = np.clip(((X - a[k]) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
        inside |= np.linalg.norm(X - (a[k] + s[:, None] * ab), axis=1) < r[k]
    for m in range(len(fig.ell_axes)):
        q = (X - fig.ell_center[i, m]) @ fig.ell_rotation[i, m] / fig.ell_axes[m]
        inside |= (q**2).sum(1) < 1.0
    return inside


def test_figure_holds_every_joint_in_random_poses():
    body = BodyModel(BoneLengths(spine=0.45, l_forearm=0.24), dtype=torch.float64)
    g = torch.Generator().manual_seed(0)
    lo, hi = body.lower.clone(), body.upper.clone()
    lo[:3], hi[:3] = -1.0, 1.0
    th = lo + torch.rand(16, body.dof, generator=g, dtype=torch.float64) * (hi - lo)
    th[:, 2] = 1.0  # pelvis 1 m above the floor
    fig = build_figure(body, th)
    p = body.points(th).numpy()
    for i in range(len(th)):
        assert point_in_figure(fig, i, p[i]).all(), i
    assert set(fig.cap_part.tolist()) | set(fig.ell_part.tolist()) == set(PART_IDS.values())


def test_figure_legs_stand_on_the_floor():
    body = BodyModel(dtype=torch.float64)
    th = rest_pose(body, position=(0.3, 0.7), pelvis_height=0.98, yaw=40.0)
    fig = build_figure(body, th)
    n = fig.cap_names
    for side, sg in (("l", 1.0), ("r", -1.0)):
        foot = n.index(f"{side}_foot")
        lowest = min(fig.cap_a[0, foot, 2], fig.cap_b[0, foot, 2]) - fig.cap_radius[foot]
        assert lowest == pytest.approx(0.0, abs=1e-12)
        hip = fig.cap_a[0, n.index(f"{side}_thigh")]
        left = np.array([-math.sin(math.radians(40)), math.cos(math.radians(40)), 0.0])
        np.testing.assert_allclose(hip, [0.3, 0.7, 0.98] + sg * 0.09 * left, atol=1e-9)
        toe_dir = fig.cap_b[0, foot] - fig.cap_a[0, foot]
        assert math.degrees(math.atan2(toe_dir[1], toe_dir[0])) == pytest.approx(40.0)


def test_texture_references_turn_with_the_limb():
    body = BodyModel(dtype=torch.float64)
    th = rest_pose(body).repeat(2, 1)
    k = body.dof_names.index("l_shoulder_rotation")
    th[1, k] = math.radians(50.0)  # internal rotation about the humerus
    fig = build_figure(body, th)
    c = fig.cap_names.index("l_upper_arm")
    r0, r1 = fig.cap_ref[0, c], fig.cap_ref[1, c]
    axis = fig.cap_b[0, c] - fig.cap_a[0, c]
    np.testing.assert_allclose(axis, fig.cap_b[1, c] - fig.cap_a[1, c], atol=1e-12)
    assert abs(r0 @ axis) < 1e-9 and abs(r1 @ axis) < 1e-9
    assert math.degrees(math.acos(np.clip(r0 @ r1, -1, 1))) == pytest.approx(50.0, abs=1e-6)


# ----------------------------------------------------------------------------- sequences


def test_round_trip_and_ground_truth(clean):
    seq = load_sequence(clean)
    assert (seq.num_frames, seq.image_size, seq.fps) == (12, (W, H), 25.0)
    assert seq.name == "shoulder_abduction"
    assert seq.frames[0].shape == (H, W, 3) and seq.background.shape == (H, W, 3)
    # joints3d.npz is the body model at the stored angles (rebuilt from angles.npz)
    a = seq.load_npz("angles.npz")
    bones = BoneLengths(**dict(zip(a["bone_names"].tolist(), a["bone_lengths"].tolist())))
    body = BodyModel(bones, int(a["spine_segments"]), dtype=torch.float64)
    assert list(a["dof_names"]) == body.dof_names
    th = torch.as_tensor(a["theta"])
    gt = body.points(th)[:, body.standard_index].numpy()
    np.testing.assert_allclose(seq.gt_joints, gt, atol=1e-9)
    # the first frame is the known initial pose: the exercises' rest pose
    np.testing.assert_allclose(seq.initial_joints, seq.gt_joints[0], atol=1e-12)
    rest = body.points(rest_pose(body))[0, body.standard_index].numpy()
    np.testing.assert_allclose(seq.initial_joints, rest, atol=1e-12)
    info = json.loads((clean / "synth.json").read_text())
    assert info["motion"] == "shoulder_abduction" and info["num_frames"] == 12


def test_projected_joints_fall_on_the_body(clean):
    seq = load_sequence(clean)
    labels = np.load(clean / "labels.npz")["labels"]
    assert labels.shape == (12, H, W)
    for i in range(seq.num_frames):
        uv = np.rint(project_cv2(seq, seq.gt_joints[i])).astype(int)
        assert np.all((uv >= 0) & (uv < [W, H])), i
        hit = labels[i, uv[:, 1], uv[:, 0]]
        assert np.all(hit != -1), (i, dict(zip(STANDARD_JOINTS, hit)))
        # the frame shows the person exactly where the labels say, the background elsewhere
        img = seq.frames[i]
        bg = labels[i] == -1
        assert np.array_equal(img[bg], seq.background[bg])
        assert np.mean(np.any(img[~bg] != seq.background[~bg], axis=-1)) > 0.9
    # the head joint lands on the head, the wrists on forearm or hand
    uv = np.rint(project_cv2(seq, seq.gt_joints[0])).astype(int)
    assert labels[0, uv[3, 1], uv[3, 0]] == PART_IDS["head"]
    assert labels[0, uv[8, 1], uv[8, 0]] in (PART_IDS["l_forearm"], PART_IDS["l_hand"])


def test_camera_faces_the_subject_and_frames_it(clean):
    seq = load_sequence(clean)
    c = seq.camera_dict
    R, t, K = np.asarray(c["R"]), np.asarray(c["t"]), np.asarray(c["K"])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    centre = -R.T @ t
    pelvis = seq.gt_joints[0, 0]
    assert centre[2] == pytest.approx(1.3)
    to_cam = (centre - pelvis)[:2] / np.linalg.norm((centre - pelvis)[:2])
    np.testing.assert_allclose(to_cam, [0.0, -1.0], atol=0.02)  # the subject faces -y
    assert 2.5 < np.linalg.norm((centre - pelvis)[:2]) < 4.5
    assert K[0, 2] == (W - 1) / 2 and K[1, 2] == (H - 1) / 2 and K[0, 0] == K[1, 1] > 0
    # the subject's left is on the image right (they face the camera)
    uv = project_cv2(seq, seq.gt_joints[0])
    assert uv[4, 0] > uv[5, 0]
    # the whole person fits: no body pixel on the image border in any frame
    labels = np.load(clean / "labels.npz")["labels"]
    border = np.concatenate(
        [labels[:, 0], labels[:, -1], labels[:, :, 0], labels[:, :, -1]], axis=1
    )
    assert np.all(border == -1)
    # and the person is not tiny: the figure spans over 60 % of the image height
    rows = np.flatnonzero((labels != -1).any(axis=(0, 2)))
    assert rows[-1] - rows[0] > 0.6 * H


def test_look_at_against_a_hand_built_rotation():
    R, t = look_at([0.0, -3.0, 1.2], [0.0, 0.0, 1.2])
    # the sequence format's example camera (3 m in front of the origin, 1.2 m high)
    np.testing.assert_allclose(R, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(t, [0.0, 1.2, 3.0], atol=1e-12)
    with pytest.raises(ValueError):
        look_at([0, 0, 0], [0, 0, 1])


def test_camera_azimuth_turns_the_camera_round_the_subject(tmp_path):
    kw = dict(frames=2, seed=2, progress=False, noise_sigma=0.0, width=160, height=120)
    front = load_sequence(render_sequence(tmp_path / "f", "elbow_flexion", **kw))
    side = load_sequence(render_sequence(tmp_path / "s", "elbow_flexion", camera_azimuth=90, **kw))
    pelvis = front.gt_joints[0, 0]
    np.testing.assert_allclose(side.gt_joints, front.gt_joints)  # the same subject and motion

    def to_camera(seq):
        R, t = np.asarray(seq.camera_dict["R"]), np.asarray(seq.camera_dict["t"])
        d = (-R.T @ t - pelvis)[:2]
        return d / np.linalg.norm(d)

    f, s = to_camera(front), to_camera(side)
    assert f @ s == pytest.approx(0.0, abs=0.03)  # a quarter turn round the subject
    assert f[0] * s[1] - f[1] * s[0] > 0  # anticlockwise seen from above: the subject's left
    # seen from its left side the subject's two shoulders nearly overlap in the image
    uv = project_cv2(side, side.gt_joints[0])
    uv_front = project_cv2(front, front.gt_joints[0])
    assert abs(uv[4, 0] - uv[5, 0]) < 0.3 * abs(uv_front[4, 0] - uv_front[5, 0])


def test_sizes_share_the_camera(tmp_path):
    kw = dict(frames=3, seed=2, progress=False, noise_sigma=0.0)
    a = load_sequence(render_sequence(tmp_path / "s", "waving", width=320, height=240, **kw))
    b = load_sequence(render_sequence(tmp_path / "l", "waving", width=640, height=480, **kw))
    ka, kb = np.asarray(a.camera_dict["K"]), np.asarray(b.camera_dict["K"])
    assert kb[0, 0] == pytest.approx(2 * ka[0, 0])
    assert kb[0, 2] + 0.5 == pytest.approx(2 * (ka[0, 2] + 0.5))
    np.testing.assert_allclose(a.camera_dict["R"], b.camera_dict["R"])
    np.testing.assert_allclose(a.gt_joints, b.gt_joints)
    small = cv2.resize(b.frames[1], (320, 240), interpolation=cv2.INTER_AREA)
    assert np.mean(np.abs(small.astype(float) - a.frames[1])) < 6.0


def test_determinism_noise_drift_and_blur(tmp_path):
    kw = dict(frames=4, progress=False, save_labels=True)
    p1 = render_sequence(tmp_path / "a", "arm_circles", seed=7, **kw)
    p2 = render_sequence(tmp_path / "b", "arm_circles", seed=7, **kw)
    p3 = render_sequence(tmp_path / "c", "arm_circles", seed=8, **kw)
    pb = render_sequence(tmp_path / "d", "arm_circles", seed=7, motion_blur=True, **kw)
    s1, s2, s3, sb = (load_sequence(p) for p in (p1, p2, p3, pb))
    for i in range(4):
        assert np.array_equal(s1.frames[i], s2.frames[i])
        assert not np.array_equal(s1.frames[i], s3.frames[i])
    np.testing.assert_array_equal(s1.gt_joints, s2.gt_joints)
    assert not np.allclose(s1.gt_joints, s3.gt_joints)  # secondary motion from the seed
    # sensor noise: background pixels scatter around the (drifting) empty scene
    labels = np.load(p1 / "labels.npz")["labels"]
    bg = labels[1] == -1
    diff = s1.frames[1][bg].astype(float) - s1.background[bg]
    assert 1.0 < diff.std() < 4.0
    # motion blur keeps the labels of the frame itself and changes the image
    np.testing.assert_array_equal(np.load(pb / "labels.npz")["labels"], labels)
    assert not np.array_equal(sb.frames[2], s1.frames[2])


def test_theta_input_and_errors(tmp_path):
    body = BodyModel(dtype=torch.float64)
    th = make_motion("head_turn", body, frames=6)
    p = render_sequence(tmp_path / "t", th, body, frames=3, progress=False, name="mine")
    seq = load_sequence(p)
    assert seq.num_frames == 3 and seq.name == "mine"
    with pytest.raises(ValueError, match="theta"):
        render_sequence(tmp_path / "u", th[:, :10], body, progress=False)
    with pytest.raises(FileExistsError):
        render_sequence(tmp_path / "t", th, body, frames=3, progress=False)
    with pytest.raises(KeyError):
        render_sequence(tmp_path / "v", "jumping", body, progress=False)


# ----------------------------------------------------------------------------- suite


@pytest.mark.shared_data
def test_write_suite_with_bvh(tmp_path):
    paths = write_suite(
        tmp_path / "suite",
        seed=1,
        exercises=["head_turn", "waving"],
        large_exercises=["waving"],
        frames=3,
        bvh_path=BVH,
        bvh_frames=4,
        progress=False,
    )
    names = [p.name for p in paths]
    assert names == [
        "head_turn_320x240",
        "waving_320x240",
        "waving_640x480",
        "bvh_cmu_131_01_320x240",
    ]
    for p in paths:
        load_sequence(p)
    bvh_seq = load_sequence(paths[-1])
    mocap = bvh_seq.load_npz("mocap.npz")
    assert np.abs(mocap["joints3d"] - bvh_seq.gt_joints).max() < 0.02  # retargeting residual
    suite = json.loads((tmp_path / "suite" / "suite.json").read_text())
    assert [s["name"] for s in suite["sequences"]] == names
    # same seed, same suite; the sequence seeds do not depend on which others are rendered
    again = write_suite(
        tmp_path / "again",
        seed=1,
        exercises=["waving"],
        large_exercises=[],
        frames=3,
        bvh_path=None,
        progress=False,
    )
    assert np.array_equal(load_sequence(again[0]).frames[2], load_sequence(paths[1]).frames[2])
    with pytest.raises(KeyError):
        write_suite(tmp_path / "x", exercises=["nope"], bvh_path=None)


@pytest.mark.shared_data
def test_find_bvh():
    assert find_bvh(None) is None
    assert find_bvh("auto") == BVH.resolve() or find_bvh("auto") == BVH
    with pytest.raises(FileNotFoundError):
        find_bvh("/nonexistent/clip.bvh")
    assert set(EXERCISES) >= {"waving", "head_turn"}


def test_default_sequence_created_once_under_a_race(tmp_path, monkeypatch):
    cache = tmp_path / "cache"
    results: list[Path] = []
    threads = [
        threading.Thread(target=lambda: results.append(default_sequence(cache))) for _ in range(2)
    ]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert len(results) == 2 and results[0] == results[1] == cache / default_key()
    assert [p.name for p in cache.iterdir()] == [default_key()]  # no temporary leftovers
    seq = load_sequence(results[0])
    assert seq.num_frames == 100 and seq.image_size == (320, 240)
    stamp = (results[0] / "sequence.json").stat().st_mtime_ns
    monkeypatch.setenv("EETORCH_CACHE", str(cache))
    assert default_sequence() == results[0]  # found through the environment, not rebuilt
    assert (results[0] / "sequence.json").stat().st_mtime_ns == stamp


def test_hydra_command_end_to_end(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(REPO))
    cmd = [
        sys.executable,
        "-m",
        "eetorch.synth",
        f"out={tmp_path / 'suite'}",
        "seed=3",
        "exercises=[trunk_rotation]",
        "large_exercises=[]",
        "frames=5",
        "bvh.path=null",
        "progress=false",
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    r = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    seq = load_sequence(tmp_path / "suite" / "trunk_rotation_320x240")
    assert seq.num_frames == 5
    assert (tmp_path / "run" / ".hydra" / "config.yaml").is_file()  # resolved config kept
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "suite"]  # nothing else
