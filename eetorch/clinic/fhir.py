"""A patient's sessions as a FHIR R4B Bundle (type ``collection``) of Observations.

``python -m eetorch.clinic export PATIENT --fhir --out FILE.json [--pseudonym]``. The bundle
holds one ``Patient`` (identified by the name, or by the record's pseudonym with
``--pseudonym``, which then leaves the name out) and, per session with figures, one
``Observation`` per measure:

=========================== ======================================= =======================
measure                     code (system :data:`MEASURES`)          ``valueQuantity`` (UCUM)
=========================== ======================================= =======================
repetitions counted         ``<exercise>.repetitions``              ``1`` (a count)
mean range of motion, side  ``<exercise>.rom_mean.<l|r|both>``      ``deg``; ``cm`` (sit-to-stand)
five-times sit-to-stand     ``<exercise>.five_stands_s``            ``s``
stands in 30 s              ``<exercise>.stands_in_30_s``           ``1`` (a count)
=========================== ======================================= =======================

Each Observation is ``status: final``, category ``activity``
(``http://terminology.hl7.org/CodeSystem/observation-category``), ``effectiveDateTime`` the
session's start with its UTC offset, ``subject`` a reference to the Patient's ``fullUrl``
(``urn:uuid:...``), and identifies its session (``identifier`` of system :data:`SESSIONS`).
The codes are local (no LOINC code is claimed); ids are UUID 5 of the session and measure, so
exporting again gives the same ids. Validated in the tests with ``fhir.resources``'
``fhir.resources.R4B.bundle.Bundle.model_validate``. See docs/record.md.
"""

from __future__ import annotations

import json
import os
import tempfile
import uuid
from collections.abc import Iterable, Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

__all__ = ["CATEGORY", "MEASURES", "PATIENTS", "SESSIONS", "UCUM", "fhir_bundle", "write_fhir"]

UCUM = "http://unitsofmeasure.org"
MEASURES = "https://eetorch.invalid/measures"
"""The local code system of eetorch's measures (no LOINC code is claimed for them)."""
PATIENTS = "https://eetorch.invalid/patients"
"""The identifier system of a patient: their name, or the record's pseudonym."""
SESSIONS = "https://eetorch.invalid/sessions"
"""The identifier system of a session: the record's session id."""
CATEGORY = "http://terminology.hl7.org/CodeSystem/observation-category"

_SIDES = {"l": "left side", "r": "right side", "both": "both sides"}
_NS = uuid.UUID("6f1d1b5e-1f0e-4c43-9a6b-2f0f6c3e0e11")  # eetorch's namespace for UUID 5 ids


def _uid(*parts: str) -> str:
    return str(uuid.uuid5(_NS, "/".join(parts)))


def _quantity(value: float | int, unit: str, code: str) -> dict[str, Any]:
    return {"value": value, "unit": unit, "system": UCUM, "code": code}


def side_means(row: Mapping[str, Any]) -> dict[str, float]:
    """The session's mean range of motion per side: ``rom_mean_l`` / ``rom_mean_r`` where
    recorded, else the mean of the side's repetitions (``rom_mean`` where one side only)."""
    by_side: dict[str, list[float]] = {}
    for r in row.get("repetitions") or []:
        if r.get("rom") is not None:
            by_side.setdefault(str(r["side"]), []).append(float(r["rom"]))
    out: dict[str, float] = {}
    for side, roms in by_side.items():
        col = {"l": row.get("rom_mean_l"), "r": row.get("rom_mean_r")}.get(side)
        if col is not None:
            out[side] = float(col)
        elif len(by_side) == 1 and row.get("rom_mean") is not None:
            out[side] = float(row["rom_mean"])
        else:
            out[side] = sum(roms) / len(roms)
    return out


def _observations(row: Mapping[str, Any], subject: str) -> list[dict[str, Any]]:
    ex, sid = str(row["exercise"]), str(row["id"])
    unit = str(row.get("unit") or "deg")
    measures: list[tuple[str, str, dict[str, Any]]] = []
    if row.get("count") is not None:
        measures.append(
            (
                "repetitions",
                f"{ex}: repetitions counted",
                _quantity(int(row["count"]), "repetitions", "1"),
            )
        )
    for side, v in side_means(row).items():
        measures.append(
            (
                f"rom_mean.{side}",
                f"{ex}: mean range of motion, {_SIDES.get(side, side)}",
                _quantity(v, unit, unit),
            )
        )
    if row.get("five_stands_s") is not None:
        measures.append(
            (
                "five_stands_s",
                f"{ex}: five-times sit-to-stand time",
                _quantity(float(row["five_stands_s"]), "s", "s"),
            )
        )
    if row.get("stands_in_30_s") is not None:
        measures.append(
            (
                "stands_in_30_s",
                f"{ex}: stands in 30 seconds",
                _quantity(int(row["stands_in_30_s"]), "stands", "1"),
            )
        )
    out = []
    for what, text, q in measures:
        code = f"{ex}.{what}"
        out.append(
            {
                "resourceType": "Observation",
                "id": _uid("observation", sid, code),
                "identifier": [{"system": SESSIONS, "value": sid}],
                "status": "final",
                "category": [
                    {"coding": [{"system": CATEGORY, "code": "activity", "display": "Activity"}]}
                ],
                "code": {
                    "coding": [{"system": MEASURES, "code": code, "display": text}],
                    "text": text,
                },  # fmt: skip
                "subject": {"reference": subject},
                "effectiveDateTime": str(row["started"]),
                "valueQuantity": q,
                "method": {"text": "eetorch: 3-D motion tracking from one camera"},
            }
        )
    return out


def fhir_bundle(
    rows: Iterable[Mapping[str, Any]],
    label: str,
    *,
    name: str | None = None,
    timestamp: datetime | None = None,
) -> dict[str, Any]:
    """The FHIR Bundle (a JSON-ready dict) of one patient's session rows
    (:meth:`eetorch.clinic.record.Record.sessions`).

    Args:
        rows: the patient's sessions.
        label: the patient's identifier (their name, or their pseudonym).
        name: the name to give the Patient resource (``None``: no name, a pseudonymised export).
        timestamp: the bundle's time (default: now, UTC).
    """
    pid = _uid("patient", label)
    patient: dict[str, Any] = {
        "resourceType": "Patient",
        "id": pid,
        "identifier": [{"system": PATIENTS, "value": label}],
    }
    if name is not None:
        patient["name"] = [{"text": name}]
    entries = [{"fullUrl": f"urn:uuid:{pid}", "resource": patient}]
    for row in rows:
        for obs in _observations(row, f"urn:uuid:{pid}"):
            entries.append({"fullUrl": f"urn:uuid:{obs['id']}", "resource": obs})
    ts = (timestamp or datetime.now(timezone.utc)).isoformat(timespec="seconds")
    return {
        "resourceType": "Bundle",
        "id": _uid("bundle", label, ts),
        "type": "collection",
        "timestamp": ts,
        "entry": entries,
    }


def write_fhir(bundle: Mapping[str, Any], out: str | Path) -> Path:
    """Write the bundle as JSON (UTF-8, whole: a temporary file renamed into place)."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{out.name}.", dir=out.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            json.dump(bundle, f, indent=1, ensure_ascii=False, allow_nan=False)
        os.replace(tmp, out)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return out
