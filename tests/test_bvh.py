"""Tests of BVH parsing, forward kinematics, standard joints and resampling (eetorch.data.bvh)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
from helpers import assert_refused
from scipy.spatial.transform import Rotation
from system import SHARED_BVH

from eetorch.data import (
    BVH_TO_WORLD,
    CMU_SCALE,
    STANDARD_JOINTS,
    BVHFormatError,
    bvh_forward_kinematics,
    bvh_global_positions,
    bvh_standard_joints,
    parse_bvh,
    resample,
)

BVH_DIR = SHARED_BVH  # ../shared/data/bvh
CLIPS = ["cmu_131_01", "cmu_131_02", "cmu_131_03"]

TOY = """HIERARCHY
ROOT root
{
  OFFSET 1.0 2.0 3.0
  CHANNELS 6 Zrotation Xposition Yrotation Yposition Zposition Xrotation
  JOINT a
  {
    OFFSET 0.0 2.0 0.0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT b
    {
      OFFSET 1.0 0.0 0.5
      CHANNELS 2 Yrotation Zrotation
      End Site
      {
        OFFSET 0.0 0.0 1.0
      }
    }
  }
  JOINT c
  {
    OFFSET -1.0 0.0 0.0
    CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0.3 0.2 0.1
    }
  }
}
MOTION
Frames: 4
Frame Time: 0.04
"""
TOY_CHANNELS = 6 + 3 + 2 + 6


def _toy(tmp_path: Path, rows: np.ndarray | None = None) -> Path:
    if rows is None:
        rows = np.random.default_rng(0).uniform(-90, 90, size=(4, TOY_CHANNELS))
    text = TOY + "\n".join(" ".join(f"{v:.6f}" for v in r) for r in rows) + "\n"
    p = tmp_path / "toy.bvh"
    p.write_text(text)
    return p


def _reference_fk(bvh, frame: int, scale: float) -> np.ndarray:
    """Plain per-joint loop with 4x4 homogeneous matrices and scipy intrinsic Euler angles."""
    G = []
    for j in range(bvh.num_joints):
        row = bvh.motion[frame, bvh.channel_start[j] : bvh.channel_start[j] + len(bvh.channels[j])]
        trans = bvh.offsets[j].copy()
        axes, angles = "", []
        for ch, v in zip(bvh.channels[j], row):
            if ch.endswith("position"):
                trans["XYZ".index(ch[0])] = v  # a position channel replaces the OFFSET's coordinate
            else:
                axes += ch[0]
                angles.append(v)
        M = np.eye(4)
        if axes:
            M[:3, :3] = Rotation.from_euler(axes, angles, degrees=True).as_matrix()
        M[:3, 3] = scale * trans
        p = bvh.parents[j]
        G.append(M if p < 0 else G[p] @ M)
    return np.array([g[:3, 3] for g in G])


def _to_world(x: np.ndarray) -> np.ndarray:
    return np.stack([x[..., 0], -x[..., 2], x[..., 1]], axis=-1)


@pytest.fixture(scope="module")
def clips():
    return {c: parse_bvh(BVH_DIR / f"{c}.bvh") for c in CLIPS}


def _clip_joints(clips, clip):
    """The clip, its standard joints ``(T, 10, 3)`` and all its joints ``(T, J, 3)`` (world)."""
    b = clips[clip]
    return b, bvh_standard_joints(b), bvh_global_positions(b)


# ---------------------------------------------------------------------------------------
# Parsing
# ---------------------------------------------------------------------------------------


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", CLIPS)
def test_parse_counts_match_file(clips, clip):
    text = (BVH_DIR / f"{clip}.bvh").read_text()
    b = clips[clip]
    frames = int(re.search(r"Frames:\s*(\d+)", text).group(1))
    n_joints = len(re.findall(r"^\s*(?:ROOT|JOINT)\s", text, re.MULTILINE))
    n_end = len(re.findall(r"^\s*End Site", text, re.MULTILINE))
    n_chan = sum(int(n) for n in re.findall(r"CHANNELS\s+(\d+)", text))
    assert b.num_frames == frames
    assert b.num_joints == n_joints + n_end and int(b.is_end_site.sum()) == n_end
    assert b.motion.shape == (frames, n_chan)
    assert b.frame_time == pytest.approx(1 / 120, rel=1e-3)
    lines = text.splitlines()
    first = lines[[k for k, ln in enumerate(lines) if ln.startswith("Frame Time")][0] + 1]
    np.testing.assert_array_equal(b.motion[0], np.array(first.split(), dtype=float))
    assert b.channels[0] == (
        "Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation",
    )  # fmt: skip
    assert b.channels[b.index("LeftElbow")] == ("Zrotation", "Xrotation", "Yrotation")
    assert b.names[b.parents[b.index("Head_End")]] == "Head"
    assert all(b.parents[j] < j for j in range(b.num_joints))


def test_toy_structure(tmp_path):
    b = parse_bvh(_toy(tmp_path))
    assert b.names == ["root", "a", "b", "b_End", "c", "c_End"]
    np.testing.assert_array_equal(b.parents, [-1, 0, 1, 2, 0, 4])
    np.testing.assert_array_equal(b.channel_start, [0, 6, 9, 11, 11, 17])
    assert b.channels[3] == () and b.is_end_site.tolist() == [0, 0, 0, 1, 0, 1]
    np.testing.assert_array_equal(b.offsets[5], [0.3, 0.2, 0.1])
    assert b.fps == pytest.approx(25.0)


# ---------------------------------------------------------------------------------------
# Forward kinematics
# ---------------------------------------------------------------------------------------


def test_fk_arbitrary_channel_orders_match_loop(tmp_path):
    b = parse_bvh(_toy(tmp_path))
    R, X = bvh_forward_kinematics(b, scale=0.5)
    for f in range(b.num_frames):
        np.testing.assert_allclose(X[f], _reference_fk(b, f, 0.5), atol=1e-12)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, -1, -2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", CLIPS)
def test_fk_cmu_matches_loop(clips, clip):
    b = clips[clip]
    X = bvh_global_positions(b)
    for f in (0, b.num_frames // 2, b.num_frames - 1):
        np.testing.assert_allclose(X[f], _to_world(_reference_fk(b, f, CMU_SCALE)), atol=1e-10)


def test_world_mapping_is_proper_rotation():
    np.testing.assert_allclose(BVH_TO_WORLD @ BVH_TO_WORLD.T, np.eye(3))
    assert np.linalg.det(BVH_TO_WORLD) == pytest.approx(1.0)
    np.testing.assert_array_equal(BVH_TO_WORLD @ [0.0, 1.0, 0.0], [0.0, 0.0, 1.0])  # y up -> z up


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", CLIPS)
def test_bone_lengths_constant(clips, clip):
    b = clips[clip]
    X = bvh_global_positions(b)
    for j in range(1, b.num_joints):
        if any(c.endswith("position") for c in b.channels[j]):
            continue
        d = np.linalg.norm(X[:, j] - X[:, b.parents[j]], axis=-1)
        np.testing.assert_allclose(d, CMU_SCALE * np.linalg.norm(b.offsets[j]), atol=1e-9)


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", CLIPS)
def test_subject_upright_and_plausible_height(clips, clip):
    b, S, X = _clip_joints(clips, clip)
    rise = S[:, STANDARD_JOINTS.index("head"), 2] - S[:, STANDARD_JOINTS.index("pelvis"), 2]
    assert 0.4 < rise[0] < 0.9
    assert 0.4 < np.median(rise) < 0.9
    toes = X[:, [b.index("LeftToe_End"), b.index("RightToe_End")], 2].min(axis=1)
    height = X[:, b.index("Head_End"), 2] - toes
    assert 1.2 < height.max() < 2.0
    # feet near the floor, which is flat (z up, not another axis)
    assert np.abs(np.median(X[:, [b.index("LeftToe_End"), b.index("RightToe_End")], 2])) < 0.15


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", CLIPS)
def test_left_right_and_facing(clips, clip):
    """The facing direction (right->left shoulder) x up must agree with the toes and the walk."""
    b, S, X = _clip_joints(clips, clip)
    left = S[:, STANDARD_JOINTS.index("l_shoulder")] - S[:, STANDARD_JOINTS.index("r_shoulder")]
    up = np.array([0.0, 0.0, 1.0])
    facing = np.cross(left, up)  # right-handed world: forward x left = up
    facing /= np.linalg.norm(facing, axis=-1, keepdims=True)
    toe = sum(X[:, b.index(f"{s}Toe_End")] - X[:, b.index(f"{s}Ankle")] for s in ("Left", "Right"))
    toe[:, 2] = 0.0
    toe /= np.linalg.norm(toe, axis=-1, keepdims=True)
    assert np.median(np.sum(facing * toe, axis=-1)) > 0.8
    walk = S[-1, 0] - S[0, 0]
    walk[2] = 0.0
    assert np.linalg.norm(walk) > 1.0  # the clips walk/hop forward more than a metre
    mean_facing = facing.mean(axis=0)
    assert mean_facing @ walk / np.linalg.norm(mean_facing) / np.linalg.norm(walk) > 0.8
    # and the subject's own left hip is on the left, too
    hips = X[:, b.index("LeftHip")] - X[:, b.index("RightHip")]
    hips /= np.linalg.norm(hips, axis=-1, keepdims=True)
    assert np.median(np.sum(np.cross(hips, up) * facing, axis=-1)) > 0.8


@pytest.mark.shared_data
def test_rest_pose_orientation(clips):
    b = dataclasses.replace(
        clips["cmu_131_01"], motion=np.zeros((1, clips["cmu_131_01"].motion.shape[1]))
    )
    X = bvh_global_positions(b)[0]
    assert X[b.index("LeftHip"), 0] > 0 > X[b.index("RightHip"), 0]  # subject's left is +x
    assert X[b.index("LeftToe_End"), 1] < X[b.index("LeftAnkle"), 1]  # faces -y
    assert X[b.index("Head_End"), 2] > X[b.index("Hips"), 2] > X[b.index("LeftAnkle"), 2]


# ---------------------------------------------------------------------------------------
# Standard joints
# ---------------------------------------------------------------------------------------


@pytest.mark.shared_data
def test_standard_joints_definition(clips):
    b = clips["cmu_131_02"]
    X = bvh_global_positions(b)
    S = bvh_standard_joints(b)
    assert S.shape == (b.num_frames, 10, 3)
    g = {n: X[:, b.index(n)] for n in b.names}
    exp = {
        "pelvis": (g["LeftHip"] + g["RightHip"]) / 2,
        "thorax": g["Neck"],
        "neck": g["Head"],
        "head": (g["Head"] + g["Head_End"]) / 2,
        "l_shoulder": g["LeftShoulder"],
        "r_elbow": g["RightElbow"],
        "l_wrist": g["LeftWrist"],
    }
    for n, v in exp.items():
        np.testing.assert_allclose(S[:, STANDARD_JOINTS.index(n)], v, atol=1e-12)
    # anatomy: head above neck above thorax above pelvis; shoulders beside the thorax
    z = S[0, :, 2]
    idx = STANDARD_JOINTS.index
    assert z[idx("head")] > z[idx("neck")] > z[idx("thorax")] > z[idx("pelvis")]
    width = np.linalg.norm(S[:, idx("l_shoulder")] - S[:, idx("r_shoulder")], axis=-1)
    assert 0.25 < width.mean() < 0.5


@pytest.mark.shared_data
def test_cgspeed_names_picked_automatically(tmp_path):
    text = (BVH_DIR / "cmu_131_01.bvh").read_text()
    for old, new in [
        ("LeftHip", "LeftUpLeg"), ("RightHip", "RightUpLeg"), ("Neck", "Neck1"),
        ("LeftShoulder", "LeftArm"), ("RightShoulder", "RightArm"),
        ("LeftElbow", "LeftForeArm"), ("RightElbow", "RightForeArm"),
        ("LeftWrist", "LeftHand"), ("RightWrist", "RightHand"),
    ]:  # fmt: skip
        text = re.sub(rf"JOINT {old}\b", f"JOINT {new}", text)
    p = tmp_path / "cg.bvh"
    p.write_text(text)
    renamed = parse_bvh(p)
    assert "LeftForeArm" in renamed.names and "LeftElbow" not in renamed.names
    np.testing.assert_array_equal(
        bvh_standard_joints(renamed), bvh_standard_joints(parse_bvh(BVH_DIR / "cmu_131_01.bvh"))
    )


def test_unknown_skeleton_raises(tmp_path):
    with pytest.raises(KeyError, match="toy.bvh.*no known joint mapping"):
        bvh_standard_joints(parse_bvh(_toy(tmp_path)))


# ---------------------------------------------------------------------------------------
# Resampling
# ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("src,dst", [(120.0, 25.0), (25.0, 60.0), (30.0, 30.0), (120.0, 24.0)])
def test_resample_matches_numpy_interp(src, dst):
    x = np.random.default_rng(1).normal(size=(37, 4, 3))
    y = resample(x, src, dst)
    n = int(np.floor((x.shape[0] - 1) * dst / src + 1e-9)) + 1
    assert y.shape == (n, 4, 3)
    t_in = np.arange(x.shape[0]) / src
    t_out = np.arange(n) / dst
    ref = np.stack(
        [np.interp(t_out, t_in, x[:, j, k]) for j in range(4) for k in range(3)], axis=-1
    ).reshape(n, 4, 3)
    np.testing.assert_allclose(y, ref, atol=1e-12)


@pytest.mark.shared_data
def test_resample_cmu_clip_to_25fps(clips):
    b = clips["cmu_131_03"]
    S = bvh_standard_joints(b)
    y = resample(S, b.fps, 25.0)
    assert y.shape[0] == int(np.floor((b.num_frames - 1) * 25.0 / b.fps + 1e-9)) + 1
    np.testing.assert_allclose(y[0], S[0])
    # 5 / 25 s is source frame 24.0001 (Frame Time .0083333 -> 120.0005 fps)
    np.testing.assert_allclose(y[5], S[24], atol=1e-4)


# ---------------------------------------------------------------------------------------
# Malformed files
# ---------------------------------------------------------------------------------------


def _line_of(text: str, needle: str) -> int:
    return next(k + 1 for k, ln in enumerate(text.splitlines()) if needle in ln)


@pytest.mark.parametrize(
    "old,new,needle,msg",
    [
        ("OFFSET 0.0 2.0 0.0", "OFFSET 0.0 two 0.0", "two", "expected a number"),
        ("Xrotation Yrotation Z", "Xrotation Wrotation Z", "Wrotation", "unknown channel"),
        ("CHANNELS 2 Yrotation", "CHANELS 2 Yrotation", "CHANELS", "unexpected 'CHANELS'"),
        ("Frames: 4", "Frames: four", "Frames:", "'Frames:' needs an integer"),
        ("Frames: 4", "Frames: 5", "Frames:", "'Frames: 5' but 4 frame lines follow"),
    ],
)  # fmt: skip
def test_malformed_raises_with_file_and_line(tmp_path, old, new, needle, msg):
    p = _toy(tmp_path)
    text = p.read_text().replace(old, new, 1)
    p.write_text(text)
    line = _line_of(text, needle)
    if "frame lines follow" in msg:
        line = len(text.splitlines())  # reported at the last frame line
    with pytest.raises(BVHFormatError, match=rf"toy\.bvh:{line}: .*{re.escape(msg)}"):
        parse_bvh(p)


def test_malformed_short_motion_row(tmp_path):
    p = _toy(tmp_path)
    lines = p.read_text().splitlines()
    lines[-2] = " ".join(lines[-2].split()[:-1])
    n = TOY_CHANNELS
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(
        BVHFormatError,
        match=rf"toy\.bvh:{len(lines) - 1}: expected {n} channel values, got {n - 1}",
    ):
        parse_bvh(p)


def test_malformed_structure(tmp_path):
    p = _toy(tmp_path)
    text = p.read_text()
    p.write_text(text.replace("MOTION", "NOTION"))
    with pytest.raises(BVHFormatError, match=r"toy\.bvh:\d+: no MOTION section"):
        parse_bvh(p)
    p.write_text(text.replace("}\nMOTION", "MOTION"))  # unbalanced braces
    with pytest.raises(BVHFormatError, match=r"toy\.bvh:\d+: unexpected end of hierarchy"):
        parse_bvh(p)
    p.write_text(text.replace("1.0 2.0 3.0", "1.0 2.0 3.0 x"))
    with pytest.raises(BVHFormatError, match=r"toy\.bvh:4: "):
        parse_bvh(p)


# ---------------------------------------------------------------------------------------
# All clips: naming conventions, units, plausible metric skeletons
# ---------------------------------------------------------------------------------------

ALL_CLIPS = sorted(p.stem for p in BVH_DIR.glob("*.bvh"))
CONVENTIONS = {
    "cmu_131_01": "3dsmax", "cmu_131_02": "3dsmax", "cmu_131_03": "3dsmax",
    "cmu_13_26": "mb", "cmu_01_01": "mb",
    "cmu_14_04": "daz", "cmu_14_07": "daz", "cmu_14_12": "daz", "cmu_14_21": "daz",
    "cmu_14_27": "daz", "cmu_14_31": "daz", "cmu_14_32": "daz", "cmu_88_10": "daz",
    "cmu_88_11": "daz",
}  # fmt: skip
TOES = {"3dsmax": "{}Toe_End", "mb": "{}ToeBase_End", "daz": "{}Foot_End"}
SIDE = {"3dsmax": ("Left", "Right"), "mb": ("Left", "Right"), "daz": ("l", "r")}


@pytest.fixture(scope="module")
def all_clips():
    return {c: parse_bvh(BVH_DIR / f"{c}.bvh") for c in ALL_CLIPS}


@pytest.mark.shared_data
def test_all_fourteen_clips_present():
    assert sorted(CONVENTIONS) == ALL_CLIPS and len(ALL_CLIPS) == 14


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", sorted(CONVENTIONS))
def test_convention_and_units(all_clips, clip):
    from eetorch.data.bvh import DAZ_SCALE, bvh_convention, bvh_units

    b = all_clips[clip]
    assert bvh_convention(b) == CONVENTIONS[clip]
    assert bvh_units(b) == (DAZ_SCALE if CONVENTIONS[clip] == "daz" else CMU_SCALE)
    # the default scale is the convention's: the same as passing it explicitly
    np.testing.assert_array_equal(bvh_standard_joints(b), bvh_standard_joints(b, bvh_units(b)))


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", sorted(CONVENTIONS))
def test_every_clip_plausible_metric_skeleton(all_clips, clip):
    b, S, X = _clip_joints(all_clips, clip)
    assert np.isfinite(S).all()
    idx = STANDARD_JOINTS.index

    def length(a, c):
        d = np.linalg.norm(S[:, idx(a)] - S[:, idx(c)], axis=-1)
        assert d.std() < 1e-6, (a, c)  # a rigid bone of the skeleton
        return d.mean()

    for s in ("l", "r"):
        assert 0.22 < length(f"{s}_shoulder", f"{s}_elbow") < 0.36
        assert 0.17 < length(f"{s}_elbow", f"{s}_wrist") < 0.3
    assert 0.03 < length("neck", "head") < 0.1
    width = np.linalg.norm(S[:, idx("l_shoulder")] - S[:, idx("r_shoulder")], axis=-1)
    assert 0.2 < width.mean() < 0.45
    spine = np.linalg.norm(S[:, idx("thorax")] - S[:, idx("pelvis")], axis=-1)
    assert 0.35 < np.median(spine) < 0.6
    # standing height: head centre above the lowest point (the feet) of the skeleton
    stand = S[:, idx("head"), 2] - X[..., 2].min(axis=1)
    assert 1.3 < np.percentile(stand, 90) < 1.8
    # feet near the floor most of the time (z up, metres)
    side = SIDE[CONVENTIONS[clip]]
    toes = X[:, [b.index(TOES[CONVENTIONS[clip]].format(s)) for s in side], 2].min(axis=1)
    assert np.percentile(np.abs(toes), 25) < 0.15


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", sorted(CONVENTIONS))
def test_every_clip_left_is_left(all_clips, clip):
    """The facing direction from the shoulder line agrees with the toes, in all namings."""
    b, S, X = _clip_joints(all_clips, clip)
    conv = CONVENTIONS[clip]
    left = S[:, STANDARD_JOINTS.index("l_shoulder")] - S[:, STANDARD_JOINTS.index("r_shoulder")]
    facing = np.cross(left, [0.0, 0.0, 1.0])
    facing /= np.linalg.norm(facing, axis=-1, keepdims=True)
    ankle = {"3dsmax": "{}Ankle", "mb": "{}Foot", "daz": "{}Foot"}[conv]
    toe = sum(
        X[:, b.index(TOES[conv].format(s))] - X[:, b.index(ankle.format(s))] for s in SIDE[conv]
    )
    toe[:, 2] = 0.0
    toe /= np.linalg.norm(toe, axis=-1, keepdims=True)
    assert np.median(np.sum(facing * toe, axis=-1)) > 0.7


@pytest.mark.shared_data
def test_daz_mapping_on_real_file(all_clips):
    from eetorch.data.bvh import DAZ_TO_STANDARD

    b = all_clips["cmu_14_04"]
    X = bvh_global_positions(b)
    S = bvh_standard_joints(b)
    assert bvh_standard_joints(b, mapping=DAZ_TO_STANDARD).tolist() == S.tolist()
    g = {n: X[:, b.index(n)] for n in b.names}
    idx = STANDARD_JOINTS.index
    np.testing.assert_allclose(S[:, idx("pelvis")], (g["lThigh"] + g["rThigh"]) / 2, atol=1e-12)
    np.testing.assert_allclose(S[:, idx("l_shoulder")], g["lShldr"], atol=1e-12)
    np.testing.assert_allclose(S[:, idx("l_elbow")], g["lForeArm"], atol=1e-12)
    np.testing.assert_allclose(S[:, idx("r_wrist")], g["rHand"], atol=1e-12)
    np.testing.assert_allclose(S[:, idx("thorax")], g["neck"], atol=1e-12)
    np.testing.assert_allclose(S[:, idx("neck")], g["head"], atol=1e-12)
    eyes = (g["leftEye"] + g["rightEye"]) / 2
    np.testing.assert_allclose(S[:, idx("head")], (g["head"] + eyes) / 2, atol=1e-12)
    # lShldr is the gleno-humeral joint: the elbow hangs one upper arm (lForeArm's OFFSET) away
    # from it, and the clavicle joint lCollar is nearer the spine
    ua = np.linalg.norm(g["lForeArm"] - g["lShldr"], axis=-1)
    np.testing.assert_allclose(ua, 0.01 * np.linalg.norm(b.offsets[b.index("lForeArm")]), rtol=1e-9)
    th = S[:, idx("thorax")]
    assert np.all(
        np.linalg.norm(g["lCollar"] - th, axis=-1) < np.linalg.norm(g["lShldr"] - th, axis=-1)
    )


@pytest.mark.shared_data
def test_mb_shoulder_is_the_clavicle(all_clips):
    """In the MB naming LeftShoulder sits on the spine (the clavicle's root); LeftArm is the
    gleno-humeral joint that the standard l_shoulder takes."""
    for clip in ("cmu_13_26", "cmu_01_01"):
        b = all_clips[clip]
        X = bvh_global_positions(b)
        S = bvh_standard_joints(b)
        np.testing.assert_allclose(
            X[:, b.index("LeftShoulder")], X[:, b.index("Spine1")], atol=1e-12
        )
        np.testing.assert_allclose(
            S[:, STANDARD_JOINTS.index("l_shoulder")], X[:, b.index("LeftArm")], atol=1e-12
        )
        np.testing.assert_allclose(
            S[:, STANDARD_JOINTS.index("thorax")], X[:, b.index("Neck1")], atol=1e-12
        )


# ---------------------------------------------------------------------------------------
# Position channels replace the OFFSET; what that leaves unchanged on CMU
# ---------------------------------------------------------------------------------------


@pytest.mark.shared_data
def test_cmu_position_channels_only_on_a_zero_offset_root(all_clips):
    """Replacing the OFFSET's coordinate and adding to it agree on every CMU clip: position
    channels sit only on the root, whose OFFSET is zero (so the standard joints are those
    the adding reader gave, bit for bit)."""
    for clip, b in all_clips.items():
        with_pos = [j for j in range(b.num_joints) if any(c.endswith("position") for c in b.channels[j])]  # fmt: skip
        assert with_pos == [0], clip
        np.testing.assert_array_equal(b.offsets[0], 0.0, err_msg=clip)


def _skeleton_bvh(path, joints, frames=2, six=False, prefix=""):
    """A BVH from ``[(name, parent name or None, offset)]`` (``"<parent>_End"`` names an End
    Site, as parse_bvh names them; a leaf joint gets a zero End Site); every joint rotates ``ZYX``, the root also translates. ``six``: six channels on
    every joint whose positions repeat the OFFSETs (as the Bandai-Namco files do)."""
    kids: dict = {}
    for n, par, off in joints:
        kids.setdefault(par, []).append((n, off))
    lines, row = ["HIERARCHY"], []

    def block(name, off, depth, root=False, parent=None):
        ind = "  " * depth
        if name == f"{parent}_End":
            lines.extend([f"{ind}End Site", f"{ind}{{", f"{ind}  OFFSET {' '.join(map(str, off))}", f"{ind}}}"])  # fmt: skip
            return
        lines.extend([f"{ind}{'ROOT' if root else 'JOINT'} {prefix}{name}", f"{ind}{{",
                      f"{ind}  OFFSET {' '.join(map(str, off))}"])  # fmt: skip
        if root or six:
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")  # fmt: skip
            row.extend([*off, 0, 0, 0])
        else:
            lines.append(f"{ind}  CHANNELS 3 Zrotation Yrotation Xrotation")
            row.extend([0, 0, 0])
        for k, o in kids.get(name, []):
            block(k, o, depth + 1, parent=name)
        if name not in kids:  # a leaf joint (Mixamo's HeadTop_End): a zero End Site
            lines.extend([f"{ind}  End Site", f"{ind}  {{", f"{ind}    OFFSET 0 0 0", f"{ind}  }}"])  # fmt: skip
        lines.append(f"{ind}}}")

    ((root, off),) = kids[None]
    block(root, off, 0, root=True)
    lines += ["MOTION", f"Frames: {frames}", "Frame Time: 0.04"]
    lines += [" ".join(f"{v:g}" for v in row)] * frames
    path.write_text("\n".join(lines) + "\n")
    return path


def _limbs(names):
    """Arms (T-pose, along +-x) and legs of a rig, names from a per-side template."""
    out = []
    for side, sx in (("Left", 1), ("Right", -1)):
        s = {"Side": side, "S": side[0], "s": side[0].lower()}
        chest, collar, arm, fore, hand = (n.format(**s) for n in names["arm"])
        out += [(collar, chest, (sx * 3, 10, 0)), (arm, collar, (sx * 12, 0, 0)),
                (fore, arm, (sx * 28, 0, 0)), (hand, fore, (sx * 25, 0, 0)),
                (f"{hand}_End", hand, (sx * 8, 0, 0))]  # fmt: skip
        root, up, low, foot, toe = (n.format(**s) for n in names["leg"])
        out += [(up, root, (sx * 9, -5, 0)), (low, up, (0, -42, 0)), (foot, low, (0, -40, 0)),
                (toe, foot, (0, -6, 12)), (f"{toe}_End", toe, (0, 0, 5))]  # fmt: skip
    return out


# Mixamo's trunk and arms (LAFAN1 names them the same)
_MIXAMO_TRUNK = [("Hips", None, (0, 100, 0)), ("Spine", "Hips", (0, 10, 0)),
                 ("Spine1", "Spine", (0, 12, 0)), ("Spine2", "Spine1", (0, 12, 0)),
                 ("Neck", "Spine2", (0, 14, 0)), ("Head", "Neck", (0, 9, 0))]  # fmt: skip
_MIXAMO_ARM = ("Spine2", "{Side}Shoulder", "{Side}Arm", "{Side}ForeArm", "{Side}Hand")

_RIGS = {
    # Mixamo: Hips -> Spine -> Spine1 -> Spine2 -> Neck -> Head -> HeadTop_End
    "mixamo": [*_MIXAMO_TRUNK, ("HeadTop_End", "Head", (0, 18, 0))]
    + _limbs({"arm": _MIXAMO_ARM,
              "leg": ("Hips", "{Side}UpLeg", "{Side}Leg", "{Side}Foot", "{Side}ToeBase")}),
    # LAFAN1: the same names without HeadTop_End (a zero End Site), toes LeftToe
    "lafan1": [*_MIXAMO_TRUNK, ("Head_End", "Head", (0, 0, 0))]
    + _limbs({"arm": _MIXAMO_ARM,
              "leg": ("Hips", "{Side}UpLeg", "{Side}Leg", "{Side}Foot", "{Side}Toe")}),
    # Bandai-Namco: joint_Root -> Hips -> Spine -> Chest -> Neck -> Head (zero End Site)
    "bandai": [("joint_Root", None, (0, 0, 0)), ("Hips", "joint_Root", (0, 100, 0)),
               ("Spine", "Hips", (0, 12, 0)), ("Chest", "Spine", (0, 22, 0)),
               ("Neck", "Chest", (0, 14, 0)), ("Head", "Neck", (0, 9, 0)),
               ("Head_End", "Head", (0, 0, 0))]
    + _limbs({"arm": ("Chest", "Shoulder_{S}", "UpperArm_{S}", "LowerArm_{S}", "Hand_{S}"),
              "leg": ("Hips", "UpperLeg_{S}", "LowerLeg_{S}", "Foot_{S}", "Toes_{S}")}),
}  # fmt: skip

_GH = {"mixamo": "{Side}Arm", "lafan1": "{Side}Arm", "bandai": "UpperArm_{S}"}


@pytest.mark.parametrize("naming", sorted(_RIGS))
def test_other_namings_recognised_and_mapped(tmp_path, naming):
    from eetorch.data.bvh import HEAD_TOP_M, bvh_convention, bvh_units

    prefix = "mixamorig:" if naming == "mixamo" else ""
    p = _skeleton_bvh(tmp_path / f"{naming}.bvh", _RIGS[naming], six=naming == "bandai", prefix=prefix)  # fmt: skip
    b = parse_bvh(p)
    assert bvh_convention(b) == naming and bvh_units(b) == 0.01
    S = bvh_standard_joints(b)[0]
    # rest pose by hand (cm -> m, BVH y up -> world z up; BVH +x, the subject's left, -> +x)
    pos = {}
    for n, par, off in _RIGS[naming]:
        pos[n] = np.asarray(off, float) + (pos[par] if par else 0.0)
    w = {n: _to_world(0.01 * v) for n, v in pos.items()}
    J = STANDARD_JOINTS.index
    side = {"Side": "Left", "S": "L"}
    np.testing.assert_allclose(S[J("l_shoulder")], w[_GH[naming].format(**side)], atol=1e-12)
    np.testing.assert_allclose(S[J("thorax")], w["Neck"], atol=1e-12)
    np.testing.assert_allclose(S[J("neck")], w["Head"], atol=1e-12)
    top = w["HeadTop_End"] if naming == "mixamo" else w["Head"] + [0, 0, HEAD_TOP_M]
    np.testing.assert_allclose(S[J("head")], (w["Head"] + top) / 2, atol=1e-12)
    assert S[J("l_shoulder"), 0] > 0 > S[J("r_shoulder"), 0]  # the subject's left is +x
    if naming == "bandai":  # positions repeating the OFFSETs: replaced, not added
        np.testing.assert_allclose(S[J("pelvis"), 2], 0.01 * (100 - 5), atol=1e-12)


def test_mixamo_before_lafan1_and_unknown_namespace(tmp_path):
    from eetorch.data.bvh import bvh_convention, joint_lookup

    lafan = parse_bvh(_skeleton_bvh(tmp_path / "l.bvh", _RIGS["lafan1"]))
    assert bvh_convention(lafan) == "lafan1"  # no HeadTop_End: not Mixamo
    rig = parse_bvh(_skeleton_bvh(tmp_path / "v.bvh", _RIGS["mixamo"], prefix="Subject:"))
    assert bvh_convention(rig) == "mixamo"
    assert joint_lookup(rig)["LeftArm"] == rig.names.index("Subject:LeftArm")


@pytest.mark.shared_data
def test_write_bvh_round_trip(tmp_path, all_clips):
    from eetorch.data.bvh import write_bvh

    for clip in ("cmu_131_01", "cmu_13_26", "cmu_14_04"):
        b = all_clips[clip]
        back = parse_bvh(write_bvh(b, tmp_path / f"{clip}.bvh"))
        assert back.names == b.names and back.channels == b.channels
        np.testing.assert_allclose(back.offsets, b.offsets, atol=1e-6)
        np.testing.assert_allclose(bvh_standard_joints(back), bvh_standard_joints(b), atol=1e-5)


@pytest.mark.shared_data
def test_mapping_file_on_renamed_skeleton(tmp_path, all_clips):
    """A skeleton of no known naming (every joint renamed) with a mapping file gives the
    standard joints of the original clip, bit for bit."""
    from eetorch.data.bvh import CMU_TO_STANDARD, bvh_convention
    from eetorch.data.joint_mapping import read_joint_mapping

    text = (BVH_DIR / "cmu_131_01.bvh").read_text()
    text = re.sub(r"(ROOT|JOINT) (\w+)", r"\1 J_\2", text)
    p = tmp_path / "renamed.bvh"
    p.write_text(text)
    renamed = parse_bvh(p)
    assert bvh_convention(renamed) is None
    lines = ["units: cmu", "joints:"]
    for n, src in CMU_TO_STANDARD.items():
        names = [f"J_{s}" for s in src]
        lines.append(f"  {n}: [{', '.join(names)}]")
    m = tmp_path / "map.yaml"
    m.write_text("\n".join(lines) + "\n")
    mapping = read_joint_mapping(m)
    assert mapping.scale == CMU_SCALE
    S = bvh_standard_joints(renamed, scale=mapping.scale, mapping=mapping.joints)
    np.testing.assert_array_equal(S, bvh_standard_joints(all_clips["cmu_131_01"]))


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("pelvis: Hips\n", "lacks the standard joints thorax, neck"),
        ("joints: {pelvis: Hips}\nextra: 1\n", "unknown key 'extra'"),
        ("units: furlong\n", "units must be a positive number"),
        ("elbow: X\n", "'elbow' is not a standard joint"),
        ("- a\n- b\n", "a mapping of standard joints"),
        ("pelvis: [a\n", "not valid YAML"),
    ],
)
def test_malformed_mapping_file_refused_in_one_line(tmp_path, text, words):
    from eetorch.data.joint_mapping import JointMappingError, read_joint_mapping

    p = tmp_path / "m.yaml"
    p.write_text(text)
    assert_refused(JointMappingError, str(p), words, read_joint_mapping, p)
