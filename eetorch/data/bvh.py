"""BVH motion capture: parsing, forward kinematics, standard joints and resampling.

BVH conventions used here (those of the CMU conversions and most exporters):

- A joint's position is its parent's position plus the parent's global rotation applied to
  the joint's local translation: its ``OFFSET``, except that a position channel
  (``Xposition``, ``Yposition``, ``Zposition``; usually only on the root) *replaces* the
  OFFSET's coordinate on its axis. That is how the files that put positions on joints with
  a non-zero OFFSET mean them: LAFAN1's root OFFSET is its first frame's position and its
  own reader (``lafan1/extract.py``) overwrites it with the channels; Bandai-Namco's files
  carry six channels on every joint whose positions repeat the OFFSETs. For the CMU
  conversions (root OFFSET zero, no other position channels) adding and replacing agree.
- A joint's local rotation is the product of its rotation channels *in the order listed*,
  e.g. ``Zrotation Yrotation Xrotation`` gives ``Rz(a) @ Ry(b) @ Rx(c)`` (intrinsic
  rotations, scipy's uppercase ``"ZYX"``); angles are in degrees. Its global rotation is
  ``R_parent_global @ R_local``.
- ``End Site`` blocks become joints without channels, named ``<parent>_End``.

World frame. BVH is y-up and right-handed (for CMU, the subject's left is ``+x`` in the
rest pose and the toes point ``+z``). eetorch's world is right-handed with ``+z`` up, so
positions are mapped by the proper rotation :data:`BVH_TO_WORLD` (``+90`` degrees about
``x``)::

    x_world = x_bvh,   y_world = -z_bvh,   z_world = y_bvh

so a CMU subject in its rest pose faces ``-y`` in the world with its left towards ``+x``.
Units: :data:`CMU_SCALE` (0.056444) converts CMU units to metres (CMU mocap FAQ).

Naming conventions (:func:`bvh_convention`), each with its own units (:func:`bvh_units`).
The CMU conversions come in three namings:

- ``"3dsmax"`` (cgspeed "3dsMax-friendly": ``LeftHip``, ``lowerneck``, ``LeftCollar`` ->
  ``LeftShoulder`` (gleno-humeral) -> ``LeftElbow`` -> ``LeftWrist``), CMU units;
- ``"mb"`` (cgspeed "Motionbuilder-friendly": ``LeftUpLeg``, ``Spine1``, ``Neck1``,
  ``LeftShoulder`` (the *clavicle*) -> ``LeftArm`` (gleno-humeral) -> ``LeftForeArm`` ->
  ``LeftHand``), CMU units;
- ``"daz"`` (cgspeed "Daz-friendly": ``hip``, ``abdomen``, ``chest``, ``neck``, ``head``,
  ``lCollar`` -> ``lShldr`` (gleno-humeral) -> ``lForeArm`` -> ``lHand``, ``lButtock`` ->
  ``lThigh`` (hip joint) -> ``lShin`` -> ``lFoot``), centimetres (not stated in the files; a
  generic figure about 1.6 m tall, standing hip height about 0.84 m, only fits centimetres).

Three more from outside CMU (centimetres each; the joint names checked on the data sets'
own files, see docs/data.md):

- ``"mixamo"`` (Adobe Mixamo rigs: ``Hips``, ``Spine``, ``Spine1``, ``Spine2``, ``Neck``,
  ``Head``, ``HeadTop_End``, ``LeftShoulder`` (clavicle) -> ``LeftArm`` -> ``LeftForeArm``
  -> ``LeftHand``, ``LeftUpLeg`` -> ``LeftLeg`` -> ``LeftFoot`` -> ``LeftToeBase``), with or
  without the ``mixamorig:`` prefix (any ``namespace:`` prefix is matched, :func:`joint_lookup`);
- ``"lafan1"`` (Ubisoft La Forge's LAFAN1: ``Hips``, ``LeftUpLeg``, ``LeftLeg``,
  ``LeftFoot``, ``LeftToe``, ``Spine``, ``Spine1``, ``Spine2``, ``Neck``, ``Head``,
  ``LeftShoulder`` -> ``LeftArm`` -> ``LeftForeArm`` -> ``LeftHand``; End Sites at zero
  OFFSET);
- ``"bandai"`` (Bandai-Namco Research Motiondataset: ``joint_Root`` -> ``Hips`` ->
  ``Spine`` -> ``Chest`` -> ``Neck`` -> ``Head``; ``Chest`` -> ``Shoulder_L`` (clavicle) ->
  ``UpperArm_L`` -> ``LowerArm_L`` -> ``Hand_L``; ``Hips`` -> ``UpperLeg_L`` ->
  ``LowerLeg_L`` -> ``Foot_L`` -> ``Toes_L``; six channels on every joint, End Sites at zero
  OFFSET).

LAFAN1 and Bandai-Namco skeletons end at the ``Head`` joint (the base of the skull): the top
of the head is taken :data:`HEAD_TOP_M` beyond it, along the head's own continuation of its
neck bone (:func:`with_head_top`), so that the standard ``head`` is, as for CMU, halfway
from the base of the skull to that top. Any other skeleton takes a mapping of its own
(``mapping=``, :mod:`eetorch.data.joint_mapping` reads one from a file).
"""

from __future__ import annotations

import dataclasses
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError, is_number, writing

__all__ = [
    "BANDAI_TO_STANDARD",
    "BVH",
    "BVH_TO_WORLD",
    "BVH_UNITS",
    "CMU_CGSPEED_TO_STANDARD",
    "CMU_NAMINGS",
    "CMU_SCALE",
    "CMU_TO_STANDARD",
    "DAZ_SCALE",
    "DAZ_TO_STANDARD",
    "HEAD_TOPS",
    "HEAD_TOP_M",
    "LAFAN1_TO_STANDARD",
    "MIXAMO_TO_STANDARD",
    "NAMING_JOINTS",
    "NAMING_TITLES",
    "SIDE_WORDS",
    "STANDARD_MAPPINGS",
    "BVHFormatError",
    "bvh_convention",
    "bvh_forward_kinematics",
    "bvh_global_positions",
    "bvh_standard_joints",
    "bvh_units",
    "joint_lookup",
    "parse_bvh",
    "resample",
    "side_name",
    "with_head_top",
    "write_bvh",
]

CMU_SCALE = 0.056444
"""Metres per CMU BVH unit."""

DAZ_SCALE = 0.01
"""Metres per unit of the Daz-friendly CMU conversion (centimetres)."""

BVH_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
"""Rotation taking y-up BVH coordinates to the z-up eetorch world: ``X_w = BVH_TO_WORLD @ X_b``."""

SIDE_WORDS: dict[str, dict[str, str]] = {
    "l": {"Side": "Left", "S": "L", "s": "l"},
    "r": {"Side": "Right", "S": "R", "s": "r"},
}
"""Side (``"l"``, ``"r"``) -> the words of a joint-name template: ``{Side}`` Left/Right,
``{S}`` L/R, ``{s}`` l/r."""


def side_name(template: str, side: str) -> str:
    """The joint name of ``template`` (:data:`SIDE_WORDS`) for ``side`` ``"l"`` or ``"r"``."""
    return template.format(**SIDE_WORDS[side])


NAMING_JOINTS: dict[str, dict[str, str | tuple[str, ...]]] = {
    # The CMU skeleton as named in ../shared/data/bvh (131_*.bvh): Hips -> LHipJoint ->
    # LeftHip (hip joint centre) ...; Hips -> lowerback -> Chest -> Chest2 -> lowerneck ->
    # Neck (on the spine at shoulder height) -> Head (base of the skull) -> End Site (top of
    # the head); Chest2 -> LeftCollar -> LeftShoulder (gleno-humeral) -> LeftElbow ->
    # LeftWrist.
    "3dsmax": {
        "hip": "{Side}Hip",
        "thorax": "Neck",
        "skull": "Head",
        "head": ("Head", "Head_End"),
        "shoulder": "{Side}Shoulder",
        "elbow": "{Side}Elbow",
        "wrist": "{Side}Wrist",
    },
    # The widespread "cgspeed" conversion of CMU: LeftUpLeg/LeftLeg/LeftFoot, Spine1 -> Neck
    # (offset 0) -> Neck1 -> Head; Spine1 -> LeftShoulder (clavicle) -> LeftArm -> LeftForeArm
    # -> LeftHand.
    "mb": {
        "hip": "{Side}UpLeg",
        "thorax": "Neck1",
        "skull": "Head",
        "head": ("Head", "Head_End"),
        "shoulder": "{Side}Arm",
        "elbow": "{Side}ForeArm",
        "wrist": "{Side}Hand",
    },
    # The cgspeed "Daz-friendly" conversion: hip (root) -> lButtock -> lThigh (hip joint
    # centre) -> lShin (knee) -> lFoot (ankle); hip -> abdomen -> chest -> neck (base of the
    # neck, on the spine a few cm above the shoulders) -> head (base of the skull) ->
    # leftEye/rightEye (8 cm up and 8 cm forward of it); chest -> lCollar (clavicle) ->
    # lShldr (gleno-humeral) -> lForeArm (elbow) -> lHand (wrist). The head has no End Site:
    # its centre is taken halfway between the base of the skull and the point between the
    # eyes (head listed twice: the mean of head, head, leftEye, rightEye).
    "daz": {
        "hip": "{s}Thigh",
        "thorax": "neck",
        "skull": "head",
        "head": ("head", "head", "leftEye", "rightEye"),
        "shoulder": "{s}Shldr",
        "elbow": "{s}ForeArm",
        "wrist": "{s}Hand",
    },
    # Mixamo: Hips -> Spine -> Spine1 -> Spine2 -> Neck (the root of the neck, level with the
    # clavicles' outer ends) -> Head (base of the skull) -> HeadTop_End (top of the head);
    # Spine2 -> LeftShoulder (clavicle) -> LeftArm (gleno-humeral) -> LeftForeArm -> LeftHand.
    "mixamo": {
        "hip": "{Side}UpLeg",
        "thorax": "Neck",
        "skull": "Head",
        "head": ("Head", "HeadTop_End"),
        "shoulder": "{Side}Arm",
        "elbow": "{Side}ForeArm",
        "wrist": "{Side}Hand",
    },
    # LAFAN1: Hips -> Spine -> Spine1 -> Spine2 -> Neck -> Head; Spine2 -> LeftShoulder
    # (clavicle) -> LeftArm -> LeftForeArm -> LeftHand; Head_End: see with_head_top.
    "lafan1": {
        "hip": "{Side}UpLeg",
        "thorax": "Neck",
        "skull": "Head",
        "head": ("Head", "Head_End"),
        "shoulder": "{Side}Arm",
        "elbow": "{Side}ForeArm",
        "wrist": "{Side}Hand",
    },
    # Bandai-Namco Research Motiondataset: Hips -> Spine -> Chest -> Neck -> Head; Chest ->
    # Shoulder_L (clavicle) -> UpperArm_L -> LowerArm_L -> Hand_L; Head_End: with_head_top.
    "bandai": {
        "hip": "UpperLeg_{S}",
        "thorax": "Neck",
        "skull": "Head",
        "head": ("Head", "Head_End"),
        "shoulder": "UpperArm_{S}",
        "elbow": "LowerArm_{S}",
        "wrist": "Hand_{S}",
    },
}
"""Naming convention (:func:`bvh_convention`, in the order tried) -> the BVH joints of the
standard joints, per side a template (:func:`side_name`): ``hip`` the hip joint centre,
``thorax`` the top of the spine level with the shoulders, ``skull`` the base of the skull,
``head`` the joints averaged for the centre of the head (halfway to the top of the head),
``shoulder`` the gleno-humeral joint, ``elbow``, ``wrist``."""


def _standard_mapping(names: Mapping[str, str | tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """Standard joint -> BVH joints averaged, of one naming's :data:`NAMING_JOINTS` entry:
    the pelvis the centre of the hip joints, the neck the base of the skull."""
    out = {
        "pelvis": tuple(side_name(names["hip"], s) for s in ("l", "r")),
        "thorax": (names["thorax"],),
        "neck": (names["skull"],),
        "head": names["head"],
    }
    for part in ("shoulder", "elbow", "wrist"):
        for s in ("l", "r"):
            out[f"{s}_{part}"] = (side_name(names[part], s),)
    return out


STANDARD_MAPPINGS: dict[str, Mapping[str, tuple[str, ...]]] = {
    conv: _standard_mapping(names) for conv, names in NAMING_JOINTS.items()
}
"""Naming convention (:func:`bvh_convention`) -> standard-joint mapping, in the order tried."""

CMU_TO_STANDARD = STANDARD_MAPPINGS["3dsmax"]
"""Standard joint -> BVH joints averaged, for the CMU files in ``../shared/data/bvh``."""

CMU_CGSPEED_TO_STANDARD = STANDARD_MAPPINGS["mb"]
"""Standard joint -> BVH joints averaged, for the cgspeed naming of CMU BVH files."""

DAZ_TO_STANDARD = STANDARD_MAPPINGS["daz"]
"""Standard joint -> BVH joints averaged, for the Daz naming of CMU BVH files."""

MIXAMO_TO_STANDARD = STANDARD_MAPPINGS["mixamo"]
"""Standard joint -> BVH joints averaged, for Mixamo rigs (``mixamorig:`` prefix or none)."""

LAFAN1_TO_STANDARD = STANDARD_MAPPINGS["lafan1"]
"""Standard joint -> BVH joints averaged, for Ubisoft La Forge's LAFAN1."""

BANDAI_TO_STANDARD = STANDARD_MAPPINGS["bandai"]
"""Standard joint -> BVH joints averaged, for the Bandai-Namco Research Motiondataset."""

CMU_NAMINGS: tuple[str, ...] = ("3dsmax", "mb", "daz")
"""The namings of the CMU conversions (those of ``../shared/data/bvh``)."""

NAMING_TITLES: dict[str, str] = {
    "3dsmax": "CMU 3dsMax",
    "mb": "CMU MotionBuilder",
    "daz": "CMU Daz",
    "mixamo": "Mixamo",
    "lafan1": "LAFAN1",
    "bandai": "Bandai-Namco",
}
"""Naming convention -> its name for people (messages, docs)."""

BVH_UNITS: dict[str, float] = {
    "3dsmax": CMU_SCALE,
    "mb": CMU_SCALE,
    "daz": DAZ_SCALE,
    "mixamo": 0.01,  # centimetres (Mixamo's FBX unit, kept by its BVH exports)
    "lafan1": 0.01,  # centimetres (standing hip height about 92)
    "bandai": 0.01,  # centimetres (standing hip height about 94)
}
"""Naming convention -> metres per BVH unit."""

HEAD_TOP_M = 0.10
"""Metres from the base of the skull (``Head``) to the top of the head where a skeleton has
no head End Site of its own (LAFAN1, Bandai-Namco): the length of the head bone of the CMU
skeletons (``head`` of subject 13's ASF: 1.78 units, 0.10 m), so that the standard ``head``
lies 5 cm above the base of the skull as it does for CMU."""

HEAD_TOPS: dict[str, tuple[str, str]] = {
    "lafan1": ("Head", "Head_End"),
    "bandai": ("Head", "Head_End"),
}
"""Naming convention -> (head joint, its End Site) completed by :func:`with_head_top`."""

_CHANNELS = {
    "xposition": "Xposition",
    "yposition": "Yposition",
    "zposition": "Zposition",
    "xrotation": "Xrotation",
    "yrotation": "Yrotation",
    "zrotation": "Zrotation",
}
_TOKEN_RE = re.compile(r"[{}]|[^\s{}]+")


class BVHFormatError(InputError):
    """A malformed BVH file; the message gives ``file:line``."""


@dataclass
class BVH:
    """A parsed BVH file. ``Jb`` joints (End Sites included), ``C`` channels, ``T`` frames.

    Attributes:
        names: ``(Jb,)`` joint names; End Sites are ``<parent>_End``.
        parents: ``(Jb,)`` int parent index, ``-1`` for a root; parents precede children.
        offsets: ``(Jb, 3)`` OFFSET of each joint from its parent, BVH units.
        channels: ``(Jb,)`` tuples of channel names in file order (empty for End Sites).
        channel_start: ``(Jb,)`` column of each joint's first channel in ``motion``.
        is_end_site: ``(Jb,)`` bool.
        motion: ``(T, C)`` channel values (BVH units and degrees).
        frame_time: seconds per frame.
        path: the file it was read from.
    """

    names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    channels: list[tuple[str, ...]]
    channel_start: np.ndarray
    is_end_site: np.ndarray
    motion: np.ndarray
    frame_time: float
    path: Path | None = None

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def index(self, name: str) -> int:
        """Index of joint ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.path}: no joint named {name!r}") from None


class _Tokens:
    def __init__(self, path: str, lines: list[str]):
        self.path = path
        self.toks: list[tuple[str, int]] = [
            (tok, ln + 1) for ln, line in enumerate(lines) for tok in _TOKEN_RE.findall(line)
        ]
        self.i = 0
        self.last_line = len(lines)

    def error(self, msg: str, line: int | None = None) -> BVHFormatError:
        if line is None:
            line = self.toks[self.i][1] if self.i < len(self.toks) else self.last_line
        return BVHFormatError(f"{self.path}:{line}: {msg}")

    def peek(self) -> str | None:
        return self.toks[self.i][0] if self.i < len(self.toks) else None

    def next(self, what: str) -> str:
        if self.i >= len(self.toks):
            raise self.error(f"unexpected end of hierarchy, expected {what}")
        tok = self.toks[self.i][0]
        self.i += 1
        return tok

    def expect(self, word: str) -> None:
        tok = self.next(repr(word))
        if tok.upper() != word.upper():
            self.i -= 1
            raise self.error(f"expected {word!r}, got {tok!r}")

    def number(self, what: str) -> float:
        tok = self.next(what)
        try:
            return float(tok)
        except ValueError:
            self.i -= 1
            raise self.error(f"expected a number for {what}, got {tok!r}") from None


def _parse_hierarchy(tk: _Tokens) -> tuple[list, list, list, list, list]:
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    end: list[bool] = []

    def block(name: str, parent: int, end_site: bool) -> None:
        me = len(names)
        names.append(name)
        parents.append(parent)
        offsets.append([0.0, 0.0, 0.0])
        channels.append(())
        end.append(end_site)
        tk.expect("{")
        seen_offset = False
        while True:
            tok = tk.peek()
            if tok is None:
                raise tk.error(f"unexpected end of hierarchy inside joint {name!r} (missing '}}')")
            up = tok.upper()
            if tok == "}":
                tk.next("'}'")
                break
            if up == "OFFSET":
                tk.next("OFFSET")
                offsets[me] = [tk.number(f"OFFSET of {name!r}") for _ in range(3)]
                seen_offset = True
            elif up == "CHANNELS" and not end_site:
                tk.next("CHANNELS")
                n_tok = tk.next("channel count")
                if not n_tok.isdigit():
                    tk.i -= 1
                    raise tk.error(f"expected a channel count for {name!r}, got {n_tok!r}")
                chans = []
                for _ in range(int(n_tok)):
                    c = tk.next("channel name")
                    if c.lower() not in _CHANNELS:
                        tk.i -= 1
                        raise tk.error(f"unknown channel {c!r} in joint {name!r}")
                    chans.append(_CHANNELS[c.lower()])
                channels[me] = tuple(chans)
            elif up == "JOINT" and not end_site:
                tk.next("JOINT")
                block(_name(tk), me, False)
            elif up == "END" and not end_site:
                tk.next("End")
                tk.expect("Site")
                stem = f"{name}_End"
                k, nm = 1, stem
                while nm in names:
                    k += 1
                    nm = f"{stem}{k}"
                block(nm, me, True)
            else:
                raise tk.error(f"unexpected {tok!r} in joint {name!r}")
        if not seen_offset:
            raise tk.error(f"joint {name!r} has no OFFSET", line=tk.toks[tk.i - 1][1])

    def _name(tk: _Tokens) -> str:
        parts = []
        while tk.peek() not in (None, "{"):
            parts.append(tk.next("joint name"))
        if not parts:
            raise tk.error("missing joint name")
        return " ".join(parts)

    tk.expect("HIERARCHY")
    while tk.peek() is not None:
        tk.expect("ROOT")
        block(_name(tk), -1, False)
    if not names:
        raise tk.error("no ROOT joint in HIERARCHY")
    return names, parents, offsets, channels, end


def parse_bvh(path: str | os.PathLike) -> BVH:
    """Parse a BVH file.

    Args:
        path: the ``.bvh`` file.

    Returns:
        The :class:`BVH`, ``motion`` of shape ``(T, C)`` with ``T`` from the ``Frames:`` line.

    Raises:
        BVHFormatError: malformed file, with file name and line number.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise BVHFormatError(f"{p}: cannot read ({e})") from None
    motion_at = next((k for k, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion_at is None:
        raise BVHFormatError(f"{p}:{len(lines)}: no MOTION section")
    tk = _Tokens(str(p), lines[:motion_at])
    names, parents, offsets, channels, end = _parse_hierarchy(tk)

    starts = np.cumsum([0] + [len(c) for c in channels])
    C = int(starts[-1])
    body = [(k + 1, ln.strip()) for k, ln in enumerate(lines) if k > motion_at and ln.strip()]

    def header(idx: int, key: str) -> str:
        if idx >= len(body):
            raise BVHFormatError(f"{p}:{len(lines)}: missing {key!r} line after MOTION")
        ln, text = body[idx]
        m = re.match(rf"^{key}\s*(.*)$", text, re.IGNORECASE)
        if m is None:
            raise BVHFormatError(f"{p}:{ln}: expected {key!r}, got {text[:40]!r}")
        return m.group(1).strip()

    ln_frames = body[0][0] if body else len(lines)
    try:
        T = int(header(0, "Frames:"))
    except ValueError:
        raise BVHFormatError(f"{p}:{ln_frames}: 'Frames:' needs an integer") from None
    try:
        frame_time = float(header(1, "Frame Time:"))
    except ValueError:
        raise BVHFormatError(f"{p}:{body[1][0]}: 'Frame Time:' needs a number") from None
    if T < 0 or not frame_time > 0:
        raise BVHFormatError(f"{p}:{ln_frames}: need Frames >= 0 and Frame Time > 0")
    data = body[2:]
    if len(data) != T:
        at = data[-1][0] if data else body[1][0]
        raise BVHFormatError(f"{p}:{at}: 'Frames: {T}' but {len(data)} frame lines follow")
    values: list[str] = []
    for ln, text in data:
        row = text.split()
        if len(row) != C:
            raise BVHFormatError(f"{p}:{ln}: expected {C} channel values, got {len(row)}")
        values.extend(row)
    try:
        motion = np.array(values, dtype=np.float64).reshape(T, C)
    except ValueError:
        bad = next(
            ln for ln, text in data if not all(is_number(v) for v in text.split())
        )  # the line with a non-number
        raise BVHFormatError(f"{p}:{bad}: non-numeric channel value") from None
    return BVH(
        names=names,
        parents=np.asarray(parents, dtype=np.int64),
        offsets=np.asarray(offsets, dtype=np.float64).reshape(-1, 3),
        channels=channels,
        channel_start=starts[:-1].astype(np.int64),
        is_end_site=np.asarray(end, dtype=bool),
        motion=motion,
        frame_time=frame_time,
        path=p,
    )


def _axis_rotation(axis: str, deg: np.ndarray) -> np.ndarray:
    """Elementary rotations about ``axis`` by ``deg`` degrees ``(T,)`` -> ``(T, 3, 3)``."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    if axis == "X":
        m = [[o, z, z], [z, c, -s], [z, s, c]]
    elif axis == "Y":
        m = [[c, z, s], [z, o, z], [-s, z, c]]
    else:
        m = [[c, -s, z], [s, c, z], [z, z, o]]
    return np.moveaxis(np.array(m), (0, 1), (-2, -1))


def bvh_forward_kinematics(bvh: BVH, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Global rotations and positions of every joint, in BVH coordinates.

    Vectorised over frames (one pass over the ``Jb`` joints in file order).

    Args:
        bvh: the parsed file.
        scale: multiplies all lengths (offsets and position channels).

    Returns:
        ``(R, X)``: ``R`` ``(T, Jb, 3, 3)`` global rotations and ``X`` ``(T, Jb, 3)`` global
        positions in BVH axes, units ``scale`` times BVH units.
    """
    T, Jb = bvh.num_frames, bvh.num_joints
    R = np.empty((T, Jb, 3, 3))
    X = np.empty((T, Jb, 3))
    for j in range(Jb):
        local_t = np.broadcast_to(bvh.offsets[j] * scale, (T, 3)).copy()
        local_R = np.broadcast_to(np.eye(3), (T, 3, 3)).copy()
        c0 = bvh.channel_start[j]
        for k, ch in enumerate(bvh.channels[j]):
            col = bvh.motion[:, c0 + k]
            axis = ch[0]
            if ch.endswith("position"):
                local_t[:, "XYZ".index(axis)] = scale * col  # replaces the OFFSET's coordinate
            else:
                local_R = local_R @ _axis_rotation(axis, col)
        p = bvh.parents[j]
        if p < 0:
            R[:, j] = local_R
            X[:, j] = local_t
        else:
            R[:, j] = R[:, p] @ local_R
            X[:, j] = X[:, p] + np.einsum("tij,tj->ti", R[:, p], local_t)
    return R, X


def bvh_global_positions(bvh: BVH, scale: float | None = None) -> np.ndarray:
    """Joint positions in the eetorch world frame (z up, right-handed).

    Args:
        bvh: the parsed file.
        scale: metres per BVH unit; ``None``: :func:`bvh_units` (CMU's 0.056444 for the
            3dsMax and MB namings, 0.01 for Daz; CMU's for an unknown naming).

    Returns:
        ``(T, Jb, 3)`` positions in metres, ``X_w = BVH_TO_WORLD @ X_bvh``.
    """
    if scale is None:
        scale = bvh_units(bvh) if bvh_convention(bvh) is not None else CMU_SCALE
    _, X = bvh_forward_kinematics(bvh, scale)
    return X @ BVH_TO_WORLD.T


def joint_lookup(bvh: BVH) -> dict[str, int]:
    """Joint name -> index, each name also without a ``namespace:`` prefix.

    ``mixamorig:LeftArm`` is found as ``LeftArm`` too (Mixamo's prefix, Vicon's
    ``Subject:``), unless the bare name is itself a joint or two prefixed joints share it.
    """
    out = {n: k for k, n in enumerate(bvh.names)}
    bare: dict[str, list[int]] = {}
    for k, n in enumerate(bvh.names):
        if ":" in n:
            bare.setdefault(n.rsplit(":", 1)[1], []).append(k)
    for n, ks in bare.items():
        if n not in out and len(ks) == 1:
            out[n] = ks[0]
    return out


def _required(conv: str) -> set[str]:
    """The joints a skeleton of naming ``conv`` must have (head tops completed excepted)."""
    need = {n for src in STANDARD_MAPPINGS[conv].values() for n in src}
    if conv in HEAD_TOPS:
        need.discard(HEAD_TOPS[conv][1])
    return need


def bvh_convention(bvh: BVH) -> str | None:
    """The naming convention of a skeleton: a key of :data:`STANDARD_MAPPINGS` or ``None``.

    The first convention of :data:`STANDARD_MAPPINGS` whose standard-joint mapping names only
    joints the skeleton has (:func:`joint_lookup`: a ``namespace:`` prefix is ignored; a head
    End Site that :func:`with_head_top` completes is not required). The 3dsMax mapping is
    tried first: its ``LeftShoulder`` is the upper arm, whereas in the MB naming it is the
    clavicle and ``LeftArm`` the upper arm; Mixamo (which has ``HeadTop_End``) before LAFAN1
    (which has not, and otherwise the same names).
    """
    have = set(joint_lookup(bvh))
    for name in STANDARD_MAPPINGS:
        if _required(name) <= have:
            return name
    return None


def bvh_units(bvh: BVH) -> float:
    """Metres per BVH unit for the skeleton's naming convention (:data:`BVH_UNITS`).

    Raises:
        KeyError: the skeleton follows none of the known conventions.
    """
    conv = bvh_convention(bvh)
    if conv is None:
        raise KeyError(f"{bvh.path}: unknown naming convention, cannot tell the units; pass scale=")
    return BVH_UNITS[conv]


def with_head_top(bvh: BVH, head: str, top: str, scale: float) -> BVH:
    """The skeleton with an End Site ``top`` under joint ``head`` at :data:`HEAD_TOP_M`.

    For skeletons that end at the base of the skull (LAFAN1, Bandai-Namco: an End Site at
    zero OFFSET, or none). The top is placed along ``head``'s own OFFSET direction, i.e.
    the head is taken to continue its neck bone in the head's frame: true of rigs whose
    bones run along one local axis (LAFAN1, Bandai-Namco: OFFSETs ``(L, 0, 0)``) and of rigs
    whose rest pose stands upright (Mixamo, CMU). A non-zero End Site already there is kept.

    Args:
        bvh: the skeleton; ``head`` and ``top`` are names as :func:`joint_lookup` finds them.
        scale: metres per BVH unit.

    Returns:
        ``bvh`` itself when ``top`` exists with a non-zero OFFSET, else a copy with it set or
        added (an added End Site comes last; ``motion`` is shared).
    """
    look = joint_lookup(bvh)
    h = look[head]
    direction = bvh.offsets[h]
    n = float(np.linalg.norm(direction))
    off = (HEAD_TOP_M / scale) * (direction / n if n > 0 else np.array([0.0, 1.0, 0.0]))
    k = look.get(top)
    if k is None:  # an End Site of its own, under another name
        ends = [j for j in np.flatnonzero(bvh.parents == h) if bvh.is_end_site[j]]
        k = int(ends[0]) if ends else None
    if k is not None:
        if np.linalg.norm(bvh.offsets[k]) > 1e-9:
            return bvh
        offsets = bvh.offsets.copy()
        offsets[k] = off
        return dataclasses.replace(bvh, offsets=offsets)
    return dataclasses.replace(
        bvh,
        names=[*bvh.names, top],
        parents=np.append(bvh.parents, h),
        offsets=np.vstack([bvh.offsets, off]),
        channels=[*bvh.channels, ()],
        channel_start=np.append(bvh.channel_start, bvh.motion.shape[1]),
        is_end_site=np.append(bvh.is_end_site, True),
    )


def _pick_mapping(bvh: BVH) -> Mapping[str, tuple[str, ...]]:
    conv = bvh_convention(bvh)
    if conv is not None:
        return STANDARD_MAPPINGS[conv]
    have = set(joint_lookup(bvh))
    missing = sorted({n for src in CMU_TO_STANDARD.values() for n in src} - have)
    raise KeyError(
        f"{bvh.path}: no known joint mapping fits this skeleton (CMU_TO_STANDARD lacks "
        f"{', '.join(missing)}); pass mapping="
    )


def bvh_standard_joints(
    bvh: BVH,
    scale: float | None = None,
    mapping: Mapping[str, tuple[str, ...]] | None = None,
) -> np.ndarray:
    """The ten standard joints of a BVH file, in the eetorch world frame.

    Args:
        bvh: the parsed file.
        scale: metres per BVH unit; ``None``: :func:`bvh_units` of the naming convention
            (CMU's for a skeleton of no known naming).
        mapping: standard joint name -> BVH joint names whose positions are averaged (a
            ``namespace:`` prefix may be left out, :func:`joint_lookup`); by default that of
            the skeleton's naming convention (:func:`bvh_convention`, :data:`STANDARD_MAPPINGS`;
            for LAFAN1 and Bandai-Namco the head's top is completed by :func:`with_head_top`).

    Returns:
        ``(T, 10, 3)`` positions in metres in :data:`STANDARD_JOINTS` order.

    Raises:
        KeyError: no mapping given and none known fits, or the mapping lacks a standard
            joint or names a joint the skeleton does not have.
    """
    conv = bvh_convention(bvh) if mapping is None else None
    mapping = _pick_mapping(bvh) if mapping is None else mapping
    missing = [n for n in STANDARD_JOINTS if n not in mapping]
    if missing:
        raise KeyError(f"mapping lacks standard joints: {', '.join(missing)}")
    if scale is None:
        scale = bvh_units(bvh) if bvh_convention(bvh) is not None else CMU_SCALE
    if conv in HEAD_TOPS:
        bvh = with_head_top(bvh, *HEAD_TOPS[conv], scale)
    look = joint_lookup(bvh)
    absent = sorted({s for n in STANDARD_JOINTS for s in mapping[n] if s not in look})
    if absent:
        raise KeyError(f"{bvh.path}: the skeleton has no joint named {', '.join(absent)}")
    X = bvh_global_positions(bvh, scale)
    cols = [X[:, [look[s] for s in mapping[n]]].mean(axis=1) for n in STANDARD_JOINTS]
    return np.stack(cols, axis=1)


def write_bvh(bvh: BVH, path: str | os.PathLike, precision: int = 6) -> Path:
    """Write a :class:`BVH` as a BVH file (what :func:`parse_bvh` reads back).

    End Sites (``is_end_site``) are written as ``End Site`` blocks, their names dropped
    (:func:`parse_bvh` names them ``<parent>_End`` again).

    Args:
        bvh: the skeleton and motion; parents precede children.
        path: the file to write.
        precision: decimals of OFFSETs and channel values.

    Returns:
        The path written.
    """
    p = Path(path)
    children: dict[int, list[int]] = {}
    for j, par in enumerate(bvh.parents):
        children.setdefault(int(par), []).append(j)
    lines = ["HIERARCHY"]

    def block(j: int, depth: int) -> None:
        ind = "\t" * depth
        if bvh.is_end_site[j]:
            lines.append(f"{ind}End Site")
        else:
            lines.append(f"{ind}{'ROOT' if bvh.parents[j] < 0 else 'JOINT'} {bvh.names[j]}")
        lines.append(f"{ind}{{")
        off = " ".join(f"{v:.{precision}f}" for v in bvh.offsets[j])
        lines.append(f"{ind}\tOFFSET {off}")
        if not bvh.is_end_site[j]:
            lines.append(
                f"{ind}\tCHANNELS {len(bvh.channels[j])} {' '.join(bvh.channels[j])}".rstrip()
            )
            for c in children.get(j, []):
                block(c, depth + 1)
        lines.append(f"{ind}}}")

    for r in children.get(-1, []):
        block(r, 0)
    # the columns in the order the hierarchy is written (depth first), as parse_bvh reads them
    order: list[int] = []

    def walk(j: int) -> None:
        c0 = int(bvh.channel_start[j])
        order.extend(range(c0, c0 + len(bvh.channels[j])))
        for c in children.get(j, []):
            walk(c)

    for r in children.get(-1, []):
        walk(r)
    lines += ["MOTION", f"Frames: {bvh.num_frames}", f"Frame Time: {bvh.frame_time:.9g}"]
    m = bvh.motion[:, order]
    lines += [" ".join(f"{v:.{precision}f}" for v in row) for row in m]
    with writing(p):
        p.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return p


def resample(positions: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample a time series by linear interpolation in time.

    Output frame ``k`` is at time ``k / dst_fps``; the output covers the input's time span
    ``[0, (T - 1) / src_fps]``.

    Args:
        positions: ``(T, ...)`` samples at ``src_fps``.
        src_fps: input rate; dst_fps: output rate (both positive).

    Returns:
        ``(T', ...)`` with ``T' = floor((T - 1) * dst_fps / src_fps) + 1``.
    """
    x = np.asarray(positions, dtype=np.float64)
    if x.ndim < 1 or x.shape[0] < 1:
        raise ValueError(f"positions must have shape (T, ...) with T >= 1, got {x.shape}")
    if not (src_fps > 0 and dst_fps > 0):
        raise ValueError(f"fps must be positive, got src_fps={src_fps}, dst_fps={dst_fps}")
    T = x.shape[0]
    n_out = int(np.floor((T - 1) * dst_fps / src_fps + 1e-9)) + 1
    s = np.arange(n_out) * (src_fps / dst_fps)  # fractional source index
    s = np.minimum(s, T - 1)
    i0 = np.minimum(np.floor(s).astype(np.int64), max(T - 2, 0))
    i1 = np.minimum(i0 + 1, T - 1)
    w = (s - i0).reshape((-1,) + (1,) * (x.ndim - 1))
    return (1.0 - w) * x[i0] + w * x[i1]
