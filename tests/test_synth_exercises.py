"""The captured-exercise suite (eetorch.synth.exercise_capture) and its truth
(eetorch.synth.exercise_truth)."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from system import SHARED_BVH

import eetorch.synth.exercise_truth as truth_module
from eetorch.catalogue import get_exercise
from eetorch.data.labels import LabelFormatError, Segment, read_segments
from eetorch.synth.exercise_truth import (
    REVERSAL_FRACTION,
    moving_average,
    pick_repetitions,
    session_truth,
)

EXERCISES = SHARED_BVH.parent / "exercises"
REPO = Path(__file__).resolve().parents[1]
FPS = 25.0


# ----------------------------------------------------------------------------- the rule


def _rises(peaks, fps=FPS, seconds_each=2.0, base=10.0, lead=0.5):
    """A curve at ``base`` rising to each of ``peaks`` and back (raised cosines), with
    ``lead`` seconds at rest before and after."""
    n = int(seconds_each * fps)
    parts = [np.full(int(lead * fps), base)]
    for p in peaks:
        parts.append(base + (p - base) * 0.5 * (1 - np.cos(2 * np.pi * np.arange(n) / n)))
    parts.append(np.full(int(lead * fps), base))
    return np.concatenate(parts)


def test_module_does_not_import_the_counter_under_test():
    tree = ast.parse(Path(truth_module.__file__).read_text(encoding="utf-8"))
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom) and n.module}
    assert not [n for n in names if n.startswith("eetorch.exercise")]


def test_moving_average_is_centred_and_keeps_a_constant():
    y = np.arange(10.0)
    np.testing.assert_allclose(moving_average(y, 3)[1:-1], y[1:-1])
    np.testing.assert_allclose(moving_average(np.full(7, 4.0), 5), 4.0)


def test_single_carrier_counts_and_measures_each_rise():
    y = _rises([90.0, 70.0, 80.0])
    reps, partial = pick_repetitions({"trunk_flexion": y}, FPS, get_exercise("toe_touch"))
    assert [r.side for r in reps] == ["both"] * 3 and partial == []
    np.testing.assert_allclose([r.sides[0].peak for r in reps], [90, 70, 80], atol=0.5)
    np.testing.assert_allclose([r.sides[0].rom for r in reps], [80, 60, 70], atol=0.5)
    assert [r.rep for r in reps] == [1, 2, 3]
    np.testing.assert_allclose([r.peak_s for r in reps], [1.5, 3.5, 5.5], atol=0.05)


def test_a_turn_just_under_the_reversal_threshold_is_not_a_repetition():
    # two bends of 80 degrees with a dip between them of the threshold's size, minus and plus
    span = 80.0
    for dip, count in ((REVERSAL_FRACTION * span - 2.0, 1), (REVERSAL_FRACTION * span + 2.0, 2)):
        n = 50
        bump = 0.5 * (1 - np.cos(2 * np.pi * np.arange(n) / n))
        mid = 90.0 - dip * np.sin(np.pi * np.arange(n) / n)
        y = np.concatenate([np.full(12, 10.0), 10 + 80 * bump[:25], mid, 10 + 80 * bump[25:],
                            np.full(12, 10.0)])  # fmt: skip
        reps, _ = pick_repetitions({"trunk_flexion": y}, FPS, get_exercise("toe_touch"))
        assert len(reps) == count, dip


def test_unfinished_movements_are_partial():
    y = _rises([90.0, 90.0])
    start_high = y[37:]  # the session starts at the first peak: its rise was not seen
    reps, partial = pick_repetitions({"trunk_flexion": start_high}, FPS, get_exercise("toe_touch"))
    assert len(reps) == 1 and len(partial) == 1 and partial[0] < 0.2
    end_high = y[: len(y) - 37]  # ends at the last peak
    reps, partial = pick_repetitions({"trunk_flexion": end_high}, FPS, get_exercise("toe_touch"))
    assert len(reps) == 1 and len(partial) == 1


def test_still_subject_has_no_repetition_and_noise_adds_none():
    rng = np.random.default_rng(0)
    still = 20 + rng.normal(0, 1.0, 200)
    assert pick_repetitions({"trunk_flexion": still}, FPS, get_exercise("toe_touch"))[0] == []
    y = _rises([90.0] * 4) + rng.normal(0, 2.0, 4 * 50 + 24)
    assert len(pick_repetitions({"trunk_flexion": y}, FPS, get_exercise("toe_touch"))[0]) == 4


def test_squat_is_counted_on_the_fall_with_the_carriers_own_figures():
    h = 200.0 - _rises([160.0, 150.0], base=100.0)  # standing 100 cm, down to 40 and 50
    reps, _ = pick_repetitions({"pelvis_height": h}, FPS, get_exercise("squat"))
    np.testing.assert_allclose([r.sides[0].peak for r in reps], [40, 50], atol=0.5)
    np.testing.assert_allclose([r.sides[0].rom for r in reps], [60, 50], atol=0.5)


def test_axial_turns_take_the_side_of_their_sign():
    t = np.arange(int(6 * FPS)) / FPS
    a = 40 * np.sin(2 * np.pi * t / 4.0)  # left, right, left (half)
    a[t > 5.0] = a[t > 5.0] * np.exp(-(t[t > 5.0] - 5.0) * 20)
    reps, _ = pick_repetitions({"trunk_rotation": a}, FPS, get_exercise("trunk_rotation"))
    assert [r.side for r in reps][:2] == ["l", "r"]
    assert reps[1].sides[0].peak == pytest.approx(-40, abs=0.5)
    assert reps[0].sides[0].rom == pytest.approx(40, abs=0.5)


def test_bilateral_reads_each_side_and_swing_takes_the_smaller_turn():
    left = _rises([150.0, 150.0])
    right = _rises([130.0, 120.0])
    reps, _ = pick_repetitions(
        {"l_shoulder_elevation": left, "r_shoulder_elevation": right}, FPS,
        get_exercise("jumping_jacks"),
    )  # fmt: skip
    assert [[s.side for s in r.sides] for r in reps] == [["l", "r"], ["l", "r"]]
    np.testing.assert_allclose([[s.rom for s in r.sides] for r in reps], [[140, 120], [140, 110]],
                               atol=0.5)  # fmt: skip
    # arm circles on a held arm: the first rise includes lifting the arm, the swing does not
    held = np.concatenate(
        [np.linspace(10, 80, 25), 80 + 15 * np.sin(np.linspace(0, 6 * np.pi, 150))]
    )
    reps, _ = pick_repetitions(
        {"l_shoulder_abduction": held, "r_shoulder_abduction": held}, FPS,
        get_exercise("arm_circles"),
    )  # fmt: skip
    assert len(reps) >= 2
    assert all(s.rom == pytest.approx(30, abs=1.5) for r in reps for s in r.sides)


def test_knee_raises_are_counted_on_the_raised_leg_measured_on_its_hip():
    """The truth counts a knee raise on the raised thigh against the vertical and reads its
    figures on the same leg's hip flexion (the catalogue's carrier); the arms' fallback reads
    them on the opposite arm's swing, in the leg's window."""
    from eetorch.catalogue import counted_on

    n = 50
    bump = 0.5 * (1 - np.cos(2 * np.pi * np.arange(n) / n))
    rest = np.zeros(n)
    l_leg = np.concatenate([rest, 90 * bump, rest, 90 * bump, rest]) + 5
    r_leg = np.concatenate([rest, rest, 90 * bump, rest, rest]) + 5
    l_hip = np.concatenate([rest, 80 * bump, rest, 70 * bump, rest]) + 8  # the trunk leans a bit
    r_hip = np.concatenate([rest, rest, 75 * bump, rest, rest]) + 8
    r_arm = np.concatenate([rest, 40 * bump, rest, 40 * bump, rest])  # swings with the left knee
    l_arm = np.concatenate([rest, rest, 35 * bump, rest, rest])
    curves = {"l_shoulder_flexion": l_arm, "r_shoulder_flexion": r_arm,
              "l_thigh_elevation": l_leg, "r_thigh_elevation": r_leg,
              "l_hip_flexion": l_hip, "r_hip_flexion": r_hip}  # fmt: skip
    ex = get_exercise("knee_raise")
    reps, _ = pick_repetitions(curves, FPS, ex)
    assert [r.side for r in reps] == ["l", "r", "l"]
    assert [r.sides[0].side for r in reps] == ["l", "r", "l"]
    np.testing.assert_allclose([r.sides[0].rom for r in reps], [80, 75, 70], atol=0.5)
    arms = counted_on(ex, {})[0]
    reps, _ = pick_repetitions(curves, FPS, arms)
    assert [r.side for r in reps] == ["l", "r", "l"]
    np.testing.assert_allclose([r.sides[0].rom for r in reps], [40, 35, 40], atol=0.5)
    # an arm that does not swing: the knee raise is still a repetition (of small range)
    curves["r_shoulder_flexion"] = np.zeros_like(r_arm)
    reps, _ = pick_repetitions(curves, FPS, arms)
    assert [r.side for r in reps] == ["l", "r", "l"] and reps[0].sides[0].rom == 0.0


def test_truth_dict_carries_the_rule():
    d = session_truth({"trunk_flexion": _rises([80.0])}, FPS, get_exercise("toe_touch")).to_dict()
    assert d["count"] == 1 and d["unit"] == "deg" and d["method"].startswith("turning-points")
    assert d["rule"]["reversal_fraction"] == REVERSAL_FRACTION
    assert set(d["repetitions"][0]["sides"][0]) == {"side", "peak", "rom", "peak_frame"}


# ----------------------------------------------------------------------------- real clips


@pytest.fixture(scope="module")
def acclaim():
    from eetorch.data.acclaim import read_acclaim

    cache = {}

    def load(trial: str):
        if trial not in cache:
            cache[trial] = read_acclaim(EXERCISES / f"{trial.split('_')[0]}.asf",
                                        EXERCISES / f"{trial}.amc")  # fmt: skip
        return cache[trial]

    return load


def _segment(bvh, trial: str, label: str) -> Segment:
    segs = read_segments(EXERCISES / f"{trial}_truelabels.txt", bvh.fps, bvh.num_frames)
    return next(s for s in segs if s.exercise == label)


@pytest.mark.shared_data
def test_session_window_is_the_segments_frames(acclaim):
    from eetorch.synth.exercise_capture import segment_window
    from eetorch.synth.mocap_figure import mocap_clip

    bvh = acclaim("13_30")
    seg = _segment(bvh, "13_30", "KneeRaise")  # 6.7-11.8 s
    assert (seg.start_frame, seg.end_frame) == (804, 1416)
    start, duration = segment_window(seg, bvh.fps)
    total = (bvh.num_frames - 1) / bvh.fps
    whole = mocap_clip(bvh, 0.0, total, fps=bvh.fps)
    window = mocap_clip(bvh, start, duration, fps=bvh.fps)
    assert len(window) == seg.num_frames
    np.testing.assert_allclose(window.standard, whole.standard[seg.start_frame : seg.end_frame],
                               atol=1e-6)  # fmt: skip


# Hand counts: read by eye on the plotted joint curves of each segment (the arms' elevation,
# the trunk's lean and turn, the pelvis's height, the thighs' lift) and the clip descriptions
# of ../shared/data/exercises/README.md. A repetition started before the label (the arms
# already rising) counts when its rise is seen; one cut by the label's end does not.
HAND_COUNTS = [
    ("14_14", "JumpJack", "jumping_jacks", 3, None),
    ("13_29", "Squat", "squat", 2, None),
    ("13_30", "Squat", "squat", 2, None),
    ("13_29", "ToeTouchOneHand", "toe_touch_one_hand", 3, None),
    ("13_29", "Twist", "trunk_rotation", 3, ["l", "r", "l"]),
    ("13_30", "KneeRaise", "knee_raise", 4, ["l", "r", "l", "r"]),
    ("14_14", "KneeRaise", "knee_raise", 5, ["r", "l", "r", "l", "r"]),
]


@pytest.mark.shared_data
@pytest.mark.parametrize("trial,label,exercise,count,sides", HAND_COUNTS)
def test_truth_counter_matches_hand_counts(acclaim, trial, label, exercise, count, sides):
    from eetorch.synth.exercise_capture import segment_truth

    bvh = acclaim(trial)
    t = segment_truth(bvh, _segment(bvh, trial, label), exercise)
    assert t["count"] == count
    if sides is not None:
        assert [r["side"] for r in t["repetitions"]] == sides
    if exercise == "squat":  # a deep squat: the pelvis goes down 50-65 cm
        assert all(45 < s["rom"] < 70 for r in t["repetitions"] for s in r["sides"])


@pytest.mark.shared_data
def test_marching_clip_has_nine_steps():
    from eetorch.data.bvh import parse_bvh
    from eetorch.synth.exercise_capture import LABELS_DIR, segment_truth

    bvh = parse_bvh(EXERCISES / "138_01.bvh")
    (seg,) = read_segments(LABELS_DIR / "138_01.yaml", bvh.fps, bvh.num_frames)
    t = segment_truth(bvh, seg, "marching")
    assert t["count"] == 9
    assert [r["side"] for r in t["repetitions"]] == ["l", "r"] * 4 + ["l"]


@pytest.mark.shared_data
def test_the_dev_waves_of_cmu_13_26_are_counted_by_hand():
    """The extra dev clip's two labelled stretches of waves (conf/exercise_labels): four swings
    of the left elbow, then two full ones of the right (a third, 14 deg, is no repetition)."""
    from eetorch.data.bvh import parse_bvh
    from eetorch.synth.exercise_capture import LABELS_DIR, segment_truth

    bvh = parse_bvh(SHARED_BVH / "cmu_13_26.bvh")
    left, right = read_segments(LABELS_DIR / "cmu_13_26.yaml", bvh.fps, bvh.num_frames)
    assert (left.side, right.side) == ("l", "r")
    assert segment_truth(bvh, left, "waving")["count"] == 4  # its side from the segment
    assert segment_truth(bvh, right, "waving")["count"] == 2


@pytest.mark.shared_data
def test_extra_clips_come_after_the_folders_and_need_labels(tmp_path):
    """``extra`` motion files join the folder's clips last, labelled from labels_dir, so the
    folder's sessions keep their views; a missing file or one without labels is refused in
    one line naming it."""
    from eetorch.errors import InputError
    from eetorch.synth.exercise_capture import LABELS_DIR, find_clips, plan_sessions

    d = _clips(tmp_path)
    extra = SHARED_BVH / "cmu_13_26.bvh"
    plain = find_clips(d, LABELS_DIR)
    more = find_clips(d, LABELS_DIR, [extra])
    assert [c.name for c in more] == [c.name for c in plain] + ["cmu_13_26"]
    assert more[-1].labels == LABELS_DIR / "cmu_13_26.yaml"
    bvhs = {c.name: c.load(25.0) for c in more}
    a, _ = plan_sessions(plain, bvhs)
    b, _ = plan_sessions(more, bvhs)
    assert b[: len(a)] == a and {s.clip for s in b[len(a) :]} == {"cmu_13_26"}
    assert {s.split for s in b[len(a) :]} == {"dev"}
    with pytest.raises(InputError, match="extra_clips: .*nosuch.bvh not found"):
        find_clips(d, LABELS_DIR, [tmp_path / "nosuch.bvh"])
    (tmp_path / "x.bvh").symlink_to(extra)
    with pytest.raises(InputError, match="extra_clips: .*x.bvh has no label file"):
        find_clips(d, tmp_path / "nolabels", [tmp_path / "x.bvh"])


# ----------------------------------------------------------------------------- the suite


def _clips(tmp_path: Path, labels: str | None = None) -> Path:
    d = tmp_path / "clips"
    d.mkdir()
    for name in ("13.asf", "13_30.amc"):
        (d / name).symlink_to(EXERCISES / name)
    lab = d / "13_30_truelabels.txt"
    if labels is None:
        lab.symlink_to(EXERCISES / "13_30_truelabels.txt")
    else:
        lab.write_text(labels, encoding="utf-8")
    return d


@pytest.mark.shared_data
def test_malformed_label_file_refused_in_one_line_naming_it(tmp_path):
    clips = _clips(tmp_path, "1 1 1 1 6 6 x7 6\n")
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.synth", "--config-name", "synth_exercises",
         f"clips={clips}", f"out={tmp_path / 'out'}", "hydra.run.dir=" + str(tmp_path / "h")],
        capture_output=True, text=True, cwd=REPO, timeout=300,
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "13_30_truelabels.txt:1:" in lines[0] and "'x7'" in lines[0]
    assert not (tmp_path / "out" / "suite.json").exists()


@pytest.mark.shared_data
def test_bad_label_file_raises_label_format_error(tmp_path):
    from eetorch.synth.exercise_capture import write_exercise_suite

    clips = _clips(tmp_path, "1 1 99\n")
    with pytest.raises(LabelFormatError, match=r"13_30_truelabels\.txt:1: code 99"):
        write_exercise_suite(tmp_path / "out", clips, progress=False)


@pytest.mark.shared_data
def test_tiny_suite_end_to_end(tmp_path):
    from eetorch.data import load_sequence
    from eetorch.synth.exercise_capture import write_exercise_suite

    clips = _clips(tmp_path)
    (clips / "138_01.bvh").symlink_to(EXERCISES / "138_01.bvh")  # labels from conf/
    (clips / "nolabels.bvh").symlink_to(EXERCISES / "138_01.bvh")
    out = tmp_path / "suite"
    paths = write_exercise_suite(
        out, clips, only=["squat", "138_01"], max_frames=4, views_per_segment=2, video=True,
        progress=False,
    )  # fmt: skip
    suite = json.loads((out / "suite.json").read_text(encoding="utf-8"))
    assert suite["splits"] == {"dev": [], "test": ["13_30", "138_01"]}
    assert suite["skipped_labels"] == {"138_01": [], "13_30": ["Jog"]}
    assert suite["unlabelled"] == ["nolabels"]
    rows = suite["sessions"]
    assert [r["path"] for r in rows] == [
        # segment j of the suite is seen from views j and j + 1 (of four): squat is 13_30's
        # fourth segment, the marching the fifth
        "test/13_30_squat_oblique_standing",
        "test/13_30_squat_front_standing",
        "test/138_01_marching_front_standing",
        "test/138_01_marching_oblique_seated",
    ]
    assert len(paths) == 4
    for r, p in zip(rows, paths):
        seq = load_sequence(p)
        assert seq.num_frames == 4 and r["num_frames"] == 4
        assert seq.gt_joints is not None and np.isfinite(seq.gt_joints).all()
        assert seq.frames[3].shape == (240, 320, 3)
        assert seq.image_size == (320, 240)
        seq.close()
        t = json.loads((p / "truth.json").read_text(encoding="utf-8"))
        assert t == r["truth"] and t["exercise"] == r["exercise"]
        assert t["unit"] == ("cm" if r["exercise"] == "squat" else "deg")
        assert (p / "video.mp4").stat().st_size > 0 and r["video"] == "video.mp4"
    squat = rows[0]["truth"]["segment"]
    assert (squat["start_frame"], squat["end_frame"]) == (1416, 1932)
    # the two views of one segment: different cameras, the same motion
    a, b = (json.loads((p / "sequence.json").read_text())["camera"]["t"] for p in paths[:2])
    assert a != b
    # the truth is that of the frames rendered: four frames hold no repetition
    assert all(r["count_true"] == 0 for r in rows)


@pytest.mark.shared_data
def test_only_matching_nothing_is_a_config_error(tmp_path):
    from eetorch.errors import ConfigError
    from eetorch.synth.exercise_capture import write_exercise_suite

    with pytest.raises(ConfigError, match="only="):
        write_exercise_suite(tmp_path / "o", _clips(tmp_path), only=["nothing"], progress=False)
