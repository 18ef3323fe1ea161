"""Tests of the Acclaim ASF/AMC reader (eetorch.data.acclaim).

References, each independent of the reader's code:

- forward kinematics worked out by hand on a two-bone chain (the positions in
  :data:`HAND_FK` are written down from the rotation matrices, not computed by scipy);
- the same chain with rotations built from explicit ``Rx``/``Ry``/``Rz`` matrices (the Acclaim
  formula ``G = G_parent C M C^-1`` written out in numpy);
- the ASF's own bone vectors (``length * direction``) at its zero pose, and cgspeed's BVH
  conversion of subject 13 (``../shared/data/bvh/cmu_13_26.bvh``), whose OFFSETs are those
  bone vectors rounded to 5 decimals;
- the frame counts of the CMU trials given in ``../shared/data/exercises/README.md``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers import assert_refused
from system import SHARED_BVH

from eetorch.data.acclaim import (
    ASF_TO_3DSMAX,
    AcclaimFormatError,
    acclaim_forward_kinematics,
    acclaim_to_bvh,
    asf_units,
    parse_amc,
    parse_asf,
    read_acclaim,
)
from eetorch.data.bvh import (
    CMU_SCALE,
    STANDARD_JOINTS,
    bvh_convention,
    bvh_forward_kinematics,
    bvh_global_positions,
    bvh_standard_joints,
    parse_bvh,
    write_bvh,
)
from eetorch.errors import InputError

EXERCISES = SHARED_BVH.parent / "exercises"
TRIALS = {"13_29": 4592, "13_30": 2465, "14_14": 4653, "14_20": 4644}
"""CMU trial -> frames (../shared/data/exercises/README.md)."""

TINY_ASF = """# a two-bone chain: root -> upper -> lower
:version 1.10
:name tiny
:units
  mass 1.0
  length 0.45
  angle deg
:documentation
   hand-written for tests/test_acclaim.py
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 1 0 0
     length 2
     axis 0 0 90 XYZ
    dof rx ry rz
    limits (-180 180)
           (-180 180)
           (-180 180)
  end
  begin
     id 2
     name lower
     direction 0 -2 0
     length 3
     axis 30 0 0 XYZ
    dof rx
    limits (-180 180)
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""

TINY_FRAMES = [
    # root tx ty tz rx ry rz; upper rx ry rz; lower rx
    ([1, 2, 3, 0, 0, 0], [0, 0, 0], [0]),
    ([0, 0, 0, 0, 90, 0], [0, 0, 0], [0]),
    ([0, 0, 0, 0, 0, 0], [90, 0, 0], [90]),
    ([0.5, -1, 2, 10, -20, 30], [40, -50, 60], [-70]),
]

HAND_FK = {
    # frame -> (start of upper = root position, end of upper, end of lower), file units
    # 0: zero rotations: the bones' own vectors from the root at (1, 2, 3)
    0: ([1, 2, 3], [3, 2, 3], [3, -1, 3]),
    # 1: root yaw ry = 90 turns +x into -z; the lower bone along -y is on the axis
    1: ([0, 0, 0], [0, 0, -2], [0, -3, -2]),
    # 2: upper's rx = 90 is about its own x axis, which its axis (0 0 90) turns onto global y:
    #    a turn of 90 about y takes the upper bone (+x) to -z. lower's rx = 90 is about its
    #    x axis (axis 30 0 0 keeps x): Rx(90) takes -y to -z, then the parent's Ry(90) takes
    #    -z to -x: lower ends at (0, 0, -2) + 3 (-1, 0, 0).
    2: ([0, 0, 0], [0, 0, -2], [-3, 0, -2]),
}


def _rx(a):
    c, s = np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a))
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _ry(a):
    c, s = np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a))
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rz(a):
    c, s = np.cos(np.deg2rad(a)), np.sin(np.deg2rad(a))
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _reference_chain(frame) -> np.ndarray:
    """The tiny chain's (upper start, upper end, lower end) by the Acclaim formula, numpy only."""
    (tx, ty, tz, rx, ry, rz), (ux, uy, uz), (lx,) = frame
    G_root = _rz(rz) @ _ry(ry) @ _rx(rx)  # "dof rx ry rz": x applied first
    C_up = _rz(90)  # axis 0 0 90 XYZ
    G_up = G_root @ C_up @ (_rz(uz) @ _ry(uy) @ _rx(ux)) @ C_up.T
    C_lo = _rx(30)  # axis 30 0 0 XYZ
    G_lo = G_up @ C_lo @ _rx(lx) @ C_lo.T
    p0 = np.array([tx, ty, tz], dtype=float)
    p1 = p0 + G_up @ (2 * np.array([1.0, 0, 0]))
    p2 = p1 + G_lo @ (3 * np.array([0, -1.0, 0]))
    return np.stack([p0, p1, p2])


def _amc_text(frames) -> str:
    lines = [":FULLY-SPECIFIED", ":DEGREES"]
    for k, (root, up, lo) in enumerate(frames, 1):
        lines += [str(k), "root " + " ".join(map(str, root)), "upper " + " ".join(map(str, up))]
        lines += ["lower " + " ".join(map(str, lo))]
    return "\n".join(lines) + "\n"


@pytest.fixture
def tiny(tmp_path):
    asf = tmp_path / "tiny.asf"
    amc = tmp_path / "tiny_01.amc"
    asf.write_text(TINY_ASF)
    amc.write_text(_amc_text(TINY_FRAMES))
    return asf, amc


def _exercises(*names: str):
    missing = [n for n in names if not (EXERCISES / n).is_file()]
    if missing:
        pytest.skip(f"{EXERCISES}: no {', '.join(missing)}")
    return [EXERCISES / n for n in names]


# ---------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------


def test_parse_tiny(tiny):
    asf = parse_asf(tiny[0])
    assert asf.names == ["root", "upper", "lower"]
    np.testing.assert_array_equal(asf.parents, [-1, 0, 1])
    np.testing.assert_allclose(asf.directions[2], [0, -1, 0])  # normalised
    np.testing.assert_array_equal(asf.lengths, [0, 2, 3])
    assert asf.dofs == [("tx", "ty", "tz", "rx", "ry", "rz"), ("rx", "ry", "rz"), ("rx",)]
    assert asf_units(asf) == pytest.approx(0.0254 / 0.45)
    assert asf_units(asf) == pytest.approx(CMU_SCALE, rel=1e-5)
    amc = parse_amc(tiny[1], asf)
    assert amc.num_frames == len(TINY_FRAMES)
    np.testing.assert_array_equal(amc.values["upper"][3], [40, -50, 60])


def test_radians_and_root_order(tmp_path):
    """``:RADIANS`` AMC angles and a root ``order`` other than the default are honoured."""
    asf = tmp_path / "r.asf"
    asf.write_text(TINY_ASF.replace("order TX TY TZ RX RY RZ", "order RX RY RZ TX TY TZ"))
    frames = [([*r[3:], *r[:3]], u, lo) for r, u, lo in TINY_FRAMES]
    rad = [([*np.deg2rad(r[:3]), *r[3:]], np.deg2rad(u), np.deg2rad(lo)) for r, u, lo in frames]
    amc = tmp_path / "r.amc"
    amc.write_text(_amc_text(rad).replace(":DEGREES", ":RADIANS"))
    skel = parse_asf(asf)
    _, start, end = acclaim_forward_kinematics(skel, parse_amc(amc, skel), scale=1.0)
    for f, frame in enumerate(TINY_FRAMES):
        ref = _reference_chain(frame)
        np.testing.assert_allclose(end[f], ref, atol=1e-9)


# ---------------------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------------------


def test_fk_two_bone_chain_by_hand(tiny):
    skel = parse_asf(tiny[0])
    _, start, end = acclaim_forward_kinematics(skel, parse_amc(tiny[1], skel), scale=1.0)
    for f, (p0, p1, p2) in HAND_FK.items():
        np.testing.assert_allclose(start[f, 1], p0, atol=1e-12)
        np.testing.assert_allclose(end[f, 1], p1, atol=1e-12)
        np.testing.assert_allclose(start[f, 2], p1, atol=1e-12)
        np.testing.assert_allclose(end[f, 2], p2, atol=1e-12)


def test_fk_matches_numpy_formula(tiny):
    skel = parse_asf(tiny[0])
    amc = parse_amc(tiny[1], skel)
    s = asf_units(skel)
    _, _, end = acclaim_forward_kinematics(skel, amc)  # metres
    for f, frame in enumerate(TINY_FRAMES):
        np.testing.assert_allclose(end[f], s * _reference_chain(frame), atol=1e-12)


def test_zero_pose_is_the_asf_bone_vectors(tiny):
    skel = parse_asf(tiny[0])
    amc = parse_amc(tiny[1], skel)
    zero = dataclasses.replace(amc, values={k: np.zeros_like(v) for k, v in amc.values.items()})
    _, start, end = acclaim_forward_kinematics(skel, zero, scale=1.0)
    vectors = skel.lengths[:, None] * skel.directions
    np.testing.assert_allclose(end - start, np.broadcast_to(vectors, end.shape), atol=1e-12)


def test_bvh_of_chain_matches_acclaim_fk(tiny, tmp_path):
    """acclaim_to_bvh: joints at the bones' starts, End Sites at leaf ends, same motion; and
    written as a file and read back (what ``convert amc`` would do) it is the same to 1e-6."""
    skel = parse_asf(tiny[0])
    amc = parse_amc(tiny[1], skel)
    G, start, end = acclaim_forward_kinematics(skel, amc, scale=1.0)
    b = acclaim_to_bvh(skel, amc, fps=60.0, names={"root": "root"})
    assert b.names == ["root", "upper", "lower", "lower_End"]
    assert b.fps == pytest.approx(60.0)
    f = asf_units(skel) / CMU_SCALE  # the BVH is in CMU units
    R, X = bvh_forward_kinematics(b, scale=1.0 / f)
    np.testing.assert_allclose(X[:, :3], start, atol=1e-12)
    np.testing.assert_allclose(X[:, 3], end[:, 2], atol=1e-12)
    np.testing.assert_allclose(R[:, :3], G, atol=1e-12)
    back = parse_bvh(write_bvh(b, tmp_path / "chain.bvh", precision=9))
    np.testing.assert_allclose(bvh_forward_kinematics(back, 1.0 / f)[1], X, atol=1e-6)


# ---------------------------------------------------------------------------------------
# Malformed files: one line, naming the file, the line and the field
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("old", "new", "line", "words"),
    [
        ("     length 3\n", "", 27, "bone without length"),
        ("direction 1 0 0", "direction 1 0", 19, "direction needs 3 numbers"),
        ("length 2\n", "length two\n", 20, "length must be numbers"),
        ("dof rx\n", "dof rx tx\n", 33, "dof 'tx' not supported"),
        ("upper lower\n", "upper lowr\n", 39, "unknown bone 'lowr'"),
        ("angle deg", "angle grad", 7, "angle must be deg or rad"),
        ("     axis 30 0 0 XYZ", "     axis 30 0 0 XYX", 32, "axis needs three angles"),
    ],
)
def test_malformed_asf_refused_in_one_line(tmp_path, old, new, line, words):
    p = tmp_path / "bad.asf"
    assert old in TINY_ASF
    p.write_text(TINY_ASF.replace(old, new, 1))
    err = assert_refused(AcclaimFormatError, f"{p}:{line}", words, parse_asf, p)
    assert isinstance(err, InputError)


@pytest.mark.parametrize(
    ("edit", "line", "words"),
    [
        (lambda t: t.replace("upper 0 0 0\n", "upper 0 0\n", 1), 5, "bone 'upper' needs 3 numbers"),
        (lambda t: t.replace("lower 0\n", "", 1), 3, "frame 1 lacks bone 'lower'"),
        (lambda t: t.replace("\n2\n", "\n3\n", 1), 7, "frame number 3, expected 2"),
        (lambda t: t.replace("lower 0\n", "lowr 0\n", 1), 6, "unknown bone 'lowr'"),
        (lambda t: t.replace("upper 0 0 0\n", "upper 0 nan 0\n", 1), 5, "must be finite"),
        (lambda t: t.replace("upper 0 0 0\n", "upper 0 x 0\n", 1), 5, "must be numbers"),
    ],
)
def test_malformed_amc_refused_in_one_line(tiny, tmp_path, edit, line, words):
    skel = parse_asf(tiny[0])
    p = tmp_path / "bad.amc"
    p.write_text(edit(_amc_text(TINY_FRAMES)))
    assert_refused(AcclaimFormatError, f"{p}:{line}", words, parse_amc, p, skel)


def test_missing_file_refused(tmp_path):
    with pytest.raises(AcclaimFormatError, match=r"nope\.asf: cannot read"):
        parse_asf(tmp_path / "nope.asf")


# ---------------------------------------------------------------------------------------
# The CMU files of ../shared/data/exercises
# ---------------------------------------------------------------------------------------

# cgspeed MB joint whose OFFSET is the vector of this ASF bone (13_26 is subject 13; cgspeed
# drops the ASF's thorax bone, so the neck and clavicle joints sit on upperback's end there)
MB_OFFSET_OF_BONE = {
    "lhipjoint": "LeftUpLeg", "lfemur": "LeftLeg", "ltibia": "LeftFoot", "lfoot": "LeftToeBase",
    "ltoes": "LeftToeBase_End", "rhipjoint": "RightUpLeg", "rfemur": "RightLeg",
    "rtibia": "RightFoot", "rfoot": "RightToeBase", "rtoes": "RightToeBase_End",
    "lowerback": "Spine", "upperback": "Spine1", "lowerneck": "Neck1", "upperneck": "Head",
    "head": "Head_End", "lclavicle": "LeftArm", "lhumerus": "LeftForeArm",
    "lradius": "LeftHand", "rclavicle": "RightArm", "rhumerus": "RightForeArm",
    "rradius": "RightHand",
}  # fmt: skip


@pytest.mark.shared_data
def test_cmu13_bone_vectors_match_cgspeed_conversion():
    asf_path, mb_path = _exercises("13.asf")[0], SHARED_BVH / "cmu_13_26.bvh"
    skel = parse_asf(asf_path)
    mb = parse_bvh(mb_path)
    assert skel.num_bones == 31 and sum(len(d) for d in skel.dofs) == 62  # README: 31, 62
    for bone, joint in MB_OFFSET_OF_BONE.items():
        vec = skel.lengths[skel.index(bone)] * skel.directions[skel.index(bone)]
        np.testing.assert_allclose(mb.offsets[mb.index(joint)], vec, atol=2e-5, err_msg=bone)
    # and the BVH made from the ASF has those vectors as OFFSETs of the bones' end joints
    zero = parse_amc(_exercises("13_30.amc")[0], skel)
    b = acclaim_to_bvh(skel, zero)
    for bone in ("lfemur", "ltibia", "lhumerus", "upperneck"):
        child = skel.names[list(skel.parents).index(skel.index(bone))]
        vec = skel.lengths[skel.index(bone)] * skel.directions[skel.index(bone)]
        f = asf_units(skel) / CMU_SCALE
        np.testing.assert_allclose(b.offsets[b.index(ASF_TO_3DSMAX[child])], f * vec, atol=1e-12)


@pytest.fixture(scope="module")
def trial_13_30():
    asf, amc = _exercises("13.asf", "13_30.amc")
    skel = parse_asf(asf)
    return skel, parse_amc(amc, skel)


@pytest.mark.shared_data
def test_cmu_trial_bvh_matches_acclaim_fk(trial_13_30):
    skel, amc = trial_13_30
    G, start, end = acclaim_forward_kinematics(skel, amc)
    b = acclaim_to_bvh(skel, amc)
    R, X = bvh_forward_kinematics(b, CMU_SCALE)
    idx = [b.index(ASF_TO_3DSMAX[n]) for n in skel.names]
    np.testing.assert_allclose(X[:, idx], start, atol=1e-9)
    np.testing.assert_allclose(R[:, idx], G, atol=1e-9)
    leaves = [k for k in range(1, skel.num_bones) if k not in skel.parents]
    ends = [b.index(ASF_TO_3DSMAX[skel.names[k]] + "_End") for k in leaves]
    np.testing.assert_allclose(X[:, ends], end[:, leaves], atol=1e-9)
    # bones keep their ASF lengths in every frame
    d = np.linalg.norm(end - start, axis=-1)
    np.testing.assert_allclose(
        d, np.broadcast_to(asf_units(skel) * skel.lengths, d.shape), atol=1e-9
    )


@pytest.mark.shared_data
def test_cmu_trial_standard_joints_plausible(trial_13_30):
    skel, amc = trial_13_30
    b = acclaim_to_bvh(skel, amc)
    assert bvh_convention(b) == "3dsmax"
    S = bvh_standard_joints(b)
    assert S.shape == (amc.num_frames, len(STANDARD_JOINTS), 3)
    J = STANDARD_JOINTS.index
    X = bvh_global_positions(b)
    feet = X[:, [b.index("LeftToe_End"), b.index("RightToe_End")], 2].min(axis=1)
    rise = S[:, J("head"), 2] - S[:, J("pelvis"), 2]
    assert 0.5 < np.median(rise) < 0.8
    height = X[:, b.index("Head_End"), 2] - feet
    assert 1.5 < np.median(height) < 1.9
    # the subject's left is on its left: (left - right shoulder) x up points forward = toes
    left = S[:, J("l_shoulder")] - S[:, J("r_shoulder")]
    facing = np.cross(left, [0.0, 0.0, 1.0])
    toe = X[:, b.index("LeftToe_End")] - X[:, b.index("LeftAnkle")]
    cos = np.sum(facing[:, :2] * toe[:, :2], axis=1)
    cos /= np.linalg.norm(facing[:, :2], axis=1) * np.linalg.norm(toe[:, :2], axis=1)
    assert np.median(cos) > 0.8


@pytest.mark.shared_data
@pytest.mark.parametrize("trial", TRIALS)
def test_cmu_trials_read(trial):
    asf, amc = _exercises(f"{trial[:2]}.asf", f"{trial}.amc")
    b = read_acclaim(asf, amc)
    assert b.num_frames == TRIALS[trial] and b.fps == pytest.approx(120.0)
    assert np.isfinite(b.motion).all()
    assert bvh_convention(b) == "3dsmax"
