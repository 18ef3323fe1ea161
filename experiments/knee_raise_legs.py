"""Knee raises and marching counted on MediaPipe's own legs instead of the arm's swing.

The catalogue counts knee raises and marching on the forward swing of the arm opposite the
raised knee (the ten standard joints have no legs; :mod:`eetorch.catalogue`). MediaPipe Pose
does see the hips and knees: this counts (gaps filled linearly, as the counter does for a
bilateral exercise) the same sessions of the captured-exercise suite on
the hip's flexion read from its world landmarks (the thigh, hip to knee, against the trunk's
downward axis, shoulders' to hips' centre: no camera or vertical needed), with the catalogue
entry's own counter (``alternating``, its ``min_rom``), and prints the true count beside it::

    python experiments/knee_raise_legs.py data/exercises

The keypoints are MediaPipe's on the sequence's frames (cached, as the benchmark's ``mediapipe``
runs detect them). docs/exercise.md quotes the counts.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from eetorch.catalogue import get_exercise
from eetorch.data import load_sequence
from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS
from eetorch.detect.sequence import sequence_keypoints
from eetorch.exercise.repetitions import exercise_repetitions, fill_gaps

L = {n: i for i, n in enumerate(MEDIAPIPE_LANDMARKS)}


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def hip_flexion(world: np.ndarray) -> dict[str, np.ndarray]:
    """``{"l", "r"}`` hip flexion (degrees, ``(T,)``) from world landmarks ``(T, 33, 3)``."""
    hips = 0.5 * (world[:, L["left_hip"]] + world[:, L["right_hip"]])
    shoulders = 0.5 * (world[:, L["left_shoulder"]] + world[:, L["right_shoulder"]])
    down = _unit(hips - shoulders)
    out = {}
    for side, word in (("l", "left"), ("r", "right")):
        thigh = _unit(world[:, L[f"{word}_knee"]] - world[:, L[f"{word}_hip"]])
        out[side] = np.degrees(np.arccos(np.clip((thigh * down).sum(-1), -1.0, 1.0)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    a = ap.parse_args()
    info = json.loads((a.suite / "suite.json").read_text(encoding="utf-8"))
    print(
        "| split | session | true | counted on the legs | frames without a person | ranges (deg) |"
    )
    print("|---|---|---|---|---|---|")
    for s in info["sessions"]:
        if s["exercise"] not in ("knee_raise", "marching"):
            continue
        seq = load_sequence(a.suite / s["path"])
        kp = sequence_keypoints(seq, model_complexity=1)
        flex = hip_flexion(kp.landmarks_world)
        carrier = get_exercise(s["exercise"]).angle  # the counter's carrier keys, legs inside
        angles = {f"{side}_{carrier}": fill_gaps(flex[side]) for side in ("l", "r")}
        ex = dataclasses.replace(get_exercise(s["exercise"]), contralateral=False)
        reps = exercise_repetitions(angles, seq.fps, ex)
        seq.close()
        roms = ", ".join(f"{r.rom:.0f}" for r in reps.repetitions)
        lost = int((~kp.detected).sum())
        print(
            f"| {s['split']} | {s['name']} | {s['truth']['count']} | {reps.count} | {lost} | {roms} |"
        )


if __name__ == "__main__":
    main()
