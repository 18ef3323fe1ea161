"""A patient's sessions out of one record and into another: bundles, CSV tables, FHIR.

``python -m eetorch.clinic export PATIENT --out FILE [--csv | --fhir] [--pseudonym] [--videos]``
writes what the patient can send; ``python -m eetorch.clinic import FILE.zip`` merges a bundle
into the clinic's record. Nothing leaves the machine unless exported. See docs/record.md
("Export, import, FHIR").

**The bundle** (:func:`export_bundle`) is one zip file:

- ``manifest.json``: ``{"format": "eetorch.bundle", "format_version": 1, "eetorch": version,
  "created": ISO 8601 UTC, "patient": {"label", "pseudonym"}, "sessions": [...], "plan":
  [...]}``; each session is its row as :meth:`Record.sessions` gives it (without ``patient``;
  its ``repetitions`` with it) plus ``files``, the names of its members; ``plan`` the
  patient's plan (:meth:`Record.plan`'s fields that a plan file has).
- ``sessions/<id>/report.html`` and the small files beside the report that it is made with
  (``summary.json``, ``*.csv``), ``*.mp4`` only with ``videos``.

**Import** (:func:`import_bundle`) treats a bundle as untrusted input: :func:`read_bundle`
checks all of it before anything is written (the zip's directory, every member's name, type
and size, every field of the manifest against :data:`SESSION_FIELDS` and
:data:`REPETITION_FIELDS`, the plan with :func:`eetorch.clinic.plan.normalise_plan`, each
member read whole once, its CRC checked) and refuses a bundle that does not fit with one line
``FILE: where: what``. A bundle that fits adds its sessions in one transaction
(:meth:`Record.add_sessions`: a session whose id is there is left alone, so importing twice
adds nothing), copies their files into :meth:`Record.imported_reports` (a folder beside the
record that no bundle names; a report gets a Content-Security-Policy that allows no script
before its first byte of markup) and stores the plan where the patient has none.

**Pseudonym** (``pseudonym=True``): the patient's label is the record's pseudonym, paths are
cut to their file names, and the name (as it is, HTML-escaped and JSON-escaped, any case, where
it stands as a word) is replaced by the pseudonym in every text of the manifest and of the
members. Videos are refused with it (a video shows the patient).

**CSV** (:func:`export_csv`): one row per session, :data:`CSV_COLUMNS`. **FHIR**
(:func:`export_fhir`): :func:`eetorch.clinic.fhir.fhir_bundle`.
"""

from __future__ import annotations

import csv
import hashlib
import html
import io
import json
import os
import re
import shutil
import stat
import struct
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from eetorch.clinic.page import report_path
from eetorch.clinic.record import ENDINGS, Record, RecordError
from eetorch.errors import InputError

__all__ = [
    "CSV_COLUMNS",
    "FORMAT",
    "FORMAT_VERSION",
    "MAX_BYTES",
    "MAX_RATIO",
    "REPETITION_FIELDS",
    "SESSION_FIELDS",
    "Bundle",
    "Exported",
    "export_bundle",
    "export_csv",
    "export_fhir",
    "import_bundle",
    "read_bundle",
]

FORMAT = "eetorch.bundle"
"""The bundle's format name (``manifest.json``'s ``format``)."""

FORMAT_VERSION = 1
"""The bundle format this eetorch writes; it reads versions 1..this."""

MAX_BYTES = 200 * 2**20
"""The largest bundle read: the zip file, and all its members uncompressed (200 MiB)."""

MAX_RATIO = 100
"""A member over :data:`RATIO_FROM` bytes that is this many times its compressed size is a zip
bomb, not a report."""

RATIO_FROM = 2**20
MAX_MEMBERS = 10_000
MAX_SESSIONS = 10_000
MAX_REPETITIONS = 10_000  # per session
MAX_DEPTH = 32  # of a JSON value (a summary, a prescription, a plan's details)
MANIFEST = "manifest.json"

_ID = r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}"
ID_RE = re.compile(_ID)
"""A session id a bundle carries (a uuid4's or a SHA-256's hex digits, as the record makes them,
and any other id of letters, digits, ``_`` and ``-``, at most 64): also its folder's name."""

_NAME_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,99}")  # an exercise, a source
_FILE = r"report\.html|summary\.json|[A-Za-z0-9][A-Za-z0-9_-]{0,63}\.(?:csv|mp4)"
_FILE_RE = re.compile(_FILE)
_MEMBER_RE = re.compile(rf"sessions/({_ID})/({_FILE})")
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")

CSP = (
    '<meta http-equiv="Content-Security-Policy" content="default-src \'none\'; '
    "style-src 'unsafe-inline'; img-src data:\">"
)
"""What an imported ``report.html`` gets before its markup: no script runs, nothing is
fetched (eetorch's reports need neither)."""


@dataclass(frozen=True)
class Exported:
    """What an export wrote: the file, the patient's label in it, the sessions, the files
    carried (a bundle's members, reports and the rest, without ``manifest.json``)."""

    path: Path
    label: str
    sessions: int
    files: int = 0


# -- the patient and their rows ---------------------------------------------------------------


def _patient(record: Record, patient: str) -> dict[str, Any]:
    name = str(patient).strip()
    for p in record.patients():
        if p["name"] == name:
            return p
    raise RecordError(
        f"{record.path}: no patient {name!r} (see `python -m eetorch.clinic patients`)"
    )


def _basename(text: str) -> str:
    return re.split(r"[\\/]", text.rstrip("\\/"))[-1]


def _absolute(text: str) -> bool:
    return text.startswith(("/", "\\", "~")) or re.match(r"[A-Za-z]:[\\/]", text) is not None


def _scrubber(name: str, pseudonym: str) -> Callable[[str], str]:
    """A function that replaces the name in a text by the pseudonym: the name as it is,
    HTML-escaped and JSON-escaped, in any case, where it stands as a word (not inside a longer
    run of letters and digits)."""
    variants = {
        name,
        html.escape(name),
        html.escape(name, quote=False),
        json.dumps(name)[1:-1],
        json.dumps(name, ensure_ascii=False)[1:-1],
    }
    parts = []
    for v in sorted(variants, key=len, reverse=True):
        pre = r"(?<![^\W_])" if v[:1].isalnum() else ""
        post = r"(?![^\W_])" if v[-1:].isalnum() else ""
        parts.append(pre + re.escape(v) + post)
    rx = re.compile("|".join(parts), re.IGNORECASE)
    return lambda text: rx.sub(pseudonym, text)


def _scrub_value(v: Any, scrub: Callable[[str], str]) -> Any:
    """``v`` with the name replaced in every string (keys too) and absolute paths cut to their
    file names."""
    if isinstance(v, str):
        return scrub(_basename(v) if _absolute(v) else v)
    if isinstance(v, Mapping):
        return {scrub(str(k)): _scrub_value(x, scrub) for k, x in v.items()}
    if isinstance(v, list):
        return [_scrub_value(x, scrub) for x in v]
    return v


@dataclass
class _Rows:
    """A patient's sessions as an export carries them."""

    patient: dict[str, Any]  # the record's row of the patient
    label: str  # the name, or the pseudonym
    rows: list[dict]  # the sessions to export (without ``patient``), scrubbed where pseudonymous
    reports: list[str | None]  # each session's report column as recorded
    scrub: Callable[[str], str] | None  # the name to the pseudonym, where pseudonymous


def _export_rows(record: Record, patient: str, pseudonym: bool) -> _Rows:
    """The patient's sessions as an export carries them (the module docstring)."""
    p = _patient(record, patient)
    rows = record.sessions(p["name"])
    reports = [r["report"] for r in rows]
    for r in rows:
        r.pop("patient", None)
    if not pseudonym:
        return _Rows(p, p["name"], rows, reports, None)
    if not p.get("pseudonym"):
        raise RecordError(f"{record.path}: patient {p['name']!r} has no pseudonym")
    scrub = _scrubber(p["name"], p["pseudonym"])
    out = []
    for r in rows:
        r = dict(r)
        for k in ("run_dir", "input", "report"):
            if r.get(k) is not None:
                r[k] = scrub(_basename(str(r[k])))
        out.append(_scrub_value(r, scrub))
    return _Rows(p, p["pseudonym"], out, reports, scrub)


def _plan_items(record: Record, name: str) -> list[dict[str, Any]]:
    keep = ("exercise", "times_per_week", "start", "end", "sets", "repetitions", "target",
            "unit", "tolerance", "details")  # fmt: skip
    return [{k: it.get(k) for k in keep} for it in record.plan(name)]


def _carried(report: Path, videos: bool) -> list[tuple[str, Path]]:
    """``(member name, file)`` of the report (``report.html``, whatever its file is called) and
    of the files beside it that a bundle carries, by name (:data:`_FILE_RE`)."""
    out = [("report.html", report)]
    for f in sorted(report.parent.iterdir()):
        if f.name == "report.html" or f == report or not f.is_file() or f.is_symlink():
            continue
        if _FILE_RE.fullmatch(f.name) and (videos or not f.name.endswith(".mp4")):
            out.append((f.name, f))
    return out


# -- writing files whole ----------------------------------------------------------------------


def _write_whole(out: Path, write: Callable[[io.BufferedWriter], None]) -> Path:
    """``write`` into a temporary file beside ``out``, synced and renamed into place."""
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out


def _member_info(name: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name, datetime.now().timetuple()[:6])
    info.external_attr = (stat.S_IFREG | 0o644) << 16
    info.compress_type = zipfile.ZIP_STORED if name.endswith(".mp4") else zipfile.ZIP_DEFLATED
    return info


# -- export -----------------------------------------------------------------------------------


def export_bundle(
    record: Record,
    patient: str,
    out: str | Path,
    *,
    pseudonym: bool = False,
    videos: bool = False,
) -> Exported:
    """Write the patient's bundle (the module docstring) to ``out``, whole (a temporary file
    renamed into place).

    Args:
        record: the open record.
        patient: the patient's name.
        out: the zip file to write (``.eetorch.zip`` is the suffix to give it).
        pseudonym: the record's pseudonym instead of the name, everywhere.
        videos: carry the ``*.mp4`` beside each report too.

    Raises:
        RecordError: no such patient.
        InputError: ``videos`` with ``pseudonym``, a session whose id cannot name a member
            (not :data:`ID_RE`), a bundle that the import would refuse (checked here first) or
            one over :data:`MAX_BYTES`.
    """
    from eetorch import __version__

    if videos and pseudonym:
        raise InputError("--videos with --pseudonym: a video shows the patient; export it apart")
    out = Path(out)
    ex = _export_rows(record, patient, pseudonym)
    scrub = ex.scrub
    members: list[tuple[str, Path]] = []
    for r, recorded in zip(ex.rows, ex.reports):
        sid = str(r["id"])
        if not ID_RE.fullmatch(sid):
            raise InputError(
                f"{record.path}: session {sid[:80]!r}: an id a bundle cannot carry "
                "(letters, digits, _ and -, at most 64)"
            )
        report = report_path(recorded, record.path)
        files = _carried(report, videos) if report is not None else []
        r["files"] = [name for name, _ in files]
        members += [(f"sessions/{sid}/{name}", f) for name, f in files]
    plan = _plan_items(record, ex.patient["name"])
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "eetorch": __version__,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "patient": {"label": ex.label, "pseudonym": bool(pseudonym)},
        "sessions": ex.rows,
        "plan": plan if scrub is None else _scrub_value(plan, scrub),
    }
    text = json.dumps(manifest, indent=1, ensure_ascii=False, allow_nan=False)
    try:  # what the clinic's import will check, checked here first
        _check_manifest(json.loads(text))
    except _Bad as bad:
        raise InputError(f"{out}: the bundle would be refused on import ({bad})") from None
    total = len(text.encode("utf-8")) + sum(f.stat().st_size for _, f in members)
    if total > MAX_BYTES:
        raise InputError(
            f"{out}: {total} bytes, over the {MAX_BYTES} a bundle may have"
            f"{' (leave out --videos)' if videos else ''}"
        )

    def write(f: io.BufferedWriter) -> None:
        with zipfile.ZipFile(f, "w") as zf:
            zf.writestr(_member_info(MANIFEST), text.encode("utf-8"))
            for name, src in members:
                info = _member_info(name)
                if scrub is None or name.endswith(".mp4"):
                    with open(src, "rb") as fin, zf.open(info, "w") as fout:
                        shutil.copyfileobj(fin, fout, 2**20)
                    continue
                data = src.read_bytes().decode("utf-8", errors="surrogateescape")
                if name.endswith(".json"):
                    try:
                        data = json.dumps(_scrub_value(json.loads(data), scrub), indent=2)
                    except (ValueError, RecursionError):
                        data = scrub(data)
                else:
                    data = scrub(data)
                zf.writestr(info, data.encode("utf-8", errors="surrogateescape"))

    _write_whole(out, write)
    return Exported(out, ex.label, len(ex.rows), len(members))


CSV_COLUMNS = (
    "patient",
    "date",
    "time",
    "exercise",
    "repetitions",
    "prescribed",
    "rom_mean_l",
    "rom_mean_r",
    "rom_mean",
    "unit",
    "symmetry_pct",
    "reps_unsure",
    "ended",
    "duration_s",
    "five_stands_s",
    "stands_in_30_s",
    "session",
)
"""The CSV's columns: the patient (name or pseudonym), the session's date and local time
(``HH:MM``, its own clock), exercise, repetitions counted and prescribed, mean range of motion
left / right / of all repetitions in ``unit`` (``deg``, ``cm``), symmetry (the smaller side's
mean over the larger's, %), repetitions the tracker was unsure of, how it ended, its length (s),
the sit-to-stand's five-stands time (s) and stands in 30 s, the session's id."""


def _cell(v: Any, digits: int = 2) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return v


def _text_cell(v: Any) -> str:
    """A text cell that a spreadsheet will not run as a formula."""
    s = "" if v is None else str(v)
    return "'" + s if s[:1] in ("=", "+", "-", "@", "\t", "\r") else s


def csv_rows(rows: list[Mapping[str, Any]], label: str) -> list[list[Any]]:
    """The CSV's rows (:data:`CSV_COLUMNS`) of session rows, the header first."""
    out: list[list[Any]] = [list(CSV_COLUMNS)]
    for r in rows:
        started = datetime.fromisoformat(str(r["started"]))
        out.append(
            [
                _text_cell(label),
                started.date().isoformat(),
                started.strftime("%H:%M"),
                _text_cell(r["exercise"]),
                _cell(r.get("count")),
                _cell(r.get("prescribed")),
                _cell(r.get("rom_mean_l")),
                _cell(r.get("rom_mean_r")),
                _cell(r.get("rom_mean")),
                _text_cell(r.get("unit")),
                _cell(r.get("symmetry_ratio_pct"), 1),
                _cell(r.get("reps_unsure")),
                _text_cell(r.get("ended")),
                _cell(r.get("duration_s"), 1),
                _cell(r.get("five_stands_s")),
                _cell(r.get("stands_in_30_s")),
                _text_cell(r["id"]),
            ]
        )
    return out


def export_csv(
    record: Record, patient: str, out: str | Path, *, pseudonym: bool = False
) -> Exported:
    """Write the patient's sessions as a CSV table (:data:`CSV_COLUMNS`, UTF-8, one row per
    session in order of start), whole.

    Raises:
        RecordError: no such patient.
    """
    out = Path(out)
    ex = _export_rows(record, patient, pseudonym)
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerows(csv_rows(ex.rows, ex.label))
    _write_whole(out, lambda f: f.write(buf.getvalue().encode("utf-8")))
    return Exported(out, ex.label, len(ex.rows))


def export_fhir(
    record: Record, patient: str, out: str | Path, *, pseudonym: bool = False
) -> Exported:
    """Write the patient's sessions as a FHIR Bundle of Observations
    (:func:`eetorch.clinic.fhir.fhir_bundle`; with ``pseudonym`` the Patient has the
    pseudonym as identifier and no name), whole.

    Raises:
        RecordError: no such patient.
    """
    from eetorch.clinic.fhir import fhir_bundle, write_fhir

    ex = _export_rows(record, patient, pseudonym)
    bundle = fhir_bundle(ex.rows, ex.label, name=None if pseudonym else ex.label)
    return Exported(write_fhir(bundle, out), ex.label, len(ex.rows))


def export_file_name(label: str, kind: str) -> str:
    """The file of one patient in ``export --all``'s folder: the label made safe (``[A-Za-z0-9_-]``
    and 8 hex digits of its SHA-256 where that changed it) and the kind's suffix."""
    safe = re.sub(r"[^A-Za-z0-9_-]+", "_", label).strip("_")[:40]
    if safe != label or not safe:
        safe = f"{safe}-{hashlib.sha256(label.encode('utf-8')).hexdigest()[:8]}".lstrip("-")
    return safe + {"bundle": ".eetorch.zip", "csv": ".csv", "fhir": ".fhir.json"}[kind]


# -- reading a bundle ---------------------------------------------------------------------------


class _Bad(Exception):
    """A part of a bundle that does not fit: where (a member, a field) and what."""

    def __init__(self, where: str, what: str) -> None:
        super().__init__(f"{where}: {what}")


def _show(v: Any) -> str:
    text = repr(v)
    return text if len(text) <= 60 else text[:57] + "..."


def _type(v: Any, w: str, kinds: tuple[type, ...], what: str, null: bool) -> bool:
    """Whether ``v`` is given (not ``None``); refuse another type (a bool is no number)."""
    if v is None:
        if null:
            return False
        raise _Bad(w, f"must be {what}, got null")
    if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
        raise _Bad(w, f"must be {what}{' or null' if null else ''}, got {_show(v)}")
    return True


def _str(
    v: Any,
    w: str,
    *,
    null: bool = True,
    max_len: int = 4096,
    pattern: re.Pattern | None = None,
    kind: str = "a name (letters, digits, _, - and ., at most 100)",
    choices: tuple[str, ...] | None = None,
) -> None:
    if not _type(v, w, (str,), "a string", null):
        return
    if choices is not None and v not in choices:
        raise _Bad(w, f"{_show(v)} is not one of {', '.join(choices)}")
    if len(v) > max_len:
        raise _Bad(w, f"longer than {max_len} characters")
    if pattern is not None and not pattern.fullmatch(v):
        raise _Bad(w, f"{_show(v)} is not {kind}")


def _number(lo: float | None = None, hi: float | None = None) -> Callable[[Any, str], None]:
    span = "a number" + (f" in {lo:g}..{hi:g}" if lo is not None and hi is not None else
                         f" >= {lo:g}" if lo is not None else "")  # fmt: skip

    def check(v: Any, w: str) -> None:
        if not _type(v, w, (int, float), span, True):
            return
        if v != v or v in (float("inf"), float("-inf")):
            raise _Bad(w, f"must be {span}, got {_show(v)}")
        if (lo is not None and v < lo) or (hi is not None and v > hi):
            raise _Bad(w, f"must be {span}, got {_show(v)}")

    return check


def _whole(lo: int = 0, hi: int | None = None, null: bool = True) -> Callable[[Any, str], None]:
    span = f"a whole number {lo}..{hi}" if hi is not None else f"a whole number >= {lo}"

    def check(v: Any, w: str) -> None:
        if _type(v, w, (int,), span, null) and (v < lo or (hi is not None and v > hi)):
            raise _Bad(w, f"must be {span}, got {_show(v)}")

    return check


def _time(aware: bool, null: bool) -> Callable[[Any, str], None]:
    def check(v: Any, w: str) -> None:
        if not _type(v, w, (str,), "an ISO 8601 date and time", null):
            return
        try:
            t = datetime.fromisoformat(v)
        except ValueError:
            raise _Bad(w, f"{_show(v)} is not an ISO 8601 date and time") from None
        if aware and t.utcoffset() is None:
            raise _Bad(w, f"{_show(v)} has no UTC offset")

    return check


def _depth(v: Any) -> int:
    deepest, todo = 0, [(v, 1)]
    while todo:
        x, d = todo.pop()
        deepest = max(deepest, d)
        if isinstance(x, dict):
            todo += [(y, d + 1) for y in x.values()]
        elif isinstance(x, list):
            todo += [(y, d + 1) for y in x]
    return deepest


def _object(v: Any, w: str) -> None:
    if _type(v, w, (dict,), "a JSON object", True) and _depth(v) > MAX_DEPTH:
        raise _Bad(w, f"nested deeper than {MAX_DEPTH}")


_FIGURE = _number(-1e4, 1e4)  # a figure of motion, deg or cm
_SECONDS = _number(0.0, 1e7)
_COUNT = _whole(0, 10**7)

SESSION_FIELDS: dict[str, Callable[[Any, str], None]] = {
    "id": lambda v, w: _str(
        v,
        w,
        null=False,
        max_len=64,
        pattern=ID_RE,
        kind="an id (letters, digits, _ and -, at most 64)",
    ),
    "exercise": lambda v, w: _str(v, w, null=False, max_len=100, pattern=_NAME_RE),
    "source": lambda v, w: _str(v, w, null=False, max_len=100, pattern=_NAME_RE),
    "started": _time(aware=True, null=False),
    "started_utc": lambda v, w: _str(v, w, max_len=40),
    "local_date": lambda v, w: _str(v, w, max_len=10),
    "ended": lambda v, w: _str(v, w, null=False, choices=ENDINGS),
    "finished": _time(aware=False, null=True),
    "run_dir": _str,
    "input": _str,
    "version": lambda v, w: _str(v, w, max_len=100),
    "config_hash": lambda v, w: _str(v, w, max_len=100),
    "prescription": _object,
    "duration_s": _SECONDS,
    "frames": _COUNT,
    "count": _COUNT,
    "unit": lambda v, w: _str(v, w, choices=("deg", "cm")),
    "prescribed": _COUNT,
    "target": _FIGURE,
    "tolerance": _FIGURE,
    "reached": _COUNT,
    "judged": _COUNT,
    "rom_mean": _FIGURE,
    "rom_max": _FIGURE,
    "peak_max": _FIGURE,
    "rom_mean_l": _FIGURE,
    "rom_mean_r": _FIGURE,
    "symmetry_diff": _FIGURE,
    "symmetry_ratio_pct": _number(0.0, 100.0),
    "rep_duration_mean_s": _SECONDS,
    "reps_unsure": _COUNT,
    "fraction_unsure": _number(0.0, 1.0),
    "five_stands_s": _SECONDS,
    "stands_in_30_s": _COUNT,
    "report": _str,
    "error": lambda v, w: _str(v, w, max_len=10_000),
    "summary": _object,
    "repetitions": lambda v, w: None,  # checked row by row (REPETITION_FIELDS)
    "files": lambda v, w: None,  # checked against the members
}
"""A bundle's session: every field required (``null`` where allowed), no other; the record's
columns (:meth:`Record.sessions`) and ``repetitions`` and ``files``."""

REPETITION_FIELDS: dict[str, Callable[[Any, str], None]] = {
    "side": lambda v, w: _str(v, w, null=False, choices=("l", "r", "both")),
    "rep": _whole(1, MAX_REPETITIONS, null=False),
    "repetition": _whole(1, MAX_REPETITIONS),
    "rom": _FIGURE,
    "peak": _FIGURE,
    "unsure": _whole(0, 1),
}
"""A session's repetition (its side, place, number, range of motion, peak, unsure mark)."""


def _fields(d: Any, w: str, fields: Mapping[str, Callable[[Any, str], None]]) -> None:
    if not isinstance(d, dict):
        raise _Bad(w, f"must be a JSON object, got {_show(d)}")
    missing = [k for k in fields if k not in d]
    if missing:
        raise _Bad(w, f"no {', '.join(missing[:5])}{', ...' if len(missing) > 5 else ''}")
    extra = sorted(str(k) for k in d if k not in fields)
    if extra:
        raise _Bad(w, f"unknown fields {_show(extra)}")
    for k, check in fields.items():
        check(d[k], f"{w}.{k}")


def _list(v: Any, w: str, most: int) -> list:
    if not isinstance(v, list):
        raise _Bad(w, f"must be a list, got {_show(v)}")
    if len(v) > most:
        raise _Bad(w, f"more than {most} items")
    return v


def _check_manifest(m: Any, *, where: str = MANIFEST) -> None:
    """Check a bundle's manifest (the module docstring, :data:`SESSION_FIELDS`).

    Raises:
        _Bad: the first field that does not fit.
    """
    if not isinstance(m, dict):
        raise _Bad(where, f"must be a JSON object, got {_show(m)}")
    if m.get("format") != FORMAT:
        raise _Bad(f"{where}: format", f"{_show(m.get('format'))} is not {FORMAT!r}")
    _whole(1, None, null=False)(m.get("format_version"), f"{where}: format_version")
    if m["format_version"] > FORMAT_VERSION:
        raise _Bad(
            f"{where}: format_version",
            f"{m['format_version']} is newer than this eetorch reads ({FORMAT_VERSION}); "
            "update eetorch",
        )
    top = {
        "format": lambda v, w: None,
        "format_version": lambda v, w: None,
        "eetorch": lambda v, w: _str(v, w, null=False, max_len=100),
        "created": _time(aware=False, null=False),
        "patient": lambda v, w: None,
        "sessions": lambda v, w: None,
        "plan": lambda v, w: None,
    }
    _fields(m, where, top)
    label_fields = {
        "label": lambda v, w: _str(v, w, null=False, max_len=200),
        "pseudonym": lambda v, w: _type(v, w, (bool,), "true or false", False),
    }
    _fields(m["patient"], f"{where}: patient", label_fields)
    label = m["patient"]["label"]
    if not label.strip() or label != label.strip() or _CONTROL.search(label):
        raise _Bad(
            f"{where}: patient.label",
            f"{_show(label)} is empty, has spaces at an end or control characters",
        )
    seen: set[str] = set()
    for k, s in enumerate(_list(m["sessions"], f"{where}: sessions", MAX_SESSIONS)):
        w = f"{where}: sessions[{k}]"
        _fields(s, w, SESSION_FIELDS)
        if s["id"] in seen:
            raise _Bad(f"{w}.id", f"{s['id']!r} is there twice")
        seen.add(s["id"])
        places: set[tuple[str, int]] = set()
        for j, r in enumerate(_list(s["repetitions"], f"{w}.repetitions", MAX_REPETITIONS)):
            _fields(r, f"{w}.repetitions[{j}]", REPETITION_FIELDS)
            if (r["side"], r["rep"]) in places:
                raise _Bad(f"{w}.repetitions[{j}]", f"side {r['side']!r} rep {r['rep']} twice")
            places.add((r["side"], r["rep"]))
        files = _list(s["files"], f"{w}.files", 100)
        for j, f in enumerate(files):
            if not isinstance(f, str) or not _FILE_RE.fullmatch(f):
                raise _Bad(f"{w}.files[{j}]", f"{_show(f)} is not a file a bundle carries")
        if len(set(files)) != len(files):
            raise _Bad(f"{w}.files", "a file is there twice")
    plan = _list(m["plan"], f"{where}: plan", 1000)
    if plan:
        from eetorch.clinic.plan import normalise_plan

        if any(isinstance(it, dict) and _depth(it) > MAX_DEPTH for it in plan):
            raise _Bad(f"{where}: plan", f"nested deeper than {MAX_DEPTH}")
        try:
            normalise_plan({"exercises": plan}, where=f"{where}: plan")
        except InputError as err:
            raise _Bad(*str(err).split(": ", 1)) from None


@dataclass(frozen=True)
class Bundle:
    """A bundle that :func:`read_bundle` has checked: its file, manifest and members (names
    ``sessions/<id>/<file>`` to their zip entries)."""

    path: Path
    manifest: dict[str, Any]
    members: dict[str, zipfile.ZipInfo]


def _end_of_directory(path: Path, size: int) -> tuple[int, int]:
    """``(entries, directory bytes)`` from the zip's end record, read before :mod:`zipfile`
    reads the directory (so that a directory of millions of entries is refused unread).

    Raises:
        _Bad: no end record at the very end (a comment or trailing bytes), or a ZIP64 one
            (an eetorch bundle needs neither).
    """
    with open(path, "rb") as f:
        if size < 22:
            raise _Bad("zip", "not an eetorch bundle (not a zip file)")
        f.seek(size - 22)
        end = f.read(22)
    if end[:4] != b"PK\x05\x06":
        raise _Bad("zip", "not an eetorch bundle (not a zip file, or one with bytes after its end)")
    _, _, _, _, entries, cd_size, cd_offset, _ = struct.unpack("<4s4H2LH", end)
    if entries == 0xFFFF or cd_size == 0xFFFFFFFF or cd_offset == 0xFFFFFFFF:
        raise _Bad("zip", "a ZIP64 archive (an eetorch bundle is never one)")
    return entries, cd_size


def _check_member(info: zipfile.ZipInfo) -> None:
    name = info.filename
    w = f"member {_show(name)}"
    if name.startswith(("/", "\\")) or re.match(r"[A-Za-z]:", name) or "\\" in name:
        raise _Bad(w, "an absolute path or a Windows path")
    if ".." in name.split("/"):
        raise _Bad(w, "a path that leaves the bundle (..)")
    if stat.S_ISLNK(info.external_attr >> 16):
        raise _Bad(w, "a symbolic link")
    if info.is_dir() or (name != MANIFEST and not _MEMBER_RE.fullmatch(name)):
        raise _Bad(w, "not a member an eetorch bundle has (manifest.json, sessions/<id>/<file>)")
    if info.flag_bits & 0x1:
        raise _Bad(w, "encrypted")
    if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
        raise _Bad(w, f"compressed by method {info.compress_type} (stored or deflated only)")
    if info.file_size > RATIO_FROM and info.file_size > MAX_RATIO * max(info.compress_size, 1):
        raise _Bad(
            w,
            f"{info.file_size} bytes from {info.compress_size} compressed: a zip bomb "
            f"(over {MAX_RATIO} times)",
        )


def _chunks(zf: zipfile.ZipFile, info: zipfile.ZipInfo) -> Iterator[bytes]:
    """The member's bytes, a MiB at a time (never more than its header says; its CRC is
    checked at its end)."""
    with zf.open(info) as f:
        while True:
            chunk = f.read(2**20)
            if not chunk:
                return
            yield chunk


def read_bundle(path: str | Path) -> Bundle:
    """Read and check a bundle whole (the module docstring): nothing is written.

    Raises:
        InputError: ``PATH: where: what`` for the first thing that does not fit (not a zip,
            too large, a zip bomb, a member's name, type or content, a field of the manifest).
    """
    path = Path(path)
    try:
        return _read_bundle(path)
    except _Bad as bad:
        raise InputError(f"{path}: {bad}") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError) as err:
        raise InputError(f"{path}: a damaged zip file ({err})") from None
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror or err})") from None


def _read_bundle(path: Path) -> Bundle:
    size = path.stat().st_size
    if size > MAX_BYTES:
        raise _Bad("zip", f"{size} bytes, over the {MAX_BYTES} a bundle may have")
    entries, cd_size = _end_of_directory(path, size)
    if entries > MAX_MEMBERS + 1 or cd_size > (MAX_MEMBERS + 1) * 400:
        raise _Bad("zip", f"{entries} members, over the {MAX_MEMBERS} a bundle may have")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
        names = [i.filename for i in infos]
        if len(set(names)) != len(names):
            twice = sorted({n for n in names if names.count(n) > 1})
            raise _Bad(f"member {_show(twice[0])}", "there twice")
        for info in infos:
            _check_member(info)
        total = sum(i.file_size for i in infos)
        if total > MAX_BYTES:
            raise _Bad("zip", f"{total} bytes uncompressed, over the {MAX_BYTES} a bundle may have")
        if MANIFEST not in names:
            raise _Bad(MANIFEST, "not in the bundle (not an eetorch bundle)")
        for info in infos:  # every member read whole once: sizes and CRCs
            got = 0
            for chunk in _chunks(zf, info):
                got += len(chunk)
            if got != info.file_size:
                raise _Bad(f"member {_show(info.filename)}", "shorter than its header says")
        raw = zf.read(MANIFEST)
    try:
        manifest = json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as err:
        raise _Bad(MANIFEST, f"not UTF-8 text (byte {err.start + 1})") from None
    except json.JSONDecodeError as err:
        raise _Bad(MANIFEST, f"not JSON ({err.msg} at line {err.lineno})") from None
    except RecursionError:
        raise _Bad(MANIFEST, f"nested deeper than {MAX_DEPTH}") from None
    _check_manifest(manifest)
    members = {i.filename: i for i in infos if i.filename != MANIFEST}
    listed = set()
    for k, s in enumerate(manifest["sessions"]):
        for f in s["files"]:
            name = f"sessions/{s['id']}/{f}"
            if name not in members:
                raise _Bad(f"{MANIFEST}: sessions[{k}].files", f"{f!r} is not in the bundle")
            listed.add(name)
    for name in members:
        if name not in listed:
            raise _Bad(f"member {_show(name)}", f"not listed in {MANIFEST}")
    return Bundle(path, manifest, members)


# -- import -------------------------------------------------------------------------------------


def guard_report(data: bytes) -> bytes:
    """An imported report with :data:`CSP` before its first markup: after a leading
    ``<!DOCTYPE html>`` (the page keeps its standards mode), else at its very start."""
    m = re.match(rb"\s*<!doctype\s+html\s*>", data, re.IGNORECASE)
    at = m.end() if m else 0
    return data[:at] + CSP.encode("ascii") + data[at:]


def _folder_name(sid: str) -> str:
    return hashlib.sha256(f"eetorch-session/{sid}".encode()).hexdigest()[:16]


def _copy_members(
    zf: zipfile.ZipFile, bundle: Bundle, sid: str, files: list[str], dest: Path
) -> None:
    """The session's members into ``dest`` (a temporary folder renamed into place)."""
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.", dir=dest.parent))
    try:
        for f in files:
            info = bundle.members[f"sessions/{sid}/{f}"]
            target = tmp / f  # f is one of _FILE_RE's names: no folder, no ..
            if f == "report.html":
                target.write_bytes(guard_report(b"".join(_chunks(zf, info))))
                continue
            with open(target, "wb") as out:
                for chunk in _chunks(zf, info):
                    out.write(chunk)
        if dest.exists():
            shutil.rmtree(dest)  # a copy left by an import that did not finish
        os.replace(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def import_bundle(record: Record, path: str | Path) -> tuple[int, int, int]:
    """Merge a bundle into ``record``: checked whole first (:func:`read_bundle`), then the
    files of its new sessions copied into :meth:`Record.imported_reports` (each session's
    ``report`` pointing at its copy), its sessions added in one transaction, its plan stored
    where the patient has none.

    Returns:
        ``(added, already there, refused)``; refused is 0 (a bundle that does not fit is
        refused whole).

    Raises:
        InputError: the bundle does not fit (one line naming the file, where and what); nothing
            is written.
    """
    bundle = read_bundle(path)
    path = bundle.path
    m = bundle.manifest
    label = m["patient"]["label"]
    folder = record.imported_reports(label)
    rows, made = [], []
    with zipfile.ZipFile(path) as zf:
        try:
            for s in m["sessions"]:
                row = {k: v for k, v in s.items() if k != "files"}
                row.update(patient=label, report=None)
                if record.session(s["id"]) is None and s["files"]:
                    dest = folder / _folder_name(s["id"])
                    _copy_members(zf, bundle, s["id"], s["files"], dest)
                    made.append(dest)
                    if "report.html" in s["files"]:
                        row["report"] = str(dest / "report.html")
                rows.append(row)
            try:
                added = record.add_sessions(rows)
            except ValueError as err:
                raise InputError(f"{path}: {MANIFEST}: {err}") from None
        except BaseException:
            for d in made:
                shutil.rmtree(d, ignore_errors=True)
            raise
    if m["plan"] and not record.plan(label):
        record.set_plan(label, {"exercises": m["plan"], "source": path.name})
    n = sum(added)
    return n, len(added) - n, 0
