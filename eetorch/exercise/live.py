"""Live feedback: the tracker on a camera or a video as it plays, with the exercise drawn on it.

Where a frame goes (``python -m eetorch.live``, :func:`run_live`):

1. **source**: :func:`_open_input` opens it (:func:`eetorch.session.stream.open_source`: a
   :class:`~eetorch.session.stream.CameraFeed` or a video's
   :class:`~eetorch.session.stream.FileFeed`; a sequence's frames); without a sequence
   :func:`_start` finds the camera and the start pose in the first frames
   (:func:`eetorch.session.video.find_start`).
2. **detector worker and engine**: :meth:`LiveSession.frames` runs the feed through
   :func:`eetorch.session.stream.run_stream`: the detector in its worker
   (:meth:`LiveSession.detector`, :func:`eetorch.session.stream.detector_worker`) detects frame
   ``t + 1`` while the engine (:func:`eetorch.session.stream.build_engine`) tracks frame ``t``
   on the causal keypoint evidence (:class:`eetorch.session.detector.KeypointStream`).
3. **analysis**: :meth:`LiveSession._analyse` turns the step into a :class:`LiveFrame`: the
   pose's clinical angles (:mod:`eetorch.angles`), the repetition counter
   (:class:`eetorch.exercise.repetitions.ExerciseCounter`), the reliability marks
   (:mod:`eetorch.exercise.reliability`) and where to stand (:mod:`eetorch.exercise.view`).
4. **per-frame sinks**: in :func:`_run_live`'s loop,
   :meth:`eetorch.exercise.screen.Screen.show` draws the overlay
   (:func:`eetorch.exercise.overlay.draw_feedback`), shows it in a window and/or records
   ``live.mp4`` (:class:`eetorch.data.encode.VideoWriter`).
5. **session sinks**, at the end of the source or on quitting (q, Esc, Ctrl-C, SIGTERM,
   SIGHUP): :meth:`LiveSession.finish` smooths the session (``smoother=sequence``:
   :func:`eetorch.session.build.run_smoother`, the root looking ahead,
   :meth:`~eetorch.session.detector.KeypointStream.look_ahead`) and writes the pose files
   (:func:`eetorch.session.sinks.write_poses`, as a run does) and the report
   (:func:`eetorch.exercise.report.write_report`); ``live.json``; the patient's record
   (:class:`eetorch.exercise.session_record.SessionSink`).

A run (``python -m eetorch.run``, :func:`eetorch.session.pipeline.run_tracking`) goes through
the same loop (steps 2 and 5's smoother and pose files), its detections replayed from its
cache; docs/architecture.md sets the two side by side.

``python -m eetorch.live`` (``conf/exercise_live.yaml``): ``source=0`` (a camera) or
``source=clip.mp4`` with nothing else finds the camera from ``camera.*``, the subject from
``subject.height`` and the start pose in the first frame (``init=auto``, as ``python -m
eetorch.run video=``); ``sequence.path=DIR`` instead takes a sequence's calibrated camera,
known start pose and plate (and its frames without ``source``). It shows the overlay in a
window where OpenCV has a GUI and a display exists, else records ``live.mp4``; quitting or the
end of the source writes ``live.json``, the report and the poses of the frames tracked so far.
The engine is ``engine=`` (default ``fit``, the online fit of ``conf/run.yaml``; ``smc`` the
particle filter); without a detector (``keypoints=none``, the paper's filter) there are no
reliability marks.

Shapes: ``T`` frames so far, ``D`` joint angles, ``(H, W, 3)`` uint8 RGB frames.
"""

from __future__ import annotations

import bisect
import json
import logging
import os
import time
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eetorch.angles import (
    ANGLE_NAMES,
    BODY_MEASURES,
    LEG_ANGLES,
    LEG_POINTS,
    THIGH_PERCENTILE,
    body_measures,
    clinical_angles,
    hip_flexion_image,
    thigh_ratios,
)
from eetorch.catalogue import MIN_SEEN_FRACTION, Exercise, counted_on, get_exercise
from eetorch.exercise.prescription import Prescription, default_prescription
from eetorch.exercise.reliability import frame_flags, unsure_angles
from eetorch.exercise.repetitions import ExerciseCounter
from eetorch.exercise.screen import Screen, display_settings
from eetorch.session.sinks import write_poses

log = logging.getLogger("eetorch.live")

__all__ = ["LiveFrame", "LiveSession", "run_live"]


@dataclass
class LiveFrame:
    """One tracked frame of :meth:`LiveSession.frames`.

    Attributes:
        t: the tracked frame's number (0 is the start pose).
        index: the source's frame number (a camera's frames dropped counted).
        joints: estimated standard joints ``(10, 3)``, world frame.
        theta: estimated joint angles ``(D,)`` (radians).
        angles: the clinical angles of this frame ``{name: degrees}``; left and right are
            the subject's own (a mirrored display does not change them).
        carrier: the exercise's current carrier angle (mean of the sides for bilateral
            exercises, the absolute turn for axial ones).
        count: repetitions completed so far; ``unsure_count`` of them unsure.
        new_repetition: this frame completed a repetition.
        last_peak, last_rom: the last completed repetition's peak angle and range of motion.
        target: the prescription's target angle.
        flags: the reliability flags (:func:`~eetorch.exercise.reliability.frame_flags`);
            ``unsure`` the carriers they make unsure; ``reliability`` whether there was a
            detector to judge by.
        dropped: source frames skipped before this one (a camera ahead of the loop).
        latency_s: from reading the frame to its pose.
        track_s, detect_s, wait_s: the engine's time, the detector's, and how long the loop
            waited for the detection; ``analysis_s``: pose, angles, counter and flags.
        image: the frame as tracked (not kept by the session).
        hint: advice on where to stand (:class:`eetorch.exercise.view.ViewMonitor`: the
            elbow or the raised arm bends towards the camera), or ``None``.
        clock_s, stands_s: the sit-to-stand's chair-stand clock (:mod:`eetorch.exercise.chair_stand`):
            seconds since the first stand began (``None`` before) and each counted stand's top
            on it.
    """

    t: int
    index: int
    joints: np.ndarray
    theta: np.ndarray
    angles: dict[str, float]
    carrier: float
    count: int
    unsure_count: int
    new_repetition: bool
    last_peak: float | None
    last_rom: float | None
    target: float
    flags: tuple[str, ...]
    unsure: tuple[str, ...]
    reliability: bool
    dropped: int
    latency_s: float
    track_s: float
    detect_s: float
    wait_s: float
    analysis_s: float
    image: np.ndarray | None = None
    hint: str | None = None
    clock_s: float | None = None
    stands_s: tuple[float, ...] = ()


class LiveSession:
    """Streaming tracking and exercise feedback (see the module docstring).

    Args:
        cfg: the configuration as plain dicts (``conf/exercise_live.yaml``: ``engine``,
            ``space``, ``body``, ``likelihood``, ``filter``, ``ik``, ``keypoints``,
            ``particles``, ``seed``, ``dtype``, ``device``, ``reliability``).
        camera: the camera (:class:`eetorch.camera.Camera`, float64 as loaded or found).
        initial_joints: the pose of the first frame ``(10, 3)`` (known or found).
        exercise: catalogue name or entry.
        fps: the source's frame rate (the counter's smoothing window).
        background: the empty scene ``(H, W, 3)`` uint8, or ``None``.
        prescription: the target (default: the catalogue's).
        known_start: ``initial_joints`` are a sequence's known first pose, not found by the
            detector: the default engine calibrates the detector on it, as ``python -m
            eetorch.run`` does on the same sequence.

    Example:
        >>> live = LiveSession(cfg, camera, joints0, "shoulder_abduction", 25.0)  # doctest: +SKIP
        >>> with live.detector("thread") as det:  # doctest: +SKIP
        ...     for out in live.frames(FileFeed(frames, 25.0), det):
        ...         print(out.t, out.carrier, out.count, out.flags)
        >>> live.finish(outdir)  # doctest: +SKIP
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
        known_start: bool = False,
    ):
        from eetorch.session.stream import build_engine, uses_detector

        self.cfg = cfg
        self.exercise = get_exercise(exercise) if isinstance(exercise, str) else exercise
        self.prescription = prescription or default_prescription(self.exercise.name)
        self.fps = float(fps)
        self.camera = camera
        self.initial_joints = np.asarray(initial_joints, dtype=np.float64)
        self.kcfg = dict(cfg.get("keypoints") or {})
        rel = dict(cfg.get("reliability") or {})
        self.min_confidence = float(rel.get("min_confidence", 0.5))
        self.max_unsure_fraction = float(rel.get("max_unsure_fraction", 0.1))
        self.keypoints = None
        if uses_detector(self.kcfg):
            from eetorch.session.detector import KeypointStream

            pelvis = dict((cfg.get("energy") or {}).get("pelvis") or {})
            hips = float(pelvis.get("weight", 0.0)) > 0  # only the hip-line term reads them
            self.keypoints = KeypointStream(self.kcfg, camera, initial_joints, hips=hips)
        term = None if self.keypoints is None else self.keypoints.term
        self.known_start = bool(known_start)
        self.engine, self.body = build_engine(
            cfg, camera, initial_joints, background, term, known_start
        )
        self.dof_names = list(self.body.dof_names)
        # a leg exercise counts on the legs and, where they are out of the picture, on its
        # fallback (the opposite arm's swing): both counters run, the one shown is
        # :attr:`counter` (by the share of frames whose legs were seen so far)
        self._counter = ExerciseCounter(self.exercise, self.fps)
        self._fallback = None
        if self.exercise.fallback is not None:
            fb, _ = counted_on(self.exercise, {})
            self._fallback = ExerciseCounter(fb, self.fps)
        self._leg_points: list[np.ndarray] = []  # the detector's legs, per frame (legs.npz)
        self._leg_seen: list[np.ndarray] = []
        self._leg_pixels: list[np.ndarray] = []
        # the thighs' lengths in trunk lengths so far, per side, sorted (their percentile)
        self._thigh_ratios: dict[str, list[float]] = {"l": [], "r": []}
        self._legs_in_view = 0  # frames whose leg carriers were both seen
        self._stand0: int | None = None  # whole-body exercises: the first stand's onset sample
        self._stands: list[float] = []  # ... and each stand's top, seconds from it
        from eetorch.exercise.view import ViewMonitor

        R = camera.R.detach().cpu().double().numpy()
        self.view = ViewMonitor(self.exercise, R, window=max(1, int(round(3 * self.fps))))
        # what the report needs, per frame (no images kept)
        self._joints: list[np.ndarray] = []
        self._theta: list[np.ndarray] = []
        self._reasons: list[str] = []
        self._unsure: list[bool] = []
        self.captured: list[float] = []
        self.timings: dict[str, list[float]] = {
            k: [] for k in ("latency_s", "track_s", "detect_s", "wait_s", "analysis_s")
        }
        self.dropped = 0
        self._since_rep = [0, 0]  # frames and unsure frames since the last repetition
        self.unsure_reps = 0

    def __len__(self) -> int:
        return len(self._joints)

    @property
    def counter(self) -> ExerciseCounter:
        """The repetition counter whose count is shown: the exercise's own, or for a leg
        exercise whose legs were seen in fewer than :data:`~eetorch.catalogue.MIN_SEEN_FRACTION`
        of the frames so far, its fallback's (the session's report decides the same way on
        the whole session, :func:`eetorch.catalogue.counted_on`)."""
        if self._fallback is None or not self._leg_seen:
            return self._counter
        seen = self._legs_in_view / len(self._leg_seen)
        return self._counter if seen >= MIN_SEEN_FRACTION else self._fallback

    def flush(self) -> None:
        """The end of the source: decide the repetitions the counters still hold back
        (:meth:`ExerciseCounter.flush`)."""
        for c in (self._counter, self._fallback):
            if c is not None:
                c.flush()

    def _count(self, angles: Mapping[str, float]) -> bool:
        """Feed one frame's angles to the counters; True when the one shown (:attr:`counter`)
        counted a repetition."""
        if self._fallback is None:
            return bool(self._counter.update(angles))
        self._legs_in_view += all(np.isfinite(angles.get(k, np.nan)) for k in LEG_ANGLES)
        fb_new = bool(self._fallback.update(angles))
        own_new = bool(self._counter.update(angles))
        return own_new if self.counter is self._counter else fb_new

    def _legs(self, detection) -> dict[str, float]:
        """Keep the detector's leg points of one frame for the session's end (NaN without a
        detection); a leg exercise's angles of the frame (:func:`eetorch.angles.hip_flexion_image`,
        the thighs' full lengths from the frames so far), for other exercises none."""
        from eetorch.detect.mediapipe import leg_pixels, leg_points

        if detection is None:
            pts = np.full((1, len(LEG_POINTS), 3), np.nan)
            px = np.full((1, len(LEG_POINTS), 2), np.nan)
            seen = np.zeros((1, len(LEG_POINTS)), dtype=bool)
        else:
            pts, seen = leg_points(detection.landmarks_world, detection.visibility)
            px = leg_pixels(detection.landmarks_px)
        self._leg_points.append(pts[0])
        self._leg_pixels.append(px[0])
        self._leg_seen.append(seen[0])
        if self._fallback is None:
            return {}
        for side, r in thigh_ratios(px, seen).items():
            if np.isfinite(r[0]):
                bisect.insort(self._thigh_ratios[side], float(r[0]))  # kept sorted
        ratios = {s: _sorted_percentile(v, THIGH_PERCENTILE) for s, v in self._thigh_ratios.items()}
        return {k: float(v[0]) for k, v in hip_flexion_image(px, seen, ratios).items()}

    def detector(self, worker: str = "thread", warm: tuple[int, int] | None = None):
        """The detector's worker (:func:`open_detector`) for this session's camera and start."""
        return open_detector(self.cfg, self.camera, self.initial_joints, worker, warm)

    def frames(
        self, feed, detector=None, pipelined: bool = True, max_frames: int | None = None
    ) -> Iterator[LiveFrame]:
        """Track ``feed``'s frames (:func:`eetorch.session.stream.run_stream`, ``stream.ahead``
        of the configuration), one :class:`LiveFrame` each; ``detector`` from :meth:`detector`
        (needed with keypoints)."""
        from eetorch.session.stream import run_stream

        ahead = int((self.cfg.get("stream") or {}).get("ahead", 2))
        stream = run_stream(
            feed, self.engine, keypoints=self.keypoints, detector=detector,
            pipelined=pipelined, max_frames=max_frames, ahead=ahead,
        )  # fmt: skip
        try:
            for s in stream:
                yield self._analyse(s)
        finally:
            stream.close()

    def _stand_clock(self, new: bool) -> float | None:
        """A whole-body exercise's chair-stand clock after the counter's update of this frame
        (``new``: it counted a stand): seconds since the first stand's onset (``None`` before,
        and for other exercises); each stand's top is kept on it (:attr:`_stands`)."""
        if self.exercise.mode != "whole":
            return None
        c = next(iter(self.counter.counters.values()))
        if new:
            if self._stand0 is None:
                self._stand0 = c.last_span[0]
            self._stands.append((c.high_t - self._stand0) / self.fps)
        return None if self._stand0 is None else (c.t - self._stand0) / self.fps

    @torch.no_grad()
    def _analyse(self, s) -> LiveFrame:
        """Pose, clinical angles, counter and reliability of one :class:`StreamStep`."""
        a0 = time.perf_counter()
        theta = s.theta
        joints = self.body.points(theta)[:, self.body.standard_index].double().cpu().numpy()
        th = theta.double().cpu().numpy()
        a = {**clinical_angles(joints, th, self.dof_names), **body_measures(joints)}
        angles = {k: float(a[k][0]) for k in (*ANGLE_NAMES, *BODY_MEASURES)}
        angles.update(self._legs(s.detection if self.keypoints is not None else None))
        new = self._count(angles)
        sig = self.counter.signal(angles)
        vals = [v for v in sig.values() if np.isfinite(v)]
        carrier = float(np.mean(vals)) if vals else float("nan")
        size = tuple(self.camera.image_size)
        legs = self.exercise.limb == "leg"
        flags = frame_flags(s.detection, size, self.min_confidence, s.step, legs=legs)
        unsure = unsure_angles(flags, self.counter.exercise)  # the carrier counted on
        self._since_rep[0] += 1
        self._since_rep[1] += bool(unsure)
        if new:  # the repetition just completed: unsure in more than the allowed share
            n, u = self._since_rep
            self.unsure_reps += u > self.max_unsure_fraction * n
            self._since_rep = [0, 0]
        last_rom = self.counter.last_rom
        clock = self._stand_clock(new)
        hint = self.view.update(joints[0], angles)
        analysis = time.perf_counter() - a0
        self._joints.append(joints[0])
        self._theta.append(th[0])
        self._reasons.append(";".join(flags))
        self._unsure.append(bool(unsure))
        self.captured.append(s.source.captured)
        self.dropped += s.source.dropped
        vals = {
            "latency_s": s.latency_s,
            "track_s": s.track_s,
            "detect_s": s.detect_s,
            "wait_s": s.wait_s,
            "analysis_s": analysis,
        }
        for k, v in vals.items():
            self.timings[k].append(v)
        return LiveFrame(
            t=s.t,
            index=s.source.index,
            joints=joints[0],
            theta=th[0],
            angles=angles,
            carrier=carrier,
            count=self.counter.count,
            unsure_count=self.unsure_reps,
            new_repetition=new,
            last_peak=self.counter.last_peak,
            last_rom=last_rom,
            target=self.prescription.target_angle,
            flags=flags,
            unsure=unsure,
            reliability=self.keypoints is not None,
            dropped=s.source.dropped,
            image=s.source.image,
            hint=hint,
            clock_s=clock,
            stands_s=tuple(self._stands),
            **vals,
        )

    def analysis_fps(self, live: bool) -> float:
        """The frame rate of the poses: the source's for a file (every frame tracked), the
        one measured between the first and last frame taken from a camera."""
        if not live or len(self.captured) < 2:
            return self.fps
        span = self.captured[-1] - self.captured[0]
        return (len(self.captured) - 1) / span if span > 0 else self.fps

    def _smoothed(self, joints: np.ndarray, theta: np.ndarray):
        """``(joints, theta)`` of the session smoother (``smoother=sequence``) on the tracked
        poses, or ``None`` (``smoother=none``, fewer than 3 frames); the online fit's terms and
        left/right choices where the engine is the fit, and the root that looks ahead
        (:meth:`~eetorch.session.detector.KeypointStream.look_ahead`): the smoother of
        ``python -m eetorch.run`` on the same frames."""
        scfg = self.cfg.get("smoother") or {}
        if str(scfg.get("name", "none")) != "sequence" or len(theta) < 3:
            return None
        from types import SimpleNamespace

        import torch

        from eetorch.session.build import run_smoother, smoother_holds_start

        b = self.body
        cam = self.camera.to(device=b.device, dtype=b.dtype)
        online = SimpleNamespace(theta=np.asarray(theta, dtype=np.float64), joints=joints)
        engine = self.engine if hasattr(self.engine, "terms") else None
        # the session's root looks ahead now that the session is over, as a run's does
        term = None if self.keypoints is None else self.keypoints.look_ahead()
        held = smoother_holds_start(self.cfg, self.known_start)
        th, seconds = run_smoother(self.cfg, b, cam, online, term, engine, known_start=held)
        with torch.no_grad():
            js = b.points(torch.as_tensor(th, dtype=b.dtype, device=b.device))
            js = js[:, b.standard_index].detach().cpu().double().numpy()
        if held:
            js[0] = joints[0]
        self.smoother_seconds = seconds
        return js, th

    def finish(
        self,
        outdir: str | Path,
        *,
        live: bool = False,
        frames=None,
        meta: Mapping[str, Any] | None = None,
        stills: int = 4,
        all_angles: bool = True,
    ) -> dict[str, Any] | None:
        """Write the session so far into ``outdir``: ``poses.npz``, ``angles.npz`` and the
        report of :func:`eetorch.exercise.report.write_report` (``report.html``,
        ``angles.csv``, ``repetitions.csv``, ``summary.json``) with the reliability marks.
        With ``smoother=sequence`` (the live command's default) these are the smoothed poses
        of the whole session, the causal ones in ``poses_online.npz``.

        Args:
            outdir: the run directory.
            live: the frames came from a camera (the rate is the one measured).
            frames: indexable frames of the tracked poses (the report's stills), or ``None``.
            meta: carried into the report's ``summary.json`` (``meta``).
            stills, all_angles: as :func:`~eetorch.exercise.report.write_report`.

        Returns:
            The report's summary, or ``None`` when no frame was tracked.
        """
        from eetorch.exercise.analysis import analyse
        from eetorch.exercise.report import summary_dict, write_report

        if not self._joints:
            return None
        outdir = Path(outdir)
        outdir.mkdir(parents=True, exist_ok=True)
        joints, theta = np.stack(self._joints), np.stack(self._theta)
        smoothed = self._smoothed(joints, theta)
        online = None
        if smoothed is not None:  # the statistics from the whole session (conf/smoother)
            online = joints
            joints, theta = smoothed
        legs = found = None
        if self.keypoints is not None:  # the detector's legs (what a leg exercise counts on)
            pts, seen = np.stack(self._leg_points), np.stack(self._leg_seen)
            px = np.stack(self._leg_pixels)
            found, legs = (pts, seen, px), hip_flexion_image(px, seen)
        # the pose files, as a run writes them (session/sinks.py), each atomically
        write_poses(
            outdir, theta, self.dof_names, joints=joints, online=online, legs=found,
            camera=self.camera,
        )  # fmt: skip
        fps = self.analysis_fps(live)
        session = analyse(
            joints, fps, self.exercise, self.prescription, theta, self.dof_names,
            meta=dict(meta or {}), legs=legs,
        )  # fmt: skip
        from eetorch.exercise.view import check_session

        check_session(session, self.view.R, log)
        reliability = None
        if self.keypoints is not None:
            reliability = {
                "unsure": np.array(self._unsure),
                "reasons": list(self._reasons),
                "max_unsure_fraction": self.max_unsure_fraction,
                "source": "Marks from the detector's confidences (MediaPipe Pose).",
            }
        write_report(
            outdir, session, frames=frames, camera=None if frames is None else self.camera,
            stills=stills, all_angles=all_angles, reliability=reliability,
        )  # fmt: skip
        return summary_dict(session, None, reliability)


# --------------------------------------------------------------------------------------
# The command
# --------------------------------------------------------------------------------------


def open_detector(cfg, camera, initial_joints, worker: str = "thread", warm=None):
    """The detector's worker (:func:`eetorch.session.stream.detector_worker`) of a session on
    ``camera`` from ``initial_joints`` (``cfg``: ``conf/exercise_live.yaml``), warmed up for
    frames of ``warm`` ``(width, height)``; a no-op context without keypoints. It starts (a
    thread or a process builds MediaPipe) at once, so the command opens it before building the
    tracker; the caller closes it."""
    from contextlib import nullcontext

    from eetorch.session.stream import detector_settings, detector_worker, uses_detector

    kcfg = dict(cfg.get("keypoints") or {})
    if not uses_detector(kcfg):
        return nullcontext(None)
    settings = detector_settings(kcfg, camera, initial_joints)
    return detector_worker(worker, warm, **settings)


def _sorted_percentile(xs: list[float], q: float) -> float:
    """``np.percentile(xs, q)`` (linear interpolation) of an already sorted list, without
    sorting it again (the live session's thigh lengths, one more each frame); NaN if empty."""
    if not xs:
        return float("nan")
    pos = q / 100.0 * (len(xs) - 1)
    lo = int(pos)
    hi = min(lo + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (pos - lo)


class _From:
    """Frames ``k, k + 1, ...`` of ``frames`` as frames ``0, 1, ...`` (the session's)."""

    def __init__(self, frames, k: int):
        self.frames, self.k = frames, int(k)

    def __len__(self) -> int:
        return len(self.frames) - self.k

    def __getitem__(self, i: int):
        return self.frames[int(i) + self.k]


class _Prepend:
    """A feed with one frame already taken put back in front."""

    def __init__(self, first, feed):
        self.first, self.feed = first, feed
        self.live, self.fps, self.name = feed.live, feed.fps, feed.name

    def next(self):
        if self.first is not None:
            f, self.first = self.first, None
            return f
        return self.feed.next()

    @property
    def dropped(self) -> int:
        return self.feed.dropped

    def close(self) -> None:
        self.feed.close()


def _init_config(cfg: Mapping[str, Any]):
    """``init`` and ``init_search`` as :class:`eetorch.session.init.InitConfig`; the silhouette
    postures are refused (they need the empty scene, which a stream does not have)."""
    from eetorch.errors import ConfigError
    from eetorch.session.init import InitConfig

    search = dict(cfg.get("init_search") or {})
    if "pitch_range_deg" in search:
        search["pitch_range_deg"] = tuple(float(v) for v in search["pitch_range_deg"])
    init = InitConfig(method=str(cfg.get("init", "auto")), **search)
    if init.method in ("neutral", "tpose"):
        raise ConfigError(
            f"init={init.method} needs the empty scene, which a live stream does not have; "
            "use init=auto or init=keypoints (or sequence.path=DIR with a known start pose)"
        )
    return init


def _start(cfg: Mapping[str, Any], init, feed):
    """The camera and the start pose from the first frame of ``feed`` (no sequence given):
    ``camera.*``, ``subject.height``, ``init`` as ``python -m eetorch.run video=``."""
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.session.build import build_subject
    from eetorch.session.init import InitialisationError
    from eetorch.session.stream import SourceError
    from eetorch.session.video import find_start

    cam = cfg.get("camera") or {}
    cam = {"file": cam} if isinstance(cam, str) else dict(cam)
    st = dict(cfg.get("start") or {})
    tries, wait_s = int(st.get("frames", 50)), float(st.get("wait_s", 10.0))
    t0, n, found = time.perf_counter(), 0, None
    while found is None:  # the person may not be in the picture yet
        first = feed.next()
        if first is None:
            raise SourceError(f"source={feed.name}: no frame to start from")
        try:
            found = find_start(
                [first.image], cam, dict(cfg.get("subject") or {}), init,
                lambda joints: build_subject(cfg, joints),
                likelihood=LikelihoodConfig(**dict(cfg["likelihood"])),
                where=f"source={feed.name} frame {first.index}",
            )  # fmt: skip
        except InitialisationError as err:
            n += 1
            late = time.perf_counter() - t0 > wait_s if feed.live else n >= tries
            if late:
                raise InitialisationError(
                    f"{err}; no start found in {n} frames (start.frames={tries}, "
                    f"start.wait_s={wait_s:g} for a camera)"
                ) from None
            if n == 1:
                log.warning("%s; trying the next frames", err)
    found.details["start_frame"] = first.index
    lens = (
        f"the calibration {cam['file']}"
        if found.details.get("camera_source") == "file"
        else f"a {float(cam.get('hfov_deg', 60)):g}-degree field of view (camera.hfov_deg; "
        "camera.file=calib.yml for a calibration)"
    )
    log.warning(
        "assumed (no sequence directory): %s, the camera %.2f m above the floor "
        "(camera.height), pitch %.1f deg (from: %s); a subject %.2f m tall (subject.height); "
        "the start pose found in the first frame by %s (reprojection %.1f px of the person's "
        "%.0f px)",
        lens, float(cam.get("height", 1.2)), found.pitch_deg,
        found.details.get("pitch_source", "found"),
        float((cfg.get("subject") or {}).get("height", 1.70)), found.method,
        found.reprojection_px, found.height_px,
    )  # fmt: skip
    return found, _Prepend(first, feed)


_STOPPED_BY = {
    "terminated": "terminated (SIGTERM)",
    "hangup": "hang-up (SIGHUP)",
    "interrupted": "interrupted (Ctrl-C)",
}


def run_live(cfg: Mapping[str, Any], outdir: str | Path) -> dict[str, Any]:
    """The live command (module docstring); returns what it writes to ``live.json``.

    SIGTERM, SIGHUP and Ctrl-C end the session as quitting does
    (:func:`eetorch.session.signals.stop_on_signals`): the frames tracked so far are analysed,
    smoothed and written, and the record says how it ended.

    Raises:
        eetorch.errors.InputError: no input named, a camera or video that cannot be read,
            a start pose that cannot be found (before anything is tracked); a frame that
            cannot be read mid-stream after the frames before it are written
            (:class:`eetorch.errors.StoppedEarlyError`).
        eetorch.clinic.record.RecordError: the patient's record cannot be opened or written
            (after the session's own files are written).
    """
    from eetorch.session.signals import stop_on_signals

    with stop_on_signals() as stop:
        return _run_live(cfg, outdir, stop)


def _open_input(cfg: Mapping[str, Any], source, seq_path):
    """The source (:func:`eetorch.session.stream.open_source`, or a sequence's frames) and what
    the session starts from: ``(feed, camera, initial_joints, background, image_size, found,
    stills)``; ``found`` the start found in the first frames (:func:`_start`), ``None`` for a
    sequence's known start; ``stills`` indexable frames for the report's stills, or ``None``."""
    from eetorch.data import load_sequence
    from eetorch.session.stream import FileFeed, open_source

    found, stills_frames = None, None
    if seq_path:
        seq = load_sequence(Path(str(seq_path)).expanduser())
        camera, joints0, background, size = (
            seq.camera,
            seq.initial_joints,
            seq.background,
            seq.image_size,
        )
        if source is None:
            feed = FileFeed(iter(seq.frames), seq.fps, str(seq.path))
            stills_frames = seq.frames
        else:  # the sequence's calibrated pixels, the source's own rate
            feed = open_source(source, size=tuple(size), fps=cfg.get("video_fps"))
    else:
        init = _init_config(cfg)
        found, feed = _start(cfg, init, open_source(source, fps=cfg.get("video_fps")))
        camera, joints0, background = found.camera, found.joints, None
        size = tuple(camera.image_size)
        if not feed.live:
            from eetorch.data.video import open_frames

            stills_frames = _From(open_frames(str(source), cfg.get("video_fps"))[0],
                                  found.details["start_frame"])  # fmt: skip
    return feed, camera, joints0, background, size, found, stills_frames


def _preload_session_end() -> None:
    """Import what only the end of the session needs (the offline counter's ``scipy.signal``,
    0.8 s on a 2-core machine) in a thread while the source opens and the start is found,
    so that the patient's report comes that much sooner after the last frame."""
    import threading

    def load() -> None:
        import scipy.signal  # noqa: F401

    threading.Thread(target=load, name="eetorch-preload", daemon=True).start()


def _run_live(cfg: Mapping[str, Any], outdir: str | Path, stop) -> dict[str, Any]:
    from contextlib import nullcontext

    from eetorch.errors import ConfigError, InputError, StoppedEarlyError, WriteError, writing
    from eetorch.exercise.prescription import load_prescription
    from eetorch.exercise.session_record import SessionSink
    from eetorch.session.signals import SessionStopped

    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    source = cfg.get("source")
    source = None if source is None or str(source) in ("", "null", "None") else source
    seq_path = (cfg.get("sequence") or {}).get("path")
    if source is None and not seq_path:
        raise ConfigError(
            "nothing to track: give source=0 (a camera), source=clip.mp4 (a video) or "
            "sequence.path=DIR (a sequence's frames, camera and start pose)"
        )
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    ex = get_exercise(str(cfg["exercise"]), **dict(cfg.get("detection") or {}))
    pres = load_prescription(cfg["prescription"]) if cfg.get("prescription") else None
    _preload_session_end()
    feed, camera, joints0, background, size, found, stills_frames = _open_input(
        cfg, source, seq_path
    )
    fps = feed.fps
    live_src = bool(feed.live)
    dropped_at_start = int(feed.dropped)
    st = dict(cfg.get("stream") or {})
    worker, pipelined = str(st.get("worker", "thread")), bool(st.get("pipelined", True))
    detector: Any = nullcontext()
    try:  # nothing is tracked yet: a failure here closes the worker and the source
        # the detector's worker builds and warms up MediaPipe while the tracker is built
        detector = open_detector(cfg, camera, joints0, worker, warm=tuple(size))
        session = LiveSession(cfg, camera, joints0, ex, fps, background, pres, found is None)
        show, mirror, record = display_settings(cfg)
        report: dict[str, Any] = {
            "exercise": ex.name,
            "source": None if source is None else str(source),
            "sequence": None if not seq_path else str(seq_path),
            "assumed": None if found is None else found.summary(),
            "image_size": list(size),
            "engine": str(cfg.get("engine") or "smc"),
            "space": cfg["space"]["name"],
            "particles": int(cfg["particles"]),
            "keypoints": session.keypoints is not None,
            "worker": worker if session.keypoints is not None else None,
            "pipelined": pipelined,
            "torch_threads": torch.get_num_threads(),
            "displayed": bool(show),
            "mirror": mirror,
        }
        patient = cfg.get("patient") or (pres.patient if pres else None)
        sink = SessionSink(
            cfg, outdir, patient=patient, exercise=ex.name,
            source="camera" if live_src else ("sequence" if source is None else "video"),
            input=str(source if source is not None else seq_path),
            prescription=session.prescription.to_dict(),
        )  # fmt: skip
        screen = Screen(session, show, mirror, record, outdir / "live.mp4", fps)
    except BaseException:
        detector.__exit__(None, None, None)
        feed.close()
        raise
    out = None
    stopped, ended, error = "end of the source", "end_of_source", None
    t_start = time.perf_counter()
    t_first = t_last = None  # the first and the last pose out
    max_frames = cfg.get("max_frames") or (cfg.get("sequence") or {}).get("max_frames")
    try:
        with detector as det:
            frames = session.frames(feed, det, pipelined, max_frames)
            try:
                for out in frames:  # the frame's way: the module docstring
                    t_last = time.perf_counter()
                    t_first = t_last if t_first is None else t_first
                    if screen.show(out, time.perf_counter() - t_start):
                        stopped, ended = "quit (q or Esc)", "quit"
                        break
                if max_frames and out is not None and out.t + 1 >= int(max_frames):
                    stopped, ended = f"max_frames={int(max_frames)}", "max_frames"
                elif live_src and ended == "end_of_source":  # a camera does not end by itself
                    stopped, ended = "camera lost (no frames)", "camera_lost"
            finally:
                frames.close()
    except SessionStopped as s:  # SIGTERM, SIGHUP, Ctrl-C: as quitting
        stopped, ended = _STOPPED_BY[s.ending], s.ending
    except KeyboardInterrupt:
        stopped, ended = "interrupted (Ctrl-C)", "interrupted"
    except (InputError, WriteError) as err:  # an unreadable frame, a full disk: keep the rest
        stopped, ended, error = "error", "error", str(err)
    finally:
        stop.disarm()  # from here on a signal is noted, not obeyed: the session is written
        wall = time.perf_counter() - t_start
        feed.close()
        try:
            screen.close()
        except WriteError as err:  # the recording's last fragment: said, the rest kept
            stopped, ended, error = "error", "error", error or str(err)
    n = len(session)
    session.flush()  # an alternating exercise's last repetitions, still held back
    tm = {k: np.asarray(v) for k, v in session.timings.items()}

    def ms(key: str, skip: int = 1) -> float | None:
        v = tm[key][skip:]
        return 1e3 * float(np.median(v)) if v.size else None

    report.update(
        frames=n,
        stopped=stopped,
        ended=ended,
        error=error,
        count=session.counter.count,
        unsure_repetitions=session.unsure_reps,
        dropped=session.dropped,
        dropped_at_start=dropped_at_start,
        live_fps=(n / wall) if n and wall > 0 else None,
        # the loop's rate once running (the second pose to the last) and its start (to the
        # first pose: the first frame read, detected and tracked)
        steady_fps=(n - 1) / (t_last - t_first) if n > 1 and t_last > t_first else None,
        first_pose_s=None if t_first is None else t_first - t_start,
        latency_ms_median=ms("latency_s"),
        track_ms_median=ms("track_s"),
        detect_ms_median=ms("detect_s", 0),
        wait_ms_median=ms("wait_s"),
        analysis_ms_median=ms("analysis_s", 0),
        encode_ms_per_frame=1e3 * float(np.mean(screen.encode_s)) if screen.encode_s else None,
        overlay_ms_median=1e3 * float(np.median(screen.overlay_s)) if screen.overlay_s else None,
        load_average=list(os.getloadavg()),
        recorded=str(screen.path) if screen.writer is not None else None,
    )
    rcfg = dict(cfg.get("report") or {})
    meta = {
        "source": f"Tracked live from {report['source'] or report['sequence']} "
        f"({report['engine']}, {report['space']}, {report['particles']} particles).",
        "run_dir": str(outdir),
        "sequence": report["sequence"],
        "patient": patient,
        "date": cfg.get("date"),
        "live": {k: report[k] for k in ("frames", "stopped", "dropped", "live_fps")},
    }
    summary = None
    t_finish = time.perf_counter()
    try:
        summary = session.finish(
            outdir, live=live_src, frames=stills_frames, meta=meta,
            stills=int(rcfg.get("stills", 4)), all_angles=bool(rcfg.get("all_angles", True)),
        )  # fmt: skip
        report["report_count"] = None if summary is None else summary["count"]
        report["report"] = None if summary is None else str(outdir / "report.html")
        report["analysis_fps"] = session.analysis_fps(live_src)
        report["finish_s"] = time.perf_counter() - t_finish  # smoothing, analysis, report
        with writing(outdir / "live.json"):
            (outdir / "live.json").write_text(json.dumps(report, indent=2) + "\n", "utf-8")
    except OSError as err:  # a full disk: the record still says what was done, then one line
        sink.finish(
            ended=ended, summary=summary, duration_s=wall, frames=n, error=f"{err}",
            report=None if summary is None else outdir / "report.html",
        )  # fmt: skip
        raise
    sink.finish(
        ended=ended, summary=summary, duration_s=wall, frames=n, error=error,
        report=report["report"],
    )  # fmt: skip
    log.info(
        "live: %d frames (%s), %d repetitions live (%d unsure), %s fps, latency %s ms, "
        "%d frames dropped; report %s",
        n, stopped, report["count"], session.unsure_reps,
        "n/a" if report["live_fps"] is None else f"{report['live_fps']:.1f}",
        "n/a" if report["latency_ms_median"] is None else f"{report['latency_ms_median']:.0f}",
        session.dropped, report["report"],
    )  # fmt: skip
    if error is not None:
        raise StoppedEarlyError(f"{error} (the {n} frames before it are written in {outdir})")
    sink.raise_deferred()
    return report
