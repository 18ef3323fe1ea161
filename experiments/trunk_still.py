"""The trunk's reading during arm exercises: does the trunk swing with the arms?

On the captured-exercise suite (``python -m eetorch.synth --config-name synth_exercises``) and
its tracked runs (``python -m eetorch.exercise.benchmark SUITE --runs DIR --track [--video]``),
for the sessions of arm exercises (arm circles and jumping jacks by default) compares the
trunk's inclination read by each method with the captured one, per session: the mean absolute
error of the trunk's forward and sideways inclination (``trunk_flexion``,
``trunk_lateral_flexion``, degrees, eetorch.angles) and their range over the session (the
5th to 95th percentile), captured against read, and the correlation of the forward
inclination with the mean shoulder abduction, read and captured (a trunk that follows the
arms)::

    python experiments/trunk_still.py data/exercises --runs outputs/exercise_capture --split test
    python experiments/trunk_still.py SYNTH --runs RUNS --synthetic \
        --exercise shoulder_abduction shoulder_flexion elbow_flexion

Methods: eetorch from the sequence (known start) and from the plain video, MediaPipe alone
(placed with the sequence's camera). docs/results.md quotes the medians over sessions.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from eetorch.angles import clinical_angles
from eetorch.data import load_sequence
from eetorch.exercise.analysis import load_run, load_truth

ANGLES = ("trunk_flexion", "trunk_lateral_flexion")


def _spread(y: np.ndarray) -> float:
    y = y[np.isfinite(y)]
    return float(np.percentile(y, 95) - np.percentile(y, 5)) if y.size else float("nan")


def _figures(read: dict, true: dict) -> dict[str, float]:
    out = {}
    for a in ANGLES:
        e = np.abs(read[a] - true[a])
        out[f"{a} MAE"] = float(np.nanmean(e))
        out[f"{a} range"] = _spread(read[a])
        out[f"{a} range true"] = _spread(true[a])
    for key, src in (("corr arms", read), ("corr arms true", true)):
        arms = 0.5 * (src["l_shoulder_abduction"] + src["r_shoulder_abduction"])
        ok = np.isfinite(arms) & np.isfinite(src["trunk_flexion"])
        out[key] = float(np.corrcoef(arms[ok], src["trunk_flexion"][ok])[0, 1])
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--runs", type=Path, required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--exercise", nargs="*", default=["arm_circles", "jumping_jacks"])
    ap.add_argument(
        "--synthetic",
        action="store_true",
        help="SUITE is a synthetic suite (python -m eetorch.synth), its runs RUNS/<exercise>/"
        "{sequence,video}/tracking; the truth the render's own angles (the trunk held still)",
    )
    a = ap.parse_args()
    sessions = []
    if a.synthetic:
        for d in sorted(a.suite.glob("*_320x240")):
            name = json.loads((d / "synth.json").read_text(encoding="utf-8"))["motion"]
            if name in a.exercise:
                sessions.append({"name": name, "path": d.name, "runs": a.runs / name})
    else:
        info = json.loads((a.suite / "suite.json").read_text(encoding="utf-8"))
        sessions = [
            {**s, "runs": a.runs / s["path"]}
            for s in info["sessions"]
            if s["split"] == a.split and s["exercise"] in a.exercise
        ]
    rows: dict[str, list[dict[str, float]]] = {}
    for s in sessions:
        seq = load_sequence(a.suite / s["path"])
        gt = load_truth(seq)
        seq.close()
        true = clinical_angles(gt["joints"], gt.get("theta"), gt.get("dof_names"))
        runs = {
            "eetorch sequence": s["runs"] / "sequence" / "tracking",
            "eetorch video": s["runs"] / "video" / "tracking",
            "mediapipe": s["runs"] / "mediapipe",
        }
        for method, run in runs.items():
            if not (run / "poses.npz").is_file():
                continue
            d = load_run(run)
            read = clinical_angles(d["joints"], d["theta"], d["dof_names"])
            n = min(len(read["trunk_flexion"]), len(true["trunk_flexion"]))
            f = _figures({k: v[:n] for k, v in read.items()}, {k: v[:n] for k, v in true.items()})
            rows.setdefault(method, []).append(f)
            print(s["name"], method, {k: round(v, 1) for k, v in f.items()})
    keys = [f"{x} {y}" for x in ANGLES for y in ("MAE", "range", "range true")] + [
        "corr arms",
        "corr arms true",
    ]
    print("\n| method | sessions | " + " | ".join(keys) + " |")
    print("|---|---|" + "---|" * len(keys))
    for method, r in rows.items():
        med = [f"{np.nanmedian([x[k] for x in r]):.1f}" for k in keys]
        print(f"| {method} | {len(r)} | " + " | ".join(med) + " |")


if __name__ == "__main__":
    main()
