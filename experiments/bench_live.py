"""The live loop's speed and latency beside MediaPipe Pose alone, measured side by side.

Absolute speeds differ several-fold between machines (and on a shared one from minute to
minute), so everything is a ratio to MediaPipe Pose run in the same process on the same frames,
in alternating rounds (the order of the variants rotates from round to round). Per round and
resolution, on the same decoded frames of a mocap sequence:

- ``mediapipe``: MediaPipe Pose alone (video mode, model_complexity 1), frame after frame.
- ``default_<worker>``: the live loop of ``python -m eetorch.live`` (:class:`LiveSession`:
  MediaPipe in a worker, the keypoint evidence built as it arrives, the default tracker
  ``conf/exercise_live.yaml``, the clinical angles, the counter, the overlay drawn; no window,
  no encoding) on the frames as a file: ``thread`` and ``process`` workers detect frame t+1
  while frame t is tracked, ``inline`` detects and tracks one after the other.
- ``ee25``: the same loop with the paper's filter (``+experiment=ee25``: no detector).
- ``*_camera``: the same frames from a fake camera that releases them at the clip's rate
  (25 fps), so the loop takes the newest frame and drops the others (``default_camera``:
  the thread worker, the frame taken just in time; ``default_inline_camera``: no worker).
- ``user``: the session as a user runs it, in a process of its own: ``python -m eetorch.live
  source=FRAMES.mp4 display=false exercise=shoulder_abduction`` (the frames written once as an
  H.264 file; the recording on, the start found and the camera assumed as for any video): its
  ``live.json`` gives the frame rate (``live_fps``, the loop's frames over its wall time,
  decoding, overlay and recording included; ``steady_fps``, from its second pose to its last;
  ``first_pose_s``, its start) and where the time goes per frame (the detector in
  its worker, the tracking, the wait for a detection, the overlay, the encoder) and the end of
  the session (``finish_s``: smoothing, analysis, report), beside the process's whole wall time.
  ``user_ahead1``: the same with ``stream.ahead=1`` (the detector given only the next frame,
  as before the read-ahead of two). ``user_base`` (with ``--base DIR``): the same session run
  from another checkout, e.g. a worktree of the commit before a change, for a side-by-side A/B.

Throughput: frames per second between the second and the last pose out. Latency: from the
frame's reading (a file: read ahead when the previous frame's detection is in; a camera: when
taken) to its pose. The machine's load average (``os.getloadavg``) is recorded around every
round. Once per resolution (not timed) the live loop's poses are compared with the offline
causal estimate: the same engine run offline (:func:`eetorch.inference.online.run_online`) with :func:`eetorch.session.build.keypoint_term`
of :func:`eetorch.detect.sequence.detect_keypoints` on the same frames.

    python experiments/bench_live.py [SEQ_320x240 SEQ_640x480 ...] [--frames 40] [--rounds 5]

Writes ``outputs/bench_live.json`` and prints a table. Needs the ``keypoints`` extra.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import eetorch.live  # noqa: E402, F401  (the config resolvers)
from eetorch.data import load_sequence  # noqa: E402
from eetorch.detect.mediapipe import PoseDetector  # noqa: E402
from eetorch.detect.sequence import detect_keypoints  # noqa: E402
from eetorch.exercise.live import LiveSession  # noqa: E402
from eetorch.exercise.overlay import draw_feedback  # noqa: E402
from eetorch.session.stream import CameraFeed, FileFeed  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
MOCAP = ROOT / "data" / "mocap" / "dev"
DEFAULT_SEQS = [MOCAP / "cmu_14_04_natural_on_spot", MOCAP / "cmu_13_26_slow_on_spot"]


def config(overrides: list[str]) -> dict:
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        return OmegaConf.to_container(compose("exercise_live", overrides=overrides), resolve=True)


def mediapipe_alone(frames) -> dict:
    ts = []
    with PoseDetector() as det:
        for f in frames:
            t0 = time.perf_counter()
            det(f)
            ts.append(time.perf_counter() - t0)
    ts = np.array(ts[1:])
    return {"fps": 1.0 / float(np.mean(ts)), "latency_ms": 1e3 * float(np.median(ts))}


class ReplayCapture:
    """A fake camera: the frames (BGR) released at ``fps`` from the first ``read``."""

    def __init__(self, frames, fps: float):
        import cv2

        self.frames = [cv2.cvtColor(f, cv2.COLOR_RGB2BGR) for f in frames]
        self.period, self.i, self.t0 = 1.0 / fps, 0, None

    def read(self):
        if self.t0 is None:
            self.t0 = time.perf_counter()
        if self.i >= len(self.frames):
            return False, None
        wait = self.t0 + self.i * self.period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        self.i += 1
        return True, self.frames[self.i - 1]

    def release(self):
        pass


def live_loop(cfg, seq, frames, worker: str, camera: bool) -> dict:
    """One pass of the live loop (LiveSession + overlay) over the frames."""
    live = LiveSession(cfg, seq.camera, seq.initial_joints, "shoulder_abduction", seq.fps,
                       seq.background)  # fmt: skip
    if camera:
        feed = CameraFeed(ReplayCapture(frames, seq.fps), seq.fps)
    else:
        feed = FileFeed(iter(frames), seq.fps)
    pipelined = worker != "inline"
    done, lat, det, theta = [], [], [], []
    with live.detector(worker if pipelined else "inline") as d:
        for out in live.frames(feed, d, pipelined):
            draw_feedback(out.image, out, live.camera, live.exercise, live.prescription)
            done.append(time.perf_counter())
            lat.append(out.latency_s)
            det.append(out.detect_s)
            theta.append(out.theta)
    feed.close()
    n = len(done)
    return {
        "fps": (n - 2) / (done[-1] - done[1]) if n > 2 else float("nan"),
        "latency_ms": 1e3 * float(np.median(lat[1:])),
        "detect_ms": 1e3 * float(np.median(det[1:])) if live.keypoints is not None else None,
        "frames": n,
        "dropped": int(live.dropped),
        "theta": np.stack(theta),
    }


def offline_theta(cfg, seq, frames) -> np.ndarray:
    """The offline causal estimate: the live engine (``engine=``, :func:`eetorch.session.stream.build_engine`)
    run by :func:`eetorch.inference.online.run_online` on keypoint_term(detect_keypoints(frames))."""
    from eetorch.inference.online import run_online
    from eetorch.session.build import keypoint_term
    from eetorch.session.stream import build_engine

    kp = keypoint_term(cfg["keypoints"], detect_keypoints(frames), seq)
    engine, body = build_engine(cfg, seq.camera, seq.initial_joints, seq.background, kp)
    return run_online(engine, iter(frames), len(frames), body).theta


def write_clip(frames, fps: float, path: Path) -> Path:
    """The frames as the H.264 file a user would give (eetorch.data.encode)."""
    from eetorch.data.encode import VideoWriter

    h, w = frames[0].shape[:2]
    wr = VideoWriter(path, fps, (w, h))
    for f in frames:
        wr.write(f)
    wr.close()
    return path


def user_session(
    clip: Path, frames: int, out: Path, threads: int, extra=(), root: Path = ROOT
) -> dict:
    """``python -m eetorch.live source=clip display=false`` (and ``extra`` overrides) in its
    own process, run in the checkout ``root`` (its own ``eetorch`` imported first); its
    live.json."""
    import shutil
    import subprocess
    import sys

    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "eetorch.live", f"source={clip}", "display=false",
           "exercise=shoulder_abduction", f"threads={threads}", f"max_frames={frames}",
           f"records={out.parent / 'records.sqlite'}", "report.stills=0",
           f"hydra.run.dir={out}", *extra]  # fmt: skip
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=root)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed: {r.stderr[-2000:]}")
    live = json.loads((out / "live.json").read_text(encoding="utf-8"))
    return {
        "fps": live["live_fps"],
        "steady_fps": live.get("steady_fps"),
        "first_pose_ms": None if live.get("first_pose_s") is None else 1e3 * live["first_pose_s"],
        "latency_ms": live["latency_ms_median"],
        "detect_ms": live["detect_ms_median"],
        "track_ms": live["track_ms_median"],
        "wait_ms": live["wait_ms_median"],
        "overlay_ms": live["overlay_ms_median"],
        "encode_ms": live["encode_ms_per_frame"],
        "finish_s": live["finish_s"],
        "loop_s": live["frames"] / live["live_fps"],
        "process_s": wall,
        "frames": live["frames"],
        "dropped": live["dropped"],
    }


VARIANTS = (
    "mediapipe",
    "user",
    "user_ahead1",
    "user_base",
    "default_thread",
    "default_process",
    "default_inline",
    "ee25",
    "default_camera",
    "default_inline_camera",
    "ee25_camera",
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("sequences", nargs="*", type=Path, default=DEFAULT_SEQS)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench_live.json")
    ap.add_argument("--variants", nargs="*", default=[v for v in VARIANTS if v != "user_base"],
                    choices=VARIANTS)  # fmt: skip
    ap.add_argument("--no-check", action="store_true", help="skip the live = offline check")
    ap.add_argument("--base", type=Path, default=None,
                    help="another checkout (e.g. a worktree of the commit before a change): "
                    "variant user_base runs the user's session from it, side by side")  # fmt: skip
    args = ap.parse_args()
    if "user_base" in args.variants and args.base is None:
        ap.error("the variant user_base needs --base DIR")
    variants = tuple(v for v in VARIANTS if v in args.variants)
    torch.set_num_threads(args.threads)
    default, ee25 = config([]), config(["+experiment=ee25"])
    data = []
    scratch = Path(tempfile.mkdtemp(prefix="bench_live_"))
    clips = {}
    for path in args.sequences:
        seq = load_sequence(path)
        frames = [seq.frames[i] for i in range(min(args.frames, seq.num_frames))]
        data.append((seq, frames))
        if any(v.startswith("user") for v in variants):
            clips[str(seq.path)] = write_clip(frames, seq.fps, scratch / f"{len(clips)}.mp4")
    runs: dict[str, dict[str, list]] = {}
    loads = []
    for r in range(args.rounds):
        for seq, frames in data:
            size = "x".join(map(str, seq.image_size))
            order = variants[r % len(variants) :] + variants[: r % len(variants)]
            loads.append(os.getloadavg())
            for v in order:
                if v == "mediapipe":
                    m = mediapipe_alone(frames)
                elif v.startswith("user"):
                    extra = ["stream.ahead=1"] if v == "user_ahead1" else []
                    root = args.base if v == "user_base" else ROOT
                    m = user_session(clips[str(seq.path)], len(frames), scratch / "run",
                                     args.threads, extra, root)  # fmt: skip
                else:
                    cfg = ee25 if v.startswith("ee25") else default
                    worker = (
                        "inline" if "inline" in v else "process" if "process" in v else "thread"
                    )
                    m = live_loop(cfg, seq, frames, worker, camera=v.endswith("camera"))
                    m.pop("theta")
                for k, x in m.items():
                    runs.setdefault(size, {}).setdefault(f"{v}.{k}", []).append(x)
            loads.append(os.getloadavg())
            print(f"round {r + 1}/{args.rounds} {size} done, load {os.getloadavg()[0]:.1f}",
                  flush=True)  # fmt: skip
    equal = {}
    for seq, frames in [] if args.no_check else data:  # not timed: live against offline
        size = "x".join(map(str, seq.image_size))
        on = live_loop(default, seq, frames, "thread", camera=False)["theta"]
        equal[size] = bool(np.array_equal(on, offline_theta(default, seq, frames)))
    med = {s: {k: statistics.median(v) for k, v in d.items() if v[0] is not None}
           for s, d in runs.items()}  # fmt: skip
    out = {
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpus": os.cpu_count(),
            "torch": torch.__version__,
            "torch_threads": torch.get_num_threads(),
        },
        "frames": args.frames,
        "rounds": args.rounds,
        "sequences": [str(s.path) for s, _ in data],
        "load_average": {
            "min_1min": min(x[0] for x in loads),
            "max_1min": max(x[0] for x in loads),
            "median_1min": statistics.median(x[0] for x in loads),
        },
        "median": med,
        "ratios": {},
        "live_equals_offline": equal,
        "runs": runs,
    }
    print(f"\nload average (1 min) {out['load_average']}; {os.cpu_count()} CPUs; "
          f"torch threads {torch.get_num_threads()}; medians of {args.rounds} rounds x "
          f"{args.frames} frames\n")  # fmt: skip
    print("| size | variant | fps | x MediaPipe | latency ms | x MediaPipe's frame | "
          "detector ms | dropped |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|")
    for size, m in med.items():
        mp_fps, mp_ms = m["mediapipe.fps"], m["mediapipe.latency_ms"]
        ratios = {}
        for v in variants:
            fps, lat = m[f"{v}.fps"], m[f"{v}.latency_ms"]
            ratios[v] = {"fps": fps / mp_fps, "latency": lat / mp_ms}
            det = m.get(f"{v}.detect_ms")
            drop = m.get(f"{v}.dropped")
            print(f"| {size} | {v} | {fps:.1f} | {fps / mp_fps:.2f} | {lat:.0f} | "
                  f"{lat / mp_ms:.1f} | {'' if det is None else f'{det:.0f}'} | "
                  f"{'' if drop is None else f'{drop:.0f}'} |")  # fmt: skip
        out["ratios"][size] = ratios
        for u in (v for v in variants if v.startswith("user")):
            keys = ("steady_fps", "first_pose_ms", "detect_ms", "track_ms", "wait_ms",
                    "overlay_ms", "encode_ms", "finish_s", "loop_s", "process_s")  # fmt: skip
            keys = tuple(k for k in keys if f"{u}.{k}" in m)
            print(f"\n{size}, {u}: " + ", ".join(f"{k} {m[f'{u}.{k}']:.2f}" for k in keys)
                  + (f"; steady {m[f'{u}.steady_fps'] / mp_fps:.2f}x MediaPipe"
                     if f"{u}.steady_fps" in m else "")
                  + f"; the end of the session {m[f'{u}.finish_s'] / m[f'{u}.loop_s']:.2f}x "
                  "the loop's time")  # fmt: skip
    print(f"\nlive loop's poses equal to the offline causal estimate: {equal}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=2) + "\n", encoding="utf-8")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
