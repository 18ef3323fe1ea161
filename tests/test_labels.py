"""Tests of labelled segments (eetorch.data.labels): mocap6 time labels and segment YAML files.

Reference: the segments that ../shared/data/exercises/README.md lists for each CMU session
(seconds, written there from the label files) and frames counted by hand at 12 per code.
"""

from __future__ import annotations

import pytest
from helpers import assert_refused
from system import SHARED_BVH, shared_file

from eetorch.data.labels import (
    MOCAP6_CODES,
    LabelFormatError,
    Segment,
    find_label_file,
    read_segments,
    read_segments_yaml,
    read_truelabels,
    segments_from_codes,
)
from eetorch.errors import InputError

EXERCISES = SHARED_BVH.parent / "exercises"

README_SEGMENTS = {
    # ../shared/data/exercises/README.md, "Segments (seconds)"; frames of each AMC
    "13_29": (4592, "JumpJack 0.0-3.9, Twist 3.9-10.1, ArmCircle 10.1-16.0, ToeTouchOneHand "
              "16.0-22.5, KneeRaise 22.5-31.7, Squat 31.7-38.3"),
    "13_30": (2465, "JumpJack 0.0-1.8, Twist 1.8-6.7, KneeRaise 6.7-11.8, Squat 11.8-16.1, "
              "Jog 16.1-20.5"),
    "14_14": (4653, "JumpJack 0.0-3.8, Jog 3.8-8.7, Squat 8.7-13.4, KneeRaise 13.4-19.0, "
              "ArmCircle 19.0-29.8, Twist 29.8-38.8"),
    "14_20": (4644, "JumpJack 0.0-3.6, Twist 3.6-7.2, KneeRaise 7.2-14.2, UpDown 14.2-21.8, "
              "ToeTouchTwoHands 21.8-30.7, ArmCircle 30.7-38.7"),
}  # fmt: skip


def test_codes_cut_at_frames_by_hand():
    # 3 codes of JumpJack (0-0.3 s = frames 0-35), 2 of Twist (0.3-0.5 s = frames 36-59)
    segs = segments_from_codes([1, 1, 1, 6, 6], fps=120.0)
    assert segs == [
        Segment("JumpJack", 0.0, pytest.approx(0.3), 0, 36, 1),
        Segment("Twist", pytest.approx(0.3), pytest.approx(0.5), 36, 60, 6),
    ]
    # a clip of 50 frames ends the last segment at its last frame (49), 50 / 120 s
    cut = segments_from_codes([1, 1, 1, 6, 6], fps=120.0, num_frames=50)
    assert (cut[1].start_frame, cut[1].end_frame) == (36, 50)
    assert cut[1].end == pytest.approx(50 / 120)
    # a segment wholly past the end is dropped; 30 fps: 3 frames per code
    assert [s.exercise for s in segments_from_codes([1, 1, 3], 120.0, num_frames=24)] == [
        "JumpJack"
    ]
    assert [(s.start_frame, s.end_frame) for s in segments_from_codes([1, 2, 2], 30.0)] == [
        (0, 3),
        (3, 9),
    ]


def test_frame_boundaries_at_odd_rates():
    # 25 fps, 0.1 s per code: code k starts at 2.5 k -> first frame at or after it
    segs = segments_from_codes([1, 2, 3, 4], fps=25.0)
    assert [(s.start_frame, s.end_frame) for s in segs] == [(0, 3), (3, 5), (5, 8), (8, 10)]
    for s in segs:  # every frame f of a segment has start <= f / fps < end
        for f in range(s.start_frame, s.end_frame):
            assert s.start - 1e-9 <= f / 25.0 < s.end


@pytest.mark.shared_data
@pytest.mark.parametrize("trial", README_SEGMENTS)
def test_mocap6_labels_match_readme(trial):
    path = shared_file(EXERCISES / f"{trial}_truelabels.txt")
    frames, text = README_SEGMENTS[trial]
    segs = read_truelabels(path, fps=120.0, num_frames=frames)
    want = []
    for item in text.split(", "):
        name, span = item.split()
        a, b = (float(x) for x in span.split("-"))
        want.append((name, a, b))
    assert [s.exercise for s in segs] == [w[0] for w in want]
    for s, (_, a, b) in zip(segs, want):
        assert s.start == pytest.approx(a, abs=1e-9)
        assert s.end == pytest.approx(b, abs=0.05)  # the README rounds the clip's end
        assert s.start_frame == round(a * 120)
        assert s.code is not None and MOCAP6_CODES[s.code] == s.exercise
    # contiguous, covering the clip from its first to its last frame
    assert segs[0].start_frame == 0 and segs[-1].end_frame == frames
    assert all(x.end_frame == y.start_frame for x, y in zip(segs, segs[1:]))
    assert find_label_file(EXERCISES / f"{trial}.amc") == path
    assert read_segments(path, 120.0, frames) == segs


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("1 1 x 2\n", 1, "'x' at 0.2 s is not an integer"),
        ("1 1\n2 13 2\n", 2, "code 13 at 0.3 s is not a mocap6 code (1-12)"),
        ("1 1 0\n", 1, "code 0 at 0.2 s"),
        ("1.5\n", 1, "not an integer"),
        ("\n\n", 1, "no label codes"),
    ],
)
def test_malformed_truelabels_refused_in_one_line(tmp_path, text, line, words):
    p = tmp_path / "99_01_truelabels.txt"
    p.write_text(text)
    err = assert_refused(LabelFormatError, f"{p}:{line}", words, read_truelabels, p)
    assert isinstance(err, InputError)


def test_truelabels_longer_than_clip_refused(tmp_path):
    p = tmp_path / "x_truelabels.txt"
    p.write_text(" ".join(["1"] * 20) + "\n")
    assert len(read_truelabels(p, num_frames=12 * 19)) == 1  # one code past the end: fine
    with pytest.raises(LabelFormatError, match=r"x_truelabels\.txt:1: 20 codes \(2\.0 s\) for a clip of 120 frames"):  # fmt: skip
        read_truelabels(p, num_frames=120)
    with pytest.raises(LabelFormatError, match="cannot read"):
        read_truelabels(tmp_path / "none.txt")


GOOD_YAML = """# 138_01.bvh: marching
segments:
  - {start: 0.0, end: 2.5, exercise: marching}
  - start: 3
    end: 6.7
    exercise: marching
"""


def test_yaml_segments(tmp_path):
    p = tmp_path / "138_01.yaml"
    p.write_text(GOOD_YAML)
    segs = read_segments_yaml(p, fps=120.0, num_frames=800)
    assert segs == [
        Segment("marching", 0.0, 2.5, 0, 300),
        Segment("marching", 3.0, 800 / 120, 360, 800),
    ]
    assert segs[1].end == pytest.approx(800 / 120)  # cut at the clip's end
    # the list alone at the top level; the same through read_segments
    q = tmp_path / "clip.yml"
    q.write_text("- {start: 1, end: 2, exercise: squat}\n")
    assert read_segments(q, 30.0) == [Segment("squat", 1.0, 2.0, 30, 60)]
    assert find_label_file(tmp_path / "clip.bvh") == q
    assert find_label_file(tmp_path / "other.bvh") is None


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        ("segments:\n  - {start: 0, exercise: a}\n", 2, "segment without 'end'"),
        ("segments:\n  - {start: 0, end: 1, exercise: a}\n  - {start: 1, end: 1, exercise: b}\n",
         3, "end 1 s is not after start 1 s"),
        ("segments:\n  - {start: 0, end: 2, exercise: a}\n  - {start: 1, end: 3, exercise: b}\n",
         3, "starts before the previous one ends (2 s)"),
        ("segments:\n  - {start: zero, end: 2, exercise: a}\n", 2, "start must be a non-negative"),
        ("segments:\n  - {start: -1, end: 2, exercise: a}\n", 2, "start must be a non-negative"),
        ("segments:\n  - {start: 0, end: 2, exercise: a, reps: 3}\n", 2, "unknown segment field 'reps'"),
        ("segments:\n  - {start: 0, end: 2, exercise: ''}\n", 2, "exercise must be a name"),
        ("segs:\n  - {start: 0, end: 2, exercise: a}\n", 1, "no 'segments' list"),
        ("segments: []\n", 1, "no segments"),
        ("segments:\n  - [0, 2, a]\n", 2, "must be a mapping"),
        ("segments:\n  - {start: 0, end: 2, exercise: a\n", 3, ""),
        ("segments:\n  - {start: 90, end: 92, exercise: a}\n", 2, "starts after the clip's end"),
    ],
)  # fmt: skip
def test_malformed_yaml_refused_in_one_line(tmp_path, text, line, words):
    p = tmp_path / "clip.yaml"
    p.write_text(text)
    assert_refused(
        LabelFormatError, f"{p}:{line}", words, lambda: read_segments(p, fps=30.0, num_frames=300)
    )


def test_unknown_label_file_kind_refused(tmp_path):
    with pytest.raises(LabelFormatError, match=r"labels\.csv: not a label file"):
        read_segments(tmp_path / "labels.csv", 30.0)
