"""The sit-to-stand on real motion capture: the CMU stool clips rendered whole and counted.

The benchmark's three sit-to-stand clips (``cmu_14_27``: a high stool; ``cmu_14_31``,
``cmu_14_32``: a low stepstool) are rendered whole (from 0.5 s, at natural speed, 25 fps) by the
motion-capture suite's renderer (``eetorch.synth.mocap_suite``), then analysed with
``python -m eetorch.exercise exercise=sit_to_stand`` twice: from the sequence (the known start,
the calibrated camera) and as a user's video (``video=<mp4>``: the camera assumed, the start
found by MediaPipe); beside them MediaPipe Pose alone on the same frames (its 3-D placed in the
sequence's world with one scale from frame 0's true depth, ``experiments/mediapipe_baseline.py``,
the same knowledge the sequence's run has). Each session is scored against the same exercise analysed on the true
joints: the stands counted and true, the rise (seated to standing) and peak errors of the
matched stands, and the tracked pelvis height against the truth over all frames (mean error,
correlation; for a video after removing the mean offset, since its floor is assumed).

    python experiments/sit_to_stand.py [--out outputs/sit_to_stand] [--rerun]

Needs ``../shared/data/bvh`` (the clips). Prints a markdown table; writes ``<out>/rows.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
from exercise_video import write_mp4  # noqa: E402
from mediapipe_baseline import run_sequence  # noqa: E402

CLIPS = {"cmu_14_27": 17.0, "cmu_14_31": 16.8, "cmu_14_32": 19.4}
"""Clip -> the seconds rendered (from 0.5 s: the clips' first frame jumps)."""


def render(out: Path) -> dict[str, Path]:
    """Render every clip of :data:`CLIPS` into ``out/<clip>_sit_to_stand`` (kept if there)."""
    from eetorch.synth.mocap_suite import (
        MocapVariant,
        _sub_seed,
        find_bvh_dir,
        render_mocap_sequence,
    )

    bvh, dirs = find_bvh_dir("auto"), {}
    for clip, seconds in CLIPS.items():
        name = f"{clip}_sit_to_stand"
        d = out / name
        if not (d / "sequence.json").is_file():
            v = MocapVariant(name=name, split="eval", clip=clip, tag="natural_on_spot",
                             seconds=seconds, start=0.5, seed=_sub_seed(0, name))  # fmt: skip
            render_mocap_sequence(d, v, bvh, overwrite=True)
        dirs[clip] = d
    return dirs


def exercise(args: list[str], run: Path, rerun: bool) -> bool:
    """``python -m eetorch.exercise exercise=sit_to_stand <args>`` into ``run`` (kept if done)."""
    if not rerun and (run / "summary.json").is_file():
        return True
    cmd = [sys.executable, "-m", "eetorch.exercise", "exercise=sit_to_stand", *args,
           f"hydra.run.dir={run}", "report.stills=0"]  # fmt: skip
    r = subprocess.run(cmd, cwd=ROOT, env=dict(os.environ, OMP_NUM_THREADS="1"),
                       capture_output=True, text=True)  # fmt: skip
    run.mkdir(parents=True, exist_ok=True)
    (run / "command.log").write_text(r.stdout + r.stderr)
    if r.returncode != 0:
        print(f"{run}: failed ({r.returncode}), see {run / 'command.log'}")
    return r.returncode == 0


def score(seq, run: Path, video: bool) -> dict:
    """The session of ``run`` (an exercise run, or MediaPipe's ``poses.npz``) against the truth
    of ``seq``."""
    from eetorch.exercise.analysis import analyse, load_run, load_truth, match_truth, to_standard

    if (run / "tracking").is_dir():
        res = load_run(run / "tracking")
        joints, extra = res["joints"], (res["theta"], res["dof_names"])
    else:  # MediaPipe alone: its placed joints, no model angles
        p = np.load(run / "poses.npz")
        joints, extra = to_standard(p["joints3d"], p["joint_names"]), (None, None)
    s = analyse(joints, seq.fps, "sit_to_stand", None, *extra)
    gt = load_truth(seq, joints.shape[0])
    truth = analyse(gt["joints"], seq.fps, "sit_to_stand", s.prescription)
    m = match_truth(s, truth)
    z, zt = s.angles["pelvis_height"], truth.angles["pelvis_height"]
    ok = np.isfinite(z) & np.isfinite(zt)
    off = float(np.mean(z[ok] - zt[ok])) if video else 0.0
    return {
        "counted": m["count"],
        "true": m["true_count"],
        "unmatched": m["unmatched"],
        "rise_err": [x["rom_error"] for x in m["rows"] if x["matched"]],
        "peak_err": [x["peak_error"] for x in m["rows"] if x["matched"]],
        "height_mae_cm": float(np.mean(np.abs(z[ok] - zt[ok] - off))),
        "height_offset_cm": off,
        "height_corr": float(np.corrcoef(z[ok], zt[ok])[0, 1]),
        "true_rise": [round(r.rom, 1) for r in truth.reps.repetitions],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "sit_to_stand")
    ap.add_argument("--rerun", action="store_true", help="analyse again where a run exists")
    a = ap.parse_args()
    from eetorch.data import load_sequence

    rows = []
    for clip, d in render(a.out / "data").items():
        seq = load_sequence(d)
        mp4 = write_mp4(seq, a.out / "videos" / f"{d.name}.mp4")
        for how, args in (("known start", [f"sequence.path={d}"]), ("video", [f"video={mp4}"])):
            run = a.out / ("runs" if how == "known start" else "video") / clip
            if exercise(args, run, a.rerun):
                rows.append({"clip": clip, "input": how, **score(seq, run, how == "video")})
        mp = a.out / "mediapipe"
        if a.rerun or not (mp / d.name / "poses.npz").is_file():
            run_sequence(d, mp)
        rows.append({"clip": clip, "input": "MediaPipe alone", **score(seq, mp / d.name, False)})
    (a.out / "rows.json").write_text(json.dumps(rows, indent=1))

    def f(v):
        return ", ".join(f"{x:+.1f}" for x in v) or "n/a"

    print("| clip | input | stands counted / true | true rises (cm) | rise error (cm) | "
          "peak error (cm) | pelvis height error (cm) | correlation |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        off = f" (offset {r['height_offset_cm']:+.1f} removed)" if r["input"] == "video" else ""
        print(
            f"| {r['clip']} | {r['input']} | {r['counted']} / {r['true']} | "
            f"{', '.join(f'{x:.0f}' for x in r['true_rise'])} | {f(r['rise_err'])} | "
            f"{f(r['peak_err'])} | {r['height_mae_cm']:.1f}{off} | {r['height_corr']:.2f} |"
        )
    exact = sum(r["counted"] == r["true"] for r in rows)
    print(f"\ncounts exact on {exact} of {len(rows)} sessions")
    return 0


if __name__ == "__main__":
    sys.exit(main())
