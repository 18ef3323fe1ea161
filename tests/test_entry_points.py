"""Every entry point has the error contract of ``eetorch.run`` (eetorch.cli).

Bad input through the real command (``python -m eetorch.<entry>`` in a subprocess) is exactly
one line on stderr, ``eetorch.<entry>: error: <file or setting>: <what is wrong>``, with exit
status 2 and no traceback; ``verbose=true`` / ``--verbose`` brings the traceback back. The
exercise benchmark on a suite as ``python -m eetorch.synth`` renders it (with the BVH clip)
skips the sequence that is not an exercise and finishes.
"""

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from system import SHARED_BVH

from eetorch.cli import run_command
from eetorch.joints import STANDARD_JOINTS
from eetorch.synth.suite import write_suite

ROOT = Path(__file__).resolve().parents[1]
BVH = SHARED_BVH / "cmu_131_01.bvh"


def _entry(tmp_path: Path, module: str, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return subprocess.run(
        [sys.executable, "-m", module, *args],
        cwd=tmp_path,  # nothing lands in the repository
        env=env,
        capture_output=True,
        text=True,
        timeout=300,  # a guard against a hang, not a speed test
    )


def _one_line(proc: subprocess.CompletedProcess, prog: str, *needles: str) -> str:
    """The only line on stderr: ``<prog>: error: ...`` holding ``needles``."""
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: error: "), proc.stderr[-3000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    """The default suite's layout, tiny: one exercise (8 frames) and the BVH clip (4 frames)."""
    out = tmp_path_factory.mktemp("entry") / "suite"
    write_suite(
        out,
        seed=0,
        exercises=["head_turn"],
        large_exercises=[],
        frames=8,
        bvh_path=BVH,
        bvh_frames=4,
        progress=False,
    )
    return out


# --------------------------------------------------------------------------------------
# exercise.benchmark
# --------------------------------------------------------------------------------------


@pytest.mark.shared_data
def test_benchmark_skips_what_is_not_an_exercise(suite, tmp_path):
    proc = _entry(tmp_path, "eetorch.exercise.benchmark", str(suite))
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = [ln for ln in proc.stdout.splitlines() if ln.startswith("| head_turn |")]
    assert len(rows) == 1 and "neck_rotation" in rows[0]
    assert "bvh" not in proc.stdout
    skipped = proc.stderr.splitlines()
    assert len(skipped) == 1, proc.stderr
    assert str(suite / "bvh_cmu_131_01_320x240") in skipped[0] and "not an exercise" in skipped[0]


@pytest.fixture(scope="module")
def exercise_suite(tmp_path_factory):
    """The suite of one exercise (8 frames), without the BVH clip: no shared data needed."""
    out = tmp_path_factory.mktemp("entry_ex") / "suite"
    write_suite(out, seed=0, exercises=["head_turn"], large_exercises=[], frames=8,
                bvh_path=None, progress=False)  # fmt: skip
    return out


def test_benchmark_reads_the_true_count_from_the_suite(exercise_suite):
    """The synthetic suite's truth is in its files (``synth.json``'s ``repetitions``: the
    generator's default, 4 head turns), so the benchmark never imports the renderer; a
    synth.json without it is refused naming the file."""
    import inspect

    from eetorch.errors import InputError
    from eetorch.exercise.benchmark import true_count
    from eetorch.synth.motions import EXERCISES

    path = exercise_suite / "head_turn_320x240" / "synth.json"
    info = json.loads(path.read_text())
    default = inspect.signature(EXERCISES["head_turn"]).parameters["repetitions"].default
    assert info["repetitions"] == default and true_count(info, path) == default
    with pytest.raises(InputError, match="synth.json: 'repetitions' missing"):
        true_count({"motion": "head_turn"}, path)
    with pytest.raises(InputError, match="not a count"):
        true_count({"repetitions": "4"}, path)


def _fake_sequence(root: Path, synth: str, sequence: str) -> Path:
    d = root / "head_turn_320x240"
    d.mkdir(parents=True)
    (d / "synth.json").write_text(synth)
    (d / "sequence.json").write_text(sequence)
    return d


def test_benchmark_bad_suites_are_one_line(tmp_path):
    prog = "eetorch.exercise.benchmark"
    proc = _entry(tmp_path, prog, str(tmp_path / "nope"))
    _one_line(proc, prog, str(tmp_path / "nope"), "no such directory")
    (tmp_path / "empty").mkdir()
    proc = _entry(tmp_path, prog, str(tmp_path / "empty"))
    _one_line(proc, prog, str(tmp_path / "empty"), "no exercise sequence")
    d = _fake_sequence(tmp_path / "a", '{"motion": "head_turn"}', "{")
    _one_line(_entry(tmp_path, prog, str(tmp_path / "a")), prog, str(d / "sequence.json"), "JSON")
    d = _fake_sequence(tmp_path / "b", "[1, 2]", "{}")
    proc = _entry(tmp_path, prog, str(tmp_path / "b"))
    _one_line(proc, prog, str(d / "synth.json"), "must hold a JSON object")


# --------------------------------------------------------------------------------------
# report, exercise.history
# --------------------------------------------------------------------------------------


def test_report_bad_folders_are_one_line(tmp_path):
    proc = _entry(tmp_path, "eetorch.report", str(tmp_path / "nope"))
    _one_line(proc, "eetorch.report", str(tmp_path / "nope"), "no such directory")
    (tmp_path / "runs").mkdir()
    proc = _entry(tmp_path, "eetorch.report", str(tmp_path / "runs"))
    _one_line(proc, "eetorch.report", str(tmp_path / "runs"), "no metrics.json")


def test_history_bad_records_are_one_line(tmp_path):
    """The history is a view of the record (docs/record.md): a missing or damaged record file,
    and the retired ``--dir`` of the JSONL histories, are each one line naming the file (or
    the folder, with the command that imports it)."""
    prog = "eetorch.exercise.history"
    missing = tmp_path / "none.sqlite"
    proc = _entry(tmp_path, prog, "anna", "--records", str(missing))
    _one_line(proc, prog, str(missing), "no such record")
    assert not missing.exists()  # reading the history creates no record
    bad = tmp_path / "bad.sqlite"
    bad.write_bytes(b"SQLite format 3\x00" + b"garbage" * 100)
    _one_line(_entry(tmp_path, prog, "anna", "--records", str(bad)), prog, str(bad), "not an")
    proc = _entry(tmp_path, prog, "anna", "--dir", str(tmp_path))
    _one_line(proc, prog, str(tmp_path), "retired", "python -m eetorch.clinic import")


# --------------------------------------------------------------------------------------
# exercise, synth (Hydra apps)
# --------------------------------------------------------------------------------------


def _broken_run(run: Path) -> Path:
    """A tracking run directory whose metrics.json is cut short."""
    run.mkdir()
    np.savez(run / "poses.npz", joints3d=np.zeros((3, 10, 3)), joint_names=STANDARD_JOINTS)
    (run / "metrics.json").write_text('{"mpjpe_mm": ')
    return run


@pytest.mark.parametrize(
    "override, needles",
    [
        ("exercise=xyz", ["exercise=xyz is invalid", "shoulder_abduction"]),
        ("space=xyz", ["space=xyz is invalid", "choose one of: ee, fp"]),
        ("report.stills=-1", ["report.stills=-1 is invalid", "integer >= 0"]),
        ("run=RUN", ["RUN/metrics.json", "invalid JSON"]),
    ],
)
def test_exercise_bad_input_is_one_line(tmp_path, override, needles):
    run = _broken_run(tmp_path / "run")
    override = override.replace("RUN", str(run))
    needles = [n.replace("RUN", str(run)) for n in needles]
    out = tmp_path / "out"
    proc = _entry(tmp_path, "eetorch.exercise", override, f"hydra.run.dir={out}")
    _one_line(proc, "eetorch.exercise", *needles)
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize(
    "override, needles",
    [
        ("frames=0", ["frames=0 is invalid", "integer >= 1"]),
        ("exercises=[xyz]", ["exercises=['xyz'] is invalid", "xyz is not an exercise"]),
        ("frame=3", ["Could not override 'frame'", "Key 'frame' is not in struct"]),
    ],
)
def test_synth_bad_input_is_one_line(tmp_path, override, needles):
    out = tmp_path / "suite"
    proc = _entry(tmp_path, "eetorch.synth", f"out={out}", override, f"hydra.run.dir={tmp_path}/r")
    _one_line(proc, "eetorch.synth", *needles)
    assert not out.exists()


def test_verbose_brings_the_traceback_back(tmp_path):
    proc = _entry(
        tmp_path, "eetorch.synth", "frames=0", "verbose=true", f"hydra.run.dir={tmp_path}"
    )
    assert proc.returncode == 2  # synth's config has no verbose key: the override is taken off
    assert "Traceback" in proc.stderr and "ConfigError: frames=0 is invalid" in proc.stderr
    proc = _entry(tmp_path, "eetorch.exercise", "exercise=xyz", "verbose=true")
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and "ConfigError: exercise=xyz is invalid" in proc.stderr
    proc = _entry(tmp_path, "eetorch.report", str(tmp_path / "nope"), "--verbose")
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and "InputError: " in proc.stderr


def test_other_exceptions_of_a_command_propagate():
    """Not bad input: run_command lets it through (the interpreter prints its traceback)."""

    def bug(args):
        raise RuntimeError("a bug")

    with pytest.raises(RuntimeError, match="a bug"):
        run_command("eetorch.x", argparse.ArgumentParser(), bug, [])
