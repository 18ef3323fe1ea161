"""One exercise session: poses in, clinical angles, repetitions and the prescription out.

:func:`analyse` works on arrays (standard joints, optionally the model's joint angles);
:func:`load_run` reads a tracking run's outputs (``poses.npz``, ``angles.npz``,
``metrics.json``, ``.hydra/config.yaml``) and :func:`load_truth` a sequence's ground truth
(``joints3d.npz`` and, for synthetic sequences, ``angles.npz``). :func:`match_truth`
pairs tracked repetitions with true ones and gives the errors.

Shapes: ``T`` frames, ``D`` joint angles.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.angles import body_measures, clinical_angles
from eetorch.catalogue import MIN_SEEN_FRACTION, Exercise, counted_on, get_exercise
from eetorch.data.legs import LEGS_FILE, read_leg_angles
from eetorch.exercise.prescription import (
    Comparison,
    Prescription,
    compare,
    default_prescription,
)
from eetorch.exercise.repetitions import ExerciseRepetitions, exercise_repetitions
from eetorch.joints import to_standard

log = logging.getLogger(__name__)


@dataclass
class Session:
    """An analysed session.

    Attributes:
        exercise: the catalogue entry (with any detection overrides).
        fps: frame rate.
        joints: the standard joints ``(T, 10, 3)`` it was computed from.
        angles: the clinical angles ``{name: (T,)}`` (degrees) and the body measures
            (:data:`eetorch.angles.BODY_MEASURES`, centimetres).
        reps: the repetitions.
        prescription: the prescription judged against (the catalogue default if none).
        comparison: the judgement.
        meta: where it came from (sequence, run directory, source).
    """

    exercise: Exercise
    fps: float
    joints: np.ndarray
    angles: dict[str, np.ndarray]
    reps: ExerciseRepetitions
    prescription: Prescription
    comparison: Comparison
    meta: dict[str, Any] = field(default_factory=dict)


def analyse(
    joints: np.ndarray,
    fps: float,
    exercise: str | Exercise,
    prescription: Prescription | None = None,
    theta: np.ndarray | None = None,
    dof_names: SequenceABC[str] | None = None,
    meta: dict[str, Any] | None = None,
    legs: Mapping[str, np.ndarray] | None = None,
) -> Session:
    """Analyse one session.

    Args:
        joints: standard joints ``(T, 10, 3)``, world frame, ``+z`` up (NaN frames allowed).
        fps: frame rate.
        exercise: a catalogue name or entry.
        prescription: what to compare against (default: the catalogue's typical target).
        theta: the model's joint angles ``(T, D)`` (radians) or ``None``.
        dof_names: their names.
        meta: carried into :attr:`Session.meta`.
        legs: the legs' angles ``{name: (T,)}`` (:data:`eetorch.angles.LEG_ANGLES`, from the
            detector's points: :func:`eetorch.data.legs.read_leg_angles`), or ``None`` (not
            seen). An exercise counted
            on them whose legs are seen in fewer than
            :data:`eetorch.catalogue.MIN_SEEN_FRACTION` of the frames is counted on its
            :attr:`~eetorch.catalogue.Exercise.fallback` instead (a warning, and
            ``meta["counted_on"]`` says which).
    """
    ex = get_exercise(exercise) if isinstance(exercise, str) else exercise
    if not isinstance(ex, Exercise):
        raise TypeError(f"exercise must be a catalogue name or an Exercise, got {exercise!r}")
    if prescription is None:
        prescription = default_prescription(ex.name)
    elif prescription.exercise != ex.name:
        raise ValueError(
            f"the prescription is for {prescription.exercise!r}, the session is {ex.name!r}"
        )
    angles = {**clinical_angles(joints, theta, dof_names), **body_measures(joints)}
    if legs is not None:
        angles.update({k: np.asarray(v, dtype=np.float64) for k, v in legs.items()})
    meta = dict(meta or {})
    used, seen = counted_on(ex, angles)
    if used is not ex:
        log.warning(
            "%s: its carrier %s was seen in %.0f %% of the frames (less than %.0f %%): counted on "
            "%s instead", ex.name, ex.angle, 100 * seen, 100 * MIN_SEEN_FRACTION, used.angle,
        )  # fmt: skip
    if ex.fallback is not None:
        meta["counted_on"] = {"carrier": used.angle, "seen_fraction": round(seen, 3)}
    ex = used
    reps = exercise_repetitions(angles, fps, ex)
    return Session(
        exercise=ex,
        fps=float(fps),
        joints=np.asarray(joints, dtype=np.float64),
        angles=angles,
        reps=reps,
        prescription=prescription,
        comparison=compare(reps, prescription),
        meta=meta,
    )


def _npz(path: Path) -> dict[str, np.ndarray]:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def load_run(run_dir: str | Path) -> dict[str, Any]:
    """A tracking run's outputs.

    Returns:
        ``{"joints" (T, 10, 3), "theta" (T, D) or None, "dof_names", "metrics" (dict),
        "sequence_path" (Path or None), "video" (Path or None), "legs" (the legs' angles of
        ``legs.npz``, :mod:`eetorch.data.legs`, or None)}``. The sequence comes from
        the run's resolved config: ``.hydra/config.yaml`` (a ``python -m eetorch.run`` run) or
        ``config.yaml`` (written by ``python -m eetorch.exercise`` beside the runs it tracks);
        a run of ``video=`` has its video and no sequence (nor ground truth); a run of the
        embedded default sequence, the directory it was tracked from (``metrics.json``'s
        ``sequence_path``).
    """
    run_dir = Path(run_dir)
    poses = run_dir / "poses.npz"
    if not poses.is_file():
        raise FileNotFoundError(f"{run_dir}: no poses.npz (is this a tracking run directory?)")
    p = _npz(poses)
    joints = to_standard(p["joints3d"], p["joint_names"])
    theta = dof = None
    if (run_dir / "angles.npz").is_file():
        a = _npz(run_dir / "angles.npz")
        theta, dof = a["theta"], [str(n) for n in a["dof_names"]]
    metrics = {}
    if (run_dir / "metrics.json").is_file():
        metrics = json.loads((run_dir / "metrics.json").read_text(encoding="utf-8"))
    seq_path = video = None
    cfg_file = run_dir / ".hydra" / "config.yaml"
    if not cfg_file.is_file():
        cfg_file = run_dir / "config.yaml"
    if cfg_file.is_file():
        import yaml

        cfg = yaml.safe_load(cfg_file.read_text(encoding="utf-8")) or {}
        seq = cfg.get("sequence") or {}
        if cfg.get("video"):  # a user's video: no sequence directory behind it (and no truth)
            video = Path(str(cfg["video"])).expanduser()
        elif seq.get("path"):
            seq_path = Path(seq["path"]).expanduser()
        elif "sequence" in cfg:  # the embedded default sequence, where the run found it
            if metrics.get("sequence_path"):
                seq_path = Path(str(metrics["sequence_path"]))
            else:
                log.warning(
                    "%s: the run tracked the embedded default sequence and does not say where "
                    "it lay (metrics.json: sequence_path): analysed without its ground truth",
                    run_dir,
                )
    return {
        "joints": joints,
        "theta": theta,
        "dof_names": dof,
        "metrics": metrics,
        "sequence_path": seq_path,
        "video": video,
        # the image's reading, not the rays' (docs/exercise.md, *The knee on its ray*)
        "legs": read_leg_angles(run_dir / LEGS_FILE),
    }


def load_truth(seq, num_frames: int | None = None) -> dict[str, Any] | None:
    """The sequence's ground truth (joints, and the model's angles when the sequence has them).

    Args:
        seq: a loaded :class:`eetorch.data.Sequence`.
        num_frames: keep the first frames only.
    """
    if seq.gt_joints is None:
        return None
    T = num_frames or seq.num_frames
    theta = dof = None
    if (seq.path / "angles.npz").is_file():
        a = seq.load_npz("angles.npz")
        if "theta" in a and "dof_names" in a:
            theta, dof = a["theta"][:T], [str(n) for n in a["dof_names"]]
    return {"joints": seq.gt_joints[:T], "theta": theta, "dof_names": dof}


def match_truth(est: Session, truth: Session) -> dict[str, Any]:
    """Pair each true repetition (and side) with the tracked one nearest in time.

    A true repetition is matched when a tracked one of the same side peaks within its
    onset-to-return window; the errors are tracked minus true (degrees).

    Returns:
        ``{"count", "true_count", "count_error", "rows": [{repetition, side, true_rom,
        est_repetition, rom, rom_error, true_peak, peak, peak_error, matched}],
        "unmatched", "rom_abs_error_mean",
        "rom_abs_error_max", "peak_abs_error_mean"}``.
    """

    def units(s: Session):
        out = []
        for r in s.reps.repetitions:
            if r.sides:
                for side, v in r.sides.items():
                    out.append((r, side, v["rom"], v["peak_angle"]))
            else:
                out.append((r, r.side, r.rom, abs(r.peak_angle)))
        return out

    est_units = units(est)
    rows = []
    used: set[int] = set()
    for r, side, rom, peak in units(truth):
        best, best_d = None, None
        for i, (er, es, _, _) in enumerate(est_units):
            if i in used or es != side or not (r.start <= er.peak <= r.end):
                continue
            d = abs(er.peak - r.peak)
            if best_d is None or d < best_d:
                best, best_d = i, d
        row = {"repetition": r.index, "side": side, "true_rom": rom, "true_peak": peak}
        if best is None:
            row.update(
                est_repetition=None,
                rom=None,
                rom_error=None,
                peak=None,
                peak_error=None,
                matched=False,
            )
        else:
            used.add(best)
            er, _, erom, epeak = est_units[best]
            row.update(
                est_repetition=er.index,
                rom=erom,
                rom_error=erom - rom,
                peak=epeak,
                peak_error=epeak - peak,
                matched=True,
            )
        rows.append(row)
    errs = [abs(r["rom_error"]) for r in rows if r["matched"]]
    perr = [abs(r["peak_error"]) for r in rows if r["matched"]]
    return {
        "count": est.reps.count,
        "true_count": truth.reps.count,
        "count_error": est.reps.count - truth.reps.count,
        "rows": rows,
        "unmatched": sum(not r["matched"] for r in rows),
        "rom_abs_error_mean": float(np.mean(errs)) if errs else None,
        "rom_abs_error_max": float(np.max(errs)) if errs else None,
        "peak_abs_error_mean": float(np.mean(perr)) if perr else None,
    }


__all__ = ["Session", "analyse", "load_run", "load_truth", "match_truth", "to_standard"]
