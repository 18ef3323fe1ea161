"""Tables and figures of the paper comparison from the saved runs of ``run.py``.

Reads ``<runs>/<config>/<sequence>/seed<S>/metrics.json`` (and ``poses.npz`` with the
sequence's ground truth for the depth analysis and the figure) and writes into ``--out``:

- ``results.md`` / ``results.json``: per configuration, overall and per sequence, the mean
  3-D error (mm), the 2-D error (px), the jitter (mean joint acceleration, mm/frame^2),
  the lost frames and the seconds per frame, mean ± std over seeds; the per-joint 3-D
  error; the wrists' error split into depth (along the camera's optical axis) and image
  plane; the damping study (``ee25`` against ``ee25_damping1``). Run directories of other
  names (e.g. an earlier ``ee25_root100``) appear in the overall tables.
- ``fig4.png``: like the paper's Fig. 4, the estimated skeleton (cyan) and the ground
  truth (red) on frames 32, 94, 126, 196 of one sequence, one column per configuration.
- ``errors.png``: the per-frame 3-D error of that sequence, one line per configuration.

Usage::

    python experiments/paper_comparison/report.py [--sequence arm_circles_320x240]
        [--docs-figure docs/fig4.png]
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "outputs" / "paper_comparison"

METRICS: tuple[tuple[str, str, str], ...] = (
    ("mpjpe_mm", "3-D error (mm)", "{:.1f}"),
    ("mpjpe_2d_px", "2-D error (px)", "{:.2f}"),
    ("jitter_mm_per_frame2", "jitter (mm/frame²)", "{:.1f}"),
    ("lost_frames", "lost frames (of 199)", "{:.1f}"),
    ("seconds_per_frame", "s/frame", "{:.3f}"),
    ("mean_ess", "mean ESS", "{:.1f}"),
)
"""(metrics.json key, column title, format) of the main tables."""

MAIN = ("fp100", "fp5000", "ee25")
"""The paper's three configurations: the figure's columns and the per-sequence tables."""
ORDER = (*MAIN, "ee25_damping1", "ee25_root100", "ee25_damping1_root100")
DAMPING_PAIRS = (("ee25", "ee25_damping1"), ("ee25_root100", "ee25_damping1_root100"))
"""(damping 0.5, damping 1) configuration pairs of the damping study."""
LABELS = {
    "fp100": "full pose, 100",
    "fp5000": "full pose, 5000",
    "ee25": "end-effector, 25",
    "ee25_damping1": "end-effector, 25, damping 1",
    "ee25_root100": "end-effector, 25, root stiffness 100",
    "ee25_damping1_root100": "end-effector, 25, damping 1, root stiffness 100",
}
FIG_FRAMES = (32, 94, 126, 196)
WRISTS = ("l_wrist", "r_wrist")
EST_COLOR = (0, 255, 255)  # cyan: the subject wears green and red
GT_COLOR = (255, 0, 0)


# ----------------------------------------------------------------------------- loading


def load_runs(runs: Path) -> list[dict[str, Any]]:
    """Every finished run: ``{"config", "dir", "seq", "seed", "m": metrics}``."""
    out = []
    for f in sorted(runs.glob("*/*/seed*/metrics.json")):
        m = json.loads(f.read_text())
        if m.get("error") or m.get("mpjpe_mm") is None:
            print(f"skipping {f.parent}: {m.get('error') or 'no ground truth'}")
            continue
        cfg, seq, sd = f.parent.relative_to(runs).parts
        out.append({"config": cfg, "dir": f.parent, "seq": seq, "seed": int(sd[4:]), "m": m})
    return out


def configs_of(runs: list[dict]) -> list[str]:
    present = {r["config"] for r in runs}
    return [c for c in ORDER if c in present] + sorted(present - set(ORDER))


# ----------------------------------------------------------------------------- statistics


def _mean_std(x: list[float]) -> tuple[float, float | None, int]:
    a = np.asarray(x, dtype=float)
    return float(a.mean()), (float(a.std(ddof=1)) if a.size > 1 else None), int(a.size)


def summarise(runs: list[dict], sequences: list[str] | None = None) -> dict[str, Any]:
    """Mean ± std over seeds of every metric, for the runs of one configuration.

    The mean is over all ``(sequence, seed)`` runs on ``sequences`` (default: all the
    configuration has). The std is over seeds of the per-seed mean across those sequences,
    counting only seeds that cover every one of them (``None`` with fewer than two).
    """
    if sequences is not None:
        runs = [r for r in runs if r["seq"] in sequences]
    seqs = sorted({r["seq"] for r in runs})
    by_seed: dict[int, dict[str, dict]] = defaultdict(dict)
    for r in runs:
        by_seed[r["seed"]][r["seq"]] = r["m"]
    full = [s for s, d in by_seed.items() if len(d) == len(seqs)]
    res: dict[str, Any] = {"sequences": len(seqs), "runs": len(runs), "seeds": len(full)}
    for key, _, _ in METRICS:
        mean = float(np.mean([r["m"][key] for r in runs]))
        per_seed = [np.mean([by_seed[s][q][key] for q in seqs]) for s in full]
        std = float(np.std(per_seed, ddof=1)) if len(per_seed) > 1 else None
        res[key] = {"mean": mean, "std": std}
    return res


def per_sequence(runs: list[dict]) -> dict[str, dict[str, Any]]:
    """``{sequence: {metric: {"mean", "std", "n"}}}`` over seeds."""
    out: dict[str, dict[str, Any]] = {}
    for seq in sorted({r["seq"] for r in runs}):
        rs = [r for r in runs if r["seq"] == seq]
        out[seq] = {"seeds": len(rs)}
        for key, _, _ in METRICS:
            m, s, _ = _mean_std([r["m"][key] for r in rs])
            out[seq][key] = {"mean": m, "std": s}
    return out


def per_joint(runs: list[dict]) -> dict[str, float]:
    """Mean over runs of ``per_joint_mpjpe_mm``."""
    names = list(runs[0]["m"]["per_joint_mpjpe_mm"])
    return {n: float(np.mean([r["m"]["per_joint_mpjpe_mm"][n] for r in runs])) for n in names}


def depth_split(run: dict, seq_root: Path, cache: dict) -> dict[str, float]:
    """Mean error of the wrists and of all joints along the optical axis and across it (mm).

    The error ``R (x_est - x_gt)`` in camera axes splits into ``|e_z|`` (depth, what one
    camera cannot see) and ``|(e_x, e_y)|`` (image plane), averaged over frames ``1..``;
    also the pelvis-aligned error (both skeletons translated to put the pelvis at the
    origin: the pose without the global position).
    """
    from eetorch.data import load_sequence
    from eetorch.data.sequence import STANDARD_JOINTS

    seq = cache.get(run["seq"])
    if seq is None:
        seq = cache[run["seq"]] = load_sequence(seq_root / run["seq"])
    est = np.load(run["dir"] / "poses.npz")["joints3d"][1:]
    gt = seq.gt_joints[1 : 1 + len(est)]
    R = np.asarray(seq.camera_dict["R"], dtype=float).reshape(3, 3)
    e = (est - gt) @ R.T * 1000.0
    wi = [STANDARD_JOINTS.index(n) for n in WRISTS]
    pi = STANDARD_JOINTS.index("pelvis")
    rel = 1000.0 * ((est - est[:, pi : pi + 1]) - (gt - gt[:, pi : pi + 1]))
    return {
        "pelvis_aligned_mm": float(np.nanmean(np.linalg.norm(rel, axis=-1))),
        "pelvis_aligned_wrist_mm": float(np.nanmean(np.linalg.norm(rel[:, wi], axis=-1))),
        "wrist_depth_mm": float(np.nanmean(np.abs(e[:, wi, 2]))),
        "wrist_image_plane_mm": float(np.nanmean(np.linalg.norm(e[:, wi, :2], axis=-1))),
        "all_depth_mm": float(np.nanmean(np.abs(e[..., 2]))),
        "all_image_plane_mm": float(np.nanmean(np.linalg.norm(e[..., :2], axis=-1))),
    }


# ----------------------------------------------------------------------------- markdown


def _cell(v: dict, fmt: str) -> str:
    s = fmt.format(v["mean"])
    return s if v["std"] is None else f"{s} ± {fmt.format(v['std'])}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def overall_table(summary: dict[str, dict]) -> str:
    header = ["configuration", "sequences", "seeds", *[t for _, t, _ in METRICS]]
    rows = [
        [LABELS.get(c, c), str(s["sequences"]), str(s["seeds"])]
        + [_cell(s[k], f) for k, _, f in METRICS]
        for c, s in summary.items()
    ]
    return _table(header, rows)


def sequence_table(seqs: dict[str, dict[str, dict]], configs: list[str], key: str, fmt: str) -> str:
    names = sorted({q for c in configs for q in seqs[c]})
    rows = []
    for q in names:
        row = [q.removesuffix("_320x240")]
        for c in configs:
            v = seqs[c].get(q)
            row.append("–" if v is None else _cell(v[key], fmt))
        rows.append(row)
    return _table(["sequence", *[LABELS.get(c, c) for c in configs]], rows)


# ----------------------------------------------------------------------------- figures


def fig4(
    runs: list[dict],
    seq_root: Path,
    sequence: str,
    configs: list[str],
    path: Path,
    frames=FIG_FRAMES,
    seed: int = 0,
    crop: bool = True,
    scale: int = 2,
    compact: bool = False,
) -> Path | None:
    """Overlays of the estimate (cyan) and the truth (red): rows frames, columns configs.

    The cells are cropped to the skeletons' region (``crop``) and enlarged ``scale`` times
    before drawing; ``compact`` median-filters each frame and reduces it to 32 colours before drawing (a PNG
    a few times smaller, for the documentation; the skeletons keep their colours).
    """
    import cv2

    from eetorch.data import load_sequence
    from eetorch.viz import draw_skeleton, project_numpy

    pick = {}
    for c in configs:
        rs = sorted(
            (r for r in runs if r["config"] == c and r["seq"] == sequence), key=lambda r: r["seed"]
        )
        rs = [r for r in rs if r["seed"] == seed] or rs
        if rs:
            pick[c] = rs[0]
    if not pick:
        print(f"no runs on {sequence}: no figure")
        return None
    seq = load_sequence(seq_root / sequence)
    frames = [f for f in frames if f < seq.num_frames]
    uv_gt = project_numpy(seq.camera, seq.gt_joints)
    uvs = {
        c: project_numpy(seq.camera, np.load(r["dir"] / "poses.npz")["joints3d"])
        for c, r in pick.items()
    }
    W, H = seq.image_size
    x0, y0, x1, y1 = 0, 0, W, H
    if crop:  # the region the skeletons occupy on the chosen frames, with a margin
        pts = np.concatenate(
            [uv_gt[frames].reshape(-1, 2)] + [u[frames].reshape(-1, 2) for u in uvs.values()]
        )
        pts = pts[np.isfinite(pts).all(1)]
        m = 0.08 * max(W, H)
        x0, y0 = (max(0, int(v - m)) for v in pts.min(0))
        x1, y1 = (min(s, int(v + m)) for v, s in zip(pts.max(0), (W, H)))
    off = np.array([x0, y0], dtype=float)
    cells = []
    for t in frames:
        row = []
        for c in pick:
            img = np.ascontiguousarray(seq.frames[t][y0:y1, x0:x1])
            if compact:  # denoise and palette the frame only (before drawing): small PNG
                from PIL import Image

                pal = Image.fromarray(cv2.medianBlur(img, 5)).quantize(32, dither=Image.Dither.NONE)
                img = np.array(pal.convert("RGB"))
                img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
            else:
                img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
            draw_skeleton(img, (uv_gt[t] - off) * scale, GT_COLOR)
            draw_skeleton(img, (uvs[c][t] - off) * scale, EST_COLOR)
            cv2.putText(
                img,
                f"frame {t}",
                (4, 16),
                cv2.FONT_HERSHEY_SIMPLEX,
                0.45,
                (255, 255, 255),
                1,
                cv2.LINE_AA,
            )
            row.append(np.pad(img, ((2, 2), (2, 2), (0, 0)), constant_values=255))
        cells.append(np.concatenate(row, axis=1))
    grid = np.concatenate(cells, axis=0)
    cw = grid.shape[1] // len(pick)
    head = np.full((28, grid.shape[1], 3), 255, np.uint8)
    for i, c in enumerate(pick):
        lab = LABELS.get(c, c)
        (tw, _), _ = cv2.getTextSize(lab, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
        cv2.putText(
            head,
            lab,
            (i * cw + (cw - tw) // 2, 19),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            (0, 0, 0),
            1,
            cv2.LINE_AA,
        )
    foot = np.full((22, grid.shape[1], 3), 255, np.uint8)
    note = f"{sequence}, seed {seed}: estimate cyan, ground truth red"
    cv2.putText(foot, note, (6, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    out = np.concatenate([head, grid, foot], axis=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    return path


def error_plot(
    runs: list[dict], sequence: str, configs: list[str], path: Path, seed: int = 0
) -> Path | None:
    """Per-frame mean 3-D error of one sequence, one line per configuration (one seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3))
    drew = False
    for c in configs:
        rs = [r for r in runs if r["config"] == c and r["seq"] == sequence and r["seed"] == seed]
        if rs:
            e = np.array([np.nan if v is None else v for v in rs[0]["m"]["per_frame_mpjpe_mm"]])
            ax.plot(e, lw=1.1, label=LABELS.get(c, c))
            drew = True
    if not drew:
        plt.close(fig)
        return None
    ax.axhline(150, color="r", ls="--", lw=0.8, label="lost (150 mm)")
    for t in FIG_FRAMES:
        ax.axvline(t, color="0.7", lw=0.6)
    ax.set_xlabel("frame")
    ax.set_ylabel("mean 3-D joint error (mm)")
    ax.set_title(f"{sequence}, seed {seed}")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ----------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=OUT / "runs")
    ap.add_argument("--suite", type=Path, default=OUT / "suite")
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument(
        "--timing",
        type=Path,
        default=OUT / "timing",
        help="runs of run.py --jobs 1 --max-frames N (one process, same code): the speed table",
    )
    ap.add_argument(
        "--sequence", default="shoulder_abduction_320x240", help="the figure's sequence"
    )
    ap.add_argument("--docs-figure", type=Path, default=None, help="also write the figure here")
    args = ap.parse_args(argv)

    runs = load_runs(args.runs)
    if not runs:
        raise SystemExit(f"no finished runs under {args.runs}")
    configs = configs_of(runs)
    main_cfgs = [c for c in MAIN if c in configs]
    by_cfg = {c: [r for r in runs if r["config"] == c] for c in configs}
    common = sorted(set.intersection(*({r["seq"] for r in by_cfg[c]} for c in main_cfgs)))

    cache: dict = {}
    depth = {}
    for c in configs:
        d = [depth_split(r, args.suite, cache) for r in by_cfg[c]]
        depth[c] = {k: float(np.mean([x[k] for x in d])) for k in d[0]}
    from eetorch.metrics import jitter

    gt_jitter = {
        q: 1000.0 * jitter(s.gt_joints) for q, s in sorted(cache.items()) if s.gt_joints is not None
    }

    res: dict[str, Any] = {
        "overall": {c: summarise(by_cfg[c]) for c in configs},
        "common_sequences": common,
        "overall_common": {c: summarise(by_cfg[c], common) for c in main_cfgs},
        "overall_common_exercises": {
            c: summarise(by_cfg[c], [q for q in common if not q.startswith("bvh_")])
            for c in main_cfgs
        },
        "per_sequence": {c: per_sequence(by_cfg[c]) for c in configs},
        "per_joint_mm": {c: per_joint(by_cfg[c]) for c in configs},
        "depth_split_mm": depth,
        "ground_truth_jitter_mm_per_frame2": gt_jitter,
    }
    res["damping"] = {}
    for base, damped in DAMPING_PAIRS:
        damp_seqs = sorted({r["seq"] for r in by_cfg.get(damped, [])})
        if damp_seqs and base in by_cfg:
            res["damping"][damped] = {
                "sequences": damp_seqs,
                base: per_sequence(
                    [r for r in by_cfg[base] if r["seq"] in damp_seqs and r["seed"] == 0]
                ),
                damped: per_sequence([r for r in by_cfg[damped] if r["seed"] == 0]),
            }

    md = ["# Paper comparison: results", ""]
    md += [
        "## Overall (every sequence each configuration ran)",
        "",
        overall_table(res["overall"]),
        "",
    ]
    md += [
        f"## Overall on the {len(common)} sequences every configuration ran",
        "",
        ", ".join(q.removesuffix("_320x240") for q in common),
        "",
        overall_table(res["overall_common"]),
        "",
        "The same without the BVH (motion-capture) sequence:",
        "",
        overall_table(res["overall_common_exercises"]),
        "",
    ]
    seqs = res["per_sequence"]
    for key, title, fmt in METRICS:
        md += [f"## Per sequence: {title}", "", sequence_table(seqs, main_cfgs, key, fmt), ""]
    md += ["## Ground-truth jitter (mm/frame²), for reference", ""]
    md += [
        _table(
            ["sequence", "jitter"],
            [[q.removesuffix("_320x240"), f"{v:.1f}"] for q, v in gt_jitter.items()],
        ),
        "",
    ]
    names = list(next(iter(res["per_joint_mm"].values())))
    md += ["## Per-joint 3-D error (mm), mean over runs", ""]
    md += [
        _table(
            ["configuration", *names],
            [
                [LABELS.get(c, c), *[f"{v:.0f}" for v in pj.values()]]
                for c, pj in res["per_joint_mm"].items()
            ],
        ),
        "",
    ]
    split_cols = {
        "wrist_depth_mm": "wrists: depth",
        "wrist_image_plane_mm": "wrists: image plane",
        "all_depth_mm": "all joints: depth",
        "all_image_plane_mm": "all joints: image plane",
        "pelvis_aligned_mm": "pelvis-aligned: all joints",
        "pelvis_aligned_wrist_mm": "pelvis-aligned: wrists",
    }
    md += ["## 3-D error along the optical axis (depth), in the image plane, pelvis-aligned (mm)"]
    md += [
        "",
        _table(
            ["configuration", *split_cols.values()],
            [[LABELS.get(c, c), *[f"{d[k]:.0f}" for k in split_cols]] for c, d in depth.items()],
        ),
        "",
    ]
    for base, damped in DAMPING_PAIRS:
        if damped not in res["damping"]:
            continue
        dm = res["damping"][damped]
        rows = []
        for q in dm["sequences"]:
            a, b = dm[base].get(q), dm[damped][q]
            rows.append(
                [q.removesuffix("_320x240")]
                + [
                    ("–" if a is None else f.format(a[k]["mean"])) + " / " + f.format(b[k]["mean"])
                    for k, _, f in METRICS[:4]
                ]
            )
        md += [
            f"## Damping study, seed 0: damping 0.5 / 1.0 (the paper's model): {base} / {damped}",
            "",
            _table(["sequence", *[t for _, t, _ in METRICS[:4]]], rows),
            "",
        ]

    timing = load_runs(args.timing) if args.timing.is_dir() else []
    if timing:
        res["timing"] = {
            c: {
                "seconds_per_frame": float(np.mean([r["m"]["seconds_per_frame"] for r in rs])),
                "frames": rs[0]["m"]["num_frames"],
                "sequences": sorted({r["seq"] for r in rs}),
            }
            for c in configs_of(timing)
            if (rs := [r for r in timing if r["config"] == c])
        }
        t_rows = [
            [
                LABELS.get(c, c),
                ", ".join(q.removesuffix("_320x240") for q in t["sequences"]),
                str(t["frames"]),
                f"{t['seconds_per_frame']:.3f}",
                f"{200 * t['seconds_per_frame']:.0f}",
            ]
            for c, t in res["timing"].items()
        ]
        md += [
            "## Speed: one process, one thread, the configurations one after the other",
            "",
            _table(["configuration", "sequence", "frames", "s/frame", "s per 200 frames"], t_rows),
            "",
        ]

    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "results.md").write_text("\n".join(md))
    (args.out / "results.json").write_text(json.dumps(res, indent=2))
    print("\n".join(md))

    fig = fig4(runs, args.suite, args.sequence, main_cfgs, args.out / "fig4.png")
    error_plot(runs, args.sequence, main_cfgs, args.out / "errors.png")
    if fig is not None and args.docs_figure is not None:
        fig4(runs, args.suite, args.sequence, main_cfgs, args.docs_figure, compact=True)
    for p in (fig, args.out / "errors.png", args.docs_figure):
        if p is not None and Path(p).exists():
            print(f"wrote {p} ({Path(p).stat().st_size / 1024:.0f} KB)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
