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

A capture without a skeleton (markers, rigid targets: :mod:`eetorch.data.c3d`,
:mod:`eetorch.data.keraal`) gets one from its estimated joint centres,
:func:`centre_skeleton`: a BVH of the CMU 3dsMax naming whose bones keep their median
lengths and take their directions from the joint centres, with legs of stated proportions
where the capture has none; it then goes through the same three steps.

The figure's joints (:class:`FigureJoints`) are found by the skeleton's naming
(:func:`eetorch.data.bvh.bvh_convention`, the tables of :data:`LANDMARKS`: the three CMU
conversions, Mixamo, LAFAN1, Bandai-Namco), or named by a joint mapping file
(:mod:`eetorch.data.joint_mapping`, its ``figure:`` section), passed as ``mapping=`` (to
:func:`mocap_clip`, and to :func:`eetorch.synth.mocap_suite.render_mocap_sequence`, which reads
the BVH file itself).

Each BVH joint's rest frame (all rotation channels zero) must be upright with ``+x`` the
subject's left, ``+y`` up and ``+z`` forward, as in the CMU conversions; then
``BVH_TO_WORLD @ R_global`` gives, column by column, each segment's left, up and forward
directions in the world. :func:`figure_refusal` tells a rig whose rest pose does not stand
so (bones along a local axis, as LAFAN1's own files are described to have them).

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
    BVH_UNITS,
    HEAD_TOPS,
    NAMING_JOINTS,
    NAMING_TITLES,
    STANDARD_MAPPINGS,
    bvh_convention,
    bvh_forward_kinematics,
    joint_lookup,
    resample,
    side_name,
    with_head_top,
)
from eetorch.data.joint_mapping import (
    FIGURE_JOINTS,
    JointMapping,
    JointMappingError,
    mapping_indices,
)
from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.synth.figure import FigureSequence
from eetorch.synth.scene import PART_IDS

__all__ = [
    "CMU13_LEGS",
    "LANDMARKS",
    "MAPPED",
    "POSTURES",
    "SPINE_FRACTIONS",
    "FigureJoints",
    "MocapClip",
    "MocapShape",
    "build_mocap_figure",
    "centre_skeleton",
    "figure_joints",
    "figure_refusal",
    "floor_offset",
    "merge_figures",
    "mocap_clip",
    "random_shape",
    "scale_skeleton",
]

# Landmarks of the naming conventions beyond the standard joints' (the thorax, skull,
# shoulder, elbow, wrist and hip of :data:`eetorch.data.bvh.NAMING_JOINTS`). ``{Side}`` is
# Left/Right, ``{S}`` L/R, ``{s}`` l/r (:func:`eetorch.data.bvh.side_name`); a tuple lists
# alternatives (the first the skeleton has is used; a skeleton with no ``hand_end`` gets
# hands that continue the forearm).
# spine: the joints from the root up the back whose positions bound the lower segments;
# spine_frames: the joints whose rotations turn those segments (the segment from spine[i]
# to spine[i + 1], and the last one from spine[-1] to the thorax). Only spine[1:] and
# spine_frames[1:] are read, and the two agree there.
_MIXAMO_TRUNK: dict[str, str | tuple[str, ...]] = {
    "root": "Hips",
    "spine": ("Hips", "Spine1", "Spine2"),
    "spine_frames": ("Spine", "Spine1", "Spine2"),
    "collar": "{Side}Shoulder",
    "knee": "{Side}Leg",
    "ankle": "{Side}Foot",
}
"""Mixamo's and LAFAN1's trunk, clavicles and legs."""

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
    # Mixamo: Hips -> Spine -> Spine1 -> Spine2 (the clavicles hang on it) -> Neck; its Spine
    # plays CMU's LowerBack (its OFFSET is not scaled with the torso). Fingers end in
    # {Side}HandMiddle4 / {Side}HandIndex4 where the rig has them; LeftToeBase -> LeftToe_End.
    "mixamo": {
        **_MIXAMO_TRUNK,
        "hand_end": ("{Side}HandMiddle4", "{Side}HandIndex4", "{Side}Hand_End"),
        "toe_end": ("{Side}Toe_End", "{Side}ToeBase_End"),
    },
    # LAFAN1: the trunk and limbs named as Mixamo's; no fingers (the hand's End Site, at zero
    # OFFSET in the data set's files: the hand then continues the forearm); LeftFoot -> LeftToe.
    "lafan1": {
        **_MIXAMO_TRUNK,
        "hand_end": ("{Side}Hand_End",),
        "toe_end": ("{Side}Toe_End",),
    },
    # Bandai-Namco: joint_Root -> Hips -> Spine -> Chest (the clavicles Shoulder_L/R hang on
    # it) -> Neck; UpperLeg_L -> LowerLeg_L -> Foot_L -> Toes_L; Hand_L's End Site.
    "bandai": {
        "root": "Hips",
        "spine": ("Hips", "Spine", "Chest"),
        "spine_frames": ("Hips", "Spine", "Chest"),
        "collar": "Shoulder_{S}",
        "hand_end": ("Hand_{S}_End",),
        "knee": "LowerLeg_{S}",
        "ankle": "Foot_{S}",
        "toe_end": ("Toes_{S}_End",),
    },
}

_STANDARD_LANDMARKS = ("thorax", "skull", "shoulder", "elbow", "wrist", "hip")

LANDMARKS: dict[str, dict[str, str | tuple[str, ...]]] = {
    conv: {**{k: NAMING_JOINTS[conv][k] for k in _STANDARD_LANDMARKS}, **own}
    for conv, own in _FIGURE_LANDMARKS.items()
}
"""Naming convention -> landmark -> BVH joint name (template)."""

MAPPED = "mapping"
"""The convention of a figure whose joints a joint mapping file names."""

_SIDED = ("hip", "knee", "ankle", "toe_end", "collar", "shoulder", "elbow", "wrist", "hand_end")
"""The landmarks of each side (keys ``l_<landmark>``, ``r_<landmark>`` of :class:`FigureJoints`)."""


@dataclass(frozen=True)
class FigureJoints:
    """The joints the figure hangs on, as indices of one skeleton's joints.

    Attributes:
        convention: the naming (a key of :data:`LANDMARKS`) or :data:`MAPPED`.
        units: metres per BVH unit.
        joints: landmark -> joint index: ``root``, ``thorax``, ``skull`` and, per side,
            ``l_hip`` ... ``r_hand_end`` (:data:`_SIDED`; ``*_hand_end`` ``None`` where the
            skeleton has no end of the fingers: the hand continues the forearm).
        spine, spine_frames: joint indices (:data:`LANDMARKS`).
        standard: standard joint -> the joint indices averaged for it (the ground truth).
    """

    convention: str
    units: float
    joints: Mapping[str, int | None]
    spine: tuple[int, ...]
    spine_frames: tuple[int, ...]
    standard: Mapping[str, tuple[int, ...]]

    def index(self, key: str, side: str | None = None) -> int | None:
        """Joint index of landmark ``key`` (of ``side`` ``"l"``/``"r"`` for per-side ones)."""
        return self.joints[f"{side}_{key}" if side else key]


def _naming_joints(bvh: BVH, conv: str) -> FigureJoints:
    """The figure's joints of a skeleton of naming ``conv`` (names found as
    :func:`eetorch.data.bvh.joint_lookup` finds them, the exact name first)."""
    table = LANDMARKS[conv]
    look = joint_lookup(bvh)

    def find(name: str) -> int | None:
        return bvh.names.index(name) if name in bvh.names else look.get(name)

    def landmark(key: str, side: str | None = None, optional: bool = False) -> int | None:
        spec = table[key]
        cands = (spec,) if isinstance(spec, str) else spec
        for c in cands:
            k = find(side_name(c, side) if side else c)
            if k is not None:
                return k
        if optional:
            return None
        tried = ", ".join(side_name(c, side) if side else c for c in cands)
        field = f"{side}_{key}" if side else key
        raise KeyError(
            f"{bvh.path}: no joint for the mocap figure's {field} in this "
            f"{NAMING_TITLES[conv]} skeleton (tried {tried})"
        )

    def named(name: str) -> int:
        k = find(name)
        if k is None:
            raise KeyError(f"{bvh.path}: no joint named {name!r}")
        return k

    joints: dict[str, int | None] = {k: landmark(k) for k in ("root", "thorax", "skull")}
    for side in ("l", "r"):
        for k in _SIDED:
            joints[f"{side}_{k}"] = landmark(k, side, optional=k == "hand_end")
    standard = STANDARD_MAPPINGS[conv]
    return FigureJoints(
        convention=conv,
        units=BVH_UNITS[conv],
        joints=joints,
        spine=tuple(named(n) for n in table["spine"]),
        spine_frames=tuple(named(n) for n in table["spine_frames"]),
        standard={j: tuple(named(n) for n in standard[j]) for j in STANDARD_JOINTS},
    )


def figure_joints(bvh: BVH, mapping: JointMapping | None = None) -> FigureJoints:
    """The joints the figure of ``bvh`` hangs on.

    Args:
        bvh: the skeleton (for LAFAN1 and Bandai-Namco with their head's top completed,
            :func:`eetorch.data.bvh.with_head_top`, as :func:`scale_skeleton` does).
        mapping: a joint mapping (:func:`eetorch.data.joint_mapping.read_joint_mapping`):
            the ground truth is its ``joints``, the units its ``units`` (else the naming's),
            the figure its ``figure:`` section (else the naming's landmarks). ``None``: the
            naming's.

    Raises:
        KeyError: no mapping and a skeleton of no known naming, or a landmark it lacks.
        JointMappingError: the mapping names a joint the skeleton lacks, or lacks the units
            or the ``figure:`` section a skeleton of no known naming needs.
    """
    conv = bvh_convention(bvh)
    if mapping is None:
        if conv is None or conv not in LANDMARKS:
            raise KeyError(f"{bvh.path}: unknown skeleton naming, known: {sorted(LANDMARKS)}")
        return _naming_joints(bvh, conv)
    standard, figure = mapping_indices(mapping, bvh)
    units = mapping.scale if mapping.scale is not None else BVH_UNITS.get(conv or "")
    if units is None:
        raise JointMappingError(
            f"{mapping.path}: units: missing, needed for a skeleton of no known naming "
            "(metres per unit: a number, or m, cm, mm, cmu)"
        )
    if figure is None:
        if conv is None:
            raise JointMappingError(
                f"{mapping.path}: figure: missing, needed for a skeleton of no known naming "
                f"(the mocap figure's joints: {', '.join(FIGURE_JOINTS)})"
            )
        own = _naming_joints(bvh, conv)
        return dataclasses.replace(own, convention=MAPPED, units=units, standard=standard)
    spine = tuple(figure.pop("spine"))  # type: ignore[arg-type]
    joints: dict = {"root": spine[0], **figure}
    joints.update({f"{s}_hand_end": joints.get(f"{s}_hand_end") for s in ("l", "r")})
    return FigureJoints(MAPPED, float(units), joints, spine, spine, standard)


def _with_head_top(bvh: BVH, mapping: JointMapping | None = None) -> BVH:
    """``bvh`` with its head's top completed where its naming ends at the base of the skull
    (LAFAN1, Bandai-Namco: :data:`eetorch.data.bvh.HEAD_TOPS`) and no mapping names its joints."""
    if mapping is not None:
        return bvh
    conv = bvh_convention(bvh)
    if conv not in HEAD_TOPS:
        return bvh
    return with_head_top(bvh, *HEAD_TOPS[conv], BVH_UNITS[conv])


def _rest_positions(bvh: BVH) -> np.ndarray:
    """``(Jb, 3)`` joint positions of the rest pose (OFFSETs only, every rotation zero), BVH axes."""
    X = np.zeros((bvh.num_joints, 3))
    for j, p in enumerate(bvh.parents):
        X[j] = bvh.offsets[j] + (X[p] if p >= 0 else 0.0)
    return X


def figure_refusal(bvh: BVH, mapping: JointMapping | None = None) -> str | None:
    """Why the figure cannot be built from ``bvh`` (one line naming the file), ``None`` if it can.

    The figure's joints must be found (:func:`figure_joints`; a malformed ``mapping`` raises
    :class:`~eetorch.data.joint_mapping.JointMappingError`) and the rest pose (all rotations
    zero) must stand upright facing ``+z`` with the subject's left at ``+x``: legs down
    (``-y``), spine up, left hip at ``+x`` of the right, toes forward, each within 45
    degrees (toes 60), for the figure takes each segment's orientation from its rest frame.
    """
    sk = _with_head_top(bvh, mapping)
    try:
        fj = figure_joints(sk, mapping)
    except KeyError as e:
        return str(e.args[0])
    X = _rest_positions(sk)
    ix = fj.index

    def along(a: int, b: int, axis: tuple[float, float, float]) -> tuple[float, np.ndarray]:
        v = X[b] - X[a]
        u = v / max(float(np.linalg.norm(v)), 1e-12)
        return float(u @ np.asarray(axis)), u

    down, up, left, fwd = (0.0, -1.0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    checks = [(f"{s} leg", ix("hip", s), ix("ankle", s), down, 0.7, "down (-y)") for s in "lr"]
    checks += [
        ("spine", ix("root"), ix("thorax"), up, 0.7, "up (+y)"),
        ("right-to-left hip line", ix("hip", "r"), ix("hip", "l"), left, 0.7, "+x"),
    ]
    checks += [(f"{s} foot", ix("ankle", s), ix("toe_end", s), fwd, 0.5, "+z") for s in "lr"]
    for what, a, b, axis, least, want in checks:
        cos, u = along(a, b, axis)
        if not cos >= least:
            return (
                f"{bvh.path}: the rest pose (every rotation zero) does not stand upright facing "
                f"+z with the subject's left at +x: its {what} points along "
                f"({u[0]:.2f}, {u[1]:.2f}, {u[2]:.2f}), not {want}; the mocap figure takes each "
                "segment's orientation from its rest frame, so it cannot be built from this rig"
            )
    return None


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


def _position_columns(bvh: BVH) -> list[tuple[int, int, int]]:
    """``(joint, motion column, axis 0/1/2)`` of every position channel."""
    return [
        (j, int(bvh.channel_start[j]) + k, "XYZ".index(ch[0]))
        for j in range(bvh.num_joints)
        for k, ch in enumerate(bvh.channels[j])
        if ch.endswith("position")
    ]


def scale_skeleton(bvh: BVH, shape: MocapShape, mapping: JointMapping | None = None) -> BVH:
    """The BVH with OFFSETs (and position channels) scaled to ``shape``'s proportions.

    Units stay the file's; ``shape.stature`` is not applied here (it multiplies the metric
    scale, see :func:`mocap_clip`) except in ``shoulder_width``, which is the target width
    after it. The root's position channels follow the legs; those of other joints (which
    replace their OFFSET's coordinate: Bandai-Namco's six-channel joints) follow their OFFSET.

    Args:
        bvh: a parsed clip of a known naming convention, or one ``mapping`` names.
        shape: the body shape.
        mapping: its joint mapping, as for :func:`figure_joints`.

    Returns:
        A new :class:`~eetorch.data.bvh.BVH` (the input is not modified), for LAFAN1 and
        Bandai-Namco with the head's top completed (:func:`eetorch.data.bvh.with_head_top`).
    """
    bvh = _with_head_top(bvh, mapping)
    fj = figure_joints(bvh, mapping)
    off = bvh.offsets.copy()
    factor = np.ones(bvh.num_joints)
    # head: the skull joint (neck length) and everything above it
    factor[_descendants(bvh, fj.index("skull"))] = shape.head
    for side in ("l", "r"):
        hip = fj.index("hip", side)
        factor[[k for k in _descendants(bvh, hip) if k != hip]] = shape.legs
        factor[_descendants(bvh, fj.index("elbow", side))] = shape.arms
        factor[fj.index("collar", side)] = shape.torso
    for j in fj.spine[1:] + (fj.index("thorax"),):
        factor[j] = shape.torso
    off *= factor[:, None]
    # shoulder width: move the gleno-humeral joints sideways (BVH x is the subject's left)
    metres = fj.units * shape.stature
    columns = _position_columns(bvh)
    rest_motion = np.zeros((1, bvh.motion.shape[1]))
    for j, c, a in columns:  # the rest pose of the OFFSETs (a position channel replaces them)
        rest_motion[0, c] = off[j, a]
    rest = dataclasses.replace(bvh, offsets=off, motion=rest_motion)
    _, X = bvh_forward_kinematics(rest, 1.0)
    ls, rs = fj.index("shoulder", "l"), fj.index("shoulder", "r")
    width = (X[0, ls, 0] - X[0, rs, 0]) * metres
    delta = 0.5 * (shape.shoulder_width - width) / metres
    off[ls, 0] += delta
    off[rs, 0] -= delta
    motion = bvh.motion.copy()
    root = fj.index("root")
    moved = {ls: delta, rs: -delta}
    for j, c, a in columns:
        if j == root:
            motion[:, c] *= shape.legs
        else:
            motion[:, c] = motion[:, c] * factor[j] + (moved.get(j, 0.0) if a == 0 else 0.0)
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
        figure: the joints the figure hangs on (``None``: found again from ``bvh``).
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
    figure: FigureJoints | None = None

    def __len__(self) -> int:
        return int(self.positions.shape[0])

    @property
    def joints(self) -> FigureJoints:
        """The joints the figure hangs on."""
        return self.figure if self.figure is not None else figure_joints(self.bvh)

    def joint(self, key: str, side: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(T, 3)`` and rotations ``(T, 3, 3)`` of a landmark of :data:`LANDMARKS`."""
        j = self.joints.index(key, side)
        if j is None:
            raise KeyError(f"{self.bvh.path}: no joint for landmark {key!r} ({side})")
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
    mapping: JointMapping | None = None,
) -> MocapClip:
    """A window of ``bvh`` as the rendered subject moves it.

    Args:
        bvh: the parsed clip (a known naming convention, or one ``mapping`` names).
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
        mapping: a joint mapping of the skeleton (:func:`figure_joints`).

    Returns:
        The :class:`MocapClip`.
    """
    if not speed > 0:
        raise ValueError(f"speed must be positive, got {speed}")
    shape = shape or MocapShape()
    sk = scale_skeleton(bvh, shape, mapping)
    fj = figure_joints(sk, mapping)
    rate = fps / speed  # samples per source second
    motion = sample_motion(sk, start, duration, rate)
    T = motion.shape[0]
    metres = fj.units * shape.stature

    def fk(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        R, X = bvh_forward_kinematics(dataclasses.replace(sk, motion=m), metres)
        return BVH_TO_WORLD @ R, X @ BVH_TO_WORLD.T

    R, X = fk(motion)
    pel = list(fj.standard["pelvis"])
    shift = np.zeros((T, 3))
    if on_spot:
        p = X[:, pel].mean(1)
        shift[:, :2] = -(p[:, :2] - p[:1, :2])
    X = X + shift[:, None]
    if floor:
        dz = floor_offset(sk, shape, mapping=mapping)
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
    standard = np.stack([X[:, list(fj.standard[j])].mean(1) for j in STANDARD_JOINTS], 1)
    return MocapClip(
        bvh=sk,
        convention=fj.convention,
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
        figure=fj,
    )


def floor_offset(
    bvh: BVH, shape: MocapShape, fps: float = 10.0, mapping: JointMapping | None = None
) -> float:
    """Vertical shift (metres) that puts the capture's floor at ``z = 0``: minus the 5th
    percentile over the whole clip (sampled at ``fps``) of the lowest sole in each frame.

    Args:
        bvh: the already proportion-scaled skeleton (:func:`scale_skeleton`).
        shape: its body shape (stature, ankle height, foot radius).
        mapping: its joint mapping, as for :func:`figure_joints`.
    """
    fj = figure_joints(bvh, mapping)
    total = (bvh.num_frames - 1) / bvh.fps
    m = sample_motion(bvh, 0.0, total, fps) if total > 0 else bvh.motion[:1]
    R, X = bvh_forward_kinematics(dataclasses.replace(bvh, motion=m), fj.units * shape.stature)
    soles = _soles(X @ BVH_TO_WORLD.T, BVH_TO_WORLD @ R, fj, shape)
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


def _soles(X, R, fj: FigureJoints, shape: MocapShape) -> np.ndarray:
    """Lowest points of both feet ``(T, 4)`` (heel and toe of each foot, minus the radius)
    from positions ``X`` ``(T, Jb, 3)`` and rotations ``R`` ``(T, Jb, 3, 3)`` (world) of the
    skeleton whose :class:`FigureJoints` is ``fj``."""
    out = []
    for side in ("l", "r"):
        a = fj.index("ankle", side)
        t = fj.index("toe_end", side)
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

    fj = clip.joints
    P = clip.positions
    Rw = clip.rotations
    spine = [P[:, j] for j in fj.spine]
    spine_R = [Rw[:, j] for j in fj.spine_frames]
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
        # hand: from the wrist towards the fingers' end (where the skeleton has one away from
        # the wrist; else along the forearm), palm across the thumb side
        wr_R = rot("wrist", side)
        forearm_dir = _unit(wri - elb)
        end = fj.index("hand_end", side)
        if end is None:
            hand_dir = forearm_dir
        else:
            to_end = P[:, end] - wri
            away = np.linalg.norm(to_end, axis=-1, keepdims=True) > 1e-9
            hand_dir = np.where(away, _unit(to_end), forearm_dir)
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


# ----------------------------------------------------------------------------- joint centres

POSTURES = ("standing", "seated")
"""How the legs of a figure built from joint centres (:func:`centre_skeleton`) are placed."""

CMU13_LEGS = {"upper_arm": 0.325, "thigh": 0.425, "shank": 0.461, "toe": (0.031, 0.129),
              "toe_end": 0.067, "hand": 0.167}  # fmt: skip
"""Metres, CMU subject 13 (``13.asf``, mean of the sides): the upper arm the legs are scaled
by, thigh, shank, the toe joint (down, forward of the ankle), the toe's end (forward of it)
and the hand (wrist to the fingers' end)."""

SPINE_FRACTIONS = (0.404, 0.207, 0.389)
"""The spine from the pelvis (the hips' midpoint) to the thorax, as fractions of its length:
to ``Chest``, to ``Chest2`` and to the top (CMU subject 13: 0.223, 0.114 and 0.215 m of
0.552 m)."""

_L, _R = ("l", 1.0), ("r", -1.0)

# name, parent, rotation channels (as eetorch.data.acclaim writes them for the 3dsMax naming)
_LEG_CH = ("Zrotation", "Yrotation", "Xrotation")
_SPINE_CH = ("Yrotation", "Zrotation", "Xrotation")
_ARM_CH = ("Yrotation", "Xrotation", "Zrotation")


def _centre_hierarchy() -> list[tuple[str, str | None, tuple[str, ...]]]:
    """The joints of :func:`centre_skeleton`, ``(name, parent, channels)`` (the 3dsMax naming
    of :data:`LANDMARKS`; End Sites have no channels)."""
    root = ("Xposition", "Yposition", "Zposition", "Yrotation", "Zrotation", "Xrotation")
    out: list[tuple[str, str | None, tuple[str, ...]]] = [("Hips", None, root)]

    def chain(names: tuple[str, ...], parent: str, channels: tuple[str, ...]) -> None:
        for name in names:
            out.append((name, parent, channels if not name.endswith("_End") else ()))
            parent = name

    for Side in ("Left", "Right"):
        chain(tuple(f"{Side}{n}" for n in ("Hip", "Knee", "Ankle", "Toe", "Toe_End")), "Hips",
              _LEG_CH)  # fmt: skip
    chain(("lowerback", "Chest", "Chest2", "Neck", "Head", "Head_End"), "Hips", _SPINE_CH)
    for Side in ("Left", "Right"):
        out.append((f"{Side}Collar", "Chest2", _SPINE_CH))
        chain(tuple(f"{Side}{n}" for n in ("Shoulder", "Elbow", "Wrist", "Wrist_End")),
              f"{Side}Collar", _ARM_CH)  # fmt: skip
    return out


def _axes(left: np.ndarray, up: np.ndarray, exact: str) -> np.ndarray:
    """World rotations ``(T, 3, 3)`` with columns (left, up, forward): ``exact`` (``"up"`` or
    ``"left"``) is kept, the other made orthogonal to it, forward their cross product."""
    if exact == "up":
        up = _unit(up)
        left = _unit(left - np.sum(left * up, -1, keepdims=True) * up)
    else:
        left = _unit(left)
        up = _unit(up - np.sum(up * left, -1, keepdims=True) * left)
    return np.stack([left, up, np.cross(left, up)], axis=-1)


def _shortest_rotation(a: np.ndarray, b: np.ndarray, spare: np.ndarray) -> np.ndarray:
    """Rotations ``(T, 3, 3)`` taking unit vectors ``a`` to ``b`` about ``a x b`` (the least
    turn); where ``b`` is opposite ``a``, half a turn about ``spare`` (a unit vector normal to
    ``a``)."""
    v = np.cross(a, b)
    c = np.sum(a * b, -1)
    K = np.zeros(a.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    K = K - np.swapaxes(K, -1, -2)
    near = 1.0 + c < 1e-9
    k = 1.0 / np.where(near, 1.0, 1.0 + c)
    R = np.eye(3) + K + (K @ K) * k[..., None, None]
    flip = 2.0 * spare[..., :, None] * spare[..., None, :] - np.eye(3)
    return np.where(near[..., None, None], flip, R)


def _fill_gaps(x: np.ndarray) -> np.ndarray:
    """``(T, ...)`` with NaN runs of each coordinate interpolated linearly (held at the ends)."""
    flat = x.reshape(x.shape[0], -1).copy()
    t = np.arange(x.shape[0])
    for k in range(flat.shape[1]):
        ok = np.isfinite(flat[:, k])
        if not ok.all():
            flat[:, k] = np.interp(t, t[ok], flat[ok, k])
    return flat.reshape(x.shape)


def centre_skeleton(
    standard: np.ndarray,
    hips: np.ndarray,
    fps: float,
    *,
    posture: str = "standing",
    out_fps: float | None = None,
    path=None,
) -> BVH:
    """The mocap figure's skeleton from joint-centre trajectories (markers, rigid targets),
    where a capture has no skeleton of its own.

    A BVH in the CMU 3dsMax naming (:data:`LANDMARKS`, units :data:`~eetorch.data.bvh.CMU_SCALE`),
    so that it is rendered, scaled to a body shape and measured as the CMU clips are
    (:func:`mocap_clip`). Every bone keeps one length, its median over the frames, and the
    direction the joint centres give it in each frame:

    - pelvis: the root, at the capture's pelvis, upright and turned by the hip line; the hip
      joints level, at half the (median) hip width to each side;
    - spine: straight from the pelvis to the thorax, ``Chest`` and ``Chest2`` on it at
      :data:`SPINE_FRACTIONS`; turned by the pelvis-thorax axis and the shoulder line (the
      trunk frame of :func:`eetorch.angles.trunk_frame`);
    - neck (the base of the skull, the ``Head`` joint) from the thorax towards the captured
      neck, the head's top (``Head_End``) from there towards the captured head at twice the
      neck-head distance (so that the standard head, midway, is the captured one); the head
      faces as the shoulder line does;
    - collars from the thorax to the shoulders, upper arms, forearms as captured; each turns
      by the least rotation that carries its parent segment's direction onto its own (no twist
      of its own); the hands continue the forearms (an End Site at CMU's hand length);
    - legs (none in the capture), of CMU subject 13's lengths (:data:`CMU13_LEGS`) scaled by
      the ratio of the capture's mean upper arm to CMU's: ``standing``: thighs and shanks
      straight down from the hip joints; ``seated``: thighs forward (horizontal, the pelvis's
      facing), shanks straight down; the feet flat, pointing forward.

    Before it is built the joints are resampled (linearly) from ``fps`` to ``out_fps``: give
    the rate the clip is rendered at, so that the renderer samples the BVH's frames exactly
    and never interpolates between Euler angles (which swing near a gimbal lock).

    Args:
        standard: ``(T, 10, 3)`` the standard joints (:data:`~eetorch.data.sequence.STANDARD_JOINTS`
            order), metres, ``z`` up; NaN gaps of a joint are filled linearly.
        hips: ``(T, 2, 3)`` the left and right hip joint centres.
        fps: their frame rate.
        posture: one of :data:`POSTURES`.
        out_fps: the BVH's frame rate (default ``fps``).
        path: the file the joints were read from (messages and ``BVH.path``).

    Returns:
        The :class:`~eetorch.data.bvh.BVH` (its path ``path``).

    Raises:
        InputError: wrong shapes, a joint without any finite frame, a bad posture or rate;
            one line naming ``path``.
    """
    from eetorch.data.bvh import CMU_SCALE
    from eetorch.errors import InputError

    where = path if path is not None else "joint centres"
    S = np.asarray(standard, dtype=np.float64)
    H = np.asarray(hips, dtype=np.float64)
    if S.ndim != 3 or S.shape[1:] != (len(STANDARD_JOINTS), 3) or S.shape[0] < 2:
        raise InputError(f"{where}: standard joints must be (T >= 2, 10, 3), got {S.shape}")
    if H.shape != (S.shape[0], 2, 3):
        raise InputError(f"{where}: hips must be ({S.shape[0]}, 2, 3), got {H.shape}")
    if posture not in POSTURES:
        raise InputError(f"{where}: posture must be one of {', '.join(POSTURES)}, got {posture!r}")
    out_fps = fps if out_fps is None else out_fps
    if not (fps > 0 and out_fps > 0):
        raise InputError(f"{where}: frame rates must be positive, got {fps} and {out_fps}")
    names = [*STANDARD_JOINTS, "l_hip", "r_hip"]
    X = np.concatenate([S, H], axis=1)
    for k, n in enumerate(names):
        if not np.isfinite(X[:, k]).all(axis=-1).any():
            raise InputError(f"{where}: joint {n} has no finite position in any frame")
    X = resample(_fill_gaps(X), fps, out_fps)
    J = {n: X[:, k] for k, n in enumerate(names)}
    T = X.shape[0]

    def length(a: str, b: str) -> float:
        return float(np.median(np.linalg.norm(J[b] - J[a], axis=-1)))

    def along(a: str, b: str) -> np.ndarray:
        return _unit(J[b] - J[a])

    up = np.broadcast_to([0.0, 0.0, 1.0], (T, 3))
    sh_line = J["l_shoulder"] - J["r_shoulder"]
    F: dict[str, np.ndarray] = {}  # joint -> world rotation, columns (left, up, forward)
    off: dict[str, np.ndarray] = {}  # joint -> OFFSET in its parent's frame, metres
    F["Hips"] = _axes(J["l_hip"] - J["r_hip"], up, "up")
    level = F["Hips"]  # the legs' and the feet's frame
    trunk = _axes(sh_line, J["thorax"] - J["pelvis"], "up")
    L = length("pelvis", "thorax")
    for name, frac in zip(("lowerback", "Chest", "Chest2"), (0.0, *SPINE_FRACTIONS[:2])):
        F[name] = trunk
        off[name] = np.array([0.0, frac * L, 0.0])
    top = np.array([0.0, SPINE_FRACTIONS[2] * L, 0.0])
    F["Neck"] = _axes(sh_line, along("thorax", "neck"), "up")
    off["Neck"] = top
    F["Head"] = _axes(sh_line, along("neck", "head"), "up")
    off["Head"] = np.array([0.0, length("thorax", "neck"), 0.0])
    off["Head_End"] = np.array([0.0, 2.0 * length("neck", "head"), 0.0])

    upper = 0.5 * (length("l_shoulder", "l_elbow") + length("r_shoulder", "r_elbow"))
    s = upper / CMU13_LEGS["upper_arm"]
    thigh, shank = s * CMU13_LEGS["thigh"], s * CMU13_LEGS["shank"]
    half_hips = 0.5 * float(np.median(np.linalg.norm(J["l_hip"] - J["r_hip"], axis=-1)))
    for (side, sg), Side in zip((_L, _R), ("Left", "Right")):
        off[f"{Side}Hip"] = np.array([sg * half_hips, 0.0, 0.0])
        if posture == "seated":  # the thigh forward: its frame's -up along the pelvis's facing
            F[f"{Side}Hip"] = np.stack([level[..., 0], -level[..., 2], level[..., 1]], -1)
        else:
            F[f"{Side}Hip"] = level
        F[f"{Side}Knee"] = F[f"{Side}Ankle"] = F[f"{Side}Toe"] = level
        off[f"{Side}Knee"] = np.array([0.0, -thigh, 0.0])
        off[f"{Side}Ankle"] = np.array([0.0, -shank, 0.0])
        down, fwd = CMU13_LEGS["toe"]
        off[f"{Side}Toe"] = s * np.array([0.0, -down, fwd])
        off[f"{Side}Toe_End"] = s * np.array([0.0, 0.0, CMU13_LEGS["toe_end"]])

        # the arm: collar, upper arm and forearm along the frame's +-left axis
        sho, elb, wri = (f"{side}_{n}" for n in ("shoulder", "elbow", "wrist"))
        clav = along("thorax", sho)
        F[f"{Side}Collar"] = _axes(sg * clav, trunk[..., 1], "left")
        off[f"{Side}Collar"] = top
        spare = F[f"{Side}Collar"][..., 2]
        d_up, d_fore = along(sho, elb), along(elb, wri)
        F[f"{Side}Shoulder"] = _shortest_rotation(clav, d_up, spare) @ F[f"{Side}Collar"]
        F[f"{Side}Elbow"] = (
            _shortest_rotation(d_up, d_fore, F[f"{Side}Shoulder"][..., 2]) @ F[f"{Side}Shoulder"]
        )
        F[f"{Side}Wrist"] = F[f"{Side}Elbow"]
        off[f"{Side}Shoulder"] = np.array([sg * length("thorax", sho), 0.0, 0.0])
        off[f"{Side}Elbow"] = np.array([sg * length(sho, elb), 0.0, 0.0])
        off[f"{Side}Wrist"] = np.array([sg * length(elb, wri), 0.0, 0.0])
        off[f"{Side}Wrist_End"] = np.array([sg * s * CMU13_LEGS["hand"], 0.0, 0.0])

    return _centre_bvh(F, off, J["pelvis"], out_fps, CMU_SCALE, path)


def _centre_bvh(F, off, root, fps, units, path) -> BVH:
    """The BVH whose forward kinematics give world rotations ``F`` (joint -> ``(T, 3, 3)``,
    columns left, up, forward) and OFFSETs ``off`` (metres, in the parent's frame), rooted at
    ``root`` ``(T, 3)`` (world metres)."""
    import warnings

    from scipy.spatial.transform import Rotation

    rows = _centre_hierarchy()
    names = [r[0] for r in rows]
    parents = np.array([names.index(p) if p is not None else -1 for _, p, _ in rows])
    T = root.shape[0]
    G = {n: BVH_TO_WORLD.T @ F[n] for n in names if n in F}  # global rotations, BVH axes
    channel_start, cols, c = [], [], 0
    for name, parent, ch in rows:
        channel_start.append(c)
        c += len(ch)
        if not ch:
            continue
        local = G[name] if parent is None else np.swapaxes(G[parent], -1, -2) @ G[name]
        rot = [k for k in ch if k.endswith("rotation")]
        with warnings.catch_warnings():  # a gimbal lock: any split of the angles is exact
            warnings.simplefilter("ignore", UserWarning)
            deg = Rotation.from_matrix(local.reshape(-1, 3, 3)).as_euler(
                "".join(k[0] for k in rot), degrees=True
            )
        if parent is None:
            cols.append((BVH_TO_WORLD.T @ root[..., None])[..., 0] / units)
        cols.append(deg.reshape(T, 3))
    offsets = np.stack([off.get(n, np.zeros(3)) for n in names]) / units
    return BVH(
        names=names,
        parents=parents,
        offsets=offsets,
        channels=[r[2] for r in rows],
        channel_start=np.array(channel_start),
        is_end_site=np.array([not r[2] for r in rows]),
        motion=np.concatenate(cols, axis=1),
        frame_time=1.0 / fps,
        path=path,
    )
