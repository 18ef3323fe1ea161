"""The exercise benchmark played as a user's videos: counts and ranges of motion from ``video=``.

Every exercise render of a suite (``python -m eetorch.synth out=outputs/exsynth ...``) is written
as a plain mp4 and analysed as a patient's recording would be, with ``python -m eetorch.exercise
video=... exercise=<e>`` (no sequence directory: the camera assumed, the start found by
MediaPipe, the session smoother); the tracked session is then scored against the render's
ground truth as ``python -m eetorch.exercise.benchmark`` scores a known-start run (each
repetition and side matched in time, the range of motion tracked minus true). Variants are
overrides given to every run, e.g. ``init_search.start_posture=relaxed`` (the renders start
upright with the arms hanging at the sides, elbows 12 deg, shoulders 8 deg: the relaxed
posture's defaults, so this is its best case).

    python experiments/exercise_video.py outputs/exsynth --out outputs/exercise/video [overrides ...]

Prints one row per exercise and the totals; writes ``<out>/rows.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def write_mp4(seq, path: Path) -> Path:
    """All of the sequence's frames as a plain mp4 (OpenCV mp4v)."""
    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = seq.image_size
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), seq.fps, (w, h))
    for i in range(seq.num_frames):
        wr.write(cv2.cvtColor(seq.frames[i], cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "exercise" / "video")
    ap.add_argument("--rerun", action="store_true", help="track again where a run exists")
    a, overrides = ap.parse_known_args()
    from eetorch.catalogue import get_exercise
    from eetorch.data import load_sequence
    from eetorch.exercise.analysis import analyse, load_run, load_truth, match_truth

    suite = json.loads((a.suite / "suite.json").read_text())
    rows = []
    for entry in suite["sequences"]:
        d, name = a.suite / entry["name"], entry["motion"]
        seq = load_sequence(d)
        mp4 = write_mp4(seq, a.out / "videos" / f"{d.name}.mp4")
        run = a.out / name
        if a.rerun or not (run / "summary.json").is_file():
            cmd = [sys.executable, "-m", "eetorch.exercise", f"video={mp4}", f"exercise={name}",
                   f"hydra.run.dir={run}", "report.stills=0", *overrides]  # fmt: skip
            env = dict(os.environ, OMP_NUM_THREADS="1")
            r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
            (a.out / f"{name}.log").write_text(r.stdout + r.stderr)
            if r.returncode != 0:
                print(f"{name}: failed ({r.returncode}), see {a.out / f'{name}.log'}")
                continue
        res = load_run(run / "tracking")
        ex = get_exercise(name)
        session = analyse(res["joints"], seq.fps, ex, None, res["theta"], res["dof_names"])
        gt = load_truth(seq, res["joints"].shape[0])
        truth = analyse(gt["joints"], seq.fps, ex, session.prescription, gt["theta"],
                        gt["dof_names"])  # fmt: skip
        m = match_truth(session, truth)
        errs = [x["rom_error"] for x in m["rows"] if x["matched"]]
        rows.append({
            "exercise": name, "true": m["true_count"], "counted": m["count"],
            "unmatched": m["unmatched"], "judged": len(m["rows"]),
            "rom_err_mean": m["rom_abs_error_mean"], "rom_err_max": m["rom_abs_error_max"],
            "within10": int(sum(abs(e) <= 10 for e in errs)),
            "posture": (res["metrics"].get("init") or {}).get("posture"),
        })  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "rows.json").write_text(json.dumps({"rows": rows, "overrides": overrides}, indent=1))

    def f(v):
        return "n/a" if v is None or not np.isfinite(v) else f"{v:.1f}"

    print("| exercise | true reps | counted | unmatched (of sides) | ROM error mean | ROM error max "
          "| within 10 deg | start posture |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['exercise']} | {r['true']} | {r['counted']} | {r['unmatched']} of "
              f"{r['judged']} | {f(r['rom_err_mean'])} | {f(r['rom_err_max'])} | "
              f"{r['within10']} of {r['judged']} | {r['posture']} |")  # fmt: skip
    exact = sum(r["true"] == r["counted"] for r in rows)
    within = sum(r["within10"] for r in rows)
    judged = sum(r["judged"] for r in rows)
    print(f"\ncounts exact on {exact} of {len(rows)}; {within} of {judged} repetition-sides "
          "within 10 deg")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
