"""The session's files: report.html (self-contained), angles.csv, repetitions.csv, summary.json.

``report.html`` embeds everything it shows (PNG plots and overlay stills as base64 data
URIs, inline CSS, no scripts), so it opens from disk in any browser without a server.
matplotlib is imported lazily (Agg backend).
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
import math
from collections.abc import Sequence as SequenceABC
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.angles import (
    ANGLE_INFO,
    ANGLE_NAMES,
    BODY_MEASURES,
    LEG_ANGLES,
    LEG_INFO,
    MEASURE_INFO,
)
from eetorch.exercise.analysis import Session
from eetorch.exercise.chair_stand import chair_stand
from eetorch.sweep import atomic_path

SIDE_COLOURS = {"l": "#1f77b4", "r": "#d62728", "both": "#2ca02c", "": "#2ca02c"}


def _num(x: Any, nd: int = 2) -> Any:
    if x is None:
        return ""
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        return "" if not math.isfinite(float(x)) else round(float(x), nd)
    return x


def _count_reasons(reasons: SequenceABC[str]) -> dict[str, int]:
    """``{reason: frames}`` of per-frame reasons (``";"``-joined flags)."""
    why: dict[str, int] = {}
    for w in reasons:
        for x in filter(None, w.split(";")):
            why[x] = why.get(x, 0) + 1
    return why


def unsure_repetitions(s: Session, reliability: dict | None) -> dict[int, dict[str, Any]]:
    """The repetitions the tracker was unsure of: ``{index: {"fraction", "why"}}`` for each
    repetition whose frames are unsure (``reliability["unsure"] (T,)`` bool, with
    ``reliability["reasons"]``, one string per frame) in more than
    ``reliability["max_unsure_fraction"]`` of its frames (default 0.1)."""
    if not reliability:
        return {}
    unsure = np.asarray(reliability["unsure"], dtype=bool)
    reasons = list(reliability.get("reasons") or [""] * len(unsure))
    limit = float(reliability.get("max_unsure_fraction", 0.1))
    out = {}
    for r in s.reps.repetitions:
        span = unsure[r.start : r.end + 1]
        frac = float(span.mean()) if span.size else 0.0
        if frac > limit:
            why = _count_reasons(reasons[r.start : r.end + 1])
            out[r.index] = {"fraction": frac, "why": ", ".join(sorted(why, key=why.get)[::-1])}
    return out


def reliability_summary(s: Session, reliability: dict | None) -> dict[str, Any] | None:
    """The marks of ``reliability`` (see :func:`unsure_repetitions`) for ``summary.json``:
    unsure frames (count, fraction, per reason) and repetitions."""
    if not reliability:
        return None
    unsure = np.asarray(reliability["unsure"], dtype=bool)
    why = _count_reasons(reliability.get("reasons") or [])
    reps = unsure_repetitions(s, reliability)
    return {
        "frames_unsure": int(unsure.sum()),
        "fraction_unsure": float(unsure.mean()) if unsure.size else 0.0,
        "frames_by_reason": why,
        "repetitions_unsure": sorted(reps),
        "max_unsure_fraction": float(reliability.get("max_unsure_fraction", 0.1)),
        "source": reliability.get("source", ""),
    }


def repetition_rows(
    s: Session, truth_match: dict | None = None, reliability: dict | None = None
) -> list[dict[str, Any]]:
    """One row per repetition and side: figures, the prescription's verdict, truth errors,
    and (with ``reliability``) whether the tracker was unsure (:func:`unsure_repetitions`)."""
    marks = unsure_repetitions(s, reliability)
    verdict = {(v.repetition, v.side): v for v in s.comparison.verdicts}
    truth = {}
    if truth_match:
        truth = {(t["est_repetition"], t["side"]): t for t in truth_match["rows"] if t["matched"]}
    rows = []
    for r in s.reps.repetitions:
        sides = r.sides.items() if r.sides else [(r.side, None)]
        for side, v in sides:
            peak = v["peak_angle"] if v else r.peak_angle
            rom = v["rom"] if v else r.rom
            start_angle = v["start_angle"] if v else r.start_angle
            vd = verdict.get((r.index, side))
            row = {
                "repetition": r.index,
                "side": side,
                "set": vd.set if vd else "",
                "start_s": r.start / s.fps,
                "peak_s": r.peak_time_s,
                "end_s": r.end / s.fps,
                "start_angle": start_angle,
                "peak_angle": peak,
                "rom": rom,
                "duration_s": r.duration_s,
                "rise_s": r.rise_s,
                "return_s": r.return_s,
                "target_angle": s.prescription.target_angle,
                "reached": vd.reached if vd else "",
                "short_by": vd.short_by if vd else "",
                "tempo_ok": "" if vd is None or vd.tempo_ok is None else vd.tempo_ok,
            }
            if truth_match is not None:
                tr = truth.get((r.index, side))  # matched by time (see match_truth)
                row["true_rom"] = tr["true_rom"] if tr else ""
                row["rom_error"] = tr["rom_error"] if tr else ""
                row["true_peak"] = tr["true_peak"] if tr else ""
                row["peak_error"] = tr["peak_error"] if tr else ""
            if reliability:
                m = marks.get(r.index)
                row["unsure"] = m is not None
                row["unsure_why"] = m["why"] if m else ""
            rows.append(row)
    return rows


def write_angles_csv(path: Path, s: Session, reliability: dict | None = None) -> Path:
    """``angles.csv``: one row per frame, time, every clinical angle (degrees) and body measure
    (:data:`BODY_MEASURES`, centimetres; empty: NaN); with ``reliability`` a last column
    ``unsure``: why the tracker was unsure of the frame."""
    T = s.joints.shape[0]
    rep_of = np.zeros(T, dtype=int)
    for r in s.reps.repetitions:
        rep_of[r.start : r.end + 1] = r.index
    why = list((reliability or {}).get("reasons") or [])
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f)
        cols = [*ANGLE_NAMES, *(k for k in (*BODY_MEASURES, *LEG_ANGLES) if k in s.angles)]
        w.writerow(["frame", "time_s", "repetition", *cols] + (["unsure"] if why else []))
        for t in range(T):
            w.writerow(
                [t, f"{t / s.fps:.4f}", rep_of[t]]
                + [
                    ("" if not np.isfinite(s.angles[k][t]) else f"{s.angles[k][t]:.3f}")
                    for k in cols
                ]
                + ([why[t] if t < len(why) else ""] if why else [])
            )
    return path


def write_repetitions_csv(path: Path, rows: list[dict[str, Any]]) -> Path:
    """``repetitions.csv``: the rows of :func:`repetition_rows`."""
    keys = list(rows[0]) if rows else ["repetition", "side", "peak_angle", "rom"]
    with open(path, "w", newline="", encoding="utf-8") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: _num(v, 3) for k, v in r.items()})
    return path


def summary_dict(
    s: Session, truth_match: dict | None = None, reliability: dict | None = None
) -> dict[str, Any]:
    """Everything of the session that the history and other tools need, JSON-ready (with
    ``reliability``: its marks, :func:`reliability_summary`)."""
    roms = s.reps.side_roms()
    peaks: dict[str, list[float]] = {}
    for v in s.comparison.verdicts:
        peaks.setdefault(v.side, []).append(v.peak_angle)
    if not s.comparison.verdicts:
        for r in s.reps.repetitions:
            for side, v in r.sides.items() if r.sides else [(r.side, None)]:
                peaks.setdefault(side, []).append(v["peak_angle"] if v else abs(r.peak_angle))
    all_roms = [x for v in roms.values() for x in v]
    all_peaks = [x for v in peaks.values() for x in v]
    out = {
        "exercise": s.exercise.name,
        "carrier": list(s.exercise.carriers()),
        "mode": s.exercise.mode,
        "fps": s.fps,
        "num_frames": int(s.joints.shape[0]),
        "count": s.reps.count,
        "partial": len(s.reps.partial),
        "rom_mean": float(np.mean(all_roms)) if all_roms else None,
        "rom_max": float(np.max(all_roms)) if all_roms else None,
        "peak_max": float(np.max(all_peaks)) if all_peaks else None,
        "rom_by_side": {k: [float(x) for x in v] for k, v in roms.items()},
        "peak_by_side": {k: [float(x) for x in v] for k, v in peaks.items()},
        "duration_mean_s": (
            float(np.mean([r.duration_s for r in s.reps.repetitions])) if s.reps.count else None
        ),
        "symmetry": s.reps.symmetry(),
        "prescription": s.prescription.to_dict(),
        "comparison": s.comparison.to_dict(),
        "exercise_settings": {
            "min_rom": s.exercise.min_rom,
            "smooth_s": s.exercise.smooth_s,
            "min_interval_s": s.exercise.min_interval_s,
            "rom": s.exercise.rom,
            "side": s.exercise.side,
            "unit": s.exercise.unit,
        },
        "meta": s.meta,
    }
    cs = chair_stand(s.reps)
    if cs is not None:  # the sit-to-stand: the chair-stand tests' outcomes
        out["chair_stand"] = cs.to_dict()
    if truth_match is not None:
        out["truth"] = truth_match
    if reliability:
        out["reliability"] = reliability_summary(s, reliability)
    return out


def _json_default(o):
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _png(fig, tight: bool = True) -> str:
    """The figure as a base64 PNG; ``tight``: cropped to what is drawn (one more drawing pass:
    a figure laid out by hand passes ``False``)."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight" if tight else None)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def plot_carrier(s: Session, truth: Session | None = None, unsure: np.ndarray | None = None) -> str:
    """The carrier angle(s) over time with repetitions shaded and numbered, target band;
    frames the tracker was unsure of (``unsure (T,)`` bool) marked in red along the top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(s.joints.shape[0]) / s.fps
    fig, ax = plt.subplots(figsize=(9, 3.6))
    for name in s.exercise.carriers():
        side = name[0] if name[:2] in ("l_", "r_") else ""
        col = SIDE_COLOURS.get(side, "#2ca02c")
        label = {"l": "left", "r": "right"}.get(side, name.replace("_", " "))
        ax.plot(t, s.angles[name], color=col, alpha=0.35, lw=0.8)
        ax.plot(t, s.reps.curves[name], color=col, lw=1.8, label=f"{label} (smoothed)")
        if truth is not None:
            ax.plot(t, truth.angles[name], color=col, lw=1.0, ls="--", label=f"{label} truth")
    for r in s.reps.repetitions:
        ax.axvspan(r.start / s.fps, r.end / s.fps, color="#999999", alpha=0.15, lw=0)
        y = r.peak_angle
        ax.annotate(
            str(r.index),
            (r.peak_time_s, y),
            textcoords="offset points",
            xytext=(0, 4),
            ha="center",
            fontsize=9,
            weight="bold",
        )
    if unsure is not None and np.any(unsure):
        u = np.asarray(unsure, dtype=bool)
        ax.fill_between(
            t, 0, 1, where=u[: len(t)], color="#d62728", alpha=0.12, lw=0,
            transform=ax.get_xaxis_transform(), label="tracker unsure",
        )  # fmt: skip
    p = s.prescription
    sign = -1 if s.exercise.mode == "axial" else 1
    # a whole-body measure's target is a rise, not a level of the curve: no band
    for sg in () if s.exercise.mode == "whole" else (1, -1) if sign < 0 else (1,):
        ax.axhline(sg * p.target_angle, color="k", lw=1.0, ls=":")
        ax.axhspan(
            sg * (p.target_angle - p.tolerance),
            sg * p.target_angle,
            color="#ffd54f",
            alpha=0.25,
            lw=0,
        )
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"{s.exercise.angle.replace('_', ' ')} ({s.exercise.unit})")
    ax.set_title(f"{s.exercise.name.replace('_', ' ')}: {s.reps.count} repetitions")
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=8, ncol=2)
    return _png(fig)


def plot_all_angles(s: Session) -> str:
    """Small multiples of every clinical angle (left blue, right red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.arange(s.joints.shape[0]) / s.fps
    groups = [k for k in ANGLE_INFO]
    fig, axes = plt.subplots(3, 4, figsize=(11, 6.5), sharex=True)
    for ax, g in zip(axes.flat, groups):
        names = [n for n in ANGLE_NAMES if n == g or n[2:] == g]
        for n in names:
            col = SIDE_COLOURS.get(n[0] if n[:2] in ("l_", "r_") else "", "#2ca02c")
            ax.plot(t, s.angles[n], color=col, lw=1.0)
        ax.set_title(g.replace("_", " "), fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(groups) :]:
        ax.axis("off")
    # margins set by hand: tight_layout and a tight crop each draw the twelve panels once more
    # (1.1 s against 0.5 s of a session's end on a 2-core machine)
    fig.subplots_adjust(left=0.04, right=0.99, bottom=0.045, top=0.96, wspace=0.22, hspace=0.28)
    return _png(fig, tight=False)


def overlay_stills(
    frames, camera, s: Session, which: SequenceABC[int], truth_joints: np.ndarray | None = None
) -> list[tuple[int, str]]:
    """Frames ``which`` with the estimated skeleton and the carrier angle, as base64 PNGs."""
    import cv2

    from eetorch.viz import draw_skeleton, project_numpy

    out = []
    uv = project_numpy(camera, s.joints)
    uv_gt = None if truth_joints is None else project_numpy(camera, truth_joints)
    for t in which:
        img = np.ascontiguousarray(frames[int(t)]).copy()
        if uv_gt is not None:
            draw_skeleton(img, uv_gt[t], (255, 0, 0))
        draw_skeleton(img, uv[t], (0, 255, 0))
        txt = ", ".join(
            f"{n}: {s.angles[n][t]:.0f}"
            for n in s.exercise.carriers()
            if np.isfinite(s.angles[n][t])
        )
        scale = max(0.35, img.shape[1] / 900)
        cv2.putText(
            img, f"t={t / s.fps:.1f}s", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 1
        )
        cv2.putText(
            img, txt, (4, img.shape[0] - 6), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 0), 1
        )
        ok, png = cv2.imencode(".png", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        if ok:
            out.append((int(t), base64.b64encode(png.tobytes()).decode("ascii")))
    return out


def still_frames(s: Session, n: int) -> list[int]:
    """Up to ``n`` frames worth showing: the peaks of the first repetitions (else spread)."""
    if n <= 0:
        return []
    peaks = [r.peak for r in s.reps.repetitions]
    if peaks:
        idx = np.linspace(0, len(peaks) - 1, min(n, len(peaks))).round().astype(int)
        return [peaks[i] for i in dict.fromkeys(idx.tolist())]
    T = s.joints.shape[0]
    return sorted(set(np.linspace(0, T - 1, min(n, T)).round().astype(int).tolist()))


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px;color:#222;max-width:1100px}
h1{font-size:1.5em;margin-bottom:0.2em} h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ddd}
.meta{color:#666;font-size:0.9em} .box{background:#f4f8ff;border:1px solid #c9dcff;padding:10px 16px;border-radius:6px}
.box li{margin:4px 0} table{border-collapse:collapse;font-size:0.88em;margin-top:8px}
td,th{border:1px solid #ddd;padding:3px 8px;text-align:right} th{background:#f3f3f3}
td.l{text-align:left} tr.short td{background:#fff1f0} tr.ok td{background:#f3fff0}
img{max-width:100%} .stills img{width:300px;margin:4px;border:1px solid #ccc}
"""


def _table(rows: list[dict[str, Any]], keys: list[str], headers: list[str], cls=None) -> str:
    h = "".join(f"<th>{html.escape(x)}</th>" for x in headers)
    body = []
    for r in rows:
        c = cls(r) if cls else ""
        tds = []
        for k in keys:
            v = _num(r.get(k), 1)
            if isinstance(v, bool):
                v = "yes" if v else "no"
            tds.append(
                f'<td class="{"l" if isinstance(v, str) else ""}">{html.escape(str(v))}</td>'
            )
        body.append(f'<tr class="{c}">' + "".join(tds) + "</tr>")
    return f"<table><tr>{h}</tr>{''.join(body)}</table>"


def render_html(
    s: Session,
    rows: list[dict[str, Any]],
    summary: dict[str, Any],
    carrier_png: str,
    all_png: str | None,
    stills: list[tuple[int, str]],
    truth_match: dict | None = None,
) -> str:
    """The report page as a string (see the module docstring)."""
    p = s.prescription
    title = f"{s.exercise.name.replace('_', ' ').capitalize()}: exercise report"
    meta = s.meta
    when = meta.get("date") or datetime.now().strftime("%Y-%m-%d %H:%M")
    who = f"Patient: {html.escape(str(p.patient or meta.get('patient') or 'not given'))}. "
    src = html.escape(str(meta.get("source", "")))
    cs = chair_stand(s.reps)
    lines = [*s.comparison.messages, *(cs.messages() if cs is not None else [])]
    msgs = "".join(f"<li>{html.escape(m)}</li>" for m in lines)
    view = [v["advice"] for v in (meta.get("view") or {}).values() if v.get("advice")]
    msgs += "".join(f'<li class="view">{html.escape(m)}</li>' for m in view)
    keys = [
        "repetition",
        "side",
        "set",
        "start_s",
        "duration_s",
        "rise_s",
        "return_s",
        "start_angle",
        "peak_angle",
        "rom",
        "target_angle",
        "short_by",
        "reached",
        "tempo_ok",
    ]
    u = s.exercise.unit
    heads = [
        "rep",
        "side",
        "set",
        "start (s)",
        "duration (s)",
        "up (s)",
        "down (s)",
        f"start ({u})",
        f"peak ({u})",
        f"ROM ({u})",
        "target",
        "short by",
        "reached",
        "tempo ok",
    ]
    if truth_match is not None:
        keys += ["true_rom", "rom_error", "true_peak", "peak_error"]
        heads += ["true ROM", "ROM error", "true peak", "peak error"]
    rel = summary.get("reliability")
    rel_html = ""
    if rel is not None:
        keys += ["unsure", "unsure_why"]
        heads += ["tracker unsure", "why"]
        why = ", ".join(f"{k.replace('_', ' ')} {v}" for k, v in rel["frames_by_reason"].items())
        reps = ", ".join(str(i) for i in rel["repetitions_unsure"]) or "none"
        rel_html = (
            f"<p><b>Reliability.</b> The tracker was unsure of the exercise's angle in "
            f"{rel['frames_unsure']} of {s.joints.shape[0]} frames "
            f"({100 * rel['fraction_unsure']:.0f} %{'; ' + html.escape(why) if why else ''}); "
            f"repetitions marked unsure (more than {100 * rel['max_unsure_fraction']:.0f} % "
            f"of their frames): {html.escape(reps)}. Their numbers are less certain; shaded "
            f"red in the plot. {html.escape(str(rel.get('source', '')))}</p>"
        )
    table = _table(
        rows,
        keys,
        heads,
        cls=lambda r: (
            "ok" if r.get("reached") is True else ("short" if r.get("reached") is False else "")
        ),
    )
    sym = summary["symmetry"]
    sym_html = ""
    if sym.get("difference") is not None:
        sym_html = (
            f"<p>Left/right: mean range of motion left {sym['left_mean_rom']:.1f} deg, right "
            f"{sym['right_mean_rom']:.1f} deg (difference {sym['difference']:+.1f} deg, "
            f"symmetry {sym['ratio_pct']:.0f} %).</p>"
        )
    truth_html = ""
    if truth_match is not None:
        e = truth_match
        fmt = lambda v: "n/a" if v is None else f"{v:.1f}"  # noqa: E731
        truth_html = (
            f"<h2>Against the ground truth</h2><p>Repetitions counted {e['count']}, true "
            f"{e['true_count']} (unmatched true repetitions: {e['unmatched']}). Range of motion "
            f"error per repetition: mean {fmt(e['rom_abs_error_mean'])} {u}, max "
            f"{fmt(e['rom_abs_error_max'])} {u}; peak error mean {fmt(e['peak_abs_error_mean'])} {u}.</p>"
        )
    stills_html = "".join(
        f'<figure style="display:inline-block;margin:0"><img alt="frame {t}" src="data:image/png;base64,{b}">'
        f"<figcaption class=meta>frame {t} ({t / s.fps:.1f} s)</figcaption></figure>"
        for t, b in stills
    )
    if not stills:
        stills_html = "<p class=meta>No frames available for stills.</p>"
    defs = "".join(
        f"<tr><td class=l>{html.escape(k.replace('_', ' '))}</td><td class=l>{html.escape(v)}</td></tr>"
        for k, v in {**ANGLE_INFO, **MEASURE_INFO, **LEG_INFO}.items()
    )
    all_html = (
        f'<h2>All clinical angles</h2><img alt="all angles" src="data:image/png;base64,{all_png}">'
        if all_png
        else ""
    )
    tempo = f", tempo {p.tempo:.1f} s per repetition" if p.tempo else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<link rel="icon" href="data:,"><meta name="viewport" content="width=device-width, initial-scale=1">
<style>{_CSS}</style></head>
<body>
<h1>{html.escape(title)}</h1>
<p class="meta">{who}Session {html.escape(str(when))}. {html.escape(s.exercise.description)}.
Counted on {html.escape(", ".join(s.exercise.carriers()))}. {src}</p>
<h2>How it went</h2>
<div class="box"><ul>{msgs}</ul></div>
<p>Prescription: {p.sets} x {p.repetitions} repetitions, target {p.target_angle:.0f} {u}
(tolerance {p.tolerance:.0f} {u}){tempo}.</p>
<h2>{"Angle" if u == "deg" else html.escape(s.exercise.angle.replace("_", " ").capitalize())} over time</h2>
<img alt="angle curve" src="data:image/png;base64,{carrier_png}">
<h2>Repetitions</h2>
{rel_html}
{table}
{sym_html}
{truth_html}
<h2>Stills</h2><div class="stills">{stills_html}</div>
{all_html}
<h2>Angle definitions</h2>
<table>{defs}</table>
<p class="meta">Goniometric definitions after the AAOS (Greene &amp; Heckman 1994) and the ISB
recommendations (Wu et al. 2005); see docs/exercise.md. Generated by eetorch.</p>
</body></html>
"""


def write_report(
    outdir: str | Path,
    s: Session,
    truth: Session | None = None,
    truth_match: dict | None = None,
    frames=None,
    camera=None,
    stills: int = 4,
    all_angles: bool = True,
    reliability: dict | None = None,
) -> dict[str, Path]:
    """Write report.html, angles.csv, repetitions.csv and summary.json into ``outdir``.

    Args:
        outdir: the output directory (created).
        s: the analysed session.
        truth: the same session analysed on ground-truth poses (dashed in the plot).
        truth_match: :func:`eetorch.exercise.analysis.match_truth` of ``s`` and ``truth``.
        frames: indexable RGB frames for the overlay stills (or ``None``: no stills).
        camera: the sequence camera (for the stills).
        stills: how many stills.
        all_angles: include the small multiples of every angle.
        reliability: the frames the tracker was unsure of, ``{"unsure": (T,) bool,
            "reasons": [str] * T, "max_unsure_fraction": float, "source": str}`` (a live
            session's marks; :func:`unsure_repetitions`), or ``None``.

    Returns:
        ``{"report", "angles", "repetitions", "summary"}`` paths.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    rows = repetition_rows(s, truth_match, reliability)
    summary = summary_dict(s, truth_match, reliability)
    # each file whole or not at all: a full disk is a WriteError naming it, and leaves no
    # half-written file under its name (eetorch.sweep.atomic_path)
    paths = {"angles": outdir / "angles.csv", "repetitions": outdir / "repetitions.csv",
             "summary": outdir / "summary.json"}  # fmt: skip
    with atomic_path(paths["angles"]) as tmp:
        write_angles_csv(tmp, s, reliability)
    with atomic_path(paths["repetitions"]) as tmp:
        write_repetitions_csv(tmp, rows)
    with atomic_path(paths["summary"]) as tmp:
        tmp.write_text(
            json.dumps(summary, indent=2, default=_json_default) + "\n", encoding="utf-8"
        )
    st = []
    if frames is not None and camera is not None and stills > 0:
        tj = truth.joints if truth is not None else None
        st = overlay_stills(frames, camera, s, still_frames(s, stills), tj)
    page = render_html(
        s,
        rows,
        summary,
        plot_carrier(s, truth, None if not reliability else reliability["unsure"]),
        plot_all_angles(s) if all_angles else None,
        st,
        truth_match,
    )
    paths["report"] = outdir / "report.html"
    with atomic_path(paths["report"]) as tmp:
        tmp.write_text(page, encoding="utf-8")
    return paths


__all__ = [
    "plot_all_angles",
    "plot_carrier",
    "reliability_summary",
    "render_html",
    "repetition_rows",
    "summary_dict",
    "unsure_repetitions",
    "write_angles_csv",
    "write_repetitions_csv",
    "write_report",
]
