"""A user's video without plate, calibration or start pose: eetorch.data.video and eetorch.session.init.

The figure is rendered by eetorch.synth (solid capsules, a different shape model from the
initialisation's) at a known camera, position and yaw; the initialisation must find them.
"""

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch

from eetorch.body.anthropometry import posture_joints
from eetorch.body.subject import fit_subject
from eetorch.data.video import VideoInputError, camera_from_config, open_frames
from eetorch.errors import ConfigError
from eetorch.joints import LR_SWAP, STANDARD_JOINTS
from eetorch.session.init import (
    InitConfig,
    InitialisationError,
    _pitch_matrix,
    face_the_camera,
    initialise,
    intrinsics_from_hfov,
    scene_camera,
    silhouette_init,
)
from eetorch.session.video import video_sequence
from eetorch.synth.figure import build_figure
from eetorch.synth.scene import default_materials, make_background
from eetorch.synth.suite import look_at, render_frames

W, H = 320, 240
PELVIS = STANDARD_JOINTS.index("pelvis")


def fit(joints):
    return fit_subject(joints, dtype=torch.float64)


def render(x, distance, yaw_deg, pitch_deg, *, height=1.70, hfov=60.0, cam_h=1.2, bg_seed=3):
    """Frames of a neutral-posture figure at pelvis ``(x[t], distance)``, ``yaw_deg`` from facing
    the camera, seen by the scene camera; returns ``(frames, background, camera, theta)``."""
    x = np.atleast_1d(np.asarray(x, dtype=np.float64))
    body, theta, _ = fit(posture_joints(height, "neutral"))
    th = theta.repeat(len(x), 1)
    i = body.dof_index(["root_tx", "root_ty", "root_yaw"])
    th[:, i[0]] += torch.as_tensor(x)
    th[:, i[1]] += distance
    th[:, i[2]] += math.radians(yaw_deg - 90.0)
    cam = scene_camera(intrinsics_from_hfov((W, H), hfov), (W, H), cam_h, pitch_deg)
    bg = make_background(W, H, seed=bg_seed)
    frames = [r.image for r in render_frames(build_figure(body, th), cam, bg, default_materials(0))]
    return frames, bg, cam, th


def write_video(path, frames, fps=25.0):
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (W, H))
    assert wr.isOpened()
    for f in frames:
        wr.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    wr.release()


@pytest.fixture(scope="module")
def walk(tmp_path_factory):
    """12 frames of the figure stepping sideways (so the temporal median is the empty scene)."""
    x = np.linspace(-0.2, 1.0, 12)
    frames, bg, cam, _ = render(x, 3.0, 10.0, -5.0)
    path = tmp_path_factory.mktemp("video") / "walk.mp4"
    write_video(path, frames)
    return {"path": path, "frames": frames, "x": x, "distance": 3.0, "yaw": 10.0, "pitch": -5.0}


# --------------------------------------------------------------------------------------
# The scene camera
# --------------------------------------------------------------------------------------


def test_intrinsics_from_hfov():
    K = intrinsics_from_hfov((640, 480), 60.0)
    f = K[0, 0]
    # rays at half the field of view land on the image's edges, pixel centres at integers:
    # the right edge of pixel 639 is x = 639.5, the left edge of pixel 0 is x = -0.5
    assert K[0, 2] + f * math.tan(math.radians(30.0)) == pytest.approx(639.5)
    assert K[0, 2] - f * math.tan(math.radians(30.0)) == pytest.approx(-0.5)
    assert (K[1, 1], K[0, 2], K[1, 2]) == (f, 319.5, 239.5)


@pytest.mark.parametrize("pitch", [-20.0, 0.0, 12.0])
def test_scene_camera_matches_look_at(pitch):
    cam = scene_camera(intrinsics_from_hfov((W, H), 50.0), (W, H), 1.3, pitch)
    eye = np.array([0.0, 0.0, 1.3])
    target = eye + [0.0, math.cos(math.radians(pitch)), math.sin(math.radians(pitch))]
    R, t = look_at(eye, target)
    np.testing.assert_allclose(cam.R.numpy(), R, atol=1e-12)
    np.testing.assert_allclose(cam.t.numpy(), t, atol=1e-12)
    np.testing.assert_allclose(cam.center.numpy(), eye, atol=1e-12)


def test_pitch_matrix_moves_points_into_the_level_camera():
    rng = np.random.default_rng(0)
    X = torch.as_tensor(rng.normal(size=(20, 3)) + [0.0, 4.0, 1.0])
    level = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, 0.0)
    for p in (-25.0, 7.0):
        pitched = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, p)
        M = _pitch_matrix(torch.tensor([math.radians(p)], dtype=torch.float64))[0]
        C = level.center
        moved = C + (X - C) @ M.T
        np.testing.assert_allclose(level.project(moved), pitched.project(X), atol=1e-9)


# --------------------------------------------------------------------------------------
# The initialisation recovers a known placement
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "x, distance, yaw, pitch", [(0.4, 3.2, 20.0, -8.0), (-0.3, 4.0, -30.0, 0.0)]
)
def test_silhouette_init_recovers_position(x, distance, yaw, pitch):
    frames, bg, cam, th = render([x], distance, yaw, pitch, height=1.70)
    level = scene_camera(cam.K.numpy(), (W, H), 1.2, 0.0)  # the pitch is not known
    res = silhouette_init(frames[0], bg, level, 1.70, fit, InitConfig())
    assert abs(res.lateral_m - x) < 0.10
    assert abs(res.distance_m / distance - 1.0) < 0.15
    # a left-right symmetric posture's silhouette at yaw -a is the mirror image of the one
    # at +a: the silhouette fixes the amount of turn, not its sign
    assert abs(abs(res.yaw_deg) - abs(yaw)) < 15.0
    assert abs(res.pitch_deg - pitch) < 3.0
    # the found world joints: pelvis on the found spot, at the table's height
    np.testing.assert_allclose(res.joints[PELVIS], [res.lateral_m, res.distance_m, 0.53 * 1.7])
    assert res.details["iou"] > 0.6
    assert res.reprojection_px < 0.05 * res.height_px


def test_second_person_farther_back():
    """The nearer person (the largest foreground blob) is the one placed."""
    from eetorch.synth.mocap_figure import merge_figures

    body, theta, _ = fit(posture_joints(1.70, "neutral"))
    i = body.dof_index(["root_tx", "root_ty", "root_yaw"])
    poses = []
    for x, d in ((0.5, 3.0), (-1.4, 6.0)):
        th = theta.clone()
        th[0, i] += torch.tensor([x, d, -math.pi / 2], dtype=th.dtype)
        poses.append(build_figure(body, th))
    cam = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, 0.0)
    bg = make_background(W, H, seed=5)
    img = next(render_frames(merge_figures(*poses), cam, bg, default_materials(0))).image
    res = initialise([img], InitConfig(), cam, 1.70, fit, background=bg)
    assert abs(res.lateral_m - 0.5) < 0.10
    assert abs(res.distance_m / 3.0 - 1.0) < 0.15


def test_video_sequence_median_background(walk):
    seq, init = video_sequence(
        walk["path"], {"hfov_deg": 60.0, "height": 1.2}, {"height": 1.70}, InitConfig(), fit
    )
    assert (seq.num_frames, seq.fps, seq.image_size) == (12, 25.0, (W, H))
    assert seq.background is None and seq.gt_joints is None and seq.name == "walk"
    assert abs(init.lateral_m - walk["x"][0]) < 0.10
    assert abs(init.distance_m / walk["distance"] - 1.0) < 0.15
    assert abs(abs(init.yaw_deg) - walk["yaw"]) < 15.0
    np.testing.assert_allclose(seq.initial_joints, init.joints)
    # the sequence's camera is the one with the found pitch
    assert seq.camera.center[2].item() == pytest.approx(1.2)
    summary = init.summary()
    assert summary["method"] == "silhouette" and summary["camera_source"] == "hfov"
    np.testing.assert_allclose(summary["camera"]["R"], seq.camera.R.numpy())
    json.dumps(summary)  # metrics.json-ready


def test_keypoint_init(walk):
    cam, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.2}, (W, H))
    res = initialise(walk["frames"], InitConfig(method="keypoints"), cam, 1.70, fit)
    assert res.method == "keypoints"
    assert abs(res.lateral_m - walk["x"][0]) < 0.15
    assert abs(res.distance_m / walk["distance"] - 1.0) < 0.2
    assert res.reprojection_px < 0.05 * res.height_px
    auto = initialise(walk["frames"], InitConfig(method="auto"), cam, 1.70, fit)
    assert auto.method == "keypoints"  # MediaPipe is installed here
    np.testing.assert_allclose(auto.joints, res.joints)


def test_keypoint_start_pitch_is_the_median_over_the_first_frames():
    """A first frame seen 13 deg steeper than the 11 after it (as a subject leaning in frame 0
    looks to the camera): frame 0 alone sets the pitch by its own trunk; the median over the
    first 12 frames is within a few degrees of what the 11 others give alone."""
    x = np.linspace(0.0, 0.3, 12)
    tilted, _, _, _ = render(x[:1], 3.0, 0.0, -18.0)
    level, _, _, _ = render(x[1:], 3.0, 0.0, -5.0)
    cam, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.2}, (W, H))

    def pitch(frames, n):
        res = initialise(frames, InitConfig(method="keypoints", pitch_frames=n), cam, 1.70, fit)
        return res.pitch_deg, res.details["pitch_source"]

    one, src1 = pitch(tilted + level, 1)
    many, src = pitch(tilted + level, 12)
    others, _ = pitch(level, 11)
    assert src1 == "trunk" and src == "trunk, median of 12 frames"
    assert abs(many - others) < 3.0, (many, others)
    assert abs(one - many) > 7.0, (one, many)


@pytest.mark.parametrize("yaw_deg", [0.0, 35.0, -70.0])
def test_face_the_camera_turns_a_back_view_into_the_front_view(yaw_deg):
    """A body facing the camera (yaw from facing it, one hand forward) and the same picture read
    as its back (reflected in depth through the pelvis, sides exchanged: what a detector that
    takes the front for the back places): the back view is turned into the body itself, the
    front view and a frame without joints are left alone, and the turned joints project where
    the back view's did, exactly for a distant camera (12 m: within 2.5 % of the person's
    height in the picture; at 3 m the upright trunk, in the reflection's plane, exactly)."""
    from scipy.spatial.transform import Rotation

    body = posture_joints(1.70, "neutral").copy()  # body frame: x forward, y left, z up
    body[STANDARD_JOINTS.index("r_wrist")] += [0.35, 0.0, 0.25]  # a hand forward
    rot = Rotation.from_euler("z", yaw_deg - 90.0, degrees=True).as_matrix()  # x -> -y: faces it
    C = np.array([0.0, 0.0, 1.2])  # the scene camera: at the origin, 1.2 m up, looking along +y
    cam = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, 0.0)
    for distance, tol, joints in ((12.0, 0.025, slice(None)), (3.0, 1e-9, slice(0, 4))):
        front = body @ rot.T + [0.2, distance, 0.0]
        P = front[PELVIS]
        a = (P - C) * [1.0, 1.0, 0.0]
        a /= np.linalg.norm(a)
        back = (front - 2.0 * ((front - P) @ a)[:, None] * a)[list(LR_SWAP)]
        nan = np.full_like(front, np.nan)
        out, turned = face_the_camera(np.stack([back, front, nan]), C)
        assert turned.tolist() == [True, False, False]
        np.testing.assert_allclose(out[0], front, atol=1e-12)
        np.testing.assert_allclose(out[1], front)
        assert np.isnan(out[2]).all()
        one, was = face_the_camera(back, C)
        assert bool(was) and one.shape == (10, 3)
        uv_back = cam.project(torch.as_tensor(back)).numpy()[list(LR_SWAP)]
        uv_out = cam.project(torch.as_tensor(out[0])).numpy()
        err = np.linalg.norm(uv_out - uv_back, axis=-1) / np.ptp(uv_out[:, 1])
        assert err[joints].max() < tol, (distance, err)


def test_facing_camera_leaves_a_start_facing_it_alone_and_is_checked(walk):
    """MediaPipe reads the walking figure facing the camera: facing=camera gives the same start
    as facing=any; a facing the config does not know is refused naming the setting."""
    cam, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.2}, (W, H))
    any_ = initialise(walk["frames"], InitConfig(method="keypoints"), cam, 1.70, fit)
    cam_ = initialise(
        walk["frames"], InitConfig(method="keypoints", facing="camera"), cam, 1.70, fit
    )
    assert abs(any_.yaw_deg) < 60.0 and not cam_.details["turned_to_face_camera"]
    np.testing.assert_allclose(cam_.joints, any_.joints)
    with pytest.raises(ConfigError, match="init_search.facing"):
        InitConfig(method="keypoints", facing="sideways")


def _standing_landmarks(cam, stature, x=0.3, y=3.0):
    """MediaPipe-like image landmarks ``(1, 33, 2)`` of a person standing at ``(x, y)``: heels
    on the floor (HEEL_HEIGHT), eyes at EYE_HEIGHT * stature, projected by ``cam``."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS as L
    from eetorch.session.init import EYE_HEIGHT, HEEL_HEIGHT

    pts = np.tile([x, y, 1.0], (33, 1))
    for name, dx in (("left_heel", 0.1), ("right_heel", -0.1)):
        pts[L.index(name)] = [x + dx, y, HEEL_HEIGHT]
    for name, dx in (("left_eye", 0.03), ("right_eye", -0.03)):
        pts[L.index(name)] = [x + dx, y, EYE_HEIGHT * stature]
    return cam.project(torch.as_tensor(pts)).numpy()[None]


@pytest.mark.parametrize(
    "pitch,height,x", [(-12.0, 1.6, 0.3), (3.0, 0.8, -0.6), (-25.0, 2.2, 0.9), (0.0, 1.2, 0.0)]
)
def test_floor_pitch_inverts_the_scene_camera(pitch, height, x):
    """The pitch at which the heels stand on the floor and the eyes are at eye height is the
    scene camera's own (its projection the reference), off-centre people included; unseen
    heels give NaN; the camera's height 0.2 m wrong at 3 m is 2-5 deg wrong (the cue's scale)."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS as L
    from eetorch.session.init import floor_pitch

    K = intrinsics_from_hfov((W, H), 60.0)
    cam = scene_camera(K, (W, H), height, pitch)
    uv = _standing_landmarks(cam, 1.7, x=x)
    vis = np.ones((1, 33))
    np.testing.assert_allclose(floor_pitch(uv, vis, K, height, 1.7), [pitch], atol=1e-3)
    off = floor_pitch(uv, vis, K, height + 0.2, 1.7)[0] - pitch
    assert 2.0 < abs(off) < 5.0, off
    vis[0, L.index("left_heel")] = 0.2
    assert np.isnan(floor_pitch(uv, vis, K, height, 1.7)).all()


def test_standing_straightness_tells_standing_from_seated():
    """The heel-to-eye chain of world landmarks: a person standing straight reads 1 (to 1e-12),
    seated (thighs level, shanks vertical) well under STANDING_STRAIGHTNESS, and floor_pitch
    reads no pitch from the seated frame."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS as L
    from eetorch.session.init import STANDING_STRAIGHTNESS, floor_pitch, standing_straightness

    def person(seated):
        W = np.zeros((33, 3))
        for side, x in (("left", 0.1), ("right", -0.1)):
            knee = [x, -0.45, 0.5] if seated else [x, 0.0, 0.5]
            ankle = [x, -0.45, 0.08] if seated else [x, 0.0, 0.08]
            heel = [x, -0.40, 0.0] if seated else [x, 0.0, 0.0]
            for n, q in (("heel", heel), ("ankle", ankle), ("knee", knee), ("hip", [x, 0, 0.9] if not seated else [x, 0, 0.5]),
                         ("shoulder", [x, 0, 1.45] if not seated else [x, 0, 1.05]),
                         ("eye", [x, 0, 1.6] if not seated else [x, 0, 1.2])):  # fmt: skip
                W[L.index(f"{side}_{n}")] = q
        return W

    s = standing_straightness(np.stack([person(False), person(True)]))
    np.testing.assert_allclose(s[0], 1.0, atol=1e-12)
    assert s[1] < STANDING_STRAIGHTNESS - 0.1, s
    K = intrinsics_from_hfov((W, H), 60.0)
    cam = scene_camera(K, (W, H), 1.2, -10.0)
    uv = np.concatenate([_standing_landmarks(cam, 1.7)] * 2)
    got = floor_pitch(uv, np.ones((2, 33)), K, 1.2, 1.7,
                      landmarks_world=np.stack([person(False), person(True)]))  # fmt: skip
    assert abs(got[0] + 10.0) < 1e-3 and np.isnan(got[1])


def test_keypoint_start_pitch_from_the_floor():
    """init_search.pitch_from=floor on a rendered figure standing 3 m away, the camera 1.6 m
    high looking down 15 deg: the pitch from the heels and eyes, said as such; a config that
    names another source is refused naming the key."""
    from eetorch.errors import ConfigError

    frames, _, cam, _ = render(np.zeros(3), 3.0, 0.0, -15.0, cam_h=1.6)
    guess, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.6}, (W, H))
    res = initialise(frames, InitConfig(method="keypoints", pitch_frames=3, pitch_from="floor"),
                     guess, 1.70, fit)  # fmt: skip
    assert res.details["pitch_source"].startswith("floor: the heels and eyes of 3 standing frames")
    assert abs(res.pitch_deg + 15.0) < 4.0, res.pitch_deg
    with pytest.raises(ConfigError, match="init_search.pitch_from"):
        InitConfig(pitch_from="ceiling")


# --------------------------------------------------------------------------------------
# Refusals and bad input
# --------------------------------------------------------------------------------------


def test_empty_scene_is_refused():
    bg = make_background(W, H, seed=3)
    cam = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, 0.0)
    with pytest.raises(InitialisationError, match=r"clip\.mp4: no person found in frame 0"):
        initialise([bg.copy()], InitConfig(), cam, 1.70, fit, background=bg, where="clip.mp4")


def test_empty_scene_is_refused_by_the_keypoint_start_too():
    bg = make_background(W, H, seed=3)
    cam = scene_camera(intrinsics_from_hfov((W, H), 60.0), (W, H), 1.2, 0.0)
    with pytest.raises(InitialisationError, match=r"clip\.mp4: no person found .* MediaPipe"):
        initialise([bg.copy()], InitConfig(method="auto"), cam, 1.70, fit, where="clip.mp4")


def test_tiny_person_is_refused():
    frames, bg, cam, _ = render([0.0], 22.0, 0.0, 0.0)  # about 22 px tall
    with pytest.raises(InitialisationError, match=r"px tall in frame 0.*too small"):
        initialise(frames, InitConfig(), cam, 1.70, fit, background=bg, where="far.mp4")


def test_wrong_posture_is_refused():
    """A T-pose search on a figure with hanging arms fits worse than the threshold allows."""
    frames, bg, cam, _ = render([0.0], 3.0, 0.0, 0.0)
    strict = InitConfig(method="tpose", min_iou=0.95)
    with pytest.raises(InitialisationError, match="overlap"):
        initialise(frames, strict, cam, 1.70, fit, background=bg, where="v.mp4")


def test_open_frames_folder_and_errors(tmp_path, walk):
    folder = tmp_path / "frames"
    folder.mkdir()
    for i, f in enumerate(walk["frames"][:4]):
        cv2.imwrite(str(folder / f"img_{i:03d}.png"), cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    src, fps = open_frames(folder)
    assert (len(src), fps, src.image_size) == (4, 25.0, (W, H))
    np.testing.assert_array_equal(src[2], walk["frames"][2])
    assert open_frames(folder, fps=12.5)[1] == 12.5
    with pytest.raises(VideoInputError, match="no such video file"):
        open_frames(tmp_path / "missing.mp4")
    (tmp_path / "empty").mkdir()
    with pytest.raises(VideoInputError, match="no image files"):
        open_frames(tmp_path / "empty")
    with pytest.raises(VideoInputError, match="cannot open"):
        bad = tmp_path / "bad.mp4"
        bad.write_bytes(b"not a video")
        open_frames(bad)


def test_camera_from_calibration_file(tmp_path):
    K = np.array([[410.0, 0.0, 161.0], [0.0, 412.0, 118.0], [0.0, 0.0, 1.0]])
    dist = np.array([[-0.1, 0.02, 0.001, -0.002, 0.0]])
    path = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", dist)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.release()
    cam, source = camera_from_config({"file": str(path), "height": 1.5, "pitch_deg": -10}, (W, H))
    assert source == "file"
    np.testing.assert_allclose(cam.K.numpy(), K)
    np.testing.assert_allclose(cam.dist.numpy(), dist[0])
    # placed by the scene assumption, not by the file
    np.testing.assert_allclose(cam.center.numpy(), [0.0, 0.0, 1.5], atol=1e-12)
    assert cam.R[2, 2].item() == pytest.approx(math.sin(math.radians(-10.0)))


# --------------------------------------------------------------------------------------
# End to end, as a user runs it
# --------------------------------------------------------------------------------------


def test_run_video_end_to_end(tmp_path, walk):
    """``camera=FILE`` (short for ``camera.file=FILE``): the walk's own 60-degree intrinsics;
    ``init=neutral``: the silhouette start (the default, ``auto``, takes MediaPipe's)."""
    calib = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", intrinsics_from_hfov((W, H), 60.0))
    fs.release()
    out = tmp_path / "run"
    cmd = [
        sys.executable, "-m", "eetorch.run", f"video={walk['path']}", f"camera={calib}",
        "init=neutral", "sequence.max_frames=5", "outputs.video=false", "outputs.plots=false",
        "outputs.progress=false", f"hydra.run.dir={out}",
    ]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with np.load(out / "poses.npz") as z:
        joints = z["joints3d"]
    assert joints.shape == (5, 10, 3) and np.isfinite(joints).all()
    m = json.loads((out / "metrics.json").read_text())
    assert m["mpjpe_mm"] is None and m["mpjpe_2d_px"] is None and m["lost_frames"] is None
    assert m["background"] == "median" and m["sequence"] == "walk"
    assert m["init"]["method"] == "silhouette" and m["init"]["reprojection_px"] >= 0
    assert m["init"]["camera_source"] == "file"
    np.testing.assert_allclose(m["init"]["camera"]["K"], intrinsics_from_hfov((W, H), 60.0))
    assert abs(joints[0, PELVIS, 1] - walk["distance"]) < 0.15 * walk["distance"]
    assert (out / "angles.npz").is_file()


def test_shoulder_width_of_the_keypoint_start_is_the_models(walk):
    """``init_search.shoulder_width``: the keypoint start's body has its shoulder joints that
    far apart (fraction of the height, within the IK's fit); the default is Winter's;
    out-of-range and non-numeric values are refused naming the setting."""
    cam, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.2}, (W, H))
    i = STANDARD_JOINTS.index
    for sw in (None, 0.21):
        init = initialise(walk["frames"], InitConfig(method="keypoints", shoulder_width=sw), cam,
                          1.70, fit)  # fmt: skip
        width = np.linalg.norm(init.joints[i("l_shoulder")] - init.joints[i("r_shoulder")])
        assert width == pytest.approx((0.259 if sw is None else sw) * 1.70, abs=0.01)
    for bad in (0.05, "wide", True):
        with pytest.raises(ConfigError, match="init_search.shoulder_width"):
            InitConfig(method="keypoints", shoulder_width=bad)


def test_keypoint_start_distance_is_the_median_over_the_first_frames():
    """A first frame 4 m away and the 11 after it 3 m away (a first detection that places the
    body far, as MediaPipe's unsettled first frame of a video may): frame 0 alone starts near
    4 m, the median over the first 12 frames near 3 m, on frame 0's ray (the pelvis projects
    where frame 0's start's does); a distance_frames below 1 is refused naming the setting."""
    far, _, _, _ = render([0.2], 4.0, 0.0, -5.0)
    near, _, _, _ = render(np.full(11, 0.2), 3.0, 0.0, -5.0)
    cam, _ = camera_from_config({"hfov_deg": 60.0, "height": 1.2}, (W, H))

    def start(n):
        cfg = InitConfig(method="keypoints", distance_frames=n)
        return initialise(far + near, cfg, cam, 1.70, fit)

    one, many = start(1), start(12)
    assert one.details["distance_source"] == "frame 0"
    assert many.details["distance_source"].startswith("median of 12 frames")
    assert abs(one.distance_m - 4.0) < 0.4, one.distance_m
    assert abs(many.distance_m - 3.0) < 0.3, many.distance_m
    uv = [r.camera.project(torch.as_tensor(r.joints[PELVIS])).numpy() for r in (one, many)]
    assert np.linalg.norm(uv[0] - uv[1]) < 0.02 * one.height_px
    # a moved start that no longer fits frame 0 (init_search.max_error) keeps frame 0's distance
    strict = InitConfig(method="keypoints", distance_frames=12, max_error=1.0)
    from eetorch.session.init import keypoint_init

    kept = keypoint_init(far + near, cam, 1.70, fit, distance_frames=12, max_error=1e-4)
    assert kept.details["distance_source"].startswith("frame 0 (the median")
    assert kept.distance_m == pytest.approx(one.distance_m, abs=1e-6)
    assert initialise(far + near, strict, cam, 1.70, fit).distance_m == pytest.approx(
        many.distance_m
    )
    with pytest.raises(ConfigError, match="init_search.distance_frames"):
        InitConfig(method="keypoints", distance_frames=0)
