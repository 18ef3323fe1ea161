"""Joint mapping files: which of a skeleton's joints give each standard joint.

For a BVH skeleton of none of the known namings (:func:`eetorch.data.bvh.bvh_convention`),
a YAML or JSON file names, for each of the ten standard joints
(:data:`~eetorch.data.sequence.STANDARD_JOINTS`), the joint or joints whose positions are
averaged, and optionally the skeleton's units::

    units: cm            # metres per unit: a number, or m / cm / mm / cmu (0.056444)
    joints:
      pelvis: [LeftUpLeg, RightUpLeg]
      thorax: Neck
      neck: Head
      head: [Head, HeadTop_End]
      l_shoulder: LeftArm
      ...

(``joints:`` may be left out: the standard joints at the top level.) Every standard joint
must be given; names are matched as :func:`eetorch.data.bvh.joint_lookup` does (a
``namespace:`` prefix may be left out). A malformed file raises :class:`JointMappingError`
in one line naming the file and what is wrong.

``python -m eetorch.convert bvh --mapping FILE`` renders the clip on the mocap figure
(:mod:`eetorch.synth.mocap_figure`), which hangs on more joints than the standard ones; for a
skeleton of no known naming the file names them in a ``figure:`` section (one joint each)::

    figure:
      spine: [Hips, Spine, Spine1]   # from the root up to the joint the clavicles hang on
      l_hip: LeftUpLeg               # hip joint centre
      l_knee: LeftLeg
      l_ankle: LeftFoot
      l_toe_end: LeftToeBase_End     # tip of the toes
      l_collar: LeftShoulder         # the clavicle
      l_hand_end: LeftHandIndex1_End # optional: end of the fingers (else along the forearm)
      r_hip: RightUpLeg
      ...

The figure's thorax, skull (base of the skull), shoulders, elbows and wrists are the
standard ``thorax``, ``neck``, ``l_shoulder`` ... of ``joints:``, which then name one joint
each, unless the ``figure:`` section names them (keys ``thorax``, ``skull``, ``l_shoulder``,
``l_elbow``, ``l_wrist``, same with ``r_``). :func:`mapping_indices` checks every name
against a skeleton.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from eetorch.data.bvh import BVH, joint_lookup
from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError, read_text

__all__ = [
    "FIGURE_FROM_STANDARD",
    "FIGURE_JOINTS",
    "FIGURE_OPTIONAL",
    "UNIT_NAMES",
    "JointMapping",
    "JointMappingError",
    "mapping_indices",
    "read_joint_mapping",
]

UNIT_NAMES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "cmu": 0.056444}
"""Unit names a mapping file may give -> metres per unit."""

_SIDES = ("l", "r")

FIGURE_JOINTS: tuple[str, ...] = ("spine",) + tuple(
    f"{s}_{k}" for k in ("hip", "knee", "ankle", "toe_end", "collar") for s in _SIDES
)
"""Keys a mapping file's ``figure:`` section must give (``spine`` a list of two or more
joints from the root up, the others one joint each)."""

FIGURE_OPTIONAL: tuple[str, ...] = ("l_hand_end", "r_hand_end")
"""Keys it may give (the end of the fingers; without it the hand continues the forearm)."""

FIGURE_FROM_STANDARD: dict[str, str] = {
    "thorax": "thorax",
    "skull": "neck",
    **{f"{s}_{k}": f"{s}_{k}" for k in ("shoulder", "elbow", "wrist") for s in _SIDES},
}
"""Figure joint -> the standard joint it is by default (the figure's skull is the standard
``neck``, the base of the skull); a ``figure:`` section may name them itself."""


class JointMappingError(InputError):
    """A malformed joint mapping file; the message names the file and the field."""


@dataclass(frozen=True)
class JointMapping:
    """A joint mapping read from a file.

    Attributes:
        joints: standard joint -> the skeleton's joints averaged for it.
        scale: metres per skeleton unit, ``None`` when the file does not say.
        path: the file.
        figure: the mocap figure's joints (``None``: no ``figure:`` section): ``spine`` ->
            a tuple of joint names, every other key of :data:`FIGURE_JOINTS`,
            :data:`FIGURE_FROM_STANDARD` (and of :data:`FIGURE_OPTIONAL` where given) -> one
            joint name.
    """

    joints: dict[str, tuple[str, ...]]
    scale: float | None = None
    path: Path | None = None
    figure: dict[str, str | tuple[str, ...]] | None = None


def read_joint_mapping(path: str | os.PathLike) -> JointMapping:
    """Read a joint mapping file (see the module docstring).

    Raises:
        JointMappingError: unreadable, not a mapping, a standard joint missing, an unknown
            key, a joint name that is not a string, bad units, a ``figure:`` section with a
            key missing, unknown or of the wrong type.
    """
    p = Path(path)
    text = read_text(p, JointMappingError)
    try:
        if p.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            import yaml

            data = yaml.safe_load(text)
    except Exception as e:  # json.JSONDecodeError, yaml.YAMLError
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise JointMappingError(f"{p}: not valid {'JSON' if p.suffix.lower() == '.json' else 'YAML'} ({first})") from None  # fmt: skip
    if not isinstance(data, dict):
        raise JointMappingError(f"{p}: a mapping of standard joints to joint names expected")
    scale = None
    if "units" in data:
        u = data["units"]
        if isinstance(u, str) and u.strip().lower() in UNIT_NAMES:
            scale = UNIT_NAMES[u.strip().lower()]
        elif isinstance(u, (int, float)) and not isinstance(u, bool) and u > 0:
            scale = float(u)
        else:
            raise JointMappingError(
                f"{p}: units must be a positive number (metres per unit) or one of "
                f"{', '.join(UNIT_NAMES)}, got {u!r}"
            )
    joints = data.get("joints", {k: v for k, v in data.items() if k not in ("units", "figure")})
    if not isinstance(joints, dict):
        raise JointMappingError(f"{p}: joints must map standard joints to joint names")
    if "joints" in data:
        extra = sorted(set(data) - {"joints", "units", "figure"})
        if extra:
            raise JointMappingError(f"{p}: unknown key {extra[0]!r} (joints, units, figure)")
    unknown = sorted(set(joints) - set(STANDARD_JOINTS))
    if unknown:
        raise JointMappingError(
            f"{p}: {unknown[0]!r} is not a standard joint ({', '.join(STANDARD_JOINTS)})"
        )
    missing = [n for n in STANDARD_JOINTS if n not in joints]
    if missing:
        raise JointMappingError(f"{p}: lacks the standard joints {', '.join(missing)}")
    out: dict[str, tuple[str, ...]] = {}
    for n in STANDARD_JOINTS:
        v = joints[n]
        names = (v,) if isinstance(v, str) else tuple(v) if isinstance(v, list) else None
        if not names or not all(isinstance(s, str) and s.strip() for s in names):
            raise JointMappingError(f"{p}: {n} must be a joint name or a list of them, got {v!r}")
        out[n] = tuple(s.strip() for s in names)
    figure = _figure(p, data["figure"], out) if "figure" in data else None
    return JointMapping(joints=out, scale=scale, path=p, figure=figure)


def _figure(p: Path, data, joints: dict[str, tuple[str, ...]]) -> dict[str, str | tuple[str, ...]]:
    """The ``figure:`` section of file ``p`` (module docstring), the standard ones filled in."""
    if not isinstance(data, dict):
        raise JointMappingError(f"{p}: figure must map the figure's joints to joint names")
    known = (*FIGURE_JOINTS, *FIGURE_OPTIONAL, *FIGURE_FROM_STANDARD)
    unknown = sorted(set(map(str, data)) - set(known))
    if unknown:
        raise JointMappingError(f"{p}: figure.{unknown[0]}: unknown key ({', '.join(known)})")
    missing = [k for k in FIGURE_JOINTS if k not in data]
    if missing:
        raise JointMappingError(f"{p}: figure: lacks {', '.join(missing)}")
    out: dict[str, str | tuple[str, ...]] = {}
    spine = data["spine"]
    if not (
        isinstance(spine, list)
        and len(spine) >= 2
        and all(isinstance(s, str) and s.strip() for s in spine)
    ):
        raise JointMappingError(
            f"{p}: figure.spine must be a list of two or more joint names (the root first), "
            f"got {spine!r}"
        )
    out["spine"] = tuple(s.strip() for s in spine)
    for k in known[1:]:
        if k in data:
            v = data[k]
            if not (isinstance(v, str) and v.strip()):
                raise JointMappingError(f"{p}: figure.{k} must be one joint name, got {v!r}")
            out[k] = v.strip()
        elif k in FIGURE_FROM_STANDARD:
            std = joints[FIGURE_FROM_STANDARD[k]]
            if len(std) != 1:
                raise JointMappingError(
                    f"{p}: figure.{k}: needed, the figure hangs on one joint there "
                    f"(joints.{FIGURE_FROM_STANDARD[k]} names {len(std)})"
                )
            out[k] = std[0]
    return out


def mapping_indices(
    mapping: JointMapping, bvh: BVH
) -> tuple[dict[str, tuple[int, ...]], dict[str, int | tuple[int, ...]] | None]:
    """The joints of ``mapping`` as indices of ``bvh``'s joints.

    Names are matched as :func:`eetorch.data.bvh.joint_lookup` does.

    Returns:
        ``(joints, figure)``: standard joint -> indices averaged, and the ``figure:``
        section's joints -> index (``spine``: a tuple), ``None`` without one.

    Raises:
        JointMappingError: a name that is not a joint of ``bvh`` (the message names the
            mapping file, the field and the BVH file).
    """
    look = joint_lookup(bvh)
    where = bvh.path.name if bvh.path is not None else "the skeleton"

    def index(field: str, name: str) -> int:
        if name not in look:
            raise JointMappingError(f"{mapping.path}: {field}: no joint {name!r} in {where}")
        return look[name]

    joints = {n: tuple(index(f"joints.{n}", s) for s in src) for n, src in mapping.joints.items()}
    if mapping.figure is None:
        return joints, None
    figure: dict[str, int | tuple[int, ...]] = {}
    for k, v in mapping.figure.items():
        if isinstance(v, tuple):
            figure[k] = tuple(index(f"figure.{k}", s) for s in v)
        else:
            figure[k] = index(f"figure.{k}", v)
    return joints, figure
