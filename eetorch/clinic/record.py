"""The session record: one row for every exercise session, in one SQLite file.

Every analysed or live session is a row of ``sessions`` (its patient, exercise, source, start,
how it ended, its figures) with a row of ``repetitions`` per repetition and side; ``plans``
holds what each patient is prescribed, from which :meth:`Record.adherence` counts the sessions
done against those due. The file lives at :func:`default_records_path`
(``platformdirs.user_data_path("eetorch") / "records.sqlite"``; ``EETORCH_RECORDS`` overrides).

A session is written in two transactions: :meth:`Record.open_session` when it starts (ended
``unknown``, so a process killed during the session leaves a row that says so) and
:meth:`Record.finish_session` when it ends (its figures and repetitions, replaced whole). The
journal is SQLite's write-ahead log, each write one ``BEGIN IMMEDIATE`` transaction waited on
for up to :data:`BUSY_TIMEOUT_S` and retried, so processes writing at once lose nothing and a
killed one leaves every committed session intact. All the SQL of the record is here and in
:mod:`eetorch.clinic.schema` (plain DB-API calls), so another backend could implement the same
class. See docs/record.md.

Example::

    with Record.open() as rec:
        sid = session_id_for(run_dir)
        rec.open_session(sid, patient="anna", exercise="shoulder_abduction", source="video",
                         started=datetime.now().astimezone(), run_dir=str(run_dir))
        ...
        rec.finish_session(sid, ended="end_of_source", summary=summary, duration_s=41.2,
                           frames=1030, report=str(run_dir / "report.html"))
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import secrets
import shutil
import sqlite3
import threading
import time
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from datetime import date, datetime, timezone
from pathlib import Path
from typing import Any

import platformdirs

from eetorch.clinic import schema
from eetorch.errors import InputError

__all__ = [
    "BUSY_TIMEOUT_S",
    "DEFAULT_RECORDS",
    "ENDINGS",
    "Record",
    "RecordError",
    "config_hash",
    "default_records_path",
    "figures_from_summary",
    "repetitions_from_summary",
    "session_id_for",
]

ENDINGS = (
    "end_of_source",
    "max_frames",
    "quit",
    "interrupted",
    "terminated",
    "hangup",
    "camera_lost",
    "error",
    "unknown",
)
"""How a session can end: its source ran out, ``max_frames`` was reached, the user quit (q, Esc),
Ctrl-C, SIGTERM, SIGHUP, the camera was lost, an exception, or not known (the process died
before :meth:`Record.finish_session`, or an imported session that does not say)."""

BUSY_TIMEOUT_S = 30.0
"""How long one statement waits for another process's write lock."""

_RETRIES = 5  # whole transactions retried on "database is locked" after the busy timeout

_FIGURES = (
    "count",
    "unit",
    "prescribed",
    "target",
    "tolerance",
    "reached",
    "judged",
    "rom_mean",
    "rom_max",
    "peak_max",
    "rom_mean_l",
    "rom_mean_r",
    "symmetry_diff",
    "symmetry_ratio_pct",
    "rep_duration_mean_s",
    "reps_unsure",
    "fraction_unsure",
    "five_stands_s",
    "stands_in_30_s",
)
"""The session columns that :func:`figures_from_summary` fills."""

_SESSION_COLUMNS = (
    "exercise",
    "source",
    "started",
    "ended",
    "finished",
    "run_dir",
    "input",
    "version",
    "config_hash",
    "prescription",
    "duration_s",
    "frames",
    *_FIGURES,
    "report",
    "error",
    "summary",
)
_JSON_COLUMNS = ("prescription", "summary")
_REPETITION_COLUMNS = ("side", "rep", "repetition", "rom", "peak", "unsure")


class RecordError(InputError):
    """The record file cannot be used (not a database, damaged, newer, locked) or a patient is
    unknown: one line that starts with the file's path."""


def default_records_path() -> Path:
    """The record's default file: ``$EETORCH_RECORDS`` where set, else
    ``platformdirs.user_data_path("eetorch") / "records.sqlite"``."""
    env = os.environ.get("EETORCH_RECORDS", "").strip()
    if env:
        return Path(env).expanduser()
    return platformdirs.user_data_path("eetorch") / "records.sqlite"


DEFAULT_RECORDS = default_records_path
"""The default record file (a callable: the environment is read on each call)."""


def session_id_for(run_dir: str | Path) -> str:
    """The session id of a run directory: read from ``run_dir/session_id``, or made (a uuid4's
    hex) and written there, so that analysing the same run again updates its session.

    The file is written whole (a temporary file linked into place, ``os.replace`` where the file
    system has no links): of two processes that ask at once, both get the id that is stored.

    Raises:
        RecordError: ``run_dir/session_id`` holds no session id (hex digits), or cannot be
            read or written.
    """
    run_dir = Path(run_dir)
    path = run_dir / "session_id"
    try:
        if not path.exists():
            run_dir.mkdir(parents=True, exist_ok=True)
            new = uuid.uuid4().hex
            tmp = run_dir / f".session_id.{os.getpid()}.{new[:8]}.tmp"
            with open(tmp, "w", encoding="ascii") as f:
                f.write(new + "\n")
                f.flush()
                os.fsync(f.fileno())
            try:
                try:
                    os.link(tmp, path)  # fails where another process stored one first
                except FileExistsError:
                    pass
                except OSError:  # a file system without hard links
                    os.replace(tmp, path)
            finally:
                tmp.unlink(missing_ok=True)
        sid = path.read_text(encoding="ascii", errors="replace").strip()
    except OSError as err:
        raise RecordError(f"{path}: cannot keep the session id there ({err.strerror})") from None
    if not sid or not all(c in "0123456789abcdef" for c in sid.lower()):
        raise RecordError(f"{path}: not a session id (hex digits), got {sid[:40]!r}")
    return sid


def _plain(v: Any) -> Any:
    """``v`` with mappings as dicts and sequences as lists (a Hydra config included)."""
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, Sequence) and not isinstance(v, (str, bytes)):
        return [_plain(x) for x in v]
    return v


def config_hash(cfg: Mapping[str, Any]) -> str:
    """The first 16 hex digits of the SHA-256 of the configuration's canonical JSON (keys
    sorted, no spaces): two sessions analysed with the same resolved configuration share it."""
    text = json.dumps(
        _plain(cfg), sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=str
    )
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


# -- the figures of a summary ------------------------------------------------------------------


def _num(v: Any) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def _int(v: Any) -> int | None:
    if v is None:
        return None
    try:
        return int(v)
    except (TypeError, ValueError):
        return None


def _clean(v: Any) -> Any:
    """For JSON: NaN and infinities to ``None``, numpy scalars and arrays to Python."""
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, Mapping):
        return {str(k): _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if hasattr(v, "tolist") and callable(v.tolist):  # numpy arrays and scalars
        return _clean(v.tolist())
    if isinstance(v, Path):
        return str(v)
    return v


def _json(v: Any) -> str | None:
    if v is None:
        return None
    return json.dumps(_clean(v), sort_keys=True, allow_nan=False, ensure_ascii=False, default=str)


def _exercise_info(exercise: str) -> tuple[str | None, str | None]:
    """``(mode, unit)`` of a catalogue exercise, ``(None, None)`` for another name."""
    from eetorch.catalogue import CATALOGUE  # numpy: only where a summary lacks them

    e = CATALOGUE.get(exercise)
    return (e.mode, e.unit) if e is not None else (None, None)


def figures_from_summary(summary: Mapping[str, Any] | None) -> dict[str, Any]:
    """The session columns of :data:`_FIGURES` from a session's ``summary.json`` content
    (:func:`eetorch.exercise.report.summary_dict`); all ``None`` without a summary."""
    out: dict[str, Any] = dict.fromkeys(_FIGURES)
    if not summary:
        return out
    pres = summary.get("prescription") or {}
    comp = summary.get("comparison") or {}
    sym = summary.get("symmetry") or {}
    rel = summary.get("reliability") or {}
    cs = summary.get("chair_stand") or {}
    unit = (summary.get("exercise_settings") or {}).get("unit")
    if unit is None and summary.get("exercise"):
        unit = _exercise_info(str(summary["exercise"]))[1]
    sets, reps = _int(pres.get("sets", 1)), _int(pres.get("repetitions"))
    unsure = rel.get("repetitions_unsure")
    out.update(
        count=_int(summary.get("count")),
        unit=unit or "deg",
        prescribed=sets * reps if sets is not None and reps is not None else None,
        target=_num(pres.get("target_angle")),
        tolerance=_num(pres.get("tolerance")),
        reached=_int(comp.get("reached")),
        judged=_int(comp.get("judged")),
        rom_mean=_num(summary.get("rom_mean")),
        rom_max=_num(summary.get("rom_max")),
        peak_max=_num(summary.get("peak_max")),
        rom_mean_l=_num(sym.get("left_mean_rom")),
        rom_mean_r=_num(sym.get("right_mean_rom")),
        symmetry_diff=_num(sym.get("difference")),
        symmetry_ratio_pct=_num(sym.get("ratio_pct")),
        rep_duration_mean_s=_num(summary.get("duration_mean_s")),
        reps_unsure=len(unsure) if isinstance(unsure, (list, tuple)) else None,
        fraction_unsure=_num(rel.get("fraction_unsure")),
        five_stands_s=_num(cs.get("five_stands_s")),
        stands_in_30_s=_int(cs.get("stands_in_30_s")),
    )
    return out


def repetitions_from_summary(summary: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """One row per repetition and side from a summary's ``rom_by_side`` and ``peak_by_side``.

    ``rep`` is the repetition's place among its side's (from 1); ``repetition`` is the session's
    repetition number, as the report numbers them: the same as ``rep`` where every repetition
    has every side (bilateral, unilateral, whole-body), else (alternating, turns to either side)
    taken from the prescription's verdicts where they cover the side, else ``None``. ``unsure``
    (1/0) marks the repetitions of ``reliability["repetitions_unsure"]`` (``None`` without
    reliability marks or a repetition number). ``peak`` is ``None`` where ``peak_by_side`` does
    not cover the side.
    """
    if not summary:
        return []
    roms = summary.get("rom_by_side") or {}
    peaks = summary.get("peak_by_side") or {}
    verdicts = (summary.get("comparison") or {}).get("verdicts") or []
    mode = summary.get("mode")
    if mode is None and len(roms) > 1 and summary.get("exercise"):
        mode = _exercise_info(str(summary["exercise"]))[0]
    rel = summary.get("reliability")
    marks = rel.get("repetitions_unsure") if isinstance(rel, Mapping) else None
    unsure_set = {int(i) for i in marks} if isinstance(marks, (list, tuple)) else None
    rows = []
    for side, values in roms.items():
        values = list(values or [])
        n = len(values)
        if mode in ("alternating", "axial"):
            nums = [_int(v.get("repetition")) for v in verdicts if v.get("side") == side]
            numbers = nums if len(nums) == n and None not in nums else [None] * n
        elif mode is None and len(roms) > 1:
            numbers = [None] * n  # cannot tell how the sides' repetitions interleave
        else:
            numbers = list(range(1, n + 1))
        pk = list(peaks.get(side) or [])
        if len(pk) != n:
            pk = [None] * n
        for k, (rom, peak, number) in enumerate(zip(values, pk, numbers), start=1):
            unsure = None
            if unsure_set is not None and number is not None:
                unsure = int(number in unsure_set)
            rows.append(
                {
                    "side": str(side),
                    "rep": k,
                    "repetition": number,
                    "rom": _num(rom),
                    "peak": _num(peak),
                    "unsure": unsure,
                }
            )
    return rows


# -- times ------------------------------------------------------------------------------------


def _aware(started: datetime | str, what: str = "started") -> datetime:
    if isinstance(started, str):
        try:
            started = datetime.fromisoformat(started)
        except ValueError:
            raise ValueError(f"{what}: {started!r} is not an ISO 8601 date and time") from None
    if not isinstance(started, datetime):
        raise ValueError(f"{what}: a datetime, got {type(started).__name__}")
    if started.tzinfo is None or started.utcoffset() is None:
        raise ValueError(f"{what}: {started.isoformat()} has no UTC offset (use an aware datetime)")
    return started


def _times(started: datetime) -> tuple[str, str, str]:
    """``(started, started_utc, local_date)``: ISO with the session's offset, a sortable UTC
    stamp, the date in the session's own local time."""
    utc = started.astimezone(timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    return started.isoformat(), utc, started.date().isoformat()


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _patient_name(patient: Any, path: Path | str = "patient") -> str:
    name = str(patient).strip() if patient is not None else ""
    if not name:
        raise RecordError(f"{path}: a patient's name must not be empty")
    return name


def _check_ended(ended: str) -> str:
    if ended not in ENDINGS:
        raise ValueError(f"ended: {ended!r} is not one of {', '.join(ENDINGS)}")
    return ended


# -- the record ------------------------------------------------------------------------------


def _is_locked(err: sqlite3.Error) -> bool:
    text = str(err).lower()
    return "locked" in text or "busy" in text


_NOT_OURS = (sqlite3.IntegrityError, sqlite3.ProgrammingError, sqlite3.InterfaceError)


class Record:
    """The session record in one SQLite file (see the module docstring); open it with
    :meth:`open`. One instance may be used from several threads (its writes are serialised)."""

    def __init__(self, conn: sqlite3.Connection, path: Path) -> None:
        self._conn = conn
        self.path = path
        self._lock = threading.RLock()

    # opening and closing

    @classmethod
    def open(cls, path: str | Path | None = None, *, create: bool = True) -> Record:
        """Open (``create``: or make) the record at ``path`` (default
        :func:`default_records_path`), its folders made, its schema made or migrated to
        :data:`eetorch.clinic.schema.SCHEMA_VERSION`; write-ahead log, a busy timeout of
        :data:`BUSY_TIMEOUT_S`, foreign keys, deleted content zeroed (``secure_delete``).

        Raises:
            RecordError: the file is not an eetorch record (not a database, another program's
                database, a newer schema), is damaged (``PRAGMA quick_check``), cannot be made,
                or does not exist and ``create`` is false; one line naming the file.
        """
        p = Path(path).expanduser() if path is not None else default_records_path()
        if p.is_dir():
            raise RecordError(f"{p}: a directory, not an eetorch record")
        if not p.exists():
            if not create:
                raise RecordError(f"{p}: no such record (nothing has been recorded there)")
            try:
                p.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise RecordError(f"{p}: cannot make its folder ({err.strerror})") from None
        try:
            conn = sqlite3.connect(
                str(p), timeout=BUSY_TIMEOUT_S, isolation_level=None, check_same_thread=False
            )
        except sqlite3.Error as err:
            raise RecordError(f"{p}: cannot open ({err})") from None
        rec = cls(conn, p)
        try:
            rec._setup()
        except BaseException:
            conn.close()
            raise
        return rec

    def _setup(self) -> None:
        c = self._conn
        with self._errors():
            c.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
            c.execute("PRAGMA foreign_keys = ON")
            c.execute("PRAGMA secure_delete = ON")  # forget() leaves no readable remains
            check = [r[0] for r in c.execute("PRAGMA quick_check").fetchall()]
            if check != ["ok"]:
                raise RecordError(
                    f"{self.path}: damaged record (quick_check: {check[0] if check else '?'}); "
                    "restore it from a backup"
                )
            try:
                self._retry(lambda: schema.probe(c))  # another program's file is left as it is
                self._retry(lambda: c.execute("PRAGMA journal_mode = WAL").fetchone())
                c.execute("PRAGMA synchronous = FULL")  # a committed session survives power loss
                self._retry(lambda: schema.migrate(c))
            except schema.SchemaError as err:
                raise RecordError(f"{self.path}: {err}") from None

    def close(self) -> None:
        """Close the file (the last connection to close folds the write-ahead log in)."""
        with self._lock:
            self._conn.close()

    def __enter__(self) -> Record:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"Record({str(self.path)!r})"

    @property
    def schema_version(self) -> int:
        """The schema version of the file (``PRAGMA user_version``)."""
        return self._read(lambda c: c.execute("PRAGMA user_version").fetchone()[0])

    # transactions

    @contextmanager
    def _errors(self) -> Iterator[None]:
        """Turn SQLite's errors about the file into :class:`RecordError` (not those that mean
        a bug: an integrity or programming error)."""
        try:
            yield
        except _NOT_OURS:
            raise
        except sqlite3.DatabaseError as err:
            raise self._error(err) from None

    def _error(self, err: sqlite3.Error) -> RecordError:
        text = str(err)
        if text == "file is not a database":
            return RecordError(f"{self.path}: not an eetorch record (file is not a database)")
        if "malformed" in text:
            return RecordError(f"{self.path}: damaged record ({text}); restore it from a backup")
        if _is_locked(err):
            return RecordError(
                f"{self.path}: locked by another process for over {_RETRIES} x "
                f"{BUSY_TIMEOUT_S:.0f} s ({text})"
            )
        return RecordError(f"{self.path}: {text}")

    def _retry(self, fn: Callable[[], Any]) -> Any:
        for attempt in range(_RETRIES):
            try:
                return fn()
            except sqlite3.OperationalError as err:
                if not _is_locked(err) or attempt == _RETRIES - 1:
                    raise
                time.sleep(0.05 * 2**attempt)
        raise AssertionError("unreachable")

    def _write(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        """``fn(conn)`` in one ``BEGIN IMMEDIATE`` transaction, retried whole where the
        database stays locked beyond the busy timeout."""
        c = self._conn

        def once() -> Any:
            c.execute("BEGIN IMMEDIATE")
            try:
                out = fn(c)
                c.execute("COMMIT")
                return out
            except BaseException:
                if c.in_transaction:
                    c.execute("ROLLBACK")
                raise

        with self._lock, self._errors():
            return self._retry(once)

    def _read(self, fn: Callable[[sqlite3.Connection], Any]) -> Any:
        with self._lock, self._errors():
            return self._retry(lambda: fn(self._conn))

    @staticmethod
    def _patient_id(c: sqlite3.Connection, name: str, *, create: bool) -> int | None:
        row = c.execute("SELECT id FROM patients WHERE name = ?", (name,)).fetchone()
        if row is not None or not create:
            return None if row is None else row[0]
        cur = c.execute(
            "INSERT INTO patients (name, pseudonym, created) VALUES (?, ?, ?)",
            (name, secrets.token_hex(8), _now()),
        )
        return cur.lastrowid

    # sessions

    def open_session(
        self,
        session_id: str,
        *,
        patient: str,
        exercise: str,
        source: str,
        started: datetime,
        run_dir: str | None,
        prescription: dict | None = None,
        version: str | None = None,
        config_hash: str | None = None,
        input: str | None = None,
    ) -> None:
        """Record that a session has started (ended ``unknown``), in its own transaction.

        Where ``session_id`` is recorded already (the same run analysed again) its row is kept
        (its start too) with ended reset to ``unknown`` and the rest of its description (patient,
        exercise, source, run_dir, prescription, version, config_hash, input) updated.

        Args:
            session_id: the session's id (:func:`session_id_for`).
            patient: the patient's name (made a patient of the record where new).
            exercise: the exercise (a catalogue name).
            source: where the frames come from (``video``, ``camera``, ``sequence``, ...).
            started: when the session started, an aware datetime (its offset is kept; the
                session's day is its date in that offset).
            run_dir: the run directory, if any.
            prescription: the prescription the session is judged against (its dict).
            version: eetorch's version.
            config_hash: :func:`config_hash` of the resolved configuration.
            input: the input (video file, sequence directory, camera index).

        Raises:
            ValueError: ``started`` has no UTC offset, or an empty id, patient or exercise.
        """
        sid = _check_id(session_id)
        name = _patient_name(patient, self.path)
        st, st_utc, day = _times(_aware(started))
        if not str(exercise or "").strip() or not str(source or "").strip():
            raise ValueError("open_session: exercise and source must not be empty")
        desc = {
            "exercise": str(exercise),
            "source": str(source),
            "run_dir": None if run_dir is None else str(run_dir),
            "input": None if input is None else str(input),
            "version": version,
            "config_hash": config_hash,
            "prescription": _json(prescription),
        }

        def write(c: sqlite3.Connection) -> None:
            pid = self._patient_id(c, name, create=True)
            cols = ", ".join(desc)
            marks = ", ".join("?" for _ in desc)
            updates = ", ".join(f"{k} = excluded.{k}" for k in desc)
            c.execute(
                f"INSERT INTO sessions (id, patient_id, started, started_utc, local_date, ended, "
                f"{cols}) VALUES (?, ?, ?, ?, ?, 'unknown', {marks}) "
                f"ON CONFLICT (id) DO UPDATE SET patient_id = excluded.patient_id, "
                f"ended = 'unknown', {updates}",
                (sid, pid, st, st_utc, day, *desc.values()),
            )

        self._write(write)

    def finish_session(
        self,
        session_id: str,
        *,
        ended: str,
        summary: dict | None,
        duration_s: float | None,
        frames: int | None,
        report: str | None = None,
        error: str | None = None,
    ) -> None:
        """Record how a session ended and its figures, in one transaction: the session's
        columns from ``summary`` (:func:`figures_from_summary`) and its repetitions
        (:func:`repetitions_from_summary`), which replace any it had.

        Args:
            session_id: an id given to :meth:`open_session`.
            ended: one of :data:`ENDINGS`.
            summary: the session's ``summary.json`` content (``None``: no analysis, e.g. after
                an error; the figures and repetitions are then cleared).
            duration_s: the session's length (s).
            frames: the frames processed.
            report: the report's path.
            error: what went wrong (one line), with ``ended="error"``.

        Raises:
            ValueError: ``ended`` is not one of :data:`ENDINGS`, or no such session.
        """
        sid = _check_id(session_id)
        values = {
            "ended": _check_ended(ended),
            "finished": _now(),
            "duration_s": _num(duration_s),
            "frames": _int(frames),
            "report": None if report is None else str(report),
            "error": None if error is None else str(error),
            "summary": _json(summary),
            **figures_from_summary(summary),
        }
        reps = repetitions_from_summary(summary)
        pres = _json((summary or {}).get("prescription"))

        def write(c: sqlite3.Connection) -> None:
            sets = ", ".join(f"{k} = ?" for k in values)
            cur = c.execute(
                f"UPDATE sessions SET {sets}, prescription = COALESCE(prescription, ?) "
                "WHERE id = ?",
                (*values.values(), pres, sid),
            )
            if cur.rowcount == 0:
                raise ValueError(f"finish_session: no session {sid!r} (call open_session first)")
            c.execute("DELETE FROM repetitions WHERE session_id = ?", (sid,))
            _insert_repetitions(c, sid, reps)

        self._write(write)

    def add_sessions(self, rows: Iterable[Mapping[str, Any]]) -> list[bool]:
        """Add whole sessions (as :meth:`session` returns them: ``id``, ``patient``,
        ``exercise``, ``source``, ``started`` required; ``repetitions`` a list of rows) in one
        transaction; a session whose id is recorded already is left as it is.

        Returns:
            For each row, whether it was added (``False``: its id was there).

        Raises:
            ValueError: a row misses a required key, has a start without UTC offset or an
                ending not in :data:`ENDINGS` (nothing is written).
        """
        prepared = []
        for row in rows:
            missing = [
                k for k in ("id", "patient", "exercise", "source", "started") if k not in row
            ]
            if missing:
                raise ValueError(f"add_sessions: a session without {', '.join(missing)}")
            sid = _check_id(row["id"])
            st, st_utc, day = _times(_aware(row["started"]))
            values = {k: row.get(k) for k in _SESSION_COLUMNS}
            values.update(started=st, ended=_check_ended(row.get("ended") or "unknown"))
            for k in _JSON_COLUMNS:
                if values[k] is not None and not isinstance(values[k], str):
                    values[k] = _json(values[k])
            reps = [
                {k: r.get(k) for k in _REPETITION_COLUMNS} for r in row.get("repetitions") or []
            ]
            prepared.append(
                (sid, _patient_name(row["patient"], self.path), st_utc, day, values, reps)
            )

        def write(c: sqlite3.Connection) -> list[bool]:
            added = []
            for sid, name, st_utc, day, values, reps in prepared:
                if c.execute("SELECT 1 FROM sessions WHERE id = ?", (sid,)).fetchone():
                    added.append(False)
                    continue
                pid = self._patient_id(c, name, create=True)
                cols = ", ".join(values)
                marks = ", ".join("?" for _ in values)
                c.execute(
                    f"INSERT INTO sessions (id, patient_id, started_utc, local_date, {cols}) "
                    f"VALUES (?, ?, ?, ?, {marks})",
                    (sid, pid, st_utc, day, *values.values()),
                )
                _insert_repetitions(c, sid, reps)
                added.append(True)
            return added

        return self._write(write) if prepared else []

    def add_session(self, row: Mapping[str, Any]) -> bool:
        """:meth:`add_sessions` of one session; whether it was added."""
        return self.add_sessions([row])[0]

    def sessions(self, patient: str | None = None, exercise: str | None = None) -> list[dict]:
        """The sessions (of ``patient``, of ``exercise``) in order of their start, each a dict
        of its columns (``prescription`` and ``summary`` parsed) with ``patient`` (the name) and
        ``repetitions`` (rows ordered by side and place)."""
        where, args = [], []
        if patient is not None:
            where.append("p.name = ?")
            args.append(str(patient))
        if exercise is not None:
            where.append("s.exercise = ?")
            args.append(str(exercise))
        return self._select(where, args)

    def session(self, session_id: str) -> dict | None:
        """One session as :meth:`sessions` gives it, or ``None``."""
        got = self._select(["s.id = ?"], [str(session_id)])
        return got[0] if got else None

    def _select(self, where: list[str], args: list[Any]) -> list[dict]:
        cond = f"WHERE {' AND '.join(where)}" if where else ""

        def read(c: sqlite3.Connection) -> list[dict]:
            cur = c.execute(
                "SELECT s.*, p.name AS patient FROM sessions s JOIN patients p "
                f"ON p.id = s.patient_id {cond} ORDER BY s.started_utc, s.id",
                args,
            )
            out = [_row_dict(cur, r) for r in cur.fetchall()]
            cur = c.execute(
                "SELECT r.* FROM repetitions r JOIN sessions s ON s.id = r.session_id "
                f"JOIN patients p ON p.id = s.patient_id {cond} "
                "ORDER BY r.session_id, r.side, r.rep",
                args,
            )
            by_session: dict[str, list[dict]] = {}
            for r in cur.fetchall():
                d = _row_dict(cur, r)
                by_session.setdefault(d.pop("session_id"), []).append(d)
            for s in out:
                s.pop("patient_id", None)
                for k in _JSON_COLUMNS:
                    s[k] = None if s[k] is None else json.loads(s[k])
                s["repetitions"] = by_session.get(s["id"], [])
            return out

        return self._read(read)

    # patients

    def patients(self) -> list[dict]:
        """The patients by name: ``name``, ``pseudonym``, ``created``, ``n_sessions`` and
        ``last_started`` (the start of their last session, ``None`` without one)."""

        def read(c: sqlite3.Connection) -> list[dict]:
            cur = c.execute(
                "SELECT p.name, p.pseudonym, p.created, "
                "(SELECT COUNT(*) FROM sessions s WHERE s.patient_id = p.id) AS n_sessions, "
                "(SELECT s.started FROM sessions s WHERE s.patient_id = p.id "
                "ORDER BY s.started_utc DESC LIMIT 1) AS last_started "
                "FROM patients p ORDER BY p.name"
            )
            return [_row_dict(cur, r) for r in cur.fetchall()]

        return self._read(read)

    def imported_reports(self, patient: str) -> Path:
        """The folder that imports copy the patient's reports into (a bundle's, by
        :func:`eetorch.clinic.export.import_bundle`): ``<the record's folder>/<its stem>-reports/
        <16 hex digits>/``, the digits those of the SHA-256 of the name, so that no name is on
        the disk and no bundle chooses the path. It need not exist."""
        name = _patient_name(patient, self.path)
        digest = hashlib.sha256(f"eetorch-patient/{name}".encode()).hexdigest()[:16]
        return self.path.parent / f"{self.path.stem}-reports" / digest

    def forget(self, patient: str) -> int:
        """Erase the patient: their sessions, repetitions, plan and name (the deleted content
        zeroed in the file, the write-ahead log folded in where no one is reading), then the
        copies of their reports that imports made (:meth:`imported_reports`).

        Returns:
            The sessions removed.

        Raises:
            RecordError: no such patient, or the copies cannot be removed (the record has
                forgotten the patient already).
        """
        name = _patient_name(patient, self.path)

        def write(c: sqlite3.Connection) -> int:
            pid = self._patient_id(c, name, create=False)
            if pid is None:
                raise RecordError(f"{self.path}: no patient {name!r}")
            n = c.execute("SELECT COUNT(*) FROM sessions WHERE patient_id = ?", (pid,)).fetchone()
            c.execute(
                "DELETE FROM repetitions WHERE session_id IN "
                "(SELECT id FROM sessions WHERE patient_id = ?)",
                (pid,),
            )
            c.execute("DELETE FROM sessions WHERE patient_id = ?", (pid,))
            c.execute("DELETE FROM plans WHERE patient_id = ?", (pid,))
            c.execute("DELETE FROM patients WHERE id = ?", (pid,))
            return n[0]

        n = self._write(write)
        self._read(lambda c: c.execute("PRAGMA wal_checkpoint(TRUNCATE)").fetchone())
        copies = self.imported_reports(name)
        if copies.exists():
            try:
                shutil.rmtree(copies)
            except OSError as err:
                raise RecordError(
                    f"{copies}: cannot remove the copies of {name!r}'s reports ({err.strerror})"
                ) from None
        return n

    # plans

    def set_plan(self, patient: str, plan: Mapping[str, Any] | list) -> None:
        """Store the patient's plan, replacing any plan they had (one transaction).

        Args:
            patient: the patient (made one of the record where new).
            plan: a plan as :func:`eetorch.clinic.plan.load_plan` reads it, or in any form it
                accepts (a mapping with ``exercises``, one exercise's mapping, a list).

        Raises:
            InputError: the plan is not valid (:func:`eetorch.clinic.plan.normalise_plan`), or
                it names another patient.
        """
        from eetorch.clinic.plan import normalise_plan

        name = _patient_name(patient, self.path)
        where = str(plan.get("source") or "plan") if isinstance(plan, Mapping) else "plan"
        if isinstance(plan, Mapping) and plan.get("patient") not in (None, name):
            raise InputError(f"{where}: the plan is for patient {plan['patient']!r}, not {name!r}")
        items = normalise_plan(plan, where=where, today=date.today())
        source = plan.get("source") if isinstance(plan, Mapping) else None
        set_at = _now()

        def write(c: sqlite3.Connection) -> None:
            pid = self._patient_id(c, name, create=True)
            c.execute("DELETE FROM plans WHERE patient_id = ?", (pid,))
            for it in items:
                c.execute(
                    'INSERT INTO plans (patient_id, exercise, times_per_week, start, "end", sets, '
                    "repetitions, target, unit, tolerance, details, source, set_at) "
                    "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
                    (
                        pid,
                        it["exercise"],
                        it["times_per_week"],
                        it["start"],
                        it["end"],
                        it["sets"],
                        it["repetitions"],
                        it["target"],
                        it["unit"],
                        it["tolerance"],
                        _json(it["details"] or None),
                        None if source is None else str(source),
                        set_at,
                    ),
                )

        self._write(write)

    def plan(self, patient: str) -> list[dict]:
        """The patient's plan, one dict per exercise (``[]``: no plan, or no such patient)."""

        def read(c: sqlite3.Connection) -> list[dict]:
            cur = c.execute(
                'SELECT l.exercise, l.times_per_week, l.start, l."end", l.sets, l.repetitions, '
                "l.target, l.unit, l.tolerance, l.details, l.source, l.set_at FROM plans l "
                "JOIN patients p ON p.id = l.patient_id WHERE p.name = ? ORDER BY l.id",
                (str(patient),),
            )
            rows = [_row_dict(cur, r) for r in cur.fetchall()]
            for r in rows:
                r["details"] = json.loads(r["details"]) if r["details"] else {}
            return rows

        return self._read(read)

    def adherence(
        self, patient: str, *, week: date | None = None, today: date | None = None
    ) -> dict:
        """The patient's sessions done against their plan (:func:`eetorch.clinic.plan.adherence`).

        Args:
            patient: the patient.
            week: a day of the week to report (default: ``today``'s week).
            today: the last day counted (default: the computer's today).

        Returns:
            ``{"week": "YYYY-Www", "due", "done", "fraction", "exercises", "weeks"}``.

        Raises:
            RecordError: the patient has no plan.
        """
        from eetorch.clinic.plan import adherence

        items = self.plan(patient)
        if not items:
            raise RecordError(f"{self.path}: no plan for patient {str(patient)!r}")

        def read(c: sqlite3.Connection) -> list[tuple[str, str]]:
            return c.execute(
                "SELECT DISTINCT s.exercise, s.local_date FROM sessions s JOIN patients p "
                "ON p.id = s.patient_id WHERE p.name = ? AND s.count >= 1",
                (str(patient),),
            ).fetchall()

        days = [(ex, date.fromisoformat(d)) for ex, d in self._read(read)]
        return adherence(items, days, week=week, today=today or date.today())


def _check_id(session_id: Any) -> str:
    sid = str(session_id or "").strip()
    if not sid:
        raise ValueError("session_id: empty")
    return sid


def _insert_repetitions(c: sqlite3.Connection, sid: str, reps: list[dict]) -> None:
    cols = ", ".join(_REPETITION_COLUMNS)
    c.executemany(
        f"INSERT INTO repetitions (session_id, {cols}) VALUES (?, ?, ?, ?, ?, ?, ?)",
        [
            (
                sid,
                str(r["side"]),
                int(r["rep"]),
                _int(r.get("repetition")),
                _num(r.get("rom")),
                _num(r.get("peak")),
                _int(r.get("unsure")),
            )
            for r in reps
        ],
    )


def _row_dict(cur: sqlite3.Cursor, row: tuple) -> dict[str, Any]:
    return {d[0]: v for d, v in zip(cur.description, row)}
