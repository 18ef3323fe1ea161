"""eetorch.body.anthropometry against Winter's table (Fig. 4.1), recomputed by hand."""

import numpy as np
import pytest

from eetorch.body.anthropometry import (
    DEFAULT_HEIGHT,
    WINTER_FRACTIONS,
    leg_points,
    posture_joints,
)
from eetorch.body.subject import bone_lengths_from_joints
from eetorch.errors import ConfigError
from eetorch.joints import STANDARD_JOINTS

J = {n: i for i, n in enumerate(STANDARD_JOINTS)}

# Winter, Biomechanics and Motor Control of Human Movement, 4th ed., Fig. 4.1 (fractions of H)
TABLE = {
    "top of head": 1.000,
    "chin": 0.870,
    "shoulder height": 0.818,
    "elbow height": 0.630,
    "wrist height": 0.485,
    "hip height": 0.530,
    "shoulder width": 0.259,
    "hip width": 0.191,
    "upper arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
    "knee height": 0.285,
    "ankle height": 0.039,
}


def test_fractions_are_the_table():
    assert WINTER_FRACTIONS == {
        "head_top": TABLE["top of head"],
        "chin": TABLE["chin"],
        "shoulder": TABLE["shoulder height"],
        "hip": TABLE["hip height"],
        "knee": TABLE["knee height"],
        "ankle": TABLE["ankle height"],
        "shoulder_width": TABLE["shoulder width"],
        "hip_width": TABLE["hip width"],
        "upper_arm": TABLE["upper arm"],
        "forearm": TABLE["forearm"],
        "hand": TABLE["hand"],
    }


@pytest.mark.parametrize("H", [1.55, DEFAULT_HEIGHT, 1.92])
def test_neutral_posture_against_the_table(H):
    j = posture_joints(H, "neutral")
    assert j.shape == (10, 3)

    def z(name):
        return j[J[name], 2]

    def dist(a, b):
        return float(np.linalg.norm(j[J[a]] - j[J[b]]))

    assert z("pelvis") == pytest.approx(0.530 * H)
    assert z("thorax") == pytest.approx(0.818 * H)
    assert z("l_shoulder") == z("r_shoulder") == pytest.approx(0.818 * H)
    assert z("neck") == pytest.approx(0.870 * H)
    assert z("head") == pytest.approx(0.5 * (0.870 + 1.0) * H)
    assert dist("l_shoulder", "r_shoulder") == pytest.approx(0.259 * H)
    for s in "lr":
        assert dist(f"{s}_shoulder", f"{s}_elbow") == pytest.approx(0.186 * H)
        assert dist(f"{s}_elbow", f"{s}_wrist") == pytest.approx(0.146 * H)
        # Winter's standing elbow and wrist heights, an independent entry of the same table
        assert z(f"{s}_elbow") == pytest.approx(0.630 * H, abs=0.003 * H)
        assert z(f"{s}_wrist") == pytest.approx(0.485 * H, abs=0.003 * H)
        # arms hang vertically below the shoulder
        np.testing.assert_allclose(j[J[f"{s}_wrist"], :2], j[J[f"{s}_shoulder"], :2])
    # the subject's left is +y of the body frame, facing +x
    assert j[J["l_shoulder"], 1] > 0 > j[J["r_shoulder"], 1]
    np.testing.assert_allclose(j[:, 0], 0.0)


def test_tpose_arms_horizontal():
    H = 1.8
    j = posture_joints(H, "tpose")
    for s, sign in (("l", 1), ("r", -1)):
        for name in ("elbow", "wrist"):
            assert j[J[f"{s}_{name}"], 2] == pytest.approx(0.818 * H)
        assert j[J[f"{s}_wrist"], 1] == pytest.approx(sign * (0.259 / 2 + 0.186 + 0.146) * H)
    # the same bone lengths as the neutral posture
    bn, bt = bone_lengths_from_joints(posture_joints(H)), bone_lengths_from_joints(j)
    assert list(vars(bn).values()) == pytest.approx(list(vars(bt).values()))


def test_bones_scale_with_height():
    a = bone_lengths_from_joints(posture_joints(1.5))
    b = bone_lengths_from_joints(posture_joints(1.8))
    for field in ("spine", "neck", "l_upper_arm", "r_forearm", "l_clavicle"):
        assert getattr(b, field) == pytest.approx(getattr(a, field) * 1.8 / 1.5)
    assert a.l_upper_arm == pytest.approx(0.186 * 1.5)
    assert a.spine == pytest.approx((0.818 - 0.530) * 1.5)


def test_leg_points():
    H = 1.7
    legs = leg_points(H)
    assert legs.shape == (2, 3, 3)
    np.testing.assert_allclose(legs[:, :, 2], [[0.530 * H, 0.285 * H, 0.039 * H]] * 2)
    assert legs[0, 0, 1] - legs[1, 0, 1] == pytest.approx(0.191 * H)


@pytest.mark.parametrize("height", [0.0, -1.7, 3.5, float("nan")])
def test_bad_height(height):
    with pytest.raises(ConfigError, match="subject.height"):
        posture_joints(height)


def test_unknown_posture():
    with pytest.raises(ConfigError, match="init must be one of"):
        posture_joints(1.7, "sitting")


def test_with_proportions_keeps_the_size_and_takes_the_proportions():
    """The standing posture with measured proportions: its six lengths (torso, shoulder width,
    upper arms, forearms) are the measured ones scaled to the height's sum; the pelvis stays."""
    import numpy as np

    from eetorch.body.anthropometry import bone_lengths as _bone_lengths
    from eetorch.body.anthropometry import posture_joints, with_proportions

    base = posture_joints(1.70, "neutral")
    measured = np.array([0.55, 0.30, 0.31, 0.29, 0.27, 0.25])
    out = with_proportions(base, measured)
    got = _bone_lengths(out)
    np.testing.assert_allclose(
        got, measured * _bone_lengths(base).sum() / measured.sum(), atol=1e-12
    )
    np.testing.assert_allclose(out[0], base[0])
    bad = measured.copy()
    bad[2] = np.nan
    np.testing.assert_array_equal(with_proportions(base, bad), base)  # nothing measured: unchanged


@pytest.mark.parametrize("sw", [0.18, 0.21, 0.3])
def test_shoulder_width_sets_the_shoulders_apart_and_nothing_else(sw):
    """``shoulder_width`` (a fraction of H) moves the shoulders, elbows and wrists sideways to
    ``sw H`` apart; every other coordinate is the table's; ``None`` is Winter's."""
    H = 1.7
    base, j = posture_joints(H), posture_joints(H, "neutral", sw)
    np.testing.assert_array_equal(posture_joints(H, "neutral", None), base)
    for side in ("shoulder", "elbow", "wrist"):
        assert j[J[f"l_{side}"], 1] - j[J[f"r_{side}"], 1] == pytest.approx(sw * H)
    moved = [J[f"{s}_{p}"] for s in "lr" for p in ("shoulder", "elbow", "wrist")]
    keep = np.ones_like(base, dtype=bool)
    keep[moved, 1] = False
    np.testing.assert_array_equal(j[keep], base[keep])


@pytest.mark.parametrize("sw", [0.05, 0.5, float("nan")])
def test_shoulder_width_out_of_range_is_refused(sw):
    with pytest.raises(ConfigError, match="shoulder_width"):
        posture_joints(1.7, "neutral", sw)
