"""The toe touches' error budget: why the fit's trunk forward bend reads short.

On the captured-exercise suite's toe touches (``python -m eetorch.synth --config-name
synth_exercises``) and their tracked runs (``python -m eetorch.exercise.benchmark SUITE --runs
DIR --track``), at each true repetition's peak (the capture's deepest bend) prints, in degrees:

- the trunk's forward inclination (``trunk_flexion``, eetorch.angles: the pelvis-thorax chord
  against the vertical, sagittal plane) of the capture, of MediaPipe alone (the bone term's
  target), of the online fit and of the session smoother;
- the fit's own split of that bend (the online fit): the root's pitch (the pelvis, i.e. the
  hips, in the upper-body model), the spine segments' flexion summed, and how many of them sit
  at their joint limit (within 0.5 deg of ``eetorch.body.skeleton``'s upper limit);
- the curve of the trunk: the top segment (thorax to neck) against the vertical, minus the
  chord's inclination (a straight trunk: near 0; a trunk bent in the spine: large);
- ``trunk_inclination`` (the chord against the vertical in any direction) minus
  ``trunk_flexion``, the angle's definition (0 where the bend is sagittal).

Several ``--runs`` directories compare settings (the same sessions)::

    python experiments/toe_touch_budget.py data/exercises --split dev \
        --runs outputs/exercise_capture outputs/exercise_capture_rootpitch \\
        --mediapipe outputs/exercise_capture

docs/notebook/trunk.md quotes it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from eetorch.angles import clinical_angles, trunk_inclination
from eetorch.body.skeleton import ball_joints
from eetorch.joints import STANDARD_JOINTS

_J = {n: i for i, n in enumerate(STANDARD_JOINTS)}


def _incl(v: np.ndarray) -> np.ndarray:
    """``(T, 3)`` vectors against the world's +z, degrees ``(T,)``."""
    return np.degrees(np.arctan2(np.linalg.norm(v[:, :2], axis=1), v[:, 2]))


def _spine_limits(dof_names: list[str]) -> dict[str, float]:
    """The spine's flexion upper limits (deg) by DOF name."""
    n = sum(1 for d in dof_names if d.startswith("spine_") and d.endswith("_flexion"))
    return {f"{b.name}_{a.name}": a.upper for b in ball_joints(n) for a in b.axes
            if b.name.startswith("spine_") and a.name == "flexion"}  # fmt: skip


def session_budget(seq: Path, run: Path, mediapipe: Path | None) -> dict[str, float]:
    """Means over the true repetitions' peaks of one session (see the module docstring)."""
    truth = json.loads((seq / "truth.json").read_text())
    peaks = [s["peak_frame"] for r in truth["repetitions"] for s in r["sides"]]
    true = np.load(seq / "joints3d.npz")["joints3d"]
    online = np.load(run / "poses_online.npz")["joints3d"]
    smooth = np.load(run / "poses.npz")["joints3d"]
    a = np.load(run / "angles.npz", allow_pickle=True)  # the online fit's angles
    theta, dofs = np.degrees(a["theta"]), [str(d) for d in a["dof_names"]]
    lim = _spine_limits(dofs)
    flex = [dofs.index(d) for d in lim]
    at_limit = (theta[:, flex] >= np.array(list(lim.values())) - 0.5).sum(1)
    out = {}
    for name, j in [("true", true), ("online", online), ("smoothed", smooth)] + (
        [("mediapipe", np.load(mediapipe / "poses.npz")["joints3d"])] if mediapipe else []
    ):
        tf = clinical_angles(j)["trunk_flexion"]
        out[name] = tf[peaks].mean()
        if name in ("true", "online"):
            chord = _incl(j[:, _J["thorax"]] - j[:, _J["pelvis"]])
            top = _incl(j[:, _J["neck"]] - j[:, _J["thorax"]])
            out[f"{name} curve"] = (top - chord)[peaks].mean()
            out[f"{name} incl-flex"] = (trunk_inclination(j) - tf)[peaks].mean()
    out["root pitch"] = theta[peaks, dofs.index("root_pitch")].mean()
    out["spine flexion"] = theta[np.ix_(peaks, flex)].sum(1).mean()
    out["spine at limit"] = at_limit[peaks].mean()
    out["spine limit"] = float(sum(lim.values()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("suite", type=Path)
    ap.add_argument("--runs", type=Path, nargs="+", required=True)
    ap.add_argument("--split", default="dev")
    ap.add_argument("--input", default="sequence", help="sequence | video")
    ap.add_argument(
        "--mediapipe",
        type=Path,
        default=None,
        help="runs directory of MediaPipe alone (default: each --runs)",
    )
    a = ap.parse_args()
    info = json.loads((a.suite / "suite.json").read_text())
    sessions = [s for s in info["sessions"]
                if s["split"] == a.split and s["exercise"].startswith("toe_touch")]  # fmt: skip
    for runs in a.runs:
        print(f"\n{runs} ({a.input}; means over the true peaks, degrees)")
        rows = []
        for s in sessions:
            run = runs / s["path"] / a.input / "tracking"
            if not (run / "poses_online.npz").is_file():
                print(f"  {s['name']}: no run")
                continue
            mp = (a.mediapipe or runs) / s["path"] / "mediapipe"
            b = session_budget(a.suite / s["path"], run, mp if mp.is_dir() else None)
            rows.append(b)
            print(f"  {s['name']}: " + ", ".join(f"{k} {v:.1f}" for k, v in b.items()))
        if rows:
            keys = rows[0].keys()
            print("  mean: " + ", ".join(f"{k} {np.mean([r[k] for r in rows]):.1f}" for k in keys))


if __name__ == "__main__":
    main()
