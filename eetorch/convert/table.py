"""Joint tables (CSV or NPZ) beside an RGB video -> a sequence.

How physiotherapy and rehabilitation data sets ship their skeletons: a depth camera's
(Kinect, Orbbec, RealSense + a body tracker) or a marker system's joints, one row per
sample, next to the RGB video of one camera. Joint names, units, up axis and time base vary
from set to set, so a mapping file declares them (YAML or JSON)::

    units: mm                  # m, cm or mm (required)
    up: y                      # the table's up axis: z, y, x, -z, -y, -x or auto (default)
    time: Timestamp            # column / array of sample times (or rate: samples per second)
    time_scale: 0.001          # times in ms (default 1: seconds)
    time_zero: first           # times relative to the first row (default: as written)
    columns: "{name}_{axis}"   # CSV: the column of a joint's coordinate (the default)
    axes: [X, Y, Z]            # CSV: the {axis} values (default x, y, z; case ignored)
    delimiter: ";"             # CSV: default sniffed from the header line (, ; tab)
    positions: joints          # NPZ: the (N, J, 3) array (default: the only 3-D array) ...
    names: joint_names         # NPZ: ... and its (J,) names; or one (N, 3) array per joint
    joints:                    # every standard joint: the mean of the named table joints
      pelvis: [HipLeft, HipRight]
      thorax: SpineShoulder
      neck: Neck
      head: Head
      l_shoulder: ShoulderLeft
      ...

Cells that are empty, ``nan``, or a joint exactly at ``(0, 0, 0)`` (how depth-camera
exporters write an untracked joint) are missing. The time of sample ``k`` is its time
column (times ``time_scale``) or ``k / rate``, plus ``time_offset``, on the video's clock
(video frame ``i`` at ``i / fps``). The rest, the up axis, the time alignment, the first
complete pose as the initial pose and the writing, is the C3D converter's
(:func:`eetorch.convert.lab.write_marker_sequence`).
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.convert.c3d import parse_marker_mapping, read_mapping_file
from eetorch.convert.lab import UP_AXES, write_marker_sequence
from eetorch.convert.trc import UNITS
from eetorch.errors import InputError

__all__ = ["JointTable", "TableMapping", "convert_table", "read_table", "read_table_mapping"]

_KEYS = {
    "units", "up", "time", "rate", "time_scale", "time_zero", "columns", "axes",
    "delimiter", "positions", "names", "joints",
}  # fmt: skip


@dataclass(frozen=True)
class TableMapping:
    """A table's mapping file.

    Attributes:
        path: the file.
        units: ``m``, ``cm`` or ``mm``.
        up: the table's up axis (``auto``: from the data).
        joints: standard joint -> ``{table joint: weight}``.
        time: the time column / array, or ``None`` (``rate`` then).
        rate: samples per second when there is no time column.
        time_scale: seconds per unit of the time column.
        time_zero: ``"first"`` (relative to the first row) or ``"file"`` (as written).
        columns: the CSV column pattern with ``{name}`` and ``{axis}``.
        axes: the three ``{axis}`` values.
        delimiter: the CSV delimiter, or ``None`` (sniffed).
        positions: the NPZ ``(N, J, 3)`` array's key, or ``None``.
        names: the NPZ names array's key, or ``None``.
    """

    path: Path
    units: str
    up: str
    joints: dict[str, dict[str, float]]
    time: str | None = None
    rate: float | None = None
    time_scale: float = 1.0
    time_zero: str = "file"
    columns: str = "{name}_{axis}"
    axes: tuple[str, str, str] = ("x", "y", "z")
    delimiter: str | None = None
    positions: str | None = None
    names: str | None = None

    @property
    def table_joints(self) -> list[str]:
        """The table joints the mapping uses, in first-use order."""
        return list(dict.fromkeys(n for w in self.joints.values() for n in w))


@dataclass(frozen=True)
class JointTable:
    """The joints read from a table.

    Attributes:
        path: the file.
        names: ``(M,)`` the table joints read (those the mapping uses).
        positions: ``(N, M, 3)`` metres, the table's axes, NaN where missing.
        times: ``(N,)`` sample times, seconds (before any offset).
    """

    path: Path
    names: tuple[str, ...]
    positions: np.ndarray
    times: np.ndarray


def _str(data: Mapping, key: str, where: str, default: Any = None) -> Any:
    v = data.get(key, default)
    if v is not None and not isinstance(v, str):
        raise InputError(f"{where}: {key} must be a string, got {v!r}")
    return v


def _positive(data: Mapping, key: str, where: str, default: Any = None) -> float | None:
    v = data.get(key, default)
    if v is None:
        return None
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v > 0
    if not ok:
        raise InputError(f"{where}: {key} must be a positive number, got {v!r}")
    return float(v)


def read_table_mapping(path: str | os.PathLike) -> TableMapping:
    """Read a table's mapping file (module docstring).

    Raises:
        InputError: unreadable file, unknown key, missing or invalid field (the message names
            the file and the field).
    """
    p = Path(path)
    data = read_mapping_file(p)
    where = str(p)
    unknown = sorted(set(map(str, data)) - _KEYS)
    if unknown:
        raise InputError(
            f"{where}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(_KEYS))})"
        )
    units = data.get("units")
    if not isinstance(units, str) or units.lower() not in UNITS:
        raise InputError(f"{where}: units must be one of m, cm, mm, got {units!r}")
    up = str(data.get("up", "auto"))
    if up not in UP_AXES:
        raise InputError(f"{where}: up must be one of {', '.join(UP_AXES)}, got {up!r}")
    joints = data.get("joints")
    if not isinstance(joints, Mapping):
        raise InputError(f"{where}: joints must map the ten standard joints to table joints")
    time = _str(data, "time", where)
    rate = _positive(data, "rate", where)
    if (time is None) == (rate is None):
        raise InputError(f"{where}: give either time (a column of times) or rate (samples/s)")
    time_zero = str(data.get("time_zero", "file"))
    if time_zero not in ("first", "file"):
        raise InputError(f"{where}: time_zero must be first or file, got {time_zero!r}")
    columns = _str(data, "columns", where, "{name}_{axis}")
    if "{name}" not in columns or "{axis}" not in columns:
        raise InputError(f"{where}: columns must contain {{name}} and {{axis}}, got {columns!r}")
    axes = data.get("axes", ["x", "y", "z"])
    if not (isinstance(axes, list) and len(axes) == 3 and all(isinstance(a, str) for a in axes)):
        raise InputError(f"{where}: axes must be three strings, got {axes!r}")
    delimiter = _str(data, "delimiter", where)
    if delimiter is not None and len(delimiter) != 1:
        raise InputError(f"{where}: delimiter must be one character, got {delimiter!r}")
    return TableMapping(
        path=p,
        units=units.lower(),
        up=up,
        joints=parse_marker_mapping(joints, f"{where}: joints"),
        time=time,
        rate=rate,
        time_scale=_positive(data, "time_scale", where, 1.0) or 1.0,
        time_zero=time_zero,
        columns=columns,
        axes=(axes[0], axes[1], axes[2]),
        delimiter=delimiter,
        positions=_str(data, "positions", where),
        names=_str(data, "names", where),
    )


def _cell(text: str, p: Path, line: int, column: str) -> float:
    s = text.strip()
    if s == "" or s.lower() in ("nan", "na", "null", "none"):
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise InputError(f"{p}: line {line}: column {column} must be a number, got {s!r}") from None


def _read_csv(p: Path, m: TableMapping) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        text = p.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(f"{p}: cannot read the file as text ({e})") from None
    lines = text.splitlines()
    if not lines:
        raise InputError(f"{p}: empty file")
    delim = m.delimiter
    if delim is None:
        head = lines[0]
        delim = max((",", ";", "\t"), key=head.count)
        if head.count(delim) == 0:
            raise InputError(f"{p}: line 1: no , ; or tab between the column names")
    rows = list(csv.reader(lines, delimiter=delim))
    header = [h.strip() for h in rows[0]]
    lower = {h.lower(): i for i, h in enumerate(header)}

    def column(name: str) -> int:
        i = lower.get(name.lower())
        if i is None:
            raise InputError(
                f"{p}: no column {name!r} (mapping {m.path}; the columns are {', '.join(header)})"
            )
        return i

    want = [[column(m.columns.format(name=j, axis=a)) for a in m.axes] for j in m.table_joints]
    tcol = column(m.time) if m.time else None
    data = [(k + 2, r) for k, r in enumerate(rows[1:]) if any(c.strip() for c in r)]
    if not data:
        raise InputError(f"{p}: no data rows after the header")
    X = np.empty((len(data), len(want), 3))
    t = np.empty(len(data)) if tcol is not None else None
    for k, (line, r) in enumerate(data):
        if len(r) < len(header):
            r = r + [""] * (len(header) - len(r))
        for j, cols in enumerate(want):
            for a, c in enumerate(cols):
                X[k, j, a] = _cell(r[c], p, line, header[c])
        if t is not None:
            t[k] = _cell(r[tcol], p, line, header[tcol])
    return X, t


def _read_npz(p: Path, m: TableMapping) -> tuple[np.ndarray, np.ndarray | None]:
    try:
        z = np.load(p, allow_pickle=False)
        arrays = {k: z[k] for k in z.files}
    except Exception as e:
        raise InputError(f"{p}: not a readable .npz file ({type(e).__name__}: {e})") from None
    want = m.table_joints
    key = m.positions
    if key is None:
        three = [k for k, a in arrays.items() if a.ndim == 3 and a.shape[-1] == 3]
        key = three[0] if len(three) == 1 else None
    if key is not None:
        if key not in arrays:
            raise InputError(f"{p}: no array {key!r} (it has {', '.join(arrays)})")
        a = arrays[key]
        if a.ndim != 3 or a.shape[-1] != 3:
            raise InputError(f"{p}: {key} must have shape (N, J, 3), got {a.shape}")
        nkey = m.names or next(
            (k for k, v in arrays.items() if v.dtype.kind in "US" and v.shape == a.shape[1:2]),
            None,
        )
        if nkey is None or nkey not in arrays:
            raise InputError(f"{p}: no names array for {key} (name it with names: in {m.path})")
        names = [str(n) for n in arrays[nkey].reshape(-1)]
        if len(names) != a.shape[1]:
            raise InputError(f"{p}: {nkey} has {len(names)} names, {key} has {a.shape[1]} joints")
        index = {n: i for i, n in enumerate(names)}
        absent = [j for j in want if j not in index]
        if absent:
            raise InputError(
                f"{m.path}: joint(s) {', '.join(absent)} not in {p}:{nkey} "
                f"(it has {', '.join(names)})"
            )
        X = a[:, [index[j] for j in want]]
    else:
        absent = [j for j in want if j not in arrays]
        if absent:
            raise InputError(
                f"{m.path}: joint(s) {', '.join(absent)} not in {p} (it has {', '.join(arrays)})"
            )
        for j in want:
            if arrays[j].ndim != 2 or arrays[j].shape[1] != 3:
                raise InputError(f"{p}: {j} must have shape (N, 3), got {arrays[j].shape}")
        X = np.stack([arrays[j] for j in want], axis=1)
    try:
        X = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{p}: joint positions must be numbers") from None
    t = None
    if m.time:
        if m.time not in arrays:
            raise InputError(f"{p}: no time array {m.time!r} (it has {', '.join(arrays)})")
        t = np.asarray(arrays[m.time], dtype=np.float64).reshape(-1)
        if t.shape[0] != X.shape[0]:
            raise InputError(f"{p}: {m.time} has {t.shape[0]} times for {X.shape[0]} samples")
    return X, t


def read_table(path: str | os.PathLike, mapping: TableMapping) -> JointTable:
    """Read the joints a mapping uses from a CSV or NPZ table (by extension).

    Raises:
        InputError: missing or unreadable file, a missing column or array, a cell that is
            not a number (the message names file, line and column), times that do not
            increase.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: table file not found")
    if p.suffix.lower() == ".npz":
        X, t = _read_npz(p, mapping)
    else:
        X, t = _read_csv(p, mapping)
    X = X * UNITS[mapping.units]
    X[np.all(X == 0.0, axis=-1)] = np.nan
    if t is None:
        t = np.arange(X.shape[0]) / float(mapping.rate or 1.0)
        what = "rate"
    else:
        t = t * mapping.time_scale
        what = f"time column {mapping.time}"
        if not np.all(np.isfinite(t)):
            k = int(np.argmax(~np.isfinite(t)))
            raise InputError(f"{p}: {what}: sample {k} has no time")
        if mapping.time_zero == "first":
            t = t - t[0]
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0))
        raise InputError(f"{p}: {what} must increase (sample {k + 1} at {t[k + 1]} s, sample {k} at {t[k]} s)")  # fmt: skip
    return JointTable(p, tuple(mapping.table_joints), X, t)


def convert_table(
    src: str | os.PathLike,
    out: str | os.PathLike,
    *,
    mapping: str | os.PathLike,
    up: str | None = None,
    tags: Mapping[str, Any] | None = None,
    **options,
) -> Path:
    """Convert a joint table with one camera's video to a sequence in ``out``.

    Args:
        src: the ``.csv`` (or other delimited text) or ``.npz`` table.
        out: the sequence directory.
        mapping: the mapping file (:func:`read_table_mapping`).
        up: the table's up axis (``None``: the mapping's).
        tags: extra ``sequence.json`` tags (``converter`` and ``table`` are set).
        **options: the camera's video and how its frames are written, as
            :func:`eetorch.convert.lab.write_marker_sequence` takes them (``video``,
            ``calibration`` in the table's frame, ``camera``, ``time_offset`` added to
            the sample times, ``fps``, ``max_frames``, ``frames``, ``name``, ``overwrite``,
            ``every``).
    """
    m = read_table_mapping(mapping)
    table = read_table(src, m)
    source = {
        "converter": "table",
        "table": str(table.path),
        "units": m.units,
        "time": m.time or f"k / {m.rate:g}",
        "time_scale": m.time_scale,
        "time_zero": m.time_zero,
    }
    return write_marker_sequence(
        out,
        labels=table.names,
        positions=table.positions,
        sample_times=table.times,
        where=str(table.path),
        mapping=m.joints,
        mapping_file=str(m.path),
        source=source,
        up=up or m.up,
        tags={"converter": "table", "table": table.path.stem, **(tags or {})},
        **options,
    )
