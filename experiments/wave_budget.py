"""How much of a wave each method keeps: the waving sessions of the captured-exercise suite.

For every ``waving`` session of the suite (HDM05's arm scene; its counted side from the suite),
the elbow's flexion (:func:`eetorch.angles.clinical_angles`) of the capture, of the online fit
(``poses_online.npz``), of the smoothed fit (``poses.npz``) and of MediaPipe alone, and of each
its spread (5th to 95th percentile) and its wave: the standard deviation of the flexion minus its
0.6 s moving average (what a 2 Hz wave adds to the arm's slower motion)::

    python experiments/wave_budget.py data/exercises --runs outputs/exercise_capture_markers

``RUNS/<split>/<name>/sequence/tracking`` and ``RUNS/<split>/<name>/mediapipe`` as
``python -m eetorch.exercise.benchmark --track`` writes them. docs/exercise.md quotes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from eetorch.angles import clinical_angles
from eetorch.data import load_sequence
from eetorch.joints import to_standard


def spread(y: np.ndarray) -> float:
    y = y[np.isfinite(y)]
    return float(np.percentile(y, 95) - np.percentile(y, 5)) if y.size else float("nan")


def wave(y: np.ndarray, fps: float, window_s: float = 0.6) -> float:
    """The standard deviation of ``y`` minus its centred moving average of ``window_s``."""
    k = max(1, int(round(window_s * fps)))
    m = np.convolve(np.nan_to_num(y), np.ones(k) / k, mode="same")
    return float(np.nanstd((y - m)[k:-k]))


def elbow(path: Path, side: str) -> np.ndarray:
    with np.load(path) as z:
        j = to_standard(z["joints3d"], z["joint_names"])
    return clinical_angles(j)[f"{side}_elbow_flexion"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--runs", type=Path, required=True)
    a = ap.parse_args()
    info = json.loads((a.suite / "suite.json").read_text(encoding="utf-8"))
    print("| session | method | spread (deg) | wave (deg) |")
    print("|---|---|---|---|")
    for s in info["sessions"]:
        if s["exercise"] != "waving":
            continue
        side, fps = s.get("side") or "r", float(s["fps"])
        seq = load_sequence(a.suite / s["path"])
        curves = {"capture": clinical_angles(seq.gt_joints)[f"{side}_elbow_flexion"]}
        seq.close()
        run = a.runs / s["path"]
        for name, f in (("online", "sequence/tracking/poses_online.npz"),
                        ("smoothed", "sequence/tracking/poses.npz"),
                        ("mediapipe", "mediapipe/poses.npz")):  # fmt: skip
            if (run / f).is_file():
                curves[name] = elbow(run / f, side)
        for name, y in curves.items():
            print(f"| {s['name']} | {name} | {spread(y):.0f} | {wave(y, fps):.1f} |")


if __name__ == "__main__":
    main()
