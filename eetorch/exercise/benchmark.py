"""The exercise layer on the benchmark suite: ``python -m eetorch.exercise.benchmark SUITE [--runs DIR]``.

For every exercise sequence of a synthetic suite (``python -m eetorch.synth out=SUITE``) it
analyses the ground-truth poses (``joints3d.npz`` and ``angles.npz``) and checks the count
against the generator's own repetition count (:mod:`eetorch.synth.motions`, ``synth.json``);
with ``--runs DIR`` it also reads ``DIR/<exercise>/summary.json`` of tracked sessions
(``python -m eetorch.exercise sequence.path=SUITE/<exercise>_320x240 exercise=<exercise>
hydra.run.dir=DIR/<exercise>``) and tabulates count and range-of-motion errors against the
truth. Prints Markdown tables (the ones in ``docs/exercise.md``). A sequence that is not an
exercise (the suite's BVH clip) is skipped with one log line.

On the captured-exercise suite (``python -m eetorch.synth --config-name synth_exercises``,
``suite.json`` with the truth of each session) it scores every session against that truth:
the counter on the captured joints (method ``counter``, input ``capture``), and with ``--runs
DIR`` the runs in ``DIR/<split>/<name>/``: eetorch's (``sequence/`` a known-start sequence,
``video/`` its plain video; method ``eetorch``) and MediaPipe Pose alone's (``mediapipe/``,
placed with the sequence's camera as ``experiments/mediapipe_baseline.py`` does; method
``mediapipe``), all through the same analysis. ``--track`` makes the runs that are missing
(``python -m eetorch.exercise``, its log in ``command.log``; ``--video`` the videos' too);
``--split test`` keeps one split. Writes ``DIR/benchmark.json`` (``{"suite", "sessions":
[{"name", "path", "split", "exercise", "input", "method", "unit", "count_true", "count",
"sides": [{"rep", "side", "rom_true", "rom", "peak_true", "peak"}, ...]}, ...]}``) and prints
the tables: per exercise the counts exact, the repetition-sides within 10 deg (5 cm), the
errors, and eetorch's range-of-motion error over MediaPipe's. Bad input (a suite that does not
exist or holds no exercise sequence, a malformed ``synth.json``, ``sequence.json`` or
``summary.json``) is one line ``eetorch.exercise.benchmark: error: ...`` and exit status 2
(:mod:`eetorch.cli`; ``--verbose``: the traceback).
"""

from __future__ import annotations

import argparse
import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.catalogue import Exercise, get_exercise
from eetorch.cli import existing_dir, run_command
from eetorch.errors import InputError
from eetorch.exercise.analysis import analyse, load_truth

log = logging.getLogger("eetorch.exercise.benchmark")


def true_count(info: dict, path: Path | str = "synth.json") -> int:
    """The generator's repetition count of a sequence (``synth.json``'s ``repetitions``,
    written by :func:`eetorch.synth.suite.render_sequence`; the benchmark never imports the
    renderer)."""
    n = info.get("repetitions")
    if not isinstance(n, int) or isinstance(n, bool) or n < 0:
        raise InputError(
            f"{path}: 'repetitions' missing or not a count (a suite rendered before "
            "2026-12-25: render it again with python -m eetorch.synth)"
        )
    return n


def _json_object(path: Path) -> dict[str, Any]:
    """A JSON file holding an object; :class:`~eetorch.errors.InputError` naming it otherwise."""
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise InputError(f"{path}: cannot be read as JSON ({err})") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: must hold a JSON object, got {type(d).__name__}")
    return d


def exercise_sequences(suite: Path) -> list[tuple[Path, dict[str, Any]]]:
    """The exercise sequences of a suite at 320x240 with their ``synth.json``.

    Every other sequence (the BVH clip, one not written by :mod:`eetorch.synth`) is skipped
    with one log line.

    Raises:
        InputError: ``suite`` is not a directory, a ``synth.json`` is malformed, or the suite
            has no exercise sequence.
    """
    from eetorch.catalogue import CATALOGUE

    existing_dir(suite, "a synthetic suite: python -m eetorch.synth out=SUITE")
    found, skipped = [], 0
    for d in sorted(p for p in suite.glob("*_320x240") if p.is_dir()):
        info = _json_object(d / "synth.json") if (d / "synth.json").is_file() else None
        why = None
        if info is None:
            why = "no synth.json (not rendered by python -m eetorch.synth)"
        elif info.get("motion") not in CATALOGUE:
            why = f"not an exercise (synth.json motion: {json.dumps(info.get('motion'))})"
        if why:
            log.info("skipping %s: %s", d, why)
            skipped += 1
        else:
            found.append((d, info))
    if not found:
        others = f" ({skipped} other sequences skipped)" if skipped else ""
        raise InputError(
            f"{suite}: no exercise sequence *_320x240{others}; a suite is rendered by "
            "python -m eetorch.synth out=SUITE"
        )
    return found


def ground_truth_rows(suite: Path) -> list[dict]:
    """Per exercise sequence of ``suite``: the analysis of its ground truth (see the module)."""
    from eetorch.data import load_sequence

    rows = []
    for d, info in exercise_sequences(suite):
        name = info["motion"]
        seq = load_sequence(d)
        gt = load_truth(seq)
        seq.close()
        if gt is None:
            raise InputError(f"{d}: no ground truth (joints3d.npz)")
        s = analyse(gt["joints"], seq.fps, name, None, gt["theta"], gt["dof_names"])
        roms = [x for v in s.reps.side_roms().values() for x in v]
        rows.append(
            {
                "exercise": name,
                "true": true_count(info, d / "synth.json"),
                "counted": s.reps.count,
                "carrier": ", ".join(s.exercise.carriers()),
                "peak": float(np.max([abs(r.peak_angle) for r in s.reps.repetitions]))
                if s.reps.count
                else float("nan"),
                "rom_mean": float(np.mean(roms)) if roms else float("nan"),
            }
        )
    return rows


def tracked_rows(runs: Path, names: list[str]) -> list[dict]:
    """Per exercise: its tracked session ``runs/<exercise>/summary.json``, where there is one."""
    existing_dir(runs, "--runs: tracked sessions, one per exercise")
    rows = []
    for name in names:
        f = runs / name / "summary.json"
        if not f.is_file():
            continue
        d = _json_object(f)
        if not isinstance(d.get("count"), int):
            raise InputError(f"{f}: no repetition count (is this an exercise summary.json?)")
        t = d.get("truth") or {}
        errs = [r["rom_error"] for r in t.get("rows", []) if r["matched"]]
        rows.append(
            {
                "exercise": name,
                "true": t.get("true_count"),
                "counted": d["count"],
                "unmatched": t.get("unmatched"),
                "judged": len(t.get("rows", [])),
                "rom_err_mean": t.get("rom_abs_error_mean"),
                "rom_err_max": t.get("rom_abs_error_max"),
                "within10": sum(abs(e) <= 10 for e in errs),
                "mpjpe": (d.get("meta", {}).get("tracking_metrics") or {}).get("mpjpe_mm"),
            }
        )
    return rows


# ----------------------------------------------------------------------------- captured suite

CAPTURED_GENERATOR = "synth-exercises-1"
"""``suite.json`` ``generator`` of the captured-exercise suite (``python -m eetorch.synth
--config-name synth_exercises``): its sessions carry their truth, counted from the capture."""


def captured_suite(suite: Path) -> dict[str, Any] | None:
    """The captured suite's ``suite.json``, or ``None`` for a suite of another kind."""
    f = suite / "suite.json"
    if not f.is_file():
        return None
    d = _json_object(f)
    if d.get("generator") != CAPTURED_GENERATOR:
        return None
    if not isinstance(d.get("sessions"), list):
        raise InputError(f"{f}: no sessions list")
    return d


def score_session(session: dict[str, Any], reps, method: str, input_: str) -> dict[str, Any]:
    """One row of ``benchmark.json``: a session's truth (``suite.json``) against measured
    repetitions (:class:`eetorch.exercise.repetitions.ExerciseRepetitions`).

    Each true repetition and side is matched to the measured repetition of that side (of
    ``"both"`` for a bilateral or single carrier) whose peak lies in the true repetition's
    window (``start_s`` to ``end_s``), the nearest in time to the true peak; each measured
    repetition is matched at most once. Unmatched: ``rom`` and ``peak`` are ``None``.
    """
    t = session["truth"]
    fps = float(session["fps"])
    measured = []  # (side, peak time, rom, peak)
    for r in reps.repetitions:
        if r.sides:
            for sd, v in r.sides.items():
                measured.append((sd, v["peak"] / fps, v["rom"], v["peak_angle"], r.index))
        else:
            measured.append((r.side, r.peak_time_s, r.rom, r.peak_angle, r.index))
    axial = get_exercise(session["exercise"]).mode == "axial"  # the counter's peak: the turn's size
    used: set[tuple[str, int]] = set()
    sides = []
    for tr in t["repetitions"]:
        for ts in tr["sides"]:
            peak_s = ts["peak_frame"] / fps
            cands = [m for m in measured if m[0] == ts["side"] and (m[0], m[4]) not in used
                     and tr["start_s"] <= m[1] <= tr["end_s"]]  # fmt: skip
            best = min(cands, key=lambda m: abs(m[1] - peak_s)) if cands else None
            if best is not None:
                used.add((best[0], best[4]))
            sides.append(
                {
                    "rep": tr["rep"],
                    "side": ts["side"],
                    "rom_true": ts["rom"],
                    "rom": None if best is None else float(best[2]),
                    "peak_true": abs(ts["peak"]) if axial else ts["peak"],
                    "peak": None if best is None else float(best[3]),
                }
            )
    return {
        "name": session["name"],
        "path": session["path"],
        "split": session["split"],
        "exercise": session["exercise"],
        "input": input_,
        "method": method,
        "unit": session["unit"],
        "count_true": int(t["count"]),
        "count": int(reps.count),
        "sides": sides,
    }


def session_exercise(session: dict[str, Any]) -> Exercise:
    """The catalogue entry of a captured suite's session, its counted side (``"side"``, a
    one-sided exercise's segment label) applied."""
    return get_exercise(session["exercise"], side=session.get("side"))


def captured_truth_rows(suite: Path, info: dict[str, Any]) -> list[dict[str, Any]]:
    """The counter under test on every session's captured joints (``joints3d.npz``, and the
    capture's legs, ``legs.npz``, where the suite has them): method ``counter``, input
    ``capture`` (what the counter finds with perfect poses)."""
    from eetorch.data import load_sequence
    from eetorch.data.legs import LEGS_FILE, read_leg_angles

    rows = []
    for s in info["sessions"]:
        seq = load_sequence(suite / s["path"])
        gt = load_truth(seq)
        seq.close()
        if gt is None:
            raise InputError(f"{suite / s['path']}: no ground truth (joints3d.npz)")
        legs = read_leg_angles(suite / s["path"] / LEGS_FILE, captured=True)
        a = analyse(gt["joints"], seq.fps, session_exercise(s), legs=legs)
        rows.append(score_session(s, a.reps, "counter", "capture"))
    return rows


def summary_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: per split, method and input, then per exercise: sessions, counts exact, off
    by more than one, repetition-sides matched, within 10 deg (5 cm), mean absolute range of
    motion error, median absolute peak error."""
    out = [
        "| split | exercise | method | input | sessions | counts exact | off by >1 | "
        "rep-sides matched | ROM within 10 deg / 5 cm | ROM MAE | median peak error |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    keys = sorted({(r["split"], r["method"], r["input"]) for r in rows})
    for split, method, inp in keys:
        sel = [r for r in rows if (r["split"], r["method"], r["input"]) == (split, method, inp)]
        groups = [("all", sel)] + [
            (e, [r for r in sel if r["exercise"] == e])
            for e in sorted({r["exercise"] for r in sel})
        ]
        for name, g in groups:
            sides = [x for r in g for x in r["sides"]]
            tol = {r["name"]: (5.0 if r["unit"] == "cm" else 10.0) for r in g}
            m = [(x, r) for r in g for x in r["sides"] if x["rom"] is not None]
            err = [abs(x["rom"] - x["rom_true"]) for x, _ in m]
            within = sum(abs(x["rom"] - x["rom_true"]) <= tol[r["name"]] for x, r in m)
            perr = [abs(x["peak"] - x["peak_true"]) for x, _ in m]
            exact = sum(r["count"] == r["count_true"] for r in g)
            far = sum(abs(r["count"] - r["count_true"]) > 1 for r in g)
            out.append(
                f"| {split} | {name} | {method} | {inp} | {len(g)} | {exact} of {len(g)} | {far} | "
                f"{len(m)} of {len(sides)} | {within} of {len(sides)} | "
                f"{_f(float(np.mean(err)) if err else None)} | "
                f"{_f(float(np.median(perr)) if perr else None)} |"
            )
    return out


def _captured(a: argparse.Namespace, suite: Path, info: dict[str, Any]) -> int:
    if (a.track or a.video) and not a.runs:
        raise InputError("--track and --video need --runs DIR (where the runs go)")
    if a.split:
        splits = {s["split"] for s in info["sessions"]}
        if a.split not in splits:
            raise InputError(
                f"--split {a.split}: the suite's splits are {', '.join(sorted(splits))}"
            )
        info = {**info, "sessions": [s for s in info["sessions"] if s["split"] == a.split]}
    if a.exercise:
        known = {s["exercise"] for s in info["sessions"]}
        if unknown := sorted(set(a.exercise) - known):
            raise InputError(
                f"--exercise {', '.join(unknown)}: the suite's exercises are {', '.join(sorted(known))}"
            )
        info = {**info, "sessions": [s for s in info["sessions"] if s["exercise"] in a.exercise]}
    if a.set and not a.track:
        raise InputError("--set is an override of the tracking: it needs --track")
    rows = captured_truth_rows(suite, info)
    if a.runs:
        runs = Path(a.runs)
        runs.mkdir(parents=True, exist_ok=True)
        rows += tracked_captured_rows(
            suite, info, runs, track=a.track, video=a.video, overrides=tuple(a.set or ())
        )
        rows += mediapipe_captured_rows(suite, info, runs, track=a.track)
        (runs / "benchmark.json").write_text(
            json.dumps({"suite": str(suite), "sessions": rows}, indent=2) + "\n", encoding="utf-8"
        )
    for line in summary_table(rows):
        print(line)
    print()
    for line in ratio_table(rows):
        print(line)
    return 0


def _rom_mae(rows: list[dict[str, Any]]) -> float | None:
    err = [abs(x["rom"] - x["rom_true"]) for r in rows for x in r["sides"] if x["rom"] is not None]
    return float(np.mean(err)) if err else None


def ratio_table(rows: list[dict[str, Any]]) -> list[str]:
    """Markdown: per split, input and exercise, eetorch's mean absolute range-of-motion error
    against MediaPipe alone's (``mediapipe``, placed with the sequence's camera) and their
    ratio (the target: at most 0.8)."""
    out = ["| split | exercise | input | eetorch ROM MAE | MediaPipe ROM MAE | ratio |",
           "|---|---|---|---|---|---|"]  # fmt: skip
    for split in sorted({r["split"] for r in rows}):
        mp = [r for r in rows if r["split"] == split and r["method"] == "mediapipe"]
        for inp in sorted({r["input"] for r in rows if r["method"] == "eetorch"}):
            ee = [
                r for r in rows if (r["split"], r["method"], r["input"]) == (split, "eetorch", inp)
            ]
            names = ["all"] + sorted({r["exercise"] for r in ee})
            for name in names:
                g = [r for r in ee if name in ("all", r["exercise"])]
                m = [r for r in mp if name in ("all", r["exercise"])]
                a, b = _rom_mae(g), _rom_mae(m)
                ratio = a / b if a is not None and b else None
                out.append(f"| {split} | {name} | {inp} | {_f(a)} | {_f(b)} | {_f(ratio, 2)} |")
    return out


def _track_session(
    seq: Path, session: dict[str, Any], inp: str, out: Path, overrides: tuple[str, ...] = ()
) -> None:
    """``python -m eetorch.exercise`` on one session into ``out`` (its poses in
    ``out/tracking``, the command's output in ``out/command.log``), with Hydra ``overrides``
    (a lever measured on the suite) after the benchmark's own."""
    import subprocess
    import sys

    src = [f"sequence.path={seq}"]
    if inp == "video":
        if not session.get("video"):
            raise InputError(f"{seq}: no video.mp4 (render the suite with video=true)")
        src = [f"video={seq / session['video']}"]
    if session.get("side"):  # a one-sided exercise's counted side (the suite's segment label)
        src.append(f"detection.side={session['side']}")
    cmd = [sys.executable, "-m", "eetorch.exercise", *src, f"exercise={session['exercise']}",
           "truth=false", "outputs.progress=false", "report.stills=0", f"hydra.run.dir={out}",
           *overrides]  # fmt: skip
    log.info("tracking %s (%s)", session["path"], inp)
    r = subprocess.run(cmd, capture_output=True, text=True)
    out.mkdir(parents=True, exist_ok=True)
    (out / "command.log").write_text(" ".join(cmd) + "\n" + r.stdout + r.stderr, encoding="utf-8")
    if r.returncode != 0:
        tail = (r.stderr.strip().splitlines() or ["?"])[-1]
        raise InputError(
            f"{session['path']} ({inp}): tracking failed: {tail} (see {out / 'command.log'})"
        )


def tracked_captured_rows(
    suite: Path,
    info: dict[str, Any],
    runs: Path,
    *,
    track: bool,
    video: bool,
    overrides: tuple[str, ...] = (),
) -> list[dict[str, Any]]:
    """Rows of the sessions tracked into ``runs/<split>/<name>/<input>/`` (method ``eetorch``):
    with ``track``, those without a run yet are tracked first (``python -m eetorch.exercise``,
    a known-start sequence, or with ``video`` its plain video too; with the Hydra
    ``overrides`` given)."""
    from eetorch.exercise.analysis import load_run

    rows = []
    inputs = ["sequence"] + (["video"] if video else [])
    for s in info["sessions"]:
        for inp in inputs:
            out = runs / s["path"] / inp
            run = out / "tracking"
            if not (run / "poses.npz").is_file() and track:
                _track_session((suite / s["path"]).resolve(), s, inp, out, overrides)
            if not (run / "poses.npz").is_file():
                continue
            d = load_run(run)
            a = analyse(d["joints"], float(s["fps"]), session_exercise(s), None, d["theta"],
                        d["dof_names"], legs=d["legs"])  # fmt: skip
            rows.append(score_session(s, a.reps, "eetorch", inp))
    return rows


def mediapipe_run(seq_dir: Path, out: Path) -> None:
    """MediaPipe Pose alone on a sequence, as ``experiments/mediapipe_baseline.py`` places it
    (its defaults): the world landmarks placed per frame onto its own 2-D landmarks with the
    sequence's camera, one scale from frame 0's known pelvis depth
    (:func:`eetorch.detect.mediapipe.world_from_mediapipe`), frame 0 the known initial pose;
    written as a run (``out/poses.npz``, ``out/metrics.json``)."""
    import time

    from eetorch.data import load_sequence, write_results
    from eetorch.data.legs import LEGS_FILE, write_legs
    from eetorch.detect.mediapipe import leg_pixels, leg_points
    from eetorch.detect.sequence import sequence_keypoints
    from eetorch.joints import STANDARD_JOINTS
    from eetorch.metrics import tracking_metrics

    seq = load_sequence(seq_dir)
    try:
        kp = sequence_keypoints(seq, model_complexity=1)
        t0 = time.perf_counter()
        pl = kp.placed(seq.camera, seq.initial_joints)
        spf = kp.seconds_per_frame + (time.perf_counter() - t0) / len(seq)
        est = pl.joints3d.copy()
        est[0] = seq.initial_joints  # the contract: frame 0 is the known initial pose
        m = tracking_metrics(est, seq.gt_joints, seq.camera, sequence=seq.name, space="mediapipe",
                             particles=0, seed=0, seconds_per_frame=spf)  # fmt: skip
        m["detected_frames"] = int(kp.detected.sum())
        write_results(out, est, STANDARD_JOINTS, m)
        pts, seen = leg_points(kp.landmarks_world, kp.visibility)
        write_legs(out / LEGS_FILE, pts, seen, leg_pixels(kp.landmarks_px), camera=seq.camera)
    finally:
        seq.close()


def mediapipe_captured_rows(
    suite: Path, info: dict[str, Any], runs: Path, *, track: bool
) -> list[dict[str, Any]]:
    """Rows of MediaPipe alone (method ``mediapipe``, input ``sequence``: the sequence's camera)
    from ``runs/<split>/<name>/mediapipe/``, through the same analysis as eetorch's (the
    standard joints, no model angles); with ``track``, made where missing (:func:`mediapipe_run`)."""
    from eetorch.exercise.analysis import load_run

    rows = []
    for s in info["sessions"]:
        run = runs / s["path"] / "mediapipe"
        if not (run / "poses.npz").is_file() and track:
            log.info("MediaPipe alone on %s", s["path"])
            mediapipe_run((suite / s["path"]).resolve(), run)
        if not (run / "poses.npz").is_file():
            continue
        d = load_run(run)
        a = analyse(d["joints"], float(s["fps"]), session_exercise(s), legs=d["legs"])
        rows.append(score_session(s, a.reps, "mediapipe", "sequence"))
    return rows


def _f(v, nd=1):
    return "n/a" if v is None or (isinstance(v, float) and not np.isfinite(v)) else f"{v:.{nd}f}"


def _tables(a: argparse.Namespace) -> int:
    info = captured_suite(Path(a.suite))
    if info is not None:
        return _captured(a, Path(a.suite), info)
    gt = ground_truth_rows(Path(a.suite))
    tr = tracked_rows(Path(a.runs), [r["exercise"] for r in gt]) if a.runs else None
    print("| exercise | carrier | true reps | counted | max peak (deg) | mean ROM (deg) |")
    print("|---|---|---|---|---|---|")
    for r in gt:
        print(
            f"| {r['exercise']} | {r['carrier']} | {r['true']} | {r['counted']} | "
            f"{_f(r['peak'])} | {_f(r['rom_mean'])} |"
        )
    if tr is not None:
        print()
        print(
            "| exercise | true reps | counted | true reps unmatched (of sides) | ROM error mean | "
            "ROM error max | within 10 deg | MPJPE (mm) |"
        )
        print("|---|---|---|---|---|---|---|---|")
        for r in tr:
            print(
                f"| {r['exercise']} | {r['true']} | {r['counted']} | {r['unmatched']} of "
                f"{r['judged']} | {_f(r['rom_err_mean'])} | {_f(r['rom_err_max'])} | "
                f"{r['within10']} of {r['judged']} | {_f(r['mpjpe'], 0)} |"
            )
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m eetorch.exercise.benchmark SUITE [--runs DIR] [--track] [--video] [--split S]
    [--exercise E ...] [--set KEY=VALUE ...] [--verbose]``; the exit status."""
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    ap = argparse.ArgumentParser(prog="python -m eetorch.exercise.benchmark")
    ap.add_argument("suite", help="a synthetic suite directory (python -m eetorch.synth)")
    ap.add_argument("--runs", default=None, help="directory of tracked sessions, one per exercise")
    ap.add_argument(
        "--track", action="store_true",
        help="captured suite: track the sessions that have no run in --runs yet",
    )  # fmt: skip
    ap.add_argument(
        "--video", action="store_true", help="captured suite: also track the plain videos"
    )
    ap.add_argument(
        "--split", default=None, help="captured suite: only the sessions of this split (dev, test)"
    )
    ap.add_argument(
        "--exercise", action="append", default=None,
        help="captured suite: only the sessions of this exercise (repeatable)",
    )  # fmt: skip
    ap.add_argument(
        "--set", action="append", default=None, metavar="KEY=VALUE",
        help="captured suite, with --track: a Hydra override of the tracking command (repeatable; "
        "a lever measured on the suite, into a --runs directory of its own)",
    )  # fmt: skip
    return run_command("eetorch.exercise.benchmark", ap, _tables, argv)


if __name__ == "__main__":
    raise SystemExit(main())
