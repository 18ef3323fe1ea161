"""The exercise command and its report: tracked short sequence, run=DIR, tables, Chromium."""

import base64
import csv
import functools
import json
import re
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from system import blank, chromium_exe, chromium_screenshot

import eetorch.exercise.__main__  # noqa: F401  (registers the config resolvers)
from eetorch.angles import ANGLE_NAMES, LEG_ANGLES
from eetorch.exercise.__main__ import run_exercise
from eetorch.exercise.analysis import analyse, match_truth
from eetorch.exercise.prescription import Prescription
from eetorch.exercise.report import write_report

CONF = str(Path(__file__).resolve().parents[1] / "conf")
ROOT = Path(__file__).resolve().parents[1]
FPS = 25.0


def exercise_cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("exercise", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def assert_self_contained(page: str) -> int:
    """Every image is an inline PNG and nothing is fetched; returns the number of images."""
    assert "http://" not in page and "https://" not in page
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs and all(r.startswith("data:") for r in refs), refs
    imgs = re.findall(r'src="data:image/png;base64,([^"]+)"', page)
    for b in imgs:
        assert base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n"
    return len(imgs)


@pytest.fixture(scope="module")
def tracked(short_sequence, tmp_path_factory):
    out = tmp_path_factory.mktemp("exercise")
    cfg = exercise_cfg(
        f"sequence.path={short_sequence}",
        "sequence.max_frames=10",
        "particles=10",
        "outputs.progress=false",
        "exercise=shoulder_abduction",
        "patient=anna",
        f"records={out / 'records.sqlite'}",
        "date=2026-01-02T10:00:00",
        "report.stills=2",
    )
    summary = run_exercise(cfg, out / "session")
    return cfg, out, summary


def test_command_tracks_and_writes_every_output(tracked):
    cfg, out, summary = tracked
    s = out / "session"
    for f in ("report.html", "angles.csv", "repetitions.csv", "summary.json"):
        assert (s / f).is_file(), f
    assert (s / "tracking" / "poses.npz").is_file()  # run_tracking's own outputs
    with np.load(s / "tracking" / "legs.npz") as z:  # ... and the detector's legs beside them
        assert z["points"].shape == (10, 6, 3) and z["pixels"].shape == (10, 6, 2)
    with open(s / "angles.csv") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [
        "frame", "time_s", "repetition", *ANGLE_NAMES, "pelvis_height", *LEG_ANGLES
    ]  # fmt: skip
    assert len(rows) == 11 and rows[-1][0] == "9"
    assert float(rows[1][rows[0].index("l_shoulder_abduction")]) == pytest.approx(8.0, abs=0.5)
    disk = json.loads((s / "summary.json").read_text())
    assert disk["count"] == summary["count"] and disk["num_frames"] == 10
    assert disk["truth"]["true_count"] == 0  # 10 frames: the arms are still on the way up
    assert disk["meta"]["view"] is None  # abduction: no elbow carrier, nothing about the view
    page = (s / "report.html").read_text()
    assert assert_self_contained(page) == 2 + 2  # curve, all angles, two stills
    assert "Shoulder abduction: exercise report" in page and "Patient: anna" in page
    from eetorch.clinic.record import Record

    with Record.open(out / "records.sqlite", create=False) as rec:  # the session in the record
        (row,) = rec.sessions("anna")
    assert row["ended"] == "end_of_source" and row["source"] == "sequence"
    assert row["local_date"] == "2026-01-02" and row["count"] == summary["count"]
    assert row["run_dir"] == str(s / "tracking") and row["report"] == str(s / "report.html")
    sid = (s / "tracking" / "session_id").read_text().strip()
    assert row["id"] == sid and row["frames"] == 10


def test_run_dir_analyses_without_tracking(tracked):
    cfg, out, _ = tracked
    cfg = dict(cfg, run=str(out / "session" / "tracking"), patient=None)
    cfg["sequence"] = dict(cfg["sequence"], path="/nonexistent/not/used")
    run_exercise(cfg, out / "again")
    assert not (out / "again" / "tracking").exists()
    a = (out / "session" / "angles.csv").read_text()
    assert (out / "again" / "angles.csv").read_text() == a


def test_a_damaged_record_is_one_line_and_the_session_files_are_written(tracked, tmp_path):
    """A record file that is damaged costs the session nothing of its own: the command says so
    in one line naming the record (exit 2) after the report, angles and summary are written."""
    import os
    import subprocess
    import sys

    _, out, _ = tracked
    bad = tmp_path / "records.sqlite"
    bad.write_bytes(b"SQLite format 3\x00" + b"\x00" * 84 + b"torn" * 500)
    before = bad.read_bytes()
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.exercise", f"run={out / 'session' / 'tracking'}",
         "exercise=shoulder_abduction", "patient=anna", f"records={bad}", "report.stills=0",
         f"hydra.run.dir={tmp_path / 'session'}"],
        capture_output=True, text=True, timeout=600,
        env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    assert r.returncode == 2, r.stderr[-2000:]
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("eetorch.exercise: error: ")]
    assert len(errors) == 1 and str(bad) in errors[0] and "Traceback" not in r.stderr, r.stderr
    for f in ("report.html", "angles.csv", "repetitions.csv", "summary.json"):
        assert (tmp_path / "session" / f).stat().st_size > 0, f
    assert bad.read_bytes() == before  # the damaged file is left as it was, for whoever mends it


@functools.cache
def body_model():
    from eetorch.body import BodyModel

    return BodyModel(dtype=torch.float64)


def full_session(name="shoulder_abduction", amplitude=150.0, prescription=None, seed=0):
    """A whole exercise from ground-truth poses (FK of the motion, no rendering)."""
    from eetorch.synth.motions import make_motion

    body = body_model()
    th = make_motion(name, body, fps=FPS, amplitude=amplitude, seed=seed)
    pts = body.points(th)[:, body.standard_index].numpy()
    return analyse(pts, FPS, name, prescription, th.numpy(), body.dof_names)


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    p = Prescription("shoulder_abduction", target_angle=160, repetitions=3, tolerance=5, tempo=3)
    est = full_session(amplitude=130.0, prescription=p)  # peak 130 + 15 of clavicle elevation
    truth = full_session(amplitude=150.0, prescription=p)
    write_report(out, est, truth, match_truth(est, truth), stills=0)
    return out, est


def test_report_tables_match_the_session(report_dir):
    out, s = report_dir
    with open(out / "repetitions.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * s.reps.count == 4  # two repetitions, both arms
    for row, v in zip(rows, s.comparison.verdicts):
        assert float(row["peak_angle"]) == pytest.approx(v.peak_angle, abs=1e-3)
        assert row["reached"] == str(v.reached)
        # amplitude 130 instead of 150: about 20 degrees less range than the truth
        assert float(row["rom_error"]) == pytest.approx(-20.0, abs=3.0)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["count"] == 2 and summary["truth"]["count_error"] == 0
    page = (out / "report.html").read_text()
    assert "Repetition 1 (left arm) reached 145 degrees of 160: 15 degrees short." in page
    assert "You did 2 of 3 repetitions" in page
    assert assert_self_contained(page) == 2


# ----------------------------------------------------------------------------- Chromium


def test_chromium_loads_the_report_without_console_errors(report_dir, tmp_path):
    exe = chromium_exe()
    out, _ = report_dir
    msgs = chromium_screenshot(exe, out / "report.html", tmp_path / "shot.png")
    assert msgs == []
    assert not blank(tmp_path / "shot.png")
    # the checks can fail: a page with a console error, and a blank page
    bad = tmp_path / "bad.html"
    bad.write_text(
        '<!DOCTYPE html><html><body><script>console.error("boom")</script></body></html>'
    )
    msgs = chromium_screenshot(exe, bad, tmp_path / "bad.png")
    assert any("boom" in m for m in msgs)
    assert blank(tmp_path / "bad.png")
