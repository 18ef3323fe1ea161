"""Data-set sweeps through Hydra's launchers, resume after a kill, atomic outputs, threads.

The end-to-end tests run ``python -m eetorch.run -m dataset.root=...`` in subprocesses over
two tiny rendered sequences (96x72, 3 tracked frames): 2 spaces x 2 particle counts x 2
sequences through the joblib launcher with 2 workers, killed (SIGKILL to the whole process
group) as soon as the first run has finished, then re-run twice; and one run through
submitit's local executor.
"""

from __future__ import annotations

import itertools
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from helpers import run_python
from hydra.core.override_parser.overrides_parser import OverridesParser

from eetorch.sweep import (
    atomic_path,
    completed_run,
    config_hash,
    default_threads,
    find_sequences,
    prepare_job,
    remove_temporaries,
    sequence_tags,
    sweep_sequence_paths,
)

ROOT = Path(__file__).resolve().parents[1]
SPACES = ("ee", "fp")
PARTICLES = (3, 5)
FRAMES = 3


def _render(root: Path) -> Path:
    """Two 4-frame 96x72 sequences under ``root``, tagged split=dev and split=test."""
    from eetorch.synth.suite import render_sequence

    for i, (name, motion, split) in enumerate(
        [("abduction", "shoulder_abduction", "dev"), ("waving", "waving", "test")]
    ):
        p = render_sequence(
            root / name, motion, frames=4, width=96, height=72, progress=False, seed=i, name=name
        )
        info = json.loads((p / "synth.json").read_text())
        info["split"] = split
        (p / "synth.json").write_text(json.dumps(info))
    return root


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> Path:
    return _render(tmp_path_factory.mktemp("dataset"))


def _env(tmp: Path) -> dict[str, str]:
    return dict(
        os.environ,
        EETORCH_CACHE=str(tmp / "cache"),
        OMP_NUM_THREADS=os.environ.get("OMP_NUM_THREADS", "1"),
        OMP_WAIT_POLICY="PASSIVE",
    )


def _sweep_cmd(root: Path, sweep_dir: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "eetorch.run",
        "-m",
        f"dataset.root={root}",
        f"space={','.join(SPACES)}",
        f"particles={','.join(map(str, PARTICLES))}",
        "hydra/launcher=parallel",
        "hydra.launcher.n_jobs=2",
        f"sequence.max_frames={FRAMES}",
        "outputs.video=false",
        "outputs.plots=false",
        "outputs.progress=false",
        f"hydra.sweep.dir={sweep_dir}",
        *extra,
    ]


def _run_dirs(sweep: Path) -> list[Path]:
    return sorted(p for p in sweep.iterdir() if p.is_dir() and not p.name.startswith("."))


def _complete(sweep: Path) -> dict[Path, tuple[int, int]]:
    """Run directories with a metrics.json -> (inode, mtime_ns) of that file."""
    out = {}
    for d in _run_dirs(sweep):
        f = d / "metrics.json"
        if f.exists():
            st = f.stat()
            out[d] = (st.st_ino, st.st_mtime_ns)
    return out


def _check_whole(run: Path) -> None:
    """Every result file in ``run`` is complete: it parses and has the expected shapes."""
    m = run / "metrics.json"
    if m.exists():
        metrics = json.loads(m.read_text())  # a truncated file fails here
        assert metrics["num_frames"] == FRAMES and metrics["config_hash"]
        assert (run / "poses.npz").exists() and (run / "angles.npz").exists()
    if (run / "poses.npz").exists():
        with np.load(run / "poses.npz") as z:
            assert z["joints3d"].shape == (FRAMES, 10, 3)
    if (run / "angles.npz").exists():
        with np.load(run / "angles.npz") as z:
            assert z["theta"].shape[0] == FRAMES


@pytest.fixture(scope="module")
def sweep(dataset, tmp_path_factory):
    """The sweep killed after its first finished run, then resumed, then run once more."""
    tmp = tmp_path_factory.mktemp("sweep")
    sweep_dir = tmp / "multirun"
    cmd = _sweep_cmd(dataset, sweep_dir)
    env = _env(tmp)
    with open(tmp / "killed.log", "w") as log:
        proc = subprocess.Popen(
            cmd, cwd=ROOT, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        t0 = time.monotonic()
        try:
            while not (sweep_dir.exists() and _complete(sweep_dir)):
                assert proc.poll() is None, (tmp / "killed.log").read_text()[-3000:]
                assert time.monotonic() - t0 < 240, "no run finished in 240 s"
                time.sleep(0.02)
        finally:
            os.killpg(proc.pid, signal.SIGKILL)  # the launcher and both workers
            proc.wait()
    t_end = time.monotonic() + 30
    while time.monotonic() < t_end:  # the workers are gone before anything is re-run
        try:
            os.killpg(proc.pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.05)
    killed = {d: _complete(sweep_dir).get(d) for d in _complete(sweep_dir)}
    for d in _run_dirs(sweep_dir):
        _check_whole(d)

    resumed = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    after_resume = _complete(sweep_dir)
    again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr[-3000:]
    return {
        "dir": sweep_dir,
        "killed": killed,
        "resumed": resumed.stdout + resumed.stderr,
        "after_resume": after_resume,
        "again": again.stdout + again.stderr,
        "after_again": _complete(sweep_dir),
    }


def test_killed_sweep_leaves_whole_files_and_resume_runs_only_the_rest(sweep):
    killed, after = sweep["killed"], sweep["after_resume"]
    n = len(SPACES) * len(PARTICLES) * 2
    assert 1 <= len(killed) < n, f"{len(killed)} of {n} runs finished before the kill"
    assert len(after) == n
    for d, stamp in killed.items():  # finished runs were not redone
        assert after[d] == stamp, d
    log = sweep["resumed"]
    assert log.count("skipped: complete results") == len(killed)
    assert log.count("outputs in ") == n - len(killed)
    for d in _run_dirs(sweep["dir"]):
        _check_whole(d)
        assert not list(d.glob(".*.tmp*")), "temporary files left behind"


def test_rerun_skips_every_finished_run(sweep):
    n = len(SPACES) * len(PARTICLES) * 2
    assert sweep["after_again"] == sweep["after_resume"]
    assert sweep["again"].count("skipped: complete results") == n
    assert "outputs in " not in sweep["again"]


def test_dataset_sweep_covers_every_sequence_and_config(sweep, dataset):
    runs = [json.loads((d / "metrics.json").read_text()) for d in _run_dirs(sweep["dir"])]
    got = sorted((m["sequence"], m["space"], m["particles"]) for m in runs)
    assert got == sorted(itertools.product(["abduction", "waving"], SPACES, PARTICLES))
    cores = len(os.sched_getaffinity(0))
    want_threads = max(1, cores // 2)
    if os.environ.get("OMP_NUM_THREADS", "1").isdigit():
        want_threads = min(want_threads, int(os.environ.get("OMP_NUM_THREADS", "1")))
    import eetorch

    for m in runs:
        assert m["threads"] == want_threads
        assert m["eetorch_version"] == eetorch.__version__
        assert m["config_hash"] == config_hash(m["config"])
        assert Path(m["sequence_path"]).parent == dataset.resolve()
        assert m["tags"]["split"] == {"abduction": "dev", "waving": "test"}[m["sequence"]]
    assert len({m["config_hash"] for m in runs}) == len(runs)
    multirun = (sweep["dir"] / "multirun.yaml").read_text()
    assert "JoblibLauncher" in multirun and "n_jobs: 2" in multirun


def test_report_over_the_sweep(sweep, tmp_path):
    """python -m eetorch.report: one row per (sequence, config), numbers from metrics.json."""
    import csv

    out = tmp_path / "report"
    r = run_python("-m", "eetorch.report", str(sweep["dir"]), "--out", str(out), env=_env(tmp_path))
    assert r.returncode == 0, r.stderr[-3000:]
    rows = list(csv.DictReader((out / "report.csv").open()))
    metrics = {}
    for d in _run_dirs(sweep["dir"]):
        m = json.loads((d / "metrics.json").read_text())
        metrics[(m["sequence"], m["space"], m["particles"])] = m
    assert sorted((r["sequence"], r["space"], int(r["particles"])) for r in rows) == sorted(metrics)
    for row in rows:
        m = metrics[(row["sequence"], row["space"], int(row["particles"]))]
        assert int(row["runs"]) == 1 and row["split"] == m["tags"]["split"]
        for key in ("mpjpe_mm", "mpjpe_2d_px", "jitter_mm_per_frame2", "seconds_per_frame"):
            assert float(row[f"{key}_mean"]) == pytest.approx(m[key], rel=1e-9), key
        assert float(row["lost_frames_mean"]) == m["lost_frames"]
        assert row["mpjpe_mm_std"] == ""  # one seed: no spread
    for f in ("report.md", "aggregate.csv", "index.html", "error_vs_particles.png"):
        assert (out / f).stat().st_size > 0, f


def test_submitit_local_runs_a_job(dataset, tmp_path):
    sweep_dir = tmp_path / "submitit"
    r = run_python(
        "-m",
        "eetorch.run",
        "-m",
        "hydra/launcher=slurm_local",
        f"sequence.path={dataset / 'waving'}",
        "space=ee",
        "particles=3",
        f"sequence.max_frames={FRAMES}",
        "outputs.video=false",
        "outputs.plots=false",
        "outputs.progress=false",
        f"hydra.sweep.dir={sweep_dir}",
        env=_env(tmp_path),
    )
    assert r.returncode == 0, r.stderr[-3000:]
    (run,) = _run_dirs(sweep_dir)
    m = json.loads((run / "metrics.json").read_text())
    assert m["sequence"] == "waving" and m["particles"] == 3 and m["threads"] == 1
    assert list((sweep_dir / ".submitit").glob("*/*_log.out")), "not run through submitit"


def test_dataset_root_needs_multirun(dataset, tmp_path):
    r = run_python("-m", "eetorch.run", f"dataset.root={dataset}", env=_env(tmp_path), timeout=120)
    assert r.returncode != 0 and "run with -m" in r.stderr


# ----------------------------------------------------------------------------- helpers


def _seq(root: Path, rel: str, **synth) -> Path:
    d = root / rel
    d.mkdir(parents=True)
    (d / "sequence.json").write_text("{}")
    if synth:
        (d / "synth.json").write_text(json.dumps(synth))
    return d


def test_find_sequences_order_filters_and_nesting(tmp_path):
    _seq(tmp_path, "b_320x240", split="dev")
    _seq(tmp_path, "a_640x480", split="test")
    _seq(tmp_path, "a_320x240", split="test")
    _seq(tmp_path, "subject1/walk", split="dev")
    _seq(tmp_path, ".hidden/x")
    (tmp_path / "not_a_sequence").mkdir()
    names = [p.relative_to(tmp_path).as_posix() for p in find_sequences(tmp_path)]
    assert names == ["a_320x240", "a_640x480", "b_320x240", "subject1/walk"]
    names = [
        p.relative_to(tmp_path).as_posix()
        for p in find_sequences(tmp_path, include=["b_*", "*_320x240"])
    ]
    assert names == ["b_320x240", "a_320x240"]  # pattern order, then path
    got = find_sequences(tmp_path, exclude="subject1/*", where={"split": "dev"})
    assert [p.name for p in got] == ["b_320x240"]
    got = find_sequences(tmp_path, where={"split": ["dev", "test"]})
    assert len(got) == 4
    assert find_sequences(tmp_path / "a_320x240") == [(tmp_path / "a_320x240").resolve()]
    with pytest.raises(FileNotFoundError, match="no sequence directory"):
        find_sequences(tmp_path, include="zzz*")
    with pytest.raises(FileNotFoundError, match="not a directory"):
        find_sequences(tmp_path / "missing")


def test_sequence_tags_merge_suite_synth_and_sequence_json(tmp_path):
    d = _seq(tmp_path, "waving_320x240", split="dev", motion="waving", seed=7, render_seconds=1.0)
    (tmp_path / "suite.json").write_text(
        json.dumps({"sequences": [{"name": "waving_320x240", "variant": "blur", "split": "x"}]})
    )
    (d / "sequence.json").write_text(json.dumps({"tags": {"subject": "s1"}}))
    tags = sequence_tags(d)
    assert tags == {"variant": "blur", "split": "dev", "motion": "waving", "subject": "s1"}
    # the mocap suite's layout: suite.json two levels up, entries matched by their path
    m = _seq(tmp_path, "mocap/test/walk", split="test")
    _seq(tmp_path, "mocap/dev/walk", split="dev")
    (tmp_path / "mocap" / "suite.json").write_text(
        json.dumps(
            {
                "sequences": [
                    {"path": "dev/walk", "name": "walk", "tag": "slow_on_spot"},
                    {"path": "test/walk", "name": "walk", "tag": "moving", "split": "x"},
                ]
            }
        )
    )
    assert sequence_tags(m) == {"tag": "moving", "split": "test"}
    got = find_sequences(tmp_path / "mocap", include="dev/*")
    assert got == [(tmp_path / "mocap" / "dev" / "walk").resolve()]


def test_sweep_values_parse_back_to_the_paths(tmp_path):
    """The resolver's output is a Hydra sweep whose values are exactly the directories."""
    odd = [_seq(tmp_path, "plain"), _seq(tmp_path, "with, comma"), _seq(tmp_path, "it's")]
    value = sweep_sequence_paths({"root": str(tmp_path)}, None)
    parser = OverridesParser.create()
    (ov,) = parser.parse_overrides([f"sequence.path={value}"])
    assert ov.is_sweep_override()
    # each job gets "key=<value>" back from the sweeper (BasicSweeper.split_arguments)
    jobs = parser.parse_overrides([f"sequence.path={v}" for v in ov.sweep_string_iterator()])
    assert sorted(j.value() for j in jobs) == sorted(str(p.resolve()) for p in odd)
    (ov,) = OverridesParser.create().parse_overrides(
        [f"sequence.path={sweep_sequence_paths({'root': None}, None)}"]
    )
    assert ov.value() is None  # no data set: sequence.path stays as composed


def _cfg(**kw):
    base = {
        "space": {"name": "ee"},
        "particles": 25,
        "seed": 0,
        "threads": None,
        "resume": True,
        "outputs": {"video": False, "plots": False, "progress": True},
        "dataset": {"root": None},
        "sequence": {"path": "/x"},
    }
    base.update(kw)
    return base


def test_config_hash_covers_results_not_bookkeeping():
    h = config_hash(_cfg())
    assert h == config_hash(dict(reversed(list(_cfg().items()))))  # key order
    assert h == config_hash(_cfg(threads=4, resume=False, dataset={"root": "/d"}))
    assert h == config_hash(_cfg(outputs={"video": False, "plots": False, "progress": False}))
    assert h == config_hash({**_cfg(), "hydra": {"runtime": {"output_dir": "/o"}}})
    assert h != config_hash(_cfg(particles=26))
    assert h != config_hash(_cfg(seed=1))
    assert h != config_hash(_cfg(outputs={"video": True, "plots": False, "progress": True}))
    assert h != config_hash(_cfg(space={"name": "ee", "damping": 1.0}))
    assert len(h) == 16 and int(h, 16) >= 0


def test_completed_run_needs_hash_files_and_no_error(tmp_path):
    outputs = {"video": False, "plots": True}
    m = {"config_hash": "abc", "error": None}
    assert completed_run(tmp_path, "abc", outputs) is None  # nothing there
    (tmp_path / "metrics.json").write_text(json.dumps(m))
    for f in ("poses.npz", "angles.npz"):
        (tmp_path / f).write_bytes(b"x")
    assert completed_run(tmp_path, "abc", outputs) is None  # trajectories.png missing
    (tmp_path / "trajectories.png").write_bytes(b"x")
    assert completed_run(tmp_path, "abc", outputs) == m
    assert completed_run(tmp_path, "abd", outputs) is None  # another config
    assert completed_run(tmp_path, "abc", {"video": True, "plots": True}) is None
    (tmp_path / "metrics.json").write_text(json.dumps({**m, "error": "diverged"}))
    assert completed_run(tmp_path, "abc", outputs) is None
    (tmp_path / "metrics.json").write_text('{"config_hash": "abc", "err')  # truncated
    assert completed_run(tmp_path, "abc", outputs) is None


def test_atomic_path_killed_mid_write_leaves_no_file(tmp_path):
    """A process SIGKILLed while writing through atomic_path leaves only a temporary file."""
    target = tmp_path / "metrics.json"
    code = (
        "import os, signal, sys\n"
        "from eetorch.sweep import atomic_path\n"
        "with atomic_path(sys.argv[1]) as tmp:\n"
        "    f = open(tmp, 'w'); f.write('{\"half\": '); f.flush()\n"
        "    os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    r = subprocess.run([sys.executable, "-c", code, str(target)], cwd=ROOT, timeout=60)
    assert r.returncode == -signal.SIGKILL
    assert not target.exists()
    (left,) = tmp_path.glob(".*.tmp*")
    assert left.read_text() == '{"half": '
    assert remove_temporaries(tmp_path) == [left] and not left.exists()

    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("new, half")
        raise RuntimeError
    assert target.read_text() == "old" and not list(tmp_path.glob(".*.tmp*"))
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".json" and tmp.parent == tmp_path
        tmp.write_text("new")
    umask = os.umask(0)
    os.umask(umask)
    assert target.read_text() == "new" and target.stat().st_mode & 0o777 == 0o666 & ~umask


def test_default_threads_per_launcher(monkeypatch):
    monkeypatch.delenv("SLURM_CPUS_PER_TASK", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    joblib = "hydra_plugins.hydra_joblib_launcher.joblib_launcher.JoblibLauncher"
    assert default_threads({"_target_": joblib, "n_jobs": 2}, cores=8) == 4
    assert default_threads({"_target_": joblib, "n_jobs": 3}, cores=8) == 2
    assert default_threads({"_target_": joblib, "n_jobs": 16}, cores=8) == 1
    assert default_threads({"_target_": joblib, "n_jobs": -1}, cores=8) == 1  # one per core
    assert default_threads({"_target_": joblib, "n_jobs": -5}, cores=8) == 2  # 4 workers
    assert default_threads({"_target_": joblib, "n_jobs": "${oc.env:N}"}, cores=8) == 1
    submitit = "hydra_plugins.hydra_submitit_launcher.submitit_launcher.LocalLauncher"
    assert default_threads({"_target_": submitit, "cpus_per_task": 3}, cores=8) == 3
    assert default_threads({"_target_": submitit, "cpus_per_task": None}, cores=8) == 1
    ray = "hydra_plugins.hydra_ray_launcher.ray_launcher.RayLauncher"
    assert default_threads({"_target_": ray, "ray": {"remote": {"num_cpus": 2}}}, cores=8) == 2
    basic = "hydra._internal.core_plugins.basic_launcher.BasicLauncher"
    assert default_threads({"_target_": basic}, cores=8) is None
    monkeypatch.setenv("OMP_NUM_THREADS", "2")
    assert default_threads({"_target_": joblib, "n_jobs": 1}, cores=8) == 2  # capped
    monkeypatch.setenv("SLURM_CPUS_PER_TASK", "6")
    monkeypatch.delenv("OMP_NUM_THREADS")
    assert default_threads({"_target_": submitit, "cpus_per_task": 3}, cores=8) == 6


@pytest.mark.parametrize(
    ("launcher", "target", "threads"),
    [
        ("parallel", "JoblibLauncher", 1),  # n_jobs=-1: a worker per core
        ("slurm", "SlurmLauncher", 2),
        ("slurm_local", "LocalLauncher", 1),
    ],
)
def test_launcher_configs_compose(launcher, target, threads, monkeypatch):
    """The shipped launcher configs compose onto their plugins (ray_cluster needs the Ray
    plugin, which is not installed in CI); the thread budget follows from each."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.run  # noqa: F401  (resolvers)

    monkeypatch.delenv("SLURM_CPUS_PER_TASK", raising=False)
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("run", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    lc = OmegaConf.to_container(cfg.hydra.launcher, resolve=False)
    assert lc["_target_"].endswith(target)
    assert default_threads(lc, cores=8) == threads
    if launcher == "slurm":
        assert lc["submitit_folder"] == "${hydra.sweep.dir}/.submitit/%j"
        assert lc["timeout_min"] > 0 and lc["mem_gb"] > 0


def test_prepare_job_checks_the_dataset_keys(tmp_path):
    cfg = _cfg(dataset={"root": str(tmp_path)}, sequence={"path": str(tmp_path / "a")})
    assert prepare_job(cfg, {"n_jobs": 1}, multirun=True)["threads"] >= 1
    assert prepare_job({**cfg, "threads": 3}, {"n_jobs": 1}, multirun=True)["threads"] == 3
    with pytest.raises(ValueError, match="run with -m"):
        prepare_job(cfg, None, multirun=False)
    with pytest.raises(ValueError, match="not under dataset.root"):
        prepare_job({**cfg, "sequence": {"path": "/elsewhere"}}, None, multirun=True)
