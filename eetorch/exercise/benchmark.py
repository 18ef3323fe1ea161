"""The exercise layer on the benchmark suite: ``python -m eetorch.exercise.benchmark SUITE [--runs DIR]``.

For every exercise sequence of a synthetic suite (``python -m eetorch.synth out=SUITE``) it
analyses the ground-truth poses (``joints3d.npz`` and ``angles.npz``) and checks the count
against the generator's own repetition count (:mod:`eetorch.synth.motions`, ``synth.json``);
with ``--runs DIR`` it also reads ``DIR/<exercise>/summary.json`` of tracked sessions
(``python -m eetorch.exercise sequence.path=SUITE/<exercise>_320x240 exercise=<exercise>
hydra.run.dir=DIR/<exercise>``) and tabulates count and range-of-motion errors against the
truth. Prints Markdown tables (the ones in ``docs/exercise.md``).
"""

from __future__ import annotations

import argparse
import inspect
import json
from pathlib import Path

import numpy as np

from eetorch.exercise.analysis import analyse, to_standard


def true_count(info: dict) -> int:
    """The generator's repetition count of a sequence (``synth.json``)."""
    from eetorch.synth.motions import EXERCISES

    name = info["motion"]
    n = info.get("motion_params", {}).get("repetitions")
    if n is None:
        n = inspect.signature(EXERCISES[name]).parameters["repetitions"].default
    return 2 * int(n) if name == "alternating_arm_raises" else int(n)  # raises per arm


def ground_truth_rows(suite: Path) -> list[dict]:
    rows = []
    for d in sorted(suite.glob("*_320x240")):
        if not (d / "synth.json").is_file():
            continue
        info = json.loads((d / "synth.json").read_text())
        name = info["motion"]
        with np.load(d / "joints3d.npz") as z:
            joints = to_standard(z["joints3d"], z["joint_names"])
        with np.load(d / "angles.npz") as z:
            theta, dof = z["theta"], [str(n) for n in z["dof_names"]]
        fps = json.loads((d / "sequence.json").read_text())["fps"]
        s = analyse(joints, fps, name, None, theta, dof)
        roms = [x for v in s.reps.side_roms().values() for x in v]
        rows.append(
            {
                "exercise": name,
                "true": true_count(info),
                "counted": s.reps.count,
                "carrier": ", ".join(s.exercise.carriers()),
                "peak": float(np.max([abs(r.peak_angle) for r in s.reps.repetitions]))
                if s.reps.count
                else float("nan"),
                "rom_mean": float(np.mean(roms)) if roms else float("nan"),
            }
        )
    return rows


def tracked_rows(runs: Path, names: list[str]) -> list[dict]:
    rows = []
    for name in names:
        f = runs / name / "summary.json"
        if not f.is_file():
            continue
        d = json.loads(f.read_text())
        t = d.get("truth") or {}
        errs = [r["rom_error"] for r in t.get("rows", []) if r["matched"]]
        rows.append(
            {
                "exercise": name,
                "true": t.get("true_count"),
                "counted": d["count"],
                "unmatched": t.get("unmatched"),
                "judged": len(t.get("rows", [])),
                "rom_err_mean": t.get("rom_abs_error_mean"),
                "rom_err_max": t.get("rom_abs_error_max"),
                "within10": sum(abs(e) <= 10 for e in errs),
                "mpjpe": (d.get("meta", {}).get("tracking_metrics") or {}).get("mpjpe_mm"),
            }
        )
    return rows


def _f(v, nd=1):
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m eetorch.exercise.benchmark")
    ap.add_argument("suite", help="a synthetic suite directory (python -m eetorch.synth)")
    ap.add_argument("--runs", default=None, help="directory of tracked sessions, one per exercise")
    a = ap.parse_args(argv)
    gt = ground_truth_rows(Path(a.suite))
    print("| exercise | carrier | true reps | counted | max peak (deg) | mean ROM (deg) |")
    print("|---|---|---|---|---|---|")
    for r in gt:
        print(
            f"| {r['exercise']} | {r['carrier']} | {r['true']} | {r['counted']} | "
            f"{_f(r['peak'])} | {_f(r['rom_mean'])} |"
        )
    if a.runs:
        tr = tracked_rows(Path(a.runs), [r["exercise"] for r in gt])
        print()
        print(
            "| exercise | true reps | counted | true reps unmatched (of sides) | ROM error mean | "
            "ROM error max | within 10 deg | MPJPE (mm) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for r in tr:
            print(
                f"| {r['exercise']} | {r['true']} | {r['counted']} | {r['unmatched']} of "
                f"{r['judged']} | {_f(r['rom_err_mean'])} | {_f(r['rom_err_max'])} | "
                f"{r['within10']} of {r['judged']} | {_f(r['mpjpe'], 0)} |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
