"""The clinic's side of eetorch: one record of every exercise session, in SQLite.

- :mod:`~eetorch.clinic.record`: :class:`Record` (sessions, repetitions, patients, plans,
  adherence), :func:`session_id_for`, :func:`config_hash`, :data:`ENDINGS`.
- :mod:`~eetorch.clinic.schema`: the versioned schema and its migrations.
- :mod:`~eetorch.clinic.plan`: plan files (and prescription files) and adherence.
- :mod:`~eetorch.clinic.jsonl`: import of the per-patient JSON Lines histories.

Command: ``python -m eetorch.clinic``. See docs/record.md.
"""

from eetorch.clinic.record import (
    DEFAULT_RECORDS,
    ENDINGS,
    Record,
    RecordError,
    config_hash,
    default_records_path,
    session_id_for,
)

__all__ = [
    "DEFAULT_RECORDS",
    "ENDINGS",
    "Record",
    "RecordError",
    "config_hash",
    "default_records_path",
    "session_id_for",
]
