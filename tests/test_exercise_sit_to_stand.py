"""The sit-to-stand (the chair-stand test): counted on the pelvis's height above the floor."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from system import SHARED_BVH, require_shared_data

from eetorch.angles import body_measures, pelvis_height
from eetorch.catalogue import get_exercise
from eetorch.exercise.analysis import analyse
from eetorch.exercise.prescription import Prescription
from eetorch.exercise.repetitions import ExerciseCounter, find_repetitions
from eetorch.exercise.report import write_report
from eetorch.joints import STANDARD_JOINTS

FPS = 25.0
PELVIS = STANDARD_JOINTS.index("pelvis")


def chair_stands(n: int = 5, seated: float = 0.50, standing: float = 0.90, seed: int = 0):
    """Standard joints ``(T, 10, 3)`` of ``n`` stands from a chair (a raised-cosine rise of
    1.2 s, 1 s standing, a raised-cosine sit of 1.2 s, 1 s seated), ending standing (the
    five-times sit-to-stand test stops there), the rest of the body rigid above the pelvis."""
    rise = seated + (standing - seated) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, 30)))
    z = [np.full(25, seated)]
    for k in range(n):
        z += [rise, np.full(25, standing)]
        if k < n - 1:
            z += [rise[::-1], np.full(25, seated)]
    z = np.concatenate(z)
    rng = np.random.default_rng(seed)
    offsets = rng.normal(0, 0.2, (len(STANDARD_JOINTS), 3))
    offsets[PELVIS] = 0.0
    joints = np.zeros((z.size, len(STANDARD_JOINTS), 3)) + offsets
    joints[:, :, 2] += z[:, None]
    return joints


def test_pelvis_height_is_the_pelvis_height_in_centimetres():
    rng = np.random.default_rng(1)
    J = rng.normal(0, 1, (7, len(STANDARD_JOINTS), 3))
    np.testing.assert_allclose(pelvis_height(J), 100 * J[:, PELVIS, 2])
    assert set(body_measures(J)) == {"pelvis_height"}
    with pytest.raises(ValueError, match="joints must be"):
        pelvis_height(J[:, :5])


def test_five_stands_are_counted_the_last_one_without_sitting_down():
    J = chair_stands(5)
    s = analyse(J, FPS, "sit_to_stand")
    assert s.reps.count == 5 and s.reps.partial == []
    assert [r.rom for r in s.reps.repetitions] == pytest.approx([40.0] * 5, abs=1.0)
    assert [r.peak_angle for r in s.reps.repetitions] == pytest.approx([90.0] * 5, abs=1.0)
    assert s.reps.repetitions[-1].end == J.shape[0] - 1  # the last stand ends the session
    # counted at its return instead, the last stand is only a partial movement
    ex = get_exercise("sit_to_stand", until="return")
    reps, _, partial = find_repetitions(
        s.angles["pelvis_height"], FPS, ex.min_rom, ex.smooth_s, ex.min_interval_s
    )
    assert len(reps) == 4 and len(partial) == 1
    # 1 cm of jitter on every joint changes nothing
    rng = np.random.default_rng(0)
    jit = J + rng.normal(0, 0.01, J.shape)
    assert analyse(jit, FPS, "sit_to_stand").reps.count == 5
    # the streaming counter counts each stand standing: stand k is up at frame 55 + 110 k and
    # counted within 0.8 s (the moving average's lag and STALL_S), not at the next sit
    c = ExerciseCounter(s.exercise, FPS)
    counts = []
    for v in s.angles["pelvis_height"]:
        c.update({"pelvis_height": v})
        counts.append(c.count)
    for k in range(5):
        assert counts[55 + 110 * k - 1] == k and counts[55 + 110 * k + 20] == k + 1, k
    assert c.count == 5 and not c.flush() and c.count == 5
    assert c.last_rom == pytest.approx(40.0, abs=1.5)


def test_a_shift_on_the_seat_is_no_stand():
    """A 15 cm rise while seated (half of the 40 cm stands, beyond the 10 cm hysteresis) is not
    counted, offline or streaming; without ``min_rom_fraction`` it would be."""
    J = chair_stands(3)
    T = J.shape[0]
    bump = np.zeros(T)
    i = 110  # seated (frames 110-134) between the first and the second stand
    bump[i : i + 25] = 0.15 * np.sin(np.linspace(0, np.pi, 25))
    J[:, :, 2] += bump[:, None]
    s = analyse(J, FPS, "sit_to_stand")
    assert s.reps.count == 3
    loose = get_exercise("sit_to_stand", min_rom_fraction=0.0)
    assert analyse(J, FPS, loose).reps.count == 4
    c = ExerciseCounter(s.exercise, FPS)
    for v in s.angles["pelvis_height"]:
        c.update({"pelvis_height": v})
    c.flush()
    assert c.count == 3
    with pytest.raises(ValueError, match="min_rom_fraction"):
        get_exercise("sit_to_stand", min_rom_fraction=1.5)


def test_the_messages_and_the_report_speak_centimetres(tmp_path):
    J = chair_stands(3)
    p = Prescription("sit_to_stand", target_angle=45.0, repetitions=3, tolerance=3.0)
    s = analyse(J, FPS, "sit_to_stand", prescription=p)
    # judged by the rise (40 cm), not by the height reached (90 cm)
    assert s.comparison.verdicts[0].message == "Repetition 1 rose by 40 cm of 45: 5 cm short."
    assert "0 of 3 reached the target of 45 cm (within 3)." in s.comparison.messages
    s2 = analyse(J, FPS, "sit_to_stand")  # the catalogue's target: a 35 cm rise
    assert s2.comparison.messages[1] == "Every repetition reached the target of 35 cm."
    assert not any("degree" in m for m in s.comparison.messages)
    paths = write_report(tmp_path, s, all_angles=False)
    html = paths["report"].read_text()
    assert "peak (cm)" in html and "target 45 cm" in html
    with open(paths["angles"]) as f:
        rows = list(csv.reader(f))
    col = rows[0].index("pelvis_height")
    assert float(rows[1][col]) == pytest.approx(50.0, abs=1e-3)
    assert "3 stands: fewer than five, so no five-times sit-to-stand time." in html
    summary = json.loads(paths["summary"].read_text())
    assert summary["count"] == 3 and summary["exercise_settings"]["unit"] == "cm"
    assert (
        len(summary["chair_stand"]["up_s"]) == 3 and summary["chair_stand"]["five_stands_s"] is None
    )


@pytest.mark.parametrize("clip", ["cmu_14_27", "cmu_14_31", "cmu_14_32"])
def test_the_stands_of_the_motion_capture(clip):
    """The CMU sit-to-stand clips (whole, at 25 fps): as many stands as the true pelvis height
    crosses the midpoint of its range upwards (an independent count)."""
    require_shared_data()
    from eetorch.data.bvh import parse_bvh
    from eetorch.synth.mocap_figure import mocap_clip

    bvh = parse_bvh(SHARED_BVH / f"{clip}.bvh")
    J = mocap_clip(bvh, 0.0, (bvh.num_frames - 1) / bvh.fps, fps=FPS).standard
    z = J[:, PELVIS, 2]
    mid = 0.5 * (z.min() + z.max())
    ups = int(np.sum((z[:-1] < mid) & (z[1:] >= mid)))
    s = analyse(J, FPS, "sit_to_stand")
    assert s.reps.count == ups >= 1
    assert all(r.peak_angle > 85 for r in s.reps.repetitions)  # standing, every time


def test_the_chair_stand_tests_times_and_counts():
    """The five-times sit-to-stand time and the 30-second count against the generator's own
    timing: each stand's rise starts 110 frames after the last (4.4 s), a raised cosine over 30
    frames is 10 % up at 0.205 of it (the onset), halfway at 0.5 and 90 % up at 0.795."""
    from eetorch.exercise.chair_stand import chair_stand

    x10, x90 = (np.arccos(1 - 2 * f) / np.pi for f in (0.1, 0.9))
    onset0 = 25 + 30 * x10
    s = analyse(chair_stands(5), FPS, "sit_to_stand")
    cs = chair_stand(s.reps)
    want_up = [(25 + 110 * k + 30 * x90 - onset0) / FPS for k in range(5)]
    # within two frames (the times are frames of the smoothed curve), the intervals exact
    assert cs.start_s == pytest.approx(onset0 / FPS, abs=0.08)
    assert cs.up_s == pytest.approx(want_up, abs=0.08)
    assert np.diff(cs.up_s) == pytest.approx([4.4] * 4, abs=0.041)
    assert cs.five_stands_s == pytest.approx(want_up[4], abs=0.08)
    assert cs.stands_in_30_s is None  # 20.8 s: too short for the 30-second test
    assert (
        cs.messages()[0]
        == f"Five stands took {cs.five_stands_s:.1f} seconds (the five-times sit-to-stand test)."
    )
    # eight stands over 34 s: the halfway points at 0.35 + 4.4 k s, seven of them within 30 s
    s8 = analyse(chair_stands(8), FPS, "sit_to_stand")
    cs8 = chair_stand(s8.reps)
    assert cs8.halfway_s == pytest.approx(
        [(40 + 110 * k - onset0) / FPS for k in range(8)], abs=0.05
    )
    assert cs8.stands_in_30_s == 7
    assert chair_stand(analyse(chair_stands(3), FPS, "sit_to_stand").reps).five_stands_s is None
    assert chair_stand(analyse(chair_stands(3), FPS, "shoulder_abduction").reps) is None


def test_the_example_prescription_reads():
    from pathlib import Path

    from eetorch.exercise.prescription import load_prescription

    path = (
        Path(__file__).resolve().parents[1]
        / "conf"
        / "exercise_prescriptions"
        / "sit_to_stand.yaml"
    )
    p = load_prescription(path)
    assert (p.exercise, p.repetitions, p.target_angle) == ("sit_to_stand", 5, 35.0)
    s = analyse(chair_stands(5), FPS, "sit_to_stand", prescription=p)
    assert s.comparison.messages[:2] == [
        "You did 5 of 5 repetitions (1 set of 5 prescribed; 1 set done).",
        "Every repetition reached the target of 35 cm.",
    ]


def test_the_live_dial_of_a_stand_has_no_target_tick(short_sequence):
    """The sit-to-stand's target is a rise, not a height: the live dial (the pelvis's height)
    draws no target tick, where an angle's dial does."""
    import eetorch.exercise.live as live_mod
    from eetorch.data import load_sequence
    from eetorch.exercise.overlay import draw_feedback

    seq = load_sequence(short_sequence)
    frame = np.zeros_like(np.asarray(seq.frames[0]))  # black: only the overlay is coloured
    base = dict(
        t=3, index=3, joints=seq.initial_joints, theta=np.zeros(3), carrier=60.0, count=1,
        unsure_count=0, new_repetition=False, last_peak=None, last_rom=None, target=35.0,
        reliability=True, dropped=0, latency_s=0.1, track_s=0.1, detect_s=0.02, wait_s=0.0,
        analysis_s=0.002, flags=(), unsure=(),
    )  # fmt: skip

    def red(ex, angles):
        img = draw_feedback(
            frame, live_mod.LiveFrame(**base, angles=angles), seq.camera, get_exercise(ex)
        )
        H, W = img.shape[:2]
        dial = img[H // 2 :, W // 2 :]  # the dial sits in the lower right corner
        return int(((dial[..., 0] > 200) & (dial[..., 1] < 80) & (dial[..., 2] < 80)).sum())

    assert (
        red("shoulder_abduction", {"l_shoulder_abduction": 60.0, "r_shoulder_abduction": 60.0}) > 0
    )
    assert red("sit_to_stand", {"pelvis_height": 60.0}) == 0


def test_a_stand_that_pauses_half_way_is_one_stand_live_and_offline():
    """A full stand, then one that pauses for a second 15 cm up before it goes on: the pause is
    no stand of its own (under half the largest rise) and the whole rise is counted once, at
    its top, live and offline."""
    seated, standing = 0.50, 0.90
    ramp = lambda a, b, n: a + (b - a) * 0.5 * (1 - np.cos(np.linspace(0, np.pi, n)))  # noqa: E731
    z = np.concatenate([
        np.full(25, seated), ramp(seated, standing, 30), np.full(25, standing),
        ramp(standing, seated, 30), np.full(25, seated),
        ramp(seated, seated + 0.15, 15), np.full(25, seated + 0.15),  # the pause
        ramp(seated + 0.15, standing, 20), np.full(30, standing),
    ])  # fmt: skip
    J = np.zeros((z.size, len(STANDARD_JOINTS), 3))
    J[:, :, 2] = z[:, None]
    s = analyse(J, FPS, "sit_to_stand")
    assert s.reps.count == 2
    assert s.reps.repetitions[1].rom == pytest.approx(40.0, abs=1.5)
    c = ExerciseCounter(s.exercise, FPS)
    counts = []
    for v in s.angles["pelvis_height"]:
        c.update({"pelvis_height": v})
        counts.append(c.count)
    pause_end = 25 + 30 + 25 + 30 + 25 + 15 + 25
    assert counts[pause_end - 1] == 1  # the pause stalled, but was taken back
    assert c.count == 2 and not c.flush()
    assert c.last_rom == pytest.approx(40.0, abs=2.0)


def test_the_live_chair_stand_clock_reads():
    from eetorch.exercise.chair_stand import live_text

    assert live_text(None, ()) == "stand up to start the clock"
    assert live_text(12.34, (1.0, 4.5, 8.0)) == "12.3 s: 3 in 30 s"
    five = (1.0, 3.0, 5.0, 7.0, 9.5, 12.0)
    assert live_text(14.0, five) == "14.0 s: 6 in 30 s   5 stands 9.5 s"
    # after 30 s the count stops at the stands up by then
    assert live_text(33.0, (*five, 28.0, 31.0)) == "7 in 30 s   5 stands 9.5 s"


def test_a_live_session_of_stands_keeps_the_clock():
    """The live session's chair-stand clock (``LiveSession._stand_clock``, fed by its counter as
    each tracked frame does): the stands' tops 4.4 s apart as generated, the clock from the first
    stand's onset, nothing for an angle's exercise."""
    import eetorch.exercise.live as live_mod

    def session(name):
        s = live_mod.LiveSession.__new__(live_mod.LiveSession)  # the counter's part only
        s.exercise, s.fps = get_exercise(name), FPS
        s._counter, s._fallback, s._leg_seen = ExerciseCounter(s.exercise, FPS), None, []
        s._stand0, s._stands = None, []
        return s

    z = 100 * chair_stands(5)[:, PELVIS, 2]
    s = session("sit_to_stand")
    clocks = [s._stand_clock(s.counter.update({"pelvis_height": float(v)})) for v in z]
    assert len(s._stands) == 5
    assert np.diff(s._stands) == pytest.approx([4.4] * 4, abs=0.05)
    first = next(i for i, c in enumerate(clocks) if c is not None)  # counted at the first top
    assert 55 <= first <= 75 and clocks[first] == pytest.approx(s._stands[0], abs=0.5)
    assert clocks[-1] == pytest.approx((len(z) - 1 - s._stand0) / FPS)
    a = session("shoulder_abduction")
    assert a._stand_clock(True) is None and a._stands == []
