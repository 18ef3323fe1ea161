"""Tracking speed on a CPU: seconds per frame of every benchmark configuration, in one run.

Tracks the synthetic benchmark sequence ``shoulder_abduction`` (rendered on demand into
``outputs/bench/`` at 320x240 and 640x480) with the configuration of ``python -m eetorch.run``
(``conf/``), float32 on the CPU, and reports the tracking time alone (the ``seconds_per_frame``
of ``metrics.json``: features + filter step of every frame), as the median over frames and as
frames per second, with the 3-D error (mm) beside it:

* ``ee25@320x240``, ``ee25@640x480``, ``fp5000@320x240`` (the targets), each also on the
  straightforward paths that the optimised ones replace (``--variants``), for the speed-up and
  the accuracy ratio;
* the same three in float64 on both paths (one seed): there the paths agree to rounding, so
  the errors must be identical, while float32 runs diverge chaotically (compare over seeds);
* the particle sweep 10 .. 10,000 for both spaces on fewer frames;
* the per-particle numpy/OpenCV reference loop (``experiments/reference_loop.py``) for ee25 and
  fp100 on fewer frames, beside the batched tracker on the same frames, and the ratio;
* the thread settings: 1 thread, and 2 threads with OpenMP's default and passive wait policy;
* with ``--profile``: where the time goes in ee25 and fp5000 (exclusive time per part of the
  method, and the top functions of ``cProfile``).

Every configuration runs in a fresh worker process (its peak RSS is then the configuration's
own, read with ``resource.getrusage``; the OpenMP environment applies). The machine, the load
average before and after every run, and the settings are printed and written to
``outputs/bench.json``.

    python experiments/bench.py [--frames 100] [--quick] [--profile] [--threads 2]
    python experiments/bench.py --only accuracy --append    # one section, added to the JSON

Results: ``docs/benchmarks.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SEQ_ROOT = ROOT / "outputs" / "bench"
MOTION = "shoulder_abduction"
SIZES = {"320x240": (320, 240), "640x480": (640, 480)}
SWEEP = (10, 30, 100, 300, 1000, 3000, 10000)
RESULT = "BENCH_RESULT "

# ----------------------------------------------------------------------------- the machine


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict:
    """Platform, CPU, cores, memory, torch and its threading (in this process)."""
    import torch

    mem = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal"):
                mem = round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return {
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu": cpu_model(),
        "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "memory_gib": mem,
        "torch": torch.__version__,
        "torch_parallel_backend": [
            ln.strip()
            for ln in torch.__config__.parallel_info().splitlines()
            if "OpenMP" in ln or "backend" in ln or "Math Kernel" in ln
        ],
        "gpu": torch.cuda.is_available(),
    }


def load() -> list[float] | None:
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


# ----------------------------------------------------------------------------- the sequences


def sequence_dir(size: str, frames: int) -> Path:
    """The benchmark sequence of that size, rendered if missing or too short."""
    d = SEQ_ROOT / f"{MOTION}_{size}"
    meta = d / "sequence.json"
    if meta.is_file() and json.loads(meta.read_text())["num_frames"] >= frames:
        return d
    from eetorch.synth.suite import render_sequence

    w, h = SIZES[size]
    print(f"rendering {d} ({max(frames, 200)} frames)", flush=True)
    render_sequence(
        d, MOTION, width=w, height=h, frames=max(frames, 200), progress=False, overwrite=True
    )
    return d


# ----------------------------------------------------------------------------- one configuration

#: Straightforward path of each optimisation, selected per run (see ``apply_variant``).
VARIANTS = ("optimised", "straightforward")


def compose_config(space: str, particles: int) -> dict:
    """The resolved configuration of the paper's filter in ``space`` with ``particles``:
    ``python -m eetorch.run +experiment=ee25|fp100 particles=...`` (no keypoints, no annealing;
    the keypoint-anchored default is timed beside MediaPipe by bench_vs_mediapipe.py)."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.run  # noqa: F401  (registers the config's resolvers)

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        experiment = "ee25" if space == "ee" else "fp100"
        cfg = compose("run", overrides=[f"+experiment={experiment}", f"particles={particles}"])
    return OmegaConf.to_container(cfg, resolve=True)


def apply_variant(variant: str, body, likelihood: dict) -> dict:
    """Select the straightforward implementations (``variant="straightforward"``).

    Returns the likelihood keys to use. The optimised paths are the library's defaults; the
    re-use of the IK's end-effector points (``IKResult.points``) has no switch (it is the same
    computation, done once instead of twice).
    """
    if variant == "optimised":
        return likelihood
    if variant != "straightforward":
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    body._fused.walk = "balls"  # FK: per-ball walk with batched 3x3 matmuls
    return dict(likelihood, gradient="kornia")  # features: kornia's Sobel convolution


class Sections:
    """Exclusive wall time of named functions, within the tracked frames only.

    The functions are patched in place while profiling. Time is counted inside a *root* (the
    frame's ``compute_features`` and ``ParticleFilter.step``, the two parts of the tracking time
    of a frame) and not while the first frame trains the appearance model; a patched function
    called outside a root (the initial state, the final joints) is not timed.
    """

    def __init__(self) -> None:
        self.total: dict[str, float] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[float]] = []
        self._paused = False

    def wrap(self, fn, label: str, root: bool = False):
        def timed(*args, **kwargs):
            if self._paused or (not root and not self._stack):
                return fn(*args, **kwargs)
            self._stack.append([time.perf_counter(), 0.0])
            try:
                return fn(*args, **kwargs)
            finally:
                start, child = self._stack.pop()
                dt = time.perf_counter() - start
                self.total[label] = self.total.get(label, 0.0) + dt - child
                self.calls[label] = self.calls.get(label, 0) + 1
                if self._stack:
                    self._stack[-1][1] += dt

        return timed

    def pausing(self, fn):
        def paused(*args, **kwargs):
            self._paused = True
            try:
                return fn(*args, **kwargs)
            finally:
                self._paused = False

        return paused

    def install(self) -> None:
        import eetorch.body.kernel as kernel
        import eetorch.filter.smc as smc
        import eetorch.inference.smc as tr
        import eetorch.likelihood as lk
        import eetorch.spaces.end_effector as ee
        import eetorch.spaces.full_pose as fp

        tr.train_first_frame = self.pausing(tr.train_first_frame)
        patches = [
            (tr, "compute_features", "features", True),
            (smc.ParticleFilter, "step", "filter (weights, resampling, estimate, rest)", True),
            (tr, "limb_segments", "projection (limb segments)", False),
            (kernel.FusedKinematics, "_walk", "FK (tree walk)", False),
            (kernel.FusedKinematics, "_walk_levels", "FK (tree walk)", False),
            (kernel.FusedKinematics, "points_and_jacobian", "FK (Jacobian)", False),
            (kernel.FusedKinematics, "points", "FK (points)", False),
            (ee, "solve", "IK iterations (without FK)", False),
            (ee, "second_order_predict", "dynamics", False),
            (fp, "second_order_predict", "dynamics", False),
            (fp, "reflect", "dynamics", False),
            (lk, "limb_apertures", "apertures", False),
            (lk, "sample_features", "aperture sampling", False),
            (lk, "soft_histogram", "histograms", False),
            (lk, "emd_1d", "EMD", False),
            (lk, "emd_circular", "EMD", False),
            (lk, "_background", "background term", False),
            (lk, "energy_terms", "likelihood (rest)", False),
        ]
        for owner, name, lab, root in patches:
            if hasattr(owner, name):  # (older library versions lack some)
                setattr(owner, name, self.wrap(getattr(owner, name), lab, root))


def run_one(spec: dict) -> dict:
    """Track one configuration in this process; the result as a JSON-able dict."""
    import resource
    from itertools import islice

    import numpy as np
    import torch

    torch.set_num_threads(int(spec["threads"]))
    from eetorch.body.skeleton import default_limbs
    from eetorch.body.subject import fit_subject
    from eetorch.data import load_sequence
    from eetorch.ik import IKConfig
    from eetorch.inference.smc import FilterConfig, track
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.metrics import tracking_metrics
    from eetorch.session.build import build_space

    cfg = compose_config(spec["space"], spec["particles"])
    T = int(spec["frames"]) + 1  # frame 0 is the known initial pose: T - 1 tracked frames
    seq = load_sequence(sequence_dir(spec["size"], T))
    dtype = {"float32": torch.float32, "float64": torch.float64}[spec.get("dtype", "float32")]
    bc = cfg["body"]
    body, theta0, _ = fit_subject(
        seq.initial_joints,
        spine_segments=int(bc["spine_segments"]),
        limbs=default_limbs(dict(bc.get("limb_widths") or {})),
        hand_ratio=float(bc["hand_ratio"]),
        head_top_ratio=float(bc["head_top_ratio"]),
        dtype=dtype,
    )
    lik_cfg = apply_variant(spec["variant"], body, dict(cfg["likelihood"]))
    frames = list(islice(iter(seq.frames), T))
    camera = seq.camera.to(dtype=dtype)
    P = int(spec["particles"])
    sections = None
    if spec.get("sections"):
        sections = Sections()
        sections.install()
    load_before = load()
    rss_setup = _rss_mib()
    seeds = [int(x) for x in spec.get("seeds", [0])]
    per_seed, all_secs, cprof = [], [], None
    for seed in seeds:
        if spec["impl"] == "reference":
            sys.path.insert(0, str(Path(__file__).resolve().parent))
            from reference_loop import track_reference

            res = track_reference(
                frames,
                T,
                spec["space"],
                body,
                seq.camera,
                theta0,
                seq.background,
                lik_cfg,
                cfg["space"],
                cfg["ik"],
                P,
                seed=seed,
            )
        else:
            space = build_space(dict(cfg["space"]), body, IKConfig(**dict(cfg["ik"])))

            def go(space=space, seed=seed):
                return track(
                    iter(frames),
                    T,
                    space,
                    body,
                    camera,
                    theta0,
                    seq.background,
                    LikelihoodConfig(**lik_cfg),
                    P,
                    FilterConfig(**dict(cfg["filter"])),
                    seed=seed,
                )

            if spec.get("cprofile"):
                import cProfile
                import io
                import pstats

                prof = cProfile.Profile()
                prof.enable()
                res = go()
                prof.disable()
                buf = io.StringIO()
                pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(18)
                cprof = buf.getvalue()
            else:
                res = go()
        secs = np.asarray(res.frame_seconds[1:], dtype=float)
        secs = secs[np.isfinite(secs)]
        all_secs.append(secs)
        est = np.array(res.joints)
        est[0] = seq.initial_joints
        m = tracking_metrics(
            est,
            None if seq.gt_joints is None else seq.gt_joints[:T],
            seq.camera,
            sequence=seq.name,
            space=spec["space"],
            particles=P,
            seed=seed,
            seconds_per_frame=float(secs.mean()),
        )
        per_seed.append(
            {
                "seed": seed,
                "mpjpe_mm": m["mpjpe_mm"],
                "lost_frames": m["lost_frames"],
                "seconds_per_frame_median": float(np.median(secs)),
                "error": getattr(res, "error", None),
            }
        )
    load_after = load()
    secs = np.concatenate(all_secs)
    errs = [r["mpjpe_mm"] for r in per_seed if r["mpjpe_mm"] is not None]
    med = float(np.median(secs))
    out = dict(spec)
    out.update(
        seconds_per_frame_mean=float(secs.mean()),
        seconds_per_frame_median=med,
        seconds_per_frame_p90=float(np.percentile(secs, 90)),
        fps_median=1.0 / med,
        tracked_frames=int(secs.size),
        mpjpe_mm=float(np.mean(errs)) if errs else None,
        mpjpe_sd_mm=float(np.std(errs, ddof=1)) if len(errs) > 1 else None,
        per_seed=per_seed,
        threads_used=torch.get_num_threads(),
        omp_wait_policy=os.environ.get("OMP_WAIT_POLICY"),
        rss_setup_mib=rss_setup,
        peak_rss_mib=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
        load_before=load_before,
        load_after=load_after,
    )
    if sections is not None:
        total = float(secs.sum())
        parts = {k: v for k, v in sections.total.items()}
        parts["other (untimed Python in the frame loop)"] = total - sum(parts.values())
        out["sections"] = {
            k: {"seconds_per_frame": v / secs.size, "percent": 100.0 * v / total}
            for k, v in sorted(parts.items(), key=lambda kv: -kv[1])
        }
        out["section_calls_per_frame"] = {k: c / secs.size for k, c in sections.calls.items()}
    if cprof is not None:
        out["cprofile"] = cprof
    return out


def _rss_mib() -> float | None:
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


# ----------------------------------------------------------------------------- the driver


def spawn(spec: dict, env_extra: dict[str, str], timeout: float) -> dict:
    """Run one configuration in a fresh worker process."""
    env = dict(os.environ)
    for k, v in env_extra.items():
        if v is None:
            env.pop(k, None)
        else:
            env[k] = v
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", json.dumps(spec)]
    try:
        proc = subprocess.run(
            cmd, capture_output=True, text=True, env=env, timeout=timeout, check=False
        )
    except subprocess.TimeoutExpired:
        return dict(spec, failed=f"timed out after {timeout:.0f} s")
    for line in proc.stdout.splitlines():
        if line.startswith(RESULT):
            return json.loads(line[len(RESULT) :])
    return dict(spec, failed=(proc.stderr or proc.stdout)[-2000:])


def label(r: dict) -> str:
    lab = f"{r['space']}{r['particles']}@{r['size']}"
    if len(r.get("seeds", [0])) > 1:
        lab += f" x{len(r['seeds'])} seeds"
    if r.get("dtype") == "float64":
        lab += " f64"
    if r.get("impl") == "reference":
        lab += " reference loop"
    elif r.get("variant") == "straightforward":
        lab += " straightforward"
    return lab


def fmt_row(r: dict) -> str:
    if r.get("failed"):
        return f"{label(r):<40} FAILED: {r['failed'].strip().splitlines()[-1][:120]}"
    mpj = "-" if r.get("mpjpe_mm") is None else f"{r['mpjpe_mm']:.1f}"
    if r.get("mpjpe_sd_mm") is not None:
        mpj += f"+-{r['mpjpe_sd_mm']:.0f}"
    pol = r.get("omp_wait_policy") or "default"
    return (
        f"{label(r):<40} {r['tracked_frames']:>4} fr  thr {r['threads_used']} {pol:<8} "
        f"{1e3 * r['seconds_per_frame_median']:>9.1f} ms  {r['fps_median']:>7.2f} fps  "
        f"mean {1e3 * r['seconds_per_frame_mean']:>9.1f} ms  mpjpe {mpj:>10} mm  "
        f"peak {r['peak_rss_mib']:>6.0f} MiB  load {r['load_before'][0]:.2f}->{r['load_after'][0]:.2f}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100, help="tracked frames of the main runs")
    ap.add_argument("--sweep-frames", type=int, default=30, help="tracked frames of the sweep")
    ap.add_argument("--reference-frames", type=int, default=10, help="frames of the loop runs")
    ap.add_argument("--threads", type=int, default=2, help="torch threads of the main runs")
    ap.add_argument(
        "--omp-wait",
        default="PASSIVE",
        help="OMP_WAIT_POLICY of the worker processes ('default' leaves it unset)",
    )
    ap.add_argument("--quick", action="store_true", help="few frames, sweep up to 1000 particles")
    ap.add_argument("--profile", action="store_true", help="also profile ee25 and fp5000")
    ap.add_argument(
        "--only", nargs="*", help="sections to run: main accuracy sweep reference threads"
    )
    ap.add_argument("--append", action="store_true", help="add the rows to those already in --out")
    ap.add_argument("--seeds", type=int, default=5, help="seeds of the ee main runs (accuracy)")
    ap.add_argument("--fp-seeds", type=int, default=2, help="seeds of the fp5000 main runs")
    ap.add_argument("--timeout", type=float, default=1800.0, help="seconds per configuration")
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "bench.json")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    args = ap.parse_args()

    if args.worker:
        print(RESULT + json.dumps(run_one(json.loads(args.worker))), flush=True)
        return

    if args.quick:
        args.frames, args.sweep_frames, args.reference_frames = 20, 10, 3
        args.seeds, args.fp_seeds = 2, 1
    sweep = [p for p in SWEEP if not args.quick or p <= 1000]
    parts = set(args.only or ["main", "accuracy", "sweep", "reference", "threads"])
    policy = None if args.omp_wait.lower() == "default" else args.omp_wait
    env = {"OMP_WAIT_POLICY": policy}
    info = machine()
    info.update(load_at_start=load(), omp_wait_policy=policy, threads=args.threads)
    print(json.dumps(info, indent=1), flush=True)
    for size in SIZES:
        sequence_dir(size, max(args.frames, args.sweep_frames) + 1)

    base = {"seeds": [0], "threads": args.threads, "impl": "batched", "variant": "optimised"}
    rows: list[dict] = []

    def go(spec: dict, extra_env: dict | None = None) -> dict:
        r = spawn(dict(base, **spec), env if extra_env is None else extra_env, args.timeout)
        print(fmt_row(r), flush=True)
        rows.append(r)
        return r

    main_cfgs = [("ee", 25, "320x240"), ("ee", 25, "640x480"), ("fp", 5000, "320x240")]
    if "main" in parts:
        print("\n# targets (optimised, then the straightforward paths it replaces)")
        for space, P, size in main_cfgs:
            seeds = list(range(args.seeds if space == "ee" else args.fp_seeds))
            for variant in VARIANTS:
                go(
                    dict(
                        space=space, particles=P, size=size, frames=args.frames, variant=variant,
                        seeds=seeds, section="main",
                    )
                )  # fmt: skip
    if "accuracy" in parts:
        print("\n# accuracy in float64: optimised and straightforward paths, same seed")
        for space, P, size, frames in (
            ("ee", 25, "320x240", args.frames),
            ("ee", 25, "640x480", args.frames),
            ("fp", 5000, "320x240", args.sweep_frames),
        ):
            for variant in VARIANTS:
                go(
                    dict(
                        space=space, particles=P, size=size, frames=frames, variant=variant,
                        dtype="float64", section="accuracy",
                    )
                )  # fmt: skip
    if "reference" in parts:
        print("\n# per-particle numpy/OpenCV reference loop beside the batched tracker")
        for space, P in (("ee", 25), ("fp", 100)):
            for impl in ("batched", "reference"):
                go(
                    dict(
                        space=space, particles=P, size="320x240", frames=args.reference_frames,
                        impl=impl, section="reference",
                    )
                )  # fmt: skip
    if "sweep" in parts:
        print(f"\n# particle sweep, {args.sweep_frames} frames at 320x240")
        for space in ("ee", "fp"):
            for P in sweep:
                go(
                    dict(
                        space=space, particles=P, size="320x240", frames=args.sweep_frames,
                        section="sweep",
                    )
                )  # fmt: skip
    if "threads" in parts:
        print("\n# threads and OpenMP wait policy")
        for space, P in (("ee", 25), ("fp", 5000)):
            frames = args.sweep_frames
            for thr, pol in ((1, None), (2, None), (2, "PASSIVE")):
                go(
                    dict(
                        space=space, particles=P, size="320x240", frames=frames, threads=thr,
                        section="threads",
                    ),
                    {"OMP_WAIT_POLICY": pol},
                )  # fmt: skip
    if args.profile:
        print("\n# profiles")
        for space, P in (("ee", 25), ("fp", 5000)):
            frames = args.frames if space == "ee" else max(5, args.sweep_frames)
            spec = dict(space=space, particles=P, size="320x240", frames=frames, section="profile")
            r = go(dict(spec, sections=True))
            for k, v in r.get("sections", {}).items():
                print(f"    {k:<48} {1e3 * v['seconds_per_frame']:>8.2f} ms  {v['percent']:5.1f} %")
            r = go(dict(spec, cprofile=True))
            print(r.get("cprofile", ""))

    if args.append and args.out.is_file():
        old = json.loads(args.out.read_text())
        done = {json.dumps(_key(r)) for r in rows}
        rows = [r for r in old["rows"] if json.dumps(_key(r)) not in done] + rows
        info = dict(old["machine"], appended=info)
    summary = summarise(rows)
    for line in summary["lines"]:
        print(line)
    plot_sweep(summary["data"], args.out.with_name("bench_particles.png"))
    info["load_at_end"] = load()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"machine": info, "rows": rows, "summary": summary["data"]}, indent=1)
    )
    print(f"wrote {args.out}")


def plot_sweep(data: dict, path: Path) -> None:
    """Seconds per frame against particles, both spaces, log-log, with a linear guide."""
    sweeps = {k: v for k, v in data.items() if k.startswith("sweep_")}
    if not sweeps:
        return
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.6))
    for k, v in sweeps.items():
        ax.loglog(v["particles"], v["seconds_per_frame"], "o-", label=k.replace("sweep_", ""))
        p0, t0 = v["particles"][-1], v["seconds_per_frame"][-1]
        ax.loglog([v["particles"][0], p0], [t0 * v["particles"][0] / p0, t0], ":", color="grey")
    ax.set_xlabel("particles")
    ax.set_ylabel("seconds per frame (median)")
    ax.set_title("tracking time per frame, 320x240 (dotted: linear)")
    ax.legend()
    ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


def _key(r: dict) -> list:
    return [r.get(k) for k in ("section", "space", "particles", "size", "variant", "impl")] + [
        r.get("threads"),
        r.get("dtype"),
        r.get("omp_wait_policy"),
        bool(r.get("sections")),
        bool(r.get("cprofile")),
    ]


def summarise(rows: list[dict]) -> dict:
    """Ratios measured side by side: optimised vs straightforward, loop vs batched, the sweep."""
    ok = [r for r in rows if not r.get("failed")]
    lines, data = ["\n# summary"], {}

    def find(section, **kw):
        for r in ok:
            if r.get("section") == section and all(r.get(k) == v for k, v in kw.items()):
                return r
        return None

    for space, P, size in (("ee", 25, "320x240"), ("ee", 25, "640x480"), ("fp", 5000, "320x240")):
        a = find("main", space=space, particles=P, size=size, variant="optimised")
        b = find("main", space=space, particles=P, size=size, variant="straightforward")
        if a and b:
            sp = b["seconds_per_frame_median"] / a["seconds_per_frame_median"]
            err = (
                None
                if a["mpjpe_mm"] is None or b["mpjpe_mm"] is None
                else a["mpjpe_mm"] / b["mpjpe_mm"]
            )
            key = f"{space}{P}@{size}"
            data[key] = {
                "fps": a["fps_median"],
                "fps_straightforward": b["fps_median"],
                "speedup_vs_straightforward": sp,
                "mpjpe_mm": [a["mpjpe_mm"], b["mpjpe_mm"]],
                "mpjpe_sd_mm": [a.get("mpjpe_sd_mm"), b.get("mpjpe_sd_mm")],
                "seeds": len(a.get("per_seed", [])),
                "error_ratio": err,
            }
            lines.append(
                f"{key:<16} {a['fps_median']:7.2f} fps, {sp:5.2f}x the straightforward path; "
                f"error {a['mpjpe_mm']:.1f} vs {b['mpjpe_mm']:.1f} mm over "
                f"{len(a.get('per_seed', []))} seeds, ratio {err if err is None else round(err, 3)}"
            )
    for space, P, size in (("ee", 25, "320x240"), ("ee", 25, "640x480"), ("fp", 5000, "320x240")):
        a = find("accuracy", space=space, particles=P, size=size, variant="optimised")
        b = find("accuracy", space=space, particles=P, size=size, variant="straightforward")
        if a and b and a["mpjpe_mm"] is not None and b["mpjpe_mm"] is not None:
            key = f"accuracy_f64_{space}{P}@{size}"
            data[key] = {"mpjpe_mm": [a["mpjpe_mm"], b["mpjpe_mm"]],
                         "error_ratio": a["mpjpe_mm"] / b["mpjpe_mm"]}  # fmt: skip
            lines.append(
                f"float64 {space}{P}@{size}: error {a['mpjpe_mm']:.3f} vs {b['mpjpe_mm']:.3f} mm, "
                f"ratio {a['mpjpe_mm'] / b['mpjpe_mm']:.4f}"
            )
    for space, P in (("ee", 25), ("fp", 100)):
        a = find("reference", space=space, particles=P, impl="batched")
        b = find("reference", space=space, particles=P, impl="reference")
        if a and b:
            ratio = b["seconds_per_frame_median"] / a["seconds_per_frame_median"]
            data[f"reference_{space}{P}"] = {"loop_over_batched": ratio}
            lines.append(f"reference loop {space}{P}: {ratio:.1f}x slower than batched")
    for space in ("ee", "fp"):
        pts = sorted(
            (r["particles"], r["seconds_per_frame_median"])
            for r in ok
            if r.get("section") == "sweep" and r["space"] == space
        )
        if len(pts) >= 2:
            # growth exponent between successive sizes: log(t2/t1) / log(P2/P1); <= 1 is linear
            import math

            exps = [
                math.log(t2 / t1) / math.log(p2 / p1) for (p1, t1), (p2, t2) in zip(pts, pts[1:])
            ]
            data[f"sweep_{space}"] = {
                "particles": [p for p, _ in pts],
                "seconds_per_frame": [t for _, t in pts],
                "us_per_particle": [1e6 * t / p for p, t in pts],
                "growth_exponents": exps,
            }
            lines.append(
                f"sweep {space}: exponents "
                + " ".join(f"{e:.2f}" for e in exps)
                + f" (max {max(exps):.2f}); us/particle at the largest P "
                f"{1e6 * pts[-1][1] / pts[-1][0]:.0f}"
            )
    return {"lines": lines, "data": data}


if __name__ == "__main__":
    main()
