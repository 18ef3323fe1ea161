"""Anatomical description of eetorch's upper-body kinematic tree.

Every movable part of the body is a *ball joint* located at a named body point and
made of one to three single-axis joints applied in order (intrinsic Euler angles).
A joint's angle is measured from the zero pose: standing upright, facing the body
frame's +x axis, arms hanging along the trunk, palms facing the thighs, thumbs forward.

Body frame: x forward, y to the subject's left, z up (right-handed). Each axis below
is signed so that a positive angle is the anatomical motion named by the joint
(e.g. ``l_shoulder_flexion`` > 0 raises the left arm forward).

Ranges of motion (degrees) are the normal adult ranges of the American Academy of
Orthopaedic Surgeons, as tabulated in Greene & Heckman, *The Clinical Measurement of
Joint Motion*, AAOS 1994 (also Norkin & White, *Measurement of Joint Motion*, 5th ed.,
2016). The thoraco-lumbar and cervical ranges are whole-region totals; they are split
evenly over the spine segments and in a 60/40 ratio between the lower cervical joint
(at the thorax) and the upper cervical joint (at the base of the skull). The
sterno-clavicular ranges follow Kapandji, *The Physiology of the Joints*, vol. 1
(elevation 45, depression 10, protraction/retraction 15-30, axial rotation 30).
The root is free: translations within +-10 m, yaw unlimited, pitch and roll +-90.

| ball joint       | at point     | axes (order)                                       | DOF |
|------------------|--------------|----------------------------------------------------|-----|
| root             | world origin | tx, ty, tz (prismatic), yaw z, pitch y, roll x      | 6   |
| spine_1..n       | pelvis / up  | flexion +y, lateral bend to the left -x, rotation z | 3n  |
| neck (C7)        | thorax       | flexion +y, lateral -x, rotation z                  | 3   |
| head (C0-C1)     | neck         | flexion +y, lateral -x, rotation z                  | 3   |
| l/r_clavicle     | thorax       | elevation, protraction, axial rotation              | 3+3 |
| l/r_shoulder     | l/r_shoulder | flexion -y, abduction (+x left / -x right), int. rotation | 3+3 |
| l/r_elbow        | l/r_elbow    | flexion -y, pronation (forearm axis)                | 2+2 |
| l/r_wrist        | l/r_wrist    | flexion (palmar), radial deviation                  | 2+2 |

With the default five spine segments this gives 47 degrees of freedom, as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

from eetorch.joints import STANDARD_JOINTS

# Body points computed by forward kinematics: the standard joints, then the extra
# limb end points used by the image model.
POINTS: tuple[str, ...] = STANDARD_JOINTS + ("head_top", "l_hand", "r_hand")

# End-effectors of the end-effector state space (eq. (10) of the paper).
END_EFFECTORS: tuple[str, ...] = ("head", "l_wrist", "r_wrist")


@dataclass(frozen=True)
class Axis:
    """One single-axis joint of a ball joint.

    Attributes:
        name: suffix of the degree of freedom (``l_shoulder`` + ``_`` + name).
        axis: unit axis in the ball joint's frame, signed so that positive is ``name``.
        lower, upper: range of motion in degrees (metres for prismatic axes).
        prismatic: a translation instead of a rotation.
    """

    name: str
    axis: tuple[float, float, float]
    lower: float
    upper: float
    prismatic: bool = False


@dataclass(frozen=True)
class BallJoint:
    """A group of single-axis joints located at body point ``at``; its last frame is ``link``."""

    name: str
    at: str
    axes: tuple[Axis, ...]


@dataclass(frozen=True)
class Limb:
    """A limb of the image model: a segment between two body points with a width factor.

    ``width`` is ``w_n = lambda_2 / lambda_1`` of eq. (18), i.e. the squared ratio of the
    limb's width to its length.
    """

    name: str
    start: str
    end: str
    width: float


def _spine_axes(flex: tuple[float, float], lat: float, rot: float) -> tuple[Axis, ...]:
    return (
        Axis("flexion", (0.0, 1.0, 0.0), flex[0], flex[1]),
        Axis("lateral", (-1.0, 0.0, 0.0), -lat, lat),
        Axis("rotation", (0.0, 0.0, 1.0), -rot, rot),
    )


def ball_joints(spine_segments: int = 5) -> tuple[BallJoint, ...]:
    """The ball joints of the tree, parents before children.

    Args:
        spine_segments: number of 3-DOF spine segments between pelvis and thorax.
    """
    if spine_segments < 1:
        raise ValueError(f"spine_segments must be >= 1, got {spine_segments}")
    n = spine_segments
    root = BallJoint(
        "root",
        "world",
        (
            Axis("tx", (1.0, 0.0, 0.0), -10.0, 10.0, prismatic=True),
            Axis("ty", (0.0, 1.0, 0.0), -10.0, 10.0, prismatic=True),
            Axis("tz", (0.0, 0.0, 1.0), -10.0, 10.0, prismatic=True),
            Axis("yaw", (0.0, 0.0, 1.0), -180.0, 180.0),
            Axis("pitch", (0.0, 1.0, 0.0), -90.0, 90.0),
            Axis("roll", (1.0, 0.0, 0.0), -90.0, 90.0),
        ),
    )
    # Thoraco-lumbar totals: flexion 80, extension 25, lateral 35, rotation 45.
    spine = tuple(
        BallJoint(
            f"spine_{k + 1}",
            "pelvis" if k == 0 else f"spine_{k}",
            _spine_axes((-25.0 / n, 80.0 / n), 35.0 / n, 45.0 / n),
        )
        for k in range(n)
    )
    # Cervical totals: flexion 45, extension 45, lateral 45, rotation 60 (60/40 split).
    neck = BallJoint("neck", "thorax", _spine_axes((-27.0, 27.0), 27.0, 36.0))
    head = BallJoint("head", "neck", _spine_axes((-18.0, 18.0), 18.0, 24.0))
    joints = [root, *spine, neck, head]
    for side, s in (("l", 1.0), ("r", -1.0)):
        joints += [
            BallJoint(
                f"{side}_clavicle",
                "thorax",
                (
                    Axis("elevation", (s, 0.0, 0.0), -10.0, 45.0),
                    Axis("protraction", (0.0, 0.0, -s), -25.0, 25.0),
                    Axis("rotation", (0.0, s, 0.0), -30.0, 30.0),
                ),
            ),
            BallJoint(
                f"{side}_shoulder",
                f"{side}_shoulder",
                (
                    Axis("flexion", (0.0, -1.0, 0.0), -60.0, 180.0),
                    Axis("abduction", (s, 0.0, 0.0), -30.0, 180.0),
                    Axis("rotation", (0.0, 0.0, -s), -90.0, 70.0),
                ),
            ),
            BallJoint(
                f"{side}_elbow",
                f"{side}_elbow",
                (
                    Axis("flexion", (0.0, -1.0, 0.0), 0.0, 150.0),
                    Axis("pronation", (0.0, 0.0, -s), -80.0, 80.0),
                ),
            ),
            BallJoint(
                f"{side}_wrist",
                f"{side}_wrist",
                (
                    Axis("flexion", (-s, 0.0, 0.0), -70.0, 80.0),
                    Axis("radial", (0.0, -1.0, 0.0), -30.0, 20.0),
                ),
            ),
        ]
    return tuple(joints)


@dataclass(frozen=True)
class BoneLengths:
    """Segment lengths of a subject in metres.

    ``spine`` runs pelvis -> thorax, ``neck`` thorax -> neck, ``head`` neck -> head centre,
    ``clavicle`` thorax -> shoulder, ``upper_arm`` shoulder -> elbow, ``forearm``
    elbow -> wrist, ``hand`` wrist -> hand tip, ``head_top`` head centre -> crown.
    Left and right limbs keep their own lengths.
    """

    spine: float = 0.50
    neck: float = 0.10
    head: float = 0.10
    l_clavicle: float = 0.18
    r_clavicle: float = 0.18
    l_upper_arm: float = 0.29
    r_upper_arm: float = 0.29
    l_forearm: float = 0.26
    r_forearm: float = 0.26
    l_hand: float = 0.18
    r_hand: float = 0.18
    head_top: float = 0.12


def default_limbs(widths: dict[str, float] | None = None) -> tuple[Limb, ...]:
    """The limbs of the image model with their width factors ``w_n``.

    Args:
        widths: optional override of the width factor per limb name.
    """
    w = {
        "torso": 0.5,
        "head": 0.7,
        "l_upper_arm": 0.11,
        "r_upper_arm": 0.11,
        "l_forearm": 0.09,
        "r_forearm": 0.09,
        "l_hand": 0.25,
        "r_hand": 0.25,
    }
    if widths:
        unknown = set(widths) - set(w)
        if unknown:
            raise ValueError(f"unknown limb names in widths: {sorted(unknown)}; known: {sorted(w)}")
        w.update(widths)
    seg = {
        "torso": ("pelvis", "thorax"),
        "head": ("neck", "head_top"),
        "l_upper_arm": ("l_shoulder", "l_elbow"),
        "r_upper_arm": ("r_shoulder", "r_elbow"),
        "l_forearm": ("l_elbow", "l_wrist"),
        "r_forearm": ("r_elbow", "r_wrist"),
        "l_hand": ("l_wrist", "l_hand"),
        "r_hand": ("r_wrist", "r_hand"),
    }
    return tuple(Limb(n, *seg[n], w[n]) for n in seg)
