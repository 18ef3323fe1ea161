"""Tables and plots over many runs: ``python -m eetorch.report DIR [DIR ...]``.

Reads every ``metrics.json`` under the given folders (Hydra multirun folders, or any
folders of runs) and writes into ``--out`` (default ``<first DIR>/report``):

- ``report.csv`` / the per-sequence table of ``report.md``: one row per (group, sequence,
  configuration), the mean and standard deviation over seeds (sample std, ``ddof=1``; empty
  with one seed) of the 3-D error, PA-MPJPE, 2-D error, the clinical-angle error
  (``angle_mae_deg``: elbow flexion, ISB shoulder elevation and trunk inclination, degrees,
  :func:`eetorch.metrics.angle_mae`) and the elbow flexion's alone
  (``elbow_flexion_mae_deg``), jitter, lost frames, seconds per frame and mean ESS (the
  columns of :data:`METRICS`). A metric a run does not have (e.g. ``pa_mpjpe_mm`` in older
  runs, or every error without ground truth) is ``n/a`` in the tables, empty in the CSVs
  and ``null`` in ``report.json``.
- Older runs: a ``metrics.json`` written before the clinical-angle errors existed (without
  ``angle_mae_deg``) gets its missing error keys recomputed on loading
  (:func:`recompute_errors`: the run's ``poses.npz``, the ground truth and camera of the
  sequence at its ``sequence_path``, and :func:`eetorch.metrics.error_metrics`); keys the
  run has are kept, nothing is written back (``experiments/rescore.py`` does that). Where
  ``poses.npz`` or the sequence is gone, the missing keys stay ``n/a``.
- ``aggregate.csv`` / the aggregate table: per (group, configuration), the mean over
  sequences of the per-sequence means and their standard deviation across sequences.
- the same statistics of the per-joint errors of shoulders, elbows and wrists
  (:data:`JOINT_METRICS`, from ``per_joint_mpjpe_mm``) in two tables of their own, and as
  ``per_joint_mpjpe_mm.<joint>_mean`` ... columns of the CSVs.
- ``error_vs_particles.png``, ``angle_error_vs_particles.png``, ``spf_vs_particles.png``,
  ``error_vs_time.png`` (the configurations on the cheaper-and-better front are joined),
  ``per_frame/<sequence>.png``.
- ``index.html``: the tables and plots on one self-contained page (relative image links);
  ``report.json``: the same numbers for scripts.

A *configuration* is everything in the run's resolved config (``metrics.json`` ``config``)
except the seed, the sequence and the output switches; configurations of one space that
differ in more than the particle count are told apart by the differing keys
(e.g. ``space.damping=1.0``). Groups come from ``--group-by`` (default: whichever of
``split``, ``tag``, ``variant`` some sequence has): a sequence tag
(``eetorch.sweep.sequence_tags``), a metrics key, or a dotted config key. Runs that stopped with an error are counted, listed, and left out
of the statistics.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import html
import json
import math
import sys
import zipfile
from collections import defaultdict
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.sweep import atomic_path

METRICS: tuple[tuple[str, str, str], ...] = (
    ("mpjpe_mm", "3-D error (mm)", "{:.1f}"),
    ("pa_mpjpe_mm", "PA-MPJPE (mm)", "{:.1f}"),
    ("arm_pelvis_aligned_mm", "arms, pelvis-aligned (mm)", "{:.1f}"),
    ("depth_error_mm", "depth part (mm)", "{:.1f}"),
    ("plane_error_mm", "image-plane part (mm)", "{:.1f}"),
    ("mpjpe_2d_px", "2-D error (px)", "{:.2f}"),
    ("angle_mae_deg", "angle error (°)", "{:.1f}"),
    ("elbow_flexion_mae_deg", "elbow flexion error (°)", "{:.1f}"),
    ("jitter_mm_per_frame2", "jitter (mm/frame²)", "{:.1f}"),
    ("lost_frames", "lost frames", "{:.1f}"),
    ("seconds_per_frame", "s/frame", "{:.4f}"),
    ("mean_ess", "ESS", "{:.1f}"),
)
"""(metrics.json key, column title, number format) of the tables."""

JOINT_METRICS: tuple[tuple[str, str, str], ...] = tuple(
    (f"per_joint_mpjpe_mm.{side}_{joint}", f"{side}_{joint} (mm)", "{:.1f}")
    for joint in ("shoulder", "elbow", "wrist")
    for side in ("l", "r")
)
"""Per-joint 3-D errors of the arm joints (``metrics.json`` ``per_joint_mpjpe_mm``), listed in
tables of their own: the keypoint sets of converted data sets give shoulders, elbows and
wrists directly, head and neck only approximately (``docs/data.md``)."""

ALL_METRICS = METRICS + JOINT_METRICS
"""Every column of the CSV and JSON outputs."""

NOT_CONFIG = ("seed", "sequence", "outputs")
"""Config keys that do not make a configuration (a row's seeds and sequences vary them)."""

CANNOT_RECOMPUTE: tuple[type[Exception], ...] = (OSError, ValueError, KeyError, zipfile.BadZipFile)
"""What :func:`recompute_errors` raises for a run it cannot rescore (a missing file, a
sequence that breaks the format, an unreadable or incomplete ``poses.npz``)."""

AUTO_GROUPS = ("split", "tag", "variant")
"""Tags grouped by when ``--group-by auto`` finds them on some sequence (the synthetic
suites: ``split`` dev/test, the mocap suite's variant ``tag``)."""


# ----------------------------------------------------------------------------- loading


@dataclass
class Run:
    """One finished run: its directory, metrics and what the report groups it by."""

    dir: Path
    metrics: dict[str, Any]
    sequence: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    config_id: str = ""
    group: tuple[str, ...] = ()
    recomputed: bool = False

    @property
    def seed(self) -> int:
        return int(self.metrics.get("seed", 0))

    @property
    def failed(self) -> bool:
        return bool(self.metrics.get("error"))


def _canonical(d: Any) -> str:
    return json.dumps(d, sort_keys=True, separators=(",", ":"))


def configuration(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The configuration of a run: its config without :data:`NOT_CONFIG`.

    Runs written before ``metrics.json`` carried the config fall back to space and particles.
    """
    cfg = metrics.get("config")
    if not isinstance(cfg, Mapping):
        return {"space": {"name": metrics.get("space")}, "particles": metrics.get("particles")}
    return {k: v for k, v in cfg.items() if k not in NOT_CONFIG}


def find_runs(dirs: Iterable[str | Path]) -> list[Path]:
    """Run directories (with a ``metrics.json``) under ``dirs``, hidden folders skipped."""
    seen: dict[Path, None] = {}
    for d in dirs:
        base = Path(d)
        if not base.exists():
            raise FileNotFoundError(f"{base} does not exist")
        files = [base / "metrics.json"] if (base / "metrics.json").is_file() else []
        files += sorted(base.rglob("*/metrics.json"))
        for f in files:
            rel = f.parent.relative_to(base).parts if f.parent != base else ()
            if any(p.startswith(".") for p in rel):
                continue
            seen.setdefault(f.parent.resolve(), None)
    return list(seen)


def _sequence_names(runs: list[Run]) -> None:
    """``run.sequence``: the sequence directory's name, with parents where names collide."""
    paths = {}
    for r in runs:
        p = r.metrics.get("sequence_path")
        paths[id(r)] = Path(p).parts if p else (str(r.metrics.get("sequence", "?")),)
    distinct = set(paths.values())
    depth = 1
    while depth < 8:
        names = {"/".join(p[-depth:]) for p in distinct}
        if len(names) == len(distinct):
            break
        depth += 1
    for r in runs:
        r.sequence = "/".join(paths[id(r)][-depth:])


def lookup(run: Run, key: str) -> Any:
    """A grouping value: a sequence tag, else a metrics key, else a dotted config key."""
    tags = run.metrics.get("tags") or {}
    if key in tags:
        return tags[key]
    if key in run.metrics and not isinstance(run.metrics[key], (dict, list)):
        return run.metrics[key]
    return _walk(run.metrics.get("config") or {}, key)


def _walk(node: Any, key: str) -> Any:
    """The value at dotted ``key`` in nested mappings, ``None`` where absent."""
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return None
        node = node[part]
    return node


def load_runs(dirs: Iterable[str | Path], group_by: Sequence[str] | str = "auto") -> list[Run]:
    """Every run under ``dirs`` (see :func:`find_runs`), with sequence, configuration, group.

    Args:
        dirs: folders of runs.
        group_by: keys of :func:`lookup`; ``"auto"`` is :data:`AUTO_GROUPS` found on some run;
            ``"none"`` or ``[]`` for no grouping.

    Returns:
        The runs; the same (sequence, configuration, seed) found twice is kept once. A run
        without ``angle_mae_deg`` (older than the clinical-angle errors) that did not fail
        has its missing error keys filled by :func:`recompute_errors` where it can
        (``Run.recomputed``); the files are not changed.
    """
    runs = []
    sequences: dict[str, tuple] = {}
    not_recomputed = 0
    for d in find_runs(dirs):
        try:
            m = json.loads((d / "metrics.json").read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            print(f"skipping {d}: unreadable metrics.json ({err})", file=sys.stderr)
            continue
        if not isinstance(m, dict):
            print(f"skipping {d}: metrics.json is not a JSON object", file=sys.stderr)
            continue
        recomputed = False
        if "angle_mae_deg" not in m and not m.get("error"):  # older than the angle errors
            try:
                for k, v in recompute_errors(d, m, sequences).items():
                    m.setdefault(k, v)
                recomputed = True
            except FileNotFoundError:
                not_recomputed += 1
            except CANNOT_RECOMPUTE as err:
                print(f"{d}: cannot recompute its error keys ({err})", file=sys.stderr)
                not_recomputed += 1
        cfg = configuration(m)
        runs.append(
            Run(
                d,
                m,
                config=cfg,
                config_id=hashlib.sha256(_canonical(cfg).encode()).hexdigest()[:10],
                recomputed=recomputed,
            )
        )
    if not_recomputed:
        print(
            f"{not_recomputed} older runs without the clinical-angle errors have no poses.npz "
            "or sequence to recompute them from: n/a",
            file=sys.stderr,
        )
    _sequence_names(runs)
    keys = resolve_group_by(runs, group_by)
    for r in runs:
        r.group = tuple("" if (v := lookup(r, k)) is None else str(v) for k in keys)
    unique: dict[tuple, Run] = {}
    for r in runs:
        k = (r.group, r.sequence, r.config_id, r.seed)
        if k in unique:
            print(f"duplicate run {r.dir} (same as {unique[k].dir}): counted once", file=sys.stderr)
            continue
        unique[k] = r
    return list(unique.values())


def recompute_errors(
    run_dir: str | Path,
    metrics: Mapping[str, Any],
    sequences: dict[str, tuple] | None = None,
) -> dict[str, Any]:
    """The error keys of a finished run, recomputed as the run computes them.

    :func:`eetorch.metrics.error_metrics` of the run's ``poses.npz`` against the ground
    truth (its first ``T`` frames) and with the camera of the sequence directory at
    ``metrics["sequence_path"]``.

    Args:
        run_dir: the run directory (holding ``poses.npz``).
        metrics: its ``metrics.json``.
        sequences: a cache ``{sequence directory: (ground truth or None, camera)}`` shared
            by the runs of one report, or ``None``.

    Returns:
        The keys of :func:`~eetorch.metrics.error_metrics` (errors ``None`` where the sequence
        has no ground truth).

    Raises:
        FileNotFoundError: no ``poses.npz``, no ``sequence_path``, or no sequence there.
        ValueError: the sequence breaks the format (:class:`~eetorch.data.SequenceFormatError`),
            or ``poses.npz`` has more frames than the sequence.
    """
    from eetorch.data import load_sequence
    from eetorch.exercise.analysis import to_standard
    from eetorch.metrics import error_metrics

    poses = Path(run_dir) / "poses.npz"
    if not poses.is_file():
        raise FileNotFoundError(f"{poses} not found")
    where = metrics.get("sequence_path")
    if not where or not (Path(where) / "sequence.json").is_file():
        raise FileNotFoundError(f"no sequence directory at sequence_path {where!r}")
    key = str(Path(where).resolve())
    cache = {} if sequences is None else sequences
    if key not in cache:
        seq = load_sequence(where)
        seq.close()
        cache[key] = (seq.gt_joints, seq.camera)
    gt, camera = cache[key]
    with np.load(poses, allow_pickle=False) as z:
        est = to_standard(z["joints3d"], [str(n) for n in z["joint_names"]])
    if gt is not None:
        if len(est) > len(gt):
            raise ValueError(f"{poses} has {len(est)} frames, the sequence {len(gt)}")
        gt = gt[: len(est)]
    return error_metrics(est, gt, camera)


def resolve_group_by(runs: Sequence[Run], group_by: Sequence[str] | str) -> list[str]:
    """The grouping keys: ``"auto"`` picks the :data:`AUTO_GROUPS` tags some run has."""
    if isinstance(group_by, str):
        if group_by == "auto":
            return [k for k in AUTO_GROUPS if any(k in (r.metrics.get("tags") or {}) for r in runs)]
        if group_by in ("", "none"):
            return []
        group_by = [g.strip() for g in group_by.split(",") if g.strip()]
    return list(group_by)


# ----------------------------------------------------------------------------- statistics


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def config_labels(configs: Mapping[str, Mapping[str, Any]]) -> dict[str, str]:
    """Short labels: the keys in which a configuration differs from others of its space.

    ``space.name`` and ``particles`` have their own columns and are not repeated.
    """
    flat = {cid: _flatten(c) for cid, c in configs.items()}
    by_space: dict[Any, list[str]] = defaultdict(list)
    for cid, f in flat.items():
        by_space[f.get("space.name")].append(cid)
    labels = {}
    for cids in by_space.values():
        keys = sorted(set().union(*(flat[c] for c in cids)) - {"space.name", "particles"})
        varying = [k for k in keys if len({_canonical(flat[c].get(k)) for c in cids}) > 1]
        for c in cids:
            labels[c] = " ".join(f"{k}={_short(flat[c].get(k))}" for k in varying)
    return labels


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:g}"
    if isinstance(v, list):
        return "[" + ",".join(_short(x) for x in v) + "]"
    return "null" if v is None else str(v)


def _number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return None
    return float(v) if math.isfinite(float(v)) else None


def mean_std(values: Iterable[Any]) -> tuple[float | None, float | None, int]:
    """Mean, sample standard deviation (``ddof=1``; ``None`` below 2 values) and count of
    the finite numbers in ``values`` (``None``, NaN and non-numbers are ignored)."""
    x = [v for v in (_number(v) for v in values) if v is not None]
    if not x:
        return None, None, 0
    a = np.asarray(x, dtype=np.float64)
    return float(a.mean()), (float(a.std(ddof=1)) if len(a) > 1 else None), len(a)


@dataclass
class Row:
    """One table row: a (group, sequence or ``None`` for the aggregate, configuration)."""

    group: tuple[str, ...]
    sequence: str | None
    config_id: str
    space: str
    particles: int | None
    label: str
    runs: int
    failed: int
    seeds: list[int]
    stats: dict[str, tuple[float | None, float | None, int]]
    sequences: int = 1


def summarise(runs: Sequence[Run]) -> tuple[list[Row], list[Row], dict[str, str]]:
    """Per-sequence rows, aggregate rows and the configuration labels.

    The aggregate rows are per (group, configuration); with grouping, an extra group
    ``all`` pools every sequence.
    """
    configs = {r.config_id: r.config for r in runs}
    labels = config_labels(configs)
    cells: dict[tuple, list[Run]] = defaultdict(list)
    for r in runs:
        cells[(r.group, r.sequence, r.config_id)].append(r)

    def meta(cid: str) -> tuple[str, int | None]:
        c = configs[cid]
        return str((c.get("space") or {}).get("name")), c.get("particles")

    rows = []
    for (group, seq, cid), rs in cells.items():
        ok = sorted((r for r in rs if not r.failed), key=lambda r: r.seed)
        space, particles = meta(cid)
        rows.append(
            Row(
                group,
                seq,
                cid,
                space,
                particles,
                labels[cid],
                runs=len(ok),
                failed=len(rs) - len(ok),
                seeds=[r.seed for r in ok],
                stats={
                    k: mean_std(metric_value(r.metrics, k) for r in ok) for k, _, _ in ALL_METRICS
                },
            )
        )
    rows.sort(key=_row_order)

    agg_cells: dict[tuple, list[Row]] = defaultdict(list)
    for row in rows:
        agg_cells[(row.group, row.config_id)].append(row)
        if row.group:
            agg_cells[(("all",) * len(row.group), row.config_id)].append(row)
    agg = []
    for (group, cid), rs in agg_cells.items():
        space, particles = meta(cid)
        agg.append(
            Row(
                group,
                None,
                cid,
                space,
                particles,
                labels[cid],
                runs=sum(r.runs for r in rs),
                failed=sum(r.failed for r in rs),
                seeds=sorted({s for r in rs for s in r.seeds}),
                stats={k: mean_std(r.stats[k][0] for r in rs) for k, _, _ in ALL_METRICS},
                sequences=len({r.sequence for r in rs}),
            )
        )
    agg.sort(key=lambda r: (r.group == ("all",) * len(r.group) and bool(r.group), *_row_order(r)))
    return rows, agg, labels


def metric_value(metrics: Mapping[str, Any], key: str) -> Any:
    """``metrics[key]``, or for a dotted key (``per_joint_mpjpe_mm.l_wrist``) the nested value;
    ``None`` where absent."""
    return metrics[key] if key in metrics else _walk(metrics, key)


def _row_order(r: Row) -> tuple:
    return (r.group, r.sequence or "", r.space, r.particles or 0, r.label)


# ----------------------------------------------------------------------------- tables


def _fmt(v: float | None, fmt: str) -> str:
    return "" if v is None else fmt.format(v)


def _cell(stat: tuple[float | None, float | None, int], fmt: str) -> str:
    mean, std, _ = stat
    if mean is None:
        return "n/a"
    return _fmt(mean, fmt) + ("" if std is None else f" ± {_fmt(std, fmt)}")


def _headers(group_keys: Sequence[str], per_sequence: bool) -> list[str]:
    h = list(group_keys) + (["sequence"] if per_sequence else [])
    h += ["space", "particles", "config", "runs" if per_sequence else "sequences"]
    return h


def table_rows(
    rows: Sequence[Row],
    group_keys: Sequence[str],
    per_sequence: bool,
    metrics: Sequence[tuple[str, str, str]] = METRICS,
) -> list[list[str]]:
    """Display cells (``mean ± std``) of ``rows``, one list per row, header first, with the
    columns of ``metrics`` (:data:`METRICS`, or :data:`JOINT_METRICS`)."""
    head = _headers(group_keys, per_sequence) + [t for _, t, _ in metrics] + ["failed"]
    out = [head]
    for r in rows:
        cells = list(r.group) + ([r.sequence or ""] if per_sequence else [])
        cells += [r.space, "" if r.particles is None else str(r.particles), r.label]
        cells.append(str(r.runs if per_sequence else r.sequences))
        cells += [_cell(r.stats[k], f) for k, _, f in metrics]
        cells.append(str(r.failed) if r.failed else "")
        out.append(cells)
    return out


def markdown_table(cells: Sequence[Sequence[str]]) -> str:
    head, *body = cells
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in row) + " |" for row in body]
    return "\n".join(lines)


def html_table(cells: Sequence[Sequence[str]]) -> str:
    head, *body = cells
    h = "".join(f"<th>{html.escape(c)}</th>" for c in head)
    b = "".join(
        "<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in body
    )
    return f"<table><thead><tr>{h}</tr></thead><tbody>{b}</tbody></table>"


def write_csv(
    path: Path, rows: Sequence[Row], group_keys: Sequence[str], per_sequence: bool
) -> None:
    """Machine-readable table: ``<metric>_mean``, ``<metric>_std``, ``<metric>_n`` columns."""
    head = list(group_keys) + (["sequence"] if per_sequence else ["sequences"])
    head += ["space", "particles", "config", "config_id", "runs", "failed", "seeds"]
    for k, _, _ in ALL_METRICS:
        head += [f"{k}_mean", f"{k}_std", f"{k}_n"]
    with atomic_path(path) as tmp, open(tmp, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        w.writerow(head)
        for r in rows:
            line = list(r.group) + [r.sequence if per_sequence else r.sequences]
            line += [r.space, r.particles, r.label, r.config_id, r.runs, r.failed]
            line.append(" ".join(map(str, r.seeds)))
            for k, _, _ in ALL_METRICS:
                mean, std, n = r.stats[k]
                line += ["" if mean is None else repr(mean), "" if std is None else repr(std), n]
            w.writerow(line)


# ----------------------------------------------------------------------------- plots


def _series_key(r: Row, group_keys: Sequence[str]) -> str:
    g = ", ".join(f"{k}={v}" for k, v in zip(group_keys, r.group))
    name = r.space + (f" {r.label}" if r.label else "")
    return name + (f" ({g})" if g else "")


def _save_figure(fig, path: Path) -> None:
    """Lay ``fig`` out, write it to ``path`` whole (PNG, 100 dpi) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100)
    plt.close(fig)


def _plot_vs_particles(path: Path, agg: Sequence[Row], key: str, ylabel: str, group_keys) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    series: dict[str, list[tuple[int, float, float]]] = defaultdict(list)
    for r in agg:
        mean, std, _ = r.stats[key]
        if mean is not None and r.particles is not None:
            series[_series_key(r, group_keys)].append((r.particles, mean, std or 0.0))
    if not series:
        return False
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ticks: set[int] = set()
    for name, pts in sorted(series.items()):
        pts.sort()
        x, y, e = (np.array(v, dtype=float) for v in zip(*pts))
        ax.errorbar(x, y, yerr=e, marker="o", capsize=3, label=name)
        ticks.update(int(v) for v in x)
    ax.set_xscale("log")
    ax.set_xticks(sorted(ticks), [str(t) for t in sorted(ticks)])
    ax.minorticks_off()
    ax.set_xlabel("particles")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    _save_figure(fig, path)
    return True


def pareto_front(points: Sequence[tuple[float, float]]) -> list[int]:
    """Indices of the points no other point beats in both coordinates (lower is better),
    sorted by the first coordinate."""
    order = sorted(range(len(points)), key=lambda i: (points[i][0], points[i][1]))
    front, best = [], math.inf
    for i in order:
        if points[i][1] < best:
            front.append(i)
            best = points[i][1]
    return front


def _plot_error_vs_time(path: Path, agg: Sequence[Row], group_keys) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = [
        (r, r.stats["seconds_per_frame"][0], r.stats["mpjpe_mm"][0])
        for r in agg
        if r.stats["seconds_per_frame"][0] is not None and r.stats["mpjpe_mm"][0] is not None
    ]
    if not pts:
        return False
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    by_group: dict[tuple, list] = defaultdict(list)
    for p in pts:
        by_group[p[0].group].append(p)
    for group, gp in sorted(by_group.items()):
        xy = [(x, y) for _, x, y in gp]
        tag = ", ".join(f"{k}={v}" for k, v in zip(group_keys, group))
        sc = ax.scatter(*zip(*xy), label=tag or None, zorder=3)
        front = pareto_front(xy)
        ax.plot(
            [xy[i][0] for i in front], [xy[i][1] for i in front], "--", color=sc.get_facecolor()[0]
        )
        for r, x, y in gp:
            name = f"{r.space} {r.particles}" + (f" {r.label}" if r.label else "")
            ax.annotate(name, (x, y), fontsize=7, xytext=(3, 3), textcoords="offset points")
    ax.set_xscale("log")
    ax.set_xlabel("seconds per frame (mean over sequences)")
    ax.set_ylabel("3-D error (mm, mean over sequences)")
    ax.set_title("cheaper and better: the dashed front", fontsize=9)
    ax.grid(True, alpha=0.3)
    if any(g for g in by_group):
        ax.legend(fontsize=8)
    _save_figure(fig, path)
    return True


def per_frame_curves(runs: Sequence[Run]) -> dict[str, dict[str, np.ndarray]]:
    """``{sequence: {config_id: mean over seeds of per_frame_mpjpe_mm (T,)}}``."""
    acc: dict[str, dict[str, list[np.ndarray]]] = defaultdict(lambda: defaultdict(list))
    for r in runs:
        pf = r.metrics.get("per_frame_mpjpe_mm")
        if r.failed or not pf:
            continue
        acc[r.sequence][r.config_id].append(
            np.array([np.nan if v is None else float(v) for v in pf], dtype=np.float64)
        )
    out: dict[str, dict[str, np.ndarray]] = {}
    for seq, by_cfg in acc.items():
        out[seq] = {}
        for cid, curves in by_cfg.items():
            T = max(len(c) for c in curves)
            stack = np.full((len(curves), T), np.nan)
            for i, c in enumerate(curves):
                stack[i, : len(c)] = c
            with np.errstate(all="ignore"):
                out[seq][cid] = np.nanmean(stack, axis=0) if np.isfinite(stack).any() else stack[0]
    return out


def _plot_per_frame(path: Path, seq: str, curves: Mapping[str, np.ndarray], names) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 3.4))
    for cid, y in sorted(curves.items(), key=lambda kv: names[kv[0]]):
        ax.plot(np.arange(len(y)), y, label=names[cid], lw=1.2)
    ax.set_xlabel("frame")
    ax.set_ylabel("3-D error (mm), mean over seeds")
    ax.set_title(seq, fontsize=9)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7)
    path.parent.mkdir(parents=True, exist_ok=True)
    _save_figure(fig, path)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)


# ----------------------------------------------------------------------------- report


def write_report(
    dirs: Sequence[str | Path],
    out: str | Path | None = None,
    group_by: Sequence[str] | str = "auto",
    title: str = "eetorch runs",
    plots: bool = True,
) -> dict[str, Any]:
    """Write the CSVs, Markdown, plots and ``index.html`` of the runs under ``dirs``.

    Returns:
        ``{"out": Path, "rows": [...], "aggregate": [...], "plots": [...], "runs": n}``.

    Raises:
        FileNotFoundError: a folder is missing or holds no ``metrics.json``.
    """
    runs = load_runs(dirs, group_by)
    if not runs:
        raise FileNotFoundError(f"no metrics.json under {', '.join(map(str, dirs))}")
    keys = resolve_group_by(runs, group_by)
    out = Path(out) if out is not None else Path(dirs[0]) / "report"
    out.mkdir(parents=True, exist_ok=True)
    rows, agg, labels = summarise(runs)
    write_csv(out / "report.csv", rows, keys, per_sequence=True)
    write_csv(out / "aggregate.csv", agg, keys, per_sequence=False)

    images: list[tuple[str, str]] = []
    if plots:
        if _plot_vs_particles(
            out / "error_vs_particles.png", agg, "mpjpe_mm", "3-D error (mm)", keys
        ):
            images.append(("error_vs_particles.png", "3-D error against particles, per space"))
        if _plot_vs_particles(
            out / "angle_error_vs_particles.png",
            agg,
            "angle_mae_deg",
            "clinical-angle error (deg)",
            keys,
        ):
            images.append(
                ("angle_error_vs_particles.png", "clinical-angle error against particles")
            )
        if _plot_vs_particles(
            out / "spf_vs_particles.png", agg, "seconds_per_frame", "seconds per frame", keys
        ):
            images.append(("spf_vs_particles.png", "seconds per frame against particles"))
        if _plot_error_vs_time(out / "error_vs_time.png", agg, keys):
            images.append(("error_vs_time.png", "3-D error against time per frame"))
        names = {
            cid: " ".join(
                x
                for x in (
                    str(c.get("space", {}).get("name")),
                    f"P={c.get('particles')}",
                    labels[cid],
                )
                if x
            )
            for cid, c in {r.config_id: r.config for r in runs}.items()
        }
        for seq, curves in sorted(per_frame_curves(runs).items()):
            rel = f"per_frame/{_safe(seq)}.png"
            _plot_per_frame(out / rel, seq, curves, names)
            images.append((rel, f"per-frame 3-D error: {seq}"))

    failed = sorted((r for r in runs if r.failed), key=lambda r: str(r.dir))
    recomputed = sum(r.recomputed for r in runs)
    agg_cells = table_rows(agg, keys, per_sequence=False)
    seq_cells = table_rows(rows, keys, per_sequence=True)
    note = (
        f"{len(runs)} runs ({len(failed)} failed) from {', '.join(str(d) for d in dirs)}. "
        "Per sequence: mean ± std over seeds (sample std). Aggregate: mean over sequences of the "
        "per-sequence means ± their std across sequences."
        + (f" Grouped by {', '.join(keys)}." if keys else "")
        + (
            f" {recomputed} older runs: missing error keys (the clinical angles) recomputed "
            "from poses.npz and the ground truth."
            if recomputed
            else ""
        )
    )
    md = [f"# {title}", "", note, "", "## Aggregate over sequences", "", markdown_table(agg_cells)]
    md += ["", "## Per sequence", "", markdown_table(seq_cells)]
    joints = any(r.stats[k][0] is not None for r in rows for k, _, _ in JOINT_METRICS)
    if joints:
        joint_agg = table_rows(agg, keys, per_sequence=False, metrics=JOINT_METRICS)
        joint_seq = table_rows(rows, keys, per_sequence=True, metrics=JOINT_METRICS)
        md += ["", "## Arm joints, aggregate over sequences", "", markdown_table(joint_agg)]
        md += ["", "## Arm joints, per sequence", "", markdown_table(joint_seq)]
    if failed:
        md += ["", "## Failed runs", ""] + [
            f"- `{r.dir}`: {r.metrics.get('error')}" for r in failed
        ]
    if images:
        md += ["", "## Plots", ""] + [f"![{cap}]({rel})" for rel, cap in images]
    with atomic_path(out / "report.md") as tmp:
        tmp.write_text("\n".join(md) + "\n", encoding="utf-8")

    body = [f"<h1>{html.escape(title)}</h1>", f"<p>{html.escape(note)}</p>"]
    body += ["<h2>Aggregate over sequences</h2>", html_table(agg_cells)]
    body += ["<h2>Per sequence</h2>", html_table(seq_cells)]
    if joints:
        body += ["<h2>Arm joints, aggregate over sequences</h2>", html_table(joint_agg)]
        body += ["<h2>Arm joints, per sequence</h2>", html_table(joint_seq)]
    if failed:
        body += ["<h2>Failed runs</h2><ul>"]
        body += [
            f"<li><code>{html.escape(str(r.dir))}</code>: {html.escape(str(r.metrics.get('error')))}</li>"
            for r in failed
        ]
        body += ["</ul>"]
    if images:
        body += ["<h2>Plots</h2>"]
        body += [
            f'<figure><img src="{html.escape(rel)}" alt="{html.escape(cap)}">'
            f"<figcaption>{html.escape(cap)}</figcaption></figure>"
            for rel, cap in images
        ]
    page = (
        "<!DOCTYPE html>\n<html><head><meta charset='utf-8'>"
        f"<title>{html.escape(title)}</title><style>"
        "body{font-family:sans-serif;margin:2em;max-width:80em}"
        "table{border-collapse:collapse;font-size:0.85em;margin-bottom:1.5em}"
        "th,td{border:1px solid #ccc;padding:0.25em 0.5em;text-align:right}"
        "th{background:#f3f3f3}td:nth-child(-n+4){text-align:left}"
        "figure{display:inline-block;margin:0.5em}img{max-width:40em}"
        "</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n"
    )
    with atomic_path(out / "index.html") as tmp:
        tmp.write_text(page, encoding="utf-8")

    def as_dict(r: Row) -> dict[str, Any]:
        d = {
            "group": dict(zip(keys, r.group)),
            "sequence": r.sequence,
            "space": r.space,
            "particles": r.particles,
            "config": r.label,
            "config_id": r.config_id,
            "runs": r.runs,
            "failed": r.failed,
            "seeds": r.seeds,
            "sequences": r.sequences,
        }
        for k, _, _ in ALL_METRICS:
            mean, std, n = r.stats[k]
            d[k] = {"mean": mean, "std": std, "n": n}
        return d

    data = {
        "runs": len(runs),
        "recomputed": recomputed,
        "group_by": keys,
        "rows": [as_dict(r) for r in rows],
        "aggregate": [as_dict(r) for r in agg],
        "configs": {
            cid: {"label": labels[cid], "config": c}
            for cid, c in {r.config_id: r.config for r in runs}.items()
        },
        "failed": [{"dir": str(r.dir), "error": r.metrics.get("error")} for r in failed],
        "plots": [rel for rel, _ in images],
    }
    with atomic_path(out / "report.json") as tmp:
        tmp.write_text(json.dumps(data, indent=2), encoding="utf-8")
    return {"out": out, **data}


def _command(args: argparse.Namespace) -> int:
    from eetorch.cli import existing_dir
    from eetorch.errors import InputError

    for d in args.dirs:
        existing_dir(d, "a folder of runs")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise InputError(f"--out {args.out}: not a directory")
    try:
        res = write_report(args.dirs, args.out, args.group_by, args.title, plots=not args.no_plots)
    except FileNotFoundError as err:  # no metrics.json under the folders, or none readable
        unread = find_runs(args.dirs)
        if unread:
            where = ", ".join(map(str, args.dirs))
            raise InputError(f"{where}: no readable metrics.json ({len(unread)} skipped)") from err
        raise InputError(str(err)) from err
    print(f"{res['runs']} runs, {len(res['rows'])} rows -> {res['out'] / 'index.html'}")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m eetorch.report DIR [DIR ...] [options]``; bad input is one line
    ``eetorch.report: error: ...`` and exit status 2 (:mod:`eetorch.cli`)."""
    from eetorch.cli import run_command

    ap = argparse.ArgumentParser(
        prog="python -m eetorch.report", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("dirs", nargs="+", type=Path, help="multirun folders or any folders of runs")
    ap.add_argument("--out", type=Path, default=None, help="output folder (default DIR/report)")
    ap.add_argument(
        "--group-by",
        default="auto",
        help="comma-separated sequence tags, metrics or dotted config keys; "
        "'auto' (default): split, tag, variant where present; 'none'",
    )
    ap.add_argument("--title", default="eetorch runs")
    ap.add_argument("--no-plots", action="store_true", help="tables only")
    return run_command("eetorch.report", ap, _command, argv)


if __name__ == "__main__":
    sys.exit(main())
