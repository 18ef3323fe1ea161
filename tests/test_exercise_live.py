"""The live session and ``python -m eetorch.live``: a video without a sequence directory, the
report on every way out, the mirrored display, the reliability marks, bad sources as one line."""

import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.live  # noqa: F401  (registers the config resolvers)
from eetorch.data import load_sequence
from eetorch.errors import ConfigError
from eetorch.exercise import live as live_mod
from eetorch.exercise.live import LiveSession, run_live
from eetorch.exercise.overlay import draw_feedback
from eetorch.exercise.reliability import frame_flags, unsure_angles

ROOT = Path(__file__).resolve().parents[1]
CONF = str(ROOT / "conf")
FAST = ["particles=6", "display.window=false", "report.stills=1", "report.all_angles=false"]


def live_cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("exercise_live", overrides=[*FAST, *overrides])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.fixture(scope="module")
def clip(short_sequence, tmp_path_factory):
    """The first 10 frames of the rendered lateral raise as an mp4 (a user's video)."""
    pytest.importorskip("mediapipe")
    seq = load_sequence(short_sequence)
    path = tmp_path_factory.mktemp("clip") / "raise.mp4"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), seq.fps, seq.image_size)
    for i in range(10):
        wr.write(cv2.cvtColor(seq.frames[i], cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def test_video_without_sequence_runs_to_the_end_and_writes_the_report(clip, tmp_path):
    rep = run_live(live_cfg(f"source={clip}", "display=false"), tmp_path)  # the words
    disk = json.loads((tmp_path / "live.json").read_text())
    assert disk == json.loads(json.dumps(rep))
    assert rep["frames"] == 10 and rep["stopped"] == "end of the source" and rep["dropped"] == 0
    assert rep["sequence"] is None and rep["keypoints"] and rep["engine"] == "fit"  # the default
    # where the time goes: per frame the tracking, the overlay, the recording; then the end
    assert rep["track_ms_median"] > 0 and rep["overlay_ms_median"] > 0
    assert rep["encode_ms_per_frame"] > 0 and rep["finish_s"] > 0
    a = rep["assumed"]  # what was assumed, said
    assert (
        a["method"] == "keypoints" and a["camera_source"] == "hfov" and a["reprojection_rel"] < 0.15
    )
    for name in ("report.html", "summary.json", "angles.csv", "repetitions.csv", "poses.npz"):
        assert (tmp_path / name).stat().st_size > 0, name
    # the report's statistics from the session smoother; the causal poses beside them
    online = np.load(tmp_path / "poses_online.npz")["joints3d"]
    smoothed = np.load(tmp_path / "poses.npz")["joints3d"]
    assert online.shape == smoothed.shape and not np.allclose(online[1:], smoothed[1:])
    assert not np.allclose(online[0], smoothed[0])  # a found start is smoothed too (free_start)
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["num_frames"] == 10 and summary["reliability"]["source"]
    rows = read_csv(tmp_path / "angles.csv")
    assert len(rows) == 10 and "unsure" in rows[0]
    cap = cv2.VideoCapture(str(tmp_path / "live.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 10
    cap.release()
    assert "Reliability." in (tmp_path / "report.html").read_text()


def test_stopped_sessions_still_write_the_report(clip, tmp_path, monkeypatch):
    rep = run_live(live_cfg(f"source={clip}", "max_frames=4"), tmp_path / "max")
    assert rep["frames"] == 4 and rep["stopped"] == "max_frames=4"
    assert (tmp_path / "max" / "report.html").is_file()
    from eetorch.exercise import screen

    calls = []
    draw = screen.draw_feedback

    def quit_at_third(*a, **kw):  # Ctrl-C while the third frame is drawn
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return draw(*a, **kw)

    monkeypatch.setattr(screen, "draw_feedback", quit_at_third)
    rep = run_live(live_cfg(f"source={clip}"), tmp_path / "quit")
    assert rep["stopped"] == "interrupted (Ctrl-C)" and rep["frames"] == 3
    summary = json.loads((tmp_path / "quit" / "summary.json").read_text())
    assert summary["num_frames"] == 3 and (tmp_path / "quit" / "report.html").is_file()


def test_mirrored_display_leaves_every_number_unchanged(clip, tmp_path):
    out = {}
    for mirror in (False, True):
        d = tmp_path / str(mirror)
        rep = run_live(live_cfg(f"source={clip}", "max_frames=5", f"display.mirror={mirror}"), d)
        assert rep["mirror"] is mirror
        out[mirror] = d
    assert (out[True] / "angles.csv").read_text() == (out[False] / "angles.csv").read_text()
    a, b = (json.loads((out[m] / "summary.json").read_text()) for m in (False, True))
    for k in ("count", "rom_by_side", "peak_by_side", "symmetry", "reliability"):
        assert a[k] == b[k], k
    pa, pb = (np.load(out[m] / "poses.npz")["joints3d"] for m in (False, True))
    np.testing.assert_array_equal(pa, pb)
    # the picture is mirrored: the skeleton's pixels too (left arm shown on the left)
    c1 = cv2.VideoCapture(str(out[False] / "live.mp4"))
    c2 = cv2.VideoCapture(str(out[True] / "live.mp4"))
    for _ in range(5):
        f1, f2 = c1.read()[1], c2.read()[1]
    H = f1.shape[0]
    band = slice(int(0.25 * H), int(0.6 * H))  # below the text, above the dial
    g1 = (f1[band, :, 1] > 180) & (f1[band, :, 0] < 60) & (f1[band, :, 2] < 60)
    g2 = (f2[band, :, 1] > 180) & (f2[band, :, 0] < 60) & (f2[band, :, 2] < 60)
    assert g1.sum() > 20
    # H.264 (4:2:0) moves a thin line's colour by up to a pixel: matched within one pixel
    d2 = cv2.dilate(g2.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    assert (g1[:, ::-1] & d2).sum() > 0.6 * g1.sum() > (g1 & g2).sum()


def test_sequence_directory_is_still_an_explicit_choice(short_sequence, tmp_path):
    """sequence.path: its camera, start pose and plate; its own frames; the paper's filter."""
    rep = run_live(live_cfg(f"sequence.path={short_sequence}", "max_frames=5", "+experiment=ee25"),
                   tmp_path)  # fmt: skip
    assert rep["frames"] == 5 and rep["assumed"] is None and rep["keypoints"] is False
    assert rep["worker"] is None and rep["space"] == "ee" and rep["particles"] == 6
    assert "reliability" not in json.loads((tmp_path / "summary.json").read_text())


def test_nothing_named_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="nothing to track: give source=0"):
        run_live(live_cfg(), tmp_path)
    with pytest.raises(ConfigError, match="init=neutral needs the empty scene"):
        run_live(live_cfg("source=" + str(ROOT / "README.md"), "init=neutral"), tmp_path)


@pytest.mark.parametrize(
    "source, message",
    [("97", "camera 97 cannot be opened"), ("bad.mp4", "OpenCV cannot open this video")],
    ids=["camera", "unreadable"],
)
def test_bad_source_is_one_line_and_exit_status_2(source, message, tmp_path):
    (tmp_path / "bad.mp4").write_bytes(b"\x00not a video" * 100)
    r = subprocess.run(
        [sys.executable, "-m", "eetorch.live", f"source={source}", f"hydra.run.dir={tmp_path}/o"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
        env={**__import__("os").environ, "PYTHONPATH": str(ROOT)},
    )  # fmt: skip
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("eetorch.live: error: "), r.stderr
    assert message in lines[0]


def test_a_video_without_a_person_is_refused_naming_the_frames(tmp_path):
    """Nobody in the first start.frames frames of a video: one refusal that names the last
    frame tried and how many were, nothing tracked."""
    pytest.importorskip("mediapipe")
    from eetorch.session.init import InitialisationError

    path = tmp_path / "empty.mp4"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (160, 120))
    for _ in range(5):
        wr.write(np.full((120, 160, 3), 90, np.uint8))
    wr.release()
    with pytest.raises(InitialisationError) as err:
        run_live(live_cfg(f"source={path}", "display=false", "start.frames=3"), tmp_path / "o")
    msg = str(err.value)
    assert "frame 2: no person found by MediaPipe Pose; no start found in 3 frames" in msg, msg
    assert not (tmp_path / "o" / "poses.npz").exists()


# --------------------------------------------------------------------------------------
# Reliability marks and the session's memory
# --------------------------------------------------------------------------------------


def detection(conf=None, uv=None, detected=True):
    from eetorch.session.detector import _no_detection

    kp = _no_detection(1, (320, 240))
    c = np.full((1, 10), 0.9) if conf is None else np.asarray(conf, dtype=float)[None]
    u = np.full((1, 10, 2), 100.0) if uv is None else np.asarray(uv, dtype=float)[None]
    from dataclasses import replace

    return replace(kp, confidence=c, uv=u, detected=np.array([detected]))


def test_reliability_flags():
    from eetorch.catalogue import get_exercise
    from eetorch.joints import STANDARD_JOINTS as J

    assert frame_flags(detection(), (320, 240)) == ()
    assert frame_flags(detection(detected=False), (320, 240)) == ("no_person",)
    c = np.full(10, 0.9)
    c[J.index("l_elbow")] = 0.2
    assert frame_flags(detection(conf=c), (320, 240)) == ("l_arm_lost",)
    assert "low_confidence" in frame_flags(detection(conf=np.full(10, 0.3)), (320, 240))
    c[J.index("l_elbow")], c[J.index("l_wrist")] = 0.9, 0.2  # the upper arm seen, the hand not
    assert frame_flags(detection(conf=c), (320, 240)) == ("l_forearm_lost",)
    c[J.index("l_shoulder")] = 0.2  # ... and the shoulder not: the whole arm
    assert frame_flags(detection(conf=c), (320, 240)) == ("l_arm_lost",)
    uv = np.full((10, 2), 100.0)
    uv[J.index("r_wrist")] = (330.0, 50.0)  # beyond the right edge, however confident
    assert frame_flags(detection(uv=uv), (320, 240)) == ("r_forearm_lost",)
    uv[J.index("r_wrist")] = (100.0, 250.0)  # below the picture: a webcam's hanging arm
    assert frame_flags(detection(uv=uv), (320, 240)) == ("r_forearm_lost",)
    uv[J.index("r_elbow")] = (100.0, 245.0)  # the elbow below it too
    assert frame_flags(detection(uv=uv), (320, 240)) == ("r_arm_lost",)
    uv[J.index("r_wrist")] = uv[J.index("r_elbow")] = (100.0, 100.0)
    uv[J.index("head")] = (100.0, -5.0)  # the head above the picture: leaving it
    assert frame_flags(detection(uv=uv), (320, 240)) == ("out_of_frame",)
    uv[J.index("head")] = (100.0, 100.0)
    uv[J.index("pelvis")] = (100.0, 300.0)  # hips below the picture: seated, waist up
    assert frame_flags(detection(uv=uv), (320, 240)) == ()
    step = type("Step", (), {"depth_flip": True})()
    assert frame_flags(None, (320, 240), step=step) == ("depth_flip",)
    abd, wave = get_exercise("shoulder_abduction"), get_exercise("waving")
    assert unsure_angles(("l_arm_lost",), abd) == ("l_shoulder_abduction",)
    assert unsure_angles(("r_arm_lost",), wave) == ("r_elbow_flexion",)  # counted on the right
    assert unsure_angles(("l_arm_lost",), wave) == ()
    # a hand out of view: the upper arm's angles stay sure, the elbow's do not
    assert unsure_angles(("l_forearm_lost", "r_forearm_lost"), abd) == ()
    assert unsure_angles(("r_forearm_lost",), wave) == ("r_elbow_flexion",)
    assert unsure_angles(("l_forearm_lost",), get_exercise("elbow_flexion")) == ("l_elbow_flexion",)
    assert unsure_angles(("l_forearm_lost",), get_exercise("shoulder_flexion")) == ()
    assert unsure_angles(("no_person",), abd) == abd.carriers()


def test_leg_flags_for_the_legs_exercises():
    """A leg exercise's frames are flagged by their hips and knees (visibility, inside the
    picture), and its hips' angles are unsure by the leg flags only; counted on the arms (the
    legs unseen) the arm flags apply again; an arm exercise never gets leg flags."""
    from dataclasses import replace

    from eetorch.catalogue import counted_on, get_exercise
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS as M

    d = detection()
    vis = np.ones((1, 33))
    px = np.full((1, 33, 3), 100.0)
    seen = replace(d, visibility=vis, landmarks_px=px)
    assert frame_flags(seen, (320, 240), legs=True) == ()
    v = vis.copy()
    v[0, M.index("left_knee")] = 0.3
    assert frame_flags(replace(seen, visibility=v), (320, 240), legs=True) == ("l_leg_lost",)
    assert frame_flags(replace(seen, visibility=v), (320, 240)) == ()  # not asked for
    below = px.copy()
    below[0, M.index("right_hip"), 1] = 250.0  # below the picture: seated, waist up
    assert frame_flags(replace(seen, landmarks_px=below), (320, 240), legs=True) == ("r_leg_lost",)
    kr = get_exercise("knee_raise")
    assert unsure_angles(("l_leg_lost",), kr) == ("l_hip_flexion",)
    assert unsure_angles(("l_arm_lost",), kr) == ()
    arms = counted_on(kr, {})[0]  # the legs out of view: the opposite arm's swing
    assert unsure_angles(("l_arm_lost",), arms) == ("l_shoulder_flexion",)
    assert unsure_angles(("low_confidence",), kr) == kr.carriers()


def test_overlay_marks_unsure_angles_and_cues(short_sequence):
    seq = load_sequence(short_sequence)
    from eetorch.catalogue import get_exercise

    ex = get_exercise("shoulder_abduction")
    base = dict(
        t=3, index=3, joints=seq.initial_joints, theta=np.zeros(3),
        angles={"l_shoulder_abduction": 40.0, "r_shoulder_abduction": 42.0}, carrier=41.0,
        count=2, unsure_count=1, new_repetition=False, last_peak=95.0, last_rom=80.0,
        target=90.0, reliability=True, dropped=2, latency_s=0.12, track_s=0.1,
        detect_s=0.02, wait_s=0.0, analysis_s=0.002,
    )  # fmt: skip
    frame = seq.frames[3]
    sure = draw_feedback(frame, live_mod.LiveFrame(**base, flags=(), unsure=()), seq.camera, ex)
    lost = draw_feedback(
        frame, live_mod.LiveFrame(**base, flags=("l_arm_lost",), unsure=("l_shoulder_abduction",)),
        seq.camera, ex,
    )  # fmt: skip
    # a hand out of view where the exercise does not read the forearm: marked, no cue
    hand = draw_feedback(
        frame, live_mod.LiveFrame(**base, flags=("l_forearm_lost",), unsure=()), seq.camera, ex
    )
    elbow = get_exercise("elbow_flexion")
    hand_elbow = draw_feedback(
        frame,
        live_mod.LiveFrame(**base, flags=("l_forearm_lost",), unsure=("l_elbow_flexion",)),
        seq.camera, elbow,
    )  # fmt: skip
    assert sure.shape == frame.shape and (sure != frame).any()
    H = frame.shape[0]
    mid = slice(H // 2 - 20, H // 2 + 20)  # the cue's red banner in the middle
    red = lambda im: ((im[mid, :, 0] > 200) & (im[mid, :, 1] < 80)).sum()  # noqa: E731
    assert red(lost) > 10 * max(1, red(sure))
    assert red(hand) < 2 * max(1, red(sure)) and red(hand_elbow) > 10 * max(1, red(sure))
    orange = lambda im: ((im[..., 0] > 240) & (np.abs(im[..., 1].astype(int) - 160) < 8)  # noqa: E731
                         & (im[..., 2] < 20)).sum()  # fmt: skip
    assert orange(hand) > orange(sure)  # the unseen forearm drawn orange


def reachable_bytes(obj, seen=None) -> int:
    """Bytes of every tensor, array and container element reachable from ``obj``."""
    import collections
    import types

    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, (type, types.ModuleType, types.FunctionType)):
        return 0
    seen.add(id(obj))
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, (str, bytes, int, float, bool, type(None))):
        return 8
    if isinstance(obj, dict):
        return sum(reachable_bytes(k, seen) + reachable_bytes(v, seen) for k, v in obj.items())
    if isinstance(obj, (list, tuple, set, frozenset, collections.deque)):
        return 8 + sum(reachable_bytes(v, seen) for v in obj)
    d = getattr(obj, "__dict__", None)
    return 8 + (reachable_bytes(d, seen) if d is not None else 0)


def test_session_keeps_no_images(short_sequence):
    """Per frame the session keeps its pose and marks for the report (a few hundred bytes),
    never the image (230 kB): the negative control keeps every frame."""
    from eetorch.session.stream import FileFeed

    cfg = live_cfg("particles=4", "+experiment=ee25", "particles=4")
    seq = load_sequence(short_sequence)
    frames = [seq.frames[t] for t in range(8)]

    class Hoarding(LiveSession):
        def _analyse(self, s):
            out = super()._analyse(s)
            self.kept = [*getattr(self, "kept", []), out]
            return out

    for cls, grows in ((LiveSession, False), (Hoarding, True)):
        live = cls(cfg, seq.camera, seq.initial_joints, "waving", seq.fps, seq.background)
        it = live.frames(FileFeed(frames, seq.fps))
        for _ in range(4):
            next(it)
        before = reachable_bytes(live)
        for _ in range(4):
            next(it)
        per_frame = (reachable_bytes(live) - before) / 4
        assert (per_frame > 100_000) == grows, (cls.__name__, per_frame)
        assert per_frame < 2_000 or grows


def test_report_marks_repetitions_the_tracker_was_unsure_of():
    from types import SimpleNamespace as NS

    from eetorch.exercise.report import reliability_summary, unsure_repetitions

    reps = [
        NS(index=1, start=0, end=9),
        NS(index=2, start=10, end=19),
        NS(index=3, start=20, end=29),
    ]
    s = NS(reps=NS(repetitions=reps))
    unsure = np.zeros(30, dtype=bool)
    reasons = [""] * 30
    unsure[12:15] = True  # 3 of rep 2's 10 frames
    for t in range(12, 15):
        reasons[t] = "l_arm_lost" if t < 14 else "l_arm_lost;out_of_frame"
    unsure[25] = True  # 1 of rep 3's 10 frames: at the limit, not more
    reasons[25] = "no_person"
    rel = {"unsure": unsure, "reasons": reasons, "max_unsure_fraction": 0.1}
    marks = unsure_repetitions(s, rel)
    assert list(marks) == [2] and marks[2]["fraction"] == pytest.approx(0.3)
    assert marks[2]["why"] == "l_arm_lost, out_of_frame"  # the most frequent first
    summ = reliability_summary(s, rel)
    assert summ["frames_unsure"] == 4 and summ["repetitions_unsure"] == [2]
    assert summ["frames_by_reason"] == {"l_arm_lost": 3, "out_of_frame": 1, "no_person": 1}
    assert unsure_repetitions(s, None) == {} and reliability_summary(s, None) is None


def test_a_sequences_known_start_calibrates_the_live_fit_as_offline(short_sequence):
    """With a sequence directory the live fit calibrates the detector at frame 0 as the offline
    run does (the two 3-D readings), and its poses equal the offline causal estimate of the same
    engine on the same frames bit for bit; from a found start (``known_start=False``) nothing
    is calibrated."""
    pytest.importorskip("mediapipe")
    from eetorch.detect.sequence import detect_keypoints
    from eetorch.inference.online import run_online
    from eetorch.session.build import keypoint_term, run_smoother
    from eetorch.session.stream import FileFeed, build_engine

    cfg = live_cfg()
    seq = load_sequence(short_sequence)
    frames = [seq.frames[t] for t in range(6)]
    got, sessions = {}, {}
    for known in (True, False):
        live = LiveSession(cfg, seq.camera, seq.initial_joints, "shoulder_abduction", seq.fps,
                           seq.background, known_start=known)  # fmt: skip
        with live.detector("inline") as det:
            out = list(live.frames(FileFeed(iter(frames), seq.fps), det, False))
        got[known] = (np.stack([o.theta for o in out]), live.engine.calibrated)
        sessions[known] = (live, np.stack([o.joints for o in out]))
    assert got[True][1] is not None and len(got[True][1]) == len(frames)
    assert got[False][1] is None
    kp = keypoint_term(cfg["keypoints"], detect_keypoints(frames), seq)
    engine, body = build_engine(cfg, seq.camera, seq.initial_joints, seq.background, kp, True)
    online = run_online(engine, iter(frames), len(frames), body)
    np.testing.assert_array_equal(online.theta, got[True][0])
    # the session's end: the live smoother is the offline run's on the same poses and evidence
    # (the offline term's look-ahead root, the fit's own terms and choices)
    live, joints = sessions[True]
    _, smoothed = live._smoothed(joints, got[True][0])
    cam = seq.camera.to(device=body.device, dtype=body.dtype)
    ref, _ = run_smoother(cfg, body, cam, online, kp, engine, known_start=True)
    np.testing.assert_array_equal(smoothed, ref)
    assert not np.array_equal(smoothed, got[True][0])  # the smoother moved the poses


def test_exercise_on_a_video_reads_no_other_sequence(clip, tmp_path):
    """``python -m eetorch.exercise video=...``: a user's video has no sequence behind it, so
    no ground truth is read (not the embedded default sequence's, which once was, and failed on
    a length other than its 100 frames), and the report's stills are the video's own frames."""
    import eetorch.exercise.__main__  # noqa: F401  (the exercise config's resolvers)
    from eetorch.exercise.__main__ import run_exercise
    from eetorch.exercise.analysis import load_run

    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("exercise", overrides=[f"video={clip}", "exercise=shoulder_abduction",
                                             "outputs.progress=false", "report.stills=1",
                                             "report.all_angles=false"])  # fmt: skip
    cfg = OmegaConf.to_container(cfg, resolve=True)
    summary = run_exercise(cfg, tmp_path)
    assert summary["num_frames"] == 10
    assert summary["meta"]["sequence"] is None and summary.get("truth") is None
    res = load_run(tmp_path / "tracking")
    assert res["sequence_path"] is None and res["video"] == Path(str(clip))
    page = (tmp_path / "report.html").read_text()
    assert "No frames available for stills" not in page
