"""Joint tables (CSV / NPZ with a mapping file) beside a video (eetorch.convert.table).

Each test writes a depth-camera style table of a subject who walks and raises the left arm
(:func:`test_convert.standard_at`) in the table's own frame and units, a video with a dot
where OpenCV projects each standard joint, and the camera's calibration in the table's
frame. The converted ground truth, projected through the converted camera, must land on the
dots within 0.5 px; declaring the wrong up axis or units, or shifting the table by one frame,
must make that check fail.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from test_convert import (
    VIDEO_FPS,
    project,
    standard_at,
    worst_dot_error,
    write_dot_video,
    write_opencv_calibration,
)

from eetorch.convert import up_rotation
from eetorch.convert.cli import main as cli_main
from eetorch.convert.table import convert_table, read_table, read_table_mapping
from eetorch.data import STANDARD_JOINTS, load_sequence

TABLE_RATE = 30.0
N_SAMPLES = 60  # 2 s at 30 Hz under a 20-frame, 10 fps video
KINECT = {  # table joint -> standard joint it sits on (pelvis: the two hips around it)
    "SpineShoulder": "thorax", "Neck": "neck", "Head": "head",
    "ShoulderLeft": "l_shoulder", "ShoulderRight": "r_shoulder", "ElbowLeft": "l_elbow",
    "ElbowRight": "r_elbow", "WristLeft": "l_wrist", "WristRight": "r_wrist",
}  # fmt: skip
HIP = np.array([0.1, 0.0, 0.0])


def kinect_joints(t: float) -> dict[str, np.ndarray]:
    """The table's joints at ``t`` seconds, z-up world metres."""
    J = dict(zip(STANDARD_JOINTS, standard_at(t)))
    out = {name: J[std] for name, std in KINECT.items()}
    out["HipLeft"], out["HipRight"] = J["pelvis"] + HIP, J["pelvis"] - HIP
    return out


MAPPING_JOINTS = {
    "pelvis": ["HipLeft", "HipRight"],
    **{std: [name] for name, std in KINECT.items()},
}


def write_mapping(path, **fields):
    """A mapping file (YAML) of the table: ``fields`` as given plus the joints."""
    lines = [f"{k}: {json.dumps(v)}" for k, v in fields.items()]
    lines.append("joints:")
    lines += [f"  {j}: {json.dumps(v)}" for j, v in MAPPING_JOINTS.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def write_csv(path, Q, scale=1000.0, t0_ms=5000.0, blank=(), zero=()):
    """A y-up (``Q``) table in mm, ``Joint_X`` columns, a ms timestamp starting at ``t0_ms``;
    ``blank`` / ``zero``: (sample, joint) pairs left empty / written as 0, 0, 0."""
    names = list(kinect_joints(0.0))
    head = ["Timestamp"] + [f"{n}_{a}" for n in names for a in "XYZ"]
    rows = [",".join(head)]
    for k in range(N_SAMPLES):
        J = kinect_joints(k / TABLE_RATE)
        cells = [f"{t0_ms + 1000.0 * k / TABLE_RATE:.4f}"]
        for n in names:
            if (k, n) in blank:
                cells += ["", "", ""]
            elif (k, n) in zero:
                cells += ["0", "0", "0"]
            else:
                cells += [f"{c * scale:.6f}" for c in Q @ J[n]]
        rows.append(",".join(cells))
    path.write_text("\n".join(rows) + "\n")
    return path


def _case(tmp_path, lab_up="y"):
    Q = up_rotation(lab_up).T  # z-up world -> table frame
    table = write_csv(tmp_path / "session.csv", Q, blank={(9, "ElbowRight")}, zero={(12, "Head")})
    mapping = write_mapping(
        tmp_path / "kinect.yaml", units="mm", up=lab_up, time="Timestamp",
        time_scale=0.001, time_zero="first",
    )  # fmt: skip
    video = write_dot_video(tmp_path / "rgb.mp4", "cam_01")
    calib = write_opencv_calibration(tmp_path / "rgb.yml", "cam_01", Q=Q)
    return table, mapping, video, calib


def _want(v):
    return project(standard_at(v / VIDEO_FPS), "cam_01")


def test_csv_table_reprojects_onto_the_dots(tmp_path):
    table, mapping, video, calib = _case(tmp_path)
    out = convert_table(table, tmp_path / "seq", mapping=mapping, video=video, calibration=calib)
    seq = load_sequence(out)
    assert len(seq) == 20 and seq.fps == VIDEO_FPS
    want = np.stack([standard_at(i / VIDEO_FPS) for i in range(20)])
    want[3, STANDARD_JOINTS.index("r_elbow")] = np.nan  # sample 9 (0.3 s): cells empty
    want[4, STANDARD_JOINTS.index("head")] = np.nan  # sample 12 (0.4 s): written as 0, 0, 0
    np.testing.assert_allclose(seq.gt_joints, want, atol=1e-6)
    seq.close()
    assert worst_dot_error(out, _want) < 0.5 and _upright(out)
    src = json.loads((out / "source.json").read_text())
    assert src["up"] == "y" and src["units"] == "mm" and src["sample_of_frame"][:3] == [0, 3, 6]
    assert src["mapping"]["pelvis"] == {"HipLeft": 0.5, "HipRight": 0.5}
    meta = json.loads((out / "sequence.json").read_text())
    assert meta["tags"] == {"converter": "table", "table": "session"}


def test_npz_table_with_names_and_a_rate(tmp_path):
    names = list(kinect_joints(0.0))
    X = np.stack([[kinect_joints(k / TABLE_RATE)[n] for n in names] for k in range(N_SAMPLES)])
    np.savez(tmp_path / "skel.npz", joints=X, joint_names=np.array(names))
    mapping = write_mapping(tmp_path / "m.yaml", units="m", up="z", rate=TABLE_RATE)
    video = write_dot_video(tmp_path / "rgb.mp4", "cam_01")
    calib = write_opencv_calibration(tmp_path / "rgb.yml", "cam_01")
    out = convert_table(tmp_path / "skel.npz", tmp_path / "seq", mapping=mapping, video=video,
                        calibration=calib, every=2)  # fmt: skip
    seq = load_sequence(out)
    assert len(seq) == 10 and seq.fps == VIDEO_FPS / 2
    np.testing.assert_allclose(seq.gt_joints[3], standard_at(6 / VIDEO_FPS), atol=1e-9)
    seq.close()
    assert worst_dot_error(out, _want) < 0.5


def _upright(seq_dir) -> bool:
    """The converted world is z-up: the head is well above the pelvis."""
    seq = load_sequence(seq_dir)
    d = seq.gt_joints[:, STANDARD_JOINTS.index("head")] - seq.gt_joints[:, 0]
    seq.close()
    return bool(np.nanmean(d[:, 2]) > 0.5)


@pytest.mark.parametrize("wrong", ["axes", "units", "one frame late", "up axis"])
def test_the_checks_catch_a_wrong_axis_unit_frame_or_up_axis(tmp_path, wrong):
    table, mapping, video, calib = _case(tmp_path)
    good = dict(units="mm", up="y", time="Timestamp", time_scale=0.001, time_zero="first")
    kw = {}
    if wrong == "axes":  # the columns' axes declared in the wrong order (a mirror image)
        write_mapping(mapping, **good, axes=["X", "Z", "Y"])
    elif wrong == "units":  # millimetres read as centimetres
        write_mapping(mapping, **{**good, "units": "cm"})
    elif wrong == "one frame late":
        kw["time_offset"] = 1.0 / VIDEO_FPS
    else:  # the y-up table declared z-up: points and camera turn together, so projections
        write_mapping(mapping, **{**good, "up": "z"})  # agree, but the world lies on its side
    out = convert_table(table, tmp_path / "seq", mapping=mapping, video=video,
                        calibration=calib, **kw)  # fmt: skip
    if wrong == "up axis":
        assert worst_dot_error(out, _want) < 0.5 and not _upright(out)
    else:
        assert worst_dot_error(out, _want) > 2.0


def test_read_table_against_the_values_written(tmp_path):
    Q = up_rotation("y").T
    table = write_csv(tmp_path / "t.csv", Q)
    m = read_table_mapping(write_mapping(tmp_path / "m.yaml", units="mm", time="Timestamp",
                                         time_scale=0.001))  # fmt: skip
    t = read_table(table, m)
    assert t.names[:2] == ("HipLeft", "HipRight") and t.positions.shape == (N_SAMPLES, 11, 3)
    np.testing.assert_allclose(t.times, 5.0 + np.arange(N_SAMPLES) / TABLE_RATE, atol=1e-9)
    k = 7
    np.testing.assert_allclose(t.positions[k, 2], Q @ kinect_joints(k / TABLE_RATE)["SpineShoulder"], atol=1e-9)  # fmt: skip


def _edit_csv(table, line, column, value):
    rows = table.read_text().splitlines()
    head = rows[0].split(",")
    cells = rows[line - 1].split(",")
    cells[head.index(column)] = value
    rows[line - 1] = ",".join(cells)
    table.write_text("\n".join(rows) + "\n")


@pytest.mark.parametrize(
    "edit, what",
    [
        ("cell", "session.csv: line 5: column Neck_Y must be a number, got 'n/a'"),
        ("column", "session.csv: no column 'Head_z'"),
        ("units", "kinect.yaml: units must be one of m, cm, mm, got 'inch'"),
        ("joint", "kinect.yaml: joints: missing joint(s) neck"),
        ("time", "session.csv: time column Timestamp must increase"),
        ("key", "kinect.yaml: unknown key(s) fps"),
    ],
)
def test_malformed_table_or_mapping_is_one_line_naming_file_and_field(tmp_path, capsys, edit, what):
    table, mapping, video, calib = _case(tmp_path)
    if edit == "cell":
        _edit_csv(table, 5, "Neck_Y", "n/a")
    elif edit == "column":
        table.write_text(table.read_text().replace("Head_Z", "Head_W", 1))
    elif edit == "units":
        mapping.write_text(mapping.read_text().replace('"mm"', '"inch"'))
    elif edit == "joint":
        mapping.write_text(mapping.read_text().replace("  neck:", "  # neck:"))
    elif edit == "time":
        _edit_csv(table, 8, "Timestamp", "0")
    else:
        mapping.write_text(mapping.read_text() + "fps: 30\n")
    args = ["table", str(table), str(tmp_path / "seq"), "--mapping", str(mapping),
            "--video", str(video), "--calibration", str(calib)]  # fmt: skip
    assert cli_main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("eetorch.convert: error: ") and what in err, err


def test_malformed_table_through_the_module_entry_point(tmp_path):
    table, mapping, video, calib = _case(tmp_path)
    _edit_csv(table, 4, "WristLeft_X", "1.2.3")
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.convert", "table", str(table), str(tmp_path / "seq"),
         "--mapping", str(mapping), "--video", str(video), "--calibration", str(calib)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2
    assert r.stderr == (
        f"eetorch.convert: error: {table}: line 4: column WristLeft_X must be a number, "
        "got '1.2.3'\n"
    )
