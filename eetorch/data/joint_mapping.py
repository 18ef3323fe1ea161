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
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError, read_text

__all__ = ["UNIT_NAMES", "JointMapping", "JointMappingError", "read_joint_mapping"]

UNIT_NAMES: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "cmu": 0.056444}
"""Unit names a mapping file may give -> metres per unit."""


class JointMappingError(InputError):
    """A malformed joint mapping file; the message names the file and the field."""


@dataclass(frozen=True)
class JointMapping:
    """A joint mapping read from a file.

    Attributes:
        joints: standard joint -> the skeleton's joints averaged for it.
        scale: metres per skeleton unit, ``None`` when the file does not say.
        path: the file.
    """

    joints: dict[str, tuple[str, ...]]
    scale: float | None = None
    path: Path | None = None


def read_joint_mapping(path: str | os.PathLike) -> JointMapping:
    """Read a joint mapping file (see the module docstring).

    Raises:
        JointMappingError: unreadable, not a mapping, a standard joint missing, an unknown
            key, a joint name that is not a string, bad units.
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
    joints = data.get("joints", {k: v for k, v in data.items() if k != "units"})
    if not isinstance(joints, dict):
        raise JointMappingError(f"{p}: joints must map standard joints to joint names")
    if "joints" in data:
        extra = sorted(set(data) - {"joints", "units"})
        if extra:
            raise JointMappingError(f"{p}: unknown key {extra[0]!r} (joints, units)")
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
    return JointMapping(joints=out, scale=scale, path=p)
