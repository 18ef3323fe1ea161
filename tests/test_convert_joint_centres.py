"""``convert keraal`` and ``convert c3d --mapping hdm05``: estimated joint centres beside a
video. The ground truth written must be the readers' estimates at the video frames' times,
and, projected through the converted camera, land on dots drawn where OpenCV projects those
estimates (within 2 px: some dots touch)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from system import SHARED_BVH, shared_file
from test_c3d import _body, _write
from test_convert import (
    VIDEO_FPS,
    H,
    W,
    project,
    worst_dot_error,
    write_dots,
    write_opencv_calibration,
)

from eetorch.convert.cli import main as cli_main
from eetorch.data import load_sequence
from eetorch.data.c3d import read_c3d_joints
from eetorch.data.keraal import read_keraal

pytest.importorskip("ezc3d")
N = 20  # video frames, 2 s at 10 fps
KERAAL = SHARED_BVH.parent / "exercises" / "G3-Vicon-CTK-P1T1-Unknown-C-0.txt"


def _video(tmp_path, joints, rate):
    """Dots at the projection of ``joints`` (N, 10, 3) sampled at ``rate`` at each frame time."""
    step = rate / VIDEO_FPS
    uv = [project(joints[int(round(i * step))], "cam_01") for i in range(N)]
    video = write_dots(tmp_path / "cam.mp4", uv, (W, H), VIDEO_FPS)
    return video, write_opencv_calibration(tmp_path / "cam.yml", "cam_01")


def _check(out, joints, rate):
    seq = load_sequence(out)
    assert len(seq) == N
    step = rate / VIDEO_FPS
    want = np.stack([joints[int(round(i * step))] for i in range(N)])
    np.testing.assert_allclose(seq.gt_joints, want, atol=1e-5)
    seq.close()
    err = worst_dot_error(out, lambda v: project(joints[int(round(v * step))], "cam_01"))
    # 2 px: the thorax, neck and head dots lie 6-8 px apart here, so their 5 px search windows
    # overlap and the centroids shift by up to 1.5 px; samples 0.1 s off miss by 28 px
    assert err < 2.0, err
    return json.loads((out / "source.json").read_text())


def test_hdm05_markers_beside_a_video(tmp_path, capsys):
    M, _, _ = _body(T=240)
    c3d = _write(tmp_path / "trial.c3d", M)
    est = read_c3d_joints(c3d)
    video, calib = _video(tmp_path, est.standard, 120.0)
    out = tmp_path / "seq"
    argv = ["c3d", str(c3d), str(out), "--mapping", "hdm05", "--video", str(video),
            "--calibration", str(calib), "--up", "z"]  # fmt: skip
    assert cli_main(argv) == 0
    src = _check(out, est.standard, 120.0)
    assert src["method"].startswith("hdm05") and "l_shoulder_fit_rms" in src["joint_centre_quality"]
    capsys.readouterr()
    del M["LUPA"]
    bad = _write(tmp_path / "bad.c3d", M)
    assert cli_main([*argv[:1], str(bad), str(tmp_path / "o2"), *argv[3:]]) == 2
    assert "bad.c3d: lacks the markers LUPA of the HDM05 marker set" in capsys.readouterr().err


@pytest.mark.shared_data
def test_keraal_table_beside_a_video(tmp_path, capsys):
    shared_file(KERAAL)
    # the real table, moved (mm) to stand where the test camera looks
    D = np.loadtxt(KERAAL).reshape(-1, 17, 7)
    D[..., :2] -= D[:, 13:14, :2].mean(axis=0)  # the hips target over the origin
    table = tmp_path / "ctk.txt"
    np.savetxt(table, D.reshape(len(D), -1), fmt="%.6f")
    est = read_keraal(table, fps=60.0)
    video, calib = _video(tmp_path, est.standard, 60.0)
    out = tmp_path / "ctk"
    argv = ["keraal", str(table), str(out), "--video", str(video), "--calibration", str(calib),
            "--up", "z", "--tag", "patient=g3"]  # fmt: skip
    assert cli_main(argv) == 0
    src = _check(out, est.standard, 60.0)
    assert src["converter"] == "keraal" and src["joint_centre_quality"]["l_elbow"] < 8
    assert json.loads((out / "sequence.json").read_text())["tags"]["patient"] == "g3"
    capsys.readouterr()
    short = tmp_path / "short.txt"
    short.write_text("1 2 3\n")
    assert cli_main(["keraal", str(short), str(tmp_path / "o"), "--video", str(video),
                     "--calibration", str(calib)]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert err == f"eetorch.convert: error: {short}:1: 3 values, expected 119 (17 targets x x y z qx qy qz qw)"  # fmt: skip
