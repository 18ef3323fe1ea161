"""Live feedback: a streaming tracker with clinical angles and a repetition count per frame.

:class:`LiveSession` is the streaming API: construct it with the tracking configuration
(the dicts of ``conf/run.yaml``), the camera, the known initial pose and the exercise, then
:meth:`LiveSession.push` one RGB frame at a time; each call returns a :class:`LiveFrame`
(pose, clinical angles, carrier angle, repetition count, timings). Memory is constant: the
particle filter keeps only its particles, the counter (:class:`ExerciseCounter`) only a
short moving-average buffer and two running extremes; nothing grows with the number of
frames. It is built from the tracker's pieces (:class:`eetorch.inference.smc.PoseModel`,
:func:`eetorch.inference.smc.train_first_frame`, :class:`eetorch.filter.smc.ParticleFilter`), as
:func:`eetorch.inference.smc.track` uses them; the optional keypoint term is not used here (its
detections are computed per sequence).

``python -m eetorch.live source=0|video.mp4|null`` (:func:`run_live`, ``conf/exercise_live.yaml``)
shows the overlay (current angle, target, count) in a window when OpenCV has a GUI and a
display is available, otherwise records it to ``live.mp4``; ``benchmark=true`` first runs
plain :func:`eetorch.inference.smc.track` and the live loop alternately on the same frames
(``rounds`` times) and reports both frame rates.

Shapes: ``D`` joint angles, ``(H, W, 3)`` uint8 RGB frames.
"""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eetorch.exercise.angles import ANGLE_NAMES, clinical_angles
from eetorch.exercise.catalogue import Exercise, get_exercise
from eetorch.exercise.prescription import Prescription, default_prescription
from eetorch.exercise.repetitions import ExerciseCounter

log = logging.getLogger("eetorch.live")


@dataclass
class LiveFrame:
    """What :meth:`LiveSession.push` returns for one frame.

    Attributes:
        t: frame index (0 is the initial pose).
        joints: estimated standard joints ``(10, 3)``, world frame.
        theta: estimated joint angles ``(D,)`` (radians).
        angles: the clinical angles of this frame ``{name: degrees}``.
        carrier: the exercise's current carrier angle (mean of the sides for bilateral
            exercises, the absolute turn for axial ones).
        count: repetitions completed so far.
        new_repetition: this frame completed a repetition.
        last_peak: peak angle of the last completed repetition, or ``None``.
        target: the prescription's target angle.
        track_s: seconds spent tracking this frame (features and filter step).
        analysis_s: seconds for the pose, the clinical angles and the counter.
    """

    t: int
    joints: np.ndarray
    theta: np.ndarray
    angles: dict[str, float]
    carrier: float
    count: int
    new_repetition: bool
    last_peak: float | None
    target: float
    track_s: float
    analysis_s: float


class LiveSession:
    """Streaming tracking and exercise feedback (see the module docstring).

    Args:
        cfg: tracking configuration as plain dicts: ``space``, ``body``, ``likelihood``,
            ``filter``, ``ik``, ``particles``, ``seed``, ``dtype``, ``device``.
        camera: the camera (:class:`eetorch.camera.Camera`).
        initial_joints: the known pose of the first frame ``(10, 3)``.
        exercise: catalogue name or entry.
        fps: the frame rate (for the counter's smoothing window).
        background: the empty scene ``(H, W, 3)`` uint8, or ``None``.
        prescription: the target (default: the catalogue's).

    Example:
        >>> live = LiveSession(cfg, seq.camera, seq.initial_joints, "shoulder_abduction", 25.0)
        >>> for frame in frames:
        ...     out = live.push(frame)
        >>> out.count
    """

    def __init__(
        self,
        cfg: Mapping[str, Any],
        camera,
        initial_joints: np.ndarray,
        exercise: str | Exercise,
        fps: float,
        background: np.ndarray | None = None,
        prescription: Prescription | None = None,
    ):
        from eetorch.ik import IKConfig
        from eetorch.inference.smc import FilterConfig, Tracker
        from eetorch.likelihood import LikelihoodConfig
        from eetorch.pipeline import build_space, build_subject

        self.exercise = get_exercise(exercise) if isinstance(exercise, str) else exercise
        self.prescription = prescription or default_prescription(self.exercise.name)
        self.fps = float(fps)
        self.body, self.theta0, _ = build_subject(cfg, initial_joints)
        self.space = build_space(dict(cfg["space"]), self.body, IKConfig(**dict(cfg["ik"])))
        self.camera = camera.to(device=self.body.device, dtype=self.body.dtype)
        self.num_particles = int(cfg["particles"])
        self.seed = int(cfg.get("seed", 0))
        self.tracker = Tracker(
            self.space,
            self.body,
            self.camera,
            self.theta0,
            background,
            LikelihoodConfig(**dict(cfg["likelihood"])),
            self.num_particles,
            FilterConfig(**dict(cfg["filter"])),
            self.seed,
        )
        self.t = 0
        self.counter = ExerciseCounter(self.exercise, self.fps)
        self.dof_names = list(self.body.dof_names)

    @torch.no_grad()
    def push(self, frame: np.ndarray) -> LiveFrame:
        """Track one frame (the first trains the appearance model at the initial pose)."""
        start = time.perf_counter()
        if self.t == 0:
            theta = self.tracker.start(frame)
        else:
            theta = self.tracker.step(frame).theta
        t_track = time.perf_counter()
        joints = self.body.points(theta)[:, self.body.standard_index].double().cpu().numpy()
        th = theta.double().cpu().numpy()
        a = clinical_angles(joints, th, self.dof_names)
        angles = {k: float(a[k][0]) for k in ANGLE_NAMES}
        new = self.counter.update(angles)
        sig = self.counter.signal(angles)
        carrier = float(np.nanmean(list(sig.values()))) if sig else float("nan")
        t_end = time.perf_counter()
        out = LiveFrame(
            t=self.t,
            joints=joints[0],
            theta=th[0],
            angles=angles,
            carrier=carrier,
            count=self.counter.count,
            new_repetition=bool(new),
            last_peak=self.counter.last_peak,
            target=self.prescription.target_angle,
            track_s=t_track - start,
            analysis_s=t_end - t_track,
        )
        self.t += 1
        return out


def draw_feedback(
    frame: np.ndarray, out: LiveFrame, camera, exercise: Exercise, prescribed: int | None = None
) -> np.ndarray:
    """The overlay: the estimated skeleton, the current angle against the target, the count.

    Args:
        frame: RGB ``(H, W, 3)`` uint8 (not modified).
        out: this frame's :class:`LiveFrame`.
        camera: the sequence camera.
        exercise: the exercise (its name is shown).
        prescribed: the prescribed repetitions (shown as ``count / prescribed``).

    Returns:
        The annotated RGB image.
    """
    import cv2

    img = np.ascontiguousarray(frame).copy()
    uv = camera.project(torch.as_tensor(out.joints[None], dtype=camera.K.dtype)).numpy()[0]
    from eetorch.viz import draw_skeleton

    draw_skeleton(img, uv, (0, 255, 0))
    H, W = img.shape[:2]
    s = max(0.35, W / 800)
    th = 1
    ang = "--" if not np.isfinite(out.carrier) else f"{out.carrier:.0f}"
    reps = f"{out.count}" + (f"/{prescribed}" if prescribed else "")
    cv2.rectangle(img, (0, 0), (W, int(34 * s / 0.4)), (0, 0, 0), -1)
    cv2.putText(
        img,
        exercise.name.replace("_", " "),
        (4, int(12 * s / 0.4)),
        cv2.FONT_HERSHEY_SIMPLEX,
        s,
        (255, 255, 255),
        th,
        cv2.LINE_AA,
    )
    cv2.putText(
        img,
        f"angle {ang} / target {out.target:.0f}   reps {reps}",
        (4, int(28 * s / 0.4)),
        cv2.FONT_HERSHEY_SIMPLEX,
        s,
        (255, 255, 0),
        th,
        cv2.LINE_AA,
    )
    # a bar: the current angle against the target
    if np.isfinite(out.carrier) and out.target > 0:
        frac = float(np.clip(out.carrier / out.target, 0.0, 1.2))
        x0, x1, y0, y1 = 4, W - 4, H - 12, H - 4
        cv2.rectangle(img, (x0, y0), (x1, y1), (80, 80, 80), -1)
        xm = x0 + int((x1 - x0) * min(frac, 1.0))
        col = (0, 200, 0) if frac >= 1.0 - 1e-9 else (255, 170, 0)
        cv2.rectangle(img, (x0, y0), (xm, y1), col, -1)
    if out.new_repetition:
        cv2.circle(img, (W - 14, int(20 * s / 0.4)), 8, (0, 255, 0), -1)
    return img


def _open_source(source, seq):
    """Frames from ``source``: ``None`` (the sequence's own frames), a camera index, a video."""
    import cv2

    if source is None or str(source) in ("", "null", "sequence"):
        return iter(seq.frames), seq.num_frames
    src = int(source) if str(source).isdigit() else str(Path(str(source)).expanduser())
    cap = cv2.VideoCapture(src)
    if not cap.isOpened():
        raise OSError(f"cannot open the video source {source!r}")
    W, H = seq.image_size
    n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) if not isinstance(src, int) else None

    def gen():
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    return
                if bgr.shape[1] != W or bgr.shape[0] != H:  # the calibration's pixel grid
                    bgr = cv2.resize(bgr, (W, H), interpolation=cv2.INTER_AREA)
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        finally:
            cap.release()

    return gen(), (n if n and n > 0 else None)


def _display_available() -> bool:
    import cv2

    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        return False
    try:  # opencv-python-headless has no GUI
        cv2.namedWindow("eetorch")
        return True
    except cv2.error:
        return False


def run_live(cfg: Mapping[str, Any], outdir: str | Path) -> dict[str, Any]:
    """The live command (see the module docstring); returns and writes ``live.json``.

    The frame rate reported is the processing rate of the streaming loop (tracking, pose,
    angles, counter and the overlay drawing; not the decoding of the source nor the video
    encoding, which are reported separately).
    """
    import json
    from itertools import islice

    import cv2

    from eetorch.data import load_sequence
    from eetorch.exercise.prescription import load_prescription
    from eetorch.pipeline import resolve_sequence_path

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    seq = load_sequence(resolve_sequence_path((cfg.get("sequence") or {}).get("path")))
    ex = get_exercise(str(cfg["exercise"]), **dict(cfg.get("detection") or {}))
    pres = load_prescription(cfg["prescription"]) if cfg.get("prescription") else None
    max_frames = cfg.get("max_frames") or (cfg.get("sequence") or {}).get("max_frames")
    report: dict[str, Any] = {
        "exercise": ex.name,
        "source": str(cfg.get("source")),
        "sequence": str(seq.path),
        "image_size": list(seq.image_size),
        "particles": int(cfg["particles"]),
        "space": cfg["space"]["name"],
        "torch_threads": torch.get_num_threads(),
    }
    if cfg.get("benchmark"):
        report["benchmark"] = _benchmark(cfg, seq, ex, pres, max_frames, int(cfg.get("rounds", 3)))

    live = LiveSession(cfg, seq.camera, seq.initial_joints, ex, seq.fps, seq.background, pres)
    frames, n = _open_source(cfg.get("source"), seq)
    if max_frames:
        frames = islice(frames, int(max_frames))
    show = cfg.get("display", "auto")
    show = _display_available() if show == "auto" else bool(show)
    record = cfg.get("record", "auto")
    record = (not show) if record == "auto" else bool(record)
    writer = None
    proc, track_s, enc = [], [], []
    out = None
    try:
        for frame in frames:
            t0 = time.perf_counter()
            out = live.push(frame)
            img = draw_feedback(frame, out, seq.camera, ex, live.prescription.repetitions)
            t1 = time.perf_counter()
            if out.t > 0:  # frame 0 trains the appearance model
                proc.append(t1 - t0)
                track_s.append(out.track_s)
            if show:
                cv2.imshow("eetorch", cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                if cv2.waitKey(1) & 0xFF in (27, ord("q")):
                    break
            if record:
                if writer is None:
                    h, w = img.shape[:2]
                    writer = cv2.VideoWriter(
                        str(outdir / "live.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), seq.fps, (w, h)
                    )
                writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
                enc.append(time.perf_counter() - t1)
    finally:
        if writer is not None:
            writer.release()
        if show:
            cv2.destroyAllWindows()
    frames_done = 0 if out is None else out.t + 1
    report.update(
        frames=frames_done,
        count=live.counter.count,
        live_fps=(1.0 / float(np.mean(proc))) if proc else None,
        live_fps_median=(1.0 / float(np.median(proc))) if proc else None,
        live_tracking_only_fps=(1.0 / float(np.mean(track_s))) if track_s else None,
        live_tracking_only_fps_median=(1.0 / float(np.median(track_s))) if track_s else None,
        load_average=list(os.getloadavg()),
        encode_ms_per_frame=1e3 * float(np.mean(enc)) if enc else None,
        recorded=str(outdir / "live.mp4") if record else None,
        displayed=bool(show),
    )
    (outdir / "live.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    log.info(
        "live: %d frames, %d repetitions, %s fps (tracking alone %s fps)",
        frames_done,
        report["count"],
        "n/a" if report["live_fps"] is None else f"{report['live_fps']:.1f}",
        "n/a"
        if report["live_tracking_only_fps"] is None
        else f"{report['live_tracking_only_fps']:.1f}",
    )
    return report


def _benchmark(cfg, seq, ex, pres, max_frames, rounds: int) -> dict[str, Any]:
    """Plain tracking and the live loop, alternately, ``rounds`` times on the same frames.

    Alternating in one process cancels most of a shared machine's drifting load. Each pass
    restarts from the first frame (its appearance training is not timed); the live pass
    times tracking, pose, angles, counter and overlay drawing (no display, no encoding).
    """
    from itertools import islice

    plain, live_t, live_track = [], [], []
    T = seq.num_frames if not max_frames else min(seq.num_frames, int(max_frames))
    for k in range(rounds):
        plain += list(_plain_tracking_seconds(cfg, seq, T))
        live = LiveSession(cfg, seq.camera, seq.initial_joints, ex, seq.fps, seq.background, pres)
        for frame in islice(iter(seq.frames), T):
            t0 = time.perf_counter()
            out = live.push(frame)
            draw_feedback(frame, out, seq.camera, ex, live.prescription.repetitions)
            if out.t > 0:
                live_t.append(time.perf_counter() - t0)
                live_track.append(out.track_s)
        log.info("benchmark round %d of %d done", k + 1, rounds)
    res = {
        "rounds": rounds,
        "frames_per_round": T - 1,
        "plain_fps_median": 1.0 / float(np.median(plain)),
        "plain_fps_mean": 1.0 / float(np.mean(plain)),
        "live_fps_median": 1.0 / float(np.median(live_t)),
        "live_fps_mean": 1.0 / float(np.mean(live_t)),
        "live_tracking_fps_median": 1.0 / float(np.median(live_track)),
        "live_overhead_ms_median": 1e3 * (float(np.median(live_t)) - float(np.median(live_track))),
    }
    log.info(
        "benchmark: plain tracking %.1f fps, live %.1f fps (medians over %d x %d frames)",
        res["plain_fps_median"],
        res["live_fps_median"],
        rounds,
        T - 1,
    )
    return res


def _plain_tracking_seconds(cfg: Mapping[str, Any], seq, T: int) -> np.ndarray:
    """Per-frame tracking seconds of :func:`eetorch.inference.smc.track` on the first ``T`` frames."""
    from itertools import islice

    from eetorch.ik import IKConfig
    from eetorch.inference.smc import FilterConfig, track
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.pipeline import build_space, build_subject

    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    space = build_space(dict(cfg["space"]), body, IKConfig(**dict(cfg["ik"])))
    res = track(
        islice(iter(seq.frames), T),
        T,
        space,
        body,
        seq.camera.to(device=body.device, dtype=body.dtype),
        theta0,
        seq.background,
        LikelihoodConfig(**dict(cfg["likelihood"])),
        int(cfg["particles"]),
        FilterConfig(**dict(cfg["filter"])),
        seed=int(cfg.get("seed", 0)),
    )
    secs = res.frame_seconds[1:]
    return secs[np.isfinite(secs)]


__all__ = ["LiveFrame", "LiveSession", "draw_feedback", "run_live"]
