"""How the hips' flexion is read for knee raises and marching: MediaPipe's 3-D, its 2-D, and the
2-D method's ceiling.

For the knee-raise and marching sessions of a split of the captured-exercise suite
(``python -m eetorch.synth --config-name synth_exercises video=true``), counts and measures the
repetitions (the catalogue's counter, the session's own ground-truth poses for the rest, so
that only the legs differ) on the hip flexion read

- ``3d``: from MediaPipe's world landmarks (:func:`eetorch.angles.hip_flexion`);
- ``2d``: from its 2-D landmarks, the thigh's foreshortening (:func:`eetorch.angles.hip_flexion_image`,
  what the exercise layer uses);
- ``ceiling``: the same 2-D reading of the capture's own hips and knees projected with the
  session's camera (what the method gives with a perfect detector);
- ``rays``: its 2-D on the rays of the session's camera, the knee at the thigh's length from the
  hip (:func:`eetorch.angles.hip_flexion_rays`), with the ground-truth trunk as the tracked one
  and its 3-D choosing the ray's point;
- ``rays_ceiling``: the same of the projected capture (its own 3-D choosing);

and prints per session the true and counted repetitions, the mean absolute range-of-motion
error and the median peak error, then the totals::

    python experiments/legs_reading.py data/exercises --split dev

With ``--runs RUNS`` (the benchmark's runs, ``python -m eetorch.exercise.benchmark ... --runs
RUNS --track [--video]``) it reads instead each tracked run (``sequence``, ``video``,
``mediapipe``) of those sessions both ways, its own joints and angles for the rest: ``image``
(:func:`eetorch.angles.hip_flexion_image`, what the analyses read) and ``rays`` (the run's
camera and tracked joints, :func:`eetorch.data.legs.read_leg_angles` given the joints)::

    python experiments/legs_reading.py data/exercises --split dev --runs outputs/exercise_capture

docs/exercise.md quotes the dev totals (the choice of the 2-D reading) and the ceiling.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from eetorch.angles import hip_flexion, hip_flexion_image, hip_flexion_rays
from eetorch.camera import camera_arrays, detection_rays
from eetorch.data import load_sequence
from eetorch.data.legs import LEGS_FILE
from eetorch.detect.mediapipe import leg_pixels, leg_points
from eetorch.detect.sequence import sequence_keypoints
from eetorch.exercise.analysis import analyse
from eetorch.exercise.benchmark import score_session, session_exercise


def readings(suite: Path, s: dict) -> tuple[dict[str, dict[str, np.ndarray]], np.ndarray]:
    """``({reading: legs' angles}, ground-truth joints)`` of session ``s``."""
    seq = load_sequence(suite / s["path"])
    try:
        kp = sequence_keypoints(seq, model_complexity=1)
        pts, seen = leg_points(kp.landmarks_world, kp.visibility)
        with np.load(suite / s["path"] / LEGS_FILE) as z:  # the capture's legs (the suite's)
            X = z["points"].astype(np.float64)
        cam = seq.camera.to(dtype=torch.float64)
        px = cam.project(torch.as_tensor(X.reshape(-1, 3))).numpy().reshape(len(X), 6, 2)
        _, R, t, _ = camera_arrays(cam)
        joints = np.asarray(seq.gt_joints, dtype=np.float64) @ R.T + t  # the camera's frame
        mp_px = leg_pixels(kp.landmarks_px)
        out = {
            "3d": hip_flexion(pts, seen),
            "2d": hip_flexion_image(mp_px, seen),
            "ceiling": hip_flexion_image(px),
            "rays": hip_flexion_rays(detection_rays(cam, mp_px), joints, pts, seen),
            "rays_ceiling": hip_flexion_rays(detection_rays(cam, px), joints, X),
        }
        return out, seq.gt_joints
    finally:
        seq.close()


def run_readings(runs: Path, s: dict) -> dict[str, tuple[dict, dict]]:
    """``{"<input> image" | "<input> rays": (the run's load_run dict, the legs' angles)}`` of
    session ``s``'s tracked runs."""
    from eetorch.data.legs import read_leg_angles
    from eetorch.exercise.analysis import load_run

    out = {}
    for inp in ("sequence", "video", "mediapipe"):
        run = runs / s["path"] / inp
        run = run / "tracking" if inp != "mediapipe" else run  # as the benchmark keeps them
        if not (run / "poses.npz").is_file():
            continue
        d = load_run(run)
        out[f"{inp} image"] = (d, read_leg_angles(run / LEGS_FILE))  # the analyses' reading
        out[f"{inp} rays"] = (d, read_leg_angles(run / LEGS_FILE, d["joints"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--split", default="dev")
    ap.add_argument("--runs", type=Path, default=None)
    a = ap.parse_args()
    info = json.loads((a.suite / "suite.json").read_text(encoding="utf-8"))
    totals: dict[str, dict[str, list]] = {}
    print("| session | reading | true | counted | ROM MAE (deg) | median peak error (deg) |")
    print("|---|---|---|---|---|---|")
    for s in info["sessions"]:
        if s["split"] != a.split or s["exercise"] not in ("knee_raise", "marching"):
            continue
        if a.runs is not None:
            runs = run_readings(a.runs, s)
        else:
            legs, joints = readings(a.suite, s)
            runs = {k: ({"joints": joints, "theta": None, "dof_names": None}, v)
                    for k, v in legs.items()}  # fmt: skip
        for name, (d, angles) in runs.items():
            res = analyse(d["joints"], float(s["fps"]), session_exercise(s), None, d["theta"],
                          d["dof_names"], legs=angles)  # fmt: skip
            r = score_session(s, res.reps, name, "sequence")
            rom = [abs(x["rom"] - x["rom_true"]) for x in r["sides"] if x.get("rom") is not None]
            pk = [x["peak"] - x["peak_true"] for x in r["sides"] if x.get("peak") is not None]
            t = totals.setdefault(name, {"exact": [], "rom": [], "peak": [], "within": []})
            t["exact"].append(r["count"] == r["count_true"])
            t["rom"] += rom
            t["peak"] += pk
            t["within"] += [e <= 10.0 for e in rom]
            print(f"| {s['name']} | {name} | {r['count_true']} | {r['count']} | "
                  f"{np.mean(rom) if rom else float('nan'):.1f} | "
                  f"{np.median(pk) if pk else float('nan'):+.1f} |")  # fmt: skip
    print()
    for name, t in totals.items():
        print(f"{name}: counts exact {sum(t['exact'])} of {len(t['exact'])}, "
              f"ROM MAE {np.mean(t['rom']):.1f} deg, within 10 deg {sum(t['within'])} of "
              f"{len(t['within'])}, median peak error {np.median(t['peak']):+.1f}")  # fmt: skip


if __name__ == "__main__":
    main()
