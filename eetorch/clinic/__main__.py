"""``python -m eetorch.clinic [--records PATH] COMMAND``: the session record from a shell.

Commands:

- ``import PATH...``: import JSON Lines histories (``.jsonl``) and bundles (``.zip``,
  :func:`eetorch.clinic.export.import_bundle`); a line per file (added, already there,
  refused), each refused line of a history named on stderr; exit status 1 if any line was
  refused. A bundle that does not fit its schema is refused whole: one line, exit status 2.
- ``export PATIENT --out FILE [--csv | --fhir] [--pseudonym] [--videos]``, or ``export --all
  --out DIR ...``: the patient's bundle (a zip of their sessions and reports, no video unless
  ``--videos``), a CSV table, or a FHIR bundle of Observations; ``--pseudonym``: the record's
  pseudonym instead of the name (:mod:`eetorch.clinic.export`).
- ``sessions [PATIENT] [--exercise NAME]``: the sessions as a table.
- ``plan PATIENT [FILE.yaml]``: store the patient's plan (with FILE); print it and this week's
  adherence.
- ``forget PATIENT``: erase the patient and everything of theirs (the copies of their reports
  that imports made too).
- ``patients``: the patients, their sessions and their last.
- ``page --out DIR [--today YYYY-MM-DD]``: the clinic's static site (:mod:`eetorch.clinic.page`).

Bad input (a damaged record, an unknown patient, a plan that is not valid) is one line
``eetorch.clinic: error: ...`` and exit status 2 (:mod:`eetorch.cli`; ``--verbose``: the
traceback).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from eetorch.cli import run_command
from eetorch.clinic.record import Record, default_records_path
from eetorch.errors import InputError

PROG = "eetorch.clinic"

IMPORTERS: dict[str, Callable[[Record, Path], tuple[int, int, int]]] = {}
"""The importers by file suffix: each ``(record, path) -> (added, already there, refused)``."""


def _import_jsonl(rec: Record, path: Path) -> tuple[int, int, int]:
    from eetorch.clinic.jsonl import import_jsonl

    return import_jsonl(rec, path)


def _import_bundle(rec: Record, path: Path) -> tuple[int, int, int]:
    from eetorch.clinic.export import import_bundle

    return import_bundle(rec, path)


IMPORTERS[".jsonl"] = _import_jsonl
IMPORTERS[".zip"] = _import_bundle


def _importer(path: Path) -> Callable[[Record, Path], tuple[int, int, int]]:
    fn = IMPORTERS.get(path.suffix.lower())
    if fn is None:
        raise InputError(f"{path}: cannot import a {path.suffix or 'file without suffix'}; known: "
                         f"{', '.join(sorted(IMPORTERS))}")  # fmt: skip
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    return fn


def _open(a: argparse.Namespace, create: bool = False) -> Record:
    return Record.open(a.records, create=create)


def _cmd_import(a: argparse.Namespace) -> int:
    paths = [Path(p) for p in a.paths]
    importers = [_importer(p) for p in paths]  # every file checked before any is imported
    refused_any = False
    with _open(a, create=True) as rec:
        for path, fn in zip(paths, importers):
            added, dup, refused = fn(rec, path)
            refused_any |= refused > 0
            print(f"{path}: {added} added, {dup} already there, {refused} refused")
    return 1 if refused_any else 0


def _f(v: Any, width: int, digits: int = 1) -> str:
    return f"{'-':>{width}s}" if v is None else f"{v:{width}.{digits}f}"


def sessions_table(rows: list[dict], with_patient: bool) -> str:
    """Sessions as a plain-text table: start, exercise, repetitions, mean range of motion per
    side (or of both), its unit, symmetry (ratio of the sides' means, %), ending, report."""
    head = f"{'date':16s}  "
    if with_patient:
        head += f"{'patient':12s} "
    head += (
        f"{'exercise':22s} {'reps':>4s} {'ROM l':>6s} {'ROM r':>6s} {'ROM':>6s} {'unit':4s} "
        f"{'sym %':>5s} {'ended':13s} report"
    )
    lines = [head]
    for s in rows:
        line = f"{s['started'][:16].replace('T', ' '):16s}  "
        if with_patient:
            line += f"{s['patient'][:12]:12s} "
        count = "-" if s["count"] is None else str(s["count"])
        line += (
            f"{s['exercise'][:22]:22s} {count:>4s} {_f(s['rom_mean_l'], 6)} "
            f"{_f(s['rom_mean_r'], 6)} {_f(s['rom_mean'], 6)} {(s['unit'] or '-'):4s} "
            f"{_f(s['symmetry_ratio_pct'], 5, 0)} {s['ended']:13s} {s['report'] or '-'}"
        )
        lines.append(line.rstrip())
    return "\n".join(lines)


def _known_patient(rec: Record, name: str) -> None:
    if name not in {p["name"] for p in rec.patients()}:
        raise InputError(f"{rec.path}: no patient {name!r} (see `python -m {PROG} patients`)")


def _cmd_sessions(a: argparse.Namespace) -> int:
    with _open(a) as rec:
        if a.patient is not None:
            _known_patient(rec, a.patient)
        rows = rec.sessions(a.patient, a.exercise)
    if not rows:
        print("no sessions" + (f" of {a.exercise}" if a.exercise else ""))
        return 0
    print(sessions_table(rows, with_patient=a.patient is None))
    return 0


def plan_text(items: list[dict], adh: dict) -> str:
    """A plan and its week's adherence in lines."""
    lines = []
    for it in items:
        often = "daily" if it["times_per_week"] >= 7 else f"{it['times_per_week']} times a week"
        what = ""
        if it["sets"] or it["repetitions"]:
            what = f", {it['sets'] or 1} x {it['repetitions'] or '?'}"
        if it["target"] is not None:
            what += f", target {it['target']:g} {it['unit']}"
        lines.append(
            f"{it['exercise']}: {often} from {it['start']}"
            f"{' to ' + it['end'] if it['end'] else ''}{what}"
        )
    frac = "" if adh["fraction"] is None else f" ({100 * adh['fraction']:.0f} %)"
    lines.append(f"week {adh['week']}: {adh['done']} of {adh['due']} sessions done{frac}")
    missed = [w["week"] for w in adh["weeks"] if w["missed"]]
    if missed:
        lines.append(f"weeks missed: {', '.join(missed)}")
    return "\n".join(lines)


def _cmd_plan(a: argparse.Namespace) -> int:
    if a.file is not None:
        from eetorch.clinic.plan import load_plan

        plan = load_plan(a.file)
        with _open(a, create=True) as rec:
            rec.set_plan(a.patient, plan)
            print(f"{a.patient}: plan of {len(plan['exercises'])} exercise(s) stored")
            print(plan_text(rec.plan(a.patient), rec.adherence(a.patient)))
        return 0
    with _open(a) as rec:
        _known_patient(rec, a.patient)
        items = rec.plan(a.patient)
        if not items:
            raise InputError(f"{rec.path}: patient {a.patient!r} has no plan")
        print(plan_text(items, rec.adherence(a.patient)))
    return 0


def _cmd_forget(a: argparse.Namespace) -> int:
    with _open(a) as rec:
        copies = rec.imported_reports(a.patient)
        files = sum(1 for f in copies.rglob("*") if f.is_file()) if copies.is_dir() else 0
        n = rec.forget(a.patient)
    removed = f", {files} report file{'s' if files != 1 else ''} removed" if files else ""
    print(f"{a.patient}: forgotten ({n} session{'s' if n != 1 else ''} erased{removed})")
    return 0


def _cmd_export(a: argparse.Namespace) -> int:
    from eetorch.clinic import export

    kind = "csv" if a.csv else "fhir" if a.fhir else "bundle"
    if (a.patient is None) == (not a.all):
        raise InputError("export: give PATIENT or --all (not both)")
    if a.videos and kind != "bundle":
        raise InputError(f"--videos: only for a bundle, not with --{kind}")
    write = {"bundle": export.export_bundle, "csv": export.export_csv, "fhir": export.export_fhir}
    opts = {"pseudonym": a.pseudonym, **({"videos": a.videos} if kind == "bundle" else {})}
    out = Path(a.out)
    with _open(a) as rec:
        if a.all:
            if out.exists() and not out.is_dir():
                raise InputError(f"{out}: not a folder (with --all, --out takes a folder)")
            done = []
            for p in rec.patients():
                label = p["pseudonym"] if a.pseudonym else p["name"]
                target = out / export.export_file_name(label, kind)
                done.append(write[kind](rec, p["name"], target, **opts))
        else:
            done = [write[kind](rec, a.patient, out, **opts)]
    what = {"bundle": "bundle", "csv": "CSV table", "fhir": "FHIR bundle"}[kind]
    for ex in done:
        files = f", {ex.files} files" if kind == "bundle" else ""
        n = ex.sessions
        print(f"{ex.path}: {what} of {ex.label}, {n} session{'s' if n != 1 else ''}{files}")
    if a.all and not done:
        print("no patients")
    return 0


def _cmd_patients(a: argparse.Namespace) -> int:
    with _open(a) as rec:
        rows = rec.patients()
    if not rows:
        print("no patients")
        return 0
    print(f"{'patient':20s} {'pseudonym':16s} {'sessions':>8s}  last session")
    for p in rows:
        last = (p["last_started"] or "-")[:16].replace("T", " ")
        print(f"{p['name'][:20]:20s} {p['pseudonym'] or '-':16s} {p['n_sessions']:8d}  {last}")
    return 0


def _cmd_page(a: argparse.Namespace) -> int:
    from datetime import date

    from eetorch.clinic.page import build_page

    today = None
    if a.today is not None:
        try:
            today = date.fromisoformat(a.today)
        except ValueError:
            raise InputError(f"--today {a.today!r}: not a date (YYYY-MM-DD)") from None
    with _open(a) as rec:
        out = build_page(rec, a.out, today=today)
    n = len(out["patients"])
    flagged = sum(1 for f in out["flags"].values() if f)
    missing = f", {out['missing']} not found" if out["missing"] else ""
    print(
        f"{out['index']}: {n} patient{'s' if n != 1 else ''}, {flagged} with flags, "
        f"{out['reports']} report{'s' if out['reports'] != 1 else ''} copied{missing}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m eetorch.clinic [--records PATH] COMMAND ...``; returns the exit status."""
    ap = argparse.ArgumentParser(
        prog=f"python -m {PROG}", description="The record of every exercise session."
    )
    ap.add_argument(
        "--records",
        default=None,
        help=f"the record file (default $EETORCH_RECORDS or {default_records_path()})",
    )
    sub = ap.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("import", help="import JSON Lines histories (.jsonl) and bundles (.zip)")
    p.add_argument("paths", nargs="+", metavar="PATH")
    p.set_defaults(fn=_cmd_import)
    p = sub.add_parser("sessions", help="the sessions as a table")
    p.add_argument("patient", nargs="?", default=None, metavar="PATIENT")
    p.add_argument("--exercise", default=None, help="one exercise only")
    p.set_defaults(fn=_cmd_sessions)
    p = sub.add_parser("plan", help="store (with FILE) or show a patient's plan and adherence")
    p.add_argument("patient", metavar="PATIENT")
    p.add_argument("file", nargs="?", default=None, metavar="FILE.yaml")
    p.set_defaults(fn=_cmd_plan)
    p = sub.add_parser("export", help="write a patient's sessions to send: a bundle, CSV, FHIR")
    p.add_argument("patient", nargs="?", default=None, metavar="PATIENT")
    p.add_argument("--all", action="store_true", help="every patient, a file each in --out")
    p.add_argument("--out", required=True, metavar="FILE", help="the file (--all: the folder)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--csv", action="store_true", help="a table, one row per session")
    kind.add_argument("--fhir", action="store_true", help="a FHIR R4B Bundle of Observations")
    p.add_argument("--pseudonym", action="store_true", help="the pseudonym instead of the name")
    p.add_argument("--videos", action="store_true", help="a bundle: the videos too")
    p.set_defaults(fn=_cmd_export)
    p = sub.add_parser("forget", help="erase a patient and everything of theirs")
    p.add_argument("patient", metavar="PATIENT")
    p.set_defaults(fn=_cmd_forget)
    p = sub.add_parser("patients", help="the patients")
    p.set_defaults(fn=_cmd_patients)
    p = sub.add_parser("page", help="write the clinic's static site (index.html, a page each)")
    p.add_argument("--out", required=True, metavar="DIR", help="the site's folder")
    p.add_argument(
        "--today", default=None, metavar="YYYY-MM-DD", help="the day it is (default: today)"
    )
    p.set_defaults(fn=_cmd_page)
    return run_command(PROG, ap, lambda a: a.fn(a), argv)


if __name__ == "__main__":
    sys.exit(main())
