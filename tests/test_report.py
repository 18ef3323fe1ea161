"""eetorch.report over real runs: rows, statistics against the runs' metrics.json, groups,
configuration labels, failed and older runs, plots and the HTML page.

The runs are real (``run_tracking`` in this process) on two tiny rendered sequences:
3 configurations (ee, ee with ``space.damping=1.0``, fp; 3 particles) x 2 sequences x 2
seeds, 3 tracked frames each.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import statistics
from pathlib import Path

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.run  # noqa: F401  (registers the config resolvers)
from eetorch.report import (
    load_runs,
    mean_std,
    pareto_front,
    per_frame_curves,
    write_report,
)
from eetorch.report import main as report_main
from eetorch.session.pipeline import run_tracking

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"ee": ["space=ee"], "ee_d1": ["space=ee", "space.damping=1.0"], "fp": ["space=fp"]}
SEEDS = (0, 1)


def _cfg(seq: Path, *overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose(
            "run",
            overrides=[
                f"sequence.path={seq}",
                "sequence.max_frames=3",
                "particles=3",
                "inference=smc",  # a study of the particle filter's spaces and particles
                "outputs.video=false",
                "outputs.plots=false",
                "outputs.progress=false",
                *overrides,
            ],
        )
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    """``<root>/runs/<config>_s<seed>_<sequence>/`` for every configuration, seed, sequence."""
    from eetorch.synth.suite import render_sequence

    tmp = tmp_path_factory.mktemp("report")
    seqs = []
    for i, (name, motion, split) in enumerate(
        [("raise", "shoulder_abduction", "dev"), ("wave", "waving", "test")]
    ):
        p = render_sequence(
            tmp / "data" / name, motion, frames=4, width=96, height=72, progress=False, seed=i
        )
        info = json.loads((p / "synth.json").read_text())
        (p / "synth.json").write_text(json.dumps({**info, "split": split}))
        seqs.append(p)
    for cname, ov in CONFIGS.items():
        for seed in SEEDS:
            for seq in seqs:
                run_tracking(
                    _cfg(seq, *ov, f"seed={seed}"), tmp / "runs" / f"{cname}_s{seed}_{seq.name}"
                )
    return tmp / "runs"


def _md_tables(md: str) -> list[list[dict[str, str]]]:
    """The Markdown tables of ``md``, each a list of ``{column title: cell}`` (the first one's
    keys in column order)."""
    tables, lines = [], md.splitlines() + [""]
    block: list[list[str]] = []
    for line in lines:
        if line.startswith("|"):
            block.append([c.strip() for c in line.strip().strip("|").split(" | ")])
            continue
        if block:
            head, _, *body = block
            tables.append([dict(zip(head, row)) for row in body] or [dict.fromkeys(head, "")])
            block = []
    return tables


def _metrics(d: Path) -> list[dict]:
    return [json.loads(f.read_text()) for f in sorted(d.glob("*/metrics.json"))]


def _key(m: dict) -> tuple:
    """(split, sequence, space, label): ee configs differ in space.damping, named by it."""
    label = f"space.damping={m['config']['space']['damping']:g}" if m["space"] == "ee" else ""
    return (m["tags"]["split"], Path(m["sequence_path"]).name, m["space"], label)


def test_rows_and_numbers_equal_the_runs_metrics(runs, tmp_path):
    out = tmp_path / "rep"
    assert report_main([str(runs), "--out", str(out)]) == 0  # the command line, in-process
    rows = list(csv.DictReader((out / "report.csv").open()))
    by_row: dict[tuple, list[dict]] = {}
    for m in _metrics(runs):
        by_row.setdefault(_key(m), []).append(m)
    got = sorted((r["split"], r["sequence"], r["space"], r["config"]) for r in rows)
    assert got == sorted(by_row)
    assert len(rows) == len(CONFIGS) * 2
    for row in rows:
        ms = by_row[(row["split"], row["sequence"], row["space"], row["config"])]
        assert int(row["runs"]) == len(SEEDS) and row["seeds"] == "0 1" and row["failed"] == "0"
        assert row["particles"] == "3"
        for key in (
            "mpjpe_mm",
            "mpjpe_2d_px",
            "angle_mae_deg",
            "elbow_flexion_mae_deg",
            "jitter_mm_per_frame2",
            "lost_frames",
            "seconds_per_frame",
            "mean_ess",
        ):
            vals = [m[key] for m in ms]
            assert float(row[f"{key}_mean"]) == pytest.approx(statistics.mean(vals), rel=1e-12)
            assert float(row[f"{key}_std"]) == pytest.approx(statistics.stdev(vals), rel=1e-9)
        if all(m.get("pa_mpjpe_mm") is not None for m in ms):
            pa = statistics.mean(m["pa_mpjpe_mm"] for m in ms)
            assert float(row["pa_mpjpe_mm_mean"]) == pytest.approx(pa, rel=1e-12)
        else:
            assert row["pa_mpjpe_mm_mean"] == ""

    agg = list(csv.DictReader((out / "aggregate.csv").open()))
    # per split and configuration, plus the pooled "all" split
    assert sorted((a["split"], a["space"], a["config"]) for a in agg) == sorted(
        {(s, k[2], k[3]) for k in by_row for s in (k[0], "all")}
    )
    for a in agg:
        cell = [r for r in rows if r["space"] == a["space"] and r["config"] == a["config"]]
        if a["split"] != "all":
            cell = [r for r in cell if r["split"] == a["split"]]
        means = [float(r["mpjpe_mm_mean"]) for r in cell]
        assert int(a["sequences"]) == len(cell)
        assert float(a["mpjpe_mm_mean"]) == pytest.approx(statistics.mean(means), rel=1e-12)
        angles = [float(r["angle_mae_deg_mean"]) for r in cell]
        assert float(a["angle_mae_deg_mean"]) == pytest.approx(statistics.mean(angles), rel=1e-12)
        if len(means) > 1:
            assert float(a["mpjpe_mm_std"]) == pytest.approx(statistics.stdev(means), rel=1e-9)
        else:
            assert a["mpjpe_mm_std"] == ""

    md = (out / "report.md").read_text()
    main_tables = md.split("## Arm joints")[0]  # the arm-joint tables repeat the rows
    assert main_tables.count("| dev | raise | ee | 3 | space.damping=1 | 2 |") == 1
    for table in _md_tables(main_tables):  # the angle columns right after the 2-D error
        head = list(table[0])
        i = head.index("2-D error (px)")
        assert head[i + 1 : i + 3] == ["angle error (°)", "elbow flexion error (°)"]
        assert all(re.fullmatch(r"\d+\.\d( ± \d+\.\d)?", r["angle error (°)"]) for r in table)
    page = (out / "index.html").read_text()
    images = re.findall(r'<img src="([^"]+)"', page)
    assert "error_vs_particles.png" in images and "error_vs_time.png" in images
    assert "angle_error_vs_particles.png" in images
    assert "<th>angle error (°)</th><th>elbow flexion error (°)</th>" in page
    assert "spf_vs_particles.png" in images
    assert {"per_frame/raise.png", "per_frame/wave.png"} <= set(images)
    for rel in images:  # relative links that resolve, real PNGs
        assert not Path(rel).is_absolute()
        assert (out / rel).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "<table>" in page and "http" not in page  # self-contained


def test_missing_metric_failed_run_groups_and_duplicates(runs, tmp_path):
    """pa_mpjpe_mm fills its column where runs have it; a failed run is counted, not averaged;
    --group-by takes tags and config keys; a run found twice counts once."""
    from eetorch.metrics import pa_mpjpe_per_frame

    work = tmp_path / "runs"
    shutil.copytree(runs, work)
    for d in work.iterdir():
        m = json.loads((d / "metrics.json").read_text())
        if m["space"] == "fp":  # like an older run: no PA-MPJPE
            m.pop("pa_mpjpe_mm", None)
        elif "pa_mpjpe_mm" not in m:  # what the pipeline will write: mean over frames 1..
            with np.load(d / "poses.npz") as z:
                est = z["joints3d"]
            with np.load(Path(m["sequence_path"]) / "joints3d.npz") as z:
                gt = z["joints3d"][: len(est)]
            m["pa_mpjpe_mm"] = float(np.nanmean(pa_mpjpe_per_frame(est, gt)[1:]))
        (d / "metrics.json").write_text(json.dumps(m))
    failed = work / "fp_s2_wave"
    shutil.copytree(work / "fp_s1_wave", failed)
    m = json.loads((failed / "metrics.json").read_text())
    (failed / "metrics.json").write_text(
        json.dumps({**m, "seed": 2, "error": "all weights -inf at frame 2", "mpjpe_mm": 1e9})
    )

    res = write_report([work, work / "ee_s0_raise"], tmp_path / "rep", group_by="none")
    assert res["group_by"] == [] and res["runs"] == len(CONFIGS) * 2 * len(SEEDS) + 1
    rows = {(r["sequence"], r["space"], r["config"]): r for r in res["rows"]}
    fp_wave = rows[("wave", "fp", "")]
    assert fp_wave["runs"] == 2 and fp_wave["failed"] == 1 and fp_wave["seeds"] == [0, 1]
    assert fp_wave["mpjpe_mm"]["mean"] < 1e6  # the failed run is not averaged in
    assert fp_wave["pa_mpjpe_mm"] == {"mean": None, "std": None, "n": 0}
    ee = rows[("raise", "ee", "space.damping=0.5")]
    pa = [
        json.loads((work / f"ee_s{s}_raise" / "metrics.json").read_text())["pa_mpjpe_mm"]
        for s in SEEDS
    ]
    assert ee["pa_mpjpe_mm"]["mean"] == pytest.approx(statistics.mean(pa), rel=1e-12)
    assert ee["runs"] == 2  # ee_s0_raise reached twice, counted once
    assert [f["error"] for f in res["failed"]] == ["all weights -inf at frame 2"]
    assert "Failed runs" in (tmp_path / "rep" / "report.md").read_text()
    csv_rows = list(csv.DictReader((tmp_path / "rep" / "report.csv").open()))
    assert "split" not in csv_rows[0]
    assert {r["pa_mpjpe_mm_mean"] == "" for r in csv_rows if r["space"] == "fp"} == {True}

    by_motion = load_runs([runs], group_by="motion,space.damping,no.such_key")
    groups = {(r.sequence, r.metrics["space"], r.group) for r in by_motion}
    assert ("raise", "ee", ("shoulder_abduction", "1.0", "")) in groups
    assert ("wave", "fp", ("waving", "0.5", "")) in groups
    assert len(groups) == 6


def test_helpers():
    assert mean_std([1.0, None, float("nan"), 3.0, "x"]) == (2.0, pytest.approx(2**0.5), 2)
    assert mean_std([5]) == (5.0, None, 1)
    assert mean_std([]) == (None, None, 0)
    pts = [(1.0, 10.0), (2.0, 5.0), (3.0, 7.0), (0.5, 20.0), (4.0, 1.0), (2.0, 4.0)]
    assert pareto_front(pts) == [3, 0, 5, 4]


def test_per_frame_curves_average_seeds(runs):
    rs = load_runs([runs])
    curves = per_frame_curves(rs)
    assert set(curves) == {"raise", "wave"}
    for r in rs:
        same = [
            q.metrics["per_frame_mpjpe_mm"]
            for q in rs
            if q.sequence == r.sequence and q.config_id == r.config_id
        ]
        np.testing.assert_allclose(curves[r.sequence][r.config_id], np.mean(same, axis=0))


def test_arm_joint_errors_tabulated_separately_against_a_plain_loop(tmp_path):
    # metrics.json of 2 sequences x 3 seeds with per-joint errors (one run lacks l_wrist)
    rng = np.random.default_rng(0)
    arm = [f"{s}_{j}" for j in ("shoulder", "elbow", "wrist") for s in ("l", "r")]
    written = []
    for seq in ("lab_cam01", "lab_cam02"):
        for seed in range(3):
            pj = {n: float(rng.uniform(20, 200)) for n in (*arm, "head", "neck")}
            if (seq, seed) == ("lab_cam02", 1):
                pj["l_wrist"] = None
            m = {"sequence": seq, "space": "ee", "particles": 5, "seed": seed, "mpjpe_mm": 1.0,
                 "per_joint_mpjpe_mm": pj, "config": {"space": {"name": "ee"}, "particles": 5}}  # fmt: skip
            d = tmp_path / "runs" / f"{seq}_s{seed}"
            d.mkdir(parents=True)
            (d / "metrics.json").write_text(json.dumps(m))
            written.append(m)
    out = tmp_path / "rep"
    write_report([tmp_path / "runs"], out, plots=False)
    rows = {r["sequence"]: r for r in csv.DictReader((out / "report.csv").open())}
    seq_means = {}
    for seq, row in rows.items():
        for n in arm:
            vals = []
            for m in written:
                v = m["per_joint_mpjpe_mm"][n]
                if m["sequence"] == seq and v is not None:
                    vals.append(v)
            seq_means[(seq, n)] = sum(vals) / len(vals)
            assert float(row[f"per_joint_mpjpe_mm.{n}_mean"]) == pytest.approx(seq_means[(seq, n)])
            assert int(row[f"per_joint_mpjpe_mm.{n}_n"]) == len(vals)
    assert rows["lab_cam02"]["per_joint_mpjpe_mm.l_wrist_n"] == "2"
    (agg,) = list(csv.DictReader((out / "aggregate.csv").open()))
    for n in arm:
        want = (seq_means[("lab_cam01", n)] + seq_means[("lab_cam02", n)]) / 2
        assert float(agg[f"per_joint_mpjpe_mm.{n}_mean"]) == pytest.approx(want)
    md = (out / "report.md").read_text()
    assert "## Arm joints, aggregate over sequences" in md and "## Arm joints, per sequence" in md
    head_line = next(line for line in md.splitlines() if "l_shoulder (mm)" in line)
    assert "r_wrist (mm)" in head_line and "head" not in head_line
    assert f"{seq_means[('lab_cam01', 'r_elbow')]:.1f} ± " in md
    assert "Arm joints" in (out / "index.html").read_text()
    data = json.loads((out / "report.json").read_text())
    assert data["aggregate"][0]["per_joint_mpjpe_mm.r_wrist"]["n"] == 2


def test_older_runs_get_their_angle_errors_recomputed_or_na(runs, tmp_path):
    """A metrics.json without the angle keys: recomputed from poses.npz and the sequence's
    ground truth where both are there (equal to what the run wrote), n/a where not."""
    work = tmp_path / "runs"
    shutil.copytree(runs, work)
    dropped = ("angle_mae_deg", "elbow_flexion_mae_deg", "angle_mae_per_angle_deg", "pa_mpjpe_mm")
    written = {}
    for name in ("ee_s0_raise", "ee_s1_raise", "fp_s0_wave", "fp_s1_wave"):
        m = json.loads((work / name / "metrics.json").read_text())
        written[name] = {k: m.pop(k) for k in dropped}
        assert written[name]["angle_mae_deg"] is not None
        (work / name / "metrics.json").write_text(json.dumps(m))
    for name in ("fp_s0_wave", "fp_s1_wave"):
        (work / name / "poses.npz").unlink()  # nothing to recompute from

    res = write_report([work], tmp_path / "rep")
    assert res["recomputed"] == 2
    rows = {(r["sequence"], r["space"], r["config"]): r for r in res["rows"]}
    ee = rows[("raise", "ee", "space.damping=0.5")]
    for key in ("angle_mae_deg", "elbow_flexion_mae_deg", "pa_mpjpe_mm"):
        want = [written[f"ee_s{s}_raise"][key] for s in SEEDS]
        assert ee[key]["mean"] == pytest.approx(statistics.mean(want), rel=1e-9)
        assert ee[key]["std"] == pytest.approx(statistics.stdev(want), rel=1e-6)
    (run,) = load_runs([work / "ee_s0_raise"])
    assert run.recomputed
    per = written["ee_s0_raise"]["angle_mae_per_angle_deg"]
    assert run.metrics["angle_mae_per_angle_deg"] == pytest.approx(per, rel=1e-9)
    fp = rows[("wave", "fp", "")]
    assert fp["angle_mae_deg"] == {"mean": None, "std": None, "n": 0}
    assert fp["mpjpe_mm"]["n"] == 2  # the keys the runs have still count

    md = (tmp_path / "rep" / "report.md").read_text()
    assert "2 older runs: missing error keys (the clinical angles) recomputed" in md
    (per_sequence,) = _md_tables(md.split("## Per sequence")[1].split("##")[0])
    cells = {(r["sequence"], r["space"]): r for r in per_sequence if r["config"] == ""}
    assert cells[("wave", "fp")]["angle error (°)"] == "n/a"
    assert cells[("wave", "fp")]["elbow flexion error (°)"] == "n/a"
    assert cells[("raise", "fp")]["angle error (°)"] != "n/a"
    csv_rows = list(csv.DictReader((tmp_path / "rep" / "report.csv").open()))
    fp_csv = next(r for r in csv_rows if (r["sequence"], r["space"]) == ("wave", "fp"))
    assert fp_csv["angle_mae_deg_mean"] == "" and fp_csv["angle_mae_deg_n"] == "0"
    for name in ("ee_s0_raise", "fp_s0_wave"):  # the report writes nothing back
        assert "angle_mae_deg" not in json.loads((work / name / "metrics.json").read_text())


def test_a_minimal_old_metrics_json_loads_with_na(tmp_path, capsys):
    """The format's minimal metrics.json (no config, no sequence_path, no angle keys)."""
    d = tmp_path / "runs" / "old"
    d.mkdir(parents=True)
    m = {"sequence": "arm_raise", "space": "ee", "particles": 25, "seed": 0, "num_frames": 3,
         "seconds_per_frame": 0.03, "mpjpe_mm": 52.3, "per_frame_mpjpe_mm": [0.0, 50.0, 54.6],
         "mpjpe_2d_px": 3.4, "lost_frames": 0}  # fmt: skip
    (d / "metrics.json").write_text(json.dumps(m))
    res = write_report([tmp_path / "runs"], tmp_path / "rep", plots=False)
    (row,) = res["rows"]
    assert row["mpjpe_mm"]["mean"] == 52.3 and row["angle_mae_deg"]["n"] == 0
    assert res["recomputed"] == 0
    assert "1 older runs without the clinical-angle errors" in capsys.readouterr().err
    (table, *_) = _md_tables((tmp_path / "rep" / "report.md").read_text())
    assert table[0]["3-D error (mm)"] == "52.3"
    assert table[0]["angle error (°)"] == table[0]["elbow flexion error (°)"] == "n/a"


def _rescore_script():
    from helpers import load_experiment

    return load_experiment("rescore")


def test_rescore_script_restores_the_error_keys_in_place(runs, tmp_path, capsys):
    """experiments/rescore.py on a folder of runs: the error keys come back as the runs wrote
    them, the other keys are kept; a run without poses.npz is named and left alone."""
    work = tmp_path / "runs"
    for name in ("ee_s0_raise", "fp_s1_wave", "fp_s0_wave"):
        shutil.copytree(runs / name, work / name)
    before = {d.name: json.loads((d / "metrics.json").read_text()) for d in work.iterdir()}
    old = {}
    for name, m in before.items():  # an older run: no angle keys, an error key edited
        old[name] = {k: v for k, v in m.items() if "angle" not in k and k != "pa_mpjpe_mm"}
        old[name]["mpjpe_mm"] = -1.0
        old[name]["note"] = "kept"
        (work / name / "metrics.json").write_text(json.dumps(old[name]))
    (work / "fp_s0_wave" / "poses.npz").unlink()

    assert _rescore_script().main([str(work)]) == 2
    out, err = capsys.readouterr()
    assert "fp_s0_wave" in err and "poses.npz" in err and "fp_s0_wave" not in out
    assert json.loads((work / "fp_s0_wave" / "metrics.json").read_text()) == old["fp_s0_wave"]
    for name in ("ee_s0_raise", "fp_s1_wave"):
        m = json.loads((work / name / "metrics.json").read_text())
        assert m["note"] == "kept" and m["config"] == before[name]["config"]
        assert set(m) == set(before[name]) | {"note"}
        for k in ("mpjpe_mm", "pa_mpjpe_mm", "angle_mae_deg", "elbow_flexion_mae_deg"):
            assert m[k] == pytest.approx(before[name][k], rel=1e-9)
        assert m["angle_mae_per_angle_deg"] == pytest.approx(
            before[name]["angle_mae_per_angle_deg"], rel=1e-9
        )
    assert not [p.name for p in work.rglob(".*")]  # no temporary files left
