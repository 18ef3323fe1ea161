"""The session record (eetorch.clinic.record): round trips of realistic summaries, endings,
replaced repetitions, ids of runs, writers in several processes, a writer killed mid-write,
damaged files, the migration from schema version 1, plans and adherence, forgetting a patient."""

import json
import multiprocessing as mp
import os
import signal
import sqlite3
import subprocess
import sys
import time
from datetime import date, datetime, timedelta, timezone

import pytest
from helpers import record_session

from eetorch.clinic import plan as plan_mod
from eetorch.clinic import schema
from eetorch.clinic.record import (
    DEFAULT_RECORDS,
    ENDINGS,
    Record,
    RecordError,
    config_hash,
    default_records_path,
    session_id_for,
)
from eetorch.errors import InputError

CET = timezone(timedelta(hours=1))
EST = timezone(timedelta(hours=-5))


def abduction_summary(roms_l=(80.0, 84.0, 78.0), roms_r=(70.0, 72.0, 69.0), unsure=(2,)):
    """A bilateral session as eetorch.exercise.report.summary_dict writes it (keys and shapes
    as there; values made up): 3 repetitions, both arms, repetition 2 unsure."""
    n = len(roms_l)
    peaks_l = [r + 10.0 for r in roms_l]
    peaks_r = [r + 8.0 for r in roms_r]
    lm, rm = sum(roms_l) / n, sum(roms_r) / n
    verdicts = [
        {
            "repetition": k + 1,
            "side": side,
            "peak_angle": pk[k],
            "target_angle": 90.0,
            "short_by": max(90.0 - pk[k], 0.0),
            "reached": pk[k] >= 80.0,
            "duration_s": 2.8,
            "tempo_ok": True,
            "set": 1,
            "message": "...",
        }
        for k in range(n)
        for side, pk in (("l", peaks_l), ("r", peaks_r))
    ]
    return {
        "exercise": "shoulder_abduction",
        "carrier": ["l_shoulder_abduction", "r_shoulder_abduction"],
        "mode": "bilateral",
        "fps": 25.0,
        "num_frames": 300,
        "count": n,
        "partial": 0,
        "rom_mean": (sum(roms_l) + sum(roms_r)) / (2 * n),
        "rom_max": max(*roms_l, *roms_r),
        "peak_max": max(*peaks_l, *peaks_r),
        "rom_by_side": {"l": list(roms_l), "r": list(roms_r)},
        "peak_by_side": {"l": peaks_l, "r": peaks_r},
        "duration_mean_s": 2.8,
        "symmetry": {
            "left_mean_rom": lm,
            "right_mean_rom": rm,
            "difference": lm - rm,
            "ratio_pct": 100.0 * min(lm, rm) / max(lm, rm),
        },
        "prescription": {
            "exercise": "shoulder_abduction",
            "target_angle": 90.0,
            "sets": 1,
            "repetitions": 10,
            "tolerance": 10.0,
            "tempo": 3.0,
            "tempo_tolerance": 0.5,
            "rest": 8.0,
            "side": "both",
            "patient": "anna",
        },
        "comparison": {
            "prescription": {},
            "sets_done": 1,
            "reps_per_set": [n],
            "verdicts": verdicts,
            "reached": sum(v["reached"] for v in verdicts),
            "judged": len(verdicts),
            "messages": ["You did 3 of 10 repetitions."],
        },
        "exercise_settings": {
            "min_rom": 20.0,
            "smooth_s": 0.3,
            "min_interval_s": 1.0,
            "rom": "rise",
            "side": None,
            "unit": "deg",
        },
        "meta": {"source": "video"},
        "reliability": {
            "frames_unsure": 30,
            "fraction_unsure": 0.1,
            "frames_by_reason": {"low visibility": 30},
            "repetitions_unsure": list(unsure),
            "max_unsure_fraction": 0.1,
            "source": "keypoints",
        },
    }


def stand_summary():
    """A sit-to-stand session (whole-body, cm) with the chair-stand outcomes."""
    roms = [38.0, 40.0, 39.0, 41.0, 37.0, 40.0]
    return {
        "exercise": "sit_to_stand",
        "mode": "whole",
        "count": len(roms),
        "rom_mean": sum(roms) / len(roms),
        "rom_max": max(roms),
        "peak_max": max(roms),
        "rom_by_side": {"both": roms},
        "peak_by_side": {"both": roms},
        "symmetry": {
            "left_mean_rom": None,
            "right_mean_rom": None,
            "difference": None,
            "ratio_pct": None,
        },
        "prescription": {
            "exercise": "sit_to_stand",
            "target_angle": 35.0,
            "sets": 1,
            "repetitions": 5,
            "tolerance": 10.0,
        },
        "comparison": {"verdicts": [], "reached": 6, "judged": 6},
        "exercise_settings": {"unit": "cm"},
        "chair_stand": {
            "start_s": 1.2,
            "up_s": [1.5, 4.0, 6.5, 9.1, 11.8, 14.0],
            "halfway_s": [1.0, 3.5, 6.0, 8.6, 11.2, 13.5],
            "five_stands_s": 11.8,
            "stands_in_30_s": None,
            "session_s": 16.0,
        },
    }


def open_and_finish(rec, sid, *, patient="anna", started, summary, exercise=None, ended="quit"):
    record_session(
        rec,
        sid,
        patient=patient,
        started=started,
        summary=summary,
        ended=ended,
        duration_s=12.0,
        frames=300,
        exercise=exercise or (summary or {}).get("exercise", "shoulder_abduction"),
        run_dir=f"/runs/{sid}",
        report=f"/runs/{sid}/report.html",
        version="0.1.0",
        config_hash="0123456789abcdef",
        input="clip.mp4",
    )


def open_bare(
    rec,
    sid="s",
    *,
    patient="a",
    exercise="e",
    source="v",
    started=datetime(2026, 1, 5, 9, tzinfo=CET),
):
    """A session opened with no more than :meth:`Record.open_session` requires (no run folder),
    and not finished."""
    rec.open_session(
        sid, patient=patient, exercise=exercise, source=source, started=started, run_dir=None
    )


def test_a_session_round_trips_with_its_figures_and_repetitions(tmp_path):
    path = tmp_path / "deep" / "er" / "records.sqlite"  # the folders are made
    with Record.open(path) as rec:
        assert rec.schema_version == schema.SCHEMA_VERSION
        rec.open_session(
            "s1",
            patient="anna",
            exercise="shoulder_abduction",
            source="video",
            started=datetime(2026, 1, 5, 23, 30, tzinfo=EST),
            run_dir="/runs/1",
            prescription={"target_angle": 90.0},
            version="0.1.0",
            config_hash="abcd",
            input="clip.mp4",
        )
        rec.finish_session(
            "s1",
            ended="end_of_source",
            summary=abduction_summary(),
            duration_s=12.5,
            frames=300,
            report="/runs/1/report.html",
        )
        open_and_finish(
            rec, "s2", started=datetime(2026, 1, 6, 8, tzinfo=CET), summary=stand_summary()
        )
    with Record.open(path) as rec:  # read back by a new connection
        s = rec.session("s1")
        st = rec.session("s2")
        assert rec.session("nope") is None
    assert s["patient"] == "anna" and s["exercise"] == "shoulder_abduction"
    assert s["ended"] == "end_of_source" and s["source"] == "video"
    assert s["started"] == "2026-01-05T23:30:00-05:00"  # the session's own offset kept
    assert s["local_date"] == "2026-01-05"  # its local day, though it is Jan 6 in UTC
    assert datetime.fromisoformat(s["started"]) == datetime(2026, 1, 6, 4, 30, tzinfo=timezone.utc)
    assert (s["duration_s"], s["frames"], s["report"]) == (12.5, 300, "/runs/1/report.html")
    assert (s["version"], s["config_hash"], s["input"]) == ("0.1.0", "abcd", "clip.mp4")
    assert s["prescription"] == {"target_angle": 90.0}  # the one given, not the summary's
    assert (s["count"], s["unit"], s["prescribed"], s["target"]) == (3, "deg", 10, 90.0)
    assert s["rom_mean_l"] == pytest.approx(242 / 3) and s["rom_mean_r"] == pytest.approx(211 / 3)
    assert s["symmetry_diff"] == pytest.approx(31 / 3)
    assert s["symmetry_ratio_pct"] == pytest.approx(100 * 211 / 242)
    assert (s["rom_max"], s["peak_max"], s["reached"], s["judged"]) == (84.0, 94.0, 4, 6)
    assert (s["reps_unsure"], s["fraction_unsure"]) == (1, 0.1)
    assert s["five_stands_s"] is None and s["stands_in_30_s"] is None
    assert s["summary"] == abduction_summary()  # the whole summary, losslessly
    reps = [
        (r["side"], r["rep"], r["repetition"], r["rom"], r["peak"], r["unsure"])
        for r in s["repetitions"]
    ]
    assert reps == [
        ("l", 1, 1, 80.0, 90.0, 0),
        ("l", 2, 2, 84.0, 94.0, 1),
        ("l", 3, 3, 78.0, 88.0, 0),
        ("r", 1, 1, 70.0, 78.0, 0),
        ("r", 2, 2, 72.0, 80.0, 1),
        ("r", 3, 3, 69.0, 77.0, 0),
    ]
    # the sit-to-stand: in cm, the chair-stand outcomes, one side "both", no reliability marks
    assert (st["unit"], st["count"], st["five_stands_s"], st["stands_in_30_s"]) == (
        "cm",
        6,
        11.8,
        None,
    )
    assert st["rom_mean_l"] is None and st["prescribed"] == 5
    assert st["prescription"]["target_angle"] == 35.0  # none given: the summary's
    assert [(r["side"], r["repetition"], r["unsure"]) for r in st["repetitions"]] == [
        ("both", k, None) for k in range(1, 7)
    ]


def test_sessions_are_in_order_of_their_start_across_offsets_and_filtered(tmp_path):
    with Record.open(tmp_path / "r.sqlite") as rec:
        # wall clocks 08:30, 09:00, 10:00 but in UTC 13:30, 08:00, 01:00
        for sid, t in (
            ("b", datetime(2026, 1, 5, 8, 30, tzinfo=EST)),
            ("a", datetime(2026, 1, 5, 9, 0, tzinfo=CET)),
            ("c", datetime(2026, 1, 5, 10, 0, tzinfo=timezone(timedelta(hours=9)))),
        ):
            open_and_finish(rec, sid, started=t, summary=abduction_summary())
        open_and_finish(
            rec,
            "d",
            patient="bo",
            started=datetime(2026, 1, 4, tzinfo=CET),
            summary=stand_summary(),
        )
        assert [s["id"] for s in rec.sessions("anna")] == ["c", "a", "b"]
        assert [s["id"] for s in rec.sessions()] == ["d", "c", "a", "b"]
        assert [s["id"] for s in rec.sessions(exercise="sit_to_stand")] == ["d"]
        assert rec.sessions("anna", "sit_to_stand") == [] and rec.sessions("nobody") == []
        assert all(len(s["repetitions"]) == 6 for s in rec.sessions())
        pats = {p["name"]: p for p in rec.patients()}
        assert pats["anna"]["n_sessions"] == 3 and pats["bo"]["n_sessions"] == 1
        assert pats["anna"]["last_started"] == "2026-01-05T08:30:00-05:00"  # latest in time
        assert len({p["pseudonym"] for p in pats.values()}) == 2


def test_a_session_opened_and_never_finished_ended_unknown(tmp_path):
    path = tmp_path / "r.sqlite"
    rec = Record.open(path)
    open_bare(rec, "s1", patient="anna", exercise="shoulder_abduction", source="camera")
    del rec  # the process goes on without finishing it (or dies): the row is committed
    with Record.open(path) as again:
        s = again.session("s1")
    assert s["ended"] == "unknown" and s["finished"] is None
    assert s["count"] is None and s["repetitions"] == []


def test_finishing_a_session_again_replaces_its_repetitions(tmp_path):
    with Record.open(tmp_path / "r.sqlite") as rec:
        t0 = datetime(2026, 1, 5, 9, tzinfo=CET)
        open_and_finish(rec, "s1", started=t0, summary=abduction_summary())
        assert len(rec.session("s1")["repetitions"]) == 6
        # the same run analysed again (a day later, another prescription): same row
        rec.open_session(
            "s1",
            patient="anna",
            exercise="shoulder_abduction",
            source="video",
            started=t0 + timedelta(days=1),
            run_dir="/runs/s1",
            version="0.2.0",
        )
        s = rec.session("s1")
        assert s["ended"] == "unknown" and s["version"] == "0.2.0"
        assert s["started"] == t0.isoformat()  # kept: the session's start, not the analysis's
        rec.finish_session(
            "s1",
            ended="end_of_source",
            duration_s=12.0,
            frames=300,
            summary=abduction_summary((81.0, 85.0), (71.0, 73.0), unsure=()),
        )
        s = rec.session("s1")
        assert len(rec.sessions()) == 1
        assert [(r["side"], r["rep"], r["rom"], r["unsure"]) for r in s["repetitions"]] == [
            ("l", 1, 81.0, 0),
            ("l", 2, 85.0, 0),
            ("r", 1, 71.0, 0),
            ("r", 2, 73.0, 0),
        ]
        assert (s["count"], s["ended"], s["reps_unsure"]) == (2, "end_of_source", 0)
        rec.finish_session(
            "s1",
            ended="error",
            summary=None,
            duration_s=None,
            frames=None,
            error="the video ended early",
        )
        s = rec.session("s1")
        assert s["repetitions"] == [] and s["count"] is None
        assert (s["ended"], s["error"]) == ("error", "the video ended early")


def test_endings_times_and_ids_are_checked(tmp_path):
    with Record.open(tmp_path / "r.sqlite") as rec:
        with pytest.raises(ValueError, match="no UTC offset"):
            open_bare(rec, started=datetime(2026, 1, 5, 9))
        with pytest.raises(RecordError, match="a patient.s name must not be empty"):
            open_bare(rec, patient="  ")
        open_bare(rec)
        with pytest.raises(ValueError, match="'finished' is not one of end_of_source"):
            rec.finish_session("s", ended="finished", summary=None, duration_s=1.0, frames=1)
        with pytest.raises(ValueError, match="no session 'zz'"):
            rec.finish_session("zz", ended="quit", summary=None, duration_s=1.0, frames=1)
        for ending in ENDINGS:
            rec.finish_session("s", ended=ending, summary=None, duration_s=1.0, frames=1)
            assert rec.session("s")["ended"] == ending


def test_an_alternating_session_numbers_its_repetitions_from_the_verdicts(tmp_path):
    """Sides taking turns: repetition 1 left, 2 right, 3 left; 3 unsure -> the left side's
    second; without verdicts the numbers cannot be told (None), nor the marks."""
    s = {
        "exercise": "alternating_arm_raises",
        "mode": "alternating",
        "count": 3,
        "rom_by_side": {"l": [100.0, 104.0], "r": [98.0]},
        "peak_by_side": {"l": [130.0, 134.0], "r": [128.0]},
        "comparison": {
            "verdicts": [
                {"repetition": 1, "side": "l"},
                {"repetition": 2, "side": "r"},
                {"repetition": 3, "side": "l"},
            ]
        },
        "reliability": {"repetitions_unsure": [3]},
        "exercise_settings": {"unit": "deg"},
    }
    with Record.open(tmp_path / "r.sqlite") as rec:
        open_and_finish(rec, "alt", started=datetime(2026, 1, 5, tzinfo=CET), summary=s)
        got = [
            (r["side"], r["rep"], r["repetition"], r["unsure"])
            for r in rec.session("alt")["repetitions"]
        ]
        assert got == [("l", 1, 1, 0), ("l", 2, 3, 1), ("r", 1, 2, 0)]
        s["comparison"] = {"verdicts": []}
        open_and_finish(rec, "alt2", started=datetime(2026, 1, 6, tzinfo=CET), summary=s)
        got = [
            (r["side"], r["rep"], r["repetition"], r["unsure"])
            for r in rec.session("alt2")["repetitions"]
        ]
        assert got == [("l", 1, None, None), ("l", 2, None, None), ("r", 1, None, None)]


def test_session_id_for_is_stable_and_config_hash_canonical(tmp_path):
    run = tmp_path / "run1"
    run.mkdir()
    sid = session_id_for(run)
    assert len(sid) == 32 and int(sid, 16) >= 0
    assert session_id_for(run) == sid == (run / "session_id").read_text().strip()
    assert session_id_for(tmp_path / "run2") != sid  # another run, another id
    assert not [p for p in run.iterdir() if p.name != "session_id"]  # no temporary file left
    # re-analysing the run updates its session
    with Record.open(tmp_path / "r.sqlite") as rec:
        for day in (5, 6):
            open_and_finish(
                rec,
                session_id_for(run),
                started=datetime(2026, 1, day, tzinfo=CET),
                summary=abduction_summary(),
            )
        assert [s["id"] for s in rec.sessions()] == [sid]
    (run / "session_id").write_text("not an id!\n")
    with pytest.raises(RecordError, match="session_id: not a session id"):
        session_id_for(run)
    a = {"space": "ee", "particles": 25, "nested": {"x": [1, 2], "y": None}}
    b = {"nested": {"y": None, "x": [1, 2]}, "particles": 25, "space": "ee"}
    assert config_hash(a) == config_hash(b) and len(config_hash(a)) == 16
    assert config_hash(a) != config_hash({**a, "particles": 26})
    from omegaconf import OmegaConf

    assert config_hash(OmegaConf.create(a)) == config_hash(a)  # a Hydra config as its dict


def test_the_default_record_is_the_user_data_dir_unless_the_environment_says(monkeypatch, tmp_path):
    import platformdirs

    monkeypatch.delenv("EETORCH_RECORDS", raising=False)
    assert DEFAULT_RECORDS() == default_records_path()
    assert default_records_path() == platformdirs.user_data_path("eetorch") / "records.sqlite"
    monkeypatch.setenv("EETORCH_RECORDS", str(tmp_path / "x.sqlite"))
    assert DEFAULT_RECORDS() == tmp_path / "x.sqlite"
    with Record.open() as rec:
        assert rec.path == tmp_path / "x.sqlite"
    assert (tmp_path / "x.sqlite").is_file()


# -- several processes --------------------------------------------------------------------------


def _write_sessions(path, worker, n, barrier):
    """One writer process: opens the (not yet made) record at the same moment as the others,
    then writes ``n`` sessions of 6 repetitions."""
    barrier.wait()
    with Record.open(path) as rec:
        for i in range(n):
            open_and_finish(
                rec,
                f"w{worker}-{i:02d}",
                patient=f"p{worker % 2}",
                started=datetime(2026, 1, 5, tzinfo=CET) + timedelta(minutes=i),
                summary=abduction_summary(),
            )


def test_four_processes_writing_at_once_lose_nothing(tmp_path):
    path = tmp_path / "r.sqlite"  # made (and migrated) by the racing processes themselves
    ctx = mp.get_context("spawn")
    barrier = ctx.Barrier(4)
    procs = [ctx.Process(target=_write_sessions, args=(path, k, 25, barrier)) for k in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0, 0, 0]
    with Record.open(path) as rec:
        got = rec.sessions()
        assert rec.schema_version == schema.SCHEMA_VERSION
    assert len(got) == 100 and len({s["id"] for s in got}) == 100
    assert sum(len(s["repetitions"]) for s in got) == 600
    assert all(s["ended"] == "quit" and s["count"] == 3 for s in got)
    assert sorted(s["id"] for s in got) == sorted(
        f"w{k}-{i:02d}" for k in range(4) for i in range(25)
    )
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT COUNT(*) FROM patients").fetchone()[0] == 2
    assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    conn.close()


_WRITER = """
import json, sys
from datetime import datetime, timezone
from eetorch.clinic.record import Record
summary = json.loads(sys.argv[3])
rec = Record.open(sys.argv[1])
done = open(sys.argv[2], "a", buffering=1)
i = 0
while True:
    sid = f"k{i:06d}"
    rec.open_session(sid, patient="kim", exercise="shoulder_abduction", source="camera",
                     started=datetime.now(timezone.utc), run_dir=None)
    rec.finish_session(sid, ended="quit", summary=summary, duration_s=1.0, frames=25)
    done.write(sid + "\\n")  # after the commit
    i += 1
"""


def test_a_writer_killed_mid_write_leaves_every_committed_session(tmp_path):
    path, done = tmp_path / "r.sqlite", tmp_path / "done.txt"
    proc = subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(path), str(done), json.dumps(abduction_summary())]
    )
    try:
        t0 = time.monotonic()
        while not (done.exists() and done.read_text()) and time.monotonic() - t0 < 60:
            assert proc.poll() is None, "the writer died by itself"
            time.sleep(0.02)
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    committed = [ln for ln in done.read_text().splitlines() if len(ln) == 7]
    assert len(committed) >= 2
    conn = sqlite3.connect(path)  # recovers from the write-ahead log
    assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
    conn.close()
    with Record.open(path) as rec:
        got = {s["id"]: s for s in rec.sessions("kim")}
        for sid in committed:
            assert got[sid]["ended"] == "quit" and len(got[sid]["repetitions"]) == 6
        # at most the session being written is there besides: unknown or whole
        extra = set(got) - set(committed)
        assert len(extra) <= 1
        assert all(got[e]["ended"] == "unknown" or len(got[e]["repetitions"]) == 6 for e in extra)
        open_and_finish(
            rec,
            "after",
            patient="kim",
            started=datetime(2026, 2, 1, tzinfo=CET),
            summary=abduction_summary(),
        )
        assert len(rec.session("after")["repetitions"]) == 6


# -- damaged and foreign files ------------------------------------------------------------------


def test_a_truncated_or_foreign_file_is_a_record_error_naming_it(tmp_path):
    good = tmp_path / "half.sqlite"
    with Record.open(good) as rec:
        for i in range(60):
            open_and_finish(
                rec, f"s{i}", started=datetime(2026, 1, 5, tzinfo=CET), summary=abduction_summary()
            )
    size = good.stat().st_size
    assert size > 16 * 4096 and not (tmp_path / "half.sqlite-wal").exists()
    with open(good, "r+b") as f:
        f.truncate(size // 2)
    with pytest.raises(RecordError, match="damaged record") as err:
        Record.open(good)
    assert str(err.value).startswith(f"{good}: ") and "\n" not in str(err.value)

    text = tmp_path / "notes.sqlite"
    text.write_text("these are my notes, not a database\n" * 10)
    with pytest.raises(RecordError) as err:
        Record.open(text)
    assert str(err.value) == f"{text}: not an eetorch record (file is not a database)"
    assert text.read_text().startswith("these are my notes")  # left as it was

    other = tmp_path / "other.sqlite"
    conn = sqlite3.connect(other)
    conn.execute("CREATE TABLE accounts (id INTEGER)")
    conn.commit()
    conn.close()
    with pytest.raises(RecordError, match=r"other.sqlite: not an eetorch record \(a database"):
        Record.open(other)
    conn = sqlite3.connect(other)  # left as it was: not switched to the write-ahead log
    assert conn.execute("PRAGMA journal_mode").fetchone()[0] == "delete"
    conn.close()

    newer = tmp_path / "newer.sqlite"
    Record.open(newer).close()
    conn = sqlite3.connect(newer)
    conn.execute(f"PRAGMA user_version = {schema.SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(RecordError, match="written by a newer eetorch"):
        Record.open(newer)
    with pytest.raises(RecordError, match="no such record"):
        Record.open(tmp_path / "absent.sqlite", create=False)
    assert not (tmp_path / "absent.sqlite").exists()
    with pytest.raises(RecordError, match="a directory"):
        Record.open(tmp_path)


# -- migrations -------------------------------------------------------------------------------


def test_a_version_1_record_is_migrated_forward_intact(tmp_path):
    path = tmp_path / "v1.sqlite"
    conn = sqlite3.connect(path, isolation_level=None)
    for sql in schema.MIGRATIONS[0].statements:  # version 1 as it shipped, by raw SQL
        conn.execute(sql)
    conn.execute("PRAGMA user_version = 1")
    conn.execute(
        "INSERT INTO patients (id, name, created) VALUES (1, 'anna', '2026-01-01'), "
        "(2, 'bo', '2026-01-02')"
    )
    conn.execute(
        "INSERT INTO sessions (id, patient_id, exercise, source, started, started_utc, "
        "local_date, ended, count, unit, rom_mean_l, rom_mean_r, summary) VALUES "
        "('old1', 1, 'shoulder_abduction', 'video', '2026-01-05T09:00:00+01:00', "
        "'2026-01-05T08:00:00.000000Z', '2026-01-05', 'quit', 2, 'deg', 80.5, 70.0, '{\"a\": 1}'), "
        "('old2', 2, 'sit_to_stand', 'camera', '2026-01-06T09:00:00+01:00', "
        "'2026-01-06T08:00:00.000000Z', '2026-01-06', 'unknown', NULL, NULL, NULL, NULL, NULL)"
    )
    conn.execute(
        "INSERT INTO repetitions VALUES ('old1', 'l', 1, 1, 80.0, 90.0, 0), "
        "('old1', 'l', 2, 2, 81.0, 91.0, 1)"
    )
    conn.execute(
        "INSERT INTO plans (patient_id, exercise, times_per_week, start, sets, set_at) "
        "VALUES (1, 'shoulder_abduction', 3, '2026-01-05', 2, '2026-01-01')"
    )
    conn.close()

    with Record.open(path) as rec:
        assert rec.schema_version == 2
        old = rec.session("old1")
        assert (old["patient"], old["ended"], old["count"], old["rom_mean_l"]) == (
            "anna",
            "quit",
            2,
            80.5,
        )
        assert old["summary"] == {"a": 1}
        assert [(r["rep"], r["rom"], r["unsure"]) for r in old["repetitions"]] == [
            (1, 80.0, 0),
            (2, 81.0, 1),
        ]
        assert rec.session("old2")["ended"] == "unknown"
        pats = rec.patients()
        assert [p["name"] for p in pats] == ["anna", "bo"]
        assert (
            all(len(p["pseudonym"]) == 16 for p in pats)
            and pats[0]["pseudonym"] != pats[1]["pseudonym"]
        )
        assert [(p["exercise"], p["times_per_week"], p["sets"]) for p in rec.plan("anna")] == [
            ("shoulder_abduction", 3, 2)
        ]
        open_and_finish(
            rec, "new", started=datetime(2026, 1, 7, tzinfo=CET), summary=abduction_summary()
        )
        assert [s["id"] for s in rec.sessions("anna")] == ["old1", "new"]
        assert rec.forget("anna") == 2  # the foreign keys still hold
    conn = sqlite3.connect(path)
    idx = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'index'")}
    assert {"patients_pseudonym", "sessions_patient_started", "plans_patient"} <= idx
    assert conn.execute("SELECT COUNT(*) FROM repetitions").fetchone()[0] == 0
    conn.close()


def test_migrations_are_numbered_in_order():
    assert [m.version for m in schema.MIGRATIONS] == list(range(1, len(schema.MIGRATIONS) + 1))
    assert schema.SCHEMA_VERSION == len(schema.MIGRATIONS)


# -- plans and adherence ----------------------------------------------------------------------


def test_adherence_over_a_fixed_calendar(tmp_path):
    """Worked out by hand (2026-01-05 is the Monday of ISO week 2; today 2026-01-28, W05):

    shoulder_abduction 3 times a week from Monday 2026-01-05; sit_to_stand daily from
    Wednesday 2026-01-21 to Sunday 2026-01-25.

    - W01: a session on 2026-01-02, before the plan: not counted (nor is the week listed).
    - W02: Mon 5th twice (one day), Wed 7th with 0 repetitions (not done), Sun 11th 23:30 at
      UTC-5 (Monday in UTC: still W02): 2 days done of 3.
    - W03: nothing: 0 of 3, missed.
    - W04: abduction Mon-Thu (4 days, 3 due: 3); stands on Tue 20th (before their start), Wed
      21st and Fri 23rd: 2 of 5 days due. 5 of 8.
    - W05: abduction Mon 26th; head_turn (not planned) Tue 27th; abduction Thu 29th (after
      today): 1 of 3, the week not over; stands ended: 0 due.
    """
    with Record.open(tmp_path / "r.sqlite") as rec:
        rec.set_plan(
            "anna",
            {
                "exercises": [
                    {"exercise": "shoulder_abduction", "times_per_week": 3, "start": "2026-01-05"},
                    {
                        "exercise": "sit_to_stand",
                        "frequency": "daily",
                        "start": date(2026, 1, 21),
                        "end": date(2026, 1, 25),
                    },
                ]
            },
        )
        sessions = [
            ("2026-01-02T10:00+01:00", "shoulder_abduction", 3),
            ("2026-01-05T09:00+01:00", "shoulder_abduction", 3),
            ("2026-01-05T18:00+01:00", "shoulder_abduction", 2),
            ("2026-01-07T09:00+01:00", "shoulder_abduction", 0),
            ("2026-01-11T23:30-05:00", "shoulder_abduction", 3),
            *((f"2026-01-{d}T09:00+01:00", "shoulder_abduction", 3) for d in (19, 20, 21, 22)),
            *((f"2026-01-{d}T17:00+01:00", "sit_to_stand", 6) for d in (20, 21, 23)),
            ("2026-01-26T09:00+01:00", "shoulder_abduction", 3),
            ("2026-01-27T09:00+01:00", "head_turn", 3),
            ("2026-01-29T09:00+01:00", "shoulder_abduction", 3),
        ]
        for k, (t, ex, n) in enumerate(sessions):
            if ex == "sit_to_stand":
                s = stand_summary()
            elif n:
                s = abduction_summary((80.0,) * n, (70.0,) * n)
            else:  # a session without a repetition
                s = {**abduction_summary(), "rom_by_side": {}, "peak_by_side": {}}
            s = {**s, "exercise": ex, "count": n}
            open_and_finish(rec, f"s{k}", started=datetime.fromisoformat(t), summary=s, exercise=ex)
        assert rec.session("s3")["count"] == 0
        got = rec.adherence("anna", today=date(2026, 1, 28))
        this_week = rec.adherence("anna", week=date(2026, 1, 22), today=date(2026, 1, 28))
        before = rec.adherence("anna", week=date(2025, 12, 31), today=date(2026, 1, 28))
        with pytest.raises(RecordError, match="no plan for patient 'bo'"):
            rec.adherence("bo")
    rows = [(w["week"], w["due"], w["done"], w["missed"], w["over"]) for w in got["weeks"]]
    assert rows == [
        ("2026-W02", 3, 2, False, True),
        ("2026-W03", 3, 0, True, True),
        ("2026-W04", 8, 5, False, True),
        ("2026-W05", 3, 1, False, False),
    ]
    assert (got["week"], got["due"], got["done"]) == ("2026-W05", 3, 1)
    assert got["fraction"] == pytest.approx(1 / 3)
    assert (this_week["week"], this_week["due"], this_week["done"]) == ("2026-W04", 8, 5)
    assert this_week["fraction"] == pytest.approx(5 / 8)
    assert this_week["exercises"] == {
        "shoulder_abduction": {"due": 3, "done": 3},
        "sit_to_stand": {"due": 5, "done": 2},
    }
    assert (before["due"], before["done"], before["fraction"]) == (0, 0, None)


def test_plans_from_files_and_their_checks(tmp_path):
    # today's prescription files are one-exercise plans (daily by default)
    p = plan_mod.load_plan("conf/exercise_prescriptions/shoulder_abduction.yaml")
    assert p["patient"] == "demo" and len(p["exercises"]) == 1
    it = p["exercises"][0]
    assert (it["exercise"], it["times_per_week"], it["sets"], it["repetitions"]) == (
        "shoulder_abduction",
        7,
        1,
        10,
    )
    assert (it["target"], it["unit"], it["tolerance"]) == (150.0, "deg", 10.0)
    assert it["details"] == {"tempo": 3.0, "tempo_tolerance": 0.5, "rest": 8.0, "side": "both"}
    assert it["start"] == date.today().isoformat() and it["end"] is None
    stand = plan_mod.load_plan("conf/exercise_prescriptions/sit_to_stand.yaml")["exercises"][0]
    assert (stand["unit"], stand["target"]) == ("cm", 35.0)

    f = tmp_path / "plan.yaml"
    f.write_text(
        "patient: anna\nstart: 2026-02-02\nexercises:\n"
        "  - {exercise: shoulder_abduction, times_per_week: 3, sets: 2, repetitions: 10, target: 90}\n"
        "  - {exercise: sit_to_stand, frequency: daily, end: 2026-03-01}\n"
    )
    p = plan_mod.load_plan(f)
    assert [(i["exercise"], i["times_per_week"], i["start"], i["end"]) for i in p["exercises"]] == [
        ("shoulder_abduction", 3, "2026-02-02", None),
        ("sit_to_stand", 7, "2026-02-02", "2026-03-01"),
    ]
    with Record.open(tmp_path / "r.sqlite") as rec:
        rec.set_plan("anna", p)
        stored = rec.plan("anna")
        assert [(i["exercise"], i["target"], i["source"]) for i in stored] == [
            ("shoulder_abduction", 90.0, str(f)),
            ("sit_to_stand", None, str(f)),
        ]
        rec.set_plan("anna", {"exercise": "head_turn", "times_per_week": 2, "start": "2026-02-02"})
        assert [i["exercise"] for i in rec.plan("anna")] == ["head_turn"]  # replaced whole
        with pytest.raises(InputError, match="the plan is for patient 'anna', not 'bo'"):
            rec.set_plan("bo", p)
        assert rec.plan("bo") == []

    bad = {
        "exercise: shoulder_abductoin\n": "not a catalogue exercise",
        "exercise: sit_to_stand\nunit: deg\n": "measured in cm",
        "exercise: head_turn\ntimes_per_week: 9\n": r"times_per_week: must be a whole number 1\.\.7",
        "exercise: head_turn\nfrequency: weekly\n": "only 'daily'",
        "exercise: head_turn\nstart: 2026-02-02\nend: 2026-01-01\n": "before start",
        "exercise: head_turn\nrepeats: 3\n": r"unknown fields \['repeats'\]",
        "exercises:\n  - {exercise: head_turn, start: 2026-01-01}\n"
        "  - {exercise: head_turn, start: 2026-02-01}\n": "planned twice",
        "just: [text\n": "not a YAML file",
        "- 1\n- 2\n": "must be a mapping",
    }
    for text, message in bad.items():
        f.write_text(text)
        with pytest.raises(InputError, match=message) as err:
            plan_mod.load_plan(f)
        assert str(err.value).startswith(str(f)) and "\n" not in str(err.value)


# -- forgetting -------------------------------------------------------------------------------


def test_forget_erases_the_patient_and_nothing_of_another(tmp_path):
    path = tmp_path / "r.sqlite"
    patients = {  # name: (session ids' prefix, sessions, their summary, the plan's exercise)
        "Zacharias Quixotic": ("z", 3, abduction_summary, "head_turn"),
        "bo": ("b", 2, stand_summary, "sit_to_stand"),
    }
    with Record.open(path) as rec:
        for patient, (prefix, n, summary, exercise) in patients.items():
            for k in range(n):
                open_and_finish(
                    rec,
                    f"{prefix}{k}",
                    patient=patient,
                    started=datetime(2026, 1, 5 + k, tzinfo=CET),
                    summary=summary(),
                )
            rec.set_plan(patient, {"exercise": exercise, "start": "2026-01-05"})
        assert rec.forget("Zacharias Quixotic") == 3
        assert [p["name"] for p in rec.patients()] == ["bo"]
        assert rec.sessions("Zacharias Quixotic") == [] and rec.plan("Zacharias Quixotic") == []
        assert [s["id"] for s in rec.sessions()] == ["b0", "b1"]
        assert all(len(s["repetitions"]) == 6 for s in rec.sessions())
        assert len(rec.plan("bo")) == 1
        with pytest.raises(RecordError, match="no patient 'Zacharias Quixotic'"):
            rec.forget("Zacharias Quixotic")
    conn = sqlite3.connect(path)
    assert conn.execute("SELECT COUNT(*) FROM repetitions").fetchone()[0] == 12
    assert conn.execute("SELECT COUNT(*) FROM plans").fetchone()[0] == 1
    conn.close()
    # the erased content is not left readable in the file (secure_delete, the log folded in)
    for f in tmp_path.glob("r.sqlite*"):
        assert b"Zacharias" not in f.read_bytes(), f


# -- the interface for other tools ------------------------------------------------------------


def test_sessions_copy_whole_into_another_record(tmp_path):
    """What sessions() gives, add_sessions() takes (an export read back), once."""
    with Record.open(tmp_path / "a.sqlite") as a:
        open_and_finish(
            a, "s1", started=datetime(2026, 1, 5, 23, 30, tzinfo=EST), summary=abduction_summary()
        )
        open_and_finish(
            a,
            "s2",
            patient="bo",
            started=datetime(2026, 1, 6, tzinfo=CET),
            summary=stand_summary(),
            ended="camera_lost",
        )
        rows = a.sessions()
    with Record.open(tmp_path / "b.sqlite") as b:
        assert b.add_sessions(rows) == [True, True]
        assert b.add_sessions(rows) == [False, False]
        copied = b.sessions()
        with pytest.raises(ValueError, match="not one of"):
            b.add_session({**rows[0], "id": "s3", "ended": "exploded"})
        assert b.session("s3") is None
    assert copied == rows


def test_one_record_written_from_several_threads(tmp_path):
    import threading

    with Record.open(tmp_path / "r.sqlite") as rec:

        def write(k):
            for i in range(10):
                open_and_finish(
                    rec,
                    f"t{k}-{i}",
                    started=datetime(2026, 1, 5, tzinfo=CET),
                    summary=abduction_summary(),
                )

        threads = [threading.Thread(target=write, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert len(rec.sessions()) == 40
        assert sum(len(s["repetitions"]) for s in rec.sessions()) == 240


def test_the_record_module_imports_no_numerics():
    code = (
        "import sys, eetorch.clinic.record, eetorch.clinic.jsonl, eetorch.clinic.plan\n"
        "print(sorted(m for m in ('numpy', 'torch', 'yaml', 'omegaconf', 'hydra') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("exercise", ["shoulder_abduction", "alternating_arm_raises", "head_turn"])
def test_the_repetitions_recorded_are_those_of_the_report(tmp_path, exercise):
    """A real summary.json (eetorch.exercise.report.summary_dict of an analysed motion, the
    tracker unsure of repetition 2's frames): the record's repetitions are the report's
    repetition table (repetitions.csv: number, side, range of motion, peak, unsure)."""
    import numpy as np
    import torch

    from eetorch.body import BodyModel
    from eetorch.exercise.analysis import analyse
    from eetorch.exercise.report import _json_default, repetition_rows, summary_dict
    from eetorch.synth.motions import make_motion

    body = BodyModel(dtype=torch.float64)
    th = make_motion(exercise, body, fps=25.0, seed=0)
    pts = body.points(th)[:, body.standard_index].numpy()
    s = analyse(pts, 25.0, exercise, None, th.numpy(), body.dof_names)
    assert s.reps.count >= 2
    r2 = s.reps.repetitions[1]
    unsure = np.zeros(len(pts), dtype=bool)
    unsure[r2.start : r2.end + 1] = True
    rel = {"unsure": unsure, "reasons": ["occluded" if u else "" for u in unsure]}
    summary = json.loads(json.dumps(summary_dict(s, reliability=rel), default=_json_default))
    with Record.open(tmp_path / "r.sqlite") as rec:
        open_and_finish(rec, "real", started=datetime(2026, 1, 5, tzinfo=CET), summary=summary)
        got = rec.session("real")
    want = {
        (
            r["repetition"],
            r["side"],
            round(r["rom"], 6),
            round(abs(r["peak_angle"]), 6),
            int(r["unsure"]),
        )
        for r in repetition_rows(s, reliability=rel)
    }
    have = {
        (r["repetition"], r["side"], round(r["rom"], 6), round(r["peak"], 6), r["unsure"])
        for r in got["repetitions"]
    }
    assert have == want and len(got["repetitions"]) == len(want)
    marked = summary["reliability"]["repetitions_unsure"]  # 2, and neighbours that overlap it
    assert 2 in marked and got["reps_unsure"] == len(marked) == len({r[0] for r in have if r[4]})
    assert got["count"] == s.reps.count
    assert got["unit"] == "deg" and got["prescribed"] == s.prescription.repetitions
