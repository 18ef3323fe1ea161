"""A full disk is said, never exit 0 with a damaged file: ``eetorch.run``, ``eetorch.exercise``
and ``eetorch.live`` as real processes under a file-size limit (``RLIMIT_FSIZE``, no root
needed: every write past it fails with EFBIG as on a full file system) print one line naming
the file that could not be written and exit 2; what was written before it stays readable."""

import json
import os
import resource
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def _limited(limit: int):
    def pre():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return pre


def _run(tmp_path: Path, limit: int, module: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, "-m", module, *args], cwd=tmp_path, env=env, capture_output=True,
        text=True, timeout=600, preexec_fn=_limited(limit),
    )  # fmt: skip


def _one_line(proc, prog: str) -> str:
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith(f"{prog}: error: ")]
    assert len(errors) == 1 and "could not be written" in errors[0], proc.stderr[-3000:]
    return errors[0]


@pytest.fixture(scope="module")
def keypoints_cached(short_sequence, tmp_path_factory):
    """One unlimited run first, so that the detector's cache is written before the limit."""
    d = tmp_path_factory.mktemp("warm")
    proc = _run(d, 1 << 40, "eetorch.run", f"sequence.path={short_sequence}",
                "sequence.max_frames=12", f"hydra.run.dir={d / 'run'}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return short_sequence


@pytest.mark.slow
def test_run_names_the_overlay_it_could_not_write(keypoints_cached, tmp_path):
    run = tmp_path / "run"
    args = [f"sequence.path={keypoints_cached}", "sequence.max_frames=12", f"hydra.run.dir={run}"]
    args.append("outputs.plots=false")  # the limit is per file: the video is the largest
    proc = _run(tmp_path, 30_000, "eetorch.run", *args)  # the results fit, the video does not
    line = _one_line(proc, "eetorch")
    assert "overlay.mp4" in line, line
    with np.load(run / "poses.npz") as z:  # written before it, intact
        assert z["joints3d"].shape[0] == 12
    assert json.loads((run / "metrics.json").read_text())["num_frames"] == 12
    assert not (run / "overlay.mp4").exists()  # no damaged video left under its name


@pytest.mark.slow
def test_live_names_the_recording_it_could_not_write(keypoints_cached, tmp_path):
    run = tmp_path / "live"
    args = [f"sequence.path={keypoints_cached}", "max_frames=12", "display=false",
            "report.stills=1", "report.all_angles=false", f"hydra.run.dir={run}"]  # fmt: skip
    proc = _run(tmp_path, 6_000, "eetorch.live", *args)
    line = _one_line(proc, "eetorch.live")  # the recording, then the report: the first one said
    assert str(run) in line, line  # a file of the session, named


@pytest.mark.slow
def test_exercise_names_the_report_it_could_not_write(keypoints_cached, tmp_path):
    """The analysis of an existing run (no tracking): the report, with its pictures inline,
    is the largest file; the smaller ones are written whole before it, none half-written."""
    run = tmp_path / "run"
    proc = _run(tmp_path, 1 << 40, "eetorch.run", f"sequence.path={keypoints_cached}",
                "sequence.max_frames=12", "outputs.plots=false", "outputs.video=false",
                f"hydra.run.dir={run}")  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    records = tmp_path / "records.sqlite"
    out = tmp_path / "exercise"
    args = [f"run={run}", "exercise=shoulder_abduction", "patient=anna", f"records={records}",
            f"hydra.run.dir={out}"]  # fmt: skip
    proc = _run(tmp_path, 200_000, "eetorch.exercise", *args)  # the report is ~1 MB
    line = _one_line(proc, "eetorch.exercise")
    assert str(out / "report.html") in line, line
    assert not (out / "report.html").exists()  # no damaged report under its name
    for f in out.iterdir():  # what was written is whole: no temporary file left behind
        assert ".tmp" not in f.name, f
    summary = json.loads((out / "summary.json").read_text())
    assert summary["exercise"] == "shoulder_abduction"
    from eetorch.clinic.record import Record

    with Record.open(records, create=False) as rec:  # the session says it ended in error
        (row,) = rec.sessions("anna")
    assert row["ended"] == "error" and "could not be written" in (row["error"] or ""), row
