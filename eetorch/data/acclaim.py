"""Acclaim ASF/AMC motion capture: parsing, forward kinematics, and the same :class:`BVH`.

The CMU Graphics Lab database ships its captures as Acclaim files: an ASF skeleton per
subject (``13.asf``) and an AMC motion per trial (``13_29.amc``). No maintained Python
package reads them (PyPI's ``asfamc-parser`` is a 0.0.2 of 2021; the widely copied readers
are scripts), so this is a small reader, tested against forward kinematics by hand and
against the ASF's own bone vectors (tests/test_acclaim.py).

ASF (skeleton). ``:units`` (``length``, ``angle`` deg or rad), ``:root`` (``order`` of the
root's AMC columns, ``axis``, ``position``, ``orientation``), ``:bonedata`` (per bone:
``name``, ``direction`` (unit, in global coordinates at the zero pose), ``length``,
``axis a b c ORDER`` (the bone's local frame), ``dof`` (``rx ry rz`` and translations
``tx ty tz``, ``l``: a subset in the order the AMC lists them) and ``limits``), and
``:hierarchy`` (``parent child child ...`` lines). AMC (motion): ``:FULLY-SPECIFIED``,
``:DEGREES`` or ``:RADIANS``, then per frame its 1-based number and one line per bone with a
value per dof.

Forward kinematics (the Acclaim convention, as CMU's own viewer computes it). A rotation
given by angles and an order (the bone's ``axis a b c XYZ``, the AMC's ``rx ry rz``) is the
product of elementary rotations applied in that order about fixed axes: ``XYZ`` is
``Rz(c) Ry(b) Rx(a)`` (scipy's extrinsic ``"xyz"``). With ``C_b`` the bone's axis rotation
and ``M_b`` its AMC rotation, the bone's global rotation is
``G_b = G_parent C_b M_b C_b^-1`` (``G_root = C_root M_root C_root^-1``, ``C_root`` from the
root's ``orientation`` and ``axis``), and ``end_b = start_b + G_b (length_b direction_b)``,
``start_b`` the parent bone's end (the root's position for bones on the root). The root's
position is the AMC's ``TX TY TZ`` (replacing the ASF's ``position``, as BVH position
channels replace an OFFSET, :mod:`eetorch.data.bvh`). Translation dofs of bones (``tx``,
``l``) are refused: no CMU skeleton has them.

Units. CMU writes ``:units length 0.45``: the file's lengths are inches times 0.45, so a
unit is ``0.0254 / 0.45 = 0.056444`` m (the CMU convention); :func:`asf_units` takes
``0.0254 / length`` for any ASF. Y is up, as in BVH; the world is eetorch's (``z`` up) by
:data:`eetorch.data.bvh.BVH_TO_WORLD`. The AMC has no frame rate: CMU captured at 120 fps.

As a BVH (:func:`acclaim_to_bvh`). The rest of the pipeline (the standard joints, the mocap
figure, ``python -m eetorch.convert amc``) takes the motion as a :class:`BVH` in the 3dsMax
naming of the CMU conversions (:data:`ASF_TO_3DSMAX`): one BVH joint at the *start* of each
ASF bone, turning with that bone (``LeftShoulder`` is the start of ``lhumerus``, the
gleno-humeral joint), End Sites at the leaf bones' ends, OFFSETs the parent bones' vectors,
and every local rotation ``C_b M_b C_b^-1`` written exactly as Euler angles (an order per
joint that keeps its middle angle away from 90 degrees, :data:`BVH_ORDERS`). Unlike
cgspeed's conversions, the ASF's bones are all kept (the ``thorax`` bone between the chest
and the neck, the ``lwrist`` bone), and the rest pose is the ASF's zero pose (arms out
sideways). Its forward kinematics equals the Acclaim one to 1e-9 m.

Letters: ``B`` bones (the root counted, as bone 0), ``T`` frames.
"""

from __future__ import annotations

import os
import re
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from eetorch.data.bvh import BVH, CMU_SCALE
from eetorch.errors import InputError

__all__ = [
    "AMC",
    "ASF",
    "ASF_TO_3DSMAX",
    "BVH_ORDERS",
    "CMU_AMC_FPS",
    "AcclaimFormatError",
    "acclaim_forward_kinematics",
    "acclaim_to_bvh",
    "asf_units",
    "parse_amc",
    "parse_asf",
    "read_acclaim",
]

CMU_AMC_FPS = 120.0
"""Frame rate of the CMU captures (an AMC file does not state one)."""

ASF_TO_3DSMAX: dict[str, str] = {
    "root": "Hips",
    "lhipjoint": "LHipJoint",
    "lfemur": "LeftHip",
    "ltibia": "LeftKnee",
    "lfoot": "LeftAnkle",
    "ltoes": "LeftToe",
    "rhipjoint": "RHipJoint",
    "rfemur": "RightHip",
    "rtibia": "RightKnee",
    "rfoot": "RightAnkle",
    "rtoes": "RightToe",
    "lowerback": "lowerback",
    "upperback": "Chest",
    "thorax": "Chest2",
    "lowerneck": "lowerneck",
    "upperneck": "Neck",
    "head": "Head",
    "lclavicle": "LeftCollar",
    "lhumerus": "LeftShoulder",
    "lradius": "LeftElbow",
    "lwrist": "LeftWrist",
    "lhand": "lhand",
    "lfingers": "LFingers",
    "lthumb": "LThumb",
    "rclavicle": "RightCollar",
    "rhumerus": "RightShoulder",
    "rradius": "RightElbow",
    "rwrist": "RightWrist",
    "rhand": "rhand",
    "rfingers": "RFingers",
    "rthumb": "RThumb",
}
"""CMU ASF bone -> the BVH joint at its start, named as cgspeed's 3dsMax-friendly conversion
(:data:`eetorch.data.bvh.CMU_TO_STANDARD`); a leaf bone's end is ``<joint>_End``."""

BVH_ORDERS: dict[str, str] = {
    # the middle rotation must stay clear of 90 degrees: a yaw of the root or the spine
    # reaches it, a swing of a limb from its rest direction by 180 degrees (never in a body)
    "root": "YZX",  # yaw first (any heading), then lateral tilt, then pitch
    "spine": "YZX",  # back, neck, head, clavicles: twist, side bend, flexion
    "leg": "ZYX",  # limbs hanging down at rest: twist (about y) in the middle
    "arm": "YXZ",  # limbs out sideways at rest: twist (about x) in the middle
}
"""Euler order (scipy intrinsic, as the BVH channels list it) of each kind of joint."""

_KIND = {
    **dict.fromkeys(["root"], "root"),
    **dict.fromkeys(
        [
            "lowerback",
            "upperback",
            "thorax",
            "lowerneck",
            "upperneck",
            "head",
            "lclavicle",
            "rclavicle",
        ],
        "spine",
    ),  # fmt: skip
    **dict.fromkeys(
        [
            "lhipjoint",
            "lfemur",
            "ltibia",
            "lfoot",
            "ltoes",
            "rhipjoint",
            "rfemur",
            "rtibia",
            "rfoot",
            "rtoes",
        ],
        "leg",
    ),  # fmt: skip
}


class AcclaimFormatError(InputError):
    """A malformed ASF or AMC file; the message gives ``file:line`` and the field."""


@dataclass
class ASF:
    """An Acclaim skeleton. Bone 0 is the root.

    Attributes:
        names: ``(B,)`` bone names (``"root"`` first).
        parents: ``(B,)`` parent bone, ``-1`` for the root; parents precede children.
        directions: ``(B, 3)`` unit direction of each bone at the zero pose, global axes.
        lengths: ``(B,)`` bone lengths, file units (the root's 0).
        axes: ``(B, 3, 3)`` rotation ``C_b`` of each bone's local frame (the root's from its
            ``orientation``).
        dofs: ``(B,)`` tuples of the bone's AMC columns (``"rx"``, ``"ry"``, ``"rz"``; the
            root's also ``"tx"``, ``"ty"``, ``"tz"``), in file order.
        position: ``(3,)`` the root's position at the zero pose, file units.
        length_unit: ``:units length`` (CMU: 0.45).
        degrees: whether angles (``axis``, ``orientation``) are in degrees.
        path: the file it was read from.
    """

    names: list[str]
    parents: np.ndarray
    directions: np.ndarray
    lengths: np.ndarray
    axes: np.ndarray
    dofs: list[tuple[str, ...]]
    position: np.ndarray
    length_unit: float = 1.0
    degrees: bool = True
    path: Path | None = None

    @property
    def num_bones(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        """Index of bone ``name``."""
        try:
            return self.names.index(name)
        except ValueError:
            raise KeyError(f"{self.path}: no bone named {name!r}") from None


@dataclass
class AMC:
    """An Acclaim motion. ``T`` frames.

    Attributes:
        values: bone name -> ``(T, len(dofs))`` values in the order of the ASF's ``dof`` (the
            root's in its ``order``); angles in degrees, lengths in file units.
        frame_numbers: ``(T,)`` the file's frame numbers (1, 2, ...).
        path: the file it was read from.
    """

    values: dict[str, np.ndarray]
    frame_numbers: np.ndarray
    path: Path | None = None
    degrees: bool = True
    header: list[str] = field(default_factory=list)

    @property
    def num_frames(self) -> int:
        return int(self.frame_numbers.shape[0])


def asf_units(asf: ASF) -> float:
    """Metres per ASF unit: ``0.0254 / length`` (CMU's 0.45: 0.056444, the CMU convention)."""
    return 0.0254 / asf.length_unit


def _rotation(order: str, angles, degrees: bool) -> np.ndarray:
    """Elementary rotations applied in ``order`` about fixed axes (``"XYZ"``: Rz Ry Rx)."""
    return Rotation.from_euler(order.lower(), angles, degrees=degrees).as_matrix()


def _numbers(err, ln: int, toks: list[str], n: int, what: str) -> list[float]:
    if len(toks) != n:
        raise err(ln, f"{what} needs {n} numbers, got {len(toks)}")
    try:
        return [float(t) for t in toks]
    except ValueError:
        raise err(ln, f"{what} must be numbers, got {' '.join(toks)!r}") from None


def _open(
    path: str | os.PathLike,
) -> tuple[Path, list[str], Callable[[int, str], AcclaimFormatError]]:
    """The file's path and lines, and ``err(line, msg)``: the error naming file and line.

    Raises:
        AcclaimFormatError: the file cannot be read.
    """
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as e:
        raise AcclaimFormatError(f"{p}: cannot read ({e.strerror or e})") from None

    def err(ln: int, msg: str) -> AcclaimFormatError:
        return AcclaimFormatError(f"{p}:{ln}: {msg}")

    return p, lines, err


_DOFS = ("rx", "ry", "rz")
_ROOT_DOFS = ("tx", "ty", "tz", "rx", "ry", "rz")


def parse_asf(path: str | os.PathLike) -> ASF:
    """Parse an Acclaim skeleton (``.asf``).

    Raises:
        AcclaimFormatError: a malformed file (unknown keyword, wrong count of numbers, a bone
            without direction or length, a hierarchy naming an unknown bone ...), naming the
            file, line and field.
    """
    p, lines, err = _open(path)

    units = {"length": 1.0, "angle": "deg"}
    root = {"order": _ROOT_DOFS, "axis": "XYZ", "position": [0.0] * 3, "orientation": [0.0] * 3}
    bones: list[dict] = []
    hierarchy: list[tuple[int, str, list[str]]] = []
    section, bone = None, None
    for ln, raw in enumerate(lines, 1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        toks = line.split()
        if toks[0].startswith(":"):
            section = toks[0][1:].lower()
            if section not in (
                "version", "name", "units", "documentation", "root", "bonedata", "hierarchy",
            ):  # fmt: skip
                raise err(ln, f"unknown section {toks[0]!r}")
            continue
        key = toks[0].lower()
        if section == "units":
            if key in ("length", "mass"):
                units[key] = _numbers(err, ln, toks[1:], 1, f":units {key}")[0]
            elif key == "angle":
                if len(toks) != 2 or toks[1].lower() not in ("deg", "rad"):
                    raise err(ln, ":units angle must be deg or rad")
                units["angle"] = toks[1].lower()
            else:
                raise err(ln, f"unknown unit {toks[0]!r}")
        elif section == "root":
            if key == "order":
                order = tuple(t.lower() for t in toks[1:])
                if sorted(order) != sorted(_ROOT_DOFS):
                    raise err(
                        ln, f":root order must list TX TY TZ RX RY RZ, got {' '.join(toks[1:])!r}"
                    )
                root["order"] = order
            elif key == "axis":
                if len(toks) != 2 or sorted(toks[1].upper()) != ["X", "Y", "Z"]:
                    raise err(ln, ":root axis must be an order of X, Y, Z")
                root["axis"] = toks[1].upper()
            elif key in ("position", "orientation"):
                root[key] = _numbers(err, ln, toks[1:], 3, f":root {key}")
            else:
                raise err(ln, f"unknown :root field {toks[0]!r}")
        elif section == "bonedata":
            if key == "begin":
                bone = {"line": ln, "dof": (), "axis": ([0.0] * 3, "XYZ")}
            elif key == "end":
                if bone is None:
                    raise err(ln, "'end' without 'begin'")
                for need in ("name", "direction", "length"):
                    if need not in bone:
                        raise err(bone["line"], f"bone without {need}")
                bones.append(bone)
                bone = None
            elif bone is None:
                raise err(ln, f"{toks[0]!r} outside a bone's begin ... end")
            elif key == "id":
                pass
            elif key == "name":
                if len(toks) != 2:
                    raise err(ln, "name needs one word")
                bone["name"] = toks[1]
            elif key == "direction":
                d = np.array(_numbers(err, ln, toks[1:], 3, "direction"))
                if not np.linalg.norm(d) > 0:
                    raise err(ln, f"bone {bone.get('name')!r}: direction is zero")
                bone["direction"] = d / np.linalg.norm(d)
            elif key == "length":
                bone["length"] = _numbers(err, ln, toks[1:], 1, "length")[0]
                if not bone["length"] >= 0:
                    raise err(ln, f"bone {bone.get('name')!r}: length must be >= 0")
            elif key == "axis":
                if len(toks) != 5 or sorted(toks[4].upper()) != ["X", "Y", "Z"]:
                    raise err(ln, "axis needs three angles and an order such as XYZ")
                bone["axis"] = (_numbers(err, ln, toks[1:4], 3, "axis"), toks[4].upper())
            elif key == "dof":
                dof = tuple(t.lower() for t in toks[1:])
                bad = [d for d in dof if d not in _DOFS]
                if bad:
                    raise err(ln, f"bone {bone.get('name')!r}: dof {bad[0]!r} not supported "
                                  "(rotations rx ry rz only)")  # fmt: skip
                bone["dof"] = dof
            elif key in ("limits", "bodymass", "cofmass") or key.startswith("("):
                pass
            else:
                raise err(ln, f"unknown bone field {toks[0]!r}")
        elif section == "hierarchy":
            if key in ("begin", "end"):
                continue
            hierarchy.append((ln, toks[0], toks[1:]))
    if bone is not None:
        raise err(bone["line"], "bone without 'end'")
    if not bones:
        raise err(len(lines), "no :bonedata")
    if not hierarchy:
        raise err(len(lines), "no :hierarchy")

    by_name = {b["name"]: b for b in bones}
    parent_of: dict[str, str] = {}
    for ln, par, kids in hierarchy:
        if par != "root" and par not in by_name:
            raise err(ln, f"hierarchy names an unknown bone {par!r}")
        for k in kids:
            if k not in by_name:
                raise err(ln, f"hierarchy names an unknown bone {k!r}")
            if k in parent_of:
                raise err(ln, f"bone {k!r} has two parents")
            parent_of[k] = par
    orphans = [b["name"] for b in bones if b["name"] not in parent_of]
    if orphans:
        raise err(hierarchy[0][0], f"bone {orphans[0]!r} is not in the hierarchy")
    # order: parents before children (breadth first from the root)
    names, parents = ["root"], [-1]
    frontier = ["root"]
    while frontier:
        nxt = []
        for par in frontier:
            for k in (b["name"] for b in bones if parent_of[b["name"]] == par):
                names.append(k)
                parents.append(names.index(par))
                nxt.append(k)
        frontier = nxt
    if len(names) != len(bones) + 1:
        raise err(hierarchy[0][0], "the hierarchy has a cycle")
    deg = units["angle"] == "deg"
    axes = [_rotation(root["axis"], root["orientation"], deg)]
    dirs, lens, dofs = [np.zeros(3)], [0.0], [tuple(root["order"])]
    for n in names[1:]:
        b = by_name[n]
        dirs.append(b["direction"])
        lens.append(b["length"])
        axes.append(_rotation(b["axis"][1], b["axis"][0], deg))
        dofs.append(b["dof"])
    if not units["length"] > 0:
        raise err(1, ":units length must be positive")
    return ASF(
        names=names,
        parents=np.asarray(parents, dtype=np.int64),
        directions=np.asarray(dirs, dtype=np.float64),
        lengths=np.asarray(lens, dtype=np.float64),
        axes=np.asarray(axes, dtype=np.float64),
        dofs=dofs,
        position=np.asarray(root["position"], dtype=np.float64),
        length_unit=float(units["length"]),
        degrees=deg,
        path=p,
    )


def parse_amc(path: str | os.PathLike, asf: ASF) -> AMC:
    """Parse an Acclaim motion (``.amc``) of the skeleton ``asf``.

    Every frame must give every bone that has degrees of freedom, with one number per
    degree of freedom; frames are numbered 1, 2, ... in order.

    Raises:
        AcclaimFormatError: a malformed file, naming the file, line and bone.
    """
    p, lines, err = _open(path)

    need = {n: len(d) for n, d in zip(asf.names, asf.dofs) if d}
    degrees, header = True, []
    frames: list[int] = []
    rows: dict[str, list[list[float]]] = {n: [] for n in need}
    current: dict[str, int] = {}
    start_ln = 0

    def close(ln: int) -> None:
        missing = [n for n in need if n not in current]
        if missing:
            raise err(start_ln, f"frame {frames[-1]} lacks bone {missing[0]!r}")

    for ln, raw in enumerate(lines, 1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        if line.startswith(":"):
            if frames:
                raise err(ln, f"{line!r} after the first frame")
            header.append(line)
            if line.upper() == ":RADIANS":
                degrees = False
            continue
        toks = line.split()
        if len(toks) == 1 and re.fullmatch(r"\d+", toks[0]):
            if frames:
                close(ln)
            k = int(toks[0])
            if k != len(frames) + 1:
                raise err(ln, f"frame number {k}, expected {len(frames) + 1}")
            frames.append(k)
            current, start_ln = {}, ln
            continue
        if not frames:
            raise err(ln, f"expected a frame number, got {line[:40]!r}")
        name = toks[0]
        if name not in need:
            if name in asf.names:
                raise err(
                    ln,
                    f"bone {name!r} has no degrees of freedom in {asf.path.name if asf.path else 'the ASF'}",
                )
            raise err(ln, f"unknown bone {name!r} (not in the ASF)")
        if name in current:
            raise err(ln, f"bone {name!r} twice in frame {frames[-1]}")
        vals = _numbers(err, ln, toks[1:], need[name], f"bone {name!r}")
        if not all(np.isfinite(vals)):
            raise err(ln, f"bone {name!r}: values must be finite")
        rows[name].append(vals)
        current[name] = ln
    if not frames:
        raise err(len(lines), "no frames")
    close(len(lines))
    values = {
        n: np.asarray(r, dtype=np.float64).reshape(len(frames), need[n]) for n, r in rows.items()
    }
    if not degrees:
        for n, v in values.items():
            cols = [k for k, d in enumerate(asf.dofs[asf.index(n)]) if d.startswith("r")]
            v[:, cols] = np.rad2deg(v[:, cols])
    return AMC(values=values, frame_numbers=np.asarray(frames, dtype=np.int64), path=p,
               degrees=True, header=header)  # fmt: skip


def _local_rotations(asf: ASF, amc: AMC) -> tuple[np.ndarray, np.ndarray]:
    """``(L, root_t)``: every bone's ``C M C^-1`` ``(T, B, 3, 3)`` and the root's translation
    ``(T, 3)`` (file units)."""
    T, B = amc.num_frames, asf.num_bones
    L = np.broadcast_to(np.eye(3), (T, B, 3, 3)).copy()
    root_t = np.broadcast_to(asf.position, (T, 3)).copy()
    for b, (name, dof) in enumerate(zip(asf.names, asf.dofs)):
        if not dof:
            continue
        v = amc.values[name]
        rot = [(d[1].upper(), v[:, k]) for k, d in enumerate(dof) if d.startswith("r")]
        for k, d in enumerate(dof):
            if d.startswith("t"):
                root_t[:, "xyz".index(d[1])] = v[:, k]
        if rot:
            order = "".join(a for a, _ in rot)
            M = _rotation(order, np.stack([c for _, c in rot], axis=1), True)
            C = asf.axes[b]
            L[:, b] = C @ M @ C.T
    return L, root_t


def acclaim_forward_kinematics(
    asf: ASF, amc: AMC, scale: float | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Global rotations, starts and ends of every bone (ASF axes, ``y`` up).

    Args:
        asf: the skeleton; amc: its motion.
        scale: metres per file unit (``None``: :func:`asf_units`).

    Returns:
        ``(G, start, end)``: ``G`` ``(T, B, 3, 3)`` global rotations, ``start`` and ``end``
        ``(T, B, 3)`` positions in metres (the root's start and end both its position).
    """
    s = asf_units(asf) if scale is None else float(scale)
    L, root_t = _local_rotations(asf, amc)
    T, B = L.shape[:2]
    G = np.empty_like(L)
    start = np.empty((T, B, 3))
    end = np.empty((T, B, 3))
    for b in range(B):
        p = asf.parents[b]
        if p < 0:
            G[:, b] = L[:, b]
            start[:, b] = end[:, b] = s * root_t
            continue
        G[:, b] = G[:, p] @ L[:, b]
        start[:, b] = end[:, p]
        end[:, b] = start[:, b] + s * asf.lengths[b] * (G[:, b] @ asf.directions[b])
    return G, start, end


def _euler(L: np.ndarray, order: str) -> np.ndarray:
    """``(T, 3)`` intrinsic Euler angles (degrees) of rotations ``(T, 3, 3)``, unwrapped.

    At a gimbal lock (middle angle +-90 degrees) scipy sets the third angle to zero and warns;
    the angles still compose to the same rotation, so the warning is dropped.
    """
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.filterwarnings("ignore", "Gimbal lock", UserWarning)
        a = Rotation.from_matrix(L).as_euler(order, degrees=True)
    return np.unwrap(a, period=360.0, axis=0)


def acclaim_to_bvh(
    asf: ASF, amc: AMC, fps: float = CMU_AMC_FPS, names: dict[str, str] | None = None
) -> BVH:
    """The motion as a :class:`BVH` (see the module docstring), in CMU units.

    Args:
        asf: the skeleton; amc: its motion.
        fps: the AMC's frame rate (not in the file; CMU's 120).
        names: ASF bone -> BVH joint name (default :data:`ASF_TO_3DSMAX`, which names the
            CMU bones; any bone it does not name keeps its ASF name).

    Returns:
        A :class:`BVH` (``path``: the AMC) whose OFFSETs and root positions are in CMU units
        (:data:`eetorch.data.bvh.CMU_SCALE` metres; for CMU's own files the ASF's units),
        End Sites ``<joint>_End`` at the leaf bones' ends.
    """
    if not fps > 0:
        raise InputError(f"fps must be positive, got {fps}")
    names = ASF_TO_3DSMAX if names is None else names
    f = asf_units(asf) / CMU_SCALE  # ASF units -> CMU units (1 for CMU files)
    L, root_t = _local_rotations(asf, amc)
    T, B = L.shape[:2]
    kids = {b: [c for c in range(B) if asf.parents[c] == b] for b in range(B)}
    jn: list[str] = []
    jp: list[int] = []
    off: list[np.ndarray] = []
    chans: list[tuple[str, ...]] = []
    end: list[bool] = []
    cols: list[np.ndarray] = []
    joint_of: dict[int, int] = {}

    def add(b: int, parent_joint: int) -> None:
        me = len(jn)
        joint_of[b] = me
        name = asf.names[b]
        jn.append(names.get(name, name))
        jp.append(parent_joint)
        par = asf.parents[b]
        vec = np.zeros(3) if par <= 0 else f * asf.lengths[par] * asf.directions[par]
        off.append(vec)
        kind = _KIND.get(name, "arm")
        order = BVH_ORDERS[kind]
        rot = tuple(f"{a}rotation" for a in order)
        angles = _euler(L[:, b], order)
        if par < 0:
            chans.append(("Xposition", "Yposition", "Zposition", *rot))
            cols.append(np.concatenate([f * root_t, angles], axis=1))
        else:
            chans.append(rot)
            cols.append(angles)
        end.append(False)
        for c in kids[b]:
            add(c, me)
        if not kids[b] and par >= 0:
            jn.append(f"{jn[me]}_End")
            jp.append(me)
            off.append(f * asf.lengths[b] * asf.directions[b])
            chans.append(())
            end.append(True)

    add(0, -1)
    starts = np.cumsum([0] + [len(c) for c in chans])[:-1]
    return BVH(
        names=jn,
        parents=np.asarray(jp, dtype=np.int64),
        offsets=np.asarray(off, dtype=np.float64),
        channels=chans,
        channel_start=starts.astype(np.int64),
        is_end_site=np.asarray(end, dtype=bool),
        motion=np.concatenate(cols, axis=1),
        frame_time=1.0 / float(fps),
        path=amc.path,
    )


def read_acclaim(asf: str | os.PathLike, amc: str | os.PathLike, fps: float = CMU_AMC_FPS) -> BVH:
    """Read an ASF skeleton and its AMC motion as a :class:`BVH` (:func:`acclaim_to_bvh`).

    ``eetorch.data.bvh.bvh_standard_joints(read_acclaim(...))`` gives the ten standard joints
    (the CMU 3dsMax mapping); ``python -m eetorch.convert amc`` renders it.
    """
    skel = parse_asf(asf)
    return acclaim_to_bvh(skel, parse_amc(amc, skel), fps=fps)
