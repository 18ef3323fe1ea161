"""A subject's standard joints from body height and published segment proportions.

When a video comes without a known start pose, the subject's bone lengths are taken from
the anthropometric table of Drillis and Contini (1966) as reproduced in D. A. Winter,
*Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009, Fig. 4.1
("Body segment lengths expressed as a fraction of body height H"). The fractions used
(:data:`WINTER_FRACTIONS`):

| landmark / length          | fraction of H | used for                                   |
|----------------------------|---------------|--------------------------------------------|
| top of head                | 1.000         | ``head_top`` (crown)                       |
| chin                       | 0.870         | ``neck`` (base of the skull, approximated   |
|                            |               | by the chin level)                         |
| shoulder (gleno-humeral)   | 0.818         | ``l/r_shoulder`` and ``thorax`` height      |
| hip (greater trochanter)   | 0.530         | ``pelvis`` height (centre of the hip joints)|
| shoulder width             | 0.259         | shoulder to shoulder                       |
| hip width                  | 0.191         | hip joint to hip joint (the legs of the     |
|                            |               | silhouette, :func:`leg_points`)             |
| upper arm                  | 0.186         | shoulder -> elbow                          |
| forearm                    | 0.146         | elbow -> wrist                             |
| hand                       | 0.108         | wrist -> hand tip                          |
| knee                       | 0.285         | knee height (legs of the silhouette)       |
| ankle                      | 0.039         | ankle height (legs of the silhouette)      |

The head centre (``head``) is put midway between chin and crown (0.935 H, the table's eye
level 0.936 H). Winter's elbow (0.630 H) and wrist (0.485 H) heights of the standing figure
agree with shoulder height minus the arm lengths within 0.002 H.

Postures (:data:`POSTURES`), all standing upright on the floor ``z = 0`` with the pelvis above
the origin, facing ``+x`` of the body frame (x forward, y to the subject's left, z up; the
body model's zero-pose frame, :mod:`eetorch.body.skeleton`):

- ``neutral``: arms hanging vertically at the sides (shoulder, elbow, wrist on one vertical).
- ``tpose``: arms stretched out sideways, horizontal at shoulder height.
"""

from __future__ import annotations

import math

import numpy as np

from eetorch.errors import ConfigError
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "DEFAULT_HEIGHT",
    "POSTURES",
    "SHOULDER_WIDTH_RANGE",
    "WINTER_FRACTIONS",
    "leg_points",
    "posture_joints",
]

WINTER_FRACTIONS: dict[str, float] = {
    "head_top": 1.000,
    "chin": 0.870,
    "shoulder": 0.818,
    "hip": 0.530,
    "knee": 0.285,
    "ankle": 0.039,
    "shoulder_width": 0.259,
    "hip_width": 0.191,
    "upper_arm": 0.186,
    "forearm": 0.146,
    "hand": 0.108,
}
"""Segment lengths and landmark heights as fractions of body height (Winter, Fig. 4.1)."""

DEFAULT_HEIGHT = 1.70

SHOULDER_WIDTH_RANGE = (0.1, 0.4)
"""The shoulder widths :func:`posture_joints` takes, as fractions of the height."""
"""Default body height in metres: about the mean of adult men (~1.77 m) and women (~1.64 m)
in Europe and North America (NCD Risk Factor Collaboration, "A century of trends in adult
human height", eLife 5:e13410, 2016)."""

POSTURES: tuple[str, ...] = ("neutral", "tpose")


def _check_height(height: float) -> float:
    h = float(height)
    if not np.isfinite(h) or not 0.5 <= h <= 2.5:
        raise ConfigError(
            f"subject.height must be a body height in metres (0.5-2.5), got {height!r}"
        )
    return h


def posture_joints(
    height: float = DEFAULT_HEIGHT, posture: str = "neutral", shoulder_width: float | None = None
) -> np.ndarray:
    """The ten standard joints of a subject of ``height`` metres in a standing ``posture``.

    Args:
        height: body height ``H`` in metres.
        posture: one of :data:`POSTURES`.
        shoulder_width: the shoulder joints' distance as a fraction of ``H`` (``None``:
            Winter's 0.259, his shoulder width, which is the breadth across the acromia and
            wider than the gleno-humeral joint centres a pose detector reports).

    Returns:
        ``(10, 3)`` float64 in :data:`~eetorch.joints.STANDARD_JOINTS` order, body frame
        (x forward, y left, z up), feet on ``z = 0``, pelvis above the origin.

    Example:
        >>> j = posture_joints(1.70, "neutral")
        >>> j.shape, round(float(j[0, 2]), 3)  # pelvis height 0.530 H
        ((10, 3), 0.901)
    """
    if posture not in POSTURES:
        raise ConfigError(f"init must be one of {POSTURES} or keypoints, got {posture!r}")
    H = _check_height(height)
    f = WINTER_FRACTIONS
    sw = f["shoulder_width"] if shoulder_width is None else float(shoulder_width)
    lo, hi = SHOULDER_WIDTH_RANGE
    if not (math.isfinite(sw) and lo <= sw <= hi):
        raise ConfigError(
            f"shoulder_width must be a fraction of the height in [{lo}, {hi}], got {sw}"
        )
    half = 0.5 * sw * H
    zs = f["shoulder"] * H
    p = {
        "pelvis": (0.0, 0.0, f["hip"] * H),
        "thorax": (0.0, 0.0, zs),
        "neck": (0.0, 0.0, f["chin"] * H),
        "head": (0.0, 0.0, 0.5 * (f["chin"] + f["head_top"]) * H),
    }
    ua, fa = f["upper_arm"] * H, f["forearm"] * H
    for side, s in (("l", 1.0), ("r", -1.0)):
        y = s * half
        p[f"{side}_shoulder"] = (0.0, y, zs)
        if posture == "neutral":
            p[f"{side}_elbow"] = (0.0, y, zs - ua)
            p[f"{side}_wrist"] = (0.0, y, zs - ua - fa)
        else:
            p[f"{side}_elbow"] = (0.0, s * (half + ua), zs)
            p[f"{side}_wrist"] = (0.0, s * (half + ua + fa), zs)
    return np.array([p[n] for n in STANDARD_JOINTS], dtype=np.float64)


def with_proportions(joints: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """The standing posture ``joints (10, 3)`` of :func:`posture_joints` (arms hanging) with
    the proportions of ``lengths (6,)`` (torso, shoulder width, left and right upper arm, left
    and right forearm, e.g. a detector's over a few seconds): scaled together so that their sum
    is that of ``joints`` (the size stays the height's; only the proportions change). The neck
    and head keep ``joints``' lengths."""
    ref = bone_lengths(joints)  # (6,)
    got = np.asarray(lengths, dtype=np.float64)
    if got.shape != (6,) or not (np.isfinite(got).all() and (got > 0).all()):
        return joints
    L = got * ref.sum() / got.sum()
    J = {n: np.array(joints[i]) for i, n in enumerate(STANDARD_JOINTS)}
    torso, width = L[0], L[1]
    zs = J["pelvis"][2] + torso
    lift = zs - J["thorax"][2]
    for n in ("thorax", "neck", "head"):
        J[n][2] += lift
    for side, s, ua, fa in (("l", 1.0, L[2], L[4]), ("r", -1.0, L[3], L[5])):
        y = s * 0.5 * width
        J[f"{side}_shoulder"] = np.array([0.0, y, zs])
        J[f"{side}_elbow"] = np.array([0.0, y, zs - ua])
        J[f"{side}_wrist"] = np.array([0.0, y, zs - ua - fa])
    return np.array([J[n] for n in STANDARD_JOINTS], dtype=np.float64)


def leg_points(height: float = DEFAULT_HEIGHT) -> np.ndarray:
    """Hip, knee and ankle of both legs standing straight (the body model has no legs).

    Returns:
        ``(2, 3, 3)`` float64: ``[left, right]`` x ``[hip, knee, ankle]`` x xyz in the body
        frame of :func:`posture_joints`.
    """
    H = _check_height(height)
    f = WINTER_FRACTIONS
    out = np.zeros((2, 3, 3))
    for k, s in enumerate((1.0, -1.0)):
        out[k, :, 1] = s * 0.5 * f["hip_width"] * H
        out[k, :, 2] = [f["hip"] * H, f["knee"] * H, f["ankle"] * H]
    return out


MEASURED_BONES: tuple[tuple[int, int], ...] = tuple(
    (STANDARD_JOINTS.index(a), STANDARD_JOINTS.index(b))
    for a, b in (
        ("pelvis", "thorax"),
        ("l_shoulder", "r_shoulder"),
        ("l_shoulder", "l_elbow"),
        ("r_shoulder", "r_elbow"),
        ("l_elbow", "l_wrist"),
        ("r_elbow", "r_wrist"),
    )
)


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """``(..., 10, 3)`` standard joints -> ``(..., 6)`` lengths of :data:`MEASURED_BONES` (torso,
    shoulder width, left and right upper arm, left and right forearm)."""
    a, b = zip(*MEASURED_BONES)
    return np.linalg.norm(joints[..., list(a), :] - joints[..., list(b), :], axis=-1)
