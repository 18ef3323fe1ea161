"""The counters' settings on the captured-exercise suite: counts and ranges of motion per setting.

Scores the sessions of one split of the captured-exercise suite (``python -m eetorch.synth
--config-name synth_exercises``) with catalogue fields overridden, over a grid of settings, for
every input the benchmark has (the counter on the captured joints, eetorch's runs from the
sequence and the video, MediaPipe alone's; ``python -m eetorch.exercise.benchmark SUITE --runs
DIR --track --video`` makes them). Poses are read once; only the analysis runs per setting. Tune
on ``--split dev``, then report the chosen setting on ``--split test`` (docs/exercise.md,
*What the benchmark finds, fixed*)::

    python experiments/exercise_counter.py data/exercises --runs outputs/exercise_capture \
        --split dev --exercise arm_circles \
        --grid arm_circles.min_rom=12,20 arm_circles.min_rom_fraction=0,0.5

One line per setting, method and input: sessions, counts exact, off by more than one, the
counted minus the true repetitions per session, repetition-sides within 10 deg (5 cm), ROM MAE.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np

from eetorch import catalogue
from eetorch.data import load_sequence
from eetorch.exercise.analysis import analyse, load_run, load_truth
from eetorch.exercise.benchmark import score_session


def _inputs(suite: Path, runs: Path | None, sessions: list[dict]) -> list[tuple]:
    """``(session, method, input, joints, theta, dof_names)`` of every run there is."""
    out = []
    for s in sessions:
        seq = load_sequence(suite / s["path"])
        gt = load_truth(seq)
        seq.close()
        out.append((s, "counter", "capture", gt["joints"], None, None))
        if runs is None:
            continue
        for inp in ("sequence", "video"):
            run = runs / s["path"] / inp / "tracking"
            if (run / "poses.npz").is_file():
                d = load_run(run)
                out.append((s, "eetorch", inp, d["joints"], d["theta"], d["dof_names"]))
        run = runs / s["path"] / "mediapipe"
        if (run / "poses.npz").is_file():
            out.append((s, "mediapipe", "sequence", load_run(run)["joints"], None, None))
    return out


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"true": True, "false": False}.get(text, text)


def _grid(specs: list[str]) -> list[dict[tuple[str, str], object]]:
    axes = []
    for spec in specs:
        key, _, values = spec.partition("=")
        name, _, field = key.partition(".")
        axes.append([((name, field), _value(v)) for v in values.split(",")])
    return [dict(c) for c in itertools.product(*axes)] or [{}]


def _line(setting: str, method: str, inp: str, rows: list[dict]) -> str:
    exact = sum(r["count"] == r["count_true"] for r in rows)
    far = sum(abs(r["count"] - r["count_true"]) > 1 for r in rows)
    diff = " ".join(f"{r['count'] - r['count_true']:+d}" for r in rows)
    m = [(x, r) for r in rows for x in r["sides"] if x["rom"] is not None]
    n = sum(len(r["sides"]) for r in rows)
    tol = [5.0 if r["unit"] == "cm" else 10.0 for _, r in m]
    err = [abs(x["rom"] - x["rom_true"]) for x, _ in m]
    within = sum(e <= t for e, t in zip(err, tol))
    mae = f"{np.mean(err):.1f}" if err else "n/a"
    return (
        f"| {setting} | {method} | {inp} | {len(rows)} | {exact} | {far} | {diff} | "
        f"{within} of {n} | {mae} |"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--runs", type=Path, default=None)
    ap.add_argument("--split", default="dev")
    ap.add_argument("--exercise", nargs="*", default=None, help="only these exercises")
    ap.add_argument("--grid", nargs="*", default=[], help="EXERCISE.FIELD=V1,V2,... (product)")
    ap.add_argument("--by-exercise", action="store_true", help="a line per exercise too")
    a = ap.parse_args()
    info = json.loads((a.suite / "suite.json").read_text(encoding="utf-8"))
    sessions = [s for s in info["sessions"] if s["split"] == a.split]
    if a.exercise:
        sessions = [s for s in sessions if s["exercise"] in a.exercise]
    data = _inputs(a.suite, a.runs, sessions)
    original = dict(catalogue.CATALOGUE)
    print("| setting | method | input | sessions | exact | off >1 | counted - true | "
          "ROM within | ROM MAE |\n|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    for setting in _grid(a.grid):
        for (name, field), v in setting.items():
            catalogue.CATALOGUE[name] = dataclasses.replace(catalogue.CATALOGUE[name], **{field: v})
        label = ", ".join(f"{n}.{f}={v}" for (n, f), v in setting.items()) or "as catalogued"
        rows: dict[tuple[str, str], list[dict]] = {}
        for s, method, inp, joints, theta, dofs in data:
            res = analyse(joints, float(s["fps"]), s["exercise"], None, theta, dofs)
            rows.setdefault((method, inp), []).append(score_session(s, res.reps, method, inp))
        for (method, inp), r in sorted(rows.items()):
            print(_line(label, method, inp, r))
            for e in sorted({x["exercise"] for x in r}) if a.by_exercise else ():
                print(_line(f"{label}: {e}", method, inp, [x for x in r if x["exercise"] == e]))
        catalogue.CATALOGUE.update(original)


if __name__ == "__main__":
    main()
