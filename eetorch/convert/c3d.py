"""C3D marker trajectories (Vicon, Qualisys, HumanEva-style captures) -> a sequence.

Inputs: a ``.c3d`` file (read with ``ezc3d``, ``pip install -e ".[convert]"``), a
marker-to-joint mapping file, the video of one camera and its calibration (any file
:func:`eetorch.data.read_calibration` reads, in the lab's frame).

Mapping file (YAML or JSON): every standard joint is the mean of the named markers::

    pelvis: [LASI, RASI, LPSI, RPSI]
    thorax: [CLAV, C7]
    neck: [C7, LBHD, RBHD]
    head: [LFHD, RFHD, LBHD, RBHD]
    l_shoulder: [LSHO]
    ...

All ten standard joints must be given (the initial pose needs them); a joint is NaN in a
frame where any of its markers is missing (ezc3d gives NaN for markers with a negative
residual; a marker exactly at the origin counts as missing too). What these means
approximate (a marker sits on the skin, not at the joint centre) is the mapping's author's
choice; ``source.json`` keeps the mapping.

Units come from the ``POINT:UNITS`` parameter (``mm``, ``cm`` or ``m``); the time of
sample ``k`` is ``k / POINT:RATE + time_offset`` on the video's clock (frame 0 of the video
at the first C3D sample by default). ``up`` rotates the lab to z-up (Vicon and Qualisys are
z-up by default; ``auto`` looks at the data), see :mod:`eetorch.convert.lab`.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.convert.lab import import_reader, write_marker_sequence
from eetorch.convert.trc import UNITS
from eetorch.errors import InputError
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "C3DMarkers",
    "convert_c3d",
    "parse_marker_mapping",
    "read_c3d",
    "read_mapping_file",
    "read_marker_mapping",
]


@dataclass(frozen=True)
class C3DMarkers:
    """Marker trajectories of a C3D file.

    Attributes:
        path: the file.
        labels: ``(M,)`` marker labels.
        positions: ``(N, M, 3)`` metres, NaN where missing, lab axes.
        rate: samples per second.
        units: ``POINT:UNITS`` as written.
    """

    path: Path
    labels: tuple[str, ...]
    positions: np.ndarray
    rate: float
    units: str

    @property
    def times(self) -> np.ndarray:
        """``(N,)`` sample times from the first sample, seconds."""
        return np.arange(self.positions.shape[0]) / self.rate


def _param(c, group: str, name: str, path: Path):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        raise InputError(f"{path}: missing C3D parameter {group}:{name}") from None


def read_c3d(path: str | os.PathLike) -> C3DMarkers:
    """Read the marker trajectories of a C3D file with ``ezc3d``.

    Raises:
        InputError: missing or unreadable file, unknown units, no markers.
    """
    p = Path(path)
    ezc3d = import_reader("ezc3d", p, "C3D")
    try:
        c = ezc3d.c3d(str(p))
    except Exception as e:  # ezc3d raises plain RuntimeError / IOError on bad files
        raise InputError(f"{p}: not a readable C3D file ({type(e).__name__}: {e})") from None
    labels = [str(s).strip() for s in _param(c, "POINT", "LABELS", p)]
    units_v = _param(c, "POINT", "UNITS", p)
    units = str(units_v[0]).strip() if len(units_v) else ""
    if units.lower() not in UNITS:
        raise InputError(f"{p}: POINT:UNITS must be mm, cm or m, got {units!r}")
    rate_v = np.asarray(_param(c, "POINT", "RATE", p), dtype=np.float64).reshape(-1)
    if rate_v.size == 0 or not rate_v[0] > 0:
        raise InputError(f"{p}: POINT:RATE must be positive, got {rate_v.tolist()}")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, N)
    if pts.ndim != 3 or pts.shape[1] == 0 or pts.shape[2] == 0:
        raise InputError(f"{p}: no marker trajectories")
    X = np.transpose(pts[:3], (2, 1, 0)) * UNITS[units.lower()]  # (N, M, 3)
    X[np.all(X == 0.0, axis=-1)] = np.nan
    return C3DMarkers(p, tuple(labels[: X.shape[1]]), X, float(rate_v[0]), units)


def read_marker_mapping(path: str | os.PathLike) -> dict[str, dict[str, float]]:
    """Read a marker-to-joint mapping file -> ``{joint: {marker: weight}}`` (equal weights).

    Raises:
        InputError: unreadable file, unknown joint, missing standard joint, empty marker list.
    """
    p = Path(path)
    return parse_marker_mapping(read_mapping_file(p), str(p))


def read_mapping_file(p: Path) -> Mapping:
    """A YAML or JSON mapping file as a dict.

    Raises:
        InputError: missing or unreadable file, not a mapping at the top level.
    """
    if not p.is_file():
        raise InputError(f"{p}: marker mapping file not found")
    text = p.read_text(encoding="utf-8")
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as e:
        raise InputError(f"{p}: not a valid YAML/JSON mapping ({type(e).__name__}: {e})") from None
    if not isinstance(data, Mapping):
        raise InputError(f"{p}: must map standard joints to marker lists")
    return data


def parse_marker_mapping(data: Mapping, where: str) -> dict[str, dict[str, float]]:
    """``{standard joint: marker name or list of names}`` -> ``{joint: {marker: weight}}``
    (equal weights; all ten standard joints required).

    Raises:
        InputError: unknown joint, missing standard joint, empty marker list.
    """
    unknown = [k for k in data if k not in STANDARD_JOINTS]
    if unknown:
        raise InputError(
            f"{where}: unknown joint(s) {', '.join(map(str, unknown))} (standard: {', '.join(STANDARD_JOINTS)})"
        )
    missing = [j for j in STANDARD_JOINTS if j not in data]
    if missing:
        raise InputError(f"{where}: missing joint(s) {', '.join(missing)} (all ten are needed)")
    out = {}
    for j in STANDARD_JOINTS:
        v = data[j]
        names = [v] if isinstance(v, str) else v
        if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
            raise InputError(
                f"{where}: {j} must be a marker name or a non-empty list of names, got {v!r}"
            )
        out[j] = {n: 1.0 / len(names) for n in names}
    return out


def convert_c3d(
    c3d: str | os.PathLike,
    out: str | os.PathLike,
    *,
    mapping: str | os.PathLike,
    tags: Mapping[str, Any] | None = None,
    **options,
) -> Path:
    """Convert a C3D capture with one camera's video to a sequence in ``out``.

    Args:
        c3d: the ``.c3d`` file.
        out: the sequence directory.
        mapping: the marker-to-joint mapping file (:func:`read_marker_mapping`).
        tags: extra ``sequence.json`` tags (``converter`` is set).
        **options: the camera's video and how its frames are written, as
            :func:`eetorch.convert.lab.write_marker_sequence` takes them (``video``,
            ``calibration`` in the lab frame, ``camera``, ``up``, ``time_offset`` added to
            the C3D sample times, ``fps``, ``max_frames``, ``frames``, ``name``, ``overwrite``,
            ``every``).
    """
    data = read_c3d(c3d)
    source = {"converter": "c3d", "c3d": str(data.path), "units": data.units, "rate": data.rate}
    return write_marker_sequence(
        out,
        labels=data.labels,
        positions=data.positions,
        sample_times=data.times,
        where=str(data.path),
        mapping=read_marker_mapping(mapping),
        mapping_file=str(mapping),
        source=source,
        tags={"converter": "c3d", **(tags or {})},
        **options,
    )
