"""The exercise layer on the benchmark suite: ``python -m eetorch.exercise.benchmark SUITE [--runs DIR]``.

For every exercise sequence of a synthetic suite (``python -m eetorch.synth out=SUITE``) it
analyses the ground-truth poses (``joints3d.npz`` and ``angles.npz``) and checks the count
against the generator's own repetition count (:mod:`eetorch.synth.motions`, ``synth.json``);
with ``--runs DIR`` it also reads ``DIR/<exercise>/summary.json`` of tracked sessions
(``python -m eetorch.exercise sequence.path=SUITE/<exercise>_320x240 exercise=<exercise>
hydra.run.dir=DIR/<exercise>``) and tabulates count and range-of-motion errors against the
truth. Prints Markdown tables (the ones in ``docs/exercise.md``). A sequence that is not an
exercise (the suite's BVH clip) is skipped with one log line. Bad input (a suite that does not
exist or holds no exercise sequence, a malformed ``synth.json``, ``sequence.json`` or
``summary.json``) is one line ``eetorch.exercise.benchmark: error: ...`` and exit status 2
(:mod:`eetorch.cli`; ``--verbose``: the traceback).
"""

from __future__ import annotations

import argparse
import inspect
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.cli import existing_dir, run_command
from eetorch.errors import InputError
from eetorch.exercise.analysis import analyse, load_truth

log = logging.getLogger("eetorch.exercise.benchmark")


def true_count(info: dict) -> int:
    """The generator's repetition count of a sequence (``synth.json``)."""
    from eetorch.synth.motions import EXERCISES

    name = info["motion"]
    n = info.get("motion_params", {}).get("repetitions")
    if n is None:
        n = inspect.signature(EXERCISES[name]).parameters["repetitions"].default
    return 2 * int(n) if name == "alternating_arm_raises" else int(n)  # raises per arm


def _json_object(path: Path) -> dict[str, Any]:
    """A JSON file holding an object; :class:`~eetorch.errors.InputError` naming it otherwise."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot be read as JSON ({err})") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: must hold a JSON object, got {type(d).__name__}")
    return d


def exercise_sequences(suite: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The exercise sequences of a suite at 320x240 with their ``synth.json``.

    Every other sequence (the BVH clip, one not written by :mod:`eetorch.synth`) is skipped
    with one log line.

    Raises:
        InputError: ``suite`` is not a directory, a ``synth.json`` is malformed, or the suite
            has no exercise sequence.
    """
    from eetorch.catalogue import CATALOGUE

    existing_dir(suite, "a synthetic suite: python -m eetorch.synth out=SUITE")
    found, skipped = [], 0
    for d in sorted(p for p in suite.glob("*_320x240") if p.is_dir()):
        info = _json_object(d / "synth.json") if (d / "synth.json").is_file() else None
        why = None
        if info is None:
            why = "no synth.json (not rendered by python -m eetorch.synth)"
        elif info.get("motion") not in CATALOGUE:
            why = f"not an exercise (synth.json motion: {json.dumps(info.get('motion'))})"
        if why:
            log.info("skipping %s: %s", d, why)
            skipped += 1
        else:
            found.append((d, info))
    if not found:
        others = f" ({skipped} other sequences skipped)" if skipped else ""
        raise InputError(
            f"{suite}: no exercise sequence *_320x240{others}; a suite is rendered by "
            "python -m eetorch.synth out=SUITE"
        )
    return found


def ground_truth_rows(suite: Path) -> list[dict]:
    """Per exercise sequence of ``suite``: the analysis of its ground truth (see the module)."""
    from eetorch.data import load_sequence

    rows = []
    for d, info in exercise_sequences(suite):
        name = info["motion"]
        seq = load_sequence(d)
        gt = load_truth(seq)
        seq.close()
        if gt is None:
            raise InputError(f"{d}: no ground truth (joints3d.npz)")
        s = analyse(gt["joints"], seq.fps, name, None, gt["theta"], gt["dof_names"])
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
    """Per exercise: its tracked session ``runs/<exercise>/summary.json``, where there is one."""
    existing_dir(runs, "--runs: tracked sessions, one per exercise")
    rows = []
    for name in names:
        f = runs / name / "summary.json"
        if not f.is_file():
            continue
        d = _json_object(f)
        if not isinstance(d.get("count"), int):
            raise InputError(f"{f}: no repetition count (is this an exercise summary.json?)")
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


def _tables(a: argparse.Namespace) -> int:
    gt = ground_truth_rows(Path(a.suite))
    tr = tracked_rows(Path(a.runs), [r["exercise"] for r in gt]) if a.runs else None
    print("| exercise | carrier | true reps | counted | max peak (deg) | mean ROM (deg) |")
    print("|---|---|---|---|---|---|")
    for r in gt:
        print(
            f"| {r['exercise']} | {r['carrier']} | {r['true']} | {r['counted']} | "
            f"{_f(r['peak'])} | {_f(r['rom_mean'])} |"
        )
    if tr is not None:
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


def main(argv: list[str] | None = None) -> int:
    """``python -m eetorch.exercise.benchmark SUITE [--runs DIR] [--verbose]``; the exit status."""
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    ap = argparse.ArgumentParser(prog="python -m eetorch.exercise.benchmark")
    ap.add_argument("suite", help="a synthetic suite directory (python -m eetorch.synth)")
    ap.add_argument("--runs", default=None, help="directory of tracked sessions, one per exercise")
    return run_command("eetorch.exercise.benchmark", ap, _tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
