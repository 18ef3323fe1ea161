"""A rendered person built from a motion-capture skeleton, never from eetorch's tracking model.

The figure of :mod:`eetorch.synth.figure` is dressed on eetorch's own body model; a
tracker that fits its own generator proves little. Here the figure comes from the BVH
clip itself: every primitive (capsules and ellipsoids of :class:`~eetorch.synth.render.Body3D`)
hangs on the global positions and rotations of the *whole* mocap skeleton, pelvis, spine,
chest, clavicles, arms, hands, neck, head, hips, thighs, shins and feet, all moving as
captured. Nothing here imports :mod:`eetorch.body`.

Pipeline (all numpy, float64):

1. :func:`scale_skeleton`: the BVH with its OFFSETs scaled by a :class:`MocapShape`
   (stature, legs, torso, arms, head, shoulder width; the root's position channels follow
   stature and legs so that the feet stay on the ground);
2. :func:`mocap_clip`: a window of the clip, resampled to the target frame rate (rotation
   channels unwrapped, then :func:`eetorch.data.bvh.resample`), optionally slowed down and
   with the horizontal pelvis translation removed ("on the spot"), forward kinematics in the
   eetorch world (``z`` up, metres) and a vertical shift that puts the soles on the floor
   ``z = 0``; its ``standard`` joints are the ground truth (the mapping of
   :func:`eetorch.data.bvh.bvh_standard_joints` on the scaled skeleton);
3. :func:`build_mocap_figure`: the :class:`~eetorch.synth.figure.FigureSequence`.

Each BVH joint's rest frame (all rotation channels zero) is, for the three CMU conversions
(:func:`eetorch.data.bvh.bvh_convention`), upright with ``+x`` the subject's left, ``+y``
up and ``+z`` forward; so ``BVH_TO_WORLD @ R_global`` gives, column by column, each
segment's left, up and forward directions in the world.

Letters: ``T`` frames, ``Jb`` BVH joints, ``N`` capsules, ``M`` ellipsoids.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from eetorch.data.bvh import (
    BVH,
    BVH_TO_WORLD,
    NAMING_JOINTS,
    STANDARD_MAPPINGS,
    bvh_convention,
    bvh_forward_kinematics,
    bvh_units,
    resample,
    side_name,
)
from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.synth.figure import FigureSequence
from eetorch.synth.scene import PART_IDS

__all__ = [
    "LANDMARKS",
    "MocapClip",
    "MocapShape",
    "build_mocap_figure",
    "floor_offset",
    "merge_figures",
    "mocap_clip",
    "random_shape",
    "scale_skeleton",
]

# Landmarks of the three naming conventions beyond the standard joints' (the thorax, skull,
# shoulder, elbow, wrist and hip of :data:`eetorch.data.bvh.NAMING_JOINTS`). ``{Side}`` is
# Left/Right, ``{S}`` L/R, ``{s}`` l/r (:func:`eetorch.data.bvh.side_name`); a tuple lists
# alternatives (the first the skeleton has is used).
# spine: the joints from the root up the back whose positions bound the lower segments;
# spine_frames: the joints whose rotations turn those segments (the segment from spine[i]
# to spine[i + 1], and the last one from spine[-1] to the thorax).
_FIGURE_LANDMARKS: dict[str, dict[str, str | tuple[str, ...]]] = {
    "3dsmax": {
        "root": "Hips",
        "spine": ("Hips", "Chest", "Chest2"),
        "spine_frames": ("lowerback", "Chest", "Chest2"),
        "collar": "{Side}Collar",
        "hand_end": ("{S}Fingers_End",),
        "knee": "{Side}Knee",
        "ankle": "{Side}Ankle",
        "toe_end": ("{Side}Toe_End",),
    },
    "mb": {
        "root": "Hips",
        "spine": ("Hips", "Spine", "Spine1"),
        "spine_frames": ("LowerBack", "Spine", "Spine1"),
        "collar": "{Side}Shoulder",  # the MB "LeftShoulder" is the clavicle
        "hand_end": ("{Side}HandIndex1_End", "{S}Fingers_End"),
        "knee": "{Side}Leg",
        "ankle": "{Side}Foot",
        "toe_end": ("{Side}ToeBase_End",),
    },
    "daz": {
        "root": "hip",
        "spine": ("hip", "abdomen", "chest"),
        "spine_frames": ("hip", "abdomen", "chest"),
        "collar": "{s}Collar",
        "hand_end": ("{s}Mid2_End",),
        "knee": "{s}Shin",
        "ankle": "{s}Foot",
        "toe_end": ("{s}Foot_End",),
    },
}

_STANDARD_LANDMARKS = ("thorax", "skull", "shoulder", "elbow", "wrist", "hip")

LANDMARKS: dict[str, dict[str, str | tuple[str, ...]]] = {
    conv: {**{k: NAMING_JOINTS[conv][k] for k in _STANDARD_LANDMARKS}, **own}
    for conv, own in _FIGURE_LANDMARKS.items()
}
"""Naming convention -> landmark -> BVH joint name (template)."""


def _landmark(bvh: BVH, conv: str, key: str, side: str | None = None) -> int:
    """Index of landmark ``key`` (of ``side`` ``"l"``/``"r"`` for per-side landmarks)."""
    spec = LANDMARKS[conv][key]
    cands = (spec,) if isinstance(spec, str) else spec
    for c in cands:
        name = side_name(c, side) if side else c
        if name in bvh.names:
            return bvh.names.index(name)
    raise KeyError(f"{bvh.path}: no joint for landmark {key!r} ({side}); tried {cands}")


def _convention(bvh: BVH) -> str:
    conv = bvh_convention(bvh)
    if conv is None or conv not in LANDMARKS:
        raise KeyError(f"{bvh.path}: unknown skeleton naming, known: {sorted(LANDMARKS)}")
    return conv


# ----------------------------------------------------------------------------- shape


@dataclass(frozen=True)
class MocapShape:
    """Body shape of the rendered person: proportions (which move the ground truth) and
    girths (which do not).

    Proportions scale the BVH OFFSETs: ``stature`` all of them (and the root's position
    channels), ``legs`` the segments from the hip joints down, ``torso`` the spine and
    clavicle mounts, ``arms`` upper arm, forearm and hand, ``head`` the neck and skull;
    ``shoulder_width`` sets the distance between the gleno-humeral centres in the rest pose
    (metres, after ``stature``) by moving the shoulder joints sideways.

    Girths (metres unless noted): ``girth`` multiplies every limb radius; ``chest_width``
    and ``chest_depth`` are the chest's full width and depth, ``waist_width`` the
    abdomen's, ``hip_width`` the pelvis's; the head is an ellipsoid of ``head_size``
    (semi-axes: front-back, side, crown).
    """

    stature: float = 1.0
    legs: float = 1.0
    torso: float = 1.0
    arms: float = 1.0
    head: float = 1.0
    shoulder_width: float = 0.35
    girth: float = 1.0
    chest_width: float = 0.29
    chest_depth: float = 0.2
    waist_width: float = 0.27
    hip_width: float = 0.32
    head_size: tuple[float, float, float] = (0.1, 0.078, 0.115)
    upper_arm_radius: float = 0.045
    forearm_radius: float = 0.036
    hand_length: float = 0.17
    thigh_radius: float = 0.072
    shin_radius: float = 0.05
    neck_radius: float = 0.052
    foot_radius: float = 0.038
    ankle_height: float = 0.075

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["head_size"] = list(self.head_size)
        return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in d.items()}


def random_shape(rng: np.random.Generator) -> MocapShape:
    """A plausible adult body shape drawn from ``rng`` (proportions within +-6 %, stature
    0.94-1.1, girths 0.85-1.25)."""
    u = rng.uniform
    girth = float(u(0.85, 1.25))
    shoulder = float(u(0.32, 0.39))
    chest = float(np.clip(u(0.26, 0.31) * (0.8 + 0.2 * girth), 0.24, shoulder - 0.05))
    return MocapShape(
        stature=float(u(0.94, 1.1)),
        legs=float(u(0.95, 1.05)),
        torso=float(u(0.95, 1.06)),
        arms=float(u(0.95, 1.05)),
        head=float(u(0.95, 1.05)),
        shoulder_width=shoulder,
        girth=girth,
        chest_width=chest,
        chest_depth=float(u(0.18, 0.23) * (0.75 + 0.25 * girth)),
        waist_width=float(chest * u(0.85, 1.0)),
        hip_width=float(u(0.3, 0.35) * (0.8 + 0.2 * girth)),
        head_size=(float(u(0.095, 0.105)), float(u(0.074, 0.082)), float(u(0.11, 0.12))),
    )


def _descendants(bvh: BVH, j: int) -> list[int]:
    out, stack = [], [j]
    while stack:
        k = stack.pop()
        out.append(k)
        stack.extend(int(c) for c in np.flatnonzero(bvh.parents == k))
    return out


def scale_skeleton(bvh: BVH, shape: MocapShape) -> BVH:
    """The BVH with OFFSETs (and root position channels) scaled to ``shape``'s proportions.

    Units stay the file's; ``shape.stature`` is not applied here (it multiplies the metric
    scale, see :func:`mocap_clip`) except in ``shoulder_width``, which is the target width
    after it.

    Args:
        bvh: a parsed clip of a known naming convention.
        shape: the body shape.

    Returns:
        A new :class:`~eetorch.data.bvh.BVH` (the input is not modified).
    """
    conv = _convention(bvh)
    off = bvh.offsets.copy()
    factor = np.ones(bvh.num_joints)
    # head: the skull joint (neck length) and everything above it
    skull = _landmark(bvh, conv, "skull")
    factor[_descendants(bvh, skull)] = shape.head
    for side in ("l", "r"):
        hip = _landmark(bvh, conv, "hip", side)
        factor[[k for k in _descendants(bvh, hip) if k != hip]] = shape.legs
        elbow = _landmark(bvh, conv, "elbow", side)
        factor[_descendants(bvh, elbow)] = shape.arms
        factor[_landmark(bvh, conv, "collar", side)] = shape.torso
    for name in LANDMARKS[conv]["spine"][1:] + (LANDMARKS[conv]["thorax"],):
        factor[bvh.index(name)] = shape.torso
    off *= factor[:, None]
    # shoulder width: move the gleno-humeral joints sideways (BVH x is the subject's left)
    metres = bvh_units(bvh) * shape.stature
    rest = dataclasses.replace(bvh, offsets=off, motion=np.zeros((1, bvh.motion.shape[1])))
    _, X = bvh_forward_kinematics(rest, 1.0)
    ls, rs = (_landmark(bvh, conv, "shoulder", s) for s in ("l", "r"))
    width = (X[0, ls, 0] - X[0, rs, 0]) * metres
    delta = 0.5 * (shape.shoulder_width - width) / metres
    off[ls, 0] += delta
    off[rs, 0] -= delta
    motion = bvh.motion.copy()
    root = bvh.index(str(LANDMARKS[conv]["root"]))
    c0 = bvh.channel_start[root]
    for k, ch in enumerate(bvh.channels[root]):
        if ch.endswith("position"):
            motion[:, c0 + k] *= shape.legs
    return dataclasses.replace(bvh, offsets=off, motion=motion)


# ----------------------------------------------------------------------------- motion


@dataclass(frozen=True)
class MocapClip:
    """A window of a mocap clip in the eetorch world (metres, ``z`` up), ``T`` frames.

    Attributes:
        bvh: the (proportion-scaled) skeleton the positions were computed from.
        convention: its naming convention.
        positions: ``(T, Jb, 3)`` global joint positions.
        rotations: ``(T, Jb, 3, 3)`` world rotations of the joints' frames (columns: left,
            up, forward of the segment each joint turns).
        standard: ``(T, 10, 3)`` standard joints (:data:`~eetorch.data.sequence.STANDARD_JOINTS`).
        fps: frame rate of the frames (the playback rate).
        start, duration: the window in the source clip, seconds.
        speed: playback speed (0.5: slowed down twice).
        on_spot: whether the horizontal pelvis translation was removed.
        shape: the body shape.
        shift: ``(T, 3)`` translation added to the captured positions in each frame (the
            on-spot correction and the floor offset): a static object of the capture room at
            ``X`` is at ``X + shift[i]`` in frame ``i``.
    """

    bvh: BVH
    convention: str
    positions: np.ndarray
    rotations: np.ndarray
    standard: np.ndarray
    fps: float
    start: float
    duration: float
    speed: float
    on_spot: bool
    shape: MocapShape
    shift: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    def joint(self, key: str, side: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(T, 3)`` and rotations ``(T, 3, 3)`` of a landmark of :data:`LANDMARKS`."""
        j = _landmark(self.bvh, self.convention, key, side)
        return self.positions[:, j], self.rotations[:, j]

    def facing(self) -> np.ndarray:
        """Mean horizontal facing direction ``(3,)`` (unit, from the hip and shoulder lines)."""
        lh, _ = self.joint("hip", "l")
        rh, _ = self.joint("hip", "r")
        ls, _ = self.joint("shoulder", "l")
        rs, _ = self.joint("shoulder", "r")
        left = _unit(lh - rh) + _unit(ls - rs)
        f = np.cross(left, np.array([0.0, 0.0, 1.0]))
        f[:, 2] = 0.0
        f = _unit(f).mean(0)
        n = np.linalg.norm(f)
        return f / n if n > 1e-6 else np.array([0.0, -1.0, 0.0])


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return v / np.maximum(n, 1e-12)


def _rotation_columns(bvh: BVH) -> np.ndarray:
    """Boolean ``(C,)``: which motion columns are rotation channels."""
    rot = np.zeros(bvh.motion.shape[1], dtype=bool)
    for j in range(bvh.num_joints):
        for k, ch in enumerate(bvh.channels[j]):
            rot[bvh.channel_start[j] + k] = ch.endswith("rotation")
    return rot


def sample_motion(bvh: BVH, start: float, duration: float, fps: float) -> np.ndarray:
    """Channel values of ``[start, start + duration]`` seconds at ``fps`` ``(T', C)``.

    Rotation channels are unwrapped (no 360-degree jumps) before the linear interpolation of
    :func:`eetorch.data.bvh.resample`.
    """
    src = bvh.fps
    i0 = max(0, int(np.floor(start * src)))
    i1 = min(bvh.num_frames - 1, int(np.ceil((start + duration) * src)))
    if i1 <= i0:
        raise ValueError(
            f"{bvh.path}: empty window {start}+{duration}s of a {bvh.num_frames}-frame clip"
        )
    m = bvh.motion[i0 : i1 + 1].copy()
    rot = _rotation_columns(bvh)
    m[:, rot] = np.unwrap(m[:, rot], period=360.0, axis=0)
    out = resample(m, src, fps)
    # drop the part before ``start`` (window starts between source frames)
    skip = int(round((start - i0 / src) * fps))
    n = int(round(duration * fps)) + 1
    return out[skip : skip + n]


def mocap_clip(
    bvh: BVH,
    start: float,
    duration: float,
    *,
    fps: float = 25.0,
    speed: float = 1.0,
    on_spot: bool = False,
    shape: MocapShape | None = None,
    floor: bool = True,
    subframes: np.ndarray | None = None,
) -> MocapClip:
    """A window of ``bvh`` as the rendered subject moves it.

    Args:
        bvh: the parsed clip (a known naming convention).
        start: window start in the source clip, seconds.
        duration: window length in source seconds (the sequence lasts ``duration / speed``).
        fps: output (playback) frame rate.
        speed: playback speed; ``0.5`` doubles the frames for the same window.
        on_spot: subtract the pelvis's horizontal displacement from frame 0 (everything else
            as captured).
        shape: body shape (default :class:`MocapShape`).
        floor: shift vertically so that the floor of the capture is at ``z = 0``
            (:func:`floor_offset`, from the whole clip).
        subframes: optional frame offsets (fractions of a frame, e.g. ``[-0.25, 0, 0.25]``):
            the clip is then sampled at ``T * S`` times ``i + offsets[k]`` (frame-major), with
            the on-spot and floor corrections of the plain frames (for motion blur).

    Returns:
        The :class:`MocapClip`.
    """
    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    shape = shape or MocapShape()
    conv = _convention(bvh)
    sk = scale_skeleton(bvh, shape)
    rate = fps / speed  # samples per source second
    motion = sample_motion(sk, start, duration, rate)
    T = motion.shape[0]
    metres = bvh_units(bvh) * shape.stature

    def fk(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R, X = bvh_forward_kinematics(dataclasses.replace(sk, motion=m), metres)
        return BVH_TO_WORLD @ R, X @ BVH_TO_WORLD.T

    R, X = fk(motion)
    mapping = STANDARD_MAPPINGS[conv]
    pel = [sk.index(n) for n in mapping["pelvis"]]
    shift = np.zeros((T, 3))
    if on_spot:
        p = X[:, pel].mean(1)
        shift[:, :2] = -(p[:, :2] - p[:1, :2])
    X = X + shift[:, None]
    if floor:
        dz = floor_offset(sk, shape)
        shift[:, 2] += dz
        X[..., 2] += dz
    if subframes is not None:
        offs = np.asarray(subframes, dtype=np.float64)
        s = np.clip(np.arange(T)[:, None] + offs[None, :], 0, T - 1).reshape(-1)
        i0 = np.minimum(np.floor(s).astype(np.int64), max(T - 2, 0))
        w = (s - i0)[:, None]
        m_sub = (1 - w) * motion[i0] + w * motion[np.minimum(i0 + 1, T - 1)]
        R, X = fk(m_sub)
        X = X + np.repeat(shift, len(offs), axis=0)[:, None]
    standard = np.stack(
        [X[:, [sk.index(n) for n in mapping[j]]].mean(1) for j in STANDARD_JOINTS], 1
    )
    return MocapClip(
        bvh=sk,
        convention=conv,
        positions=X,
        rotations=R,
        standard=standard,
        fps=float(fps),
        start=float(start),
        duration=float(duration),
        speed=float(speed),
        on_spot=bool(on_spot),
        shape=shape,
        shift=shift if subframes is None else np.repeat(shift, len(subframes), axis=0),
    )


def floor_offset(bvh: BVH, shape: MocapShape, fps: float = 10.0) -> float:
    """Vertical shift (metres) that puts the capture's floor at ``z = 0``: minus the 5th
    percentile over the whole clip (sampled at ``fps``) of the lowest sole in each frame.

    Args:
        bvh: the already proportion-scaled skeleton (:func:`scale_skeleton`).
        shape: its body shape (stature, ankle height, foot radius).
    """
    conv = _convention(bvh)
    total = (bvh.num_frames - 1) / bvh.fps
    m = sample_motion(bvh, 0.0, total, fps) if total > 0 else bvh.motion[:1]
    R, X = bvh_forward_kinematics(
        dataclasses.replace(bvh, motion=m), bvh_units(bvh) * shape.stature
    )
    soles = _soles(X @ BVH_TO_WORLD.T, BVH_TO_WORLD @ R, bvh, conv, shape)
    return float(-np.percentile(soles.min(axis=1), 5))


def _foot_points(ankle, R_ankle, toe_end, shape: MocapShape):
    """Heel and toe centres of the foot capsule and the sole direction ``(T, 3)`` each."""
    fwd = toe_end - ankle
    up = R_ankle[..., :, 1]
    up = _unit(up - np.sum(up * _unit(fwd), -1, keepdims=True) * _unit(fwd))
    length = np.linalg.norm(fwd, axis=-1, keepdims=True)
    fwd = _unit(fwd)
    h = shape.ankle_height * shape.stature * shape.legs
    r = shape.foot_radius * shape.girth**0.5
    # sole plane h below the ankle, along the foot's own up; toe at the toe end's reach
    base = ankle - (h - r) * up
    along = np.maximum(np.sum((toe_end - base) * fwd, -1, keepdims=True), 0.1 * length)
    heel = base - 0.05 * fwd
    toe = base + (along - 0.25 * r) * fwd
    return heel, toe, r


def _soles(X, R, bvh: BVH, conv: str, shape: MocapShape) -> np.ndarray:
    """Lowest points of both feet ``(T, 4)`` (heel and toe of each foot, minus the radius)."""
    out = []
    for side in ("l", "r"):
        a = _landmark(bvh, conv, "ankle", side)
        t = _landmark(bvh, conv, "toe_end", side)
        heel, toe, r = _foot_points(X[:, a], R[:, a], X[:, t], shape)
        out += [heel[:, 2] - r, toe[:, 2] - r]
    return np.stack(out, axis=1)


# ----------------------------------------------------------------------------- figure


def _frame(up: np.ndarray, left_hint: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` with columns (forward, left, up) from an up axis and a left hint."""
    up = _unit(up)
    left = _unit(left_hint - np.sum(left_hint * up, -1, keepdims=True) * up)
    fwd = np.cross(left, up)
    return np.stack([fwd, left, up], axis=-1)


def build_mocap_figure(clip: MocapClip, part_offset: int = 0) -> FigureSequence:
    """The rendered person of a mocap clip.

    Primitives (part ids of :data:`~eetorch.synth.scene.PART_IDS`, plus ``part_offset``):
    pelvis, abdomen and chest ellipsoids oriented by the spine, two waist capsules, a
    shoulder capsule across the clavicles, neck capsule, head ellipsoid (local ``+x`` the
    face, ``+z`` the crown), upper-arm and forearm capsules, hand ellipsoids along the hand,
    thigh and shin capsules and foot capsules from heel to toe. Texture reference vectors
    are the forward axes of the BVH segments, so patterns turn with them.

    Args:
        clip: the subject (:func:`mocap_clip`).
        part_offset: added to every part id (a second person gets its own materials).

    Returns:
        A :class:`~eetorch.synth.figure.FigureSequence` of ``len(clip)`` frames (or of the
        clip's sub-frames).
    """
    sh = clip.shape
    g = sh.girth
    T = clip.positions.shape[0]
    caps: list[tuple] = []
    ells: list[tuple] = []

    def cap(name, a, b, r, part, ref):
        caps.append((name, a, b, float(r), part, np.broadcast_to(ref, (T, 3))))

    def ell(name, c, rot, axes, part):
        ells.append((name, c, rot, np.asarray(axes, dtype=np.float64), part))

    def pos(key, side=None):
        return clip.joint(key, side)[0]

    def rot(key, side=None):
        return clip.joint(key, side)[1]

    bvh, conv = clip.bvh, clip.convention
    P = clip.positions
    Rw = clip.rotations
    spine = [P[:, bvh.index(n)] for n in LANDMARKS[conv]["spine"]]
    spine_R = [Rw[:, bvh.index(n)] for n in LANDMARKS[conv]["spine_frames"]]
    thorax, skull = pos("thorax"), pos("skull")
    lhip, rhip = pos("hip", "l"), pos("hip", "r")
    hips = 0.5 * (lhip + rhip)
    root_R = rot("root")

    # pelvis: an ellipsoid around the hip joints, oriented by the root
    pel_up = root_R[..., :, 1]
    pel = _frame(pel_up, lhip - rhip)
    ell("pelvis", hips + 0.035 * pel_up, pel, (0.1 * g**0.7, 0.5 * sh.hip_width, 0.12), "pelvis")

    # abdomen: two capsules up the lower spine plus an ellipsoid; chest ellipsoid above
    mid = spine[-1]  # bottom of the chest segment
    waist_lo = hips + 0.08 * pel_up
    ab = _frame(mid - waist_lo, spine_R[1][..., :, 0])
    wr = 0.085 * g**0.8
    wo = max(0.5 * sh.waist_width - wr, 0.02)
    for side, sg in (("l", 1.0), ("r", -1.0)):
        off = sg * wo * ab[..., :, 1]
        cap(f"waist_{side}", waist_lo + off, mid + off, wr, "torso", ab[..., :, 0])
    ch = _frame(thorax - mid, spine_R[-1][..., :, 0])
    ch_len = np.linalg.norm(thorax - mid, axis=-1)[:, None]
    centre = mid + 0.5 * (thorax - mid) - 0.02 * ch[..., :, 2] - 0.015 * ch[..., :, 0]
    half_h = float(np.median(0.5 * ch_len)) + 0.05
    ell("chest", centre, ch, (0.5 * sh.chest_depth * g**0.5, 0.5 * sh.chest_width, half_h), "torso")

    # shoulders: across the clavicles, most of the way out to the gleno-humeral joints
    ls, rs = pos("shoulder", "l"), pos("shoulder", "r")
    drop = -0.015 * ch[..., :, 2]
    cap(
        "shoulders",
        thorax + 0.78 * (ls - thorax) + drop,
        thorax + 0.78 * (rs - thorax) + drop,
        0.056 * g**0.8,
        "shoulders",
        ch[..., :, 0],
    )
    neck_R = rot("thorax")
    cap(
        "neck",
        thorax - 0.02 * ch[..., :, 2],
        skull,
        sh.neck_radius * g**0.6,
        "neck",
        neck_R[..., :, 2],
    )

    # head: ellipsoid in the skull's frame, centred above and in front of the skull base
    head_R = rot("skull")
    hf = _frame(head_R[..., :, 1], head_R[..., :, 0])
    s = clip.shape.head * clip.shape.stature
    centre = skull + s * (0.075 * hf[..., :, 2] + 0.015 * hf[..., :, 0])
    ell("head", centre, hf, np.asarray(sh.head_size) * s, "head")

    for side in ("l", "r"):
        sho, elb, wri = pos("shoulder", side), pos("elbow", side), pos("wrist", side)
        cap(f"{side}_upper_arm", sho, elb, sh.upper_arm_radius * g, f"{side}_upper_arm",
            rot("shoulder", side)[..., :, 2])  # fmt: skip
        cap(f"{side}_forearm", elb, wri, sh.forearm_radius * g, f"{side}_forearm",
            rot("elbow", side)[..., :, 2])  # fmt: skip
        # hand: from the wrist towards the fingers' end, palm across the thumb side
        wr_R = rot("wrist", side)
        hand_dir = _unit(pos("hand_end", side) - wri)
        length = sh.hand_length * sh.arms * sh.stature
        width_hint = wr_R[..., :, 2]
        hr = _frame(hand_dir, width_hint)  # columns: thickness, width, along the hand
        ell(f"{side}_hand", wri + 0.42 * length * hand_dir, hr,
            (0.016 * g**0.5, 0.042 * g**0.5, 0.5 * length), f"{side}_hand")  # fmt: skip

        hip, knee, ank = pos("hip", side), pos("knee", side), pos("ankle", side)
        cap(f"{side}_thigh", hip, knee, sh.thigh_radius * g, f"{side}_thigh",
            rot("hip", side)[..., :, 2])  # fmt: skip
        cap(f"{side}_shin", knee, ank, sh.shin_radius * g, f"{side}_shin",
            rot("knee", side)[..., :, 2])  # fmt: skip
        heel, toe, r = _foot_points(ank, rot("ankle", side), pos("toe_end", side), sh)
        cap(f"{side}_foot", heel, toe, r, f"{side}_foot", rot("ankle", side)[..., :, 1])

    return FigureSequence(
        cap_a=np.stack([c[1] for c in caps], axis=1),
        cap_b=np.stack([c[2] for c in caps], axis=1),
        cap_radius=np.array([c[3] for c in caps]),
        cap_part=np.array([PART_IDS[c[4]] + part_offset for c in caps], dtype=np.int64),
        cap_ref=np.stack([c[5] for c in caps], axis=1),
        cap_names=tuple(c[0] for c in caps),
        ell_center=np.stack([e[1] for e in ells], axis=1),
        ell_rotation=np.stack([e[2] for e in ells], axis=1),
        ell_axes=np.stack([e[3] for e in ells]),
        ell_part=np.array([PART_IDS[e[4]] + part_offset for e in ells], dtype=np.int64),
        ell_names=tuple(e[0] for e in ells),
    )


def merge_figures(
    *figures: FigureSequence, names: Mapping[int, str] | None = None
) -> FigureSequence:
    """Several figures (same frame count) as one, e.g. the subject and a second person.

    Primitive names of figure ``k > 0`` get the prefix ``names[k]`` (default ``"p<k>_"``).
    """
    if not figures:
        raise ValueError("need at least one figure")
    T = len(figures[0])
    if any(len(f) != T for f in figures):
        raise ValueError(
            f"figures must have the same number of frames, got {[len(f) for f in figures]}"
        )

    def pre(k: int) -> str:
        return "" if k == 0 else (names or {}).get(k, f"p{k}_")

    cat = np.concatenate
    return FigureSequence(
        cap_a=cat([f.cap_a for f in figures], 1),
        cap_b=cat([f.cap_b for f in figures], 1),
        cap_radius=cat([f.cap_radius for f in figures]),
        cap_part=cat([f.cap_part for f in figures]),
        cap_ref=cat([f.cap_ref for f in figures], 1),
        cap_names=tuple(pre(k) + n for k, f in enumerate(figures) for n in f.cap_names),
        ell_center=cat([f.ell_center for f in figures], 1),
        ell_rotation=cat([f.ell_rotation for f in figures], 1),
        ell_axes=cat([f.ell_axes for f in figures]),
        ell_part=cat([f.ell_part for f in figures]),
        ell_names=tuple(pre(k) + n for k, f in enumerate(figures) for n in f.ell_names),
    )
