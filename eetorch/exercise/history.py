"""Per-patient progress history: one JSON object per analysed session, one file per patient.

File: ``<history_dir>/<patient>.jsonl`` (JSON Lines, UTF-8, appended, never rewritten; the
patient name is reduced to ``[A-Za-z0-9_.-]``). Each line holds::

    {"date": "2026-12-15T07:30:00", "patient": "anna", "exercise": "shoulder_abduction",
     "count": 8, "prescribed": 10, "reached": 6, "judged": 16,
     "rom_mean": 78.1, "rom_max": 91.0, "peak_max": 99.0,
     "rom_by_side": {"l": [...], "r": [...]}, "symmetry": {...},
     "target_angle": 90.0, "tolerance": 10.0, "duration_mean_s": 2.9,
     "report": "outputs/exercise/.../report.html"}

``python -m eetorch.exercise.history PATIENT [--dir DIR] [--exercise NAME] [--out FILE]``
prints the sessions as a table and plots range of motion and repetition counts over the
days (``<dir>/<patient>_progress.png`` by default). A patient without a history, a history
file that cannot be parsed or an exercise without sessions is one line
``eetorch.exercise.history: error: ...`` and exit status 2 (:mod:`eetorch.cli`; ``--verbose``:
the traceback).
"""

from __future__ import annotations

import argparse
import json
import math
import re
from datetime import datetime
from pathlib import Path
from typing import Any

from eetorch.cli import run_command
from eetorch.errors import InputError

DEFAULT_DIR = Path("outputs/exercise/history")


def history_file(history_dir: str | Path, patient: str) -> Path:
    """The patient's history file (the name made safe for a file name)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(patient)).strip("._")
    if not safe:
        raise InputError(f"patient name {patient!r} has no usable characters")
    return Path(history_dir) / f"{safe}.jsonl"


def entry_from_summary(
    summary: dict[str, Any], patient: str, date: str | None = None, report: str | Path | None = None
) -> dict[str, Any]:
    """The history line of a session from its ``summary.json`` content."""
    comp = summary.get("comparison", {})
    pres = summary.get("prescription", {})
    return {
        "date": date or datetime.now().isoformat(timespec="seconds"),
        "patient": str(patient),
        "exercise": summary["exercise"],
        "count": int(summary["count"]),
        "prescribed": int(pres.get("sets", 1)) * int(pres.get("repetitions", 0)),
        "reached": comp.get("reached"),
        "judged": comp.get("judged"),
        "rom_mean": summary.get("rom_mean"),
        "rom_max": summary.get("rom_max"),
        "peak_max": summary.get("peak_max"),
        "rom_by_side": summary.get("rom_by_side"),
        "symmetry": summary.get("symmetry"),
        "target_angle": pres.get("target_angle"),
        "tolerance": pres.get("tolerance"),
        "duration_mean_s": summary.get("duration_mean_s"),
        # the sit-to-stand: the chair-stand tests' outcomes (eetorch.exercise.chair_stand)
        "five_stands_s": (summary.get("chair_stand") or {}).get("five_stands_s"),
        "stands_in_30_s": (summary.get("chair_stand") or {}).get("stands_in_30_s"),
        "report": None if report is None else str(report),
    }


def _clean(v: Any) -> Any:
    """NaN and infinities to ``None`` (JSON has neither), recursively."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    return v


def append(history_dir: str | Path, patient: str, entry: dict[str, Any]) -> Path:
    """Append one session to the patient's history; returns the file."""
    path = history_file(history_dir, patient)
    path.parent.mkdir(parents=True, exist_ok=True)
    line = json.dumps(_clean(entry), sort_keys=True, allow_nan=False)
    with open(path, "a", encoding="utf-8") as f:
        f.write(line + "\n")
    return path


def load(
    history_dir: str | Path, patient: str, exercise: str | None = None
) -> list[dict[str, Any]]:
    """The patient's sessions in date order (optionally one exercise only).

    Raises:
        InputError: no history file, or a line that is not a session (a JSON object with an
            ISO 8601 ``date``, an ``exercise`` and an integer ``count``), naming file and line.
    """
    path = history_file(history_dir, patient)
    if not path.is_file():
        raise InputError(f"{path}: no history for patient {patient!r}")
    out = []
    for k, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            e = json.loads(line)
        except json.JSONDecodeError as err:
            raise InputError(f"{path}:{k}: not a JSON object ({err})") from None
        _check_entry(e, f"{path}:{k}")
        if exercise is None or e.get("exercise") == exercise:
            out.append(e)
    out.sort(key=lambda e: e["date"])
    return out


def _check_entry(e: Any, where: str) -> None:
    if not isinstance(e, dict):
        raise InputError(f"{where}: not a JSON object")
    for key, kind, what in (("date", str, "a string"), ("exercise", str, "a string"),
                            ("count", int, "an integer")):  # fmt: skip
        if not isinstance(e.get(key), kind):
            raise InputError(f"{where}: {key} must be {what}, got {e.get(key)!r}")
    try:
        datetime.fromisoformat(e["date"])
    except ValueError:
        raise InputError(f"{where}: date {e['date']!r} is not ISO 8601") from None


def plot(entries: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Range of motion (mean and max, per exercise) and repetition counts over the days."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt

    if not entries:
        raise ValueError("no sessions to plot")
    path = Path(path)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ex in sorted({e["exercise"] for e in entries}):
        es = [e for e in entries if e["exercise"] == ex]
        d = [datetime.fromisoformat(e["date"]) for e in es]
        line = a1.plot(d, [e["rom_mean"] for e in es], "o-", label=f"{ex} mean ROM")[0]
        a1.plot(
            d,
            [e["rom_max"] for e in es],
            "^--",
            color=line.get_color(),
            alpha=0.6,
            label=f"{ex} max ROM",
        )
        tg = [e.get("target_angle") for e in es]
        if any(t is not None for t in tg):
            a1.plot(d, tg, ":", color=line.get_color(), alpha=0.8, label=f"{ex} target")
        a2.plot(d, [e["count"] for e in es], "o-", color=line.get_color(), label=f"{ex} done")
        a2.plot(
            d,
            [e.get("prescribed") for e in es],
            "s:",
            color=line.get_color(),
            alpha=0.6,
            label=f"{ex} prescribed",
        )
    from eetorch.catalogue import CATALOGUE

    names = {e["exercise"] for e in entries}
    units = sorted({CATALOGUE[ex].unit if ex in CATALOGUE else "deg" for ex in names})
    a1.set_ylabel(f"range of motion ({' or '.join(units)})")
    a2.set_ylabel("repetitions")
    a1.set_title(title or "progress")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=7, loc="best")
    a2.xaxis.set_major_formatter(mdates.DateFormatter("%Y-%m-%d"))
    fig.autofmt_xdate()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def table(entries: list[dict[str, Any]]) -> str:
    """The sessions as a plain-text table."""
    stands = any(e.get("five_stands_s") is not None or e.get("stands_in_30_s") is not None
                 for e in entries)  # fmt: skip
    head = f"{'date':19s}  {'exercise':24s} {'reps':>4s} {'of':>4s} {'ROM mean':>8s} {'ROM max':>8s} {'target':>6s}"
    if stands:  # the sit-to-stand's chair-stand tests
        head += f" {'5 stands s':>10s} {'in 30 s':>7s}"
    rows = [head]
    f = lambda v: "   n/a" if v is None else f"{v:8.1f}"  # noqa: E731
    for e in entries:
        row = (
            f"{e['date'][:19]:19s}  {e['exercise']:24s} {e['count']:4d} {e.get('prescribed') or 0:4d} "
            f"{f(e.get('rom_mean'))} {f(e.get('rom_max'))} {f(e.get('target_angle'))[2:]:>6s}"
        )
        if stands:
            n30 = e.get("stands_in_30_s")
            row += f" {f(e.get('five_stands_s')):>10s} {'n/a' if n30 is None else n30:>7}"
        rows.append(row)
    return "\n".join(rows)


def _show(a: argparse.Namespace) -> int:
    entries = load(a.dir, a.patient, a.exercise)
    hf = history_file(a.dir, a.patient)
    if not entries:
        raise InputError(
            f"--exercise {a.exercise}: no sessions of it in {hf}" if a.exercise else f"{hf}: empty"
        )
    out = Path(a.out) if a.out else hf.with_name(hf.stem + "_progress.png")
    plot(entries, out, title=f"{a.patient}: progress")
    print(table(entries))
    print(f"plot: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m eetorch.exercise.history PATIENT [options]``; returns the exit status."""
    ap = argparse.ArgumentParser(
        prog="python -m eetorch.exercise.history",
        description="Plot a patient's range of motion and repetition counts over the days.",
    )
    ap.add_argument("patient")
    ap.add_argument("--dir", default=str(DEFAULT_DIR), help="history directory (%(default)s)")
    ap.add_argument("--exercise", default=None, help="one exercise only")
    ap.add_argument("--out", default=None, help="plot file (default <dir>/<patient>_progress.png)")
    return run_command("eetorch.exercise.history", ap, _show, argv)


if __name__ == "__main__":
    raise SystemExit(main())
