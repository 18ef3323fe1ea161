"""Knee raises and marching counted on MediaPipe's own legs instead of the arm's swing.

The measurement that led the catalogue (since 9a95d21) to count knee raises and marching on the
hip's flexion from the detector's legs (:func:`eetorch.angles.hip_flexion`) rather than on the
forward swing of the arm opposite the raised knee. MediaPipe Pose sees the hips and knees:
this counts (gaps filled linearly, as the counter does for a bilateral exercise) the same
sessions of the captured-exercise suite on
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

from eetorch.angles import hip_flexion
from eetorch.catalogue import get_exercise
from eetorch.data import load_sequence
from eetorch.detect.mediapipe import leg_points
from eetorch.detect.sequence import sequence_keypoints
from eetorch.exercise.repetitions import exercise_repetitions, fill_gaps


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
        flex = hip_flexion(*leg_points(kp.landmarks_world, kp.visibility, min_visibility=0.0))
        angles = {k: fill_gaps(v) for k, v in flex.items()}
        ex = dataclasses.replace(get_exercise(s["exercise"]), contralateral=False, fallback=None)
        reps = exercise_repetitions(angles, seq.fps, ex)
        seq.close()
        roms = ", ".join(f"{r.rom:.0f}" for r in reps.repetitions)
        lost = int((~kp.detected).sum())
        print(
            f"| {s['split']} | {s['name']} | {s['truth']['count']} | {reps.count} | {lost} | {roms} |"
        )


if __name__ == "__main__":
    main()
