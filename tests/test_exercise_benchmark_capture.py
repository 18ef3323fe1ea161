"""The exercise benchmark on the captured-exercise suite: scoring against the suite's truth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from system import SHARED_BVH

from eetorch.exercise.analysis import analyse
from eetorch.exercise.benchmark import main, score_session, summary_table

SIDE_KEYS = {"rep", "side", "rom_true", "rom", "peak_true", "peak"}
ROW_KEYS = {"name", "path", "split", "exercise", "input", "method", "unit", "count_true",
            "count", "sides"}  # fmt: skip


def _session(peaks_s, rom=60.0, fps=25.0):
    reps = [{"rep": i + 1, "side": "both", "start_s": p - 0.8, "peak_s": p, "end_s": p + 0.8,
             "sides": [{"side": "both", "peak": 70.0, "rom": rom, "peak_frame": int(p * fps)}]}
            for i, p in enumerate(peaks_s)]  # fmt: skip
    return {"name": "s", "path": "test/s", "split": "test", "exercise": "toe_touch", "unit": "deg",
            "fps": fps, "truth": {"count": len(reps), "repetitions": reps}}  # fmt: skip


def _toe_touches(n, fps=25.0):
    """Standard joints bending forward ``n`` times by 70 degrees (2 s each)."""
    t = np.arange(int((2 * n + 1) * fps)) / fps
    lean = np.radians(35 * (1 - np.cos(np.pi * t)) * (t < 2 * n))
    J = np.zeros((t.size, 10, 3))
    up = np.stack([np.sin(lean), np.zeros_like(t), np.cos(lean)], -1)
    J[:, 0] = [0, 0, 1.0]
    J[:, 1] = J[:, 0] + 0.5 * up
    for j, y in ((4, 0.18), (5, -0.18)):  # shoulders
        J[:, j] = J[:, 1] + [0, y, 0]
    J[:, 6], J[:, 7] = J[:, 4] - [0, 0, 0.3], J[:, 5] - [0, 0, 0.3]
    J[:, 8], J[:, 9] = J[:, 6] - [0, 0, 0.25], J[:, 7] - [0, 0, 0.25]
    J[:, 2], J[:, 3] = J[:, 1] + 0.1 * up, J[:, 1] + 0.25 * up
    return J


def test_score_matches_repetitions_in_their_windows():
    s = analyse(_toe_touches(3), 25.0, "toe_touch")
    assert s.reps.count == 3
    peaks = [r.peak_time_s for r in s.reps.repetitions]
    row = score_session(_session(peaks + [9.0]), s.reps, "eetorch", "sequence")
    assert set(row) == ROW_KEYS and all(set(x) == SIDE_KEYS for x in row["sides"])
    assert (row["count_true"], row["count"]) == (4, 3)
    assert [x["rom"] is None for x in row["sides"]] == [False, False, False, True]
    assert row["sides"][0]["rom"] == pytest.approx(70.0, abs=1.0)
    table = "\n".join(summary_table([row]))
    assert "| test | all | eetorch | sequence | 1 | 0 of 1 | 0 | 3 of 4 |" in table


def _tiny_suite(tmp_path):
    """A one-session captured suite: the squat of CMU 13_30, cut to 40 frames, one view."""
    from eetorch.synth.exercise_capture import write_exercise_suite

    ex = SHARED_BVH.parent / "exercises"
    clips = tmp_path / "clips"
    clips.mkdir()
    for n in ("13.asf", "13_30.amc", "13_30_truelabels.txt"):
        (clips / n).symlink_to(ex / n)
    suite = tmp_path / "suite"
    write_exercise_suite(suite, clips, only=["squat"], max_frames=40, views_per_segment=1,
                         progress=False)  # fmt: skip
    return suite


@pytest.mark.shared_data
def test_benchmark_json_of_a_tiny_captured_suite(tmp_path):
    suite = _tiny_suite(tmp_path)
    runs = tmp_path / "runs"
    assert main([str(suite), "--runs", str(runs)]) == 0
    d = json.loads((runs / "benchmark.json").read_text())
    (row,) = d["sessions"]
    assert set(row) == ROW_KEYS and row["method"] == "counter" and row["input"] == "capture"
    assert row["unit"] == "cm"
    assert main([str(suite), "--runs", str(runs), "--exercise", "squat"]) == 0
    assert len(json.loads((runs / "benchmark.json").read_text())["sessions"]) == 1


@pytest.mark.shared_data
def test_exercise_and_set_refused_in_one_line(tmp_path, capsys):
    """``--exercise`` names the suite's exercises when it holds none of the one asked for;
    ``--set`` (an override of the tracking) without ``--track`` is refused."""
    suite = _tiny_suite(tmp_path)
    runs = tmp_path / "runs"
    assert main([str(suite), "--runs", str(runs), "--exercise", "lunge"]) == 2
    err = capsys.readouterr().err
    assert "--exercise lunge: the suite's exercises are squat" in err
    assert main([str(suite), "--runs", str(runs), "--set", "energy.bones.weight=0"]) == 2
    assert "--set is an override of the tracking: it needs --track" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.shared_data
def test_track_writes_eetorch_and_mediapipe_rows(tmp_path, monkeypatch):
    """``--track`` on a one-session suite (40 frames): the session is tracked as a known-start
    sequence and MediaPipe alone placed beside it; benchmark.json holds a row of each method
    in the issue's schema, and a second call reads the runs instead of tracking again."""
    monkeypatch.setenv("EETORCH_CACHE", str(tmp_path / "cache"))
    suite = _tiny_suite(tmp_path)
    runs = tmp_path / "runs"
    lever = "energy.bones.calibration_trunk=false"  # an override of the tracking (the default)
    assert (
        main([str(suite), "--runs", str(runs), "--track", "--split", "test", "--set", lever]) == 0
    )
    d = json.loads((runs / "benchmark.json").read_text())
    rows = {(r["method"], r["input"]): r for r in d["sessions"]}
    assert set(rows) == {("counter", "capture"), ("eetorch", "sequence"), ("mediapipe", "sequence")}
    path = rows["counter", "capture"]["path"]
    for r in rows.values():
        assert set(r) == ROW_KEYS and r["path"] == path and r["unit"] == "cm"
        assert isinstance(r["count"], int) and isinstance(r["count_true"], int)
        assert len(r["sides"]) == len(rows["counter", "capture"]["sides"])
        for x in r["sides"]:
            assert set(x) == SIDE_KEYS
            assert all(
                v is None or isinstance(v, float) for k, v in x.items() if k not in ("rep", "side")
            )
    assert (runs / path / "sequence" / "tracking" / "poses.npz").is_file()
    assert (runs / path / "mediapipe" / "poses.npz").is_file()
    assert lever in (runs / path / "sequence" / "command.log").read_text().splitlines()[0]
    stamp = (runs / path / "sequence" / "tracking" / "poses.npz").stat().st_mtime_ns
    assert main([str(suite), "--runs", str(runs), "--track", "--split", "test"]) == 0
    assert (runs / path / "sequence" / "tracking" / "poses.npz").stat().st_mtime_ns == stamp
    assert main([str(suite), "--runs", str(runs), "--split", "nosuch"]) == 2


def test_a_one_sided_session_is_scored_on_its_side():
    """A suite session's ``side`` (a one-sided exercise's segment label: HDM05's left-arm wave)
    is the counted side of its analysis; without it the catalogue's."""
    from eetorch.exercise.benchmark import session_exercise

    assert session_exercise({"exercise": "waving", "side": "l"}).carriers() == ("l_elbow_flexion",)
    assert session_exercise({"exercise": "waving"}).carriers() == ("r_elbow_flexion",)
    assert session_exercise({"exercise": "knee_raise", "side": None}).carriers() == (
        "l_hip_flexion",
        "r_hip_flexion",
    )
