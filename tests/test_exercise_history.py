"""Progress history: JSON lines appended per patient, loaded in date order, plotted."""

import json

import cv2
import numpy as np
import pytest

from eetorch.exercise import history


def summary(count, rom, exercise="shoulder_abduction"):
    return {
        "exercise": exercise,
        "count": count,
        "rom_mean": rom,
        "rom_max": rom + 5,
        "peak_max": rom + 10,
        "rom_by_side": {"l": [rom], "r": [rom]},
        "symmetry": {"difference": float("nan")},
        "prescription": {"sets": 2, "repetitions": 5, "target_angle": 90.0, "tolerance": 10.0},
        "comparison": {"reached": count, "judged": 2 * count},
        "duration_mean_s": 2.5,
    }


def test_append_load_plot_and_command(tmp_path, capsys):
    d = tmp_path / "hist"
    days = ["2026-01-03T09:00:00", "2026-01-01T09:00:00", "2026-01-02T09:00:00"]
    for day, (c, rom) in zip(days, [(9, 80.0), (6, 60.0), (8, 70.0)]):
        history.append(d, "Anna M.", history.entry_from_summary(summary(c, rom), "Anna M.", day))
    history.append(
        d, "Anna M.", history.entry_from_summary(summary(4, 30.0, "head_turn"), "Anna M.", days[0])
    )
    f = d / "Anna_M.jsonl"
    lines = f.read_text().splitlines()
    assert len(lines) == 4
    first = json.loads(lines[0])  # NaN is written as null (valid JSON)
    assert first["symmetry"]["difference"] is None and first["prescribed"] == 10
    got = history.load(d, "Anna M.", "shoulder_abduction")
    assert [e["date"][:10] for e in got] == ["2026-01-01", "2026-01-02", "2026-01-03"]
    assert [e["count"] for e in got] == [6, 8, 9]
    assert len(history.load(d, "Anna M.")) == 4
    png = history.plot(history.load(d, "Anna M."), tmp_path / "p.png")
    img = cv2.imread(str(png))
    assert img.shape[0] > 300 and img.std() > 10
    assert history.main(["Anna M.", "--dir", str(d)]) == 0
    out = capsys.readouterr().out
    assert "2026-01-01T09:00:00  shoulder_abduction" in out and "plot:" in out
    assert (d / "Anna_M_progress.png").is_file()
    assert history.main(["Nobody", "--dir", str(d)]) == 2  # bad input (eetorch.cli)


def test_bad_names_and_lines(tmp_path):
    with pytest.raises(ValueError, match="no usable characters"):
        history.history_file(tmp_path, "///")
    (tmp_path / "x.jsonl").write_text(
        '{"date": "2026-01-01", "exercise": "a", "count": 1}\nnot json\n'
    )
    with pytest.raises(ValueError, match=r"x.jsonl:2"):
        history.load(tmp_path, "x")
    with pytest.raises(ValueError, match="no sessions"):
        history.plot([], tmp_path / "e.png")
    assert np.isfinite(1.0)


def test_the_chair_stand_outcomes_go_into_the_history(tmp_path):
    """A sit-to-stand session's five-stand time and 30-second count are history fields and
    table columns; a history without them keeps its table."""
    d = tmp_path / "hist"
    for day, t5, n30 in (("2026-01-01T09:00:00", 14.2, 9), ("2026-01-08T09:00:00", 12.5, None)):
        s = summary(10, 40.0, "sit_to_stand")
        s["chair_stand"] = {"five_stands_s": t5, "stands_in_30_s": n30}
        history.append(d, "Bo", history.entry_from_summary(s, "Bo", day))
    got = history.load(d, "Bo")
    assert [e["five_stands_s"] for e in got] == [14.2, 12.5]
    assert [e["stands_in_30_s"] for e in got] == [9, None]
    lines = history.table(got).splitlines()
    assert lines[0].endswith("5 stands s in 30 s")
    assert lines[1].endswith("14.2       9") and lines[2].endswith("12.5     n/a")
    plain = history.table([history.entry_from_summary(summary(6, 60.0), "Bo", "2026-01-01")])
    assert "5 stands" not in plain
