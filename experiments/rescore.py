"""Recompute the error keys of finished runs' ``metrics.json`` in place.

    python experiments/rescore.py RUN_DIR [RUN_DIR ...]

A ``RUN_DIR`` is a run directory or any folder of runs (a multirun folder: every
``metrics.json`` under it, as ``python -m eetorch.report`` finds them). For each run, every
key of :func:`eetorch.metrics.error_metrics` (3-D, PA-MPJPE, 2-D, per-joint and pelvis-aligned
errors, the depth split, lost frames, jitter and the clinical-angle errors
``angle_mae_deg``, ``elbow_flexion_mae_deg``, ``angle_mae_per_angle_deg``) is recomputed
from the run's ``poses.npz`` and the ground truth and camera of the sequence at its
``sequence_path`` (:func:`eetorch.report.recompute_errors`), exactly as a run computes them;
every other key is kept. ``metrics.json`` is replaced atomically (a temporary file renamed
over it). Useful for runs written before a metric existed.

A run that cannot be rescored (no ``poses.npz``, its sequence gone or unreadable) is named on
stderr with the reason and left as it was; the exit status is then 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from eetorch.metrics import to_jsonable
from eetorch.report import CANNOT_RECOMPUTE, find_runs, recompute_errors
from eetorch.sweep import atomic_path


def rescore(run_dir: str | Path) -> dict[str, Any]:
    """Recompute the error keys of one run's ``metrics.json``, write it back atomically and
    return it."""
    path = Path(run_dir) / "metrics.json"
    metrics = json.loads(path.read_text(encoding="utf-8"))
    metrics.update(recompute_errors(run_dir, metrics))
    text = json.dumps(to_jsonable(metrics), indent=2, allow_nan=False)  # fails before I/O
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return metrics


def _fmt(x: Any, spec: str = ".1f") -> str:
    return "n/a" if x is None else format(x, spec)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("dirs", nargs="+", type=Path, help="run directories or folders of runs")
    args = p.parse_args(argv)
    status = 0
    for base in args.dirs:
        try:
            runs = find_runs([base])
        except FileNotFoundError as err:
            print(f"rescore: error: {err}", file=sys.stderr)
            status = 2
            continue
        if not runs:
            print(f"rescore: error: no metrics.json under {base}", file=sys.stderr)
            status = 2
        for d in runs:
            try:
                m = rescore(d)
            except CANNOT_RECOMPUTE as err:
                print(f"rescore: error: {d}: {err}", file=sys.stderr)
                status = 2
                continue
            print(
                f"{d}: mpjpe {_fmt(m['mpjpe_mm'])} mm, pa {_fmt(m.get('pa_mpjpe_mm'))} mm, "
                f"2-D {_fmt(m['mpjpe_2d_px'], '.2f')} px, angles {_fmt(m['angle_mae_deg'])} deg "
                f"(elbow flexion {_fmt(m['elbow_flexion_mae_deg'])} deg)"
            )
    return status


if __name__ == "__main__":
    sys.exit(main())
