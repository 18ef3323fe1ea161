"""A patient's progress (eetorch.exercise.history): a view of the session record, in the order of
the sessions' start, one exercise or all, plotted; the retired --dir says where the history went."""

from datetime import datetime, timedelta, timezone

import cv2
import pytest
from test_clinic_record import abduction_summary, open_and_finish, stand_summary

from eetorch.clinic.record import Record
from eetorch.exercise import history

CET = timezone(timedelta(hours=1))


@pytest.fixture
def record(tmp_path):
    path = tmp_path / "records.sqlite"
    with Record.open(path) as rec:
        # started out of order: the view orders them by their start
        for k, (day, rom) in enumerate(((3, 80.0), (1, 60.0), (2, 70.0))):
            open_and_finish(rec, f"a{k}", patient="Anna M.", summary=abduction_summary(
                (rom,) * 3, (rom - 5,) * 3), started=datetime(2026, 1, day, 9, 0, tzinfo=CET))  # fmt: skip
        s = {**abduction_summary(), "exercise": "head_turn"}
        open_and_finish(rec, "h0", patient="Anna M.", summary=s,
                        started=datetime(2026, 1, 2, 18, 0, tzinfo=CET))  # fmt: skip
        for k, day in enumerate((1, 8)):
            open_and_finish(rec, f"b{k}", patient="Bo", summary=stand_summary(),
                            started=datetime(2026, 1, day, 9, 0, tzinfo=CET))  # fmt: skip
    return path


def test_the_table_and_plot_are_the_record_in_order(record, tmp_path, capsys):
    out = tmp_path / "p.png"
    assert history.main(["Anna M.", "--records", str(record), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("date") and lines[-1] == f"plot: {out}"
    rows = lines[1:-1]
    assert [r[:16] for r in rows] == [
        "2026-01-01 09:00", "2026-01-02 09:00", "2026-01-02 18:00", "2026-01-03 09:00",
    ]  # fmt: skip
    # the mean over both sides (rom, rom - 5): 57.5, 67.5, 77.5; 3 of 10 prescribed; 90 deg
    assert rows[0].split()[2:9] == ["shoulder_abduction", "3", "10", "57.5", "60.0", "90.0", "deg"]
    assert rows[2].split()[2] == "head_turn"
    img = cv2.imread(str(out))
    assert img.shape[0] > 300 and img.std() > 10
    assert history.main(["Anna M.", "--records", str(record), "--exercise", "head_turn",
                         "--out", str(out)]) == 0  # fmt: skip
    assert len(capsys.readouterr().out.splitlines()) == 3


def test_the_chair_stand_outcomes_are_columns(record, tmp_path, capsys):
    assert history.main(["Bo", "--records", str(record), "--out", str(tmp_path / "b.png")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].endswith("5 stands s in 30 s")
    assert lines[1].split()[-2:] == ["11.8", "n/a"] and " cm " in lines[1]
    plain = {"started": "2026-01-01T09:00:00+01:00", "exercise": "head_turn", "count": 1}
    assert "5 stands" not in history.table([plain])


def test_bad_input_is_one_line(record, tmp_path, capsys):
    assert history.main(["Nobody", "--records", str(record)]) == 2
    assert "no patient 'Nobody'" in capsys.readouterr().err
    assert history.main(["Bo", "--records", str(record), "--exercise", "head_turn"]) == 2
    assert "'Bo' has no sessions of it" in capsys.readouterr().err
    assert history.main(["Bo", "--records", str(tmp_path / "none.sqlite")]) == 2
    assert "no such record" in capsys.readouterr().err
    assert not (tmp_path / "none.sqlite").exists()  # a view makes no record
    assert history.main(["Bo", "--records", str(record), "--dir", "old/hist"]) == 2
    err = capsys.readouterr().err
    assert "--dir old/hist: retired" in err and "eetorch.clinic import old/hist/*.jsonl" in err
    with pytest.raises(ValueError, match="no usable characters"):
        history.progress_file("///")
    with pytest.raises(ValueError, match="no sessions"):
        history.plot([], tmp_path / "e.png")
