"""Captures without a skeleton in the captured-exercise suite: the mocap figure built from joint
centres (eetorch.synth.mocap_figure.centre_skeleton), the HDM05 and KERAAL label files, and a
rendered session's truth against a count by hand."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from system import SHARED_BVH, shared_file

from eetorch.catalogue import catalogue_labels
from eetorch.data.bvh import (
    BVH_TO_WORLD,
    CMU_SCALE,
    bvh_convention,
    bvh_forward_kinematics,
    parse_bvh,
    resample,
    write_bvh,
)
from eetorch.data.labels import LabelFormatError, read_segments
from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError
from eetorch.synth.mocap_figure import centre_skeleton, figure_refusal

EXERCISES = SHARED_BVH.parent / "exercises"
LABELS = Path(__file__).resolve().parents[1] / "conf" / "exercise_labels"
HDM05 = "HDM_bd_05-01_01_120"
KERAAL = "G3-Vicon-CTK-P1T1-Unknown-C-0"
J = {n: i for i, n in enumerate(STANDARD_JOINTS)}


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _world(bvh) -> dict[str, np.ndarray]:
    """Joint name -> ``(T, 3)`` world positions (metres) by the BVH's own forward kinematics."""
    _, X = bvh_forward_kinematics(bvh, CMU_SCALE)
    X = X @ BVH_TO_WORLD.T
    return {n: X[:, k] for k, n in enumerate(bvh.names)}


def _subject(T: int = 40, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Standard joints ``(T, 10, 3)`` and hips ``(T, 2, 3)`` of a subject who sways, turns and
    moves the arms, every segment's length jittering by up to 2 cm from frame to frame (as
    estimated joint centres do), the hip line tilted."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2 * np.pi, T)
    yaw = 0.4 * np.sin(t)
    fwd = np.stack([np.cos(yaw), np.sin(yaw), 0 * t], -1)
    left = np.stack([-np.sin(yaw), np.cos(yaw), 0 * t], -1)
    up = np.array([0.0, 0.0, 1.0])
    jit = lambda L: L + rng.uniform(-0.02, 0.02, (T, 1))  # noqa: E731
    pelvis = np.stack([0.1 * np.sin(t), 0.05 * t, 0.93 + 0.01 * np.cos(2 * t)], -1)
    lean = _unit(up + 0.2 * np.sin(t)[:, None] * fwd + 0.1 * left)
    thorax = pelvis + jit(0.5) * lean
    neck = thorax + jit(0.12) * _unit(lean + 0.1 * fwd)
    head = neck + jit(0.08) * _unit(lean + 0.2 * fwd)
    S = np.zeros((T, 10, 3))
    S[:, J["pelvis"]], S[:, J["thorax"]], S[:, J["neck"]], S[:, J["head"]] = (
        pelvis,
        thorax,
        neck,
        head,
    )
    for s, sg in (("l", 1.0), ("r", -1.0)):
        sho = thorax + jit(0.19) * _unit(sg * left - 0.15 * lean)
        a = 1.2 * np.sin(t + (0 if s == "l" else 1.0))
        d_up = _unit(np.cos(a)[:, None] * (-lean) + np.sin(a)[:, None] * (sg * left + 0.3 * fwd))
        elb = sho + jit(0.3) * d_up
        d_fore = _unit(d_up + (0.8 + 0.7 * np.sin(2 * t))[:, None] * fwd)
        S[:, J[f"{s}_shoulder"]], S[:, J[f"{s}_elbow"]] = sho, elb
        S[:, J[f"{s}_wrist"]] = elb + jit(0.25) * d_fore
    hip_line = _unit(left + 0.1 * up)
    half = jit(0.09)
    H = np.stack([pelvis + half * hip_line, pelvis - half * hip_line], axis=1)
    return S, H


def _median(a, b) -> float:
    return float(np.median(np.linalg.norm(b - a, axis=-1)))


# ----------------------------------------------------------------------------- the figure


@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_centre_figure_keeps_bone_lengths_and_the_joints_directions(posture):
    S, H = _subject()
    bvh = centre_skeleton(S, H, 25.0, posture=posture)
    assert bvh_convention(bvh) == "3dsmax" and figure_refusal(bvh) is None
    X = _world(bvh)
    # every bone one length over the frames
    for j, p in enumerate(bvh.parents):
        if p >= 0:
            L = np.linalg.norm(X[bvh.names[j]] - X[bvh.names[p]], axis=-1)
            assert np.ptp(L) < 1e-9, bvh.names[j]
    # the standard joints: the pelvis as captured, each bone the capture's direction and its
    # median length (Head_End at twice the neck-head distance: the head midway)
    pelvis = 0.5 * (X["LeftHip"] + X["RightHip"])
    np.testing.assert_allclose(pelvis, S[:, J["pelvis"]], atol=1e-12)
    fig = {"pelvis": pelvis, "thorax": X["Neck"], "neck": X["Head"],
           "head": 0.5 * (X["Head"] + X["Head_End"])}  # fmt: skip
    for s, Side in (("l", "Left"), ("r", "Right")):
        for part in ("shoulder", "elbow", "wrist"):
            fig[f"{s}_{part}"] = X[f"{Side}{part.capitalize()}"]
    bones = [("pelvis", "thorax"), ("thorax", "neck"), ("neck", "head")]
    bones += [(a, f"{s}_{b}") for s in "lr" for a, b in
              (("thorax", "shoulder"), (f"{s}_shoulder", "elbow"), (f"{s}_elbow", "wrist"))]  # fmt: skip
    for a, b in bones:
        got = fig[b] - fig[a]
        want = S[:, J[b]] - S[:, J[a]]
        np.testing.assert_allclose(_unit(got), _unit(want), atol=1e-9, err_msg=f"{a}-{b}")
        np.testing.assert_allclose(np.linalg.norm(got, axis=-1), _median(S[:, J[a]], S[:, J[b]]),
                                   atol=1e-9, err_msg=f"{a}-{b}")  # fmt: skip


@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_centre_figure_derives_spine_hips_legs_and_hands_as_stated(posture):
    """The landmarks the capture lacks, computed by hand from the rules of the docstring."""
    S, H = _subject(seed=1)
    X = _world(centre_skeleton(S, H, 25.0, posture=posture))
    p, th = S[:, J["pelvis"]], S[:, J["thorax"]]
    L = _median(p, th)
    u = _unit(th - p)
    np.testing.assert_allclose(X["Chest"], p + 0.404 * L * u, atol=1e-9)
    np.testing.assert_allclose(X["Chest2"], p + (0.404 + 0.207) * L * u, atol=1e-9)
    # the hips level, half the median hip width to each side; the legs CMU 13's (0.425 and
    # 0.461 m) scaled by the upper arm (mean of the sides' medians) over CMU 13's 0.325 m
    line = H[:, 0] - H[:, 1]
    line[:, 2] = 0.0
    left = _unit(line)
    half = 0.5 * _median(H[:, 1], H[:, 0])
    z = np.array([0.0, 0.0, 1.0])
    fwd = np.cross(left, z)
    arm = 0.5 * sum(_median(S[:, J[f"{s}_shoulder"]], S[:, J[f"{s}_elbow"]]) for s in "lr")
    k = arm / 0.325
    for Side, sg in (("Left", 1.0), ("Right", -1.0)):
        hip = p + sg * half * left
        np.testing.assert_allclose(X[f"{Side}Hip"], hip, atol=1e-9)
        knee = hip + 0.425 * k * (fwd if posture == "seated" else -z)
        ankle = knee - 0.461 * k * z
        np.testing.assert_allclose(X[f"{Side}Knee"], knee, atol=1e-9)
        np.testing.assert_allclose(X[f"{Side}Ankle"], ankle, atol=1e-9)
        toe = ankle + k * (0.129 * fwd - 0.031 * z)
        np.testing.assert_allclose(X[f"{Side}Toe"], toe, atol=1e-9)
        np.testing.assert_allclose(X[f"{Side}Toe_End"], toe + 0.067 * k * fwd, atol=1e-9)
        # the hand continues the forearm, CMU's 0.167 m scaled alike
        w, e = X[f"{Side}Wrist"], X[f"{Side}Elbow"]
        np.testing.assert_allclose(X[f"{Side}Wrist_End"], w + 0.167 * k * _unit(w - e), atol=1e-9)
        # the collar at the top of the spine
        np.testing.assert_allclose(X[f"{Side}Collar"], X["Neck"], atol=1e-9)


def test_centre_figure_resamples_and_survives_the_bvh_file(tmp_path):
    S, H = _subject(T=61)
    b = centre_skeleton(S, H, 60.0, out_fps=25.0)
    assert b.fps == pytest.approx(25.0) and b.num_frames == 26  # 1 s: frames 0..25
    X = _world(b)
    np.testing.assert_allclose(0.5 * (X["LeftHip"] + X["RightHip"]),
                               resample(S[:, J["pelvis"]], 60.0, 25.0), atol=1e-12)  # fmt: skip
    back = _world(parse_bvh(write_bvh(b, tmp_path / "c.bvh")))
    for n in b.names:
        np.testing.assert_allclose(back[n], X[n], atol=2e-5, err_msg=n)


def test_centre_figure_fills_gaps_and_refuses_bad_input():
    S, H = _subject(T=20)
    gap = S.copy()
    gap[5:8, J["l_wrist"]] = np.nan
    X = _world(centre_skeleton(gap, H, 25.0))
    assert np.isfinite(X["LeftWrist"]).all()
    never = S.copy()
    never[:, J["r_elbow"]] = np.nan
    with pytest.raises(InputError, match=r"^clip\.c3d: joint r_elbow has no finite position"):
        centre_skeleton(never, H, 25.0, path="clip.c3d")
    with pytest.raises(InputError, match=r"^clip\.c3d: hips must be \(20, 2, 3\)"):
        centre_skeleton(S, H[:, :1], 25.0, path="clip.c3d")
    with pytest.raises(InputError, match="posture must be one of standing, seated"):
        centre_skeleton(S, H, 25.0, posture="lying")


@pytest.mark.shared_data
@pytest.mark.parametrize("clip", [HDM05, KERAAL])
def test_the_captures_figures(clip):
    """The figure of HDM05's and KERAAL's estimated joints: one length per bone, the estimated
    joints' directions (the joints resampled to 25 fps)."""
    from eetorch.synth.exercise_capture import find_clips

    path = shared_file(EXERCISES / (f"{clip}.c3d" if clip == HDM05 else f"{clip}.txt"))
    (c,) = [c for c in find_clips(EXERCISES) if c.name == clip]
    assert c.motion == path and c.split == "test"
    bvh = c.load(25.0)
    if clip == HDM05:
        from eetorch.data.c3d import read_c3d_joints

        m = read_c3d_joints(path)
        S, fps = m.standard, m.fps
    else:
        from eetorch.data.keraal import read_keraal

        k = read_keraal(path)
        S, fps = k.standard, k.fps
    S = resample(S, fps, 25.0)
    X = _world(bvh)
    for j, p in enumerate(bvh.parents):
        if p >= 0:
            assert np.ptp(np.linalg.norm(X[bvh.names[j]] - X[bvh.names[p]], axis=-1)) < 1e-9
    for a, b, n in (("l_shoulder", "l_elbow", "LeftElbow"), ("r_elbow", "r_wrist", "RightWrist")):
        parent = {"LeftElbow": "LeftShoulder", "RightWrist": "RightElbow"}[n]
        np.testing.assert_allclose(_unit(X[n] - X[parent]), _unit(S[:, J[b]] - S[:, J[a]]),
                                   atol=1e-9)  # fmt: skip
    seated = clip == KERAAL  # the knees level with the hips, else below them
    drop = X["LeftHip"][:, 2] - X["LeftKnee"][:, 2]
    assert np.allclose(drop, 0.0, atol=1e-9) if seated else (drop > 0.3).all()


# ----------------------------------------------------------------------------- the labels


def test_label_files_cut_at_the_right_frames():
    segs = read_segments(LABELS / f"{HDM05}.yaml", 25.0, 1234)
    kept, skipped = catalogue_labels(segs)
    # frames at 25 fps: ceil(start * 25) ... ceil(end * 25)
    assert [(s.exercise, s.side, s.start_frame, s.end_frame) for s, _ in kept] == [
        ("waving", "r", 250, 358),  # 10.0-14.3 s
        ("waving", "l", 488, 563),  # 19.5-22.5 s
        ("shoulder_abduction", None, 713, 813),  # 28.5-32.5 s
    ]
    assert skipped == ["right_arm_circles", "left_arm_circles", "clapping_in_front",
                       "clapping_above_head"]  # fmt: skip
    # KERAAL: the whole table, at its own 60 Hz (390 frames) and resampled to 25 fps (163)
    for fps, n in ((60.0, 390), (25.0, 163)):
        (seg,) = read_segments(LABELS / f"{KERAAL}.yaml", fps, n)
        assert (seg.exercise, seg.start_frame, seg.end_frame, seg.side) == (
            "shoulder_flexion", 0, n, None)  # fmt: skip


def test_a_bad_side_is_refused_in_one_line(tmp_path):
    f = tmp_path / "clip.yaml"
    f.write_text("segments:\n  - {start: 0, end: 2, exercise: waving}\n"
                 "  - {start: 2, end: 4, exercise: waving, side: left}\n")  # fmt: skip
    with pytest.raises(LabelFormatError, match=r"clip\.yaml:3: side must be l or r, got 'left'"):
        read_segments(f, 25.0)


@pytest.mark.shared_data
def test_a_side_for_a_two_sided_exercise_is_refused(tmp_path):
    from eetorch.synth.exercise_capture import find_clips, plan_sessions

    d = tmp_path / "clips"
    d.mkdir()
    (d / f"{KERAAL}.txt").symlink_to(shared_file(EXERCISES / f"{KERAAL}.txt"))
    (d / f"{KERAAL}.yaml").write_text("- {start: 0, end: 6, exercise: shoulder_flexion, side: r}\n")
    clips = find_clips(d, labels_dir=None)
    with pytest.raises(InputError, match=rf"{KERAAL}\.yaml: segment at 0 s: side r is for a "
                                         "one-sided exercise, shoulder_flexion is bilateral"):  # fmt: skip
        plan_sessions(clips, {c.name: c.load(25.0) for c in clips})


# ----------------------------------------------------------------------------- rendered


def _hdm05_clips(tmp_path: Path) -> Path:
    d = tmp_path / "clips"
    d.mkdir()
    (d / f"{HDM05}.c3d").symlink_to(shared_file(EXERCISES / f"{HDM05}.c3d"))
    return d


# Read by eye on the plotted curves of the estimated joints (HDM05, 120 Hz): both arms from
# wide apart to overhead, the shoulders' abduction peaking near 28.9, 29.95, 31.0 and 32.15 s
# (the last one lower, 130 deg); the right elbow's waves peaking near 10.7, 11.2, 11.65, 12.0,
# 12.4, 12.85, 13.3 and 13.7 s.
HAND_PEAKS = {
    "shoulder_abduction": [28.9, 29.95, 31.0, 32.15],
    "waving_r": [10.7, 11.22, 11.65, 12.0, 12.42, 12.85, 13.3, 13.72],
}


@pytest.mark.shared_data
def test_rendered_sessions_truth_against_a_hand_count(tmp_path):
    from eetorch.data import load_sequence
    from eetorch.synth.exercise_capture import write_exercise_suite

    out = tmp_path / "suite"
    # views as plan_sessions gives them with HDM05 alone: segment j from views j and j + 1
    names = [f"{HDM05}_shoulder_abduction_front_seated", f"{HDM05}_waving_r_front_standing"]
    paths = write_exercise_suite(out, _hdm05_clips(tmp_path), only=names, size=(64, 48),
                                 progress=False)  # fmt: skip
    suite = json.loads((out / "suite.json").read_text(encoding="utf-8"))
    assert suite["splits"] == {"dev": [], "test": [HDM05]}
    assert suite["skipped_labels"][HDM05] == ["right_arm_circles", "left_arm_circles",
                                              "clapping_in_front", "clapping_above_head"]  # fmt: skip
    rows = {r["name"]: r for r in suite["sessions"]}
    assert sorted(rows) == sorted(names) and len(paths) == 2
    for name, key in zip(names, HAND_PEAKS):
        r = rows[name]
        t = json.loads((out / r["path"] / "truth.json").read_text(encoding="utf-8"))
        assert t == r["truth"] and r["split"] == "test"
        start = t["segment"]["start_s"]
        assert t["count"] == len(HAND_PEAKS[key])
        peaks = [start + rep["peak_s"] for rep in t["repetitions"]]
        np.testing.assert_allclose(peaks, HAND_PEAKS[key], atol=0.15)
        seq = load_sequence(out / r["path"])
        assert (
            seq.num_frames
            == r["num_frames"]
            == t["segment"]["end_frame"] - t["segment"]["start_frame"]
        )
        seq.close()
    wave = rows[names[1]]
    assert wave["side"] == "r" and wave["truth"]["carriers"] == ["r_elbow_flexion"]
    assert {sd["side"] for rep in wave["truth"]["repetitions"] for sd in rep["sides"]} == {"r"}
    assert "side" not in rows[names[0]]
    assert [s["side"] for s in rows[names[0]]["truth"]["repetitions"][0]["sides"]] == ["l", "r"]
