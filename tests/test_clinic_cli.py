"""``python -m eetorch.clinic`` (as a real process where its exit and stderr matter) and the import
of the JSON Lines histories (eetorch.clinic.jsonl)."""

import json
import os
import re
import subprocess
import sys
from datetime import date, datetime, timedelta, timezone

import pytest
from helpers import record_session

from eetorch.clinic.__main__ import main
from eetorch.clinic.jsonl import import_jsonl
from eetorch.clinic.record import Record


def clinic(records, *args, env_records=None):
    """Run ``python -m eetorch.clinic --records RECORDS ARGS`` in a process of its own."""
    env = {**os.environ, "EETORCH_RECORDS": str(env_records or records) + ".default"}
    return subprocess.run(
        [sys.executable, "-m", "eetorch.clinic", "--records", str(records), *args],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def summary(count, rom, exercise="shoulder_abduction"):
    return {
        "exercise": exercise,
        "count": count,
        "rom_mean": rom,
        "rom_max": rom + 5,
        "peak_max": rom + 10,
        "rom_by_side": {"l": [rom] * count, "r": [rom - 10] * count},
        "symmetry": {
            "left_mean_rom": rom,
            "right_mean_rom": rom - 10,
            "difference": 10.0,
            "ratio_pct": 100 * (rom - 10) / rom,
        },
        "prescription": {"sets": 2, "repetitions": 5, "target_angle": 90.0, "tolerance": 10.0},
        "comparison": {"reached": count, "judged": 2 * count},
        "duration_mean_s": 2.5,
    }


def legacy_line(s, patient, date, report):
    """A line of a JSON Lines history as eetorch.exercise wrote it before the record (the
    writer is retired; its format is what the import must read)."""
    comp, pres = s.get("comparison", {}), s.get("prescription", {})
    entry = {
        "date": date,
        "patient": patient,
        "exercise": s["exercise"],
        "count": int(s["count"]),
        "prescribed": int(pres.get("sets", 1)) * int(pres.get("repetitions", 0)),
        "reached": comp.get("reached"),
        "judged": comp.get("judged"),
        "rom_mean": s.get("rom_mean"),
        "rom_max": s.get("rom_max"),
        "peak_max": s.get("peak_max"),
        "rom_by_side": s.get("rom_by_side"),
        "symmetry": s.get("symmetry"),
        "target_angle": pres.get("target_angle"),
        "tolerance": pres.get("tolerance"),
        "duration_mean_s": s.get("duration_mean_s"),
        "five_stands_s": None,
        "stands_in_30_s": None,
        "report": report,
    }
    return json.dumps(entry, sort_keys=True, allow_nan=False)


def write_history(folder, patient="Anna M."):
    """Three sessions as the retired history writer appended them (Anna_M..jsonl), then a line
    without a count and a torn last line (a write cut short)."""
    folder.mkdir(parents=True, exist_ok=True)
    f = folder / (re.sub(r"[^A-Za-z0-9_.-]+", "_", patient).strip("._") + ".jsonl")
    with open(f, "a") as out:
        for day, (c, rom) in zip((3, 1, 2), ((9, 80.0), (6, 60.0), (8, 70.0))):
            report = f"outputs/exercise/{day}/report.html"
            out.write(legacy_line(summary(c, rom), patient, f"2026-01-0{day}T09:00:00", report))
            out.write("\n")
        out.write('{"date": "2026-01-04T09:00:00", "patient": "Anna M.", "exercise": "x"}\n')
        out.write('{"date": "2026-01-05T09:00:00", "patient": "Anna M.", "exerc')
    return f


def test_a_history_with_a_torn_last_line_imports_its_good_lines_once(tmp_path):
    f = write_history(tmp_path / "hist")
    db = tmp_path / "records.sqlite"
    r = clinic(db, "import", str(f))
    assert r.returncode == 1, r.stderr
    assert r.stdout.strip() == f"{f}: 3 added, 0 already there, 2 refused"
    err = r.stderr.strip().splitlines()  # each refused line named, with its number
    assert len(err) == 2 and err[0] == f"{f}:4: no 'count'"
    assert err[1].startswith(f"{f}:5: not a JSON object (Unterminated string")
    again = clinic(db, "import", str(f))  # importing again adds nothing
    assert again.returncode == 1
    assert again.stdout.strip() == f"{f}: 0 added, 3 already there, 2 refused"
    with Record.open(db) as rec:
        got = rec.sessions("Anna M.")
    assert [s["local_date"] for s in got] == ["2026-01-01", "2026-01-02", "2026-01-03"]
    assert [s["count"] for s in got] == [6, 8, 9]
    s = got[0]
    assert (s["source"], s["ended"], s["prescribed"], s["unit"]) == (
        "history",
        "unknown",
        10,
        "deg",
    )
    assert s["started"].startswith("2026-01-01T09:00:00")  # the local wall clock, with an offset
    assert datetime.fromisoformat(s["started"]).utcoffset() is not None
    assert (s["rom_mean_l"], s["rom_mean_r"], s["target"]) == (60.0, 50.0, 90.0)
    assert s["report"] == "outputs/exercise/1/report.html"
    assert [(r["side"], r["repetition"], r["rom"], r["peak"]) for r in s["repetitions"]] == [
        *(("l", k, 60.0, None) for k in range(1, 7)),
        *(("r", k, 50.0, None) for k in range(1, 7)),
    ]
    assert s["summary"]["patient"] == "Anna M."  # the line itself, kept

    table = clinic(db, "sessions", "Anna M.")
    assert table.returncode == 0, table.stderr
    lines = table.stdout.splitlines()
    assert lines[0].split() == [
        "date",
        "exercise",
        "reps",
        "ROM",
        "l",
        "ROM",
        "r",
        "ROM",
        "unit",
        "sym",
        "%",
        "ended",
        "report",
    ]
    assert len(lines) == 4
    assert lines[1].split() == [
        "2026-01-01",
        "09:00",
        "shoulder_abduction",
        "6",
        "60.0",
        "50.0",
        "60.0",
        "deg",
        "83",
        "unknown",
        "outputs/exercise/1/report.html",
    ]

    gone = clinic(db, "forget", "Anna M.")
    assert gone.returncode == 0 and gone.stdout.strip() == "Anna M.: forgotten (3 sessions erased)"
    again = clinic(db, "forget", "Anna M.")
    assert again.returncode == 2 and again.stdout == ""
    assert again.stderr.strip() == f"eetorch.clinic: error: {db}: no patient 'Anna M.'"
    unknown = clinic(db, "sessions", "Anna M.")
    assert unknown.returncode == 2 and "no patient 'Anna M.'" in unknown.stderr


def test_import_jsonl_counts_and_names_refused_lines(tmp_path):
    f = write_history(tmp_path / "hist")
    with open(f, "a") as out:  # more that is not a session; a line appended twice
        out.write("\n[1, 2]\n")
        out.write('{"date": "yesterday", "patient": "b", "exercise": "x", "count": 1}\n')
        out.write('{"date": "2026-01-06", "patient": "b", "exercise": "x", "count": true}\n')
        out.write(f.read_text().splitlines()[0] + "\n")
    said = []
    with Record.open(tmp_path / "r.sqlite") as rec:
        assert import_jsonl(rec, f, warn=said.append) == (3, 1, 5)
        assert import_jsonl(rec, f, warn=said.append) == (0, 4, 5)
        assert len(rec.sessions()) == 3
    assert said[:5] == [
        f"{f}:4: no 'count'",
        said[1],
        f"{f}:6: not a JSON object (a list)",
        f"{f}:7: date 'yesterday' is not ISO 8601",
        f"{f}:8: count must be a whole number >= 0, got True",
    ]
    assert said[1].startswith(f"{f}:5: not a JSON object (")


def test_a_damaged_record_is_one_line_and_exit_2(tmp_path):
    db = tmp_path / "records.sqlite"
    with Record.open(db) as rec:
        t0 = datetime(2026, 1, 5, 9, tzinfo=timezone(timedelta(hours=1)))
        for i in range(60):
            record_session(
                rec,
                f"s{i}",
                patient="anna",
                started=t0,
                summary={**summary(8, 80.0), "meta": {"pad": "x" * 400}},
                duration_s=1.0,
                frames=25,
            )
    with open(db, "r+b") as f:
        f.truncate(db.stat().st_size // 2)
    text = tmp_path / "notes.sqlite"
    text.write_text("not a database at all\n" * 20)
    hist = write_history(tmp_path / "hist")
    for path, what in (
        (db, "damaged record (database disk image is malformed)"),
        (text, "not an eetorch record (file is not a database)"),
    ):
        for command in (["sessions"], ["patients"], ["forget", "anna"], ["import", str(hist)]):
            r = clinic(path, *command)
            assert r.returncode == 2, (command, r.stderr)
            assert "Traceback" not in r.stderr and r.stdout == ""
            assert r.stderr.startswith(f"eetorch.clinic: error: {path}: {what}")
            assert len(r.stderr.strip().splitlines()) == 1
    assert text.read_text() == "not a database at all\n" * 20  # left as it was


def test_the_other_commands(tmp_path, capsys):
    db = tmp_path / "r.sqlite"
    args = ["--records", str(db)]
    assert main([*args, "patients"]) == 2  # no record yet: not made by a command that reads
    assert "no such record" in capsys.readouterr().err and not db.exists()
    f = write_history(tmp_path / "hist", "bo")
    assert main([*args, "import", str(f)]) == 1
    capsys.readouterr()
    assert main([*args, "patients"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].split()[:3] == ["patient", "pseudonym", "sessions"]
    assert out[1].split()[0] == "bo" and out[1].split()[2] == "3"
    plan = tmp_path / "plan.yaml"
    plan.write_text(
        "exercises:\n  - {exercise: shoulder_abduction, times_per_week: 3, "
        "start: 2025-12-29, sets: 2, repetitions: 10, target: 90}\n"
    )
    assert main([*args, "plan", "bo", str(plan)]) == 0
    out = capsys.readouterr().out
    assert "bo: plan of 1 exercise(s) stored" in out
    assert "shoulder_abduction: 3 times a week from 2025-12-29, 2 x 10, target 90 deg" in out
    assert main([*args, "plan", "bo"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("shoulder_abduction: 3 times a week")
    assert re.fullmatch(r"week \d{4}-W\d\d: \d of 3 sessions done \(\d+ %\)", out[1])
    if date.today() > date(2026, 1, 11):  # 2026-W01 had its 3 sessions, W02 none
        assert out[2].startswith("weeks missed: 2026-W02, ") and "2026-W01" not in out[2]
    assert main([*args, "plan", "nobody"]) == 2
    assert "no patient 'nobody'" in capsys.readouterr().err
    assert main([*args, "plan", "bo", "conf/exercise_prescriptions/shoulder_abduction.yaml"]) == 2
    assert "the plan is for patient 'demo', not 'bo'" in capsys.readouterr().err
    assert main([*args, "sessions", "--exercise", "head_turn"]) == 0
    assert capsys.readouterr().out.strip() == "no sessions of head_turn"
    assert main([*args, "sessions"]) == 0
    assert capsys.readouterr().out.splitlines()[0].split()[:3] == ["date", "patient", "exercise"]
    assert main([*args, "import", str(tmp_path / "history.csv")]) == 2
    assert "cannot import a .csv; known: .jsonl, .zip" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main([*args, "unknown-command"])  # argparse's own error
    assert exit_.value.code == 2
