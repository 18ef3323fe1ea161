"""OpenSim marker files (``.trc``): the reader.

The layout (tab-separated, as OpenSim and Pose2Sim write it)::

    PathFileType  4  (X/Y/Z)  trial.trc
    DataRate  CameraRate  NumFrames  NumMarkers  Units  OrigDataRate  OrigDataStartFrame  OrigNumFrames
    30        30          100        22          m      30            0                   100
    Frame#  Time  Hip        RHip  ...
                  X1  Y1  Z1  X2  Y2  Z2  ...
    0       0.0   0.01 0.93 0.02  ...

Five header lines, then one row per sample: the frame number, the time in seconds and
three coordinates per marker in the header's ``Units`` (``mm``, ``cm`` or ``m``). Missing
coordinates are empty fields or ``nan``; a marker exactly at ``(0, 0, 0)`` is also taken as
missing (Pose2Sim's ``fill_large_gaps_with = "zeros"``). Coordinates are returned as
written (no axis change: Pose2Sim writes y-up, see :mod:`eetorch.convert.pose2sim`).

Several people in one file (:func:`split_people`): the marker list repeated once per person
(what concatenating per-person TRCs gives, e.g. Pose2Sim's ``combine_trc``), or names
carrying a person token, ``P1_Nose`` / ``Nose_P1`` / ``P1:Nose`` (the ``Subject:Marker`` of
Vicon exports).
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eetorch.errors import InputError

__all__ = ["TRC", "TRCFormatError", "UNITS", "read_trc", "split_people"]

UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}
"""Metres per unit of the ``Units`` header field (case-insensitive)."""


class TRCFormatError(InputError):
    """A ``.trc`` file does not follow the layout; the message names file, line and field."""


@dataclass(frozen=True)
class TRC:
    """The contents of a ``.trc`` file.

    Attributes:
        path: the file.
        marker_names: ``(M,)`` marker names in column order.
        frames: ``(N,)`` the ``Frame#`` column.
        times: ``(N,)`` the ``Time`` column, seconds.
        positions: ``(N, M, 3)`` float64 metres, NaN where missing, axes as in the file.
        rate: ``DataRate``, samples per second.
        units: the ``Units`` field as written.
        header: the header fields of lines 2-3 (``{"DataRate": "60", ...}``).

    ``marker_names`` may repeat as whole blocks, one per person (:func:`split_people`).
    """

    path: Path
    marker_names: tuple[str, ...]
    frames: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    rate: float
    units: str
    header: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.times.shape[0])


def _split(line: str) -> list[str]:
    line = line.rstrip("\r\n")
    return [f.strip() for f in line.split("\t")] if "\t" in line else line.split()


def _float(s: str, path: Path, lineno: int, what: str) -> float:
    if s == "":
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise TRCFormatError(f"{path}: line {lineno}: {what} must be a number, got {s!r}") from None


def read_trc(path: str | os.PathLike) -> TRC:
    """Read a ``.trc`` marker file.

    Raises:
        TRCFormatError: the file is missing, unreadable or malformed (the message names the
            file, the line and the field).
    """
    p = Path(path)
    if not p.is_file():
        raise TRCFormatError(f"{p}: TRC file not found")
    try:
        lines = p.read_text(encoding="utf-8", errors="strict").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise TRCFormatError(f"{p}: cannot read the file as text ({e})") from None
    if len(lines) < 5 or not lines[0].startswith("PathFileType"):
        raise TRCFormatError(f"{p}: not a TRC file (line 1 must start with PathFileType)")
    keys, values = _split(lines[1]), _split(lines[2])
    header = dict(zip(keys, values))
    for k in ("DataRate", "NumMarkers", "Units"):
        if k not in header or header[k] == "":
            raise TRCFormatError(f"{p}: line 2-3: missing header field {k}")
    rate = _float(header["DataRate"], p, 3, "DataRate")
    if not (rate > 0 and math.isfinite(rate)):
        raise TRCFormatError(f"{p}: line 3: DataRate must be positive, got {header['DataRate']}")
    units = header["Units"]
    if units.lower() not in UNITS:
        raise TRCFormatError(f"{p}: line 3: Units must be one of m, cm, mm, got {units!r}")
    scale = UNITS[units.lower()]
    names_row = _split(lines[3])
    if len(names_row) < 2 or names_row[0] != "Frame#":
        raise TRCFormatError(f"{p}: line 4 must start with Frame# and Time")
    names = tuple(n for n in names_row[2:] if n)
    try:
        num_markers = int(float(header["NumMarkers"]))
    except ValueError:
        raise TRCFormatError(
            f"{p}: line 3: NumMarkers must be an integer, got {header['NumMarkers']!r}"
        ) from None
    if num_markers != len(names):
        raise TRCFormatError(
            f"{p}: line 4 names {len(names)} markers, the header NumMarkers says {num_markers}"
        )
    if len(set(names)) != len(names):
        u = len(dict.fromkeys(names))
        if len(names) % u or names != names[:u] * (len(names) // u):
            raise TRCFormatError(
                f"{p}: line 4: marker names repeat, and not as whole blocks of one list per "
                f"person ({', '.join(names)})"
            )
    M = len(names)
    frames, times, rows = [], [], []
    for lineno, line in enumerate(lines[5:], start=6):
        f = _split(line)
        if not f or all(x == "" for x in f):
            continue
        if len(f) > 2 + 3 * M and any(x != "" for x in f[2 + 3 * M :]):
            raise TRCFormatError(
                f"{p}: line {lineno}: {len(f) - 2} coordinates, {M} markers need {3 * M}"
            )
        if len(f) < 2:
            raise TRCFormatError(f"{p}: line {lineno}: needs Frame# and Time")
        f = f + [""] * (2 + 3 * M - len(f))
        frames.append(_float(f[0], p, lineno, "Frame#"))
        times.append(_float(f[1], p, lineno, "Time"))
        rows.append(
            [_float(x, p, lineno, f"coordinate {i + 1}") for i, x in enumerate(f[2 : 2 + 3 * M])]
        )
    if not rows:
        raise TRCFormatError(f"{p}: no data rows after the 5 header lines")
    pos = np.asarray(rows, dtype=np.float64).reshape(len(rows), M, 3) * scale
    pos[np.all(pos == 0.0, axis=-1)] = np.nan
    fr = np.asarray(frames, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    missing_t = ~np.isfinite(t)
    if missing_t.any():
        if not np.all(np.isfinite(fr[missing_t])):
            raise TRCFormatError(f"{p}: rows without Time and without Frame#")
        t[missing_t] = fr[missing_t] / rate
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise TRCFormatError(
            f"{p}: Time must increase (row {k + 2} at {t[k + 1]} s, row {k + 1} at {t[k]} s)"
        )
    return TRC(p, names, fr, t, pos, float(rate), units, header)


_PERSON_NAME = (
    re.compile(r"^(?P<person>P\d+)_(?P<marker>.+)$"),
    re.compile(r"^(?P<marker>.+)_(?P<person>P\d+)$"),
    re.compile(r"^(?P<person>[^:]+):(?P<marker>.+)$"),
)


def split_people(names: Sequence[str]) -> list[tuple[str, list[int], tuple[str, ...]]]:
    """The people of a marker list: ``[(person, column indices, marker names)]``.

    One person: ``[("", all indices, names)]``. Several: the list repeated block-wise (people
    ``P1``, ``P2`` ... in order), or every name with the same kind of person token
    (``P1_Nose``, ``Nose_P1`` or ``P1:Nose``; people sorted by token), each person with the
    same markers.
    """
    names = list(names)
    u = len(dict.fromkeys(names))
    if u < len(names):
        k = len(names) // u
        return [(f"P{i + 1}", list(range(i * u, (i + 1) * u)), tuple(names[:u])) for i in range(k)]
    for pattern in _PERSON_NAME:
        parts = [pattern.match(n) for n in names]
        if not all(parts):
            continue
        people: dict[str, list[int]] = {}
        for i, m in enumerate(parts):
            people.setdefault(m["person"], []).append(i)
        markers = {pp: tuple(parts[i]["marker"] for i in idx) for pp, idx in people.items()}
        if len(people) > 1 and len(set(markers.values())) == 1:
            key = lambda pp: (int(pp[1:]) if re.fullmatch(r"P\d+", pp) else 10**9, pp)  # noqa: E731
            return [(pp, people[pp], markers[pp]) for pp in sorted(people, key=key)]
    return [("", list(range(len(names))), tuple(names))]
