"""Time the synthetic-benchmark renderer on a standing person (17 primitives).

Run: ``python experiments/bench_render.py [--frames 50] [--out outputs/bench_render.json]``.
Prints the median milliseconds per frame at 320x240 and 640x480 and writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from eetorch.camera import Camera
from eetorch.synth import (
    capsules_from_skeleton,
    default_materials,
    make_background,
    render_frame,
)

POINTS = {  # a person standing at the origin, facing -y (towards the camera)
    "pelvis": (0.0, 0.0, 0.95),
    "spine": (0.0, 0.0, 1.08),
    "chest": (0.0, 0.0, 1.33),
    "thorax": (0.0, 0.0, 1.42),
    "neck": (0.0, 0.0, 1.55),
    "head": (0.0, -0.01, 1.68),
    "l_shoulder": (0.18, 0.0, 1.42),
    "r_shoulder": (-0.18, 0.0, 1.42),
    "l_elbow": (0.22, 0.0, 1.14),
    "r_elbow": (-0.22, 0.0, 1.14),
    "l_wrist": (0.24, -0.02, 0.89),
    "r_wrist": (-0.24, -0.02, 0.89),
    "l_hand": (0.245, -0.03, 0.81),
    "r_hand": (-0.245, -0.03, 0.81),
    "l_hip": (0.09, 0.0, 0.95),
    "r_hip": (-0.09, 0.0, 0.95),
    "l_knee": (0.1, -0.01, 0.51),
    "r_knee": (-0.1, -0.01, 0.51),
    "l_ankle": (0.1, 0.0, 0.08),
    "r_ankle": (-0.1, 0.0, 0.08),
    "l_toe": (0.11, -0.15, 0.035),
    "r_toe": (-0.11, -0.15, 0.035),
}
SEGMENTS = [
    ("spine", "chest", 0.135, "torso"),
    ("l_shoulder", "r_shoulder", 0.06, "shoulders"),
    ("l_hip", "r_hip", 0.1, "pelvis"),
    ("thorax", "neck", 0.05, "neck"),
]
for side in ("l", "r"):
    SEGMENTS += [
        (f"{side}_shoulder", f"{side}_elbow", 0.05, f"{side}_upper_arm"),
        (f"{side}_elbow", f"{side}_wrist", 0.04, f"{side}_forearm"),
        (f"{side}_wrist", f"{side}_hand", 0.035, f"{side}_hand"),
        (f"{side}_hip", f"{side}_knee", 0.075, f"{side}_thigh"),
        (f"{side}_knee", f"{side}_ankle", 0.055, f"{side}_shin"),
        (f"{side}_ankle", f"{side}_toe", 0.04, f"{side}_foot"),
    ]
HEAD_ROT = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # x fwd = -y
ELLIPSOIDS = [(POINTS["head"], HEAD_ROT, (0.1, 0.08, 0.115), "head")]


def standing_person():
    """The benchmark's standing person as a Body3D."""
    return capsules_from_skeleton(POINTS, SEGMENTS, ELLIPSOIDS)


def default_camera(width: int) -> Camera:
    """The sequence-format example camera (3 m in front, 1.2 m high) at ``width`` pixels."""
    cam = Camera.from_arrays(
        [[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]],
        [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
        [0.0, 1.2, 3.0],
        image_size=(320, 240),
    )
    return cam if width == 320 else cam.scaled(width / 320)


def bench(width: int, frames: int, seed: int = 0) -> float:
    """Median ms per rendered frame (noise included) at ``width x 3/4 width``."""
    cam = default_camera(width)
    w, h = cam.image_size
    bg = make_background(w, h, seed)
    mats = default_materials(seed)
    rng = np.random.default_rng(seed)
    body = standing_person()
    render_frame(body, cam, bg, mats, rng)  # warm-up (ray grid cache)
    times = []
    for _ in range(frames):
        t0 = time.perf_counter()
        render_frame(body, cam, bg, mats, rng, noise_sigma=2.0)
        times.append(time.perf_counter() - t0)
    return 1000.0 * float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_render.json"))
    args = ap.parse_args()
    body = standing_person()
    res = {
        "primitives": body.num_primitives,
        "frames": args.frames,
        "ms_per_frame_320x240": bench(320, args.frames),
        "ms_per_frame_640x480": bench(640, args.frames),
    }
    print(json.dumps(res, indent=2))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
