"""Speed of the tracker beside MediaPipe Pose on the same frames, measured side by side.

Absolute speeds differ several-fold between machines (and on a shared one from minute to
minute), so this states speed as a ratio to MediaPipe Pose run in the same process on the same
frames, in alternating rounds: per round, MediaPipe Pose (video mode, model_complexity 1) on
every frame, the paper's real-time filter (``+experiment=ee25``: no keypoints) on the same
frames, and the default (the configuration of ``conf/``: MediaPipe keypoints, latched root,
refinement; its frame time is its tracking plus MediaPipe's detection of that frame, measured
in the same round). Reported: median frames per second over rounds, and the ratios to
MediaPipe.

    python experiments/bench_vs_mediapipe.py [SEQUENCE_DIR] [--frames 100] [--rounds 3] [--threads 2]

Writes ``outputs/bench_vs_mediapipe.json``. Needs the ``keypoints`` extra.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from eetorch.data import load_sequence  # noqa: E402
from eetorch.detect.sequence import detect_keypoints  # noqa: E402
from eetorch.energy.keypoints import KeypointTerm  # noqa: E402
from eetorch.ik import IKConfig  # noqa: E402
from eetorch.inference.smc import FilterConfig, Tracker  # noqa: E402
from eetorch.likelihood import LikelihoodConfig  # noqa: E402
from eetorch.session.build import build_space, build_subject, keypoint_term  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def config(overrides: list[str]) -> dict:
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("run", overrides=overrides), resolve=False)


def tracker_fps(cfg: dict, seq, frames: list[np.ndarray], keypoints: KeypointTerm | None) -> float:
    """Frames per second of tracking (features + filter step) over ``frames[1:]``."""
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    space = build_space(dict(cfg["space"]), body, IKConfig(**dict(cfg["ik"])))
    tr = Tracker(
        space,
        body,
        seq.camera.to(dtype=body.dtype),
        theta0,
        seq.background,
        LikelihoodConfig(**dict(cfg["likelihood"])),
        int(cfg["particles"]),
        FilterConfig(**dict(cfg["filter"])),
        0,
        keypoints,
    )
    tr.start(frames[0])
    secs = [tr.step(f).seconds for f in frames[1:]]
    return 1.0 / float(np.mean(secs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("sequence", nargs="?", default=None, help="default: the embedded default")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench_vs_mediapipe.json")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    if args.sequence is None:
        from eetorch.synth.default import default_sequence

        args.sequence = str(default_sequence())
    seq = load_sequence(args.sequence)
    T = min(args.frames, seq.num_frames)
    frames = [np.asarray(seq.frames[i]) for i in range(T)]
    paper = config(["+experiment=ee25"])
    default = config([])
    rows: dict[str, list[float]] = {"mediapipe": [], "ee25_paper": [], "default": []}
    for r in range(args.rounds):
        t0 = time.perf_counter()
        kp = detect_keypoints(iter(frames))
        mp_fps = T / (time.perf_counter() - t0)
        rows["mediapipe"].append(mp_fps)
        rows["ee25_paper"].append(tracker_fps(paper, seq, frames, None))
        term = keypoint_term(dict(default["keypoints"]), kp, seq)
        track_fps = tracker_fps(default, seq, frames, term)
        rows["default"].append(1.0 / (1.0 / track_fps + 1.0 / mp_fps))
        print(
            f"round {r}: " + ", ".join(f"{k} {v[-1]:.1f} fps" for k, v in rows.items()), flush=True
        )
    med = {k: statistics.median(v) for k, v in rows.items()}
    out = {
        "sequence": str(args.sequence),
        "frames": T,
        "image_size": list(seq.image_size),
        "threads": args.threads,
        "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
        "load_average": list(os.getloadavg()),
        "fps_rounds": rows,
        "fps_median": med,
        "ratio_to_mediapipe": {k: med[k] / med["mediapipe"] for k in med},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1))
    print(
        json.dumps({"fps_median": med, "ratio_to_mediapipe": out["ratio_to_mediapipe"]}, indent=1)
    )


if __name__ == "__main__":
    main()
