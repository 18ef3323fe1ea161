"""``python -m eetorch.exercise sequence.path=DIR exercise=NAME [prescription=FILE] [run=DIR]``.

A thin Hydra wrapper (``conf/exercise.yaml``) around :func:`run_exercise`: track the
sequence with :func:`eetorch.session.pipeline.run_tracking` (or read an existing run with
``run=DIR``), analyse the exercise, compare with the prescription (and with the ground
truth when the sequence has one), write report.html, angles.csv, repetitions.csv and
summary.json, and record the session in the patient's record (:mod:`eetorch.clinic`).

Bad input (an unknown exercise, a missing or malformed prescription or run directory, a
setting out of range, an unknown config group option) is one line
``eetorch.exercise: error: <file or setting>: <what is wrong>`` and exit status 2;
``verbose=true`` prints the traceback (:mod:`eetorch.cli`, as ``python -m eetorch.run``).
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # must precede torch (see eetorch.run)

import json  # noqa: E402
import logging  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Mapping  # noqa: E402
from datetime import datetime  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from eetorch.cli import HydraEntry, resolved  # noqa: E402
from eetorch.errors import ConfigError, InputError  # noqa: E402

log = logging.getLogger("eetorch.exercise")
ENTRY = HydraEntry("eetorch.exercise", log)

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)


def check_exercise_config(cfg: Mapping[str, Any]) -> None:
    """Raise :class:`~eetorch.errors.ConfigError` for the first exercise setting that cannot
    work (the tracking settings are checked by :func:`eetorch.session.pipeline.run_tracking`)."""
    from eetorch.catalogue import CATALOGUE
    from eetorch.validate import _choice, _int, _number, _path

    _choice(cfg, "exercise", sorted(CATALOGUE), " (eetorch.catalogue)")
    det = cfg.get("detection") or {}
    for key, open_low in (("min_rom", True), ("smooth_s", False), ("min_interval_s", False)):
        if det.get(key) is not None:
            _number(cfg, f"detection.{key}", 0.0, open_low=open_low)
    if det.get("side") is not None:
        _choice(cfg, "detection.side", ("l", "r"))
    if cfg.get("fps") is not None:
        _number(cfg, "fps", 0.0, open_low=True)
    _int(cfg, "report.stills", 0)
    _path(cfg, "prescription", "no such prescription file", kind="file")
    _path(cfg, "run", "no such tracking run directory")
    if cfg.get("date") is not None:
        try:
            datetime.fromisoformat(str(cfg["date"]))
        except ValueError:
            raise ConfigError(f"date={cfg['date']} is invalid: must be ISO 8601") from None


def _prescription(path: str | Path):
    """:func:`~eetorch.exercise.prescription.load_prescription` with its errors as input errors."""
    import yaml

    from eetorch.exercise.prescription import load_prescription

    try:
        return load_prescription(path)
    except (ValueError, TypeError, yaml.YAMLError) as err:  # they name the file and field
        msg = str(err)
        raise InputError(msg if msg.startswith(str(path)) else f"{path}: {msg}") from None


def _run(run_dir: Path) -> dict[str, Any]:
    """:func:`~eetorch.exercise.analysis.load_run` of ``run=DIR``, its errors as input errors."""
    import yaml

    from eetorch.exercise.analysis import load_run

    try:
        res = load_run(run_dir)
    except FileNotFoundError as err:  # no poses.npz
        raise InputError(str(err)) from None
    except json.JSONDecodeError as err:
        raise InputError(f"{run_dir / 'metrics.json'}: invalid JSON ({err})") from None
    except ValueError as err:  # a legs.npz of other points (it names the file)
        raise InputError(str(err)) from None
    except yaml.YAMLError as err:
        raise InputError(f"{run_dir}: its config.yaml cannot be parsed ({err})") from None
    if not isinstance(res["metrics"], dict):
        raise InputError(f"{run_dir / 'metrics.json'}: must hold a JSON object")
    return res


def _video_stills_source(res: Mapping[str, Any]):
    """``(frames, camera, fps)`` of a ``video=`` run (:func:`load_run`'s ``res``): the video's
    frames and the camera its start assumed and found (``metrics.json`` ``init.camera``);
    ``(None, None, fps)`` where the video cannot be read any more or no camera is recorded."""
    from eetorch.camera import Camera
    from eetorch.data.video import open_frames
    from eetorch.errors import InputError

    try:
        frames, fps = open_frames(res["video"])
    except InputError as err:
        log.warning("no stills in the report: %s", err)
        return None, None, None
    cam = (res["metrics"].get("init") or {}).get("camera")
    if not cam:
        return None, None, fps
    camera = Camera.from_arrays(cam["K"], cam["R"], cam["t"], cam.get("dist"), frames.image_size)
    return frames, camera, fps


def _analyse_and_report(cfg, ex, pres, res, seq_path, run_dir, source, patient, outdir,
                        done: dict[str, Any]) -> dict[str, Path]:  # fmt: skip
    """The analysis of a session's poses and its report (:func:`run_exercise`'s second half).

    ``done`` is filled as the work goes: ``frames``, ``fps`` and ``duration_s`` once known,
    ``summary`` once analysed (before the report's files are written), so that a session whose
    report cannot be written (a full disk) still records its figures. Returns the report's
    paths (:func:`eetorch.exercise.report.write_report`)."""
    from eetorch.data import load_sequence
    from eetorch.exercise.analysis import analyse, load_truth, match_truth
    from eetorch.exercise.chair_stand import chair_stand
    from eetorch.exercise.report import summary_dict, write_report
    from eetorch.exercise.view import check_session

    seq = None
    if seq_path is not None and Path(seq_path).is_dir():
        seq = load_sequence(seq_path)
    T = res["joints"].shape[0]
    frames = camera = None  # the stills' frames and camera
    video_fps = None
    if seq is not None:
        frames, camera = seq.frames, seq.camera
    elif res.get("video") is not None:  # the video's frames, the camera its start assumed
        frames, camera, video_fps = _video_stills_source(res)
    fps = float(cfg["fps"]) if cfg.get("fps") else (seq.fps if seq is not None else video_fps)
    if fps is None:
        raise ConfigError(f"fps=null is invalid: the sequence of {run_dir} is not available")
    done.update(frames=T, fps=fps, duration_s=T / fps)
    meta = {
        "source": source,
        "run_dir": str(run_dir),
        "sequence": None if seq is None else str(seq.path),
        "date": cfg.get("date"),
        "patient": patient,
        "tracking_metrics": {
            k: res["metrics"].get(k)
            for k in ("mpjpe_mm", "frames_per_second", "particles", "space", "lost_frames")
        },
    }
    session = analyse(res["joints"], fps, ex, pres, res["theta"], res["dof_names"], meta=meta,
                      legs=res.get("legs"))  # fmt: skip
    R = None if camera is None else camera.R.detach().cpu().double().numpy()
    check_session(session, R, log)
    truth = match = None
    if cfg.get("truth", True) and seq is not None:
        gt = load_truth(seq, T)
        if gt is not None:
            truth = analyse(
                gt["joints"], fps, ex, session.prescription, gt["theta"], gt["dof_names"]
            )
            if truth.exercise.angle != session.exercise.angle:  # a leg exercise: no legs in it
                log.warning(
                    "the ground truth's standard joints have no legs: the session is counted "
                    "on %s, the truth only on %s; not compared", session.exercise.angle,
                    truth.exercise.angle,
                )  # fmt: skip
                truth = None
            else:
                match = match_truth(session, truth)
    done["summary"] = summary_dict(session, match)
    rcfg = cfg.get("report") or {}
    paths = write_report(
        outdir,
        session,
        truth,
        match,
        frames=frames,
        camera=camera,
        stills=int(rcfg.get("stills", 4)),
        all_angles=bool(rcfg.get("all_angles", True)),
    )
    for m in session.comparison.messages:
        log.info("%s", m)
    cs = chair_stand(session.reps)
    for m in cs.messages() if cs is not None else []:
        log.info("%s", m)
    if match is not None:
        log.info(
            "against the truth: %d counted, %d true, ROM error mean %s %s",
            match["count"],
            match["true_count"],
            "n/a" if match["rom_abs_error_mean"] is None else f"{match['rom_abs_error_mean']:.1f}",
            session.exercise.unit,
        )
    return paths


def run_exercise(cfg: Mapping[str, Any], outdir: str | Path) -> dict[str, Any]:
    """Analyse one exercise session and write its report (see the module docstring).

    Args:
        cfg: the resolved configuration (``conf/exercise.yaml``) as plain dicts.
        outdir: the output directory.

    Returns:
        The summary (also in ``outdir/summary.json``).

    Raises:
        InputError: a setting, the prescription, the run directory or the sequence is wrong
            (:class:`~eetorch.errors.ConfigError` for a setting), before anything is written.
    """
    check_exercise_config(cfg)  # before torch loads
    from eetorch.catalogue import get_exercise
    from eetorch.exercise.analysis import load_run
    from eetorch.exercise.session_record import SessionSink
    from eetorch.session.pipeline import resolve_sequence_path

    det = dict(cfg.get("detection") or {})
    ex = get_exercise(str(cfg["exercise"]), **det)
    pres = _prescription(cfg["prescription"]) if cfg.get("prescription") else None
    if pres is not None and pres.exercise != ex.name:
        raise ConfigError(
            f"prescription={cfg['prescription']} is invalid: it prescribes {pres.exercise}, "
            f"not exercise={ex.name}"
        )
    patient = cfg.get("patient") or (pres.patient if pres else None)
    if cfg.get("history_dir"):
        raise ConfigError(
            "history_dir= is retired: every session of a patient enters the record (records=PATH;"
            " python -m eetorch.clinic), and old histories are imported with "
            "python -m eetorch.clinic import DIR/*.jsonl"
        )
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()

    if cfg.get("run"):
        run_dir = Path(cfg["run"]).expanduser()
        res = _run(run_dir)
        sink = SessionSink(
            cfg, run_dir, patient=patient, exercise=ex.name, source="run", input=str(run_dir),
            prescription=None if pres is None else pres.to_dict(),
        )  # fmt: skip
        seq_path = res["sequence_path"]
        source = f"Poses from the tracking run {run_dir}."
    else:
        from eetorch.session.pipeline import run_tracking

        run_dir = outdir / "tracking"
        run_dir.mkdir(parents=True, exist_ok=True)
        sink = SessionSink(
            cfg, run_dir, patient=patient, exercise=ex.name,
            source="video" if cfg.get("video") else "sequence",
            input=str(cfg.get("video") or (cfg.get("sequence") or {}).get("path") or "default"),
            prescription=None if pres is None else pres.to_dict(),
        )  # fmt: skip
        log.info("tracking into %s", run_dir)
        try:
            run_tracking(cfg, run_dir)
        except BaseException as err:  # the record says the session failed, then the error
            sink.finish(ended="error", summary=None, duration_s=None, frames=None, error=f"{err}")
            raise
        import yaml

        seq_cfg = dict(cfg.get("sequence") or {})
        if seq_cfg.get("path"):
            seq_cfg["path"] = str(Path(seq_cfg["path"]).expanduser().resolve())
        (run_dir / "config.yaml").write_text(  # lets run=DIR find the sequence again
            yaml.safe_dump(dict(cfg, sequence=seq_cfg), sort_keys=False), encoding="utf-8"
        )
        res = load_run(run_dir)
        seq_path = None  # a user's video has no sequence (not the embedded default's)
        if not cfg.get("video"):
            seq_path = resolve_sequence_path((cfg.get("sequence") or {}).get("path"))
        source = f"Poses tracked here ({cfg['space']['name']}, {cfg['particles']} particles)."
    done: dict[str, Any] = {}  # what the analysis has computed so far
    try:
        paths = _analyse_and_report(cfg, ex, pres, res, seq_path, run_dir, source, patient,
                                    outdir, done)  # fmt: skip
    except BaseException as err:  # the record keeps what was computed, and says it failed
        sink.finish(ended="error", summary=done.get("summary"),
                    duration_s=done.get("duration_s"), frames=done.get("frames"),
                    error=f"{err}")  # fmt: skip
        raise
    summary, T, fps = done["summary"], done["frames"], done["fps"]
    sink.finish(
        ended="end_of_source", summary=summary, duration_s=T / fps, frames=T,
        report=paths["report"],
    )  # fmt: skip
    log.info("report: %s (%.1f s)", paths["report"], time.perf_counter() - t0)
    sink.raise_deferred()
    return summary


@hydra.main(config_path="../../conf", config_name="exercise", version_base="1.3")
@ENTRY.task
def main(cfg: DictConfig) -> int:
    from hydra.core.hydra_config import HydraConfig

    from eetorch.exercise.settings import exercise_settings

    hc = HydraConfig.get()
    summary = run_exercise(
        exercise_settings(resolved(cfg), hc.overrides.task), hc.runtime.output_dir
    )
    return summary["count"]


if __name__ == "__main__":
    sys.exit(ENTRY.cli(main))
