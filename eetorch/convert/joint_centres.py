"""Captures whose joint centres are estimated (KERAAL targets, HDM05 markers) + one camera's
video -> a sequence, as the ``table`` and ``c3d`` converters do for joints given directly.

- ``python -m eetorch.convert keraal TABLE OUT --video V --calibration C``: a KERAAL Vicon
  target table (:mod:`eetorch.data.keraal`; ``--table-fps``, 60 by default, since the
  files do not state it);
- ``python -m eetorch.convert c3d TRIAL.c3d OUT --mapping hdm05 --video V --calibration C``:
  a C3D of HDM05's marker set, its joint centres estimated (:mod:`eetorch.data.c3d`)
  instead of averaged from a mapping file.

The estimated standard joints are the ground truth; the up axis, time alignment (sample
``k`` at ``k / rate + time_offset`` on the video's clock) and writing are those of the other
lab converters (:func:`eetorch.convert.lab.write_marker_sequence`). ``source.json`` records
the method and the estimates' consistency (``joint_centre_quality``, millimetres).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.convert.lab import write_marker_sequence
from eetorch.joints import STANDARD_JOINTS

__all__ = ["convert_hdm05", "convert_joint_centres", "convert_keraal"]


def convert_joint_centres(
    joints: np.ndarray,
    rate: float,
    out: str | os.PathLike,
    *,
    where: str,
    method: str,
    tags: Mapping[str, Any] | None = None,
    source: Mapping[str, Any] | None = None,
    **options,
) -> Path:
    """Write estimated standard joints ``(N, 10, 3)`` (metres, lab axes) sampled at ``rate``
    with one camera's video as a sequence (``options`` as
    :func:`eetorch.convert.lab.write_marker_sequence`'s)."""
    joints = np.asarray(joints, dtype=np.float64)
    identity = {n: {n: 1.0} for n in STANDARD_JOINTS}
    return write_marker_sequence(
        out,
        labels=list(STANDARD_JOINTS),
        positions=joints,
        sample_times=np.arange(joints.shape[0]) / float(rate),
        where=where,
        mapping=identity,
        mapping_file=method,
        source={"method": method, "rate": float(rate), **(source or {})},
        tags=tags,
        **options,
    )


def convert_keraal(
    table: str | os.PathLike,
    out: str | os.PathLike,
    *,
    table_fps: float | None = None,
    tags: Mapping[str, Any] | None = None,
    **options,
) -> Path:
    """A KERAAL Vicon target table + one camera's video -> a sequence (see the module)."""
    from eetorch.data.keraal import KERAAL_FPS, read_keraal

    rate = KERAAL_FPS if table_fps is None else float(table_fps)
    est = read_keraal(table, fps=rate)
    return convert_joint_centres(
        est.standard,
        rate,
        out,
        where=str(table),
        method="keraal (SCoRE joint centres, eetorch.data.keraal)",
        tags={"converter": "keraal", **(tags or {})},
        source={"converter": "keraal", "table": str(table), "joint_centre_quality": est.quality()},
        **options,
    )


def convert_hdm05(
    c3d: str | os.PathLike,
    out: str | os.PathLike,
    *,
    tags: Mapping[str, Any] | None = None,
    **options,
) -> Path:
    """A C3D of HDM05's marker set + one camera's video -> a sequence (see the module)."""
    from eetorch.data.c3d import read_c3d_joints

    est = read_c3d_joints(c3d)
    return convert_joint_centres(
        est.standard,
        est.fps,
        out,
        where=str(c3d),
        method="hdm05 (joint centres from the HDM05 marker set, eetorch.data.c3d)",
        tags={"converter": "c3d", **(tags or {})},
        source={"converter": "c3d", "c3d": str(c3d), "joint_centre_quality": est.quality},
        **options,
    )
