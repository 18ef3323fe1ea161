"""The paper's experiment: full-pose (100 and 5,000 particles) against end-effector (25).

A thin wrapper around the generic batch path: it renders the synthetic benchmark suite if
it is missing, runs one Hydra multirun per configuration of ``conf/experiment`` (``ee25``,
``fp100``, ``ee25_damping1``, ``fp5000``) over the suite's 320x240 sequences with
``dataset.root`` and the joblib launcher (``hydra/launcher=parallel``), then writes the
generic report (``python -m eetorch.report``). Each command is printed before it runs and
can be run by hand.

Runs land in ``<runs>/<config>/<sequence>/seed<S>/`` (``hydra.sweep.dir=<runs>/<config>``,
``hydra.sweep.subdir=${sequence.name}/seed${seed}``), the layout ``report.py`` reads for the
paper-specific tables and Fig. 4. A run whose complete results exist for the same
configuration (``metrics.json`` ``config_hash``) is skipped, so an interrupted experiment
resumes where it stopped (runs of the runner before the hash existed are redone).

Usage::

    python experiments/paper_comparison/run.py                     # everything, 2 processes
    python experiments/paper_comparison/run.py --configs ee25 fp100 --seeds ee25=5
    python experiments/paper_comparison/run.py --configs fp5000 --sequences arm_circles_320x240
    python experiments/paper_comparison/run.py --dry-run           # print the commands

Then ``python experiments/paper_comparison/report.py`` writes the paper's tables and figure.
"""

from __future__ import annotations

import argparse
import logging
import shlex
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "outputs" / "paper_comparison"

CONFIGS: tuple[str, ...] = ("ee25", "fp100", "ee25_damping1", "fp5000")
"""Configurations (``conf/experiment/<name>.yaml``) in their default order (cheap first)."""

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
"""Sequence order (name prefixes, ``dataset.include`` order): the figure's sequences first."""

DEFAULT_SUBSETS = {"ee25_damping1": ("shoulder_abduction", "arm_circles", "elbow_flexion")}
"""Configurations run on a few sequences only by default (name prefixes)."""

SIZE = "_320x240"


def ensure_suite(suite: Path, seed: int = 0) -> None:
    """Render the benchmark suite (320x240 and the BVH clip) unless ``suite.json`` exists."""
    if (suite / "suite.json").exists():
        return
    import torch

    from eetorch.synth.suite import write_suite

    torch.set_num_threads(1)
    logging.info("rendering the benchmark suite into %s (about 2 minutes)", suite)
    write_suite(suite, seed, large_exercises=(), progress=False)


def include_patterns(config: str, sequences: list[str] | None) -> list[str]:
    """``dataset.include`` globs: the chosen sequences, or the priority order then the rest."""
    if sequences:
        return list(sequences)
    prefixes = DEFAULT_SUBSETS.get(config, PRIORITY)
    pats = [f"{p}*{SIZE}" for p in prefixes]
    return pats if config in DEFAULT_SUBSETS else [*pats, f"*{SIZE}"]


def sweep_command(
    config: str,
    suite: Path,
    runs: Path,
    seeds: int,
    jobs: int,
    sequences: list[str] | None = None,
    max_frames: int | None = None,
    video: bool = False,
) -> list[str]:
    """The ``python -m eetorch.run -m ...`` command of one configuration."""
    quoted = ",".join(
        "'" + p.replace("'", "\\'") + "'" for p in include_patterns(config, sequences)
    )
    cmd = [
        sys.executable,
        "-m",
        "eetorch.run",
        "-m",
        f"+experiment={config}",
        f"dataset.root={suite.resolve()}",
        f"dataset.include=[{quoted}]",
        f"seed={','.join(str(s) for s in range(seeds))}",
        "hydra/launcher=parallel",
        f"hydra.launcher.n_jobs={jobs}",
        "threads=1",  # the timings of docs/results.md: one torch thread per run
        f"hydra.sweep.dir={(runs / config).resolve()}",
        "hydra.sweep.subdir=${sequence.name}/seed${seed}",
        f"outputs.video={str(video).lower()}",
        "outputs.plots=false",
        "outputs.progress=false",
    ]
    if max_frames:
        cmd.append(f"sequence.max_frames={max_frames}")
    return cmd


def parse_seeds(items: list[str]) -> dict[str, int]:
    """``["ee25=5", "fp5000=2"]`` -> seeds per configuration (defaults for the rest)."""
    seeds = dict(DEFAULT_SEEDS)
    for it in items:
        name, _, n = it.partition("=")
        if name not in CONFIGS or not n.isdigit() or int(n) < 1:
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
    ap.add_argument("--jobs", type=int, default=2, help="parallel runs (1 torch thread each)")
    ap.add_argument("--video", action="store_true", help="write overlay.mp4 for every run")
    ap.add_argument("--max-frames", type=int, default=None, help="track only the first N frames")
    ap.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(message)s", datefmt="%H:%M:%S")
    seeds = parse_seeds(args.seeds)
    if not args.dry_run:
        ensure_suite(args.suite)

    failures = 0
    for config in args.configs:
        cmd = sweep_command(
            config,
            args.suite,
            args.runs,
            seeds[config],
            args.jobs,
            args.sequences,
            args.max_frames,
            args.video,
        )
        print(("" if args.dry_run else "+ ") + shlex.join(["python", *cmd[1:]]), flush=True)
        if not args.dry_run:
            failures += subprocess.run(cmd, cwd=REPO).returncode != 0
    done = [str(args.runs / c) for c in args.configs if (args.runs / c).is_dir() or args.dry_run]
    if not done:
        return 1
    report = [
        sys.executable,
        "-m",
        "eetorch.report",
        *done,
        "--out",
        str(args.runs.parent / "report"),
    ]
    report += ["--title", "Paper comparison"]
    print(("" if args.dry_run else "+ ") + shlex.join(["python", *report[1:]]), flush=True)
    if not args.dry_run:
        failures += subprocess.run(report, cwd=REPO).returncode != 0
        print("paper tables and Fig. 4: python experiments/paper_comparison/report.py")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
