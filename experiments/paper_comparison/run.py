"""The paper's experiment: full-pose (100 and 5,000 particles) against end-effector (25).

Renders the synthetic benchmark suite if it is missing, then tracks every selected
sequence with every configuration of ``conf/experiment`` and every seed, one run per
directory ``<runs>/<config>/<sequence>/seed<S>/`` (``poses.npz``, ``metrics.json``,
``angles.npz``, ``run.log``, ``config.json``). A run whose ``metrics.json`` exists is skipped,
so an interrupted experiment resumes where it stopped. Runs are queued configuration by
configuration in the order given (cheap ones first), and ``fp5000`` goes through the
sequences in :data:`PRIORITY` order, so a time-limited run covers the most useful cases.

Usage::

    python experiments/paper_comparison/run.py                     # everything, 2 processes
    python experiments/paper_comparison/run.py --configs ee25 fp100 --seeds ee25=5
    python experiments/paper_comparison/run.py --configs fp5000 --sequences arm_circles_320x240
    python experiments/paper_comparison/run.py --dry-run           # list the queue

Then ``python experiments/paper_comparison/report.py`` writes the tables and the figure.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
CONF = REPO / "conf"
OUT = REPO / "outputs" / "paper_comparison"

CONFIGS: tuple[str, ...] = ("ee25", "fp100", "ee25_damping1", "fp5000")
"""Configurations (``conf/experiment/<name>.yaml``) in their default queue order."""

DEFAULT_SEEDS = {"ee25": 3, "fp100": 3, "fp5000": 1, "ee25_damping1": 1}
"""Seeds per configuration (seeds ``0..n-1``)."""

PRIORITY: tuple[str, ...] = (
    "shoulder_abduction",
    "arm_circles",
    "elbow_flexion",
    "waving",
    "shoulder_flexion",
    "alternating_arm_raises",
    "reach_across",
    "bvh_cmu_131_01",
    "trunk_rotation",
    "head_turn",
)
"""Sequence order (by name prefix) of the queue; the figure's sequences come first."""

DEFAULT_SUBSETS = {"ee25_damping1": ("shoulder_abduction", "arm_circles", "elbow_flexion")}
"""Configurations run on a few sequences only by default (name prefixes)."""


def ensure_suite(suite: Path, seed: int = 0) -> None:
    """Render the benchmark suite into ``suite`` unless its ``suite.json`` exists.

    Only the 320x240 exercises and the BVH sequence are rendered (the experiment does
    not use the 640x480 versions).
    """
    if (suite / "suite.json").exists():
        return
    import torch

    from eetorch.synth.suite import write_suite

    torch.set_num_threads(1)
    logging.info("rendering the benchmark suite into %s (about 2 minutes)", suite)
    write_suite(suite, seed, large_exercises=(), progress=False)


def suite_sequences(suite: Path) -> list[str]:
    """The 320x240 sequences of the suite (directory names), in :data:`PRIORITY` order."""
    index = json.loads((suite / "suite.json").read_text())
    entries = index["sequences"] if isinstance(index, dict) else index
    names = [
        e["name"]
        for e in entries
        if tuple(e["image_size"]) == (320, 240) and (suite / e["name"]).is_dir()
    ]

    def rank(n: str) -> int:
        return next((i for i, p in enumerate(PRIORITY) if n.startswith(p)), len(PRIORITY))

    return sorted(names, key=lambda n: (rank(n), n))


def run_dir(runs: Path, config: str, sequence: str, seed: int) -> Path:
    """``<runs>/<config>/<sequence>/seed<S>``."""
    return runs / config / sequence / f"seed{seed}"


def compose_config(config: str, overrides: list[str]) -> dict:
    """The resolved run configuration ``run.yaml`` + ``+experiment=<config>`` + overrides."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("basename"):  # as registered by eetorch.run
        OmegaConf.register_new_resolver("basename", lambda p: Path(str(p)).name if p else "default")
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("run", overrides=[f"+experiment={config}", *overrides])
    return OmegaConf.to_container(cfg, resolve=True)


def run_one(
    config: str, seq_dir: str, seed: int, outdir: str, video: bool, max_frames: int | None = None
) -> dict:
    """One tracking run in a worker process; returns a short summary (never raises)."""
    import torch

    torch.set_num_threads(1)
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    logger = logging.getLogger("eetorch")
    handler = logging.FileHandler(out / "run.log", mode="w")
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(message)s"))
    logger.addHandler(handler)
    logger.setLevel(logging.INFO)
    t0 = time.perf_counter()
    try:
        overrides = [
            f"sequence.path={seq_dir}",
            f"seed={seed}",
            "threads=1",
            f"outputs.video={str(video).lower()}",
            "outputs.plots=false",
            "outputs.progress=false",
        ]
        if max_frames:
            overrides.append(f"sequence.max_frames={max_frames}")
        cfg = compose_config(config, overrides)
        (out / "config.json").write_text(json.dumps({"experiment": config, **cfg}, indent=2))
        from eetorch.pipeline import run_tracking

        m = run_tracking(cfg, out)
        return {
            "ok": not m.get("error"),
            "mpjpe_mm": m.get("mpjpe_mm"),
            "spf": m.get("seconds_per_frame"),
            "error": m.get("error"),
            "wall_s": time.perf_counter() - t0,
        }
    except Exception as err:  # reported by the parent, the queue goes on
        (out / "failure.txt").write_text(traceback.format_exc())
        return {"ok": False, "error": repr(err), "wall_s": time.perf_counter() - t0}
    finally:
        logger.removeHandler(handler)
        handler.close()


def parse_seeds(items: list[str]) -> dict[str, int]:
    """``["ee25=5", "fp5000=2"]`` -> seeds per configuration (defaults for the rest)."""
    seeds = dict(DEFAULT_SEEDS)
    for it in items:
        name, _, n = it.partition("=")
        if name not in CONFIGS or not n.isdigit():
            raise SystemExit(f"--seeds expects CONFIG=N with CONFIG in {CONFIGS}, got {it!r}")
        seeds[name] = int(n)
    return seeds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--suite", type=Path, default=OUT / "suite", help="benchmark suite directory")
    ap.add_argument("--runs", type=Path, default=OUT / "runs", help="run output root")
    ap.add_argument("--configs", nargs="+", default=list(CONFIGS), choices=CONFIGS)
    ap.add_argument("--seeds", nargs="*", default=[], metavar="CONFIG=N", help="seeds 0..N-1")
    ap.add_argument(
        "--sequences",
        nargs="*",
        default=None,
        help="sequence directory names (default: all 320x240)",
    )
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes (1 thread each)")
    ap.add_argument(
        "--video", nargs="*", default=[], metavar="SEQUENCE", help="write overlay.mp4 for these"
    )
    ap.add_argument(
        "--max-frames", type=int, default=None, help="track only the first N frames (timing runs)"
    )
    ap.add_argument("--dry-run", action="store_true", help="print the queue and exit")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")

    ensure_suite(args.suite)
    available = suite_sequences(args.suite)
    if args.sequences:
        missing = [s for s in args.sequences if s not in available]
        if missing:
            raise SystemExit(f"unknown sequences {missing}; the suite has {available}")
        available = [s for s in available if s in args.sequences]
    seeds = parse_seeds(args.seeds)

    queue = []
    for config in args.configs:
        subset = DEFAULT_SUBSETS.get(config) if args.sequences is None else None
        seqs = [s for s in available if subset is None or s.startswith(subset)]
        # seed 0 of every sequence before seed 1 of any: partial runs stay comparable
        for seed in range(seeds[config]):
            for seq in seqs:
                out = run_dir(args.runs, config, seq, seed)
                if not (out / "metrics.json").exists():
                    queue.append((config, seq, seed, out))
    logging.info("%d runs to do (%d processes)", len(queue), args.jobs)
    if args.dry_run:
        for config, seq, seed, _ in queue:
            print(f"{config:14s} {seq:32s} seed{seed}")
        return 0

    failures = 0
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs, mp_context=get_context("spawn")) as pool:
        futures = {
            pool.submit(
                run_one,
                c,
                str((args.suite / s).resolve()),
                seed,
                str(o),
                s in args.video,
                args.max_frames,
            ): (c, s, seed)
            for c, s, seed, o in queue
        }
        for done, fut in enumerate(as_completed(futures), 1):
            c, s, seed = futures[fut]
            r = fut.result()
            failures += not r["ok"]
            mm = r.get("mpjpe_mm")
            logging.info(
                "[%d/%d %.0fs] %s %s seed%d: %s",
                done,
                len(queue),
                time.perf_counter() - t0,
                c,
                s,
                seed,
                f"{mm:.1f} mm, {r['spf']:.3f} s/frame" if r["ok"] else f"FAILED {r['error']}",
            )
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
