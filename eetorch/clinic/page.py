"""The clinic view: a static site of every patient's sessions, opened from the file system.

``python -m eetorch.clinic [--records PATH] page --out DIR [--today YYYY-MM-DD]`` writes

- ``DIR/index.html``: every patient, their last session (date, exercise, repetitions), this
  week's adherence (done / due, :meth:`Record.adherence`) and the flags below;
- ``DIR/patient-<name made safe>-<8 hex>.html``: per exercise, the plots over time (range of
  motion per side against the target, repetitions, symmetry, the chair-stand times) as inline
  SVG (matplotlib, Agg, ``savefig(format="svg")``) and a table of the sessions;
- ``DIR/reports/<session id>/report.html``: a copy of each session's report, linked relatively,
  so that the folder can be moved or sent (a report whose file is gone is shown as "report not
  found", never a broken link).

Nothing is fetched: no server, no script, no file outside ``DIR``. Every text that comes from
the record is escaped (:func:`html.escape`). A folder that an earlier ``page`` wrote is replaced
whole (a patient forgotten since leaves nothing there); any other folder that is not empty is
refused.

Flags (:func:`patient_flags`; pure functions of the record's rows, see docs/record.md):

- ``rom_drop``: an exercise's mean range of motion over its last three sessions is
  :data:`ROM_DROP` (10, in the exercise's unit) or more below that of the three before them,
  the six within :data:`ROM_WINDOW` (the first at most 28 days before the last);
- ``side``: over an exercise's last three sessions that measure both sides, one side's mean
  range of motion is below :data:`SIDE_RATIO` (85 %) of the other's;
- ``adherence``: this week's sessions done are under :data:`ADHERENCE_MIN` (70 %) of those due
  (only with a plan, and something due);
- ``unsure``: more than :data:`UNSURE_MAX` (20 %) of the repetitions of the patient's last
  session with repetitions were ones the tracker was unsure of.
"""

from __future__ import annotations

import hashlib
import html
import io
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from datetime import date, datetime, timedelta
from pathlib import Path
from typing import Any

from eetorch.clinic.record import Record
from eetorch.errors import InputError

__all__ = [
    "ADHERENCE_MIN",
    "Flag",
    "ROM_DROP",
    "ROM_WINDOW",
    "SIDE_RATIO",
    "UNSURE_MAX",
    "adherence_flags",
    "build_page",
    "patient_file",
    "patient_flags",
    "report_path",
    "rom_drop_flags",
    "safe_part",
    "side_flags",
    "unsure_flags",
]

ROM_DROP = 10.0
"""A drop of the mean range of motion (last three sessions against the three before) that is
flagged, in the exercise's unit (deg; cm for the sit-to-stand)."""

ROM_WINDOW = timedelta(days=28)
"""The six sessions of :data:`ROM_DROP` lie within this span (first to last start)."""

SIDE_RATIO = 0.85
"""A side whose mean range of motion is below this fraction of the other's is flagged."""

ADHERENCE_MIN = 0.70
"""This week's done / due below this is flagged."""

UNSURE_MAX = 0.20
"""More than this fraction of a session's repetitions unsure is flagged."""

MARKER = ".eetorch-clinic-page"
"""The file that marks a folder as one ``page`` wrote (and may replace)."""

_EPS = 1e-9  # figures at a threshold, after float arithmetic, count as at it

_SIDE_NAMES = {"l": "left", "r": "right", "both": "both sides"}


@dataclass(frozen=True)
class Flag:
    """One thing for the clinician to look at.

    Attributes:
        kind: ``rom_drop``, ``side``, ``adherence`` or ``unsure``.
        text: one line for people.
        exercise: the exercise it concerns (``None``: the patient's week).
    """

    kind: str
    text: str
    exercise: str | None = None


# -- the flags ---------------------------------------------------------------------------------


def _start(row: Mapping[str, Any]) -> datetime:
    return datetime.fromisoformat(str(row["started"]))


def _by_exercise(rows: Iterable[Mapping[str, Any]]) -> dict[str, list[Mapping[str, Any]]]:
    out: dict[str, list[Mapping[str, Any]]] = {}
    for r in sorted(rows, key=_start):
        out.setdefault(str(r["exercise"]), []).append(r)
    return dict(sorted(out.items()))


def _mean(xs: list[float]) -> float:
    return sum(xs) / len(xs)


def rom_drop_flags(rows: Iterable[Mapping[str, Any]]) -> list[Flag]:
    """Flag (a): per exercise, the sessions with a mean range of motion (``rom_mean``) in order
    of their start; the last three's mean is :data:`ROM_DROP` or more (in the row's ``unit``)
    below the mean of the three before them, and the first of the six started at most
    :data:`ROM_WINDOW` before the last. Fewer than six such sessions: no flag."""
    flags = []
    for ex, rs in _by_exercise(rows).items():
        rs = [r for r in rs if r.get("rom_mean") is not None]
        if len(rs) < 6:
            continue
        six = rs[-6:]
        if _start(six[-1]) - _start(six[0]) > ROM_WINDOW:
            continue
        before = _mean([float(r["rom_mean"]) for r in six[:3]])
        last = _mean([float(r["rom_mean"]) for r in six[3:]])
        if before - last >= ROM_DROP - _EPS:
            unit = six[-1].get("unit") or "deg"
            flags.append(
                Flag(
                    "rom_drop",
                    f"{ex}: range of motion down {before - last:.1f} {unit} (last 3 sessions "
                    f"{last:.1f} {unit}, the 3 before {before:.1f} {unit})",
                    ex,
                )
            )
    return flags


def side_flags(rows: Iterable[Mapping[str, Any]]) -> list[Flag]:
    """Flag (b): per exercise, over its last three sessions with both sides' means
    (``rom_mean_l``, ``rom_mean_r``), the weaker side's mean of them is below
    :data:`SIDE_RATIO` of the stronger's. Fewer than three such sessions: no flag."""
    flags = []
    for ex, rs in _by_exercise(rows).items():
        rs = [r for r in rs if r.get("rom_mean_l") is not None and r.get("rom_mean_r") is not None]
        if len(rs) < 3:
            continue
        left = _mean([float(r["rom_mean_l"]) for r in rs[-3:]])
        right = _mean([float(r["rom_mean_r"]) for r in rs[-3:]])
        hi, lo = max(left, right), min(left, right)
        if hi <= 0:
            continue
        ratio = lo / hi
        if ratio < SIDE_RATIO - _EPS:
            weak, strong = ("left", "right") if left < right else ("right", "left")
            flags.append(
                Flag(
                    "side",
                    f"{ex}: the {weak} side reaches {100 * ratio:.0f} % of the {strong} "
                    "over the last 3 sessions",
                    ex,
                )
            )
    return flags


def adherence_flags(adh: Mapping[str, Any] | None) -> list[Flag]:
    """Flag (c): this week's ``fraction`` (done / due, :meth:`Record.adherence`) is below
    :data:`ADHERENCE_MIN`. No plan (``None``) or nothing due: no flag."""
    if not adh or adh.get("fraction") is None:
        return []
    if adh["fraction"] >= ADHERENCE_MIN - _EPS:
        return []
    pending = "" if adh.get("over") else "; the week is not over"
    return [
        Flag(
            "adherence",
            f"adherence {adh['done']} of {adh['due']} ({100 * adh['fraction']:.0f} %) in week "
            f"{adh['week']}{pending}",
        )
    ]


def unsure_flags(rows: Iterable[Mapping[str, Any]]) -> list[Flag]:
    """Flag (d): the patient's last session with repetitions (``count`` >= 1) had more than
    :data:`UNSURE_MAX` of them unsure (``reps_unsure / count``). Without reliability marks
    (``reps_unsure`` NULL): no flag."""
    done = [r for r in sorted(rows, key=_start) if (r.get("count") or 0) >= 1]
    if not done or done[-1].get("reps_unsure") is None:
        return []
    last = done[-1]
    frac = int(last["reps_unsure"]) / int(last["count"])
    if frac <= UNSURE_MAX + _EPS:
        return []
    return [
        Flag(
            "unsure",
            f"{last['exercise']}: {last['reps_unsure']} of {last['count']} repetitions "
            f"({100 * frac:.0f} %) of the last session unsure",
            str(last["exercise"]),
        )
    ]


def patient_flags(rows: Iterable[Mapping[str, Any]], adh: Mapping[str, Any] | None) -> list[Flag]:
    """All four flags of a patient: their session rows and this week's adherence (or ``None``)."""
    rows = list(rows)
    return [*rom_drop_flags(rows), *side_flags(rows), *adherence_flags(adh), *unsure_flags(rows)]


# -- file names --------------------------------------------------------------------------------


def safe_part(text: str, keep: int = 40) -> str:
    """``text`` as a file name part: ``[A-Za-z0-9_-]`` (others become ``_``), at most ``keep``
    of them, followed by 8 hex digits of its SHA-256 where that changed it (two names never
    share a part)."""
    text = str(text)
    safe = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_")[:keep]
    if safe == text and safe:
        return safe
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()[:8]
    return f"{safe}-{digest}" if safe else digest


def patient_file(name: str) -> str:
    """The patient's page in the site: ``patient-<name made safe>-<8 hex>.html``."""
    digest = hashlib.sha256(str(name).encode("utf-8")).hexdigest()[:8]
    safe = re.sub(r"[^A-Za-z0-9_-]+", "_", str(name)).strip("_")[:40] or "patient"
    return f"patient-{safe}-{digest}.html"


def report_path(report: str | None, record_path: Path) -> Path | None:
    """The file of a session's ``report`` column: an absolute path as it is, a relative one
    from the working directory, else from the record's folder; ``None`` where none exists."""
    if not report:
        return None
    p = Path(report).expanduser()
    for cand in (p,) if p.is_absolute() else (p, record_path.parent / p):
        if cand.is_file():
            return cand
    return None


# -- plots -------------------------------------------------------------------------------------


def _wall(row: Mapping[str, Any]) -> datetime:
    """The session's start on its own wall clock (naive), for the plots' time axis."""
    return _start(row).replace(tzinfo=None)


def _nan(v: Any) -> float:
    return float("nan") if v is None else float(v)


def _target_of(row: Mapping[str, Any], plan: list[Mapping[str, Any]]) -> float | None:
    """The plan's target on the session's day (its exercise's period), else the session's own
    (the prescription it was judged against)."""
    day = str(row.get("local_date") or str(row["started"])[:10])
    for it in plan:
        if it["exercise"] != row["exercise"] or it.get("target") is None:
            continue
        if it["start"] <= day and (not it.get("end") or day <= it["end"]):
            return float(it["target"])
    return None if row.get("target") is None else float(row["target"])


def _prefix_ids(svg: str, prefix: str) -> str:
    """The SVG's ids (and references to them) prefixed, so that several figures can share one
    page without their clip paths and glyphs colliding."""
    ids = set(re.findall(r'\bid="([^"]+)"', svg))
    if not ids:
        return svg

    def sub(m: re.Match) -> str:
        return m.group(1) + prefix + m.group(2) if m.group(2) in ids else m.group(0)

    return re.sub(r'(\bid="|#)([A-Za-z_][\w.:-]*)(?=["\)])', sub, svg)


def exercise_svg(rows: list[Mapping[str, Any]], plan: list[Mapping[str, Any]], key: str) -> str:
    """The plots of one exercise's sessions (in order of start) as an inline ``<svg>``: range of
    motion per side against the target, repetitions done and prescribed, symmetry (smaller
    side's mean over the larger's, %) where the sides are measured, and the chair-stand times
    where present. No text of the record goes into the figure (only numbers and dates)."""
    import matplotlib
    import matplotlib.dates as mdates
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import MaxNLocator

    d = [_wall(r) for r in rows]
    unit = rows[-1].get("unit") or "deg"
    sides = any(r.get("rom_mean_l") is not None or r.get("rom_mean_r") is not None for r in rows)
    sym = any(r.get("symmetry_ratio_pct") is not None for r in rows)
    five = any(r.get("five_stands_s") is not None for r in rows)
    n30 = any(r.get("stands_in_30_s") is not None for r in rows)
    panels = ["rom", "count"] + (["sym"] if sym else []) + (["stand"] if five or n30 else [])
    with matplotlib.rc_context({"svg.hashsalt": key, "svg.fonttype": "path", "font.size": 9}):
        fig = Figure(figsize=(8, 1.9 * len(panels) + 0.6))
        FigureCanvasAgg(fig)
        axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
        for ax, what in zip(axes, panels):
            if what == "rom":
                if sides:
                    ax.plot(d, [_nan(r.get("rom_mean_l")) for r in rows], "o-", label="left")
                    ax.plot(d, [_nan(r.get("rom_mean_r")) for r in rows], "s-", label="right")
                else:
                    ax.plot(d, [_nan(r.get("rom_mean")) for r in rows], "o-", label="mean")
                tg = [_target_of(r, plan) for r in rows]
                if any(t is not None for t in tg):
                    ax.plot(d, [_nan(t) for t in tg], "k:", drawstyle="steps-post", label="target")
                ax.set_ylabel(f"mean ROM ({unit})")
            elif what == "count":
                ax.plot(d, [_nan(r.get("count")) for r in rows], "o-", color="C2", label="done")
                pr = [r.get("prescribed") for r in rows]
                if any(p is not None for p in pr):
                    ax.plot(d, [_nan(p) for p in pr], "k:", label="prescribed")
                ax.set_ylabel("repetitions")
                ax.yaxis.set_major_locator(MaxNLocator(integer=True))
            elif what == "sym":
                ax.plot(d, [_nan(r.get("symmetry_ratio_pct")) for r in rows], "o-", color="C4")
                ax.axhline(100 * SIDE_RATIO, color="C3", lw=0.8, ls="--", label="85 %")
                ax.set_ylabel("symmetry (%)")
            else:
                if five:
                    ax.plot(d, [_nan(r.get("five_stands_s")) for r in rows], "o-", color="C5",
                            label="five stands (s)")  # fmt: skip
                if n30:
                    ax.plot(d, [_nan(r.get("stands_in_30_s")) for r in rows], "^--", color="C6",
                            label="stands in 30 s")  # fmt: skip
                ax.set_ylabel("chair stand")
            ax.grid(alpha=0.3)
            if ax.get_legend_handles_labels()[0]:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        axes[-1].xaxis.set_major_formatter(mdates.DateFormatter("%Y-%m-%d"))
        if len(set(d)) == 1:
            axes[-1].set_xlim(d[0] - timedelta(days=1), d[0] + timedelta(days=1))
        fig.autofmt_xdate()
        buf = io.StringIO()
        fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    svg = buf.getvalue()
    svg = svg[svg.index("<svg") :]
    return _prefix_ids(svg, f"{key}-")


# -- pages -------------------------------------------------------------------------------------

_CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:1.5em auto;
max-width:1100px;padding:0 1em;color:#1d232a;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{margin-top:1.6em;border-bottom:1px solid #ccd;
padding-bottom:.2em}table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #ccd;padding:.25em .55em;text-align:left;vertical-align:top}
th{background:#eef1f5}td.n{text-align:right;font-variant-numeric:tabular-nums}
.flag{display:inline-block;background:#fde8e6;color:#8a1c12;border:1px solid #f0b4ad;
border-radius:4px;padding:.05em .45em;margin:.1em 0;font-size:.9em}
.ok{color:#2d6a2f}.muted{color:#667}.missing{color:#8a1c12;font-style:italic}
tr.flagged td:first-child{border-left:4px solid #c0392b}
figure{margin:.6em 0}figure svg{max-width:100%;height:auto}
footer{margin-top:2.5em;font-size:.85em;color:#667}
"""


def _e(v: Any) -> str:
    return html.escape("" if v is None else str(v))


def _num(v: Any, digits: int = 1) -> str:
    return "–" if v is None else f"{float(v):.{digits}f}"


def _when(row: Mapping[str, Any]) -> str:
    """The session's date and local time (its own wall clock)."""
    return _start(row).strftime("%Y-%m-%d %H:%M")


def _page(title: str, body: str, today: date) -> str:
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{_e(title)}</title>"
        '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; '
        "style-src 'unsafe-inline'; img-src data:\">"
        '<meta name="viewport" content="width=device-width, initial-scale=1">'
        '<link rel="icon" href="data:,">'
        f"<style>{_CSS}</style></head>\n<body>\n{body}\n<footer>As of {today.isoformat()}. "
        "This folder holds personal health data: it was written on this computer from its "
        "session record and goes nowhere unless someone copies it.</footer>\n</body></html>\n"
    )


def _flags_html(flags: list[Flag]) -> str:
    if not flags:
        return '<span class="ok">none</span>'
    return "<br>".join(f'<span class="flag">{_e(f.text)}</span>' for f in flags)


def _adherence_text(adh: Mapping[str, Any] | None) -> str:
    if adh is None:
        return '<span class="muted">no plan</span>'
    if adh.get("fraction") is None:
        return '<span class="muted">nothing due</span>'
    return f"{adh['done']} / {adh['due']} ({100 * adh['fraction']:.0f} %)"


def _index_html(patients: list[dict], today: date) -> str:
    rows = []
    for p in patients:
        last = p["rows"][-1] if p["rows"] else None
        if last is None:
            last_cells = '<td colspan="3" class="muted">no sessions</td>'
        else:
            last_cells = (
                f"<td>{_e(_when(last))}</td><td>{_e(last['exercise'])}</td>"
                f'<td class="n">{_e("–" if last.get("count") is None else last["count"])}</td>'
            )
        cls = ' class="flagged"' if p["flags"] else ""
        rows.append(
            f'<tr{cls}><td><a href="{_e(p["file"])}">{_e(p["name"])}</a></td>'
            f'<td class="n">{len(p["rows"])}</td>{last_cells}'
            f"<td>{_adherence_text(p['adh'])}</td><td>{_flags_html(p['flags'])}</td></tr>"
        )
    head = (
        "<tr><th>patient</th><th>sessions</th><th>last session</th><th>exercise</th>"
        "<th>repetitions</th><th>this week (done / due)</th><th>flags</th></tr>"
    )
    n_flagged = sum(1 for p in patients if p["flags"])
    body = (
        f"<h1>Patients</h1><p>{len(patients)} patient{'s' if len(patients) != 1 else ''}, "
        f"{n_flagged} with flags. Flags: range of motion down {ROM_DROP:g} or more (last 3 "
        "sessions against the 3 before, within 4 weeks); one side under 85 % of the other "
        "(last 3 sessions); adherence under 70 % this week; over 20 % of the last session's "
        "repetitions unsure.</p>"
        f"<table>{head}{''.join(rows) if rows else ''}</table>"
    )
    if not patients:
        body += '<p class="muted">The record holds no patients.</p>'
    return _page("Patients", body, today)


def _plan_html(plan: list[Mapping[str, Any]]) -> str:
    if not plan:
        return '<p class="muted">No plan.</p>'
    items = []
    for it in plan:
        often = "daily" if it["times_per_week"] >= 7 else f"{it['times_per_week']} times a week"
        what = ""
        if it.get("sets") or it.get("repetitions"):
            what = f", {it.get('sets') or 1} x {it.get('repetitions') or '?'}"
        if it.get("target") is not None:
            what += f", target {float(it['target']):g} {it.get('unit') or ''}"
        until = f" to {it['end']}" if it.get("end") else ""
        items.append(
            f"<li>{_e(it['exercise'])}: {_e(often)} from {_e(it['start'])}{_e(until)}"
            f"{_e(what)}</li>"
        )
    return f"<ul>{''.join(items)}</ul>"


def _sessions_table(rows: list[Mapping[str, Any]], links: Mapping[str, str | None]) -> str:
    unit = _e(rows[-1].get("unit") or "deg")
    stands = any(r.get("five_stands_s") is not None or r.get("stands_in_30_s") is not None
                 for r in rows)  # fmt: skip
    head = (
        "<tr><th>date, local time</th><th>repetitions</th>"
        f"<th>ROM mean left ({unit})</th><th>ROM mean right ({unit})</th>"
        f"<th>ROM mean ({unit})</th><th>symmetry (%)</th><th>unsure</th><th>ended</th>"
        + ("<th>five stands (s)</th><th>stands in 30 s</th>" if stands else "")
        + "<th>report</th></tr>"
    )
    body = []
    for r in reversed(rows):  # newest first
        count = "–" if r.get("count") is None else str(r["count"])
        if r.get("prescribed"):
            count += f" of {r['prescribed']}"
        unsure = "–" if r.get("reps_unsure") is None else str(r["reps_unsure"])
        link = links.get(str(r["id"]))
        if link:
            rep = f'<a href="{_e(link)}">report</a>'
        elif r.get("report"):
            rep = '<span class="missing">report not found</span>'
        else:
            rep = '<span class="muted">–</span>'
        cells = (
            f'<td>{_e(_when(r))}</td><td class="n">{_e(count)}</td>'
            f'<td class="n">{_num(r.get("rom_mean_l"))}</td>'
            f'<td class="n">{_num(r.get("rom_mean_r"))}</td>'
            f'<td class="n">{_num(r.get("rom_mean"))}</td>'
            f'<td class="n">{_num(r.get("symmetry_ratio_pct"), 0)}</td>'
            f'<td class="n">{_e(unsure)}</td><td>{_e(r.get("ended"))}</td>'
        )
        if stands:
            n30 = r.get("stands_in_30_s")
            cells += (
                f'<td class="n">{_num(r.get("five_stands_s"))}</td>'
                f'<td class="n">{"–" if n30 is None else _e(n30)}</td>'
            )
        body.append(f"<tr>{cells}<td>{rep}</td></tr>")
    return f"<table>{head}{''.join(body)}</table>"


def _patient_html(p: dict, links: Mapping[str, str | None], today: date) -> str:
    name = _e(p["name"])
    parts = [
        '<p><a href="index.html">&larr; all patients</a></p>',
        f"<h1>{name}</h1>",
        f"<p>{len(p['rows'])} session{'s' if len(p['rows']) != 1 else ''}. "
        f"This week: {_adherence_text(p['adh'])}.</p>",
        "<h2>Flags</h2>",
        f"<p>{_flags_html(p['flags'])}</p>",
        "<h2>Plan</h2>",
        _plan_html(p["plan"]),
    ]
    if p["adh"] is not None:
        missed = [w["week"] for w in p["adh"].get("weeks", []) if w.get("missed")]
        if missed:
            parts.append(f"<p>Weeks missed: {_e(', '.join(missed))}.</p>")
    for k, (ex, rows) in enumerate(_by_exercise(p["rows"]).items()):
        parts.append(f"<h2>{_e(ex)}</h2>")
        parts.append(
            f'<figure aria-label="{_e(ex)} over time">'
            f"{exercise_svg(rows, p['plan'], f'x{k}')}</figure>"
        )
        parts.append(_sessions_table(rows, links))
    if not p["rows"]:
        parts.append('<p class="muted">No sessions recorded.</p>')
    return _page(p["name"], "\n".join(parts), today)


def _copy_report(src: Path, dst: Path) -> None:
    dst.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dst)


def _prepare_out(out: Path) -> None:
    """Refuse a folder that is not empty and not one ``page`` wrote."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: not a folder (--out takes the site's folder)")
    if out.is_dir() and any(out.iterdir()) and not (out / MARKER).is_file():
        raise InputError(
            f"{out}: a folder that is not empty and was not written by `page`; "
            "choose a new or empty folder"
        )


def build_page(record: Record, out: str | Path, *, today: date | None = None) -> dict[str, Any]:
    """Write the clinic's site of ``record`` into ``out`` (see the module docstring).

    The site is written into a new folder beside ``out`` and then put in its place, so a
    reader never sees half a site and an older site leaves nothing behind.

    Returns:
        ``{"index": path, "patients": {name: path}, "reports": copied, "missing": not
        found, "flags": {name: [Flag]}}``.

    Raises:
        InputError: ``out`` is a file, or a folder not empty and not written by ``page``.
    """
    out = Path(out)
    today = today or date.today()
    _prepare_out(out)
    patients = []
    for info in record.patients():
        name = info["name"]
        rows = record.sessions(name)
        plan = record.plan(name)
        adh = record.adherence(name, today=today) if plan else None
        patients.append(
            {
                "name": name,
                "rows": rows,
                "plan": plan,
                "adh": adh,
                "flags": patient_flags(rows, adh),
                "file": patient_file(name),
            }
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    copied = missing = 0
    try:
        (tmp / MARKER).write_text("written by python -m eetorch.clinic page\n", encoding="utf-8")
        for p in patients:
            links: dict[str, str | None] = {}
            for r in p["rows"]:
                src = report_path(r.get("report"), record.path)
                if src is None:
                    missing += bool(r.get("report"))
                    continue
                rel = f"reports/{safe_part(r['id'], 64)}/report.html"
                _copy_report(src, tmp / rel)
                links[str(r["id"])] = rel
                copied += 1
            (tmp / p["file"]).write_text(_patient_html(p, links, today), encoding="utf-8")
        (tmp / "index.html").write_text(_index_html(patients, today), encoding="utf-8")
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.old-{os.getpid()}")
            os.replace(out, old)
        os.replace(tmp, out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return {
        "index": out / "index.html",
        "patients": {p["name"]: out / p["file"] for p in patients},
        "reports": copied,
        "missing": missing,
        "flags": {p["name"]: p["flags"] for p in patients},
    }
