"""Lab data-set converters (eetorch.convert): Pose2Sim trials and C3D captures.

Every test builds its own small data set: a subject whose joints move along a known path in
a z-up world, videos drawn with OpenCV's VideoWriter (a white dot where cv2.projectPoints
puts each standard joint), the 3-D keypoints as Pose2Sim writes them (a y-up TRC) or as a
C3D through ezc3d, the cameras as a Pose2Sim TOML or an OpenCV YAML. After conversion, the
ground truth reprojected through the converted camera must land within 1 px of the dots
found in the converted frames, and the frames must pair with the right 3-D samples.
"""

from __future__ import annotations

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest
import torch
from test_calibration import write_pose2sim_toml

from eetorch.convert import (
    TRC_TO_CALIBRATION,
    align_to_frames,
    convert_c3d,
    convert_pose2sim,
    detect_keypoint_set,
    read_trc,
    up_rotation,
)
from eetorch.convert.cli import main as cli_main
from eetorch.data import STANDARD_JOINTS, load_sequence
from eetorch.errors import InputError

W, H = 320, 240
VIDEO_FPS = 10.0
N_FRAMES = 20
K = np.array([[400.0, 0.0, 160.0], [0.0, 400.0, 120.0], [0.0, 0.0, 1.0]])
I3 = np.eye(3)


def _look_at(centre, target):
    """OpenCV world-to-camera ``(rvec, t)`` of a camera at ``centre`` looking at ``target``
    (z-up world, image y down)."""
    f = np.asarray(target, float) - centre
    f /= np.linalg.norm(f)
    r = np.cross(f, [0.0, 0.0, 1.0])
    r /= np.linalg.norm(r)
    d = np.cross(f, r)
    R = np.stack([r, d, f])
    return cv2.Rodrigues(R)[0].ravel(), -R @ centre


CAMS = {  # name -> (rvec, t, dist): 3 m in front, and 30 degrees round, of the path's middle
    "cam_01": (*_look_at(np.array([0.0, -3.0, 1.3]), [0.0, 0.0, 1.25]), np.array([-0.05, 0.01, 0.0, 0.0])),
    "cam_02": (*_look_at(np.array([1.5, -2.6, 1.5]), [0.0, 0.0, 1.2]), np.zeros(4)),
}  # fmt: skip


def markers_at(t: float) -> dict[str, np.ndarray]:
    """HALPE_26 keypoints as Pose2Sim's skeleton keeps them (no eyes or ears), z-up world,
    metres, at time ``t`` seconds: the subject walks along +x and raises the left arm."""
    x = -0.35 + 0.3 * t
    lift = 0.12 * t
    p = {
        "Hip": [x, 0.0, 1.0], "RHip": [x - 0.1, 0.0, 1.0], "LHip": [x + 0.1, 0.0, 1.0],
        "RKnee": [x - 0.1, 0.0, 0.55], "LKnee": [x + 0.1, 0.0, 0.55],
        "RAnkle": [x - 0.1, 0.0, 0.1], "LAnkle": [x + 0.1, 0.0, 0.1],
        "RBigToe": [x - 0.1, -0.15, 0.02], "LBigToe": [x + 0.1, -0.15, 0.02],
        "RSmallToe": [x - 0.14, -0.12, 0.02], "LSmallToe": [x + 0.14, -0.12, 0.02],
        "RHeel": [x - 0.1, 0.05, 0.02], "LHeel": [x + 0.1, 0.05, 0.02],
        "Neck": [x, 0.0, 1.45], "Head": [x, 0.0, 1.75], "Nose": [x, -0.1, 1.62],
        "RShoulder": [x - 0.18, 0.0, 1.45], "LShoulder": [x + 0.18, 0.0, 1.45],
        "RElbow": [x - 0.24, 0.0, 1.17], "LElbow": [x + 0.24 + lift, 0.0, 1.17 + lift],
        "RWrist": [x - 0.26, -0.05, 0.92], "LWrist": [x + 0.28 + 2 * lift, -0.05, 0.92 + 2 * lift],
    }  # fmt: skip
    return {k: np.asarray(v, dtype=float) for k, v in p.items()}


def standard_at(t: float) -> np.ndarray:
    """The ten standard joints ``(10, 3)`` the documented HALPE_26 mapping gives (Pose2Sim's
    HALPE_26 has no ears: neck = mid(mid-shoulders, Nose), head = mid(Head, Nose))."""
    m = markers_at(t)
    mid_sh = (m["LShoulder"] + m["RShoulder"]) / 2
    j = {
        "pelvis": (m["LHip"] + m["RHip"]) / 2,
        "thorax": mid_sh,
        "neck": (mid_sh + m["Nose"]) / 2,
        "head": (m["Head"] + m["Nose"]) / 2,
        "l_shoulder": m["LShoulder"], "r_shoulder": m["RShoulder"],
        "l_elbow": m["LElbow"], "r_elbow": m["RElbow"],
        "l_wrist": m["LWrist"], "r_wrist": m["RWrist"],
    }  # fmt: skip
    return np.stack([j[n] for n in STANDARD_JOINTS])


def project(X, cam, Q=I3):
    """cv2.projectPoints of z-up world points through camera ``cam`` of :data:`CAMS` (after
    the world is turned by ``Q``: points ``Q X``, cameras ``R Q^T``)."""
    rvec, t, dist = CAMS[cam]
    R = cv2.Rodrigues(rvec)[0] @ Q.T
    uv, _ = cv2.projectPoints(
        (np.asarray(X) @ Q.T).reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t, K, dist
    )
    return uv.reshape(-1, 2)


def write_dot_video(path, cam, fps=VIDEO_FPS, n=N_FRAMES):
    """An mp4 with a white dot where each standard joint projects at ``i / fps``."""
    return write_dots(path, [project(standard_at(i / fps), cam) for i in range(n)], (W, H), fps)


def write_dots(path, uv_frames, size, fps):
    """An mp4 of ``size`` (w, h): frame ``i`` has a white dot (radius 3 px, anti-aliased, at
    1/16 px) at each point of ``uv_frames[i]`` ``(J, 2)``."""
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, tuple(size))
    assert vw.isOpened()
    for uv in uv_frames:
        img = np.zeros((size[1], size[0], 3), np.uint8)
        for u, v in uv:
            cv2.circle(
                img, (round(u * 16), round(v * 16)), 3 * 16, (255, 255, 255), -1, cv2.LINE_AA, 4
            )
        vw.write(img)
    vw.release()
    return path


def dot_centres(img: np.ndarray, near: np.ndarray, r: int = 5) -> np.ndarray:
    """Intensity-weighted centroid of the dot within ``r`` px of each point ``(J, 2)``."""
    g = img.astype(float).mean(axis=2)
    out = []
    for u, v in near:
        u0, v0 = int(round(u)), int(round(v))
        win = g[v0 - r : v0 + r + 1, u0 - r : u0 + r + 1]
        win = np.where(win > 40, win, 0.0)
        vv, uu = np.mgrid[v0 - r : v0 + r + 1, u0 - r : u0 + r + 1]
        out.append([(win * uu).sum() / win.sum(), (win * vv).sum() / win.sum()])
    return np.asarray(out)


def worst_dot_error(seq_dir, want) -> float:
    """Worst distance (px) between the converted ground truth, projected through the
    converted camera, and the dots found in the converted frames.

    ``want(v)`` gives ``(10, 2)``: where the dots of video frame ``v`` were drawn (the windows
    searched); sequence frame ``i`` is video frame ``first_video_frame + i * every`` of
    ``source.json``. A wrong axis, unit or frame makes the projection miss its dot.
    """
    src = json.loads((seq_dir / "source.json").read_text())
    first, every = src["first_video_frame"], src.get("every", 1)
    seq = load_sequence(seq_dir)
    worst = 0.0
    for i in range(len(seq)):
        gt = seq.gt_joints[i]
        ok = np.all(np.isfinite(gt), axis=1)
        if not ok.any():
            continue
        ours = seq.camera.project(torch.as_tensor(gt[ok])).numpy()
        dots = dot_centres(seq.frames[i], np.asarray(want(first + i * every))[ok])
        err = np.abs(ours - dots).max()
        worst = max(worst, float(err) if np.isfinite(err) else np.inf)
    seq.close()
    return worst


def write_trc_file(
    path, times, frames, units="m", Q=I3, drop=(), orig_start=None, pose_times=None,
    people=((0.0, 0.0, 0.0),), naming="blocks",
):  # fmt: skip
    """The TRC as Pose2Sim's ``make_trc`` writes it: y-up (``zup2yup``: (X, Y, Z) = (y, z, x)
    of the calibration world), tab-separated, ``drop``: (sample, marker) pairs left empty;
    ``orig_start``: the header's OrigDataStartFrame (default the first frame), ``pose_times``:
    the times the subject's pose is taken at (default ``times``); ``people``: one z-up world
    offset of the subject per person in the file, their markers one block after the other
    (``naming="blocks"``, the same names repeated) or named ``P1_Nose`` ... (``"prefix"``)."""
    pose_times = times if pose_times is None else pose_times
    orig_start = frames[0] if orig_start is None else orig_start
    base = list(markers_at(0.0))
    if len(people) == 1 or naming == "blocks":
        names = base * len(people)
    else:
        names = [f"P{i + 1}_{n}" for i in range(len(people)) for n in base]
    scale = {"m": 1.0, "mm": 1000.0}[units]
    lines = [
        f"PathFileType\t4\t(X/Y/Z)\t{path.name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
        f"{1 / np.diff(times)[0]:g}\t30\t{len(times)}\t{len(names)}\t{units}\t30\t{orig_start}\t{len(times)}",
        "Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t\t",
        "\t\t" + "\t".join(f"X{i + 1}\tY{i + 1}\tZ{i + 1}" for i in range(len(names))) + "\t",
    ]
    for k, (f, t) in enumerate(zip(frames, times)):
        m = markers_at(pose_times[k])
        vals = []
        for off in people:
            for name in base:
                x, y, z = Q @ (m[name] + np.asarray(off))  # the calibration world
                xyz = ["", "", ""] if (k, name) in drop else [f"{c * scale:.9f}" for c in (y, z, x)]
                vals += xyz
        lines.append("\t".join([str(f), f"{t:.6f}", *vals]))
    path.write_text("\n".join(lines) + "\n")
    return path


def make_trial(
    root, trc_rate=VIDEO_FPS, t0=0.0, t1=(N_FRAMES - 1) / VIDEO_FPS, units="m", Q=I3, drop=()
):
    """A Pose2Sim session ``root/S00/`` with one trial; returns the trial folder."""
    session = root / "S00_Session"
    (session / "calibration").mkdir(parents=True)
    cams = []
    for name, (rvec, t, dist) in CAMS.items():
        R = cv2.Rodrigues(rvec)[0] @ Q.T
        cams.append((name, (W, H), K, dist, cv2.Rodrigues(R)[0].ravel(), t))
    write_pose2sim_toml(session / "calibration" / "Calib_scene.toml", cams)
    trial = session / "S00_P00" / "S00_P00_T01_Walk"
    (trial / "videos").mkdir(parents=True)
    (trial / "pose-3d").mkdir()
    for cam in CAMS:
        write_dot_video(trial / "videos" / f"{cam.replace('_', '')}.mp4", cam)
    k0, k1 = round(t0 * trc_rate), round(t1 * trc_rate)
    frames = np.arange(k0, k1 + 1)
    write_trc_file(
        trial / "pose-3d" / f"Walk_{k0}-{k1}.trc", frames / trc_rate, frames, units, Q, drop
    )
    return trial


def _check_reprojection(seq, cam, first_frame):
    """Ground truth through the converted camera vs the test's projections and the dots."""
    gt = seq.gt_joints
    worst_dot = 0.0
    for i in range(len(seq)):
        if not np.all(np.isfinite(gt[i])):
            continue
        ours = seq.camera.project(torch.as_tensor(gt[i])).numpy()
        want = project(standard_at((first_frame + i) / VIDEO_FPS), cam)
        assert np.abs(ours - want).max() < 1e-3, (i, ours, want)
        dots = dot_centres(seq.frames[i], want)
        worst_dot = max(worst_dot, float(np.abs(ours - dots).max()))
    assert worst_dot < 1.0, worst_dot
    return worst_dot


def test_pose2sim_trial_one_sequence_per_camera_reprojects_onto_the_dots(tmp_path):
    trial = make_trial(tmp_path, units="mm")
    out = tmp_path / "out"
    written = convert_pose2sim(trial, out)
    assert [p.name for p in written] == ["S00_P00_T01_Walk_cam01", "S00_P00_T01_Walk_cam02"]
    for p, cam in zip(written, CAMS):
        seq = load_sequence(p)
        assert len(seq) == N_FRAMES and seq.fps == VIDEO_FPS and seq.image_size == (W, H)
        np.testing.assert_allclose(seq.initial_joints, standard_at(0.0), atol=1e-6)
        np.testing.assert_allclose(seq.gt_joints, np.stack([standard_at(i / VIDEO_FPS) for i in range(N_FRAMES)]), atol=1e-6)  # fmt: skip
        _check_reprojection(seq, cam, 0)
        src = json.loads((p / "source.json").read_text())
        assert src["keypoint_set"] == "HALPE_26" and src["up"] == "z" and src["camera"] == cam
        assert src["mapping"]["head"] == {"Head": 0.5, "Nose": 0.5}
        seq.close()
    from eetorch.sweep import sequence_tags

    tags = sequence_tags(written[1])
    assert tags["camera"] == "cam02" and tags["trial"] == "S00_P00_T01_Walk"
    assert tags["keypoint_set"] == "HALPE_26" and tags["converter"] == "pose2sim"


def test_trc_axes_are_pose2sims_zup2yup_inverse(tmp_path):
    p = write_trc_file(tmp_path / "a.trc", np.array([0.0, 0.1]), np.array([0, 1]), "mm")
    trc = read_trc(p)
    assert trc.units == "mm" and trc.rate == pytest.approx(10.0)
    assert trc.marker_names[:3] == ("Hip", "RHip", "LHip")
    lw = trc.marker_names.index("LWrist")
    X = trc.positions[1, lw]
    want = markers_at(0.1)["LWrist"]
    np.testing.assert_allclose(X, [want[1], want[2], want[0]], atol=1e-9)  # y-up in the file
    np.testing.assert_allclose(TRC_TO_CALIBRATION @ X, want, atol=1e-9)
    assert np.isclose(np.linalg.det(TRC_TO_CALIBRATION), 1.0)


def test_different_rates_aligned_by_time_nan_without_3d(tmp_path):
    # 3-D at 5 Hz from 0.4 s to 1.6 s, video at 10 fps for 2 s: the sequence starts at video
    # frame 4 (the first with 3-D); every other frame has 3-D, none after 1.6 s
    trial = make_trial(tmp_path, trc_rate=5.0, t0=0.4, t1=1.6, drop={(3, "RElbow")})
    (p, _) = convert_pose2sim(trial, tmp_path / "out")
    seq = load_sequence(p)
    assert len(seq) == N_FRAMES - 4
    have = np.all(np.isfinite(seq.gt_joints), axis=2)  # (T, 10)
    want = np.zeros((len(seq), 10), bool)
    want[0:13:2] = True
    want[6, STANDARD_JOINTS.index("r_elbow")] = False  # sample 3 (1.0 s) lost its RElbow
    np.testing.assert_array_equal(have, want)
    _check_reprojection(seq, "cam_01", first_frame=4)
    src = json.loads((p / "source.json").read_text())
    assert src["first_video_frame"] == 4 and src["sample_of_frame"][:3] == [0, -1, 1]


@pytest.mark.parametrize("lab_up", ["y", "-x"])
def test_lab_not_z_up_is_rotated_and_still_reprojects(tmp_path, lab_up):
    # the calibration world of the lab has its up axis along lab_up: points and cameras
    # are in that frame; auto-detection must rotate both to z-up
    Q = up_rotation(lab_up).T  # z-up world -> lab
    trial = make_trial(tmp_path, Q=Q)
    written = convert_pose2sim(trial, tmp_path / "out", cameras=["cam02"])
    seq = load_sequence(written[0])
    src = json.loads((written[0] / "source.json").read_text())
    assert src["up"] == lab_up
    np.testing.assert_allclose(seq.gt_joints[0], standard_at(0.0), atol=1e-6)  # back in z-up
    _check_reprojection(seq, "cam_02", 0)


def test_align_to_frames_against_a_plain_loop():
    rng = np.random.default_rng(3)
    st = np.sort(rng.uniform(0, 2, 23))
    vals = rng.normal(size=(23, 2))
    ft = np.arange(30) / 15.0
    got, idx = align_to_frames(st, vals, ft, 0.5 / 15.0)
    for i, t in enumerate(ft):
        k = int(np.argmin(np.abs(st - t)))
        if abs(st[k] - t) <= 0.5 / 15.0:
            assert idx[i] == k and np.array_equal(got[i], vals[k])
        else:
            assert idx[i] == -1 and np.all(np.isnan(got[i]))


def test_keypoint_sets_detected_from_marker_names():
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS

    assert detect_keypoint_set(list(markers_at(0.0))) == "HALPE_26"
    coco = ["Nose", "LEye", "REye", "LEar", "REar", "LShoulder", "RShoulder", "LElbow",
            "RElbow", "LWrist", "RWrist", "LHip", "RHip", "LKnee", "RKnee", "LAnkle", "RAnkle"]  # fmt: skip
    assert detect_keypoint_set(coco) == "COCO_17"
    body25 = ["CHip", "RHip", "RKnee", "RAnkle", "RBigToe", "RSmallToe", "RHeel", "LHip",
              "LKnee", "LAnkle", "LBigToe", "LSmallToe", "LHeel", "Neck", "Nose",
              "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist"]  # fmt: skip
    assert detect_keypoint_set(body25) == "BODY_25"
    assert detect_keypoint_set(list(MEDIAPIPE_LANDMARKS)) == "BLAZEPOSE_33"
    with pytest.raises(InputError, match="fit none of the keypoint sets"):
        detect_keypoint_set(["Nose", "LShoulder"])


# ----------------------------------------------------------------------------- C3D


def _c3d_markers(t):
    """Two markers per standard joint, 4 cm either side of it: their mean is the joint."""
    J = standard_at(t)
    off = np.array([0.04, 0.0, 0.0])
    return {
        f"{n}_{s}": J[k] + sg * off
        for k, n in enumerate(STANDARD_JOINTS)
        for s, sg in (("A", 1), ("B", -1))
    }


def write_c3d(path, rate, n, units="mm", Q=I3, invalid=()):
    """A C3D through ezc3d; ``invalid``: (sample, marker) pairs with residual -1."""
    import ezc3d

    names = list(_c3d_markers(0.0))
    scale = {"mm": 1000.0, "m": 1.0}[units]
    pts = np.ones((4, len(names), n))
    for k in range(n):
        m = _c3d_markers(k / rate)
        pts[:3, :, k] = np.stack([Q @ m[nm] for nm in names], axis=1) * scale
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = np.array([float(rate)])
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(names)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    c["data"]["points"] = pts
    res = np.zeros((1, len(names), n))
    for k, name in invalid:
        res[0, names.index(name), k] = -1.0
    c["data"]["meta_points"] = {"residuals": res}
    c.write(str(path))
    return path


def write_opencv_calibration(path, cam, Q=I3):
    rvec, t, dist = CAMS[cam]
    R = cv2.Rodrigues(rvec)[0] @ Q.T
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", W)
    fs.write("image_height", H)
    fs.write("camera_matrix", K)
    fs.write("distortion_coefficients", np.r_[dist, 0.0].reshape(5, 1))
    fs.write("rvec", cv2.Rodrigues(R)[0])
    fs.write("tvec", t.reshape(3, 1))
    fs.release()
    return path


def _c3d_case(tmp_path, rate=50.0, lab_up="z"):
    Q = up_rotation(lab_up).T
    c3d = write_c3d(tmp_path / "walk.c3d", rate, int(2.0 * rate), Q=Q, invalid=[(5, "l_wrist_A")])
    mapping = tmp_path / "markers.yaml"
    mapping.write_text("".join(f"{n}: [{n}_A, {n}_B]\n" for n in STANDARD_JOINTS))
    video = write_dot_video(tmp_path / "cam1.mp4", "cam_01")
    calib = write_opencv_calibration(tmp_path / "cam1.yml", "cam_01", Q=Q)
    return c3d, mapping, video, calib


@pytest.mark.parametrize("lab_up", ["z", "y"])
def test_c3d_with_mapping_reprojects_onto_the_dots(tmp_path, lab_up):
    c3d, mapping, video, calib = _c3d_case(tmp_path, lab_up=lab_up)
    out = convert_c3d(c3d, tmp_path / "seq", mapping=mapping, video=video, calibration=calib)
    seq = load_sequence(out)
    assert len(seq) == N_FRAMES and seq.name == "seq"
    want = np.stack([standard_at(i / VIDEO_FPS) for i in range(N_FRAMES)])
    want[1, STANDARD_JOINTS.index("l_wrist")] = np.nan  # sample 5 (frame 1): a marker invalid
    np.testing.assert_allclose(seq.gt_joints, want, atol=1e-4)
    _check_reprojection(seq, "cam_01", 0)
    src = json.loads((out / "source.json").read_text())
    assert src["units"] == "mm" and src["up"] == lab_up and src["sample_of_frame"][:3] == [0, 5, 10]


def test_c3d_cli_and_bad_inputs_print_one_line(tmp_path, capsys):
    c3d, mapping, video, calib = _c3d_case(tmp_path, rate=20.0)
    args = ["c3d", str(c3d), str(tmp_path / "seq"), "--mapping", str(mapping), "--video",
            str(video), "--calibration", str(calib), "--max-frames", "5", "--frames", "png"]  # fmt: skip
    assert cli_main(args) == 0
    seq = load_sequence(tmp_path / "seq")
    assert len(seq) == 5 and (tmp_path / "seq" / "frames" / "000004.png").is_file()
    capsys.readouterr()
    assert cli_main(args) == 2  # exists already
    assert "already holds a sequence" in capsys.readouterr().err
    bad = tmp_path / "bad.yaml"
    bad.write_text("".join(f"{n}: [{n}_A]\n" for n in STANDARD_JOINTS if n != "neck"))
    assert cli_main([*args[:4], str(bad), *args[5:], "--overwrite"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.yaml: missing joint(s) neck" in err
    bad.write_text("".join(f"{n}: [{n}_A, C7]\n" for n in STANDARD_JOINTS))
    assert cli_main([*args[:4], str(bad), *args[5:], "--overwrite"]) == 2
    assert "marker(s) C7 not in" in capsys.readouterr().err


def test_pose2sim_bad_inputs(tmp_path):
    trial = make_trial(tmp_path)
    trc = next((trial / "pose-3d").glob("*.trc"))
    text = trc.read_text()
    trc.write_text(text.replace("\tm\t", "\tinch\t", 1))
    with pytest.raises(InputError, match=r"Walk_0-19\.trc: line 3: Units must be one of"):
        convert_pose2sim(trial, tmp_path / "o")
    trc.write_text(text.replace("LShoulder", "LShoulderX"))
    with pytest.raises(InputError, match="fit none of the keypoint sets"):
        convert_pose2sim(trial, tmp_path / "o")
    trc.write_text(text)
    (trial / "pose-3d" / "copy.trc").write_text(text)
    with pytest.raises(
        InputError, match=r"several \.trc files .*none is the last processing step.*; pass --trc"
    ):
        convert_pose2sim(trial, tmp_path / "o")
    with pytest.raises(InputError, match="no video cam09"):
        convert_pose2sim(trial, tmp_path / "o", trc=trc, cameras=["cam09"])
    (trial / "videos" / "cam01.mp4").write_bytes(b"not a video")
    with pytest.raises(InputError, match=r"cam01\.mp4: unreadable video"):
        convert_pose2sim(trial, tmp_path / "o", trc=trc, cameras=["cam01"])
    # 3-D only after the video ends: no frame to start from
    with pytest.raises(InputError, match="no video frame has 3-D for all ten"):
        convert_pose2sim(trial, tmp_path / "o", trc=trc, cameras=["cam02"], time_offset=5.0)


def test_cli_runs_as_a_module(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.convert", "pose2sim", str(tmp_path / "nowhere"), str(tmp_path / "o")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2
    assert (
        r.stderr.strip()
        == f"eetorch.convert: error: {tmp_path / 'nowhere'}: trial folder not found"
    )


# ----------------------------------------------------------------------------- BVH


@pytest.mark.parametrize(
    "clip, convention", [("cmu_131_01", "3dsmax"), ("cmu_13_26", "mb"), ("cmu_14_04", "daz")]
)
@pytest.mark.shared_data
def test_bvh_clip_of_each_cmu_naming_renders_where_its_ground_truth_projects(
    tmp_path, clip, convention
):
    from eetorch.convert import convert_bvh
    from eetorch.synth.mocap_suite import find_bvh_dir

    out = convert_bvh(find_bvh_dir() / f"{clip}.bvh", tmp_path / clip, seconds=0.5,
                      max_frames=2, size=(96, 72))  # fmt: skip
    seq = load_sequence(out)
    info = json.loads((out / "synth.json").read_text())
    assert info["convention"] == convention and info["clip"] == clip and len(seq) == 2
    assert np.all(np.isfinite(seq.gt_joints))
    np.testing.assert_allclose(seq.initial_joints, seq.gt_joints[0])
    assert seq.gt_joints[0, STANDARD_JOINTS.index("head"), 2] > seq.gt_joints[0, 0, 2] + 0.3
    # the figure covers the pixels where its pelvis and thorax project (not the plate)
    uv = seq.camera.project(torch.as_tensor(seq.gt_joints[1, :2])).numpy().round().astype(int)
    img, plate = seq.frames[1].astype(int), seq.background.astype(int)
    for u, v in uv:
        assert 0 <= u < 96 and 0 <= v < 72
        assert np.abs(img[v, u] - plate[v, u]).sum() > 30


def test_bvh_bad_inputs(tmp_path):
    from eetorch.convert import convert_bvh

    with pytest.raises(InputError, match=r"nothere\.bvh: BVH file not found"):
        convert_bvh(tmp_path / "nothere.bvh", tmp_path / "o")
    p = tmp_path / "odd.bvh"
    p.write_text("HIERARCHY\nROOT Pelvis\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n"
                 " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.04\n0 0 0\n0 0 0\n")  # fmt: skip
    with pytest.raises(InputError, match="none of the known namings"):
        convert_bvh(p, tmp_path / "o")
    with pytest.raises(InputError, match="motion must be one of"):
        convert_bvh(p, tmp_path / "o", motion="dance")


@pytest.mark.slow
def test_converted_trial_swept_and_reported_per_camera(tmp_path):
    """The batch evaluation of a converted data set: ``eetorch.run -m dataset.root=OUT``, then
    ``eetorch.report --group-by camera`` with the arm joints in tables of their own."""
    trial = make_trial(tmp_path)
    convert_pose2sim(trial, tmp_path / "lab")
    sweep = tmp_path / "sweep"
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.run", "-m", f"dataset.root={tmp_path / 'lab'}",
         "particles=3", "sequence.max_frames=3", "outputs.video=false", "outputs.plots=false",
         "outputs.progress=false", f"hydra.sweep.dir={sweep}"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.report", str(sweep), "--group-by", "camera"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    md = (sweep / "report" / "report.md").read_text()
    assert "## Arm joints, per sequence" in md
    assert "| cam01 | S00_P00_T01_Walk_cam01 | ee | 3 |" in md
    assert "| cam02 | S00_P00_T01_Walk_cam02 | ee | 3 |" in md


def test_blazepose_mapping_equals_the_trackers_mediapipe_mapping():
    from eetorch.convert import keypoints_to_standard, resolve_mapping
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS, landmarks_to_standard

    X = np.random.default_rng(1).normal(size=(4, 33, 3))
    names = list(MEDIAPIPE_LANDMARKS)
    ours = keypoints_to_standard(X, names, resolve_mapping("BLAZEPOSE_33", names))
    np.testing.assert_allclose(ours, landmarks_to_standard(X)[0], atol=1e-12)
    # without ears (Pose2Sim's BlazePose skeleton): neck from the nose, head from the eyes
    no_ears = [n for n in names if "ear" not in n]
    m = resolve_mapping("BLAZEPOSE_33", no_ears)
    assert m["neck"] == {"left_shoulder": 0.25, "right_shoulder": 0.25, "nose": 0.5}
    assert m["head"] == {"left_eye": 0.5, "right_eye": 0.5}


def test_keypoints_to_standard_against_a_plain_loop():
    from eetorch.convert import keypoints_to_standard, resolve_mapping

    names = list(markers_at(0.0))
    X = np.random.default_rng(2).normal(size=(3, len(names), 3))
    X[1, names.index("Nose")] = np.nan
    m = resolve_mapping("HALPE_26", names)
    got = keypoints_to_standard(X, names, m)
    for t in range(3):
        for k, joint in enumerate(STANDARD_JOINTS):
            want = sum(w * X[t, names.index(n)] for n, w in m[joint].items())
            np.testing.assert_allclose(got[t, k], want, atol=1e-12)
    assert np.isnan(got[1, STANDARD_JOINTS.index("head")]).all()  # Nose missing in frame 1


@pytest.mark.parametrize(
    "edit, what",
    [
        (lambda ls: ls[:3], "not a TRC file"),
        (lambda ls: [ls[0], ls[1], ls[2].replace("\t22\t", "\t21\t", 1), *ls[3:]], "NumMarkers says 21"),
        (lambda ls: [*ls[:6], ls[6].rsplit("\t", 1)[0] + "\tabc"], "line 7: coordinate 66 must be a number"),
        (lambda ls: [*ls[:5], ls[6], ls[5]], "Time must increase"),
        (lambda ls: [*ls[:5], ls[5] + "\t1.0\t2.0\t3.0"], "line 6: 69 coordinates, 22 markers need 66"),
        (lambda ls: ls[:5], "no data rows"),
    ],
)  # fmt: skip
def test_malformed_trc_names_file_and_line(tmp_path, edit, what):
    p = write_trc_file(tmp_path / "t.trc", np.array([0.0, 0.1]), np.array([0, 1]))
    p.write_text("\n".join(edit(p.read_text().splitlines())) + "\n")
    with pytest.raises(InputError) as e:
        read_trc(p)
    assert str(p) in str(e.value) and what in str(e.value), str(e.value)


def test_older_pose2sim_row_numbering_from_one(tmp_path):
    # Pose2Sim <= 0.8 wrote Frame# 1..N and Time = Frame# / rate for video frames 0..N-1
    trial = make_trial(tmp_path)
    trc = next((trial / "pose-3d").glob("*.trc"))
    n = N_FRAMES
    write_trc_file(trc, np.arange(1, n + 1) / VIDEO_FPS, np.arange(1, n + 1), orig_start=0,
                   pose_times=np.arange(n) / VIDEO_FPS)  # fmt: skip
    (p, _) = convert_pose2sim(trial, tmp_path / "out")
    seq = load_sequence(p)
    assert len(seq) == n and np.all(np.isfinite(seq.gt_joints))
    _check_reprojection(seq, "cam_01", 0)
    src = json.loads((p / "source.json").read_text())
    assert src["trc_time"] == "(OrigDataStartFrame + Frame# - 1) / DataRate"


# ----------------------------------------------------------------------------- Pose2Sim outputs


def _want_cam01(v):
    return project(standard_at(v / VIDEO_FPS), "cam_01")


def _pose2sim_cli(trial, out, *extra):
    return ["pose2sim", str(trial), str(out), "--cameras", "cam01", *extra]


def test_filtered_trc_is_taken_and_logged_trc_overrides(tmp_path, capsys):
    # pose-3d as Pose2Sim leaves it: the triangulation, its filtered version (the true
    # skeleton here), and marker augmentation's output; the raw one is 5 cm off
    trial = make_trial(tmp_path)
    d = trial / "pose-3d"
    raw = d / "Walk_0-19.trc"
    filt = d / "Walk_0-19_filt_butterworth.trc"
    raw.rename(filt)
    t = np.arange(N_FRAMES) / VIDEO_FPS
    write_trc_file(raw, t, np.arange(N_FRAMES), people=((0.05, 0.0, 0.0),))
    write_trc_file(d / "Walk_0-19_filt_butterworth_LSTM.trc", t, np.arange(N_FRAMES),
                   people=((0.0, 0.1, 0.0),))  # fmt: skip
    assert cli_main(_pose2sim_cli(trial, tmp_path / "out")) == 0
    err = capsys.readouterr().err
    assert f"used {filt} (the last processing step (1 file(s) before it))" in err, err
    p = tmp_path / "out" / "S00_P00_T01_Walk_cam01"
    src = json.loads((p / "source.json").read_text())
    assert src["trc"] == str(filt) and src["people"] == 1
    assert worst_dot_error(p, _want_cam01) < 0.5
    # --trc still overrides: the raw file, 5 cm off, misses the dots
    assert cli_main(_pose2sim_cli(trial, tmp_path / "out", "--trc", str(raw), "--overwrite")) == 0
    assert f"used {raw} (--trc)" in capsys.readouterr().err
    seq = load_sequence(p)
    np.testing.assert_allclose(seq.gt_joints[0] - standard_at(0.0), np.tile([0.05, 0, 0], (10, 1)), atol=1e-6)  # fmt: skip
    seq.close()
    assert worst_dot_error(p, _want_cam01) > 2.0


B = (0.0, 1.5, 0.1)  # the second person: 1.5 m further back, 10 cm taller


def _gt0(seq_dir):
    seq = load_sequence(seq_dir)
    g = seq.gt_joints.copy()
    seq.close()
    return g


def test_one_trc_per_person_person_picks_the_ground_truth(tmp_path, capsys):
    trial = make_trial(tmp_path)
    d = trial / "pose-3d"
    (d / "Walk_0-19.trc").unlink()
    t, f = np.arange(N_FRAMES) / VIDEO_FPS, np.arange(N_FRAMES)
    write_trc_file(d / "S00_P00_T01_Walk_P0_0-19.trc", t, f, people=((0.3, 0, 0),))  # raw
    write_trc_file(d / "S00_P00_T01_Walk_P0_0-19_filt_butterworth.trc", t, f)
    write_trc_file(d / "S00_P00_T01_Walk_P1_0-19.trc", t, f, people=(B,))
    out = tmp_path / "out"
    assert cli_main(_pose2sim_cli(trial, out)) == 2
    assert "2 people (P0, P1); pass --person NAME or INDEX" in capsys.readouterr().err
    want = np.stack([standard_at(i / VIDEO_FPS) for i in range(N_FRAMES)])
    for person, offset, other in (("P1", B, "P0"), ("0", (0, 0, 0), "P1")):
        assert cli_main([*_pose2sim_cli(trial, out, "--person", person), "--overwrite"]) == 0
        p = out / "S00_P00_T01_Walk_cam01"
        np.testing.assert_allclose(_gt0(p), want + np.asarray(offset), atol=1e-6)
        tags = json.loads((p / "sequence.json").read_text())["tags"]
        assert tags["people"] == 2 and tags["other_people"] == other
        assert tags["person"] == ("P1" if person == "P1" else "P0")
    assert worst_dot_error(p, _want_cam01) < 0.5  # P0: its filtered file, on the dots
    assert "S00_P00_T01_Walk_P0_0-19_filt_butterworth.trc" in json.loads((p / "source.json").read_text())["trc"]  # fmt: skip
    assert cli_main([*_pose2sim_cli(trial, out, "--person", "P7"), "--overwrite"]) == 2
    assert "no person 'P7' (people: 0: P0, 1: P1)" in capsys.readouterr().err


@pytest.mark.parametrize("naming", ["blocks", "prefix"])
def test_several_people_in_one_trc(tmp_path, capsys, naming):
    trial = make_trial(tmp_path)
    trc = trial / "pose-3d" / "Walk_0-19.trc"
    t, f = np.arange(N_FRAMES) / VIDEO_FPS, np.arange(N_FRAMES)
    write_trc_file(trc, t, f, people=((0, 0, 0), B), naming=naming)
    out = tmp_path / "out"
    assert cli_main(_pose2sim_cli(trial, out)) == 2
    assert f"{trc}: 2 people (P1, P2); pass --person" in capsys.readouterr().err
    want = np.stack([standard_at(i / VIDEO_FPS) for i in range(N_FRAMES)])
    assert cli_main([*_pose2sim_cli(trial, out, "--person", "1")]) == 0
    p = out / "S00_P00_T01_Walk_cam01"
    np.testing.assert_allclose(_gt0(p), want + np.asarray(B), atol=1e-6)
    tags = json.loads((p / "sequence.json").read_text())["tags"]
    assert tags == {"converter": "pose2sim", "trial": "S00_P00_T01_Walk", "people": 2,
                    "person": "P2", "other_people": "P1"}  # fmt: skip
    assert cli_main([*_pose2sim_cli(trial, out, "--person", "P1"), "--overwrite"]) == 0
    np.testing.assert_allclose(_gt0(p), want, atol=1e-6)
    assert worst_dot_error(p, _want_cam01) < 0.5


def test_split_people_of_marker_lists():
    from eetorch.convert.trc import split_people

    assert split_people(["Nose", "LHip"]) == [("", [0, 1], ("Nose", "LHip"))]
    assert split_people(["a", "b", "a", "b"]) == [("P1", [0, 1], ("a", "b")), ("P2", [2, 3], ("a", "b"))]  # fmt: skip
    assert split_people(["Nose_P2", "Hip_P2", "Nose_P10", "Hip_P10"])[1] == ("P10", [2, 3], ("Nose", "Hip"))  # fmt: skip
    assert split_people(["anna:LASI", "bo:LASI"]) == [
        ("anna", [0], ("LASI",)),
        ("bo", [1], ("LASI",)),
    ]
    assert split_people(["anna:LASI", "anna:RASI"]) == [("", [0, 1], ("anna:LASI", "anna:RASI"))]


@pytest.mark.parametrize("up", ["x", "y", "z", "-x", "-y", "-z"])
def test_up_rotation_takes_the_axis_to_plus_z_and_detect_up_finds_it(up):
    a = np.zeros(3)
    a["xyz".index(up[-1])] = -1.0 if up.startswith("-") else 1.0
    M = up_rotation(up)
    np.testing.assert_allclose(M @ a, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(M @ M.T, np.eye(3))
    assert np.linalg.det(M) == pytest.approx(1.0)
    from eetorch.convert import detect_up

    lab = np.stack([standard_at(i / VIDEO_FPS) for i in range(5)]) @ M  # z-up world -> lab
    assert detect_up(lab) == up
    with pytest.raises(InputError, match="up must be one of"):
        up_rotation("up")


# ----------------------------------------------------------------------------- HumanEva


def write_humaneva_cal(path, fc, cc, alpha, kc, R, T_mm):
    """A ``Calibration_Data/*.cal`` file: one number per line (Bouguet's toolbox order)."""
    values = [*fc, *cc, alpha, *kc, *np.asarray(R).ravel(), *T_mm]
    path.write_text("".join(f"{v:.10f}\n" for v in values))
    return path


def test_humaneva_calibration_against_bouguets_projection(tmp_path):
    from eetorch.data.calibration import read_calibration

    fc, cc, alpha = (770.3, 768.9), (322.1, 241.7), 0.002
    kc = (-0.31, 0.12, 0.0011, -0.0007, 0.01)
    R = cv2.Rodrigues(np.array([1.9, -0.3, 0.25]))[0]
    T_mm = np.array([-120.0, 900.0, 4100.0])
    cal = read_calibration(write_humaneva_cal(tmp_path / "C1.cal", fc, cc, alpha, kc, R, T_mm))
    assert cal.name == "C1" and cal.has_extrinsics and cal.image_size is None
    np.testing.assert_allclose(cal.camera.t.numpy(), T_mm / 1000.0)
    ahead = R.T @ (np.array([0.0, 0.0, 4.0]) - T_mm / 1000.0)  # 4 m in front of the camera
    X = ahead + np.random.default_rng(0).uniform(-0.6, 0.6, (30, 3))
    # Bouguet: x_d by the (OpenCV-identical) distortion, then u = fc1 (x_d1 + alpha x_d2) + cc1
    xd, _ = cv2.projectPoints(X * 1000.0, cv2.Rodrigues(R)[0], T_mm, np.eye(3), np.asarray(kc))
    xd = xd.reshape(-1, 2)
    want = np.c_[fc[0] * (xd[:, 0] + alpha * xd[:, 1]) + cc[0], fc[1] * xd[:, 1] + cc[1]]
    ours = cal.camera.project(torch.as_tensor(X)).numpy()
    np.testing.assert_allclose(ours, want, atol=1e-6)


@pytest.mark.parametrize(
    "text, what",
    [
        ("1\n" * 21, "a HumanEva .cal file holds 22 numbers (fc 2, cc 2, alpha_c 1, kc 5, Rc 9, Tc 3), got 21"),
        ("1\n" * 4 + "x\n" + "1\n" * 17, "line 5: 'x' is not a number"),
        ("700\n700\n320\n240\n0\n" + "0\n" * 5 + "2\n0\n0\n0\n1\n0\n0\n0\n1\n" + "0\n0\n4000\n", "R must be a rotation"),
    ],
)  # fmt: skip
def test_malformed_humaneva_calibration_names_the_file(tmp_path, text, what):
    from eetorch.data.calibration import read_calibration

    p = tmp_path / "BW1.cal"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_calibration(p)
    assert str(p) in str(e.value) and what in str(e.value), str(e.value)
