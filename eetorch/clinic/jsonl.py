"""Import the per-patient JSON Lines histories (:mod:`eetorch.exercise.history`) into the record.

Each line (as eetorch.exercise wrote them before the record) becomes a session of source
``history``: its ``date`` the start (a date without offset is taken in this computer's local
time), ended ``unknown`` (unless the line says how it ended), its figures the session's columns
and its ``rom_by_side`` the repetitions (no peaks: the history has none). The session's id is
derived from the line's patient, date, exercise and report, so importing a history twice, or a
history that has grown since, adds each session once. A line that is not a session (torn JSON,
a missing or mistyped field) is named on stderr as ``FILE:LINE: what`` and skipped; the other
lines are imported.
"""

from __future__ import annotations

import hashlib
import json
import sys
from collections.abc import Callable, Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

from eetorch.clinic.record import ENDINGS, Record, figures_from_summary, repetitions_from_summary
from eetorch.errors import InputError

__all__ = ["history_session", "import_jsonl", "session_id_of_line"]

_NUMBERS = (
    "rom_mean",
    "rom_max",
    "peak_max",
    "target_angle",
    "tolerance",
    "duration_mean_s",
    "five_stands_s",
)
_COUNTS = ("prescribed", "reached", "judged", "stands_in_30_s")


class _Refused(ValueError):
    """A line that is not a session (its message says why)."""


def session_id_of_line(line: Mapping[str, Any]) -> str:
    """The session id of a history line: the SHA-256 of its patient, date, exercise and report
    (32 hex digits, as a uuid4's)."""
    key = json.dumps(
        [
            "history",
            line.get("patient"),
            line.get("date"),
            line.get("exercise"),
            line.get("report"),
        ],
        ensure_ascii=False,
    )
    return hashlib.sha256(key.encode("utf-8")).hexdigest()[:32]


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check(e: Any) -> None:
    if not isinstance(e, dict):
        raise _Refused(f"not a JSON object (a {type(e).__name__})")
    for key in ("date", "patient", "exercise", "count"):
        if key not in e:
            raise _Refused(f"no {key!r}")
    for key in ("date", "patient", "exercise"):
        if not isinstance(e[key], str) or not e[key].strip():
            raise _Refused(f"{key} must be a non-empty string, got {e[key]!r}")
    if isinstance(e["count"], bool) or not isinstance(e["count"], int) or e["count"] < 0:
        raise _Refused(f"count must be a whole number >= 0, got {e['count']!r}")
    try:
        datetime.fromisoformat(e["date"])
    except ValueError:
        raise _Refused(f"date {e['date']!r} is not ISO 8601") from None
    for key in _NUMBERS:
        if e.get(key) is not None and not _is_number(e[key]):
            raise _Refused(f"{key} must be a number or null, got {e[key]!r}")
    for key in _COUNTS:
        if e.get(key) is not None and (isinstance(e[key], bool) or not isinstance(e[key], int)):
            raise _Refused(f"{key} must be a whole number or null, got {e[key]!r}")
    rbs = e.get("rom_by_side")
    if rbs is not None and not (
        isinstance(rbs, dict)
        and all(
            isinstance(v, list) and all(x is None or _is_number(x) for x in v) for v in rbs.values()
        )
    ):
        raise _Refused("rom_by_side must map each side to a list of numbers")
    for key in ("symmetry",):
        if e.get(key) is not None and not isinstance(e[key], dict):
            raise _Refused(f"{key} must be an object or null, got {e[key]!r}")
    for key in ("report", "ended"):
        if e.get(key) is not None and not isinstance(e[key], str):
            raise _Refused(f"{key} must be a string or null, got {e[key]!r}")


def history_session(line: Mapping[str, Any]) -> dict[str, Any]:
    """The record's session (a row for :meth:`Record.add_sessions`) of a checked history line."""
    started = datetime.fromisoformat(line["date"])
    if started.tzinfo is None:
        started = started.astimezone()  # the wall-clock time here, with this computer's offset
    summary = {  # the line in the shape of summary.json, for the record's reading of it
        "exercise": line["exercise"],
        "count": line["count"],
        "rom_mean": line.get("rom_mean"),
        "rom_max": line.get("rom_max"),
        "peak_max": line.get("peak_max"),
        "rom_by_side": line.get("rom_by_side"),
        "symmetry": line.get("symmetry"),
        "duration_mean_s": line.get("duration_mean_s"),
        "prescription": {
            "target_angle": line.get("target_angle"),
            "tolerance": line.get("tolerance"),
        },
        "comparison": {"reached": line.get("reached"), "judged": line.get("judged")},
        "chair_stand": {
            "five_stands_s": line.get("five_stands_s"),
            "stands_in_30_s": line.get("stands_in_30_s"),
        },
    }
    figures = figures_from_summary(summary)
    figures["prescribed"] = line.get("prescribed")
    ended = line.get("ended")
    return {
        "id": session_id_of_line(line),
        "patient": line["patient"],
        "exercise": line["exercise"],
        "source": "history",
        "started": started,
        "ended": ended if ended in ENDINGS else "unknown",
        "report": line.get("report"),
        "summary": dict(line),
        **figures,
        "repetitions": repetitions_from_summary(summary),
    }


def import_jsonl(
    record: Record, path: str | Path, *, warn: Callable[[str], None] | None = None
) -> tuple[int, int, int]:
    """Import one history file into ``record`` (one transaction).

    Args:
        record: the open record.
        path: the ``.jsonl`` history.
        warn: called with ``FILE:LINE: what`` for each refused line (default: printed on
            stderr).

    Returns:
        ``(added, skipped_duplicates, refused_lines)``.

    Raises:
        InputError: the file cannot be read.
    """
    path = Path(path)
    warn = warn or (lambda msg: print(msg, file=sys.stderr))
    try:
        data = path.read_bytes()
    except OSError as err:
        raise InputError(f"{path}: cannot read ({err.strerror})") from None
    rows, refused = [], 0
    for k, raw in enumerate(data.split(b"\n"), start=1):
        if not raw.strip():
            continue
        try:
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                raise _Refused(f"not UTF-8 text (byte {err.start + 1})") from None
            try:
                e = json.loads(text)
            except json.JSONDecodeError as err:
                raise _Refused(f"not a JSON object ({err.msg} at column {err.colno})") from None
            _check(e)
            rows.append(history_session(e))
        except _Refused as why:
            refused += 1
            warn(f"{path}:{k}: {why}")
    added = record.add_sessions(rows)
    n = sum(added)
    return n, len(added) - n, refused
