"""Prescriptions: the YAML file, its errors, and the comparison in words."""

import numpy as np
import pytest

from eetorch.catalogue import get_exercise
from eetorch.exercise.prescription import (
    Prescription,
    compare,
    default_prescription,
    load_prescription,
)
from eetorch.exercise.repetitions import exercise_repetitions

FPS = 25.0


def curve(peaks, rest=0.0, period=2.0, gaps=None, fps=FPS):
    """Raised-cosine repetitions reaching the given peak angles; ``gaps[k]`` s pause before k."""
    gaps = gaps or {}
    t_list, y_list = [np.zeros(int(fps))], [np.full(int(fps), rest)]
    for k, p in enumerate(peaks):
        pause = int(round(gaps.get(k, 0.0) * fps))
        y_list.append(np.full(pause, rest))
        n = int(round(period * fps))
        u = np.arange(n) / n
        y_list.append(rest + (p - rest) * (0.5 - 0.5 * np.cos(2 * np.pi * u)))
    y_list.append(np.full(int(fps), rest))
    del t_list
    return np.concatenate(y_list)


def test_load_prescription(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "exercise: shoulder_abduction\nsets: 2\nrepetitions: 3\ntarget_angle: 90\n"
        "tolerance: 5\ntempo: 2.0\npatient: anna\n"
    )
    p = load_prescription(f)
    assert p == Prescription(
        "shoulder_abduction", 90.0, sets=2, repetitions=3, tolerance=5.0, tempo=2.0, patient="anna"
    )


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("exercise: shoulder_abduction\n", "missing field 'target_angle'"),
        ("exercise: yoga\ntarget_angle: 9\n", "unknown exercise 'yoga'"),
        ("exercise: waving\ntarget_angle: 9\nreps: 3\n", r"unknown fields \['reps'\]"),
        ("exercise: waving\ntarget_angle: 9\nsets: 0\n", "sets and repetitions"),
        ("- a list\n", "must be a YAML mapping"),
    ],
)
def test_prescription_errors_name_the_file(tmp_path, text, match):
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ValueError, match=match) as err:
        load_prescription(f)
    assert "bad.yaml" in str(err.value)


def test_comparison_in_words():
    peaks = [95.0, 88.0, 72.0, 91.0]
    y = curve(peaks, rest=10.0)
    ex = get_exercise("elbow_flexion")
    reps = exercise_repetitions({"l_elbow_flexion": y, "r_elbow_flexion": y}, FPS, ex)
    assert reps.count == 4
    p = Prescription("elbow_flexion", target_angle=90, repetitions=5, tolerance=5, side="l")
    c = compare(reps, p)
    assert [v.repetition for v in c.verdicts] == [1, 2, 3, 4]  # the left side only
    assert [v.reached for v in c.verdicts] == [True, True, False, True]
    assert c.verdicts[2].short_by == pytest.approx(18.0, abs=1.0)
    text = "\n".join(c.messages)
    assert "You did 4 of 5 repetitions" in text
    assert "Repetition 3 (left arm) reached 72 degrees of 90: 18 degrees short." in text
    assert "3 of 4 reached the target of 90 degrees (within 5)." in text
    assert "Repetition 2" not in text  # 2 degrees short, within the tolerance: not listed
    assert "close enough (2 short)" in c.verdicts[1].message
    assert "well done" in c.verdicts[0].message
    both = compare(reps, Prescription("elbow_flexion", target_angle=90))
    assert len(both.verdicts) == 8
    with pytest.raises(ValueError, match="prescription is for"):
        compare(reps, Prescription("waving", target_angle=90))


def test_tempo_sets_and_symmetry():
    y = curve([90, 90, 90, 90], rest=0.0, period=1.0, gaps={2: 12.0})
    ex = get_exercise("shoulder_abduction")
    right = 0.8 * y
    reps = exercise_repetitions({"l_shoulder_abduction": y, "r_shoulder_abduction": right}, FPS, ex)
    assert reps.count == 4
    p = Prescription(
        "shoulder_abduction", target_angle=90, sets=2, repetitions=2, tempo=3.0, rest=8
    )
    c = compare(reps, p)
    assert c.sets_done == 2 and c.reps_per_set == [2, 2]
    assert all(v.tempo_ok is False for v in c.verdicts)
    text = "\n".join(c.messages)
    assert "too fast (aim for about 3.0 seconds)" in text
    assert "Your right arm moved on average 18 degrees less than your left." in text
    assert "You did 4 of 4 repetitions (2 sets of 2 prescribed; 2 sets done)." in text
    d = c.to_dict()
    assert d["judged"] == 8 and d["reached"] == 4


def test_axial_words_and_default_prescription():
    y = curve([40, 40], period=2.0)  # 1 s rest, two 2 s turns, 1 s rest
    y = y * np.where(np.arange(y.size) < 3 * FPS, 1.0, -1.0)
    reps = exercise_repetitions({"trunk_rotation": y}, FPS, get_exercise("trunk_rotation"))
    c = compare(reps, default_prescription("trunk_rotation"))
    assert c.prescription.target_angle == 35.0
    assert "(to the left) reached 40 degrees of 35: well done." in c.verdicts[0].message
    assert "(to the right)" in c.verdicts[1].message
