"""The streaming pipeline (eetorch.session.stream) and the causal keypoint evidence (eetorch.session.detector).

References: the offline builder (eetorch.session.build.keypoint_term on detect_keypoints of the same
frames), the offline tracker (eetorch.inference.smc.track), the sequential loop (no worker), and
for the camera a fake capture that releases numbered frames at a fixed rate.
"""

import time
from functools import partial
from itertools import islice

import numpy as np
import pytest
import torch
import yaml

from eetorch.data import load_sequence
from eetorch.detect.mediapipe import PoseDetector
from eetorch.detect.sequence import ReplayDetector, detect_keypoints
from eetorch.inference.smc import TrackStep
from eetorch.session.build import keypoint_term
from eetorch.session.detector import KeypointStream
from eetorch.session.stream import (
    CameraFeed,
    DetectorWorker,
    FileFeed,
    ThreadDetector,
    detector_worker,
    run_stream,
    track_frames,
)

pytest.importorskip("mediapipe")

KCFG = yaml.safe_load(open("conf/keypoints/mediapipe.yaml", encoding="utf-8"))
FIELDS = ("uv", "confidence", "world", "pelvis", "root")


@pytest.fixture(scope="module")
def clip(short_sequence):
    """12 frames of the rendered lateral raise, frame 5 blanked (nobody to detect)."""
    seq = load_sequence(short_sequence)
    frames = [seq.frames[i] for i in range(12)]
    frames[5] = np.zeros_like(frames[5])
    return seq, frames, detect_keypoints(frames)


def assert_rows_equal(off, on, T):
    """Every row of two KeypointTerms (arrays and the engines' per-frame tensors) equal."""
    assert len(off) == len(on) == T
    for name in FIELDS:
        a, b = getattr(off, name), getattr(on, name)
        assert (a is None) == (b is None), name
        if a is not None:
            np.testing.assert_array_equal(a, b[:T], err_msg=name)
    for t in range(T):
        fa, fb = off.frame(t), on.frame(t)
        for name in FIELDS:
            x, y = getattr(fa, name), getattr(fb, name)
            assert (x is None) == (y is None), (t, name)
            if x is not None:
                assert torch.equal(torch.nan_to_num(x, 7.0), torch.nan_to_num(y, 7.0)), (t, name)
    assert on.frame(T) is None


@pytest.mark.parametrize(
    "variant",
    [{}, {"world_scale": "frame0", "depth_sigma": 0.1}, {"root": "fixed", "world_weight": 0.0}],
    ids=["default", "frame0_depth", "no_3d"],
)
def test_streaming_keypoints_equal_offline_row_by_row(clip, variant):
    seq, frames, kp = clip
    kcfg = {**KCFG, **variant}
    off = keypoint_term(kcfg, kp, seq)
    ks = KeypointStream(kcfg, seq.camera, seq.initial_joints, capacity=3)  # grows twice
    bare = KeypointStream(kcfg, seq.camera, seq.initial_joints, capacity=3, hips=False)
    with PoseDetector() as det:
        for t, f in enumerate(frames):
            d = det(f)
            assert ks.push(d) == t and bare.push(d) == t
            assert len(ks.term) == t + 1 and ks.term.frame(t + 1) is None  # nothing ahead
    assert_rows_equal(off, ks.term, len(frames))
    # without the hip-line term no frame computes the hips; the rest is the same
    assert bare.term.hips is None and np.isfinite(ks.term.hips[: len(frames)]).any()
    np.testing.assert_array_equal(bare.term.uv, ks.term.uv)
    assert off.root is None or np.isfinite(off.root).all()  # the root is defined throughout
    assert not np.isfinite(ks.term.uv[5]).any() and (ks.term.confidence[5] == 0).all()


def test_streaming_keypoints_equal_offline_resized(clip):
    """Detections on the full frames, tracking at half size (sequence.max_size)."""
    from dataclasses import replace

    from eetorch.data.resize import resize_keypoints

    seq, frames, kp = clip
    f = 0.5
    view = replace(seq, camera=seq.camera.scaled(f))
    off = keypoint_term(KCFG, resize_keypoints(kp, f), view)
    ks = KeypointStream(KCFG, view.camera, seq.initial_joints, factor=f)
    with PoseDetector() as det:
        for fr in frames:
            ks.push(det(fr))
    assert_rows_equal(off, ks.term, len(frames))


def tracker_cfg():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.live  # noqa: F401  (the config resolvers)

    with initialize_config_dir(config_dir=str(__import__("pathlib").Path("conf").resolve()),
                               version_base="1.3"):  # fmt: skip
        cfg = compose("exercise_live", overrides=["particles=6"])
    return OmegaConf.to_container(cfg, resolve=True)


def smc_engines(seq):
    """``(cfg, body, theta0, engine)``: the live config's particle filter on ``seq`` from its
    start pose ``theta0``, ``engine(k)`` built on keypoint term ``k`` (what ``track_frames``
    takes)."""
    from eetorch.session.build import build_subject
    from eetorch.session.stream import _smc_engine

    cfg = tracker_cfg()
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    cam = seq.camera.to(dtype=body.dtype)

    def engine(k):
        return _smc_engine(cfg, body, theta0, cam, seq.background, k)

    return cfg, body, theta0, engine


def test_pipelined_equals_sequential_and_offline(clip):
    """The worker's run gives the poses of the loop without one, bit for bit, and both those of
    the offline tracker on the offline keypoints of the same frames."""
    from eetorch.inference.smc import track

    seq, frames, kp = clip
    cfg, body, theta0, engine = smc_engines(seq)
    cam = seq.camera.to(dtype=body.dtype)
    T = len(frames)
    runs = {}
    for worker in ("inline", "thread", "process"):
        res, term, _ = track_frames(
            frames, T, engine, body, kcfg=cfg["keypoints"], camera=seq.camera,
            initial_joints=seq.initial_joints, worker=worker,
        )  # fmt: skip
        assert res.error is None
        runs[worker] = res
    np.testing.assert_array_equal(runs["thread"].theta, runs["inline"].theta)
    np.testing.assert_array_equal(runs["process"].theta, runs["inline"].theta)
    # the sequential loop itself (detect, then track, no worker) and the offline tracker
    ks = KeypointStream(cfg["keypoints"], seq.camera, seq.initial_joints)
    with DetectorWorker(PoseDetector) as det:
        seq_run = list(run_stream(FileFeed(frames, 25.0), engine(ks.term), keypoints=ks,
                                  detector=det, pipelined=False))  # fmt: skip
    got = np.stack([s.theta.numpy()[0] for s in seq_run])
    np.testing.assert_array_equal(got, runs["thread"].theta)
    sp = engine(None).space
    kw = dict(likelihood=engine(None).likelihood, filter_cfg=engine(None).filter_cfg)
    off = track(iter(frames), T, sp, body, cam, theta0, seq.background, kw["likelihood"], 6,
                kw["filter_cfg"], seed=0, keypoints=keypoint_term(cfg["keypoints"], kp, seq))  # fmt: skip
    np.testing.assert_array_equal(off.theta, runs["thread"].theta)
    np.testing.assert_allclose(off.joints, runs["thread"].joints, atol=1e-6)


def test_resized_view_as_run_tracking_would_call_it(clip):
    """The wiring of eetorch.run (sequence.max_size): detections on the frames as they are,
    tracking on the view; the poses of the offline path (build_keypoints' resize, track)."""
    from eetorch.data.resize import resize_keypoints, tracking_view
    from eetorch.inference.smc import track
    from eetorch.session.build import build_subject
    from eetorch.session.stream import _smc_engine, resized

    seq, frames, kp = clip
    view, f = tracking_view(seq, 160)
    assert f == 0.5
    cfg = tracker_cfg()
    body, theta0, _ = build_subject(cfg, seq.initial_joints)
    cam = view.camera.to(dtype=body.dtype)
    np.testing.assert_array_equal(resized(view.image_size)(frames[1]), view.frames[1])
    T = 5  # frame 5 of the clip is blanked, not the sequence's

    def engine(k):
        return _smc_engine(cfg, body, theta0, cam, view.background, k)

    got = track_frames(
        frames[:T], T, engine, body, kcfg=cfg["keypoints"], camera=view.camera,
        initial_joints=seq.initial_joints, factor=f, view=resized(view.image_size),
    )  # fmt: skip
    e = engine(None)
    kt = keypoint_term(cfg["keypoints"], resize_keypoints(detect_keypoints(frames[:T]), f), view)
    ref = track((view.frames[i] for i in range(T)), T, e.space, body, cam, theta0,
                view.background, e.likelihood, 6, e.filter_cfg, seed=0, keypoints=kt)  # fmt: skip
    np.testing.assert_array_equal(got.result.theta, ref.theta)
    assert got.wall_seconds_per_frame > 0 and got.keypoints.seconds_per_frame > 0


def test_replayed_detections_give_the_detectors_poses(clip):
    """An offline run replays its sequence's detections into the stream
    (``track_frames(detections=...)``, what run_tracking does): frame by frame the rows a
    detector in the loop gives, the same keypoint evidence and the same poses bit for bit; a
    frame more than were detected is refused."""
    from eetorch.detect.sequence import ReplayDetector

    seq, frames, kp = clip
    rep = ReplayDetector(kp)
    for t in range(len(frames)):
        row = rep(None)
        assert len(row) == 1 and row.image_size == kp.image_size
        np.testing.assert_array_equal(row.landmarks_world[0], kp.landmarks_world[t])
        np.testing.assert_array_equal(row.uv[0], kp.uv[t])
        assert bool(row.detected[0]) == bool(kp.detected[t])
    with pytest.raises(IndexError, match="frame 12 asked, 12 detected"):
        rep(None)
    cfg, body, _, engine = smc_engines(seq)
    T = len(frames)
    kw = dict(kcfg=cfg["keypoints"], camera=seq.camera, initial_joints=seq.initial_joints)
    live = track_frames(frames, T, engine, body, worker="inline", **kw)
    replayed = track_frames(frames, T, engine, body, detections=kp, **kw)
    assert live.result.error is None and replayed.result.error is None
    for name in (*FIELDS, "face", "hips"):  # both streaming terms: their first T rows
        a, b = getattr(live.keypoints, name), getattr(replayed.keypoints, name)
        np.testing.assert_array_equal(a[:T], b[:T], err_msg=name)
    np.testing.assert_array_equal(replayed.result.theta, live.result.theta)


@pytest.mark.parametrize("hold_depth", [False, True])
def test_the_session_root_looks_ahead_as_offline(clip, hold_depth):
    """At the session's end the stream's term gets the smoother's look-ahead root
    (``KeypointStream.look_ahead``), row for row the one the offline builder gives: on the
    clip's detections moved sideways 6 px a frame, so the root latches and follows (with the
    depth latched apart too, as the exercise commands latch it)."""
    from eetorch.energy.root import RootFollowConfig

    seq, frames, kp = clip
    T = len(frames)
    shift = 6.0 * np.arange(T)[:, None]
    moved = __import__("dataclasses").replace(
        kp,
        uv=kp.uv + np.stack([shift, 0 * shift], -1),
        landmarks_px=kp.landmarks_px + np.stack([shift, 0 * shift, 0 * shift], -1),
    )
    kcfg = {**KCFG, "root_session_window": 3, "root_hold_depth": hold_depth}
    off = keypoint_term(kcfg, moved, seq)
    ks = KeypointStream(kcfg, seq.camera, seq.initial_joints)
    for t in range(T):
        ks.push(moved.rows(t, t + 1))
    assert ks.term.session_root is None  # the causal rows only, until the session ends
    term = ks.look_ahead()
    assert term is ks.term and ks._follower.latched_at is not None  # the root did follow
    assert ks._follower.split == hold_depth
    np.testing.assert_array_equal(term.session_root, off.session_root)
    np.testing.assert_array_equal(term.root[:T], off.root)
    assert not np.array_equal(off.session_root, off.root)  # it looks ahead: not the causal rows
    ramp = RootFollowConfig.from_keypoints(kcfg).ramp
    assert ramp > 0
    # without a window the smoother reads the causal root
    ks0 = KeypointStream({**kcfg, "root_session_window": 0}, seq.camera, seq.initial_joints)
    for t in range(T):
        ks0.push(moved.rows(t, t + 1))
    assert ks0.look_ahead().session_root is None


def test_unreadable_frame_keeps_the_frames_before(clip):
    from eetorch.errors import InputError

    seq, frames, _ = clip

    def broken():
        yield from frames[:4]
        raise InputError("clip.mp4: frame 4 cannot be decoded")

    class Engine:
        def start(self, f):
            return torch.zeros(1, body.dof)

        def step(self, f):
            return TrackStep(0, torch.ones(1, body.dof), 1.0, 0.0)

    from eetorch.session.build import build_subject

    body = build_subject(tracker_cfg(), seq.initial_joints)[0]
    res, _, _ = track_frames(broken(), 8, lambda k: Engine(), body)
    assert "frame 4 cannot be decoded" in res.error
    assert np.isfinite(res.theta[:4]).all() and np.isnan(res.theta[4:]).all()


class _CountingThread(ThreadDetector):
    """The thread worker, counting the frames submitted to it."""

    def __init__(self, make):
        self.submitted = 0
        super().__init__(make)

    def submit(self, frame):
        self.submitted += 1
        super().submit(frame)


def _recording_engine(body, log, det):
    class Engine:
        def start(self, f):
            log.append(det.submitted)
            return torch.zeros(1, body.dof)

        def step(self, f):
            log.append(det.submitted)
            return TrackStep(0, torch.ones(1, body.dof), 1.0, 0.0)

    return Engine()


@pytest.mark.parametrize("max_frames,ahead", [(None, 2), (7, 2), (None, 1)])
def test_file_frames_are_read_two_ahead_for_the_thread(clip, max_frames, ahead):
    """From a file the thread worker is kept two frames ahead of the one being tracked (it starts
    frame t + 2 the moment t + 1 is done, not after the loop has decoded it; ``ahead=1``: only
    the next), never past the end or max_frames, and every frame's detection still reaches the
    evidence in order."""
    from eetorch.session.build import build_subject

    seq, frames, kp = clip
    body = build_subject(tracker_cfg(), seq.initial_joints)[0]
    T = len(frames) if max_frames is None else max_frames
    read = []

    def source():
        for i, f in enumerate(frames):
            read.append(i)
            yield f

    ks = KeypointStream(KCFG, seq.camera, seq.initial_joints)
    log = []
    with _CountingThread(lambda: ReplayDetector(kp)) as det:
        steps = list(run_stream(FileFeed(source(), 25.0), _recording_engine(body, log, det),
                                keypoints=ks, detector=det, max_frames=max_frames,
                                ahead=ahead))  # fmt: skip
    assert [s.t for s in steps] == list(range(T))
    # when frame t is tracked, frames up to t + ahead were submitted, capped at T
    assert log == [min(t + 1 + ahead, T) for t in range(T)]
    assert read == list(range(T)) if max_frames else read == list(range(len(frames)))
    for t in range(T):  # each step got its own frame's detection
        np.testing.assert_array_equal(steps[t].detection.uv, kp.uv[t : t + 1])


def test_unreadable_frame_with_the_detector_two_ahead(clip):
    """An unreadable frame read ahead by the thread worker ends the stream only after every
    frame before it is tracked (the same frames out as a loop that reads one at a time)."""
    from eetorch.errors import InputError
    from eetorch.session.build import build_subject

    seq, frames, kp = clip
    body = build_subject(tracker_cfg(), seq.initial_joints)[0]

    def broken():
        yield from frames[:6]
        raise InputError("clip.mp4: frame 6 cannot be decoded")

    for worker in (_CountingThread, DetectorWorker):
        ks = KeypointStream(KCFG, seq.camera, seq.initial_joints)
        out = []
        with worker(lambda: ReplayDetector(kp)) as det:
            det.submitted = 0
            engine = _recording_engine(body, [], det)
            with pytest.raises(InputError, match="frame 6 cannot be decoded"):
                for s in run_stream(FileFeed(broken(), 25.0), engine, keypoints=ks,
                                    detector=det, pipelined=worker is not DetectorWorker):  # fmt: skip
                    out.append(s.t)
        assert out == list(range(6)), worker


@pytest.mark.parametrize("follow", [False, True], ids=["pose", "subject"])
def test_warmed_up_detector_detects_the_same(clip, follow):
    """A worker warmed up on a blank frame before the first (the live command starts it while
    the tracker is built) gives the detections of one that is not, bit for bit: MediaPipe's
    video mode has nothing to track or smooth after a frame without a person; with the subject
    followed, the blanked frame 5 also runs the crop's detector."""
    from eetorch.detect.subject import SubjectDetector, initial_region

    seq, frames, _ = clip
    warmed = []
    base = SubjectDetector if follow else PoseDetector

    class Detector(base):  # the real detector, noting its warm-ups
        def warm_up(self, size):
            warmed.append(tuple(size))
            super().warm_up(size)

    if follow:
        make = partial(Detector, np.asarray(initial_region(seq.camera, seq.initial_joints)))
    else:
        make = Detector
    size = tuple(frames[0].shape[1::-1])
    got = {}
    for warm in (None, size):
        with ThreadDetector(make, warm) as det:
            for f in frames:
                det.submit(f)
            got[warm] = [det.result() for _ in frames]
    assert warmed == [size]  # the warmed worker's detector only, before its first frame
    for a, b in zip(got[None], got[size]):
        for name in ("uv", "confidence", "detected", "landmarks_px", "visibility",
                     "landmarks_world"):  # fmt: skip
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    assert not got[None][5].detected[0]  # the blank frame: nobody (the crop tried too)


# --------------------------------------------------------------------------------------
# A live camera: the newest frame, the drops counted
# --------------------------------------------------------------------------------------


class PacedCapture:
    """A fake cv2.VideoCapture: frame i (its number in the first pixels) released at i * period."""

    def __init__(self, n: int, period: float):
        self.n, self.period, self.i = n, period, 0
        self.t0 = time.perf_counter()

    def read(self):
        if self.i >= self.n:
            return False, None
        wait = self.t0 + self.i * self.period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        img = np.zeros((24, 32, 3), np.uint8)
        img[0, 0] = (self.i % 256, self.i // 256, 0)  # BGR; the feed converts to RGB
        self.i += 1
        return True, img

    def release(self):
        pass


def number(img) -> int:
    return int(img[0, 0, 2]) + 256 * int(img[0, 0, 1])


class SlowEngine:
    """Takes ``delay`` per frame; notes which frame it got and the newest the camera had read."""

    def __init__(self, feed, delay: float):
        self.feed, self.delay, self.seen = feed, delay, []

    def start(self, frame):
        self.seen.append((number(frame), self.feed.read - 1))
        return torch.zeros(1, 2)

    def step(self, frame):
        self.seen.append((number(frame), self.feed.read - 1))
        time.sleep(self.delay)
        return TrackStep(len(self.seen) - 1, torch.zeros(1, 2), 1.0, self.delay)


class FakeKeypoints:
    def __init__(self):
        self.rows = []

    def push(self, kp):
        self.rows.append(kp)


class SleepyDetector:
    def __init__(self, delay=0.01):
        self.delay = delay

    def __call__(self, frame):
        time.sleep(self.delay)
        return type("Det", (), {"seconds_per_frame": self.delay, "number": number(frame)})()

    def close(self):
        pass


@pytest.mark.parametrize("with_detector", [False, True], ids=["engine_only", "detector_thread"])
def test_paced_camera_takes_the_newest_frame_and_counts_drops(with_detector):
    n, period, delay = 120, 0.004, 0.03  # the camera at 250 fps, the engine at ~33
    feed = CameraFeed(PacedCapture(n, period), 250.0)
    engine = SlowEngine(feed, delay)
    kw = {}
    if with_detector:
        kw = {"keypoints": FakeKeypoints(), "detector": ThreadDetector(SleepyDetector)}
    try:
        steps = list(run_stream(feed, engine, **kw))
    finally:
        feed.close()
        if with_detector:
            kw["detector"].close()
    idx = [s.source.index for s in steps]
    assert idx == [number(s.source.image) for s in steps] == [i for i, _ in engine.seen]
    assert all(b > a for a, b in zip(idx, idx[1:]))
    # every frame read is either tracked or counted as dropped, each drop a gap in the numbers
    assert [s.source.dropped for s in steps[1:]] == [b - a - 1 for a, b in zip(idx, idx[1:])]
    assert feed.dropped == sum(s.source.dropped for s in steps) == idx[-1] + 1 - len(idx)
    assert feed.dropped > len(idx)  # the loop was slower than the camera
    # the newest: when tracking began, the camera had read at most the frames that came
    # during its detection (none without a detector), not those of a whole tracking period
    behind = np.array([newest - i for i, newest in engine.seen])
    allowed = 1 + (0.01 / period if with_detector else 0)
    assert np.median(behind) <= allowed < 0.7 * delay / period, behind
    if with_detector:  # each tracked frame's detection, in order, was there before its step
        assert [d.number for d in kw["keypoints"].rows] == idx


def test_camera_that_cannot_be_opened_is_an_input_error():
    from eetorch.session.stream import SourceError, open_source

    with pytest.raises(SourceError, match="camera 97 cannot be opened"):
        open_source(97)
    with pytest.raises(SourceError, match="no such video"):
        open_source("/nonexistent/clip.mp4")


def test_worker_modes_and_errors():
    with pytest.raises(ValueError, match="stream.worker"):
        detector_worker("gpu")

    class Failing:
        def __call__(self, frame):
            raise RuntimeError("boom")

        def close(self):
            pass

    w = ThreadDetector(Failing)
    w.submit(np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(RuntimeError, match="boom"):
        w.result()
    w.close()


def test_file_feed_delivers_every_frame_in_order(clip):
    _, frames, _ = clip
    feed = FileFeed(iter(frames), 25.0)
    got = list(iter(feed.next, None))
    assert [f.index for f in got] == list(range(len(frames))) and feed.dropped == 0
    assert all(f.image is fr for f, fr in zip(got, frames))
    assert list(islice(iter(feed.next, None), 1)) == []
