"""``convert bvh`` beyond the CMU namings: the mocap figure of Mixamo, LAFAN1 and Bandai-Namco
skeletons, and of any skeleton whose joints a mapping file names (``--mapping FILE``).

The skeletons are CMU clips of ``../shared/data/bvh`` renamed programmatically (joint names,
units, the Bandai-Namco root and six-channel joints), so the same motion has an independent
reference: the CMU-named clip, its standard joints and its render.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from system import SHARED_BVH

from eetorch.convert import convert_bvh
from eetorch.convert.cli import build_parser
from eetorch.convert.cli import main as cli_main
from eetorch.data.bvh import (
    BVH,
    CMU_SCALE,
    STANDARD_MAPPINGS,
    bvh_convention,
    bvh_standard_joints,
    parse_bvh,
    side_name,
    write_bvh,
)
from eetorch.synth.mocap_figure import (
    LANDMARKS,
    MocapShape,
    build_mocap_figure,
    figure_refusal,
    mocap_clip,
    random_shape,
)

pytestmark = pytest.mark.shared_data

FRAMES = 90
"""Source frames kept of each clip (the floor offset is found from the whole, kept clip)."""

RENDER = dict(start=0.0, seconds=0.4, max_frames=2, size=(128, 96), motion="moving", seed=4)
"""A short render: two frames of the clip's start."""

CMU_CLIPS = {"cmu_131_01": "3dsmax", "cmu_13_26": "mb", "cmu_14_04": "daz"}


def _short(clip: str, dst: Path) -> Path:
    """The shared clip's file cut to its first :data:`FRAMES` frames (lines kept verbatim)."""
    lines = (SHARED_BVH / f"{clip}.bvh").read_text().splitlines()
    at = next(k for k, ln in enumerate(lines) if ln.strip() == "MOTION")
    head = [*lines[: at + 1], f"Frames: {FRAMES}", lines[at + 2]]
    dst.write_text("\n".join([*head, *lines[at + 3 : at + 3 + FRAMES]]) + "\n")
    return dst


SIX = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
"""A root's six channels."""


def _renamed(b: BVH, names, ends=(), prefix="", scale=1.0, root=None, six=False) -> BVH:
    """``b`` with its joints renamed (``names``: old -> new; ``ends``: End Sites made joints
    without channels of the new name), ``prefix`` on every joint, lengths times ``scale``;
    with ``root`` a new root of six zero channels above it and with ``six`` position channels
    equal to the OFFSET on every joint that has none (as Bandai-Namco's files carry them)."""
    ends = dict(ends)
    out = {"names": [], "parents": [], "offsets": [], "channels": [], "end": [], "cols": []}
    up = 0
    if root:
        out["names"].append(prefix + root)
        out["parents"].append(-1)
        out["offsets"].append(np.zeros(3))
        out["channels"].append(SIX)
        out["end"].append(False)
        out["cols"].append(np.zeros((b.num_frames, 6)))
        up = 1
    for j, n in enumerate(b.names):
        end = bool(b.is_end_site[j]) and n not in ends
        parent = b.parents[j] + up if b.parents[j] >= 0 else (0 if root else -1)
        # an End Site is named after its parent, as parse_bvh names it
        new = f"{out['names'][parent]}_End" if end else prefix + ends.get(n, names.get(n, n))
        out["names"].append(new)
        out["parents"].append(parent)
        off = b.offsets[j] * scale
        out["offsets"].append(off)
        ch, c0 = b.channels[j], b.channel_start[j]
        m = b.motion[:, c0 : c0 + len(ch)].copy()
        m[:, [k for k, c in enumerate(ch) if c.endswith("position")]] *= scale
        if six and ch and not any(c.endswith("position") for c in ch):
            ch = ("Xposition", "Yposition", "Zposition", *ch)
            m = np.hstack([np.broadcast_to(off, (b.num_frames, 3)), m])
        out["channels"].append(tuple(ch))
        out["end"].append(end)
        out["cols"].append(m)
    starts = np.cumsum([0] + [len(c) for c in out["channels"]])[:-1]
    return BVH(out["names"], np.array(out["parents"]), np.array(out["offsets"]), out["channels"],
               starts, np.array(out["end"]), np.hstack(out["cols"]), b.frame_time)  # fmt: skip


_LR = ("Left", "Right")

# The MotionBuilder-named CMU clip (cmu_13_26) named as each naming names its joints: Hips
# -> LowerBack -> Spine -> Spine1 (clavicles) -> Neck -> Neck1 (thorax) -> Head becomes
# Mixamo's and LAFAN1's Hips -> Spine -> Spine1 -> Spine2 -> NeckBase -> Neck -> Head,
# Bandai-Namco's joint_Root -> Hips -> LowerBack -> Spine -> Chest -> NeckBase -> Neck -> Head.
MB_AS = {
    "mixamo": dict(
        names={"LowerBack": "Spine", "Spine": "Spine1", "Spine1": "Spine2", "Neck": "NeckBase",
               "Neck1": "Neck", **{f"{s}HandIndex1": f"{s}HandIndex3" for s in _LR}},
        ends={"Head_End": "HeadTop_End", **{f"{s}HandIndex1_End": f"{s}HandIndex4" for s in _LR},
              **{f"{s}ToeBase_End": f"{s}Toe_End" for s in _LR}},
        prefix="mixamorig:",
    ),
    "lafan1": dict(
        names={"LowerBack": "Spine", "Spine": "Spine1", "Spine1": "Spine2", "Neck": "NeckBase",
               "Neck1": "Neck", **{f"{s}ToeBase": f"{s}Toe" for s in _LR}},
        ends={f"{s}HandIndex1_End": f"{s}Hand_End" for s in _LR},
    ),
    "bandai": dict(
        names={"Spine1": "Chest", "Neck": "NeckBase", "Neck1": "Neck",
               **{f"{s}{a}": f"{z}_{s[0]}" for s in _LR for a, z in (
                   ("UpLeg", "UpperLeg"), ("Leg", "LowerLeg"), ("Foot", "Foot"), ("ToeBase", "Toes"),
                   ("Shoulder", "Shoulder"), ("Arm", "UpperArm"), ("ForeArm", "LowerArm"),
                   ("Hand", "Hand"))}},
        ends={f"{s}HandIndex1_End": f"Hand_{s[0]}_End" for s in _LR},
        root="joint_Root",
        six=True,
    ),
}  # fmt: skip


def _render(bvh: Path, out: Path, **options) -> Path:
    return convert_bvh(bvh, out, **RENDER, **options)


def _frames(seq: Path) -> list[np.ndarray]:
    return [cv2.imread(str(f)) for f in sorted((seq / "frames").glob("*.png"))]


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as z:
        return {k: z[k] for k in z.files}


@pytest.fixture(scope="module")
def refs(tmp_path_factory):
    """Each CMU clip cut to :data:`FRAMES` frames, parsed, and its render."""
    tmp = tmp_path_factory.mktemp("cmu")
    out = {}
    for clip in CMU_CLIPS:
        p = _short(clip, tmp / f"{clip}.bvh")
        b = parse_bvh(p)
        assert np.array_equal(b.motion, parse_bvh(SHARED_BVH / f"{clip}.bvh").motion[:FRAMES])
        out[clip] = (p, b, _render(p, tmp / clip / "seq"))
    return out


# ----------------------------------------------------------------------------- namings


@pytest.mark.parametrize("naming", sorted(MB_AS))
def test_known_naming_renders_as_its_cmu_clip(tmp_path, refs, naming):
    """The MB clip renamed to Mixamo, LAFAN1 or Bandai-Namco names (and centimetres): the same
    standard joints, and a render equal to the CMU-named one's."""
    p, b, ref = refs["cmu_13_26"]
    q = write_bvh(_renamed(b, scale=CMU_SCALE / 0.01, **MB_AS[naming]), tmp_path / f"{naming}.bvh",
                  precision=12)  # fmt: skip
    c = parse_bvh(q)
    assert bvh_convention(c) == naming and figure_refusal(c) is None
    np.testing.assert_allclose(bvh_standard_joints(c), bvh_standard_joints(b), rtol=0, atol=1e-9)
    # the figure: every primitive of the CMU-named clip's, on a body shape of its own
    shape = random_shape(np.random.default_rng(7))
    fig, fig_ref = (build_mocap_figure(mocap_clip(x, 0.0, 2.0, shape=shape)) for x in (c, b))
    assert fig.cap_names == fig_ref.cap_names and fig.ell_names == fig_ref.ell_names
    for f in dataclasses.fields(fig):
        if isinstance(getattr(fig, f.name), np.ndarray):
            np.testing.assert_allclose(getattr(fig, f.name), getattr(fig_ref, f.name), rtol=0,
                                       atol=1e-9, err_msg=f.name)  # fmt: skip

    seq = _render(q, tmp_path / naming / "seq")
    assert json.loads((seq / "synth.json").read_text())["convention"] == naming
    gt, gt_ref = _npz(seq / "joints3d.npz"), _npz(ref / "joints3d.npz")
    np.testing.assert_allclose(gt["joints3d"], gt_ref["joints3d"], rtol=0, atol=1e-9)
    cam, cam_ref = (json.loads((s / "sequence.json").read_text())["camera"] for s in (seq, ref))
    for k in ("K", "R", "t"):
        np.testing.assert_allclose(cam[k], cam_ref[k], rtol=0, atol=1e-9)
    frames, frames_ref = _frames(seq), _frames(ref)
    assert len(frames) == len(frames_ref) == 2
    for f, g in zip(frames, frames_ref):
        # the same figure: equal but for a few edge pixels (lengths in cm round differently)
        assert np.count_nonzero(np.any(f != g, axis=-1)) <= 10


def test_bandai_position_channels_follow_the_scaled_offsets(refs):
    """Bandai-Namco's joints carry position channels that replace their OFFSETs: the body
    shape's proportions must move them too (else the figure keeps the capture's own)."""
    _, b, _ = refs["cmu_13_26"]
    c = _renamed(b, scale=CMU_SCALE / 0.01, **MB_AS["bandai"])
    shape = MocapShape(legs=1.05, torso=0.95, arms=1.04, head=0.96, shoulder_width=0.37)
    a, z = mocap_clip(b, 0.0, 1.0, shape=shape), mocap_clip(c, 0.0, 1.0, shape=shape)
    np.testing.assert_allclose(z.standard, a.standard, rtol=0, atol=1e-9)
    unscaled = mocap_clip(b, 0.0, 1.0, shape=dataclasses.replace(shape, legs=1.0))
    assert np.abs(unscaled.standard - a.standard).max() > 0.01  # the proportions do show


def test_lafan1_head_top_and_hand_without_ends(refs):
    """LAFAN1's End Sites sit at zero OFFSET: the head's top is completed as
    bvh_standard_joints completes it, and a hand without an end continues the forearm."""
    _, b, _ = refs["cmu_13_26"]
    c = _renamed(b, scale=CMU_SCALE / 0.01, **MB_AS["lafan1"])
    full = mocap_clip(c, 0.0, 1.0, fps=c.fps, shape=MocapShape(), floor=False)
    offsets, parents = c.offsets.copy(), c.parents.copy()
    end = c.names.index("LeftHand_End")
    offsets[[c.names.index("Head_End"), end]] = 0.0
    parents[end] = c.names.index("LeftHand")  # an End Site of the hand itself, as LAFAN1's
    c0 = dataclasses.replace(c, offsets=offsets, parents=parents)
    clip = mocap_clip(c0, 0.0, 1.0, fps=c.fps, shape=MocapShape(), floor=False)
    std = bvh_standard_joints(c0)[: len(clip)]  # the data reader's completion, same frames
    for j in (0, 1, 2, 3):  # pelvis, thorax, neck, head (the shoulder width moves the arms)
        np.testing.assert_allclose(clip.standard[:, j], std[:, j], rtol=0, atol=1e-12)
    # the head's centre halfway to a top HEAD_TOP_M (0.10 m) above the base of the skull
    np.testing.assert_allclose(
        np.linalg.norm(clip.standard[:, 3] - clip.standard[:, 2], axis=-1), 0.05, atol=1e-12
    )

    def hand_axis(k):
        fig = build_mocap_figure(k)
        return fig.ell_rotation[:, fig.ell_names.index("l_hand"), :, 2]

    elbow, wrist = clip.joint("elbow", "l")[0], clip.joint("wrist", "l")[0]
    forearm = (wrist - elbow) / np.linalg.norm(wrist - elbow, axis=-1, keepdims=True)
    axis = hand_axis(clip)
    assert np.all(np.isfinite(axis))
    np.testing.assert_allclose(axis, forearm, rtol=0, atol=1e-12)
    assert np.abs(hand_axis(full) - forearm).max() > 0.05  # with its end, the hand bends


@pytest.mark.parametrize("clip", sorted(p.stem for p in SHARED_BVH.glob("*.bvh")))
def test_every_shared_clip_stands_upright_at_rest(clip):
    assert figure_refusal(parse_bvh(SHARED_BVH / f"{clip}.bvh")) is None


# ----------------------------------------------------------------------------- --mapping


def _j(names: list[str] | tuple[str, ...]) -> list[str]:
    return [f"J_{n}" for n in names]


def _mapping_of(b: BVH, conv: str) -> dict:
    """A mapping file's content for the clip ``b`` of naming ``conv`` renamed ``J_<name>``:
    its standard joints and figure joints as the naming's tables give them."""
    table = LANDMARKS[conv]

    def first(spec, side):
        cands = (spec,) if isinstance(spec, str) else spec
        return next(n for c in cands if (n := side_name(c, side)) in b.names)

    figure = {"spine": _j(table["spine"])}
    for s in ("l", "r"):
        for k in ("hip", "knee", "ankle", "toe_end", "collar", "hand_end"):
            figure[f"{s}_{k}"] = f"J_{first(table[k], s)}"
    joints = {n: _j(src) for n, src in STANDARD_MAPPINGS[conv].items()}
    return {"units": "cmu" if conv != "daz" else "cm", "joints": joints, "figure": figure}


def _write_mapping(path: Path, data: dict) -> Path:
    text = json.dumps(data) if path.suffix == ".json" else yaml.safe_dump(data, sort_keys=False)
    path.write_text(text)
    return path


def _renamed_file(src: Path, dst: Path) -> Path:
    """The clip's text with every joint renamed ``J_<name>`` (the motion lines untouched)."""
    dst.write_text(re.sub(r"(ROOT|JOINT) (\S+)", r"\1 J_\2", src.read_text()))
    return dst


@pytest.mark.parametrize(
    ("clip", "suffix"), [("cmu_131_01", ".yaml"), ("cmu_13_26", ".yaml"), ("cmu_14_04", ".json")]
)
def test_mapping_on_a_renamed_clip_renders_as_the_known_naming(tmp_path, refs, clip, suffix):
    """Every joint renamed (no known naming), the joints given by a mapping file: the render
    is the known naming's, byte for byte."""
    p, b, ref = refs[clip]
    q = _renamed_file(p, tmp_path / "renamed.bvh")
    assert bvh_convention(parse_bvh(q)) is None
    m = _write_mapping(tmp_path / f"map{suffix}", _mapping_of(b, CMU_CLIPS[clip]))
    seq = tmp_path / "out" / "seq"
    args = ["bvh", str(q), str(seq), "--mapping", str(m), "--start", "0", "--seconds", "0.4",
            "--max-frames", "2", "--size", "128x96", "--motion", "moving", "--seed", "4"]  # fmt: skip
    assert cli_main(args) == 0
    assert json.loads((seq / "synth.json").read_text())["convention"] == "mapping"
    files = [*sorted((ref / "frames").glob("*.png")), ref / "background.png", ref / "sequence.json"]
    assert len(files) == 4
    for f in files:
        assert (seq / f.relative_to(ref)).read_bytes() == f.read_bytes(), f.name
    for name, key in (("joints3d.npz", "joints3d"), ("mocap.npz", "positions")):
        assert np.array_equal(_npz(seq / name)[key], _npz(ref / name)[key])
    assert list(_npz(seq / "mocap.npz")["joint_names"]) == parse_bvh(q).names


def test_convert_bvh_help_names_the_mapping():
    sub = next(a for a in build_parser()._actions if a.dest == "format").choices["bvh"]
    assert "--mapping" in sub.format_help() and "figure:" in sub.format_help()


@pytest.fixture
def renamed_mb(tmp_path, refs):
    p, b, _ = refs["cmu_13_26"]
    return _renamed_file(p, tmp_path / "renamed.bvh"), _mapping_of(b, "mb")


def _drop(d: dict, *path: str) -> dict:
    d = json.loads(json.dumps(d))
    *head, last = path
    inner = d
    for k in head:
        inner = inner[k]
    del inner[last]
    return d


def _set(d: dict, value, *path: str) -> dict:
    d = json.loads(json.dumps(d))
    *head, last = path
    inner = d
    for k in head:
        inner = inner[k]
    inner[last] = value
    return d


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda m: _drop(m, "figure", "l_knee"), "figure: lacks l_knee"),
        (
            lambda m: _set(m, "J_Nowhere", "figure", "l_knee"),
            "figure.l_knee: no joint 'J_Nowhere' in renamed.bvh",
        ),
        (
            lambda m: _set(m, ["J_Nowhere"], "joints", "pelvis"),
            "joints.pelvis: no joint 'J_Nowhere' in renamed.bvh",
        ),
        (lambda m: _set(m, 3, "figure", "l_knee"), "figure.l_knee must be one joint name, got 3"),
        (
            lambda m: _set(m, "J_Hips", "figure", "spine"),
            "figure.spine must be a list of two or more",
        ),
        (lambda m: _set(m, "J_Hips", "figure", "l_foot"), "figure.l_foot: unknown key"),
        (lambda m: _set(m, ["J_Neck1", "J_Head"], "joints", "thorax"), "figure.thorax: needed"),
        (lambda m: _drop(m, "figure"), "figure: missing, needed for a skeleton of no known naming"),
        (lambda m: _drop(m, "units"), "units: missing, needed for a skeleton of no known naming"),
        (lambda m: _drop(m, "joints", "neck"), "lacks the standard joints neck"),
        (lambda m: _set(m, "furlong", "units"), "units must be a positive number"),
    ],
)
def test_bad_mapping_refused_in_one_line(tmp_path, capsys, renamed_mb, change, words):
    bvh, good = renamed_mb
    m = _write_mapping(tmp_path / "map.yaml", change(good))
    out = tmp_path / "out"
    assert cli_main(["bvh", str(bvh), str(out), "--mapping", str(m)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"eetorch.convert: error: {m}: "), err
    assert words in err, err
    assert not out.exists()  # nothing written


def test_unknown_naming_without_mapping_refused(tmp_path, capsys, renamed_mb):
    bvh, _ = renamed_mb
    assert cli_main(["bvh", str(bvh), str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"eetorch.convert: error: {bvh}: ")
    assert "none of the known namings" in err and "--mapping FILE" in err
    assert not (tmp_path / "out").exists()


def test_rig_not_upright_at_rest_refused(tmp_path, capsys, refs):
    """A rig whose bones run along a local axis (its rest pose lying down): the figure, which
    reads each segment's orientation from its rest frame, is refused, not drawn wrong."""
    _, b, _ = refs["cmu_13_26"]
    lying = dataclasses.replace(b, offsets=b.offsets[:, [1, 0, 2]] * [1, -1, 1])  # x <-> y
    p = write_bvh(lying, tmp_path / "lying.bvh")
    assert bvh_convention(parse_bvh(p)) == "mb"
    out = tmp_path / "out"
    assert cli_main(["bvh", str(p), str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith(f"eetorch.convert: error: {p}: the rest pose")
    assert "does not stand upright" in err and "l leg points along" in err
    assert not out.exists()
