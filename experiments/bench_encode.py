"""Per-frame cost of recording a video: OpenCV's mp4v writer vs eetorch.data.encode.

    .venv/bin/python experiments/bench_encode.py [--frames 400] [--out DIR]

All writers are open at once and every frame goes to each of them in turn (the order rotating
frame by frame), so a load that comes and goes on the machine weighs on them alike. The
content looks like a session's overlay: a textured room with camera noise, a moving stick
figure, text. The frame is made before the clock starts; the clock covers what a call site
does: ``cv2.cvtColor`` to BGR + ``write`` for OpenCV, ``write`` (RGB) for ours. Then each
writer runs again alone, for its CPU time (all the process's threads, encoder threads too).
Prints a Markdown table: median and mean wall ms/frame, CPU ms/frame, the ratio of the
median to OpenCV's, ``close()``, and the file's size.
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import av
import cv2
import numpy as np

from eetorch.data.encode import VideoWriter


class OpenCVWriter:
    """Today's writer (eetorch/viz.py, eetorch/exercise/live.py): mp4v, frames in BGR."""

    def __init__(self, path: Path, fps: float, size: tuple[int, int]) -> None:
        self.w = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
        assert self.w.isOpened()

    def write(self, rgb: np.ndarray) -> None:
        self.w.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))

    def close(self) -> None:
        self.w.release()


def frames(w: int, h: int, n: int, seed: int = 0):
    """``n`` RGB frames ``(h, w, 3)`` uint8: a static textured room, sensor noise, a figure."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    room = np.stack([90 + 60 * yy / h, 80 + 40 * xx / w, 70 + 30 * (xx + yy) / (w + h)], -1)
    room[int(0.7 * h) :] *= 0.6  # the floor
    tex = cv2.GaussianBlur(rng.normal(0, 18, (h, w)).astype(np.float32), (0, 0), 2)
    room = room + tex[..., None]
    s = h / 240
    for t in range(n):
        img = np.clip(room + rng.normal(0, 2.0, (h, w, 1)), 0, 255).astype(np.uint8)
        a = 2 * np.pi * t / 90  # an arm raised and lowered every 3 s
        hip = np.array([w / 2 + 20 * s * np.sin(a / 3), 0.65 * h])
        neck = hip + [0, -70 * s]
        head = neck + [0, -16 * s]
        for side in (-1, 1):
            hand = neck + 55 * s * np.array([side * np.cos(a / 2) ** 2, -(np.sin(a / 2) ** 2)])
            foot = hip + [side * 18 * s, 75 * s]
            for p, q in ((neck, hand), (hip, foot)):
                cv2.line(img, tuple(p.astype(int)), tuple(q.astype(int)), (40, 200, 60), 3)
        cv2.line(img, tuple(hip.astype(int)), tuple(neck.astype(int)), (40, 200, 60), 4)
        cv2.circle(img, tuple(head.astype(int)), int(12 * s), (230, 190, 160), -1)
        cv2.putText(img, f"rep 3/10  {t / 30:5.1f} s", (8, int(20 * s)), 0, 0.5 * s, (255,) * 3)
        yield img


def bench(w: int, h: int, n: int, outdir: Path) -> list[dict]:
    fps = 30.0
    makers = {
        "OpenCV mp4v": lambda p: OpenCVWriter(p, fps, (w, h)),
        "ours: ultrafast, crf 23 (default)": lambda p: VideoWriter(p, fps, (w, h)),
        "ours: ultrafast, no fdatasync": lambda p: VideoWriter(p, fps, (w, h), sync=False),
        "ours: ultrafast, threads auto": lambda p: VideoWriter(p, fps, (w, h), threads=0),
        "ours: veryfast, crf 23": lambda p: VideoWriter(p, fps, (w, h), preset="veryfast"),
        "ours: superfast, crf 23": lambda p: VideoWriter(p, fps, (w, h), preset="superfast"),
    }
    rows = []
    for i, (name, make) in enumerate(makers.items()):
        path = outdir / f"{w}x{h}_{i}.mp4"
        rows.append({"name": name, "path": path, "w": make(path), "wall": [], "cpu": 0.0})
    for t, img in enumerate(frames(w, h, n)):
        k = t % len(rows)
        for r in rows[k:] + rows[:k]:
            t0 = time.perf_counter()
            r["w"].write(img)
            r["wall"].append(time.perf_counter() - t0)
    for r in rows:
        t0 = time.perf_counter()
        r["w"].close()
        r["close"] = time.perf_counter() - t0
        r["bytes"] = r["path"].stat().st_size
    # CPU time of all the process's threads is only the writer's own when it runs alone
    for r, make in zip(rows, makers.values()):
        writer = make(outdir / "alone.mp4")
        for img in frames(w, h, n):
            c0 = time.process_time()
            writer.write(img)
            r["cpu"] += time.process_time() - c0
        writer.close()
    return rows


def table(size: tuple[int, int], rows: list[dict], n: int) -> str:
    base = float(np.median(rows[0]["wall"]))
    out = [
        f"\n{size[0]}x{size[1]}, {n} frames at 30 fps\n",
        "| writer | median ms/frame | mean | CPU ms/frame | median vs OpenCV "
        "| close() ms | file kB | kbit/s |",
        "|---|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        med = float(np.median(r["wall"]))
        kbps = r["bytes"] * 8 / 1000 / (n / 30.0)
        out.append(
            f"| {r['name']} | {1e3 * med:.2f} | {1e3 * np.mean(r['wall']):.2f} "
            f"| {1e3 * r['cpu'] / n:.2f} | {med / base:.2f} | {1e3 * r['close']:.1f} "
            f"| {r['bytes'] / 1000:.0f} | {kbps:.0f} |"
        )
    return "\n".join(out)


def machine() -> str:
    cpu = platform.processor()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {len(os.sched_getaffinity(0))} cores usable; Python {platform.python_version()}, "
        f"OpenCV {cv2.__version__}, PyAV {av.__version__} "
        f"(libavcodec {'.'.join(map(str, av.library_versions['libavcodec']))})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=400)
    ap.add_argument("--out", type=Path, help="keep the videos here (default: a temporary dir)")
    args = ap.parse_args()
    print(machine())
    with tempfile.TemporaryDirectory() as tmp:
        outdir = args.out or Path(tmp)
        outdir.mkdir(parents=True, exist_ok=True)
        for size in ((320, 240), (640, 480)):
            print(table(size, bench(*size, args.frames, outdir), args.frames))


if __name__ == "__main__":
    main()
