"""``python -m eetorch.convert amc`` (an Acclaim motion rendered) and the one-line refusals of
``convert bvh`` for skeletons the mocap figure cannot be built from."""

from __future__ import annotations

import json

import numpy as np
import pytest
from system import SHARED_BVH, shared_file
from test_acclaim import TINY_ASF

from eetorch.convert.cli import main as cli_main
from eetorch.data import STANDARD_JOINTS, load_sequence
from eetorch.data.acclaim import read_acclaim
from eetorch.data.bvh import bvh_standard_joints, parse_bvh, write_bvh

EXERCISES = SHARED_BVH.parent / "exercises"


@pytest.mark.shared_data
def test_amc_renders_with_its_ground_truth(tmp_path, capsys):
    amc = shared_file(EXERCISES / "13_30.amc")
    out = tmp_path / "13_30"
    argv = ["amc", str(amc), str(out), "--start", "12.0", "--seconds", "1", "--max-frames", "3",
            "--size", "96x72", "--motion", "moving"]  # fmt: skip
    assert cli_main(argv) == 0
    assert capsys.readouterr().out.strip() == str(out)
    seq = load_sequence(out)
    info = json.loads((out / "synth.json").read_text())
    assert info["convention"] == "3dsmax" and info["clip"] == "13_30" and len(seq) == 3
    S = seq.gt_joints
    assert np.isfinite(S).all()
    assert S[0, STANDARD_JOINTS.index("head"), 2] > S[0, STANDARD_JOINTS.index("pelvis"), 2] + 0.3
    # the rendered subject is the captured one, up to the figure's own proportions: the
    # pelvis-to-head rise and the shoulder width of the AMC's standard joints within 15 %
    raw = bvh_standard_joints(read_acclaim(EXERCISES / "13.asf", amc))[int(12.0 * 120)]
    J = STANDARD_JOINTS.index

    def rise(x):
        return x[J("head"), 2] - x[J("pelvis"), 2]

    def width(x):
        return np.linalg.norm(x[J("l_shoulder")] - x[J("r_shoulder")])

    assert rise(S[0]) == pytest.approx(rise(raw), rel=0.15)
    assert width(S[0]) == pytest.approx(width(raw), rel=0.15)


def test_amc_bad_inputs_one_line(tmp_path, capsys):
    amc = tmp_path / "7_01.amc"
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 0\n")
    assert cli_main(["amc", str(amc), str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"eetorch.convert: error: {tmp_path / '7.asf'}: ASF skeleton not found (give it with --asf FILE)"  # fmt: skip
    asf = tmp_path / "tiny.asf"
    asf.write_text(TINY_ASF)
    amc.write_text(":FULLY-SPECIFIED\n:DEGREES\n1\nroot 0 0 0 0 0 0\nupper 0 0\nlower 0\n")
    assert cli_main(["amc", str(amc), str(tmp_path / "o"), "--asf", str(asf)]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"eetorch.convert: error: {amc}:5: bone 'upper' needs 3 numbers, got 2"
    assert cli_main(["amc", str(tmp_path / "none.amc"), str(tmp_path / "o")]) == 2
    assert "none.amc: AMC file not found" in capsys.readouterr().err


_MIXAMO = ["Hips", "Spine", "Spine1", "Spine2", "Neck", "Head", "HeadTop_End",
           "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand",
           "RightShoulder", "RightArm", "RightForeArm", "RightHand",
           "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot"]  # fmt: skip


def _chain_bvh(path, names, prefix=""):
    """A BVH whose joints form one chain (names only matter here), two frames."""
    lines = ["HIERARCHY"]
    for k, n in enumerate(names):
        lines += [("ROOT " if k == 0 else "JOINT ") + prefix + n, "{", "OFFSET 0 1 0"]
        lines.append("CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
                     if k == 0 else "CHANNELS 3 Zrotation Yrotation Xrotation")  # fmt: skip
    lines += ["End Site", "{", "OFFSET 0 1 0", "}"] + ["}"] * len(names)
    n_ch = 6 + 3 * (len(names) - 1)
    lines += ["MOTION", "Frames: 2", "Frame Time: 0.04"] + [" ".join(["0"] * n_ch)] * 2
    path.write_text("\n".join(lines) + "\n")
    return path


def test_bvh_namings_recognised_or_refused_in_one_line(tmp_path, capsys):
    mixamo = _chain_bvh(tmp_path / "mixamo.bvh", _MIXAMO, prefix="mixamorig:")
    assert len(bvh_standard_joints(parse_bvh(mixamo))) == 2  # the naming is recognised
    assert cli_main(["bvh", str(mixamo), str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err
    # the hand-built rig has no toes: the figure cannot be built, said in one line
    assert err.startswith(f"eetorch.convert: error: {mixamo}: no joint for the mocap figure's l_toe_end in this Mixamo skeleton")  # fmt: skip
    other = _chain_bvh(tmp_path / "other.bvh", ["pelvis", "spine", "head"])
    assert cli_main(["bvh", str(other), str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "the skeleton follows none of the known namings" in err
    assert "Mixamo, LAFAN1, Bandai-Namco" in err and "joint mapping file" in err


def test_acclaim_bvh_written_and_read_back(tmp_path):
    """What convert amc renders: the BVH written by write_bvh, read back, same joints."""
    asf = tmp_path / "tiny.asf"
    asf.write_text(TINY_ASF)
    amc = tmp_path / "tiny_01.amc"
    amc.write_text(":DEGREES\n1\nroot 1 2 3 10 20 30\nupper 40 -50 60\nlower -70\n")
    b = read_acclaim(asf, amc)
    back = parse_bvh(write_bvh(b, tmp_path / "x.bvh"))
    assert back.names == b.names
    np.testing.assert_allclose(back.motion, b.motion, atol=1e-6)
