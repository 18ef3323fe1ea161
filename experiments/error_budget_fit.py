"""Where the online fit's error comes from: the detector's 2-D, its 3-D, the fit, the smoother.

For every sequence (with ground truth), the online fit of the given configuration runs on

- ``fit``: MediaPipe's evidence as the tracker sees it (the configuration as given);
- ``oracle_2d``: the detections replaced by the true joints' projections (MediaPipe's 3-D kept);
- ``oracle_3d``: MediaPipe's 3-D bone directions replaced by the true ones (its 2-D kept);
- ``oracle_root``: the latched root replaced by the true pelvis;
- ``oracle_all``: all three (the fit's own floor: its solver, prior and body model);
- ``smoothed``: ``fit`` followed by the session smoother;

with MediaPipe alone (its placed 3-D, scaled once by frame 0's true depth) beside it. Each row:
MPJPE, PA-MPJPE, the mean clinical-angle error and the elbow flexion error (frames 1..).

    python experiments/error_budget_fit.py data/mocap/dev/* --frames 100 --out outputs/error_budget/fit_dev [overrides ...]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import eetorch.run  # noqa: E402, F401  (the config resolvers)
from eetorch.data import load_sequence  # noqa: E402
from eetorch.detect.sequence import sequence_keypoints  # noqa: E402
from eetorch.inference.online import run_online  # noqa: E402
from eetorch.joints import STANDARD_JOINTS  # noqa: E402
from eetorch.metrics import (  # noqa: E402
    angle_errors_per_frame,
    angle_mae,
    error_metrics,
    project_points,  # noqa: E402
)
from eetorch.session import pipeline as pl  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"
ROWS = ("mediapipe", "fit", "oracle_2d", "oracle_3d", "oracle_root", "oracle_all", "smoothed")


def scores(est: np.ndarray, gt: np.ndarray, camera) -> dict:
    m = error_metrics(est, gt, camera)
    return {
        "mpjpe": m["mpjpe_mm"],
        "pa": m["pa_mpjpe_mm"],
        "px": m["mpjpe_2d_px"],
        "angle": m["angle_mae_deg"],
        "elbow": m["elbow_flexion_mae_deg"],
    }


def budget(path: Path, cfg: dict, frames: int, rows=ROWS) -> dict:
    seq = load_sequence(path)
    T = min(seq.num_frames, frames)
    gt = seq.gt_joints[:T]
    body, theta0, _ = pl.build_subject(cfg, seq.initial_joints)
    camera = seq.camera.to(dtype=body.dtype)
    kcfg = dict(cfg["keypoints"], world_weight=1.0)
    kp = pl.build_keypoints(kcfg, seq, T)
    out: dict = {"sequence": seq.name, "frames": T}
    raw = sequence_keypoints(seq, num_frames=T)
    mp = raw.placed(seq.camera, seq.initial_joints).joints3d
    mp = mp.copy()
    mp[0] = seq.initial_joints
    out["mediapipe"] = scores(mp, gt, seq.camera)
    p = STANDARD_JOINTS.index("pelvis")
    true_uv = project_points(seq.camera, gt)
    true_rel = gt - gt[:, p : p + 1]
    variants = {
        "fit": kp,
        "oracle_2d": replace(kp, uv=true_uv, confidence=np.ones(true_uv.shape[:2])),
        "oracle_3d": replace(kp, world=true_rel),
        "oracle_root": replace(kp, root=gt[:, p].copy()),
        "oracle_all": replace(
            kp,
            uv=true_uv,
            confidence=np.ones(true_uv.shape[:2]),
            world=true_rel,
            root=gt[:, p].copy(),
        ),
    }
    frames_ = [seq.frames[t] for t in range(T)]
    for name, k in variants.items():
        if name not in rows:
            continue
        engine = pl.build_fit(cfg, body, camera, theta0, None, k, seq.initial_joints)
        res = run_online(engine, iter(frames_), T, body)
        est = res.joints.copy()
        est[0] = seq.initial_joints
        out[name] = scores(est, gt, seq.camera)
        if name == "fit":
            smoothed, secs = pl.run_smoother({**cfg, "smoother": dict(cfg["smoother"])}, body,
                                             camera, res, kp, engine)  # fmt: skip
            th = torch.as_tensor(smoothed, dtype=body.dtype)
            with torch.no_grad():
                js = body.points(th)[:, body.standard_index].double().numpy()
            js[0] = seq.initial_joints
            out["smoothed"] = scores(js, gt, seq.camera)
            out["smoother_seconds"] = secs
            out["fit_angles"] = angle_mae(angle_errors_per_frame(est, gt))[
                "angle_mae_per_angle_deg"
            ]
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequences", nargs="+", type=Path)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--out", type=Path, default=Path("outputs/error_budget/fit"))
    ap.add_argument("--rows", default=",".join(ROWS), help="comma-separated rows to run")
    ap.add_argument("overrides", nargs="*", default=[])
    a, extra = ap.parse_known_args(argv)
    torch.set_num_threads(1)
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        c = compose("run", overrides=["inference=fit", "smoother=sequence", *a.overrides, *extra])
    c = OmegaConf.to_container(c, resolve=False)
    c.pop("hydra", None)
    cfg = OmegaConf.to_container(OmegaConf.create(c), resolve=True)
    a.out.mkdir(parents=True, exist_ok=True)
    names = [n for n in ROWS if n in a.rows.split(",") or n == "mediapipe"]
    if "smoothed" in names and "fit" not in names:
        names.insert(1, "fit")
    rows = []
    for path in a.sequences:
        r = budget(path, cfg, a.frames, names)
        rows.append(r)
        print(r["sequence"], {k: (round(r[k]["mpjpe"]), round(r[k]["angle"], 1)) for k in names},
              flush=True)  # fmt: skip
    keys = ("mpjpe", "pa", "angle", "elbow")
    print("| row | " + " | ".join(keys) + " |\n|---|" + "---|" * len(keys))
    for name in names:
        vals = [np.mean([r[name][k] for r in rows]) for k in keys]
        print(f"| {name} | " + " | ".join(f"{v:.1f}" for v in vals) + " |")
    (a.out / "budget.json").write_text(
        json.dumps({"rows": rows, "overrides": a.overrides}, indent=1)
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
