"""Command line of the synthetic benchmark: ``python -m eetorch.synth out=DIR seed=0``.

The configuration is ``conf/synth.yaml`` (any key can be overridden on the command line,
e.g. ``exercises=[head_turn] frames=50 bvh.path=null``); the resolved configuration of
every run is kept under ``outputs/synth/``. ``--config-name synth_mocap`` renders the
motion-capture benchmark instead (``conf/synth_mocap.yaml``, e.g.
``python -m eetorch.synth --config-name synth_mocap out=data/mocap``), and
``--config-name synth_exercises`` the captured-exercise suite (``conf/synth_exercises.yaml``,
e.g. ``python -m eetorch.synth --config-name synth_exercises clips=DIR out=data/exercises``).

Bad input (a setting out of range such as ``frames=0``, an unknown exercise, a BVH file or
folder that does not exist, an output folder that already holds a sequence without
``overwrite=true``, an unknown config) is one line
``eetorch.synth: error: <file or setting>: <what is wrong>`` and exit status 2;
``verbose=true`` prints the traceback (:mod:`eetorch.cli`, as ``python -m eetorch.run``).
"""

from __future__ import annotations

import logging
import math
import sys
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

from eetorch.cli import HydraEntry, resolved
from eetorch.errors import ConfigError, InputError

log = logging.getLogger("eetorch.synth")
ENTRY = HydraEntry("eetorch.synth", log, verbose_key=False)


def check_synth_config(c: dict[str, Any]) -> None:
    """Raise :class:`~eetorch.errors.ConfigError` for the first setting of ``conf/synth.yaml``
    (or ``conf/synth_mocap.yaml``) that cannot work."""
    from eetorch.validate import _int, _number, _path

    _int(c, "seed", 0)
    _number(c, "fps", 0.0, open_low=True)
    out = Path(str(c["out"])).expanduser()
    if out.exists() and not out.is_dir():
        raise ConfigError(f"out={c['out']} is invalid: not a directory")
    if c.get("suite") == "exercises":
        _int(c, "max_frames", 1, null=True)
        _int(c, "views_per_segment", 1)
        v = c["size"]
        if not (isinstance(v, list) and len(v) == 2 and all(_is_size(x) for x in v)):
            raise ConfigError(f"size={v} is invalid: must be [width, height], integers >= 32")
        from eetorch.synth.exercise_capture import VIEWS, find_clips_dir

        unknown = [n for n in c["views"] or () if n not in VIEWS]
        if unknown or not c["views"]:
            raise ConfigError(f"views={c['views']} is invalid: choose from {', '.join(VIEWS)}")
        try:
            find_clips_dir(c["clips"])
        except FileNotFoundError as err:
            raise ConfigError(f"clips={c['clips']} is invalid: {err}") from None
        ld = c["labels_dir"]
        if ld not in (None, "auto") and not Path(str(ld)).expanduser().is_dir():
            raise ConfigError(f"labels_dir={ld} is invalid: no such folder")
        try:
            extra = _extra_clips(c)
        except FileNotFoundError as err:
            raise ConfigError(f"bvh_dir={c.get('bvh_dir')} is invalid: {err}") from None
        for p in extra:
            if not p.is_file():
                raise ConfigError(f"extra_clips={c.get('extra_clips')} is invalid: {p} not found")
        return
    if c.get("suite") == "mocap":
        from eetorch.synth.mocap_suite import find_bvh_dir, suite_plan

        _int(c, "max_frames", 1, null=True)
        _int(c, "blur_samples", 1)
        plan = {n for v in suite_plan(c["seed"]) for n in (v.name, f"{v.split}/{v.name}")}
        unknown = [n for n in c.get("only") or () if n not in plan]
        if unknown:
            raise ConfigError(
                f"only={c['only']} is invalid: {unknown[0]} is not a sequence of the suite "
                "(eetorch.synth.mocap_suite.suite_plan: NAME or SPLIT/NAME)"
            )
        try:
            find_bvh_dir(c["bvh_dir"])
        except FileNotFoundError as err:
            raise ConfigError(f"bvh_dir={c['bvh_dir']} is invalid: {err}") from None
        return
    for key in ("size", "large_size"):
        v = c[key]
        if not (isinstance(v, list) and len(v) == 2 and all(_is_size(x) for x in v)):
            raise ConfigError(f"{key}={v} is invalid: must be [width, height], integers >= 32")
    _int(c, "frames", 1)
    _number(c, "noise_sigma", 0.0)
    _number(c, "camera_distance", 0.0, open_low=True)
    _number(c, "camera_height", -math.inf)
    _number(c, "camera_azimuth", -360.0, 360.0)
    if c["bvh"]["path"] not in (None, "auto"):
        _path(c, "bvh.path", "no such BVH file", kind="file")
    _int(c, "bvh.frames", 1, null=True)
    from eetorch.synth.motions import EXERCISES  # loads torch: after the scalar settings

    for key in ("exercises", "large_exercises"):
        unknown = [n for n in c[key] or () if n not in EXERCISES]
        if unknown:
            raise ConfigError(
                f"{key}={c[key]} is invalid: {unknown[0]} is not an exercise; choose from "
                f"{', '.join(sorted(EXERCISES))}"
            )


def _is_size(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool) and x >= 32


@hydra.main(config_path="../../conf", config_name="synth", version_base="1.3")
@ENTRY.task
def main(cfg: DictConfig) -> None:
    """Render the suite described by ``cfg`` (see ``conf/synth.yaml``; with
    ``--config-name synth_mocap``, the motion-capture suite of ``conf/synth_mocap.yaml``)."""
    c = resolved(cfg)
    check_synth_config(c)
    try:
        _render(c)
    except FileExistsError as err:  # an output folder that already holds a sequence
        raise InputError(str(err)) from err


def _render(c: dict[str, Any]) -> None:
    if c.get("suite") == "mocap":
        _mocap(c)
        return
    if c.get("suite") == "exercises":
        _exercises(c)
        return
    from eetorch.synth.suite import write_suite

    paths = write_suite(
        c["out"],
        int(c["seed"]),
        exercises=c["exercises"],
        frames=int(c["frames"]),
        fps=float(c["fps"]),
        size=tuple(c["size"]),
        large_size=tuple(c["large_size"]),
        large_exercises=tuple(c["large_exercises"] or ()),
        noise_sigma=float(c["noise_sigma"]),
        illumination_drift=bool(c["illumination_drift"]),
        motion_blur=bool(c["motion_blur"]),
        face=bool(c.get("face", False)),
        camera_distance=float(c["camera_distance"]),
        camera_height=float(c["camera_height"]),
        camera_azimuth=float(c.get("camera_azimuth", 0.0)),
        bvh_path=c["bvh"]["path"],
        bvh_frames=c["bvh"]["frames"],
        progress=bool(c["progress"]),
        overwrite=bool(c["overwrite"]),
    )
    log.info("wrote %d sequences to %s", len(paths), c["out"])


def _mocap(c: dict) -> None:
    from eetorch.synth.mocap_suite import write_mocap_suite

    paths = write_mocap_suite(
        c["out"],
        int(c["seed"]),
        bvh_dir=c["bvh_dir"],
        fps=float(c["fps"]),
        only=c["only"],
        max_frames=c["max_frames"],
        blur_samples=int(c["blur_samples"]),
        progress=bool(c["progress"]),
        overwrite=bool(c["overwrite"]),
    )
    log.info("wrote %d sequences to %s", len(paths), c["out"])
    if c.get("contact_sheet"):
        from eetorch.synth.contact_sheet import contact_sheet

        log.info("contact sheet: %s", contact_sheet(c["out"], c["contact_sheet"]))


def _extra_clips(c: dict) -> list[Path]:
    """The suite's ``extra_clips``: a bare stem is a BVH of the mocap benchmark's folder
    (``bvh_dir``), anything else a path."""
    from eetorch.synth.mocap_suite import find_bvh_dir

    out = []
    for e in c.get("extra_clips") or ():
        e = str(e)
        if "/" in e or Path(e).suffix:
            out.append(Path(e).expanduser())
        else:
            out.append(find_bvh_dir(c.get("bvh_dir", "auto")) / f"{e}.bvh")
    return out


def _exercises(c: dict) -> None:
    from eetorch.synth.exercise_capture import truth_sheet, write_exercise_suite

    paths = write_exercise_suite(
        c["out"],
        c["clips"],
        int(c["seed"]),
        labels_dir=c["labels_dir"],
        fps=float(c["fps"]),
        size=tuple(c["size"]),
        views=list(c["views"]),
        views_per_segment=int(c["views_per_segment"]),
        only=c["only"],
        max_frames=c["max_frames"],
        video=bool(c["video"]),
        progress=bool(c["progress"]),
        overwrite=bool(c["overwrite"]),
        extra_clips=_extra_clips(c),
    )
    log.info("wrote %d sessions to %s", len(paths), c["out"])
    if c.get("truth_sheet"):
        log.info("truth sheet: %s", truth_sheet(c["out"], c["truth_sheet"]))


if __name__ == "__main__":
    sys.exit(ENTRY.cli(main))
