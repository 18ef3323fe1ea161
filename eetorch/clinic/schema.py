"""The session record's schema: versioned by ``PRAGMA user_version``, upgraded by migrations.

:data:`MIGRATIONS` is the schema's history: migration *n* takes a database of version *n - 1*
to version *n*. A new release appends a migration and never edits one that has shipped. Each
migration runs in one transaction (``BEGIN IMMEDIATE`` ... ``PRAGMA user_version = n`` ...
``COMMIT``), so a database is always at one version, and of two processes that open a new
record at once only one applies each migration (the other reads the version again once it
holds the write lock, and finds nothing to do).

Units: a session's figures of motion (ranges of motion, peaks, targets) are in its ``unit``
(``deg``, or ``cm`` for a whole-body measure: the sit-to-stand's rise of the pelvis); times end
in ``_s`` (seconds); ``fraction_`` columns are in 0..1, ``_pct`` columns in percent. Dates and
times are ISO 8601 text with the UTC offset; ``local_date`` is the session's date in its own
local time. See docs/record.md.
"""

from __future__ import annotations

import sqlite3
from dataclasses import dataclass

__all__ = ["MIGRATIONS", "SCHEMA_VERSION", "TABLES", "Migration", "SchemaError", "migrate", "probe"]


class SchemaError(ValueError):
    """The database is not one this eetorch can migrate: another program's, or newer."""


@dataclass(frozen=True)
class Migration:
    """One step of the schema: the statements that take version ``version - 1`` to ``version``."""

    version: int
    description: str
    statements: tuple[str, ...]


_V1 = Migration(
    1,
    "patients, sessions, their repetitions and the patients' plans",
    (
        """CREATE TABLE patients (
            id INTEGER PRIMARY KEY,
            name TEXT NOT NULL UNIQUE,
            created TEXT NOT NULL
        )""",
        """CREATE TABLE sessions (
            id TEXT PRIMARY KEY,
            patient_id INTEGER NOT NULL REFERENCES patients(id) ON DELETE CASCADE,
            exercise TEXT NOT NULL,
            source TEXT NOT NULL,
            started TEXT NOT NULL,
            started_utc TEXT NOT NULL,
            local_date TEXT NOT NULL,
            ended TEXT NOT NULL DEFAULT 'unknown',
            finished TEXT,
            run_dir TEXT,
            input TEXT,
            version TEXT,
            config_hash TEXT,
            prescription TEXT,
            duration_s REAL,
            frames INTEGER,
            count INTEGER,
            unit TEXT,
            prescribed INTEGER,
            target REAL,
            tolerance REAL,
            reached INTEGER,
            judged INTEGER,
            rom_mean REAL,
            rom_max REAL,
            peak_max REAL,
            rom_mean_l REAL,
            rom_mean_r REAL,
            symmetry_diff REAL,
            symmetry_ratio_pct REAL,
            rep_duration_mean_s REAL,
            reps_unsure INTEGER,
            fraction_unsure REAL,
            five_stands_s REAL,
            stands_in_30_s INTEGER,
            report TEXT,
            error TEXT,
            summary TEXT
        )""",
        """CREATE TABLE repetitions (
            session_id TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
            side TEXT NOT NULL,
            rep INTEGER NOT NULL,
            repetition INTEGER,
            rom REAL,
            peak REAL,
            unsure INTEGER,
            PRIMARY KEY (session_id, side, rep)
        )""",
        """CREATE TABLE plans (
            id INTEGER PRIMARY KEY,
            patient_id INTEGER NOT NULL REFERENCES patients(id) ON DELETE CASCADE,
            exercise TEXT NOT NULL,
            times_per_week INTEGER NOT NULL,
            start TEXT NOT NULL,
            "end" TEXT,
            sets INTEGER,
            repetitions INTEGER,
            target REAL,
            unit TEXT,
            tolerance REAL,
            details TEXT,
            source TEXT,
            set_at TEXT NOT NULL
        )""",
    ),
)

_V2 = Migration(
    2,
    "a pseudonym per patient (for exports); indexes on the patient of sessions and plans",
    (
        "ALTER TABLE patients ADD COLUMN pseudonym TEXT",
        "UPDATE patients SET pseudonym = lower(hex(randomblob(8))) WHERE pseudonym IS NULL",
        "CREATE UNIQUE INDEX patients_pseudonym ON patients(pseudonym)",
        "CREATE INDEX sessions_patient_started ON sessions(patient_id, started_utc)",
        "CREATE INDEX plans_patient ON plans(patient_id)",
    ),
)

MIGRATIONS: tuple[Migration, ...] = (_V1, _V2)
"""The schema's history, oldest first; ``MIGRATIONS[n - 1].version == n``."""

SCHEMA_VERSION = MIGRATIONS[-1].version
"""The version this eetorch writes."""

TABLES = ("patients", "sessions", "repetitions", "plans")


def _check(conn: sqlite3.Connection) -> int:
    """The database's version, read with its tables in one transaction.

    Raises:
        SchemaError: newer than :data:`SCHEMA_VERSION`, or version 0 with tables (another
            program's database).
    """
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if version == 0:
        tables = [
            r[0]
            for r in conn.execute(
                "SELECT name FROM sqlite_master WHERE type = 'table' "
                "AND name NOT LIKE 'sqlite_%' ORDER BY name"
            )
        ]
        if tables:
            more = ", ..." if len(tables) > 5 else ""
            raise SchemaError(
                f"not an eetorch record (a database of tables {', '.join(tables[:5])}{more})"
            )
    if version > SCHEMA_VERSION:
        raise SchemaError(
            f"written by a newer eetorch (schema version {version}; this one knows up "
            f"to {SCHEMA_VERSION})"
        )
    return version


def probe(conn: sqlite3.Connection) -> int:
    """The database's schema version, read without writing (one read transaction), so that
    another program's database or a newer record is refused before anything is changed.

    Raises:
        SchemaError: as :func:`migrate`.
    """
    conn.execute("BEGIN")
    try:
        return _check(conn)
    finally:
        conn.execute("COMMIT")


def migrate(conn: sqlite3.Connection) -> tuple[int, int]:
    """Bring the database of ``conn`` (autocommit, ``isolation_level=None``) to
    :data:`SCHEMA_VERSION`, one transaction per migration.

    Returns:
        ``(version before, version after)``.

    Raises:
        SchemaError: the database's version is newer than :data:`SCHEMA_VERSION`, or it is at
            version 0 with tables of its own (another program's); the caller names the file.
    """
    before = conn.execute("PRAGMA user_version").fetchone()[0]
    while True:
        conn.execute("BEGIN IMMEDIATE")
        try:
            version = _check(conn)  # again, under the write lock
            if version == SCHEMA_VERSION:
                conn.execute("COMMIT")
                return before, version
            step = MIGRATIONS[version]
            for sql in step.statements:
                conn.execute(sql)
            conn.execute(f"PRAGMA user_version = {int(step.version)}")
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
