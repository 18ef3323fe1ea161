"""Human3.6M converter (eetorch.convert.h36m) on files written in the data set's formats.

Each test writes a small Human3.6M tree: the 32-joint skeleton of a subject who walks and
swings the left arm (:func:`h36m_joints`, z-up world) as ``D3_Positions`` CDF files (through
cdflib, in mm) or as VideoPose3D's ``data_3d_h36m.npz`` (metres), the videos with a dot
where the data set's own camera model (VideoPose3D's ``world_to_camera`` and
``project_to_2d``, re-implemented here with scipy's quaternions) puts each standard joint,
and optionally ``D2_Positions`` and VideoPose3D's 2-D files. The converted ground truth,
projected through the converted (OpenCV) camera, must land on the dots within 0.5 px; a
wrong axis convention, a unit error and a one-frame shift must each fail that check, and
the converter's own check against ``D2_Positions`` must refuse them.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation
from test_convert import worst_dot_error, write_dots

from eetorch.convert.cli import main as cli_main
from eetorch.convert.h36m import convert_h36m, h36m_calibration, opencv_distortion
from eetorch.convert.h36m_cameras import CAMERA_IDS, EXTRINSICS, INTRINSICS
from eetorch.data import STANDARD_JOINTS, load_sequence
from eetorch.errors import InputError
from eetorch.sweep import find_sequences, sequence_tags

cdflib = pytest.importorskip("cdflib")

FPS = 50.0
N_POSES = 12


def h36m_joints(t: float) -> np.ndarray:
    """The 32 joints ``(32, 3)`` of a ``D3_Positions`` row at ``t`` s, metres, z up: walks
    along +x at 1 m/s and swings the left arm (the wrist up to 2.4 m/s)."""
    P = np.array([-0.3 + 1.0 * t, 0.2, 0.95])
    s = np.sin(2 * np.pi * 1.5 * t)
    o = {
        0: (0, 0, 0), 1: (-0.12, 0, 0), 2: (-0.12, 0, -0.45), 3: (-0.12, 0, -0.85),
        4: (-0.12, -0.12, -0.9), 5: (-0.12, -0.18, -0.9), 6: (0.12, 0, 0), 7: (0.12, 0, -0.45),
        8: (0.12, 0, -0.85), 9: (0.12, -0.12, -0.9), 10: (0.12, -0.18, -0.9), 11: (0, 0, 0.12),
        12: (0, 0, 0.3), 13: (0, 0, 0.5), 14: (0, -0.03, 0.62), 15: (0, -0.02, 0.92),
        16: (0, 0, 0.5), 17: (0.18, 0, 0.48), 18: (0.34, 0, 0.32 + 0.1 * s),
        19: (0.5 + 0.1 * s, -0.05, 0.15 + 0.25 * s), 24: (0, 0, 0.5), 25: (-0.18, 0, 0.48),
        26: (-0.2, 0, 0.2), 27: (-0.22, 0.1 * s, -0.05),
    }  # fmt: skip
    J = {k: P + np.asarray(v, float) for k, v in o.items()}
    for hand, first in ((19, 20), (27, 28)):  # thumb, its end, wrist end, its end
        for k, d in enumerate(((0, -0.03, -0.02), (0, -0.05, -0.04), (0.02, 0, -0.06), (0.02, 0, -0.1))):  # fmt: skip
            J[first + k] = J[hand] + np.asarray(d)
    return np.stack([J[k] for k in range(32)])


def standard_from(J: np.ndarray) -> np.ndarray:
    """The documented mapping, written out: ``(..., 32, 3)`` -> ``(..., 10, 3)``."""
    j = {
        "pelvis": (J[..., 1, :] + J[..., 6, :]) / 2, "thorax": J[..., 13, :],
        "neck": J[..., 14, :], "head": (J[..., 14, :] + J[..., 15, :]) / 2,
        "l_shoulder": J[..., 17, :], "r_shoulder": J[..., 25, :], "l_elbow": J[..., 18, :],
        "r_elbow": J[..., 26, :], "l_wrist": J[..., 19, :], "r_wrist": J[..., 27, :],
    }  # fmt: skip
    return np.stack([j[n] for n in STANDARD_JOINTS], axis=-2)


def h36m_project(X, subject, camera):
    """Pixels (full resolution) of world points ``(..., 3)`` metres by Human3.6M's camera
    model as VideoPose3D implements it (quaternion camera-to-world, centre in mm, radial
    k1 k2 k3, the data set's tangential terms)."""
    intr, ext = INTRINSICS[camera], EXTRINSICS[subject][camera]
    w, x, y, z = ext["orientation"]
    Q = Rotation.from_quat([x, y, z, w]).as_matrix()  # camera -> world
    Xc = (np.asarray(X) - np.asarray(ext["translation"]) / 1000.0) @ Q  # Q^T (X - C)
    xx = Xc[..., :2] / Xc[..., 2:]
    r2 = np.sum(xx**2, axis=-1, keepdims=True)
    k, p = np.asarray(intr["radial_distortion"]), np.asarray(intr["tangential_distortion"])
    radial = 1 + k[0] * r2 + k[1] * r2**2 + k[2] * r2**3
    tan = np.sum(p * xx, axis=-1, keepdims=True)
    return np.asarray(intr["focal_length"]) * (xx * (radial + tan) + p * r2) + np.asarray(intr["center"])  # fmt: skip


def video_size(camera, scale):
    i = INTRINSICS[camera]
    return round(i["res_w"] * scale), round(i["res_h"] * scale)


def to_video(uv, scale):
    """Full-resolution pixels -> pixels of the video resized by ``scale`` (OpenCV's centres)."""
    return (np.asarray(uv) + 0.5) * scale - 0.5


POSES = np.stack([h36m_joints(k / FPS) for k in range(N_POSES)])  # (T, 32, 3) metres


def write_pose_cdf(path, a, dims):
    """A ``Pose`` variable ``(1, T, 32 * dims)`` as the data set stores it."""
    from cdflib.cdfwrite import CDF

    path.parent.mkdir(parents=True, exist_ok=True)
    c = CDF(str(path), cdf_spec={"Majority": "row_major"}, delete=True)
    flat = np.asarray(a, dtype=np.float64).reshape(1, len(a), 32 * dims)
    spec = {"Variable": "Pose", "Data_Type": CDF.CDF_DOUBLE, "Num_Elements": 1,
            "Rec_Vary": True, "Dim_Sizes": list(flat.shape[1:])}  # fmt: skip
    c.write_var(spec, var_data=flat)
    c.close()
    return path


def write_video(root, subject, video_action, camera, scale, n=N_POSES + 2, poses=POSES):
    """The camera's video: a dot where each standard joint projects (``n`` frames; the video
    runs two frames past the capture, as some of the data set's do)."""
    uv = [to_video(h36m_project(standard_from(poses[min(i, len(poses) - 1)]), subject, camera), scale)
          for i in range(n)]  # fmt: skip
    size = video_size(camera, scale)
    assert all(np.all((u > 8) & (u < np.asarray(size) - 8)) for u in uv), "dots off the image"
    gaps = [np.linalg.norm(u[:, None] - u[None], axis=-1)[np.triu_indices(10, 1)].min() for u in uv]
    assert min(gaps) > 9.0, "dots too close to be told apart (a 5 px window each)"
    d = root / subject / "Videos"
    d.mkdir(parents=True, exist_ok=True)
    return write_dots(d / f"{video_action}.{camera}.mp4", uv, size, FPS)


def write_cdf_tree(root, subject="S9", action="Walking 1", cameras=(("55011271", 0.4),),
                   poses_mm=POSES * 1000.0, d2=False):  # fmt: skip
    """The original layout: ``D3_Positions`` (mm), the videos, optionally ``D2_Positions``."""
    feats = root / subject / "MyPoseFeatures"
    write_pose_cdf(feats / "D3_Positions" / f"{action}.cdf", poses_mm, 3)
    for camera, scale in cameras:
        write_video(root, subject, action, camera, scale)
        if d2:
            uv = h36m_project(POSES, subject, camera)
            write_pose_cdf(feats / "D2_Positions" / f"{action}.{camera}.cdf", uv, 2)
    return root


def _want(subject, camera, scale, poses=POSES):
    return lambda v: to_video(h36m_project(standard_from(poses[v]), subject, camera), scale)


def test_cdf_layout_one_sequence_per_camera_reprojects_onto_the_dots(tmp_path):
    root = write_cdf_tree(tmp_path / "h36m", cameras=(("55011271", 0.4), ("58860488", 0.4)), d2=True)  # fmt: skip
    out = tmp_path / "out"
    written = convert_h36m(root, out, subjects=["S9"])
    assert [p.relative_to(out).as_posix() for p in written] == [
        "S9/Walking_1.55011271", "S9/Walking_1.58860488"
    ]  # fmt: skip
    for p, cam in zip(written, ("55011271", "58860488")):
        seq = load_sequence(p)
        assert len(seq) == N_POSES and seq.fps == FPS and seq.image_size == (400, 400)
        np.testing.assert_allclose(seq.gt_joints, standard_from(POSES), atol=1e-9)
        np.testing.assert_allclose(seq.initial_joints, standard_from(POSES[0]), atol=1e-9)
        seq.close()
        assert worst_dot_error(p, _want("S9", cam, 0.4)) < 0.5
        src = json.loads((p / "source.json").read_text())
        (check,) = src["check_2d"]
        assert check["file"].endswith(f"D2_Positions/Walking 1.{cam}.cdf") and check["max_px"] < 0.5
        assert src["distortion_fit_px"] < 0.5 and src["subject"] == "S9"
    tags = sequence_tags(written[0])
    assert tags == {"dataset": "h36m", "converter": "h36m", "subject": "S9", "action": "Walking 1",
                    "activity": "Walking", "camera": "55011271", "split": "test"}  # fmt: skip
    assert find_sequences(out, where={"split": "test", "camera": "58860488"}) == [written[1].resolve()]  # fmt: skip
    suite = json.loads((out / "suite.json").read_text())
    assert [e["path"] for e in suite["sequences"]] == ["S9/Walking_1.55011271", "S9/Walking_1.58860488"]  # fmt: skip


def test_full_resolution_camera_and_every_nth_frame(tmp_path):
    root = write_cdf_tree(tmp_path / "h36m", subject="S1", action="Directions",
                          cameras=(("54138969", 1.0),))  # fmt: skip
    (p,) = convert_h36m(root, tmp_path / "out", every=3)
    seq = load_sequence(p)
    assert len(seq) == 4 and seq.fps == FPS / 3 and seq.image_size == (1000, 1002)
    np.testing.assert_allclose(seq.gt_joints, standard_from(POSES[::3]), atol=1e-9)
    seq.close()
    assert worst_dot_error(p, _want("S1", "54138969", 1.0)) < 0.5
    assert sequence_tags(p)["split"] == "train"


def test_videopose3d_npz_with_2d_keypoints_and_renamed_actions(tmp_path):
    root = tmp_path / "h36m"
    root.mkdir()
    np.savez_compressed(root / "data_3d_h36m.npz",
                        positions_3d={"S9": {"WalkDog 1": POSES.astype(np.float32)}})  # fmt: skip
    write_video(root, "S9", "WalkingDog 1", "55011271", 0.4)  # the data set's name
    det = [h36m_project(POSES[:, list(range(17))], "S9", c) + 3.0 for c in CAMERA_IDS]
    gt = [h36m_project(POSES[:, [0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27]], "S9", c)
          for c in CAMERA_IDS]  # fmt: skip
    meta = {"layout_name": "h36m", "num_joints": 17}
    np.savez_compressed(root / "data_2d_h36m_cpn_ft_h36m_dbb.npz",
                        positions_2d={"S9": {"WalkDog 1": det}}, metadata=meta)  # fmt: skip
    np.savez_compressed(root / "data_2d_h36m_gt.npz", positions_2d={"S9": {"WalkDog 1": gt}},
                        metadata={"num_joints": 17})  # fmt: skip
    (p,) = convert_h36m(root, tmp_path / "out", cameras=["55011271"], actions=["WalkDog"])
    assert p.name == "WalkDog_1.55011271"
    seq = load_sequence(p)
    np.testing.assert_allclose(seq.gt_joints, standard_from(POSES), atol=1e-6)  # float32 file
    seq.close()
    assert worst_dot_error(p, _want("S9", "55011271", 0.4)) < 0.5
    kp = np.load(p / "keypoints2d_cpn_ft_h36m_dbb.npz")
    np.testing.assert_allclose(kp["keypoints2d"], to_video(det[1], 0.4), atol=1e-4)
    assert str(kp["layout"]) == "h36m" and list(kp["joint_names"])[:2] == ["Hip", "RHip"]
    src = json.loads((p / "source.json").read_text())
    assert src["check_2d"][0]["file"].endswith("data_2d_h36m_gt.npz")
    assert src["check_2d"][0]["max_px"] < 0.5 and len(src["keypoints2d"]) == 2


def test_the_corrupt_video_of_s11_directions_is_skipped(tmp_path, caplog):
    root = write_cdf_tree(tmp_path / "h36m", subject="S11", action="Directions",
                          cameras=(("54138969", 0.4), ("55011271", 0.4)))  # fmt: skip
    with caplog.at_level("WARNING", logger="eetorch.convert"):
        written = convert_h36m(root, tmp_path / "out")
    assert [p.name for p in written] == ["Directions.55011271"]
    assert "skipped S11 Directions 54138969: corrupt video" in caplog.text


WRONG = {
    "axes": lambda X: X[..., [0, 2, 1]] * [1, -1, 1],  # a y-up export: (x, z, -y)
    "units": lambda X: X * 10.0,  # cm written where the format says mm
    "one frame late": lambda X: np.concatenate([X[:1], X[:-1]]),  # pose k under frame k + 1
}


@pytest.mark.parametrize("wrong", list(WRONG))
def test_the_dot_check_and_the_d2_check_catch_a_wrong_axis_unit_or_frame(tmp_path, wrong):
    bad_mm = WRONG[wrong](POSES) * 1000.0
    root = write_cdf_tree(tmp_path / "a", poses_mm=bad_mm)
    (p,) = convert_h36m(root, tmp_path / "out")
    assert worst_dot_error(p, _want("S9", "55011271", 0.4)) > 0.5
    root = write_cdf_tree(tmp_path / "b", poses_mm=bad_mm, d2=True)
    with pytest.raises(InputError, match=r"D2_Positions/Walking 1\.55011271\.cdf: the 3-D poses"):
        convert_h36m(root, tmp_path / "out2")


def test_a_transposed_camera_rotation_is_caught(tmp_path, monkeypatch):
    """The quaternion read as world-to-camera instead of camera-to-world."""
    import eetorch.convert.h36m as h36m

    root = write_cdf_tree(tmp_path / "h36m", d2=True)
    real = h36m._quaternion_matrix
    monkeypatch.setattr(h36m, "_quaternion_matrix", lambda q: real(q).T)
    with pytest.raises(InputError, match="miss these 2-D positions"):
        convert_h36m(root, tmp_path / "out")


def test_opencv_distortion_fit_against_the_data_sets_model():
    """Points spread over the image: the converted camera vs VideoPose3D's model."""
    rng = np.random.default_rng(0)
    for subject in ("S1", "S11"):
        for camera in CAMERA_IDS:
            cal, worst = h36m_calibration(subject, camera)
            assert worst < 0.45
            C = np.asarray(EXTRINSICS[subject][camera]["translation"]) / 1000.0
            target = np.array([0.0, 0.0, 1.0])
            X = target + rng.uniform(-1.2, 1.2, (200, 3))  # the capture volume
            ours = cal.camera.project(torch.as_tensor(X)).numpy()
            ref = h36m_project(X, subject, camera)
            inside = np.all((ref > 0) & (ref < [cal.image_size[0], cal.image_size[1]]), axis=1)
            assert inside.mean() > 0.9 and np.linalg.norm(C) > 3.0
            assert np.abs(ours - ref)[inside].max() < worst + 0.05
    dist, _ = opencv_distortion(INTRINSICS["55011271"])
    np.testing.assert_array_equal(dist[[0, 1, 4]], INTRINSICS["55011271"]["radial_distortion"])


@pytest.mark.parametrize(
    "case, what",
    [
        ("pose shape", r"D3_Positions/Walking 1\.cdf: Pose must hold 32 joints x 3 coordinates"),
        ("subject", r"no subject 'S7' \(have S9\)"),
        ("action", r"no action 'Eating'"),
        ("camera", r"no camera '123' \(have 54138969, 55011271, 58860488, 60457274\)"),
        ("video", r"S9/Videos/Walking 1\.60457274\.mp4: video not found"),
        ("npz key", r"data_3d_h36m\.npz: no positions_3d \(it has poses\)"),
        ("npz shape", r"positions_3d\['S9'\]\['Walking 1'\] must have shape \(T, 32, 3\), got \(12, 17, 3\)"),
        ("2d", r"data_2d_h36m_x\.npz: positions_2d\['S9'\]\['Walking 1'\] must be a list of 4 arrays"),
    ],
)  # fmt: skip
def test_malformed_inputs_are_one_line_naming_file_and_field(tmp_path, capsys, case, what):
    root = write_cdf_tree(tmp_path / "h36m")
    d3 = root / "S9" / "MyPoseFeatures" / "D3_Positions" / "Walking 1.cdf"
    args = ["h36m", str(root), str(tmp_path / "out")]
    if case == "pose shape":
        write_pose_cdf(d3, np.zeros((5, 32, 2)), 2)
    elif case == "subject":
        args += ["--subjects", "S7"]
    elif case == "action":
        args += ["--actions", "Eating"]
    elif case == "camera":
        args += ["--cameras", "55011271,123"]
    elif case == "video":
        args += ["--cameras", "60457274"]
    elif case in ("npz key", "npz shape"):
        key = "poses" if case == "npz key" else "positions_3d"
        np.savez(root / "data_3d_h36m.npz", **{key: {"S9": {"Walking 1": POSES[:, :17]}}})
        args += ["--poses", str(root / "data_3d_h36m.npz")]
    else:
        np.savez(root / "data_2d_h36m_x.npz", positions_2d={"S9": {"Walking 1": [POSES[:, :17, :2]]}})  # fmt: skip
    assert cli_main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("eetorch.convert: error: "), err
    assert re.search(what, err), err


def test_malformed_cdf_through_the_module_entry_point(tmp_path):
    root = write_cdf_tree(tmp_path / "h36m")
    d3 = root / "S9" / "MyPoseFeatures" / "D3_Positions" / "Walking 1.cdf"
    d3.write_bytes(b"not a CDF file at all")
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.convert", "h36m", str(root), str(tmp_path / "out")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert r.stderr.startswith(f"eetorch.convert: error: {d3}: not a readable CDF file"), r.stderr


@pytest.mark.slow
def test_converted_h36m_and_table_sets_swept_and_reported(tmp_path):
    """``eetorch.run -m dataset.root=OUT`` and ``eetorch.report`` on converted sets, unchanged:
    a Human3.6M subject of each split and a table, filtered by their tags."""
    from test_convert_table import _case

    out = tmp_path / "sets"
    convert_h36m(write_cdf_tree(tmp_path / "a", subject="S9"), out / "h36m")
    convert_h36m(write_cdf_tree(tmp_path / "b", subject="S5"), out / "h36m")
    (tmp_path / "t").mkdir()
    table, mapping, video, calib = _case(tmp_path / "t")
    assert cli_main(["table", str(table), str(out / "physio" / "p01"), "--mapping", str(mapping),
                     "--video", str(video), "--calibration", str(calib), "--tag", "dataset=physio",
                     "--tag", "patient=p01"]) == 0  # fmt: skip
    sweep = tmp_path / "sweep"
    common = ["particles=3", "sequence.max_frames=3", "outputs.video=false",
              "outputs.plots=false", "outputs.progress=false"]  # fmt: skip

    def run(*args):
        r = subprocess.run(
            [sys.executable, "-m", *args], capture_output=True, text=True, timeout=900
        )
        assert r.returncode == 0, r.stderr[-3000:]

    run("eetorch.run", "-m", f"dataset.root={out}", "dataset.where={split:test}", *common,
        f"hydra.sweep.dir={sweep / 'h36m'}")  # fmt: skip
    run("eetorch.run", "-m", f"dataset.root={out}", "dataset.include=physio/*", *common,
        f"hydra.sweep.dir={sweep / 'physio'}")  # fmt: skip
    run("eetorch.report", str(sweep / "h36m"), str(sweep / "physio"), "--out",
        str(sweep / "report"), "--group-by", "dataset,split")  # fmt: skip
    md = (sweep / "report" / "report.md").read_text()
    assert "| h36m | test | Walking_1.55011271 | ee | 3 |" in md, md
    assert "| physio | | p01 | ee | 3 |" in md.replace("|  |", "| |"), md
    metrics = sorted(sweep.rglob("metrics.json"))
    assert len(metrics) == 2
    tags = {}
    for m in metrics:
        d = json.loads(m.read_text())
        assert d["mpjpe_mm"] is not None and len(d["per_frame_mpjpe_mm"]) == 3
        tags[d["tags"].get("dataset")] = d["tags"]
    assert tags["h36m"]["subject"] == "S9" and tags["physio"]["patient"] == "p01"
