"""Physiotherapy-style exercises on the body model: joint-angle trajectories ``(T, D)``.

Every exercise is a function ``exercise(body, **params) -> theta (T, D)`` registered in
:data:`EXERCISES` (and reachable through :func:`make_motion`). All share these keyword
parameters:

- ``fps`` (25.0) and ``duration`` (8.0 s) give ``T = round(duration * fps)`` frames, or
  ``frames`` sets ``T`` directly (the exercise is then squeezed into ``T / fps`` seconds).
- ``repetitions``: how many times the movement is done in that time (its speed).
- ``amplitude``: the size of the movement, in degrees unless the exercise says otherwise.
- ``position`` ``(x, y)`` metres and ``pelvis_height`` (1.0 m): where the subject stands;
  ``yaw`` (degrees): the direction the subject faces, the world angle of the body's ``+x``
  axis from the world ``x`` axis (the default ``-90`` faces ``-y``, towards the example
  camera of the sequence format).
- ``secondary`` (1.0): scale of the natural secondary motion (postural sway of the pelvis,
  breathing of the spine, small head motion); 0 switches it off. Its phases and
  frequencies come from ``seed`` only, so a trajectory is a deterministic function of its
  parameters.

Every trajectory starts in the exercise's rest pose (:func:`rest_pose`: upright, arms
hanging slightly away from the trunk, elbows slightly bent) with zero velocity, holds it
briefly (``hold``, 5 % of the duration), moves through raised-cosine profiles (so
velocities are continuous and zero at every turning point) and returns to the rest pose
at the end. Joint angles are clamped to the body's limits.

Angles below are anatomical (see :mod:`eetorch.body.skeleton`): positive flexion raises
an arm forward, positive abduction raises it sideways, positive spine or neck rotation
turns the front of the body to the subject's left.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel

SIDES: tuple[str, str] = ("l", "r")

REST_DEG: dict[str, float] = {
    "l_shoulder_abduction": 8.0,
    "r_shoulder_abduction": 8.0,
    "l_elbow_flexion": 12.0,
    "r_elbow_flexion": 12.0,
}
"""Rest pose of every exercise, degrees (all other joint angles are zero)."""

_ROOT_T = ("root_tx", "root_ty", "root_tz")


# ----------------------------------------------------------------------------- profiles


def smoothstep(u: np.ndarray) -> np.ndarray:
    """Raised-cosine ramp from 0 (``u <= 0``) to 1 (``u >= 1``), zero slope at both ends."""
    u = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
    return 0.5 - 0.5 * np.cos(np.pi * u)


def bump(u: np.ndarray) -> np.ndarray:
    """Raised-cosine bump ``0 -> 1 -> 0`` on ``[0, 1]``, zero outside, zero slope at the ends."""
    u = np.asarray(u, dtype=np.float64)
    inside = (u > 0.0) & (u < 1.0)
    return np.where(inside, 0.5 - 0.5 * np.cos(2.0 * np.pi * u), 0.0)


def plateau(t: np.ndarray, start: float, end: float, rise: float) -> np.ndarray:
    """0 before ``start``, up to 1 over ``rise`` s, 1 until ``end - rise``, 0 again at ``end``."""
    rise = max(min(rise, 0.5 * (end - start)), 1e-9)
    return smoothstep((t - start) / rise) * (1.0 - smoothstep((t - (end - rise)) / rise))


def repetitions_profile(
    t: np.ndarray, start: float, end: float, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` raised-cosine repetitions evenly spread over ``[start, end]``.

    Args:
        t: times ``(T,)`` in seconds.
        start, end: the active window.
        n: number of repetitions (>= 1).

    Returns:
        ``(k, p)``: the index of the current repetition ``(T,)`` int (clipped to
        ``[0, n - 1]``) and the profile ``(T,)`` in ``[0, 1]`` (0 at rest, 1 at each peak).
    """
    if n < 1:
        raise ValueError(f"repetitions must be >= 1, got {n}")
    u = (t - start) / max(end - start, 1e-9) * n
    k = np.clip(np.floor(u), 0, n - 1).astype(np.int64)
    p = np.where((u > 0) & (u < n), bump(u - k), 0.0)
    return k, p


# ----------------------------------------------------------------------------- builder


class _Track:
    """Joint angles of one trajectory under construction: degrees (metres for translations)."""

    def __init__(self, body: BodyModel, t: np.ndarray):
        self.body = body
        self.t = t
        self.names = list(body.dof_names)
        self.values = np.zeros((t.shape[0], len(self.names)))

    def col(self, name: str) -> int:
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"body has no DOF {name!r}") from None

    def add(self, name: str, v) -> None:
        v = np.broadcast_to(np.asarray(v, dtype=np.float64), self.t.shape)
        self.values[:, self.col(name)] += v

    def spine(self, axis: str, total) -> None:
        """Spread a whole-spine angle evenly over the spine segments."""
        n = self.body.spine_segments
        for k in range(n):
            self.add(f"spine_{k + 1}_{axis}", np.asarray(total) / n)

    def tensor(self) -> Tensor:
        rad = np.deg2rad(self.values)
        for name in _ROOT_T:
            rad[:, self.col(name)] = self.values[:, self.col(name)]
        th = torch.as_tensor(rad, dtype=self.body.dtype, device=self.body.device)
        return self.body.clamp(th)


def _wrap_deg(a: float) -> float:
    return (float(a) + 180.0) % 360.0 - 180.0


def _timeline(fps: float, duration: float, frames: int | None) -> np.ndarray:
    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    T = int(frames) if frames is not None else int(round(duration * fps))
    if T < 2:
        raise ValueError(f"a motion needs at least 2 frames, got {T}")
    return np.arange(T, dtype=np.float64) / fps


def rest_pose(
    body: BodyModel,
    position: Sequence[float] = (0.0, 0.0),
    pelvis_height: float = 1.0,
    yaw: float = -90.0,
) -> Tensor:
    """The rest pose of the exercises ``(1, D)``: upright at ``position``, facing ``yaw`` (deg)."""
    tr = _Track(body, np.zeros(1))
    _place(tr, position, pelvis_height, yaw)
    for name, v in REST_DEG.items():
        tr.add(name, v)
    return tr.tensor()


def _place(tr: _Track, position, pelvis_height, yaw) -> None:
    if len(position) != 2:
        raise ValueError(f"position must be (x, y), got {position!r}")
    tr.add("root_tx", float(position[0]))
    tr.add("root_ty", float(position[1]))
    tr.add("root_tz", float(pelvis_height))
    tr.add("root_yaw", _wrap_deg(yaw))


def _secondary(tr: _Track, scale: float, seed: int) -> None:
    """Postural sway, breathing and small head motion, faded in over the first second."""
    if scale == 0:
        return
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x5EC0]))
    t = tr.t
    env = scale * smoothstep(t / 1.0)

    def wave(amp: float, f_lo: float, f_hi: float) -> np.ndarray:
        f = rng.uniform(f_lo, f_hi)
        ph = rng.uniform(0.0, 2.0 * np.pi)
        return env * amp * np.sin(2.0 * np.pi * f * t + ph)

    tr.add("root_tx", wave(0.008, 0.12, 0.3))  # metres
    tr.add("root_ty", wave(0.008, 0.12, 0.3))
    tr.add("root_pitch", wave(0.5, 0.1, 0.25))  # degrees
    tr.add("root_roll", wave(0.5, 0.1, 0.25))
    tr.spine("flexion", wave(1.5, 0.2, 0.3))  # breathing
    tr.add("neck_flexion", wave(1.5, 0.1, 0.3))
    tr.add("neck_rotation", wave(2.0, 0.08, 0.2))
    tr.add("head_lateral", wave(1.0, 0.1, 0.3))


def _begin(
    body: BodyModel,
    *,
    fps: float = 25.0,
    duration: float = 8.0,
    frames: int | None = None,
    position: Sequence[float] = (0.0, 0.0),
    pelvis_height: float = 1.0,
    yaw: float = -90.0,
    secondary: float = 1.0,
    seed: int = 0,
    hold: float | None = None,
) -> tuple[_Track, np.ndarray, tuple[float, float]]:
    """The common parameters: rest pose, placement and secondary motion; the active window."""
    t = _timeline(fps, duration, frames)
    tr = _Track(body, t)
    _place(tr, position, pelvis_height, yaw)
    for name, v in REST_DEG.items():
        tr.add(name, v)
    _secondary(tr, secondary, seed)
    length = float(t[-1])
    h = 0.05 * length if hold is None else float(hold)
    if not 0 <= 2 * h < length:
        raise ValueError(f"hold {h} s leaves no time for the exercise ({length} s)")
    return tr, t, (h, length - h)


def _arm_angles(alpha: np.ndarray, beta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shoulder ``(flexion, abduction)`` degrees that point an arm in a given direction.

    The direction is the hanging arm raised sideways by ``alpha`` degrees, then swung
    forward about the vertical by ``beta`` degrees. With the shoulder's Euler order
    (flexion, then abduction) the arm points along ``(sin f cos a, s sin a, -cos f cos a)``
    in the body frame (``s = +1`` left, ``-1`` right), so the same angles mirror.
    """
    a, b = np.deg2rad(alpha), np.deg2rad(beta)
    dx, dy, dz = np.sin(b) * np.sin(a), np.cos(b) * np.sin(a), -np.cos(a)
    abd = np.degrees(np.arcsin(np.clip(dy, -1.0, 1.0)))
    flex = np.degrees(np.arctan2(dx, -dz))
    return flex, abd


# ----------------------------------------------------------------------------- exercises

EXERCISES: dict[str, Callable[..., Tensor]] = {}
"""Exercise name -> function ``(body, **params) -> theta (T, D)``."""

_COMMON_DOC = """
        **common: ``fps``, ``duration``, ``frames``, ``position``, ``pelvis_height``, ``yaw``,
            ``secondary``, ``seed``, ``hold`` (see the module docstring).

    Returns:
        Joint angles ``(T, D)``.
    """


def _exercise(fn: Callable[..., Tensor]) -> Callable[..., Tensor]:
    """Register an exercise in :data:`EXERCISES` under its name; its docstring, which ends
    with its own arguments, gets the common ones and the return value."""
    if fn.__doc__ is not None:  # None under python -OO
        fn.__doc__ = fn.__doc__.rstrip() + _COMMON_DOC
    EXERCISES[fn.__name__] = fn
    return fn


@_exercise
def shoulder_abduction(
    body: BodyModel,
    *,
    amplitude: float = 150.0,
    repetitions: int = 2,
    **common,
) -> Tensor:
    """Lateral raise of both arms, elbows almost straight.

    Args:
        amplitude: shoulder abduction at the peak, degrees (from the rest pose's 8).
    """
    tr, t, (w0, w1) = _begin(body, **common)
    _, p = repetitions_profile(t, w0, w1, repetitions)
    abd = (amplitude - REST_DEG["l_shoulder_abduction"]) * p
    for s in SIDES:
        tr.add(f"{s}_shoulder_abduction", abd)
        tr.add(f"{s}_clavicle_elevation", 0.12 * abd)  # scapulo-humeral rhythm
        tr.add(f"{s}_shoulder_rotation", -0.2 * abd)  # external rotation overhead
        tr.add(f"{s}_elbow_flexion", -7.0 * p)
    return tr.tensor()


@_exercise
def shoulder_flexion(
    body: BodyModel,
    *,
    amplitude: float = 150.0,
    repetitions: int = 2,
    **common,
) -> Tensor:
    """Forward raise of both arms, elbows almost straight.

    Args:
        amplitude: shoulder flexion at the peak, degrees.
    """
    tr, t, (w0, w1) = _begin(body, **common)
    _, p = repetitions_profile(t, w0, w1, repetitions)
    for s in SIDES:
        tr.add(f"{s}_shoulder_flexion", amplitude * p)
        tr.add(f"{s}_clavicle_elevation", 0.1 * amplitude * p)
        tr.add(f"{s}_shoulder_abduction", -4.0 * p)
        tr.add(f"{s}_elbow_flexion", -7.0 * p)
    return tr.tensor()


@_exercise
def elbow_flexion(
    body: BodyModel,
    *,
    amplitude: float = 130.0,
    repetitions: int = 4,
    alternate: bool = False,
    **common,
) -> Tensor:
    """Biceps curl: both elbows bend with the forearms turning palm up (supination).

    Args:
        amplitude: elbow flexion at the peak, degrees (from the rest pose's 12).
        alternate: left and right arm take turns (``repetitions`` per arm) instead of
            curling together.
    """
    tr, t, (w0, w1) = _begin(body, **common)
    if alternate:
        k, p = repetitions_profile(t, w0, w1, 2 * repetitions)
        prof = {"l": np.where(k % 2 == 0, p, 0.0), "r": np.where(k % 2 == 1, p, 0.0)}
    else:
        _, p = repetitions_profile(t, w0, w1, repetitions)
        prof = {"l": p, "r": p}
    for s in SIDES:
        tr.add(f"{s}_elbow_flexion", (amplitude - REST_DEG["l_elbow_flexion"]) * prof[s])
        tr.add(f"{s}_elbow_pronation", -60.0 * prof[s])
        tr.add(f"{s}_shoulder_flexion", 12.0 * prof[s])
        tr.add(f"{s}_wrist_flexion", 15.0 * prof[s])
    return tr.tensor()


@_exercise
def arm_circles(
    body: BodyModel,
    *,
    amplitude: float = 18.0,
    repetitions: int = 4,
    elevation: float = 65.0,
    forward: float = 25.0,
    **common,
) -> Tensor:
    """Both arms raised out to the sides draw forward circles, then come down.

    Args:
        amplitude: angular radius of the circles, degrees.
        repetitions: number of circles.
        elevation: sideways raise of the circles' centre, degrees.
        forward: forward swing of the circles' centre from the side, degrees.
    """
    tr, t, (w0, w1) = _begin(body, **common)
    rise = 0.18 * (w1 - w0)
    up = plateau(t, w0, w1, rise)
    c0, c1 = w0 + rise, w1 - rise
    radius = amplitude * plateau(t, c0, c1, 0.15 * (c1 - c0))
    phi = 2.0 * np.pi * repetitions * np.clip((t - c0) / max(c1 - c0, 1e-9), 0.0, 1.0)
    rest_abd = REST_DEG["l_shoulder_abduction"]
    alpha = rest_abd + (elevation - rest_abd) * up + radius * np.sin(phi)
    beta = forward * up + radius * np.cos(phi)
    flex, abd = _arm_angles(alpha, beta)
    for s in SIDES:
        tr.add(f"{s}_shoulder_flexion", flex)
        tr.add(f"{s}_shoulder_abduction", abd - rest_abd)
        tr.add(f"{s}_clavicle_elevation", 8.0 * up)
        tr.add(f"{s}_elbow_flexion", -7.0 * up)
    return tr.tensor()


@_exercise
def reach_across(
    body: BodyModel,
    *,
    amplitude: float = 1.0,
    repetitions: int = 4,
    **common,
) -> Tensor:
    """Reach across the body, right hand to the left and left hand to the right in turn.

    At ``amplitude = 1`` the reaching arm is raised forward 100 degrees and adducted 25
    across the midline, its clavicle protracted 15, the trunk turned 20 and the head 12
    towards the reach.

    Args:
        amplitude: fraction of that full reach (0..1.2).
        repetitions: number of reaches (odd ones with the right hand, first).
    """
    tr, t, (w0, w1) = _begin(body, **common)
    k, p = repetitions_profile(t, w0, w1, repetitions)
    p = amplitude * p
    right = k % 2 == 0
    turn = np.where(right, 1.0, -1.0) * p  # + turns the front to the left
    for s in SIDES:
        mine = np.where(right == (s == "r"), p, 0.0)
        tr.add(f"{s}_shoulder_flexion", 100.0 * mine)
        tr.add(f"{s}_shoulder_abduction", -(25.0 + REST_DEG["l_shoulder_abduction"]) * mine)
        tr.add(f"{s}_clavicle_protraction", 15.0 * mine)
        tr.add(f"{s}_elbow_flexion", -4.0 * mine)
        tr.add(f"{s}_shoulder_rotation", 20.0 * mine)
    tr.spine("rotation", 20.0 * turn)
    tr.add("neck_rotation", 7.0 * turn)
    tr.add("head_rotation", 5.0 * turn)
    return tr.tensor()


@_exercise
def trunk_rotation(
    body: BodyModel,
    *,
    amplitude: float = 35.0,
    repetitions: int = 4,
    **common,
) -> Tensor:
    """Standing trunk rotation, to the left and to the right in turn, arms relaxed.

    Args:
        amplitude: rotation of the thorax against the pelvis at the peak, degrees (spread
            evenly over the spine segments; the total range is 45).
        repetitions: number of turns (odd ones to the left, first).
    """
    tr, t, (w0, w1) = _begin(body, **common)
    k, p = repetitions_profile(t, w0, w1, repetitions)
    turn = np.where(k % 2 == 0, 1.0, -1.0) * p
    tr.spine("rotation", amplitude * turn)
    tr.add("neck_rotation", 0.15 * amplitude * turn)
    for s in SIDES:
        tr.add(f"{s}_shoulder_abduction", 6.0 * p)  # arms swing out a little
        tr.add(f"{s}_elbow_flexion", 10.0 * p)
    return tr.tensor()


@_exercise
def head_turn(
    body: BodyModel,
    *,
    amplitude: float = 50.0,
    repetitions: int = 4,
    **common,
) -> Tensor:
    """Cervical rotation: look over the left shoulder, then the right, in turn.

    Args:
        amplitude: rotation of the head against the thorax at the peak, degrees (60 % at
            the lower, 40 % at the upper cervical joint; the total range is 60).
        repetitions: number of turns (odd ones to the left, first).
    """
    tr, t, (w0, w1) = _begin(body, **common)
    k, p = repetitions_profile(t, w0, w1, repetitions)
    turn = np.where(k % 2 == 0, 1.0, -1.0) * p
    tr.add("neck_rotation", 0.6 * amplitude * turn)
    tr.add("head_rotation", 0.4 * amplitude * turn)
    tr.add("head_flexion", 4.0 * p)  # a slight nod as the chin turns
    return tr.tensor()


@_exercise
def alternating_arm_raises(
    body: BodyModel,
    *,
    amplitude: float = 150.0,
    repetitions: int = 2,
    **common,
) -> Tensor:
    """Forward raises with the left and the right arm in turn, half a period apart.

    The left arm starts; the right arm rises while the left one comes down.

    Args:
        amplitude: shoulder flexion at the peak, degrees.
        repetitions: raises per arm.
    """
    tr, t, (w0, w1) = _begin(body, **common)
    half = 0.5 * (w1 - w0) / (repetitions + 0.5)
    prof = {
        "l": repetitions_profile(t, w0, w1 - half, repetitions)[1],
        "r": repetitions_profile(t, w0 + half, w1, repetitions)[1],
    }
    for s in SIDES:
        tr.add(f"{s}_shoulder_flexion", amplitude * prof[s])
        tr.add(f"{s}_clavicle_elevation", 0.1 * amplitude * prof[s])
        tr.add(f"{s}_elbow_flexion", -7.0 * prof[s])
    # the trunk leans a little away from the raised arm (lateral > 0 bends to the left)
    tr.spine("lateral", 3.0 * (prof["r"] - prof["l"]))
    return tr.tensor()


@_exercise
def waving(
    body: BodyModel,
    *,
    amplitude: float = 25.0,
    repetitions: int = 6,
    side: str = "r",
    **common,
) -> Tensor:
    """Waving with one hand: the arm comes up to the side, the forearm upright, and swings.

    The upper arm is abducted 85 degrees and rotated externally 80 so that the bent elbow
    (100 degrees) holds the forearm up; the wave swings the forearm sideways by bending and
    stretching the elbow.

    Args:
        amplitude: elbow swing of the wave, degrees either way.
        repetitions: number of waves (back-and-forth swings).
        side: ``"r"`` or ``"l"``.
    """
    if side not in SIDES:
        raise ValueError(f"side must be 'l' or 'r', got {side!r}")
    tr, t, (w0, w1) = _begin(body, **common)
    rise = 0.2 * (w1 - w0)
    up = plateau(t, w0, w1, rise)
    c0, c1 = w0 + rise, w1 - rise
    env = plateau(t, c0, c1, 0.1 * (c1 - c0))
    wave = amplitude * env * np.sin(2.0 * np.pi * repetitions * (t - c0) / max(c1 - c0, 1e-9))
    s = side
    tr.add(f"{s}_shoulder_abduction", (85.0 - REST_DEG["l_shoulder_abduction"]) * up)
    tr.add(f"{s}_shoulder_rotation", -80.0 * up)
    tr.add(f"{s}_elbow_flexion", (100.0 - REST_DEG["l_elbow_flexion"]) * up + wave)
    tr.add(f"{s}_clavicle_elevation", 8.0 * up)
    tr.add(f"{s}_wrist_radial", 0.3 * wave)
    tr.add("neck_lateral", (4.0 if s == "r" else -4.0) * up)
    return tr.tensor()


PRIMARY_DOFS: dict[str, tuple[str, ...]] = {
    "shoulder_abduction": ("l_shoulder_abduction", "r_shoulder_abduction"),
    "shoulder_flexion": ("l_shoulder_flexion", "r_shoulder_flexion"),
    "elbow_flexion": ("l_elbow_flexion", "r_elbow_flexion"),
    "arm_circles": (
        "l_shoulder_flexion",
        "l_shoulder_abduction",
        "r_shoulder_flexion",
        "r_shoulder_abduction",
    ),
    "reach_across": (
        "l_shoulder_flexion",
        "l_shoulder_abduction",
        "r_shoulder_flexion",
        "r_shoulder_abduction",
    ),
    "trunk_rotation": tuple(f"spine_{k}_rotation" for k in range(1, 6)),
    "head_turn": ("neck_rotation", "head_rotation"),
    "alternating_arm_raises": ("l_shoulder_flexion", "r_shoulder_flexion"),
    "waving": ("r_shoulder_abduction", "r_shoulder_rotation", "r_elbow_flexion"),
}
"""The joints each exercise is about (with the default five spine segments)."""


def make_motion(name: str, body: BodyModel, **params) -> Tensor:
    """Joint angles ``(T, D)`` of exercise ``name`` (a key of :data:`EXERCISES`).

    Args:
        name: the exercise.
        body: the body model.
        **params: the exercise's keyword parameters (see the module docstring).
    """
    if name not in EXERCISES:
        raise KeyError(f"unknown exercise {name!r}; known: {sorted(EXERCISES)}")
    return EXERCISES[name](body, **params)


__all__ = [
    "EXERCISES",
    "PRIMARY_DOFS",
    "REST_DEG",
    "bump",
    "make_motion",
    "plateau",
    "repetitions_profile",
    "rest_pose",
    "smoothstep",
    *EXERCISES,
]
