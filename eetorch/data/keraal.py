"""KERAAL rigid-body target tables: parsing, and joint centres estimated from the targets.

The KERAAL data set (Nguyen et al., IJCNN 2024) gives its Vicon captures as text tables with
no header: one row per frame of 17 targets x ``(x y z qx qy qz qw)`` (positions in mm, ``Z``
up; quaternions scalar last, the rotation from the target's frame to the lab's), targets in
the order :data:`KERAAL_TARGETS`. The frame rate is not stated (:data:`KERAAL_FPS`: about
60 Hz, twice the frames of the same trial's 30 Hz Kinect file).

The targets are rigid bodies *on* the segments (a cluster's origin on the upper arm, the
forearm, the chest ...), not joint centres. A joint centre is estimated from the two
segments it joins as the point that is fixed in both (the symmetrical centre of rotation,
SCoRE: Ehrig, Taylor, Duda and Heller, J. Biomech. 39(15), 2006):
:func:`score_joint_centre` solves ``p_a + R_a c_a = p_b + R_b c_b`` over all frames for the
two local offsets ``c_a``, ``c_b`` by linear least squares. Directions the motion does not
observe (a hinge's axis; a joint that hardly moves) are taken from a prior (the midpoint of
the two targets): singular values under ``rel`` (5 %) of the largest are truncated. The
residual (how far the two segments' estimates of the centre lie apart, per frame) says how
consistent the estimate is; it is a lower bound on the error, not the error, since no
reference joint centres come with KERAAL.

The standard joints (:func:`keraal_standard_joints`):

- shoulders: SCoRE of the arm and the chest; elbows: of the arm and the forearm; wrists: of
  the forearm and the hand;
- pelvis: the midpoint of the two hip centres (SCoRE of the hips and each thigh);
- thorax: the midpoint of the two shoulders (the top of the spine, level with them);
- head: the head target (the centroid of its cluster on the head);
- neck (the base of the skull): two thirds of the way from the thorax to the head, the
  proportion of the CMU skeletons (upperneck 1.78 units to half the head bone's 0.89, 13.asf).

How well, measured on ``G3-Vicon-CTK-P1T1-Unknown-C-0.txt`` (390 frames; the subject sits,
thighs level and shins hanging, and raises both arms; docs/data.md): SCoRE residuals (RMS over
frames) 13-14 mm at the shoulders, 4-5 mm at the elbows (one direction, the hinge axis, from
the prior), about 3 mm at the wrists; the estimated upper arms keep their length to 2.2 mm
(standard deviation over frames), the forearms to 1.7 mm. The hips do not move in this trial
(3 of 6 directions from the prior, the midpoint of the hips and thigh targets), so the pelvis
is a guess that may be 5-10 cm off; the thorax, neck and head are rules of thumb, not
estimates: expect errors of 2-5 cm there. Quaternions read scalar first, or as lab -> target,
put the elbow's two estimates 6-12 cm apart instead of 4-5 mm: that fixes the convention.

Units: metres in the returned arrays (mm / 1000); the lab's axes, ``z`` up, are eetorch's.
Letters: ``T`` frames, ``K`` targets (17).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError, is_number, read_text

__all__ = [
    "KERAAL_FPS",
    "KERAAL_JOINTS",
    "KERAAL_TARGETS",
    "JointCentre",
    "KeraalFormatError",
    "KeraalJoints",
    "KeraalTargets",
    "keraal_standard_joints",
    "parse_keraal",
    "read_keraal",
    "score_joint_centre",
]

KERAAL_TARGETS: tuple[str, ...] = (
    "r_forearm",
    "l_forearm",
    "r_arm",
    "l_arm",
    "chest",
    "r_thigh",
    "l_thigh",
    "r_shoulder",
    "l_shoulder",
    "r_hand",
    "l_hand",
    "r_foot",
    "l_foot",
    "hips",
    "head",
    "r_tibia",
    "l_tibia",
)
"""The 17 targets of a KERAAL Vicon table, in column order (README of the data set)."""

KERAAL_FPS = 60.0
"""Assumed frame rate of the Vicon tables (not stated in the files)."""

KERAAL_JOINTS: dict[str, tuple[str, str]] = {
    "l_shoulder": ("l_arm", "chest"),
    "r_shoulder": ("r_arm", "chest"),
    "l_elbow": ("l_arm", "l_forearm"),
    "r_elbow": ("r_arm", "r_forearm"),
    "l_wrist": ("l_forearm", "l_hand"),
    "r_wrist": ("r_forearm", "r_hand"),
    "l_hip": ("hips", "l_thigh"),
    "r_hip": ("hips", "r_thigh"),
}
"""Joint centre -> the two targets whose segments it joins (estimated by SCoRE)."""

NECK_FRACTION = 2.0 / 3.0
"""The neck (base of the skull) this fraction of the way from the thorax to the head."""

_COLUMNS = 7 * len(KERAAL_TARGETS)


class KeraalFormatError(InputError):
    """A malformed KERAAL table; the message gives ``file:line`` and what is wrong."""


@dataclass
class KeraalTargets:
    """A KERAAL target table.

    Attributes:
        positions: ``(T, K, 3)`` target origins, metres, ``z`` up.
        rotations: ``(T, K, 3, 3)`` target frame -> lab rotations.
        fps: frame rate (assumed, :data:`KERAAL_FPS`, unless given).
        path: the file read.
    """

    positions: np.ndarray
    rotations: np.ndarray
    fps: float = KERAAL_FPS
    path: Path | None = None

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def target(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Positions ``(T, 3)`` and rotations ``(T, 3, 3)`` of target ``name``."""
        k = KERAAL_TARGETS.index(name)
        return self.positions[:, k], self.rotations[:, k]


@dataclass
class JointCentre:
    """A joint centre estimated from two rigid segments (:func:`score_joint_centre`).

    Attributes:
        positions: ``(T, 3)`` the centre (midpoint of the two segments' estimates).
        offset_a, offset_b: ``(3,)`` its position in segment a's and b's frames.
        residual: ``(T,)`` distance between the two segments' estimates.
        unobserved: how many of the 6 offset coordinates' directions came from the prior.
    """

    positions: np.ndarray
    offset_a: np.ndarray
    offset_b: np.ndarray
    residual: np.ndarray
    unobserved: int

    @property
    def rms(self) -> float:
        """Root-mean-square residual (same units as the positions)."""
        return float(np.sqrt(np.mean(self.residual**2)))


@dataclass
class KeraalJoints:
    """Standard joints estimated from a KERAAL table (:func:`keraal_standard_joints`).

    Attributes:
        standard: ``(T, 10, 3)`` in :data:`~eetorch.data.sequence.STANDARD_JOINTS` order,
            metres, ``z`` up.
        centres: joint name (:data:`KERAAL_JOINTS`) -> its :class:`JointCentre`.
        fps: frame rate.
    """

    standard: np.ndarray
    centres: dict[str, JointCentre] = field(default_factory=dict)
    fps: float = KERAAL_FPS

    def quality(self) -> dict[str, float]:
        """Joint -> RMS SCoRE residual in millimetres."""
        return {k: round(1000.0 * c.rms, 1) for k, c in self.centres.items()}


def parse_keraal(path: str | os.PathLike, fps: float = KERAAL_FPS) -> KeraalTargets:
    """Read a KERAAL Vicon target table (no header, 119 numbers a row).

    Raises:
        KeraalFormatError: unreadable, empty, a row of another length (a table of another
            kind: KERAAL's Kinect files have 25 joints), a value that is not a finite
            number, or a quaternion far from unit length; naming the file and line.
    """
    p = Path(path)
    if not fps > 0:
        raise KeraalFormatError(f"{p}: fps must be positive, got {fps}")
    text = read_text(p, KeraalFormatError)
    rows = []
    for ln, line in enumerate(text.splitlines(), 1):
        toks = line.split()
        if not toks:
            continue
        if len(toks) != _COLUMNS:
            raise KeraalFormatError(
                f"{p}:{ln}: {len(toks)} values, expected {_COLUMNS} (17 targets x x y z qx qy qz qw)"
            )
        try:
            row = np.array([float(t) for t in toks])
        except ValueError:
            bad = next(t for t in toks if not is_number(t))
            raise KeraalFormatError(f"{p}:{ln}: {bad[:20]!r} is not a number") from None
        if not np.isfinite(row).all():
            raise KeraalFormatError(f"{p}:{ln}: values must be finite")
        q = row.reshape(len(KERAAL_TARGETS), 7)[:, 3:]
        n = np.linalg.norm(q, axis=1)
        if np.abs(n - 1.0).max() > 1e-3:
            k = int(np.abs(n - 1.0).argmax())
            raise KeraalFormatError(
                f"{p}:{ln}: quaternion of target {k} ({KERAAL_TARGETS[k]}) has norm "
                f"{n[k]:.4f}, not 1"
            )
        rows.append(row)
    if not rows:
        raise KeraalFormatError(f"{p}:1: no frames")
    D = np.stack(rows).reshape(len(rows), len(KERAAL_TARGETS), 7)
    R = Rotation.from_quat(D[..., 3:].reshape(-1, 4)).as_matrix()
    return KeraalTargets(
        positions=D[..., :3] / 1000.0,
        rotations=R.reshape(len(rows), len(KERAAL_TARGETS), 3, 3),
        fps=float(fps),
        path=p,
    )


def score_joint_centre(
    pa: np.ndarray,
    Ra: np.ndarray,
    pb: np.ndarray,
    Rb: np.ndarray,
    prior: np.ndarray | None = None,
    rel: float = 0.05,
) -> JointCentre:
    """The point fixed in two moving rigid segments (SCoRE), by least squares.

    Minimises ``sum_t |pa_t + Ra_t c_a - pb_t - Rb_t c_b|^2`` over the local offsets
    ``c_a``, ``c_b``. Directions of ``(c_a, c_b)`` whose singular value is under ``rel`` times
    the largest (the motion does not show them) take the prior's values.

    Args:
        pa, pb: ``(T, 3)`` segment origins; Ra, Rb: ``(T, 3, 3)`` segment -> world rotations.
        prior: ``(T, 3)`` a guess of the centre (default: the midpoint of the origins).
        rel: relative singular value below which a direction is unobserved.

    Returns:
        The :class:`JointCentre`.
    """
    pa, pb, Ra, Rb = (np.asarray(x, dtype=np.float64) for x in (pa, pb, Ra, Rb))
    if prior is None:
        prior = 0.5 * (pa + pb)
    A = np.concatenate([Ra, -Rb], axis=2).reshape(-1, 6)
    y = (pb - pa).reshape(-1)
    ca0 = np.einsum("tji,tj->i", Ra, prior - pa) / len(pa)
    cb0 = np.einsum("tji,tj->i", Rb, prior - pb) / len(pb)
    x0 = np.concatenate([ca0, cb0])
    U, s, Vt = np.linalg.svd(A, full_matrices=False)
    keep = s > rel * s[0]
    x = x0 + Vt[keep].T @ ((U[:, keep].T @ (y - A @ x0)) / s[keep])
    ja = pa + Ra @ x[:3]
    jb = pb + Rb @ x[3:]
    return JointCentre(
        positions=0.5 * (ja + jb),
        offset_a=x[:3],
        offset_b=x[3:],
        residual=np.linalg.norm(ja - jb, axis=1),
        unobserved=int((~keep).sum()),
    )


def keraal_standard_joints(targets: KeraalTargets) -> KeraalJoints:
    """The ten standard joints estimated from the targets (see the module docstring)."""
    centres = {}
    for joint, (a, b) in KERAAL_JOINTS.items():
        centres[joint] = score_joint_centre(*targets.target(a), *targets.target(b))
    C = {k: c.positions for k, c in centres.items()}
    thorax = 0.5 * (C["l_shoulder"] + C["r_shoulder"])
    head = targets.target("head")[0]
    out = {
        "pelvis": 0.5 * (C["l_hip"] + C["r_hip"]),
        "thorax": thorax,
        "neck": thorax + NECK_FRACTION * (head - thorax),
        "head": head,
        **{k: C[k] for k in ("l_shoulder", "r_shoulder", "l_elbow", "r_elbow")},
        **{k: C[k] for k in ("l_wrist", "r_wrist")},
    }
    standard = np.stack([out[n] for n in STANDARD_JOINTS], axis=1)
    return KeraalJoints(standard=standard, centres=centres, fps=targets.fps)


def read_keraal(path: str | os.PathLike, fps: float = KERAAL_FPS) -> KeraalJoints:
    """Read a KERAAL Vicon target table and estimate its standard joints."""
    return keraal_standard_joints(parse_keraal(path, fps=fps))
