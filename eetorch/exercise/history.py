"""A patient's progress over the days, read from the session record (:mod:`eetorch.clinic`).

``python -m eetorch.exercise.history PATIENT [--records PATH] [--exercise NAME] [--out FILE]``
prints the patient's sessions as a table and plots range of motion and repetition counts over
the days (``outputs/exercise/progress/<patient>.png`` by default). It is a view of the record:
every session of a patient that ``eetorch.live`` or ``eetorch.exercise`` analysed is there
(the per-patient JSON Lines files of earlier versions are imported with
``python -m eetorch.clinic import DIR/*.jsonl``; ``--dir`` is retired and says so). A patient
without sessions, a damaged record or an exercise without sessions is one line
``eetorch.exercise.history: error: ...`` and exit status 2 (:mod:`eetorch.cli`; ``--verbose``:
the traceback). The clinic's view across patients is ``python -m eetorch.clinic page``.
"""

from __future__ import annotations

import argparse
import re
from datetime import datetime
from pathlib import Path
from typing import Any

from eetorch.cli import run_command
from eetorch.errors import InputError

DEFAULT_DIR = Path("outputs/exercise/progress")
"""Where the plot goes by default: ``<DEFAULT_DIR>/<patient made safe>.png``."""


def progress_file(patient: str, out_dir: str | Path = DEFAULT_DIR) -> Path:
    """The patient's default plot (the name made safe for a file name)."""
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", str(patient)).strip("._")
    if not safe:
        raise InputError(f"patient name {patient!r} has no usable characters")
    return Path(out_dir) / f"{safe}.png"


def _day(e: dict[str, Any]) -> datetime:
    """The session's start on its own wall clock."""
    return datetime.fromisoformat(str(e["started"])).replace(tzinfo=None)


def plot(entries: list[dict[str, Any]], path: str | Path, title: str = "") -> Path:
    """Range of motion (mean and max, per exercise) and repetition counts over the days, of the
    record's session rows (:meth:`eetorch.clinic.record.Record.sessions`)."""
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
        d = [_day(e) for e in es]
        line = a1.plot(d, [e["rom_mean"] for e in es], "o-", label=f"{ex} mean ROM")[0]
        a1.plot(
            d,
            [e["rom_max"] for e in es],
            "^--",
            color=line.get_color(),
            alpha=0.6,
            label=f"{ex} max ROM",
        )
        tg = [e.get("target") for e in es]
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
    """The sessions (record rows) as a plain-text table."""
    stands = any(e.get("five_stands_s") is not None or e.get("stands_in_30_s") is not None
                 for e in entries)  # fmt: skip
    head = (
        f"{'date':16s}  {'exercise':24s} {'reps':>4s} {'of':>4s} {'ROM mean':>8s} "
        f"{'ROM max':>8s} {'target':>6s} {'unit':4s}"
    )
    if stands:  # the sit-to-stand's chair-stand tests
        head += f" {'5 stands s':>10s} {'in 30 s':>7s}"
    rows = [head]
    f = lambda v: "   n/a" if v is None else f"{v:8.1f}"  # noqa: E731
    for e in entries:
        count = "-" if e.get("count") is None else str(e["count"])
        row = (
            f"{_day(e).isoformat(sep=' ', timespec='minutes'):16s}  {e['exercise']:24s} "
            f"{count:>4s} {e.get('prescribed') or 0:4d} {f(e.get('rom_mean'))} "
            f"{f(e.get('rom_max'))} {f(e.get('target'))[2:]:>6s} {e.get('unit') or '-':4s}"
        )
        if stands:
            n30 = e.get("stands_in_30_s")
            row += f" {f(e.get('five_stands_s')):>10s} {'n/a' if n30 is None else n30:>7}"
        rows.append(row.rstrip())
    return "\n".join(rows)


def _show(a: argparse.Namespace) -> int:
    from eetorch.clinic.record import Record

    if a.dir is not None:
        raise InputError(
            f"--dir {a.dir}: retired; a patient's sessions are in the record (--records PATH), "
            f"and old histories are imported with python -m eetorch.clinic import {a.dir}/*.jsonl"
        )
    with Record.open(a.records, create=False) as rec:
        if a.patient not in {p["name"] for p in rec.patients()}:
            raise InputError(
                f"{rec.path}: no patient {a.patient!r} (python -m eetorch.clinic patients)"
            )
        entries = rec.sessions(a.patient, a.exercise)
        where = rec.path
    if not entries:
        raise InputError(f"--exercise {a.exercise}: {a.patient!r} has no sessions of it in {where}")
    out = Path(a.out) if a.out else progress_file(a.patient)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot(entries, out, title=f"{a.patient}: progress")
    print(table(entries))
    print(f"plot: {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m eetorch.exercise.history PATIENT [options]``; returns the exit status."""
    from eetorch.clinic.record import default_records_path

    ap = argparse.ArgumentParser(
        prog="python -m eetorch.exercise.history",
        description="Plot a patient's range of motion and repetition counts over the days.",
    )
    ap.add_argument("patient")
    ap.add_argument(
        "--records",
        default=None,
        help=f"the record file (default $EETORCH_RECORDS or {default_records_path()})",
    )
    ap.add_argument("--exercise", default=None, help="one exercise only")
    ap.add_argument("--out", default=None, help=f"plot file (default {DEFAULT_DIR}/<patient>.png)")
    ap.add_argument("--dir", default=None, help=argparse.SUPPRESS)  # retired: says so
    return run_command("eetorch.exercise.history", ap, _show, argv)


if __name__ == "__main__":
    raise SystemExit(main())
