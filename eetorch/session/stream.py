"""Tracking as a pipeline: the detector in a worker beside the tracker, frames from a file or a camera.

The stages of one frame are reading it, detecting the person (MediaPipe Pose), appending the
detection to the keypoint evidence and tracking the frame. :func:`run_stream` overlaps them:
the detector runs in its own worker (:class:`DetectorWorker`, a thread or a process) and
detects frame ``t + 1`` while frame ``t`` is tracked, so the throughput approaches the slower
stage instead of their sum. The keypoint evidence is built causally
(:class:`eetorch.session.detector.KeypointStream`): row ``t`` is appended when frame ``t``'s
detection arrives, before the engine's step that tracks frame ``t`` reads it through
``KeypointTerm.frame(t)``, so the poses are those of the offline tracker on the same
detections.

Sources (:func:`open_source`): a :class:`FileFeed` delivers every frame in order; a
:class:`CameraFeed` reads a camera in a thread of its own and always gives the loop the newest
frame, counting the frames it never took (``dropped``), so a loop slower than the camera stays
current instead of falling further behind.

Engines are anything with ``start(frame0) -> theta (1, D)`` and ``step(frame) -> TrackStep``
reading their keypoints through ``KeypointTerm.frame(t)``: today the keypoint-anchored particle
filter :class:`eetorch.inference.smc.Tracker`; :data:`ENGINES` maps a name
(``engine=`` in ``conf/exercise_live.yaml``) to a factory, so another engine with the same
interface plugs in with :func:`register_engine`.

:func:`track_frames` runs a whole sequence through the pipeline and returns the
:class:`~eetorch.inference.online.TrackResult` that :func:`eetorch.inference.smc.track` returns:
every offline run (``python -m eetorch.run``, a video, ``python -m eetorch.exercise``) goes
through it, its detections made beforehand and replayed frame by frame
(:class:`~eetorch.detect.sequence.ReplayDetector`), so a run and a live session are one loop
with other sources and sinks.

Shapes: ``D`` joint angles; frames are uint8 RGB ``(H, W, 3)``.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple, Protocol

import numpy as np

from eetorch.errors import InputError

log = logging.getLogger(__name__)

__all__ = [
    "ENGINES",
    "CameraFeed",
    "DetectorWorker",
    "Engine",
    "FileFeed",
    "SourceError",
    "SourceFrame",
    "StreamResult",
    "StreamStep",
    "build_engine",
    "detector_worker",
    "open_source",
    "register_engine",
    "resized",
    "run_stream",
    "track_frames",
    "uses_detector",
]

WORKERS = ("inline", "thread", "process")
"""Where the detector runs: ``inline`` (in the loop, before its frame is tracked: no overlap),
``thread`` or ``process`` (a worker that detects the next frame while this one is tracked)."""


class SourceError(InputError):
    """A camera that cannot be opened or a video that cannot be read (the message names it)."""


# --------------------------------------------------------------------------------------
# Sources
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SourceFrame:
    """One frame taken from a source.

    Attributes:
        index: the source's own frame number (a camera's frames taken and dropped alike).
        image: uint8 RGB ``(H, W, 3)``.
        captured: ``time.perf_counter()`` when it was read.
        dropped: frames the source delivered after the previous one taken and the loop never
            took (0 for a file).
    """

    index: int
    image: np.ndarray
    captured: float
    dropped: int = 0


class FileFeed:
    """Every frame of a file (or any iterable of frames), in order; nothing is dropped.

    Args:
        frames: uint8 RGB frames (read lazily).
        fps: their frame rate.
        name: for messages.
    """

    live = False

    def __init__(self, frames: Iterable[np.ndarray], fps: float, name: str = "frames") -> None:
        self._it = iter(frames)
        self.fps = float(fps)
        self.name = name
        self.dropped = 0
        self._i = 0

    def next(self) -> SourceFrame | None:
        """The next frame, or ``None`` at the end."""
        try:
            img = next(self._it)
        except StopIteration:
            return None
        i, self._i = self._i, self._i + 1
        return SourceFrame(i, img, time.perf_counter())

    def close(self) -> None:
        close = getattr(self._it, "close", None)
        if close is not None:
            close()


class CameraFeed:
    """A live camera read in a thread of its own; the loop always takes the newest frame.

    Args:
        capture: an opened ``cv2.VideoCapture`` or anything with ``read() -> (ok, BGR image)``
            and ``release()``; ``read`` paces the frames (a camera delivers at its rate).
        fps: the camera's frame rate (for the exercise counter's windows).
        name: for messages.
        size: ``(width, height)`` to resize the frames to, or ``None``.
        first: a frame already read (BGR), delivered first.

    Attributes:
        dropped: frames read and never taken so far (the newest replaces an untaken one).
        read: frames read so far.
    """

    live = True

    def __init__(
        self,
        capture,
        fps: float,
        name: str = "camera",
        size: tuple[int, int] | None = None,
        first: np.ndarray | None = None,
    ) -> None:
        self.capture, self.fps, self.name, self.size = capture, float(fps), name, size
        self.dropped = 0
        self.read = 0
        self._cond = threading.Condition()
        self._newest: SourceFrame | None = None
        self._ended = False
        self._stop = False
        self._taken_since = 0  # frames read since the loop last took one
        if first is not None:
            self._put(first)
        self._thread = threading.Thread(target=self._run, name="eetorch-camera", daemon=True)
        self._thread.start()

    def _put(self, bgr: np.ndarray) -> None:
        import cv2

        if self.size is not None and (bgr.shape[1], bgr.shape[0]) != tuple(self.size):
            bgr = cv2.resize(bgr, tuple(self.size), interpolation=cv2.INTER_AREA)
        img = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        with self._cond:
            self._newest = SourceFrame(self.read, img, time.perf_counter())
            self.read += 1
            self._taken_since += 1
            self._cond.notify_all()

    def _run(self) -> None:
        try:
            while not self._stop:
                ok, bgr = self.capture.read()
                if not ok or bgr is None:
                    break
                self._put(bgr)
        finally:
            with self._cond:
                self._ended = True
                self._cond.notify_all()

    stall_s = 5.0
    """A camera that gives no frame for this long is lost (unplugged, hung): the session stops."""

    def next(self) -> SourceFrame | None:
        """The newest frame not yet taken, waiting for one if there is none; ``None`` once the
        camera has stopped delivering (it failed to read, or gave nothing for :attr:`stall_s`)."""
        with self._cond:
            deadline = time.perf_counter() + self.stall_s
            while self._newest is None and not self._ended:
                if time.perf_counter() > deadline:
                    log.warning("%s gave no frame for %.0f s: lost", self.name, self.stall_s)
                    self._ended = True
                    break
                self._cond.wait(0.5)
            if self._newest is None:
                return None
            f, self._newest = self._newest, None
            skipped, self._taken_since = self._taken_since - 1, 0
        self.dropped += skipped
        return SourceFrame(f.index, f.image, f.captured, skipped)

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        self.capture.release()


def open_source(source: Any, size: tuple[int, int] | None = None, fps: float | None = None):
    """A camera index (``0``, ``"1"``) as a :class:`CameraFeed`, a video file or a folder of
    frames as a :class:`FileFeed`.

    Args:
        source: a camera index, or a path (:func:`eetorch.data.video.open_frames`).
        size: ``(width, height)`` to resize the frames to (a sequence's calibrated pixels),
            or ``None`` to keep the source's.
        fps: override of the frame rate.

    Raises:
        SourceError: the camera cannot be opened or delivers no frame; the file cannot be read.
    """
    import cv2

    if isinstance(source, int) or str(source).strip().isdigit():
        index = int(source)
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # we say it in one line
        cap = cv2.VideoCapture(index)
        ok, first = cap.read() if cap.isOpened() else (False, None)
        if not ok or first is None:
            cap.release()
            raise SourceError(f"source={index}: camera {index} cannot be opened or gives no image")
        rate = fps or cap.get(cv2.CAP_PROP_FPS)
        rate = float(rate) if rate and np.isfinite(rate) and rate > 0 else 30.0
        return CameraFeed(cap, rate, f"camera {index}", size, first)
    from eetorch.data.video import open_frames

    try:
        frames, rate = open_frames(str(source), fps)
    except InputError as err:  # it names the file
        raise SourceError(str(err)) from None
    it: Iterable[np.ndarray] = frames
    if size is not None and tuple(frames.image_size) != tuple(size):
        it = (cv2.resize(f, tuple(size), interpolation=cv2.INTER_AREA) for f in frames)
    return FileFeed(it, rate, str(source))


# --------------------------------------------------------------------------------------
# The detector's worker
# --------------------------------------------------------------------------------------


class DetectorWorker:
    """The detector, fed frames in order: :meth:`submit` a frame, :meth:`result` its detection.

    This base class runs it inline (in :meth:`result`, in the caller's thread); see
    :class:`ThreadDetector` and :class:`ProcessDetector`. Results come in submission order;
    at most a few frames are in flight.

    Args:
        make: builds the detector (called once, where it will run): a callable
            ``frame -> Keypoints`` of one frame with a ``close()``, e.g.
            ``functools.partial(PoseDetector, model_complexity=1)``; picklable for a process.
        warm: ``(width, height)`` of the frames to come: the detector is warmed up on a blank
            frame of that size as soon as it is built (its ``warm_up``, where it has one), so
            that a thread or process started early has paid its set-up before the first frame;
            ``None``: not.
    """

    mode = "inline"
    queues = False
    """Whether the worker keeps frames submitted ahead in a queue of its own (the thread), so
    that a file's frames can be read further ahead than the next (``run_stream(ahead=)``)."""

    def __init__(self, make: Callable[[], Any], warm: tuple[int, int] | None = None) -> None:
        self._make = make
        self._warm = warm
        self._det = None
        self._pending: list[np.ndarray] = []

    def _build(self):
        return _built(self._make, self._warm)

    def submit(self, frame: np.ndarray) -> None:
        self._pending.append(frame)

    def result(self):
        if self._det is None:
            self._det = self._build()
        return self._det(self._pending.pop(0))

    def close(self) -> None:
        if self._det is not None:
            self._det.close()
            self._det = None

    def __enter__(self) -> DetectorWorker:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class ThreadDetector(DetectorWorker):
    """The detector in a thread of its own (MediaPipe releases the GIL while it runs)."""

    mode = "thread"
    queues = True

    def __init__(self, make: Callable[[], Any], warm: tuple[int, int] | None = None) -> None:
        super().__init__(make, warm)
        self._in: queue.Queue = queue.Queue()
        self._out: queue.Queue = queue.Queue()
        self._thread = threading.Thread(target=self._run, name="eetorch-detector", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        det = None
        try:
            det = self._build()
            while (frame := self._in.get()) is not None:
                try:
                    self._out.put((True, det(frame)))
                except Exception as err:  # handed to the caller of result()
                    self._out.put((False, err))
        except Exception as err:
            self._out.put((False, err))
        finally:
            if det is not None:
                det.close()

    def submit(self, frame: np.ndarray) -> None:
        self._in.put(frame)

    def result(self):
        ok, value = self._out.get()
        if not ok:
            raise value
        return value

    def close(self) -> None:
        if self._thread.is_alive():
            while True:  # frames read ahead and never asked for are not detected
                try:
                    self._in.get_nowait()
                except queue.Empty:
                    break
            self._in.put(None)
            self._thread.join(timeout=5.0)


def _built(make: Callable[[], Any], warm: tuple[int, int] | None):
    """The detector ``make()`` builds, warmed up on a blank frame of ``warm`` (see
    :class:`DetectorWorker`)."""
    det = make()
    if warm is not None and hasattr(det, "warm_up"):
        det.warm_up(warm)
    return det


def _process_main(conn, make, warm=None) -> None:
    """The body of :class:`ProcessDetector`'s process: frames in, detections out."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    det = None
    try:
        det = _built(make, warm)
        conn.send((True, None))
        while True:
            msg = conn.recv()
            if msg is None:
                break
            shape = msg
            frame = np.frombuffer(conn.recv_bytes(), np.uint8).reshape(shape)
            try:
                conn.send((True, det(frame)))
            except Exception as err:
                conn.send((False, f"{type(err).__name__}: {err}"))
    except (EOFError, OSError):  # the parent went away
        pass
    except Exception as err:
        conn.send((False, f"{type(err).__name__}: {err}"))
    finally:
        if det is not None:
            det.close()


class ProcessDetector(DetectorWorker):
    """The detector in a process of its own (``spawn``: it imports numpy and MediaPipe only);
    frames go through a pipe as raw bytes, detections come back pickled."""

    mode = "process"

    def __init__(self, make: Callable[[], Any], warm: tuple[int, int] | None = None) -> None:
        import multiprocessing as mp

        super().__init__(make, warm)
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_process_main, args=(child, make, warm), name="eetorch-detector", daemon=True
        )
        self._proc.start()
        child.close()
        ok, err = self._conn.recv()  # the detector is built (or why not)
        if not ok:
            self.close()
            raise RuntimeError(f"the detector process failed to start: {err}")

    def submit(self, frame: np.ndarray) -> None:
        img = np.ascontiguousarray(frame, dtype=np.uint8)
        self._conn.send(img.shape)
        self._conn.send_bytes(memoryview(img).cast("B"))

    def result(self):
        ok, value = self._conn.recv()
        if not ok:
            raise RuntimeError(f"the detector process failed: {value}")
        return value

    def close(self) -> None:
        if self._proc.is_alive():
            try:
                self._conn.send(None)
            except (OSError, BrokenPipeError):
                pass
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.terminate()
        self._conn.close()


def uses_detector(kcfg: Mapping[str, Any] | None) -> bool:
    """Whether ``conf/keypoints`` asks for the detector, as
    :func:`eetorch.session.build.build_keypoints` decides: ``source: none`` no; ``auto`` and
    ``mediapipe`` yes, and a ConfigError where MediaPipe is not installed (no quiet fallback)."""
    from eetorch.session.build import mediapipe_available, mediapipe_missing

    source = str((kcfg or {}).get("source", "none"))
    if source in ("none", "None"):
        return False
    if source not in ("auto", "mediapipe"):
        from eetorch.errors import ConfigError

        raise ConfigError(f"keypoints.source must be 'auto', 'none' or 'mediapipe', got {source!r}")
    if mediapipe_available():
        return True
    from eetorch.errors import ConfigError

    raise ConfigError(mediapipe_missing(source))


def detector_settings(
    kcfg: Mapping[str, Any], camera=None, initial_joints=None, factor: float = 1.0
) -> dict[str, Any]:
    """:func:`detector_worker`'s settings from ``conf/keypoints``: the model, and with
    ``follow_subject`` the subject's region in frame 0 (``initial_joints (10, 3)`` projected by
    the tracking ``camera``, in the detected frames' pixels; the same as an offline run's)."""
    settings: dict[str, Any] = {"model_complexity": int(kcfg.get("model_complexity", 1))}
    if bool(kcfg.get("follow_subject", False)):
        from eetorch.detect.subject import initial_region

        region = None
        if camera is not None and initial_joints is not None:
            region = initial_region(camera, initial_joints, factor)
        settings.update(follow_subject=True, subject_region=region)
    return settings


def detector_worker(
    mode: str = "thread", warm: tuple[int, int] | None = None, **settings: Any
) -> DetectorWorker:
    """MediaPipe Pose (:class:`eetorch.detect.mediapipe.PoseDetector` with ``settings``, or
    :class:`eetorch.detect.subject.SubjectDetector` with ``follow_subject``) run ``mode`` (one
    of :data:`WORKERS`), warmed up for frames of ``warm`` ``(width, height)`` (see
    :class:`DetectorWorker`)."""
    from functools import partial

    from eetorch.detect.mediapipe import PoseDetector

    cls = {"inline": DetectorWorker, "thread": ThreadDetector, "process": ProcessDetector}.get(mode)
    if cls is None:
        from eetorch.errors import ConfigError

        raise ConfigError(f"stream.worker must be one of {', '.join(WORKERS)}, got {mode!r}")
    if settings.pop("follow_subject", False):
        from eetorch.detect.subject import SubjectDetector

        region = settings.pop("subject_region", None)
        return cls(
            partial(SubjectDetector, None if region is None else np.asarray(region), **settings),
            warm,
        )
    settings.pop("subject_region", None)
    return cls(partial(PoseDetector, **settings), warm)


# --------------------------------------------------------------------------------------
# Engines
# --------------------------------------------------------------------------------------


class Engine(Protocol):
    """What the pipeline drives: :class:`eetorch.inference.smc.Tracker`'s interface."""

    def start(self, frame0: np.ndarray) -> Any:
        """Frame 0 (its keypoint row is there); returns the start pose ``(1, D)``."""

    def step(self, frame: np.ndarray) -> Any:
        """The next frame (its keypoint row is there); returns a ``TrackStep``."""


EngineFactory = Callable[..., Any]
ENGINES: dict[str, EngineFactory] = {}
"""Engine name -> factory ``(cfg, body, theta0, camera, background, keypoints, known_start) ->
engine``; ``known_start``: ``theta0`` is a sequence's known first pose (not the detector's), so
an engine may calibrate the detector on it."""


def register_engine(name: str, factory: EngineFactory) -> None:
    """Make ``engine=name`` build its engine with ``factory`` (see :data:`ENGINES`)."""
    ENGINES[name] = factory


def _smc_engine(
    cfg: Mapping[str, Any], body, theta0, camera, background, keypoints, known_start=False
):
    """The particle filter of ``conf/run.yaml`` (``space``, ``likelihood``, ``filter``, ...)."""
    from eetorch.ik import IKConfig
    from eetorch.inference.smc import FilterConfig, Tracker
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.session.build import build_space

    space = build_space(dict(cfg["space"]), body, IKConfig(**dict(cfg["ik"])))
    return Tracker(
        space,
        body,
        camera,
        theta0,
        background,
        LikelihoodConfig(**dict(cfg["likelihood"])),
        int(cfg["particles"]),
        FilterConfig(**dict(cfg["filter"])),
        int(cfg.get("seed", 0)),
        keypoints,
    )


register_engine("smc", _smc_engine)


def _fit_engine(
    cfg: Mapping[str, Any], body, theta0, camera, background, keypoints, known_start=False
):
    """The online fit of ``conf/inference/fit.yaml`` over ``conf/energy`` (the default); the
    detector is calibrated at frame 0 only where the start pose is known (``known_start``: a
    sequence's, not the detector's), as :func:`eetorch.session.pipeline.run_tracking` does."""
    import torch

    from eetorch.session.build import build_fit

    with torch.no_grad():
        joints = body.points(theta0)[0, body.standard_index].detach().cpu().double().numpy()
    return build_fit(cfg, body, camera, theta0, background, keypoints, joints, known_start)


register_engine("fit", _fit_engine)


def build_engine(
    cfg: Mapping[str, Any],
    camera,
    initial_joints: np.ndarray,
    background: np.ndarray | None = None,
    keypoints=None,
    known_start: bool = False,
):
    """The engine ``cfg["engine"]`` (default ``smc``) for the subject of ``initial_joints``
    (``known_start``: they are a sequence's known first pose, see :data:`ENGINES`).

    Returns:
        ``(engine, body)``: the body model (:func:`eetorch.session.build.build_subject`) turns the
        engine's poses into joints.
    """
    from eetorch.session.build import build_subject

    name = str(cfg.get("engine") or "smc")
    if name not in ENGINES:
        from eetorch.errors import ConfigError

        raise ConfigError(f"engine={name} is invalid: choose one of {', '.join(sorted(ENGINES))}")
    body, theta0, _ = build_subject(cfg, initial_joints)
    cam = camera.to(device=body.device, dtype=body.dtype)
    return ENGINES[name](cfg, body, theta0, cam, background, keypoints, known_start), body


# --------------------------------------------------------------------------------------
# The loop
# --------------------------------------------------------------------------------------


@dataclass
class StreamStep:
    """One tracked frame of :func:`run_stream`.

    Attributes:
        t: the tracked frame's number (0: the start).
        source: the source's frame (index, image, time read, frames dropped before it).
        theta: the pose ``(1, D)``.
        step: the engine's ``TrackStep`` (``None`` for frame 0).
        detection: the detector's :class:`~eetorch.detect.mediapipe.Keypoints` of this frame
            (``None`` without a detector).
        detect_s: the detector's own time on the frame.
        wait_s: time the loop waited for the detection (0 when it was ready).
        track_s: the engine's time on the frame (start or step).
        done: ``time.perf_counter()`` when the pose was out.
    """

    t: int
    source: SourceFrame
    theta: Any
    step: Any
    detection: Any
    detect_s: float
    wait_s: float
    track_s: float
    done: float

    @property
    def latency_s(self) -> float:
        """From reading the frame to its pose."""
        return self.done - self.source.captured


class _NextFrame:
    """How the loop gets frame ``t + 1`` to the detector while frame ``t`` is tracked.

    ``ahead`` (a file, pipelined): read it and submit it before tracking frame ``t``; a worker
    that queues frames (:attr:`DetectorWorker.queues`, the thread) is kept ``ahead`` frames
    ahead (2: it starts frame ``t + 2`` the moment frame ``t + 1`` is done instead of waiting
    while the loop decodes it; the detections, hence the poses, are the same: the detector sees
    every frame in order).
    ``in_time`` (a camera, pipelined): a helper thread takes the newest frame after a delay,
    the engine's recent time less the detector's, so that its detection is ready when the
    engine is and the frame is as recent as it can be (taking it at once would add one
    tracking period to its latency when the engine is the slower stage). ``after`` (no
    detector, or not pipelined): take it once frame ``t`` is tracked.
    A frame that cannot be read is raised by :meth:`get`, after frame ``t`` is out.
    """

    def __init__(
        self,
        feed,
        detector: DetectorWorker | None,
        mode: str,
        max_frames: int | None = None,
        ahead: int = 1,
    ) -> None:
        from collections import deque

        self.feed, self.detector, self.mode = feed, detector, mode
        queues = mode == "ahead" and bool(getattr(detector, "queues", False))
        self.depth = max(1, int(ahead)) if queues else 1
        self._limit = None if max_frames is None else int(max_frames)
        self._ahead: deque = deque()  # ahead: frames t + 1, ... read and submitted (or an error)
        self._taken = 0  # frames taken from the feed
        self._ended = False  # the feed ended, or a frame could not be read
        self._job = None
        self._pool = None
        self._track: list[float] = []
        self._detect: list[float] = []
        if mode == "in_time":
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="eetorch-grab")

    def _take(self, delay: float = 0.0) -> SourceFrame | None:
        if delay > 0:
            time.sleep(delay)
        f = self.feed.next()
        self._taken += 1
        if f is not None and self.detector is not None:
            self.detector.submit(f.image)
        return f

    def _read_ahead(self) -> None:
        """``ahead``: read and submit frames until ``depth`` are in flight (not past the
        feed's end, an unreadable frame or ``max_frames``)."""
        while len(self._ahead) < self.depth and not self._ended:
            if self._limit is not None and self._taken >= self._limit:
                return
            try:
                f = self._take()
            except InputError as err:
                f = err
            self._ended = f is None or isinstance(f, InputError)
            self._ahead.append(f)

    def start(self, detect_s: float) -> None:
        """Frame ``t``'s detection is in; its tracking begins."""
        self._detect = [*self._detect[-8:], detect_s]
        if self.mode == "ahead":
            self._read_ahead()
        elif self.mode == "in_time":
            delay = 0.0
            if len(self._track) >= 2:  # the engine's recent steps, less the detector's time
                track, det = float(np.median(self._track)), float(np.median(self._detect))
                delay = min(max(0.0, 0.9 * track - det), 0.5)
            self._job = self._pool.submit(self._take, delay)

    def get(self, t: int, track_s: float) -> SourceFrame | None:
        """Frame ``t`` is out (after ``track_s``); frame ``t + 1``, submitted, or ``None``."""
        if t > 0:  # the start (frame 0) is not a step
            self._track = [*self._track[-8:], track_s]
        if self.mode == "after":
            return self._take()
        if self.mode == "in_time":
            job, self._job = self._job, None
            return job.result()
        f = self._ahead.popleft() if self._ahead else None
        if isinstance(f, InputError):
            raise f
        return f

    def close(self) -> None:
        if self._job is not None:
            self._job.cancel()
        if self._pool is not None:
            self._pool.shutdown(wait=True)


def run_stream(
    feed,
    engine: Engine,
    *,
    keypoints=None,
    detector: DetectorWorker | None = None,
    view: Callable[[np.ndarray], np.ndarray] | None = None,
    pipelined: bool = True,
    max_frames: int | None = None,
    ahead: int = 2,
) -> Iterator[StreamStep]:
    """Track the frames of ``feed`` with ``engine``, detecting ahead (module docstring).

    With a detector, frame ``t``'s detection is appended to ``keypoints`` before the engine
    tracks frame ``t``, and frame ``t + 1`` is detected meanwhile (``pipelined``): from a file
    it is read at once; from a camera (``feed.live``) it is taken as late as lets its
    detection finish with the engine (:class:`_NextFrame`), and always the newest.

    Args:
        feed: a :class:`FileFeed`, a :class:`CameraFeed` (or anything with their ``next``,
            ``live``).
        engine: :class:`Engine` (reads its keypoints from ``keypoints.term``).
        keypoints: the :class:`~eetorch.session.detector.KeypointStream` the engine reads, or
            ``None`` (an engine without keypoints: no detector runs).
        detector: the detector's worker (needed with ``keypoints``).
        view: the frame the engine tracks from the frame the detector sees (e.g. a resize),
            or ``None`` (the same).
        pipelined: detect frame ``t + 1`` while frame ``t`` is tracked; ``False``: one after
            the other (the same poses from a file, more time).
        max_frames: stop after this many frames.
        ahead: from a file, with a worker that queues frames (the thread), the frames kept
            submitted ahead of the one tracked (1: only the next; 2: the worker never waits
            while the loop reads a frame).

    Yields:
        One :class:`StreamStep` per tracked frame, as soon as its pose is out. The caller owns
        ``feed``, ``engine`` and ``detector`` (closing the generator stops, nothing else).
    """
    if keypoints is not None and detector is None:
        raise ValueError("run_stream: keypoints need a detector")
    detect = keypoints is not None
    if not (detect and pipelined):
        mode = "after"
    else:
        mode = "in_time" if getattr(feed, "live", False) else "ahead"
    nxt = _NextFrame(feed, detector if detect else None, mode, max_frames, ahead)
    try:
        cur = nxt._take()
        t = 0
        while cur is not None:
            kp, det_s, wait = None, 0.0, 0.0
            if detect:
                w0 = time.perf_counter()
                kp = detector.result()
                wait = time.perf_counter() - w0
                det_s = float(kp.seconds_per_frame)
            last = max_frames is not None and t + 1 >= int(max_frames)
            if not last:
                nxt.start(det_s)  # frame t + 1 detected while frame t is tracked
            if detect:
                keypoints.push(kp)
            img = cur.image if view is None else view(cur.image)
            s0 = time.perf_counter()
            if t == 0:
                theta, step = engine.start(img), None
            else:
                step = engine.step(img)
                theta = step.theta
            done = time.perf_counter()
            yield StreamStep(t, cur, theta, step, kp, det_s, wait, done - s0, done)
            if last:
                break
            cur, t = nxt.get(t, done - s0), t + 1
    finally:
        nxt.close()


def resized(image_size: tuple[int, int]) -> Callable[[np.ndarray], np.ndarray]:
    """The resize of :class:`eetorch.data.resize.ResizedFrames` to ``(width, height)`` as a
    ``view`` for :func:`run_stream` / :func:`track_frames` (the detector sees the frames as
    they are, the engine a tracking view's pixels, ``sequence.max_size``)."""
    import cv2

    size = (int(image_size[0]), int(image_size[1]))
    return lambda img: cv2.resize(img, size, interpolation=cv2.INTER_AREA)


def track_frames(
    frames: Iterable[np.ndarray],
    num_frames: int,
    make_engine: Callable[[Any], Engine],
    body,
    *,
    kcfg: Mapping[str, Any] | None = None,
    camera=None,
    initial_joints: np.ndarray | None = None,
    factor: float = 1.0,
    view: Callable[[np.ndarray], np.ndarray] | None = None,
    worker: str = "thread",
    fps: float = 25.0,
    progress: Callable[[int, float], None] | None = None,
    detections=None,
    look_ahead: bool = False,
):
    """A sequence tracked through the pipeline, as :func:`eetorch.inference.smc.track` does.

    Args:
        frames: the frames the detector sees (a sequence's own), frame 0 first.
        num_frames: T.
        make_engine: ``keypoints -> engine`` (the :class:`KeypointTerm` to read, or ``None``).
        body: the engine's body model (joints of the poses).
        kcfg: ``conf/keypoints``; ``None`` or ``source: none``: no detector.
        camera: the tracking camera (the keypoints' pixels); needed with ``kcfg``.
        initial_joints: ``(10, 3)`` the pose of frame 0; needed with ``kcfg``.
        factor: tracking frames over detected frames (``sequence.max_size``), with ``view``
            the resize itself.
        worker: where the detector runs (:data:`WORKERS`).
        fps: the frame rate (for the feed).
        progress: called as ``progress(t, seconds)`` after every frame from 1.
        detections: the detections of ``frames`` made beforehand
            (:class:`~eetorch.detect.mediapipe.Keypoints`, a sequence's cache), replayed
            frame by frame (:class:`~eetorch.detect.sequence.ReplayDetector`) instead of
            detecting again; ``None``: the detector runs (``worker``).
        look_ahead: at the end give the keypoint term the session smoother's root
            (:meth:`~eetorch.session.detector.KeypointStream.look_ahead`).

    Returns:
        :class:`StreamResult` ``(result, keypoints, wall_seconds_per_frame)``: the
        :class:`~eetorch.inference.online.TrackResult` as :func:`~eetorch.inference.smc.track`
        returns it (``frame_seconds`` the engine's steps; an unreadable frame or a failure
        ends it with ``error``, the frames before kept), the :class:`KeypointTerm` built
        (``None`` without keypoints) and the wall-clock seconds between consecutive poses
        after frame 0 (detection included, as far as it did not overlap).
    """
    from eetorch.inference.online import track_result

    ks = det = None
    if uses_detector(kcfg):
        from eetorch.session.detector import KeypointStream

        ks = KeypointStream(kcfg, camera, initial_joints, factor)
        if detections is not None:  # made beforehand: replayed in the loop, no worker needed
            from eetorch.detect.sequence import ReplayDetector

            det = DetectorWorker(lambda: ReplayDetector(detections))
        else:
            det = detector_worker(worker, **detector_settings(kcfg, camera, initial_joints, factor))
    engine = make_engine(None if ks is None else ks.term)
    D = body.dof
    theta = np.full((num_frames, D), np.nan)
    ess = np.full(num_frames, np.nan)
    secs = np.full(num_frames, np.nan)
    error = None
    feed = FileFeed(frames, fps)
    t, out_at = 0, []
    try:
        for s in run_stream(feed, engine, keypoints=ks, detector=det, view=view,
                            max_frames=num_frames):  # fmt: skip
            t = s.t
            out_at.append(s.done)
            theta[t] = s.theta.detach().cpu().double().numpy()[0]
            ess[t] = float(s.step.ess) if s.step is not None else float("nan")
            secs[t] = s.step.seconds if s.step is not None else 0.0
            if progress is not None and t > 0:
                progress(t, secs[t])
        if t + 1 < num_frames:
            error = f"sequence ended at frame {t + 1}, expected {num_frames} frames"
    except InputError as err:  # an unreadable frame: the message names its file and frame
        error = str(err)
    except Exception as err:  # keep what was tracked so far, and the traceback in the log
        log.error("tracking failed after frame %d", t, exc_info=True)
        error = f"frame {t + 1}: {type(err).__name__}: {err}"
    finally:
        feed.close()
        if det is not None:
            det.close()
    if np.isnan(ess[0]):
        ess[0] = float(getattr(engine, "num_particles", np.nan))
    res = track_result(body, theta, ess, secs, error)
    wall = float(np.mean(np.diff(out_at[1:]))) if len(out_at) > 2 else 0.0
    term = None if ks is None else (ks.look_ahead() if look_ahead else ks.term)
    return StreamResult(res, term, wall)


class StreamResult(NamedTuple):
    """What :func:`track_frames` returns."""

    result: Any
    keypoints: Any
    wall_seconds_per_frame: float
