"""The camera pitch the start finds, against the truth: from the trunk or from the floor.

For every sequence of a split of the mocap benchmark, the start of a plain video and of a live
session (:func:`eetorch.session.video.find_start` with the live command's configuration, the
sequence's true intrinsics as a calibration file) finds the camera pitch from the first frame
(as ``python -m eetorch.live`` does) and from the first 100 (as ``video=`` does), in three ways:
``trunk`` (the default: the placed trunk made upright), ``floor_true_height``
(``init_search.pitch_from=floor`` with the camera's true height given, ``camera.height``) and
``floor_1.2m`` (the floor with the default 1.2 m guess). Prints each sequence's errors and the
median and largest absolute error per way, with the sequences within 3 degrees
(docs/video.md, *The camera pitch from the floor*).

    python experiments/start_pitch.py [--split dev] [--frames 1,100]

Writes ``outputs/start_pitch/<split>.json``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import statistics
import sys
from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.live  # noqa: F401  (the config resolvers)
from eetorch.data import load_sequence
from eetorch.exercise.live import _init_config
from eetorch.likelihood import LikelihoodConfig
from eetorch.session.build import build_subject
from eetorch.session.video import find_start

sys.path.insert(0, str(Path(__file__).resolve().parent))
from live_upper_body import write_calibration  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WAYS = {
    "trunk": ("trunk", None),
    "floor_true_height": ("floor", "true"),
    "floor_1.2m": ("floor", 1.2),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="dev")
    ap.add_argument(
        "--frames", default="1,100", help="first frames the start reads, comma-separated"
    )
    args = ap.parse_args()
    ns = [int(x) for x in args.frames.split(",")]
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        cfg = OmegaConf.to_container(compose("exercise_live"), resolve=True)
    init0 = _init_config(cfg)
    out = ROOT / "outputs" / "start_pitch"
    rows = []
    for d in sorted((ROOT / "data" / "mocap" / args.split).iterdir()):
        seq = load_sequence(d)
        R = seq.camera.R.detach().double().numpy()
        true = float(np.degrees(np.arcsin(np.clip(R[2, 2], -1, 1))))
        height = float(seq.camera.center.detach().double().numpy()[2])
        cal = write_calibration(seq.camera.K.detach().double().numpy(), seq.image_size,
                                out / "calib" / f"{d.name}.yml")  # fmt: skip
        frames = [seq.frames[i] for i in range(min(max(ns), seq.num_frames))]
        row = {"name": d.name, "true_pitch_deg": true, "camera_height_m": height}
        for way, (src, h) in WAYS.items():
            for n in ns:
                init = dataclasses.replace(init0, pitch_frames=n, pitch_from=src)
                cam = {"file": str(cal), "height": height if h == "true" else float(h or 1.2)}
                found = find_start(frames[:n], cam, {}, init, lambda j: build_subject(cfg, j),
                                   likelihood=LikelihoodConfig(**dict(cfg["likelihood"])))  # fmt: skip
                row[f"{way}@{n}"] = found.pitch_deg - true
                row[f"{way}@{n}_source"] = found.details["pitch_source"]
        rows.append(row)
        errs = " ".join(f"{k} {v:+5.1f}" for k, v in row.items() if "@" in k and "_source" not in k)
        print(f"{d.name:30s} true {true:+5.1f} height {height:.2f} | {errs}", flush=True)
    for way in WAYS:
        for n in ns:
            e = [abs(r[f"{way}@{n}"]) for r in rows]
            print(f"{way}, {n} frames: median abs {statistics.median(e):.1f} deg, max {max(e):.1f}, "
                  f"within 3 deg {sum(x <= 3 for x in e)} of {len(e)}")  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{args.split}.json").write_text(json.dumps(rows, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
