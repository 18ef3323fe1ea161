"""Tests of the KERAAL target-table reader and its joint-centre estimates (eetorch.data.keraal).

References: synthetic rigid segments turning about a joint centre chosen here (a ball joint
and a hinge), and on the real table the facts any correct reading must show (the segments
keep their lengths, the subject's left is on its left, the arms go up above the shoulders).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import assert_refused
from scipy.spatial.transform import Rotation
from system import SHARED_BVH, shared_file

from eetorch.data.keraal import (
    KERAAL_TARGETS,
    KeraalFormatError,
    parse_keraal,
    read_keraal,
    score_joint_centre,
)
from eetorch.data.sequence import STANDARD_JOINTS

TABLE = SHARED_BVH.parent / "exercises" / "G3-Vicon-CTK-P1T1-Unknown-C-0.txt"


def _two_segments(rng, T=200, hinge=False):
    """Segment a (moving about) and b joined at a centre; targets 12 cm and 10 cm from it."""
    Ra = Rotation.from_rotvec(rng.normal(scale=0.3, size=(T, 3))).as_matrix()
    pa = rng.normal(scale=0.05, size=(T, 3)) + [0, 0, 1.0]
    ca = np.array([0.02, -0.12, 0.03])  # the centre in a's frame
    cb = np.array([-0.01, 0.10, 0.04])  # and in b's
    centre = pa + Ra @ ca
    if hinge:
        ang = np.linspace(0, 2.0, T)
        local = Rotation.from_rotvec(ang[:, None] * np.array([1.0, 0, 0])).as_matrix()
    else:
        local = Rotation.from_rotvec(rng.normal(scale=0.6, size=(T, 3))).as_matrix()
    Rb = Ra @ local
    pb = centre - Rb @ cb
    return pa, Ra, pb, Rb, centre, ca, cb


def test_score_recovers_ball_joint():
    rng = np.random.default_rng(0)
    pa, Ra, pb, Rb, centre, ca, cb = _two_segments(rng)
    jc = score_joint_centre(pa, Ra, pb, Rb)
    assert jc.unobserved == 0
    np.testing.assert_allclose(jc.offset_a, ca, atol=1e-9)
    np.testing.assert_allclose(jc.offset_b, cb, atol=1e-9)
    np.testing.assert_allclose(jc.positions, centre, atol=1e-9)
    assert jc.rms < 1e-9
    # 2 mm noise on the targets: the centre within a few mm
    noisy = score_joint_centre(
        pa + rng.normal(scale=0.002, size=pa.shape),
        Ra,
        pb + rng.normal(scale=0.002, size=pb.shape),
        Rb,
    )
    assert np.linalg.norm(noisy.positions - centre, axis=1).mean() < 0.003
    assert 0.001 < noisy.rms < 0.006


def test_score_hinge_takes_axis_position_from_prior():
    rng = np.random.default_rng(1)
    pa, Ra, pb, Rb, centre, ca, cb = _two_segments(rng, hinge=True)
    axis = Ra[:, :, 0]  # the hinge axis, world
    prior = centre + 0.03 * axis  # a prior 3 cm along the axis
    jc = score_joint_centre(pa, Ra, pb, Rb, prior=prior)
    assert jc.unobserved >= 1
    assert jc.rms < 1e-9  # any point of the axis is fixed in both
    off = jc.positions - centre
    along = np.sum(off * axis, axis=1)
    np.testing.assert_allclose(off - along[:, None] * axis, 0.0, atol=1e-9)  # on the axis
    np.testing.assert_allclose(along, 0.03, atol=1e-6)  # where the prior puts it


def _row(rng):
    pos = rng.normal(scale=300.0, size=(17, 3))
    q = Rotation.random(17, random_state=1).as_quat()
    return np.concatenate([pos, q], axis=1).reshape(-1)


def test_parse_synthetic_table(tmp_path):
    rng = np.random.default_rng(2)
    rows = np.stack([_row(rng) for _ in range(3)])
    p = tmp_path / "t.txt"
    p.write_text("\r\n".join(" ".join(f"{v:.6f}" for v in r) + " " for r in rows) + "\r\n")
    t = parse_keraal(p, fps=30.0)
    assert t.num_frames == 3 and t.fps == 30.0
    np.testing.assert_allclose(t.positions, rows.reshape(3, 17, 7)[..., :3] / 1000, atol=1e-9)
    q = rows.reshape(3, 17, 7)[1, 4, 3:]  # chest, scalar-last
    np.testing.assert_allclose(t.rotations[1, 4], Rotation.from_quat(q).as_matrix(), atol=1e-6)


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda t: t.rsplit(" ", 1)[0] + "\n", "118 values, expected 119"),
        (lambda t: t.replace(t.split()[5], "abc", 1), "'abc' is not a number"),
        (lambda t: t.replace(t.split()[0], "nan", 1), "must be finite"),
        (
            lambda t: " ".join(["0"] * 119) + "\n",
            "quaternion of target 0 (r_forearm) has norm 0.0000",
        ),
    ],
)
def test_malformed_table_refused_in_one_line(tmp_path, edit, words):
    rng = np.random.default_rng(3)
    good = " ".join(f"{v:.6f}" for v in _row(rng)) + "\n"
    p = tmp_path / "bad.txt"
    p.write_text(good + edit(good))
    assert_refused(KeraalFormatError, f"{p}:2", words, parse_keraal, p)


@pytest.fixture(scope="module")
def table():
    return parse_keraal(shared_file(TABLE))


@pytest.mark.shared_data
def test_real_table_convention(table):
    """Quaternions scalar last, target -> lab: the elbows' centres then agree to mm; read
    scalar first or as lab -> target they are 6-12 cm apart."""
    assert table.num_frames == 390 and table.positions.shape == (390, 17, 3)
    good = score_joint_centre(*table.target("r_arm"), *table.target("r_forearm"))
    pa, Ra = table.target("r_arm")
    pb, Rb = table.target("r_forearm")
    swapped = score_joint_centre(pa, np.swapaxes(Ra, 1, 2), pb, np.swapaxes(Rb, 1, 2))
    assert good.rms < 0.01 < 0.05 < swapped.rms


@pytest.mark.shared_data
def test_real_table_standard_joints(table):
    est = read_keraal(TABLE)
    S = est.standard
    assert S.shape == (390, len(STANDARD_JOINTS), 3) and np.isfinite(S).all()
    q = est.quality()
    assert max(q["l_elbow"], q["r_elbow"], q["l_wrist"], q["r_wrist"]) < 8.0
    assert max(q["l_shoulder"], q["r_shoulder"]) < 20.0
    J = STANDARD_JOINTS.index
    for side in "lr":  # the estimated bones keep their lengths (rigid arms)
        for a, b, lo, hi in (("shoulder", "elbow", 0.25, 0.38), ("elbow", "wrist", 0.18, 0.3)):
            d = np.linalg.norm(S[:, J(f"{side}_{a}")] - S[:, J(f"{side}_{b}")], axis=1)
            assert lo < d.mean() < hi and d.std() < 0.005
    width = np.linalg.norm(S[:, J("l_shoulder")] - S[:, J("r_shoulder")], axis=1)
    assert 0.25 < width.mean() < 0.45
    # upright: pelvis < thorax < neck < head
    z = S[:, :, 2].mean(axis=0)
    assert z[J("pelvis")] < z[J("thorax")] < z[J("neck")] < z[J("head")]
    # the subject's left is on its left: (left - right shoulder) x up is where the knees point
    # (the subject sits: thighs level, from the hips target to the knees; shins hang down)
    left = S[:, J("l_shoulder")] - S[:, J("r_shoulder")]
    facing = np.cross(left, [0.0, 0.0, 1.0]).mean(axis=0)
    knees = sum(table.target(f"{s}_thigh")[0] - table.target("hips")[0] for s in "lr").mean(0)
    facing[2] = knees[2] = 0.0
    assert facing @ knees / np.linalg.norm(facing) / np.linalg.norm(knees) > 0.8
    # both arms raised, hands beside the head: the wrists go above the shoulders
    for side in "lr":
        assert (S[:, J(f"{side}_wrist"), 2] - S[:, J(f"{side}_shoulder"), 2]).max() > 0.1


def test_target_names():
    assert len(KERAAL_TARGETS) == 17 and KERAAL_TARGETS[14] == "head"
