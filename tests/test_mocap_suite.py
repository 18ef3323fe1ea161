"""Tests of the motion-capture benchmark (eetorch.synth.mocap_figure, eetorch.synth.mocap_suite)."""

from __future__ import annotations

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from system import SHARED_BVH

import eetorch.synth.mocap_figure as mocap_figure_module
import eetorch.synth.mocap_suite as mocap_suite_module
from eetorch.data import STANDARD_JOINTS, load_sequence
from eetorch.data.bvh import bvh_standard_joints, bvh_units, parse_bvh
from eetorch.synth.mocap_figure import (
    MocapShape,
    build_mocap_figure,
    mocap_clip,
    random_shape,
    scale_skeleton,
)
from eetorch.synth.mocap_suite import (
    DEV_CLIPS,
    TEST_CLIPS,
    MocapVariant,
    render_mocap_sequence,
    suite_plan,
    write_mocap_suite,
)

BVH_DIR = SHARED_BVH  # ../shared/data/bvh
ONE_PER_CONVENTION = ["cmu_131_01", "cmu_13_26", "cmu_14_04"]  # 3dsMax, MB, Daz
J = STANDARD_JOINTS.index


@pytest.fixture(scope="module")
def bvhs():
    return {c: parse_bvh(BVH_DIR / f"{c}.bvh") for c in ONE_PER_CONVENTION + ["cmu_88_10"]}


def _distance_to_figure(fig, points: np.ndarray) -> np.ndarray:
    """Signed distance-like value ``(T, P)``: <= 0 where a point is inside some primitive.

    Capsules: distance to the axis segment minus the radius (plain geometry); ellipsoids:
    ``|A^-1 R^T (p - c)| - 1``.
    """
    a, b, r = fig.cap_a, fig.cap_b, fig.cap_radius
    out = []
    for k in range(points.shape[1]):
        p = points[:, k][:, None]  # (T, 1, 3)
        ab = b - a
        t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0, 1)
        d_cap = np.linalg.norm(p - (a + t[..., None] * ab), axis=-1) - r
        q = np.einsum("tmji,tmj->tmi", fig.ell_rotation, p - fig.ell_center) / fig.ell_axes
        d_ell = np.linalg.norm(q, axis=-1) - 1.0
        out.append(np.minimum(d_cap.min(1), d_ell.min(1)))
    return np.stack(out, 1)


# ---------------------------------------------------------------------------------------
# The figure
# ---------------------------------------------------------------------------------------


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", ONE_PER_CONVENTION + ["cmu_88_10"])
def test_figure_encloses_ground_truth(bvhs, clip):
    shape = random_shape(np.random.default_rng(3))
    c = mocap_clip(bvhs[clip], 0.5, 4.0, shape=shape)
    fig = build_mocap_figure(c)
    assert len(fig) == len(c) == c.standard.shape[0]
    d = _distance_to_figure(fig, c.standard)
    assert np.all(d <= 0.0), (
        f"joints outside the figure: {np.array(STANDARD_JOINTS)[(d > 0).any(0)]}"
    )
    # and the figure is on the floor, not through it
    lowest = np.minimum(fig.cap_a - fig.cap_radius[:, None], fig.cap_b - fig.cap_radius[:, None])
    assert lowest[..., 2].min() > -0.04  # the floor is the whole clip's (5th percentile)
    assert np.percentile(lowest[..., 2].min(1), 5) == pytest.approx(0.0, abs=0.025)


@pytest.mark.shared_data
def test_ground_truth_is_the_mapped_skeleton(bvhs):
    """joints3d are the convention's standard joints of the scaled skeleton, in metres."""
    b = bvhs["cmu_14_04"]
    shape = MocapShape(stature=1.05, arms=0.97, shoulder_width=0.36)
    c = mocap_clip(b, 0.0, 2.0, fps=30.0, shape=shape, floor=False)  # 30 fps: source frames
    ref = bvh_standard_joints(scale_skeleton(b, shape), scale=bvh_units(b) * shape.stature)
    np.testing.assert_allclose(c.standard, ref[: len(c)], atol=1e-6)  # unwrapped angles: 1e-8
    width = np.linalg.norm(c.standard[:, J("l_shoulder")] - c.standard[:, J("r_shoulder")], axis=-1)
    assert width[0] == pytest.approx(0.36, abs=0.03)  # rest width 0.36, arms move it a little


def test_module_does_not_import_the_body_model():
    for mod in (mocap_figure_module, mocap_suite_module):
        tree = ast.parse(Path(mod.__file__).read_text())
        names = []
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names += [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names.append(node.module or "")
                names += [f"{node.module}.{a.name}" for a in node.names]
        assert not [n for n in names if n.startswith("eetorch.body")], mod.__name__
        assert not [n for n in names if n.endswith(("BodyModel", "build_figure"))], mod.__name__


@pytest.mark.shared_data
def test_figure_never_builds_a_body_model(bvhs, monkeypatch, tmp_path):
    """A tripwire: constructing eetorch's tracking model during the build fails the test."""
    import eetorch.body.model as model

    def tripwire(*args, **kwargs):
        raise AssertionError("the mocap figure must not build eetorch's BodyModel")

    monkeypatch.setattr(model.BodyModel, "__init__", tripwire)
    fig = build_mocap_figure(mocap_clip(bvhs["cmu_13_26"], 0.0, 1.0))
    assert fig.cap_a.shape[1] > 10
    v = next(v for v in suite_plan(0) if v.name == "cmu_14_12_natural_on_spot")
    render_mocap_sequence(tmp_path / "s", v, BVH_DIR, max_frames=2)


@pytest.mark.shared_data
def test_changing_bvh_offsets_changes_the_figure(bvhs):
    b = bvhs["cmu_14_04"]
    k = b.index("lHand")  # offset of the wrist from the elbow: the left forearm
    off = b.offsets.copy()
    off[k] *= 1.3
    b2 = dataclasses.replace(b, offsets=off)
    f1 = build_mocap_figure(mocap_clip(b, 0.0, 1.0))
    f2 = build_mocap_figure(mocap_clip(b2, 0.0, 1.0))
    i = f1.cap_names.index("l_forearm")
    len1 = np.linalg.norm(f1.cap_b[:, i] - f1.cap_a[:, i], axis=-1)
    len2 = np.linalg.norm(f2.cap_b[:, i] - f2.cap_a[:, i], axis=-1)
    np.testing.assert_allclose(len1, 0.01 * np.linalg.norm(b.offsets[k]), rtol=1e-9)
    np.testing.assert_allclose(len2, 1.3 * len1, rtol=1e-9)
    r = f1.cap_names.index("r_forearm")
    np.testing.assert_allclose(f1.cap_b[:, r] - f1.cap_a[:, r], f2.cap_b[:, r] - f2.cap_a[:, r])


@pytest.mark.shared_data
def test_figure_proportions_are_not_the_fitted_models(bvhs):
    """The parts eetorch.body.subject derives by ratio (crown, hand) come from the mocap shape."""
    from eetorch.body.subject import bone_lengths_from_joints

    for clip in ONE_PER_CONVENTION:
        c = mocap_clip(bvhs[clip], 0.0, 1.0)
        fig = build_mocap_figure(c)
        bones = bone_lengths_from_joints(c.standard[0])
        h = fig.ell_names.index("head")
        top = fig.ell_center[0, h] + fig.ell_rotation[0, h][:, 2] * fig.ell_axes[h, 2]
        crown_fig = np.linalg.norm(top - c.standard[0, J("head")])
        assert abs(crown_fig - bones.head_top) > 0.03, clip
        lh = fig.ell_names.index("l_hand")
        tip = fig.ell_center[0, lh] + fig.ell_rotation[0, lh][:, 2] * fig.ell_axes[lh, 2]
        hand_fig = np.linalg.norm(tip - c.standard[0, J("l_wrist")])
        assert abs(hand_fig - bones.l_hand) > 0.005, clip


@pytest.mark.shared_data
def test_shape_changes_ground_truth_and_girth_does_not(bvhs):
    b = bvhs["cmu_13_26"]
    base = mocap_clip(b, 0.0, 1.0, floor=False)
    longer = mocap_clip(b, 0.0, 1.0, shape=MocapShape(arms=1.05), floor=False)
    ua = [
        np.linalg.norm(c.standard[0, J("l_wrist")] - c.standard[0, J("l_elbow")])
        for c in (base, longer)
    ]
    assert ua[1] == pytest.approx(1.05 * ua[0], rel=1e-9)
    girth = mocap_clip(b, 0.0, 1.0, shape=MocapShape(girth=1.2), floor=False)
    np.testing.assert_allclose(girth.standard, base.standard)
    r0 = build_mocap_figure(base).cap_radius
    r1 = build_mocap_figure(girth).cap_radius
    assert np.all(r1 >= r0) and np.any(r1 > r0)


# ---------------------------------------------------------------------------------------
# Variants
# ---------------------------------------------------------------------------------------


@pytest.mark.shared_data
def test_on_spot_keeps_pelvis_fixed_moving_does_not(bvhs):
    b = bvhs["cmu_131_01"]  # a walk of more than 2 m
    spot = mocap_clip(b, 1.0, 6.0, on_spot=True)
    moving = mocap_clip(b, 1.0, 6.0, on_spot=False)
    p_spot, p_move = spot.standard[:, J("pelvis")], moving.standard[:, J("pelvis")]
    np.testing.assert_allclose(
        p_spot[:, :2], np.broadcast_to(p_spot[0, :2], p_spot[:, :2].shape), atol=1e-9
    )
    assert np.linalg.norm(p_move[-1, :2] - p_move[0, :2]) > 1.0
    # everything else as captured: the same pose relative to the pelvis, same heights
    np.testing.assert_allclose(
        spot.standard - p_spot[:, None], moving.standard - p_move[:, None], atol=1e-9
    )


@pytest.mark.shared_data
def test_slowed_variant_has_twice_the_frames(bvhs):
    b = bvhs["cmu_14_04"]
    nat = mocap_clip(b, 1.0, 3.0, speed=1.0, floor=False)
    slow = mocap_clip(b, 1.0, 3.0, speed=0.5, floor=False)
    assert len(nat) == 76 and len(slow) == 2 * len(nat) - 1
    np.testing.assert_allclose(slow.standard[::2], nat.standard, atol=1e-9)
    assert len(mocap_clip(b, 1.0, 3.0, speed=0.5)) == len(slow)
    assert slow.fps == nat.fps == 25.0


def test_plan_split_by_clip_and_covers_the_variants():
    plan = suite_plan(0)
    by = {s: [v for v in plan if v.split == s] for s in ("dev", "test")}
    clips = {
        s: {v.clip for v in vs} | {v.second_clip for v in vs if v.second_clip}
        for s, vs in by.items()
    }
    assert not clips["dev"] & clips["test"]
    assert set(DEV_CLIPS) == clips["dev"] and set(TEST_CLIPS) == clips["test"]
    for s, vs in by.items():
        assert 10 <= len(vs) <= 14, s
        assert len({v.name for v in vs}) == len(vs)
        assert {v.tag for v in vs} == {"slow_on_spot", "natural_on_spot", "moving"}, s
        assert any(not v.plate for v in vs), s
        assert any(v.clutter == "person" for v in vs) and any(v.clutter == "moving" for v in vs), s
        assert any(tuple(v.size) == (640, 480) for v in vs), s
        assert any(abs(v.azimuth) >= 40 for v in vs) and all(abs(v.azimuth) <= 60 for v in vs), s
        assert all(0.8 <= v.camera_height <= 2.0 for v in vs), s
        assert any(v.jpeg_quality for v in vs) and any(v.motion_blur for v in vs), s
        assert all(v.speed == 1.0 for v in vs if v.motion_blur), s
        assert {v.clothing for v in vs} == {"striped", "plain", "low_contrast"}, s
    # deterministic from the seed, different for another seed
    assert suite_plan(0) == plan
    assert [v.azimuth for v in suite_plan(1)] != [v.azimuth for v in plan]


# ---------------------------------------------------------------------------------------
# Rendering
# ---------------------------------------------------------------------------------------


def _variant(**kw) -> MocapVariant:
    base = dict(
        name="t",
        split="dev",
        clip="cmu_14_04",
        tag="natural_on_spot",
        seconds=2.0,
        start=0.5,
        seed=5,
    )
    base.update(kw)
    return MocapVariant(**base)


@pytest.mark.shared_data
def test_first_frames_are_the_whole_sequences_frames_at_another_size(tmp_path):
    """``first_frames``: the first frames of the sequence planned whole (its camera and truth,
    unlike ``max_frames``, which plans a shorter one), also at twice the size (the intrinsics
    doubled about the pixel centres, the pose the same)."""
    v = _variant(seconds=1.0, size=(64, 48))
    render_mocap_sequence(tmp_path / "w", v, BVH_DIR)
    whole = load_sequence(tmp_path / "w")
    render_mocap_sequence(tmp_path / "f", v, BVH_DIR, first_frames=3)
    first = load_sequence(tmp_path / "f")
    assert first.num_frames == 3 and whole.num_frames > 3
    np.testing.assert_allclose(first.gt_joints, whole.gt_joints[:3])
    for k in ("K", "R", "t"):
        np.testing.assert_allclose(first.camera_dict[k], whole.camera_dict[k])
    np.testing.assert_array_equal(first.frames[2], whole.frames[2])
    render_mocap_sequence(tmp_path / "x2", dataclasses.replace(v, size=(128, 96)), BVH_DIR,
                          first_frames=3)  # fmt: skip
    big = load_sequence(tmp_path / "x2")
    K, K2 = np.asarray(whole.camera_dict["K"]), np.asarray(big.camera_dict["K"])
    np.testing.assert_allclose(K2[0, 0], 2 * K[0, 0])
    np.testing.assert_allclose(K2[:2, 2], 2 * (K[:2, 2] + 0.5) - 0.5)
    for k in ("R", "t"):
        np.testing.assert_allclose(big.camera_dict[k], whole.camera_dict[k])
    render_mocap_sequence(tmp_path / "m", v, BVH_DIR, max_frames=3)  # planned 3 frames long
    short = load_sequence(tmp_path / "m")
    assert short.num_frames == 3 and not np.allclose(short.camera_dict["K"], K)


@pytest.mark.shared_data
def test_no_plate_sequence_loads(tmp_path):
    v = _variant(plate=False, jpeg_quality=70, clutter="moving")
    info = render_mocap_sequence(tmp_path / "np", v, BVH_DIR, max_frames=3)
    assert not (tmp_path / "np" / "background.png").exists()
    seq = load_sequence(tmp_path / "np")
    assert seq.background is None and seq.num_frames == 3 and seq.gt_joints.shape == (3, 10, 3)
    np.testing.assert_allclose(seq.initial_joints, seq.gt_joints[0])
    assert info["plate"] is False and info["jpeg_quality"] == 70
    meta = json.loads((tmp_path / "np" / "synth.json").read_text())
    for key in ("clip", "window_s", "speed", "motion", "image_size", "azimuth_deg", "camera_height_m",
                "plate", "clutter", "clothing", "shape"):  # fmt: skip
        assert key in meta
    # the subject is in the picture: every ground-truth joint projects inside the image
    c = seq.camera_dict
    xc = seq.gt_joints.reshape(-1, 3) @ np.asarray(c["R"]).T + np.asarray(c["t"])
    uv = xc @ np.asarray(c["K"]).T
    uv = uv[:, :2] / uv[:, 2:3]
    assert np.all((uv > 0) & (uv < np.asarray(seq.image_size)))


@pytest.mark.shared_data
def test_rendering_is_deterministic_from_the_seed(tmp_path):
    v = _variant(clutter="person", second_clip="cmu_13_26", background_clutter=3)
    for name in ("a", "b"):
        render_mocap_sequence(tmp_path / name, v, BVH_DIR, max_frames=2)
    render_mocap_sequence(tmp_path / "c", dataclasses.replace(v, seed=6), BVH_DIR, max_frames=2)
    seqs = {n: load_sequence(tmp_path / n) for n in "abc"}
    np.testing.assert_array_equal(seqs["a"].frames[1], seqs["b"].frames[1])
    np.testing.assert_array_equal(seqs["a"].background, seqs["b"].background)
    np.testing.assert_array_equal(seqs["a"].gt_joints, seqs["b"].gt_joints)
    assert np.abs(seqs["a"].frames[1].astype(int) - seqs["c"].frames[1].astype(int)).mean() > 1.0
    assert not np.allclose(seqs["a"].gt_joints, seqs["c"].gt_joints)  # another body shape


@pytest.mark.shared_data
def test_write_suite_layout(tmp_path):
    names = ["dev/cmu_14_04_natural_on_spot", "test/cmu_88_11_slow_on_spot"]
    paths = write_mocap_suite(tmp_path, 0, only=names, max_frames=2, progress=False)
    assert [p.relative_to(tmp_path).as_posix() for p in paths] == names
    suite = json.loads((tmp_path / "suite.json").read_text())
    assert [e["path"] for e in suite["sequences"]] == names
    assert [e["tag"] for e in suite["sequences"]] == ["natural_on_spot", "slow_on_spot"]
    assert [e["split"] for e in suite["sequences"]] == ["dev", "test"]
    assert not set(suite["splits"]["dev"]) & set(suite["splits"]["test"])
    assert not (tmp_path / "test/cmu_88_11_slow_on_spot/background.png").exists()  # plan: no plate
    for n in names:
        assert load_sequence(tmp_path / n).num_frames == 2


@pytest.mark.shared_data
def test_props_support_the_subject():
    """A stool under the sitting pelvis (seat top at the underside of the thighs) and steps
    whose tops are where the climbing feet stand."""
    from eetorch.synth.mocap_suite import prop_primitives

    shape = MocapShape()
    b = parse_bvh(BVH_DIR / "cmu_14_31.bvh")
    prims = prop_primitives(b, shape, "stool")
    seat = next(p for p in prims if p[0] == "ell")
    top = seat[1][2] + seat[3][2]
    c = mocap_clip(b, 0.0, (b.num_frames - 1) / b.fps, fps=10.0, shape=shape)
    pel = c.standard[:, J("pelvis")]
    sit = pel[:, 2] < 0.6
    assert sit.sum() > 50  # two long sits
    under_thighs = np.median(pel[sit, 2]) - shape.thigh_radius * shape.girth
    assert abs(top - under_thighs) < 0.02
    assert np.linalg.norm(np.median(pel[sit, :2], axis=0) - seat[1][:2]) < 0.1
    assert 0.25 < top < 0.5  # a step stool
    b = parse_bvh(BVH_DIR / "cmu_14_21.bvh")
    logs = [p for p in prop_primitives(b, shape, "steps") if p[0] == "cap"]
    columns: dict[tuple, float] = {}
    for p in logs:  # stacked logs: one column per step, its top the step's tread
        key = tuple(np.round(p[1][:2], 3))
        columns[key] = max(columns.get(key, 0.0), p[1][2] + p[3])
    tops = sorted(columns.values())
    assert len(tops) == 3  # three steps
    assert tops[-1] == pytest.approx(0.6, abs=0.05)
    assert all(0.15 < t1 - t0 < 0.25 for t0, t1 in zip([0.0, *tops[:-1]], tops))


@pytest.mark.shared_data
def test_windows_skip_the_discontinuous_first_frame():
    """cmu_14_04's frame 0 is 0.5 m away from frame 1: the chosen window starts after it."""
    from eetorch.data.bvh import bvh_standard_joints, parse_bvh
    from eetorch.synth.mocap_suite import active_window, find_bvh_dir

    bvh = parse_bvh(find_bvh_dir() / "cmu_14_04.bvh")
    j = bvh_standard_joints(bvh)
    step = np.linalg.norm(np.diff(j, axis=0), axis=-1).max(-1)
    assert step[0] > 10 * np.median(step)  # the jump is in the data
    start = active_window(bvh, 5.0, on_spot=True)
    assert start >= 0.5
    k = int(round(start * bvh.fps))
    assert step[k : k + int(5 * bvh.fps)].max() < 5 * np.median(step) + 0.05
