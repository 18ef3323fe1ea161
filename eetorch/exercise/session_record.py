"""The session record's sink: every analysed session of a patient enters their record.

``eetorch.live``, ``eetorch.exercise`` (a sequence, a video or an existing run) and any later
entry point that analyses an exercise use one :class:`SessionSink` when ``patient=`` is given
(no patient, no record). The sink opens the session's row at the start (ended ``unknown``, so
that a killed process still shows in the record) and finishes it at the end with how it ended
and its figures (:meth:`eetorch.clinic.record.Record.finish_session`). The session's id is kept
in its run directory (``session_id``), so analysing the same run again updates its row.

The record lives at ``records=PATH`` (the Hydra key of both commands), else
``$EETORCH_RECORDS``, else the user's data directory
(:func:`eetorch.clinic.record.default_records_path`). A record that cannot be opened or written
(damaged, not a database) never costs the session's own files: the sink keeps the error, the
session is written, and :meth:`SessionSink.raise_deferred` then raises it (one line, exit 2).
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from datetime import datetime
from pathlib import Path
from typing import Any

from eetorch.clinic.record import Record, RecordError, config_hash, session_id_for

__all__ = ["SessionSink", "started_at"]

log = logging.getLogger("eetorch")


def started_at(date: Any = None) -> datetime:
    """The session's start, an aware local datetime: ``date`` (ISO 8601, a ``date=`` override;
    local time where it has no offset) or now."""
    if date in (None, "", "null", "None"):
        return datetime.now().astimezone()
    d = datetime.fromisoformat(str(date))
    return d if d.tzinfo is not None else d.astimezone()


class SessionSink:
    """One session's row in the patient's record (module docstring).

    Args:
        cfg: the command's resolved configuration (``records``, ``date``; hashed as the
            session's configuration).
        run_dir: the session's run directory (its ``session_id`` file).
        patient: the patient's name, or ``None``/empty: no record.
        exercise, source, input: what is analysed, from where (``camera``, ``video``,
            ``sequence``, ``run``) and the input's name.
        prescription: the prescription's dict, if any.
    """

    def __init__(
        self,
        cfg: Mapping[str, Any],
        run_dir: str | Path,
        *,
        patient: str | None,
        exercise: str,
        source: str,
        input: str | None,
        prescription: dict | None = None,
    ) -> None:
        self.patient = str(patient).strip() if patient else None
        self.error: RecordError | None = None
        self.record: Record | None = None
        self.session_id: str | None = None
        if not self.patient:
            return
        import eetorch

        records = cfg.get("records")
        try:
            self.record = Record.open(None if records in (None, "", "null") else records)
            self.session_id = session_id_for(Path(run_dir))
            self.record.open_session(
                self.session_id,
                patient=self.patient,
                exercise=exercise,
                source=source,
                started=started_at(cfg.get("date")),
                run_dir=str(run_dir),
                prescription=prescription,
                version=eetorch.__version__,
                config_hash=config_hash(cfg),
                input=input,
            )
            log.info("recording the session in %s (id %s)", self.record.path, self.session_id)
        except RecordError as err:
            self.error = err
            log.error("%s: the session's own files are still written", err)
            self._close()

    def finish(
        self,
        *,
        ended: str,
        summary: dict | None,
        duration_s: float | None,
        frames: int | None,
        report: str | Path | None = None,
        error: str | None = None,
    ) -> None:
        """Record how the session ended (:data:`eetorch.clinic.record.ENDINGS`) and its
        figures (``summary``: its summary.json), in one transaction; then close the record."""
        if self.record is None or self.session_id is None:
            return
        try:
            self.record.finish_session(
                self.session_id,
                ended=ended,
                summary=summary,
                duration_s=duration_s,
                frames=frames,
                report=None if report is None else str(report),
                error=error,
            )
            log.info("the session is in %s's record (%s)", self.patient, self.record.path)
        except RecordError as err:
            self.error = err
        finally:
            self._close()

    def _close(self) -> None:
        if self.record is not None:
            self.record.close()
            self.record = None

    def raise_deferred(self) -> None:
        """Raise the record's error kept while the session was written, if any."""
        if self.error is not None:
            raise self.error
