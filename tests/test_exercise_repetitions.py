"""Repetition counting: synthetic angle curves with noise, missed and partial repetitions;
the catalogue's modes; every benchmark exercise from its ground-truth poses."""

import inspect

import numpy as np
import pytest
import torch

from eetorch.angles import clinical_angles
from eetorch.catalogue import CATALOGUE, get_exercise
from eetorch.exercise.repetitions import (
    ExerciseCounter,
    RepetitionCounter,
    exercise_repetitions,
    find_repetitions,
)
from eetorch.synth.motions import EXERCISES as SYNTH_EXERCISES

FPS = 25.0


def bumps(amps, period=2.0, rest=10.0, gap=0.0, fps=FPS, hold=1.0):
    """Raised-cosine repetitions of the given amplitudes (0 = a missed one) on a rest angle."""
    n = int(round((2 * hold + len(amps) * (period + gap)) * fps))
    t = np.arange(n) / fps
    y = np.full(n, rest)
    for k, a in enumerate(amps):
        t0 = hold + k * (period + gap)
        u = (t - t0) / period
        inside = (u > 0) & (u < 1)
        y[inside] += a * (0.5 - 0.5 * np.cos(2 * np.pi * u[inside]))
    return y


def noisy(y, sigma, seed):
    rng = np.random.default_rng(seed)
    jitter = rng.normal(0, sigma, y.size)
    jitter[rng.random(y.size) < 0.03] += rng.normal(0, 4 * sigma, 1)  # occasional spikes
    return y + jitter


@pytest.mark.parametrize("seed", range(5))
def test_count_and_rom_with_noise(seed):
    amps = [80, 90, 70, 85, 95]
    y = noisy(bumps(amps), sigma=3.0, seed=seed)
    reps, smoothed, partial = find_repetitions(y, FPS, min_rom=30)
    assert len(reps) == 5 and partial == []
    assert [r.index for r in reps] == [1, 2, 3, 4, 5]
    for r, a in zip(reps, amps):
        assert r.rom == pytest.approx(a, abs=6.0)  # min/max of noise: a few degrees of bias
        assert r.peak_angle == pytest.approx(10 + a, abs=6.0)
        assert r.start < r.peak < r.end
        assert 1.2 < r.duration_s < 2.1  # onset/return at 10 % of a 2 s raised cosine: 1.6 s
        assert r.rise_s == pytest.approx(r.return_s, abs=0.3)
    assert smoothed.shape == y.shape


def test_rom_and_duration_exact_without_noise():
    reps, _, _ = find_repetitions(bumps([60, 60]), FPS, min_rom=20, smooth_s=0.0)
    assert [r.rom for r in reps] == pytest.approx([60, 60], abs=1e-9)
    # raised cosine: within 10 % of the rise between u = 0.1024 and 0.8976 of the period
    d = (1 - 2 * np.arccos(1 - 2 * 0.1) / (2 * np.pi)) * 2.0
    assert reps[0].duration_s == pytest.approx(d, abs=2.5 / FPS)


def test_missed_repetition_and_small_movement_are_not_counted():
    y = noisy(bumps([80, 0, 80, 15, 80]), sigma=2.0, seed=1)
    reps, _, _ = find_repetitions(y, FPS, min_rom=30)
    assert len(reps) == 3
    # a half repetition above the threshold counts, with its own (small) range of motion
    reps, _, _ = find_repetitions(bumps([80, 40, 80]), FPS, min_rom=30)
    assert [round(r.rom) for r in reps] == [80, 40, 80]


def test_unfinished_last_repetition_is_partial():
    y = bumps([80, 80, 80])
    cut = y[: int(round((1.0 + 2 * 2.0 + 1.3) * FPS))]  # ends just after the third peak
    reps, _, partial = find_repetitions(cut, FPS, min_rom=30)
    assert len(reps) == 2 and len(partial) == 1
    # a repetition still on its way up gives no peak at all
    reps, _, partial = find_repetitions(y[: int(round(5.6 * FPS))], FPS, min_rom=30)
    assert len(reps) == 2 and partial == []


def test_nan_gaps_are_bridged():
    y = noisy(bumps([80, 80, 80]), 2.0, 3)
    y[60:64] = np.nan
    reps, _, _ = find_repetitions(y, FPS, min_rom=30)
    assert len(reps) == 3


def test_errors():
    with pytest.raises(ValueError, match="fps"):
        find_repetitions(np.zeros(10), 0.0, 10)
    with pytest.raises(ValueError, match="min_rom"):
        find_repetitions(np.zeros(10), FPS, 0)
    with pytest.raises(KeyError, match="unknown exercise"):
        get_exercise("no_such_exercise")
    with pytest.raises(KeyError, match="carrier"):
        exercise_repetitions({"x": np.zeros(5)}, FPS, get_exercise("waving"))


@pytest.mark.parametrize("seed", range(4))
def test_streaming_counter_agrees_with_offline(seed):
    y = noisy(bumps([80, 0, 60, 90, 45, 80]), 3.0, seed)
    reps, _, _ = find_repetitions(y, FPS, min_rom=30)
    c = RepetitionCounter(30.0, window=4)
    done = [c.update(v) for v in y]
    assert c.count == len(reps) == 5
    assert sum(done) == 5
    assert c.last_rom == pytest.approx(reps[-1].rom, abs=8.0)


def test_streaming_counter_skips_nan_and_keeps_constant_state():
    c = RepetitionCounter(10.0, window=1)
    for v in [0, np.nan, 20, 30, np.nan, 5, 0]:
        c.update(v)
    assert c.count == 1 and c.last_rom == 30.0
    c = RepetitionCounter(10.0, window=3)
    for v in np.tile([0.0, 40.0], 500):
        c.update(v)
    assert len(c._buf) == 3


def test_modes_bilateral_alternating_axial():
    base = bumps([80, 80, 80])
    zero = np.full_like(base, 10.0)
    # bilateral: the right arm lags and reaches less; one repetition each, both sides reported
    ang = {"l_shoulder_abduction": base, "r_shoulder_abduction": 10 + 0.7 * (base - 10)}
    res = exercise_repetitions(ang, FPS, get_exercise("shoulder_abduction"))
    assert res.count == 3
    assert res.repetitions[0].sides["l"]["rom"] == pytest.approx(80, abs=1)
    assert res.repetitions[0].sides["r"]["rom"] == pytest.approx(56, abs=1)
    sym = res.symmetry()
    assert sym["difference"] == pytest.approx(24, abs=1.5)
    assert sym["ratio_pct"] == pytest.approx(70, abs=1.5)
    # alternating: left raises in the first half, right in the second
    n = base.size
    left, right = bumps([80, 80, 0]), bumps([0, 0, 80])
    res = exercise_repetitions(
        {"l_shoulder_flexion": left, "r_shoulder_flexion": right}, FPS, get_exercise("reach_across")
    )
    assert res.count == 3 and [r.side for r in res.repetitions] == ["l", "l", "r"]
    # axial: turns to the left (+) and right (-) in turn, each a repetition
    sign = np.repeat([1, -1, 1], n // 3 + 1)[:n]
    turn = sign * (bumps([35, 35, 35], rest=0.0))
    res = exercise_repetitions({"trunk_rotation": turn}, FPS, get_exercise("trunk_rotation"))
    assert res.count == 3 and [r.side for r in res.repetitions] == ["l", "r", "l"]
    assert [r.rom for r in res.repetitions] == pytest.approx([35, 35, 35], abs=1)
    # the streaming counter of each mode agrees
    c = ExerciseCounter(get_exercise("trunk_rotation"), FPS)
    for v in turn:
        c.update({"trunk_rotation": v})
    assert c.count == 3
    del zero


def test_alternating_sides_take_turns():
    """An alternating exercise: a smaller rise of the other arm during a repetition (the other
    arm seen moving with it) is not a repetition of its own; turns that follow each other,
    even touching in time, and equal rises of both arms together all count."""
    ex = get_exercise("reach_across")
    right = bumps([0, 90, 0, 90])
    left = bumps([90, 40, 90, 0])  # the 40 rides on the right arm's first repetition
    res = exercise_repetitions({"l_shoulder_flexion": left, "r_shoulder_flexion": right}, FPS, ex)
    assert [r.side for r in res.repetitions] == ["l", "r", "l", "r"]
    assert [r.rom for r in res.repetitions] == pytest.approx([90, 90, 90, 90], abs=1)
    # the same without the follow-through: the same four
    plain = bumps([90, 0, 90, 0])
    res2 = exercise_repetitions({"l_shoulder_flexion": plain, "r_shoulder_flexion": right}, FPS, ex)
    assert res2.count == 4
    # both arms raised together, equally: neither covers the other
    both = bumps([90, 90])
    res3 = exercise_repetitions({"l_shoulder_flexion": both, "r_shoulder_flexion": both}, FPS, ex)
    assert res3.count == 4
    # the streaming counter (the live count) applies the same rule, causally
    for lt, rt, want in ((left, right, 4), (plain, right, 4), (both, both, 4)):
        c = ExerciseCounter(ex, FPS)
        for a, b in zip(lt, rt):
            c.update({"l_shoulder_flexion": a, "r_shoulder_flexion": b})
        c.flush()
        assert c.count == want
        assert c.last_rom == pytest.approx(90, abs=2)
    # without the rule the follow-through would count as a fifth
    sides = [RepetitionCounter(ex.min_rom, c.counters["l_shoulder_flexion"]._buf.maxlen)
             for _ in range(2)]  # fmt: skip
    for a, b in zip(left, right):
        sides[0].update(a), sides[1].update(b)
    assert sides[0].count + sides[1].count == 5


def _true_repetitions(name):
    from eetorch.synth.motions import EXERCISES

    n = inspect.signature(EXERCISES[name]).parameters["repetitions"].default
    return 2 * n if name == "alternating_arm_raises" else n  # raises per arm


@pytest.fixture(scope="module")
def body():
    from eetorch.body import BodyModel

    return BodyModel(dtype=torch.float64)


# the exercises the synthetic suite animates (the sit-to-stand and the captured sessions'
# exercises have no render: tests/test_exercise_sit_to_stand.py, tests/test_catalogue_captured.py)
@pytest.mark.parametrize("name", sorted(n for n in CATALOGUE if n in SYNTH_EXERCISES))
def test_benchmark_exercises_from_ground_truth_poses(body, name):
    """Every exercise of the benchmark, its ground-truth poses (FK of the motion): exact counts."""
    from eetorch.synth.motions import make_motion

    th = make_motion(name, body, fps=FPS, seed=3)
    pts = body.points(th)[:, body.standard_index].numpy()
    ang = clinical_angles(pts, th.numpy(), body.dof_names)
    ex = get_exercise(name)
    res = exercise_repetitions(ang, FPS, ex)
    assert res.count == _true_repetitions(name), [r.peak_angle for r in res.repetitions]
    assert res.partial == []
    stream = ExerciseCounter(ex, FPS)
    for t in range(th.shape[0]):
        stream.update({k: v[t] for k, v in ang.items()})
    assert stream.count == res.count
    # with sensor-like jitter on the joints (1 cm) the count does not change
    rng = np.random.default_rng(0)
    jit = pts + rng.normal(0, 0.01, pts.shape)
    ang_j = clinical_angles(jit, th.numpy(), body.dof_names)
    assert exercise_repetitions(ang_j, FPS, ex).count == res.count
