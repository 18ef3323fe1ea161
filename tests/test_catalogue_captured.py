"""The exercises of the captured sessions in the catalogue (issue 29, item 2): jumping jacks,
toe touches, knee raises, marching and squats.

Their carriers on hand-built poses against the angles the poses were built with; their counts
on synthetic carrier curves of N repetitions, offline and streaming; the messages; the mocap6
labels mapped onto the catalogue (the others skipped by name); the example prescriptions."""

from pathlib import Path

import numpy as np
import pytest

from eetorch.angles import body_measures, clinical_angles
from eetorch.catalogue import (
    CATALOGUE,
    MOCAP6_EXERCISES,
    Exercise,
    catalogue_exercise,
    catalogue_labels,
    get_exercise,
)
from eetorch.data.labels import MOCAP6_CODES, segments_from_codes
from eetorch.exercise.analysis import analyse
from eetorch.exercise.prescription import (
    Prescription,
    compare,
    default_prescription,
    load_prescription,
)
from eetorch.exercise.repetitions import ExerciseCounter, exercise_repetitions

FPS = 30.0
NEW = ("jumping_jacks", "toe_touch", "toe_touch_one_hand", "knee_raise", "marching", "squat")
PRESCRIPTIONS = Path(__file__).resolve().parents[1] / "conf" / "exercise_prescriptions"


# -- hand-built poses -----------------------------------------------------------------------


def pose(
    yaw=0.0, trunk=0.0, pelvis_z=0.95, arm=((0.0, 0.0), (0.0, 0.0)), elbow=(0.0, 0.0)
) -> np.ndarray:
    """Standard joints ``(10, 3)`` built from angles in degrees, by rotations alone.

    ``yaw``: the body's heading about the vertical (0 facing +x); ``trunk``: the trunk axis
    tilted forward from the vertical; ``arm[k] = (elevation, plane)`` of the left (k = 0) and
    the right arm: the humerus turned from hanging along the trunk by ``elevation``, towards
    the side (``plane`` 0) or forward (``plane`` 90); ``elbow[k]``: the forearm bent forward
    from the humerus's line (degrees) about the trunk's left axis.
    """
    r = np.radians
    up = np.array([0.0, 0.0, 1.0])
    fwd = np.array([np.cos(r(yaw)), np.sin(r(yaw)), 0.0])
    left = np.cross(up, fwd)
    u = np.cos(r(trunk)) * up + np.sin(r(trunk)) * fwd  # trunk axis, tilted forward
    x = np.cos(r(trunk)) * fwd - np.sin(r(trunk)) * up  # trunk's forward axis, tilted with it
    pelvis = np.array([0.3, -0.2, pelvis_z])
    thorax = pelvis + 0.45 * u
    neck, head = thorax + 0.08 * u, thorax + 0.25 * u
    out = {"pelvis": pelvis, "thorax": thorax, "neck": neck, "head": head}
    for k, (s, sign) in enumerate((("l", 1.0), ("r", -1.0))):
        elev, plane = (r(a) for a in arm[k])
        out_dir = np.cos(plane) * sign * left + np.sin(plane) * x
        h = -np.cos(elev) * u + np.sin(elev) * out_dir
        sh = thorax + sign * 0.18 * left
        el = sh + 0.30 * h
        b = r(elbow[k])
        # the forearm bent by b within the plane of h and the trunk's forward axis
        perp = x - np.dot(x, h) * h
        perp = perp / np.linalg.norm(perp) if np.linalg.norm(perp) > 1e-9 else u
        f = np.cos(b) * h + np.sin(b) * perp
        out[f"{s}_shoulder"], out[f"{s}_elbow"], out[f"{s}_wrist"] = sh, el, el + 0.25 * f
    from eetorch.joints import STANDARD_JOINTS

    return np.stack([out[n] for n in STANDARD_JOINTS])


def _angles(frames) -> dict[str, np.ndarray]:
    J = np.stack(frames)
    return {**clinical_angles(J), **body_measures(J)}


@pytest.mark.parametrize("yaw", [0.0, 37.0, -120.0])
@pytest.mark.parametrize("elev,plane", [(0, 0), (45, 0), (90, 30), (120, 0), (150, 60), (170, 90)])
def test_jumping_jacks_carrier_is_the_built_elevation(yaw, elev, plane):
    """shoulder_elevation (the jumping jacks' carrier) is the humerus's turn from the trunk's
    downward axis, whatever its plane and the body's heading."""
    a = _angles([pose(yaw=yaw, arm=((elev, plane), (elev / 2, 90 - plane)))])
    assert a["l_shoulder_elevation"][0] == pytest.approx(elev, abs=1e-9)
    assert a["r_shoulder_elevation"][0] == pytest.approx(elev / 2, abs=1e-9)


@pytest.mark.parametrize("yaw", [0.0, 90.0, 200.0])
@pytest.mark.parametrize("trunk", [-15.0, 0.0, 30.0, 60.0, 85.0, 100.0])
def test_toe_touch_carrier_is_the_built_trunk_tilt(yaw, trunk):
    """trunk_flexion (the toe touches' carrier) is the trunk axis's forward tilt from the
    vertical, past 90 degrees too (a toe touch with straight knees reaches 100)."""
    a = _angles([pose(yaw=yaw, trunk=trunk, arm=((80, 90), (80, 90)))])
    assert a["trunk_flexion"][0] == pytest.approx(trunk, abs=1e-9)


@pytest.mark.parametrize("yaw", [0.0, -60.0])
@pytest.mark.parametrize("swing", [-40.0, -10.0, 0.0, 25.0, 60.0, 110.0])
def test_knee_raise_carrier_is_the_built_arm_swing(yaw, swing):
    """shoulder_flexion (the knee raises' and marching's carrier: the opposite arm's swing) is
    the humerus's turn forward (+) or backward (-) in the sagittal plane, elbow bent or not."""
    plane = 90.0 if swing >= 0 else -90.0
    a = _angles([pose(yaw=yaw, arm=((abs(swing), plane), (0.0, 0.0)), elbow=(60.0, 0.0))])
    assert a["l_shoulder_flexion"][0] == pytest.approx(swing, abs=1e-9)
    assert a["r_shoulder_flexion"][0] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("z", [0.31, 0.6, 0.95])
def test_squat_carrier_is_the_pelvis_height_in_cm(z):
    a = _angles([pose(pelvis_z=z, trunk=30.0)])
    assert a["pelvis_height"][0] == pytest.approx(100.0 * z, abs=1e-9)


# -- counting ---------------------------------------------------------------------------------


def bumps(n, amp, period, base=0.0, fps=FPS, hold=1.0, phase=0.0):
    """``n`` raised-cosine repetitions of height ``amp`` on ``base``, one per ``period`` s,
    starting ``phase`` s late, between ``hold`` s of rest."""
    t = np.arange(int(round((2 * hold + (n + 1) * period) * fps))) / fps
    y = np.full(t.size, base, dtype=np.float64)
    for k in range(n):
        v = (t - hold - phase - k * period) / period
        inside = (v > 0) & (v < 1)
        y[inside] += amp * 0.5 * (1 - np.cos(2 * np.pi * v[inside]))
    return y


def _stream(ex: Exercise, curves: dict[str, np.ndarray]) -> ExerciseCounter:
    c = ExerciseCounter(ex, FPS)
    T = len(next(iter(curves.values())))
    for t in range(T):
        c.update({k: v[t] for k, v in curves.items()})
    c.flush()
    return c


def _curves(name: str, n: int, rng) -> tuple[dict[str, np.ndarray], list[str]]:
    """Carrier curves of ``n`` repetitions of ``name`` with 1-degree (1 cm) noise, and the
    sides the repetitions belong to."""
    e = get_exercise(name)
    if name == "jumping_jacks":
        y = bumps(n, 130.0, 0.8, base=10.0)
        c = {"l_shoulder_elevation": y, "r_shoulder_elevation": y + 3.0}
        sides = ["both"] * n
    elif name.startswith("toe_touch"):
        c = {"trunk_flexion": bumps(n, 85.0, 3.0, base=-3.0)}
        sides = ["both"] * n
    elif name == "squat":
        c = {"pelvis_height": 95.0 - bumps(n, 45.0, 3.0)}  # down 45 cm and up again
        sides = ["both"] * n
    else:  # knee raise / marching: the thighs rise in turn, 5 up to 75 degrees
        period = 2.0 if name == "knee_raise" else 1.2
        c = _in_turn("hip_flexion", n, period, 5.0, 70.0)
        sides = ["l" if k % 2 == 0 else "r" for k in range(n)]
    assert set(c) == set(e.carriers())
    return {k: v + rng.normal(0.0, 1.0, v.size) for k, v in c.items()}, sides


def _in_turn(angle: str, n: int, period: float, base: float, amp: float) -> dict[str, np.ndarray]:
    """``l_<angle>`` and ``r_<angle>`` rising in turn, ``n`` repetitions in all, the left first."""
    nl, nr = (n + 1) // 2, n // 2
    c = {
        f"l_{angle}": bumps(nl, amp, period, base=base),
        f"r_{angle}": bumps(nr, amp, period, base=base, phase=period / 2),
    }
    c[f"r_{angle}"] = np.resize(c[f"r_{angle}"], c[f"l_{angle}"].size)
    return c


@pytest.mark.parametrize("name", ["knee_raise", "marching"])
@pytest.mark.parametrize("seen", [0.0, 0.45, 0.55, 1.0])
def test_a_leg_exercise_counts_on_the_arms_only_where_the_legs_are_unseen(name, seen):
    """Knee raises and marching count on the legs where they are seen in at least half the
    frames (MIN_SEEN_FRACTION), else on the opposite arm's swing (its sides the legs'): just
    under and just over the boundary, offline (analyse) and streaming (the live session's rule)."""
    from eetorch.catalogue import MIN_SEEN_FRACTION, counted_on

    assert MIN_SEEN_FRACTION == 0.5
    rng = np.random.default_rng(3)
    n, period = 4, 2.0 if name == "knee_raise" else 1.2
    legs = _in_turn("hip_flexion", n, period, 5.0, 70.0)
    arms = _in_turn("shoulder_flexion", n, period, -30.0, 90.0)  # the left arm: the right knee
    arms = {k: v + rng.normal(0.0, 1.0, v.size) for k, v in arms.items()}
    T = arms["l_shoulder_flexion"].size
    hidden = np.arange(T) >= int(round(seen * T))  # the legs leave the picture
    legs = {k: np.where(hidden, np.nan, v) for k, v in legs.items()}
    ex = get_exercise(name)
    used, frac = counted_on(ex, {**arms, **legs})
    assert frac == pytest.approx(seen, abs=1.0 / T)
    on_arms = seen < MIN_SEEN_FRACTION
    assert used.carriers() == (
        ("l_shoulder_flexion", "r_shoulder_flexion") if on_arms else ex.carriers()
    )
    if on_arms:
        assert used.contralateral and used.note != ex.note and "arms" in used.note
    else:
        assert used is ex
    res = exercise_repetitions({**arms, **legs}, FPS, used)
    if on_arms:  # the arms show every repetition, each on the side of the leg raised
        assert res.count == n
        assert [r.side for r in res.repetitions] == ["r", "l", "r", "l"]
    elif seen == 1.0:
        assert res.count == n and [r.side for r in res.repetitions] == ["l", "r", "l", "r"]


@pytest.mark.parametrize("name", NEW)
@pytest.mark.parametrize("n", [1, 4, 7])
def test_counts_n_repetitions_as_n(name, n):
    """A carrier curve of N repetitions counts N, offline and streaming, each on its side."""
    rng = np.random.default_rng(n)
    curves, sides = _curves(name, n, rng)
    ex = get_exercise(name)
    res = exercise_repetitions(curves, FPS, ex)
    assert res.count == n, [(r.side, r.peak_angle) for r in res.repetitions]
    assert res.partial == []
    assert [r.side for r in res.repetitions] == sides
    assert _stream(ex, curves).count == n


def test_squat_counts_the_fall_and_reports_the_carrier_itself():
    """A squat is a fall and return of the pelvis: its peak is the lowest height, its range of
    motion the fall (positive), the curve the height itself; the streaming counter agrees."""
    y = 95.0 - bumps(3, 45.0, 3.0)
    ex = get_exercise("squat")
    res = exercise_repetitions({"pelvis_height": y}, FPS, ex)
    assert res.count == 3
    for r in res.repetitions:
        assert r.peak_angle == pytest.approx(50.0, abs=0.5)
        assert r.start_angle == pytest.approx(95.0, abs=0.5)
        assert r.rom == pytest.approx(45.0, abs=0.5)
        assert y[r.start] > y[r.peak] < y[r.end]
    assert np.allclose(res.curves["pelvis_height"], y, atol=0.5)
    c = _stream(ex, {"pelvis_height": y})
    assert c.count == 3
    assert c.last_peak == pytest.approx(50.0, abs=1.0) and c.last_rom == pytest.approx(45.0, abs=1)


def _on_the_arms(name: str) -> Exercise:
    """A leg exercise as counted where the legs are not seen (its fallback)."""
    from eetorch.catalogue import counted_on

    return counted_on(get_exercise(name), {})[0]


def test_knee_raise_is_labelled_with_the_knee_not_the_arm():
    """On the arms (the legs unseen), the left arm's swing is the right knee's raise, offline
    and streaming."""
    y = bumps(1, 90.0, 2.0, base=-30.0)
    flat = np.full(y.size, -30.0)
    ex = _on_the_arms("knee_raise")
    res = exercise_repetitions({"l_shoulder_flexion": y, "r_shoulder_flexion": flat}, FPS, ex)
    assert [r.side for r in res.repetitions] == ["r"]
    c = _stream(ex, {"l_shoulder_flexion": y, "r_shoulder_flexion": flat})
    assert c.count == 1 and c.last_side == "r"


def test_squat_through_analysis_from_joints():
    """From standard joints (the whole body going down and up, trunk leaning forward) through
    :func:`analyse`: the count, the fall, and the messages in cm."""
    z = (95.0 - bumps(3, 40.0, 3.0)) / 100.0
    lean = 40.0 * (0.95 - z) / 0.4
    J = np.stack([pose(pelvis_z=zz, trunk=tt, arm=((60, 90), (60, 90))) for zz, tt in zip(z, lean)])
    s = analyse(J, FPS, "squat")
    assert s.reps.count == 3
    assert [round(r.rom) for r in s.reps.repetitions] == [40, 40, 40]
    m = s.comparison.messages
    assert m[0].startswith("You did 3 of 10 repetitions")
    assert m[2] == get_exercise("squat").note
    assert all(v.message.startswith(f"Repetition {v.repetition} went down by 40 cm of 30: well done")
               for v in s.comparison.verdicts)  # fmt: skip


def test_jumping_jacks_through_analysis_from_joints():
    e = (10.0 + bumps(4, 130.0, 0.8)).tolist()
    J = np.stack([pose(arm=((a, 10), (a, 10))) for a in e])
    s = analyse(J, FPS, "jumping_jacks")
    assert s.reps.count == 4
    for r in s.reps.repetitions:
        assert r.sides["l"]["peak_angle"] == pytest.approx(140.0, abs=1.0)


def test_messages_of_the_counted_on_the_arms():
    """Knee raises counted on the arms (the legs unseen) are worded by the knee, the arm's swing
    named; the patient is told what is counted; the symmetry sentence speaks of the swing."""
    p = 2.0
    yl = bumps(3, 90.0, p, base=-30.0)
    yr = np.resize(bumps(3, 60.0, p, base=-30.0, phase=p / 2), yl.size)
    ex = _on_the_arms("knee_raise")
    res = exercise_repetitions({"l_shoulder_flexion": yl, "r_shoulder_flexion": yr}, FPS, ex)
    assert res.count == 6
    cmp = compare(res, Prescription("knee_raise", target_angle=45.0, tolerance=10.0))
    assert ex.note in cmp.messages
    first = cmp.verdicts[0]
    assert first.side == "r"
    assert (
        first.message
        == "Repetition 1 (right leg): your left arm swung to 60 degrees of 45: well done."
    )
    sym = [m for m in cmp.messages if m.startswith("With your")]
    assert sym == [
        "With your left leg your arm swung on average 30 degrees less than with your right."
    ]


def test_existing_messages_unchanged():
    """An upper-body exercise's sentences are as before (arm, degrees, no note)."""
    y = bumps(2, 80.0, 2.0, base=10.0)
    ex = get_exercise("shoulder_abduction")
    res = exercise_repetitions(
        {"l_shoulder_abduction": bumps(2, 60.0, 2.0, base=10.0), "r_shoulder_abduction": y}, FPS, ex
    )
    cmp = compare(res, default_prescription("shoulder_abduction"))
    assert cmp.messages[2] == "Your left arm moved on average 20 degrees less than your right."
    assert (
        cmp.verdicts[0].message
        == "Repetition 1 (left arm) reached 70 degrees of 150: 80 degrees short."
    )


@pytest.mark.parametrize(
    "kw",
    [
        dict(direction="down"),
        dict(contralateral=True),  # not alternating
        dict(mode="bilateral", direction="fall"),
    ],
)
def test_bad_entries_refused(kw):
    base = dict(name="x", angle="shoulder_flexion", mode="single")
    with pytest.raises(ValueError):
        Exercise(**{**base, **kw})


def test_new_entries_say_what_they_measure():
    """Every new exercise whose clinical angle the standard joints lack says so."""
    for name in NEW:
        e = CATALOGUE[name]
        assert e.proxy, name
        assert all(c.removeprefix("l_").removeprefix("r_") in {
            "shoulder_elevation", "trunk_flexion", "hip_flexion", "pelvis_height"}
            for c in e.carriers())  # fmt: skip
        assert (e.fallback is not None) == (e.limb == "leg"), name
    for name in ("shoulder_abduction", "arm_circles", "trunk_rotation", "sit_to_stand"):
        e = CATALOGUE[name]  # the existing entries keep their defaults
        assert (e.direction, e.contralateral, e.limb, e.proxy, e.note) == (
            "rise",
            False,
            "arm",
            "",
            "",
        )


# -- labels -----------------------------------------------------------------------------------


def test_every_mocap6_label_is_mapped_or_skipped():
    mapped = {n for n in MOCAP6_CODES.values() if catalogue_exercise(n) is not None}
    assert mapped == set(MOCAP6_EXERCISES)
    assert set(MOCAP6_CODES.values()) - mapped == {"Jog", "Box", "UpDown", "SideReach", "SideBend"}
    assert all(v in CATALOGUE for v in MOCAP6_EXERCISES.values())


def test_catalogue_labels_of_a_session():
    """14_14's labels (README): JumpJack, Jog, Squat, KneeRaise, ArmCircle, Twist, plus an
    UpDown and a Jog again: the catalogue's in order, the others named once."""
    codes = [1] * 38 + [2] * 49 + [3] * 47 + [4] * 56 + [5] * 108 + [6] * 90 + [9] * 5 + [2] * 3
    segs = segments_from_codes(codes)
    kept, skipped = catalogue_labels(segs)
    assert [e for _, e in kept] == [
        "jumping_jacks", "squat", "knee_raise", "arm_circles", "trunk_rotation",
    ]  # fmt: skip
    assert [s.start_frame for s, _ in kept] == [0, 1044, 1608, 2280, 3576]
    assert skipped == ["Jog", "UpDown"]


def test_catalogue_labels_take_catalogue_names_and_strings():
    kept, skipped = catalogue_labels(["marching", "Box", "ToeTouchTwoHands", "Box", " squat "])
    assert [e for _, e in kept] == ["marching", "toe_touch", "squat"]
    assert skipped == ["Box"]


# -- prescriptions ----------------------------------------------------------------------------


@pytest.mark.parametrize("name", NEW)
def test_prescription_loads(name):
    p = load_prescription(PRESCRIPTIONS / f"{name}.yaml")
    assert p.exercise == name
    assert 0 < p.target_angle <= (180 if get_exercise(name).unit == "deg" else 100)
    assert p.tolerance < p.target_angle
