"""Speed of the online fit beside MediaPipe Pose alone, on the same frames, in one process.

Per round and image size: MediaPipe Pose (video mode, model complexity 1) detects every frame
(its per-frame time is what a user of MediaPipe alone pays), then the online fit tracks the
same frames from those detections (its per-frame tracking time, detection excluded: what the
live pipeline has to hide behind the detector), then the session smoother runs on the result.
Rounds alternate the two, medians over rounds of the per-round median per frame. The machine's
load average is printed with the numbers (the development VM is shared).

    python experiments/bench_fit.py data/mocap/dev/cmu_14_12_natural_on_spot --frames 100 --rounds 5
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import eetorch.run  # noqa: E402, F401
from eetorch.data import load_sequence  # noqa: E402
from eetorch.data.resize import resize_keypoints  # noqa: E402
from eetorch.detect.sequence import detect_keypoints  # noqa: E402
from eetorch.inference.online import run_online  # noqa: E402
from eetorch.session import pipeline as pl  # noqa: E402

CONF = Path(__file__).resolve().parents[1] / "conf"


def config(overrides) -> dict:
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        c = compose("run", overrides=list(overrides))
    c = OmegaConf.to_container(c, resolve=False)
    c.pop("hydra", None)
    return OmegaConf.to_container(OmegaConf.create(c), resolve=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", type=Path)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--sizes", default="320x240,640x480")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("overrides", nargs="*", default=[])
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    cfg = config(a.overrides)
    seq = load_sequence(a.sequence)
    T = min(a.frames, seq.num_frames)
    frames = [seq.frames[t] for t in range(T)]
    body, theta0, _ = pl.build_subject(cfg, seq.initial_joints)
    results = {}
    for size in a.sizes.split(","):
        w, h = (int(v) for v in size.split("x"))
        factor = w / seq.image_size[0]
        imgs = [cv2.resize(f, (w, h), interpolation=cv2.INTER_AREA) for f in frames]
        camera = seq.camera.scaled(factor).to(dtype=body.dtype)
        mp, fit, smooth = [], [], []
        for _ in range(a.rounds):
            t0 = time.perf_counter()
            kp = detect_keypoints(iter(imgs))
            mp.append((time.perf_counter() - t0) / T)
            kp_full = resize_keypoints(kp, 1.0 / factor)  # placed in the sequence's own pixels
            term = pl.keypoint_term(dict(cfg["keypoints"], world_weight=1.0), kp_full, seq)
            term = replace(term, uv=(term.uv + 0.5) * factor - 0.5)
            engine = pl.build_fit(cfg, body, camera, theta0, None, term, seq.initial_joints)
            res = run_online(engine, iter(imgs), T, body)
            fit.append(float(np.median(res.frame_seconds[1:])))
            _, secs = pl.run_smoother({**cfg, "smoother": config(["smoother=sequence"])["smoother"]},
                                      body, camera, res, term, engine)  # fmt: skip
            smooth.append(secs / T)
        r = {
            "mediapipe_ms": 1000 * statistics.median(mp),
            "fit_tracking_ms": 1000 * statistics.median(fit),
            "smoother_ms_per_frame": 1000 * statistics.median(smooth),
        }
        r["fit_over_mediapipe"] = r["fit_tracking_ms"] / r["mediapipe_ms"]
        r["load_average"] = os.getloadavg()
        results[size] = r
        print(size, json.dumps({k: (round(v, 2) if isinstance(v, float) else v) for k, v in r.items()}),
              flush=True)  # fmt: skip
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(json.dumps({"sequence": str(a.sequence), "frames": T, "rounds": a.rounds,
                                     "threads": a.threads, "results": results}, indent=1))  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
