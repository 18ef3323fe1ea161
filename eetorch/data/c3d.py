"""C3D marker captures (HDM05's Plug-in-Gait-like marker set): markers and joint centres.

:func:`read_markers` reads any C3D file through ``ezc3d`` (``pip install ezc3d``, the
maintained reader; imported when called): labels with a ``Subject:`` prefix are kept without
it, unlabelled markers (``*0``, ``*1`` ..., the copies HDM05's files carry) are dropped,
positions are metres (``POINT:UNITS``: ``mm``, ``cm`` or ``m``), NaN where a marker is
missing (a negative residual, or exactly at the origin). The lab's axes are kept (HDM05:
``Z`` up, as eetorch's world).

:func:`marker_standard_joints` estimates the ten standard joints from the full-body marker
set HDM05 uses (the 41 markers ``LFHD RFHD LBHD RBHD C7 T10 CLAV STRN RBAC``, per side
``SHO UPA ELB FRM WRA WRB FIN FWT BWT THI KNE SHN ANK HEE TOE MT5``):

- wrists: the midpoint of the wrist-bar markers ``WRA`` and ``WRB`` (radial and ulnar
  styloids): close to the joint centre (a few mm);
- elbows: the ``ELB`` marker (on the lateral epicondyle, on the flexion axis): about 4 cm
  lateral of the joint's centre (half the elbow's width). Along the flexion axis, so the
  elbow angle barely changes (under 2 %);
- shoulders (gleno-humeral centres): the point fixed in the thorax's frame (origin between
  ``CLAV`` and ``C7``, up from ``STRN``/``T10`` to them, forward from ``C7`` to ``CLAV``)
  from which ``UPA`` and ``ELB`` keep their distances (a sphere fit with a common centre,
  over the frames of the clip: a functional estimate, good where the arms move, which HDM05's
  arm scene does; the shoulder girdle's own rise when the arms go overhead is its error);
- pelvis: the midpoint of the hip joint centres placed from the front waist markers
  (``FWT``, at the anterior superior iliac spines) by Bell, Pedersen and Brand (J. Biomech.
  23(6), 1990): 30 % of the inter-ASIS distance below and 19 % behind the midpoint of the
  ``FWT`` markers (and 36 % to each side), in the pelvis frame (left from ``RFWT`` to
  ``LFWT``, forward from the ``BWT`` markers' midpoint to the ``FWT`` markers');
- thorax: the midpoint of ``CLAV`` and ``C7`` (the top of the spine at the jugular notch);
- head: the mean of the four head markers (``LFHD RFHD LBHD RBHD``, a head band at the
  temples: about the centre of the head);
- neck (base of the skull): two thirds of the way from the thorax to the head, as for KERAAL
  (:data:`eetorch.data.keraal.NECK_FRACTION`, the CMU skeletons' proportion).

How well, measured on ``HDM_bd_05-01_01_120.c3d`` (docs/data.md): the shoulder sphere fits
leave 6.5-8 mm RMS (radial residual, both markers); the estimated upper arms (shoulder to
``ELB``) keep their length to 6-7 mm and the forearms (``ELB`` to the wrist) to 8-11 mm
(standard deviation over the clip's 5920 frames; the forearm's from ``ELB`` lying off the
forearm's axis of pronation). The shoulder centres lie 6-7 cm below the ``SHO`` markers,
as a gleno-humeral centre should, but fitted on parts of the clip alone (the T-pose, the
one-arm movements, the overhead ones) they move by up to 5 cm: the shoulder girdle moves,
so no point is fixed in the thorax. No reference joint centres come with HDM05; these are
consistency checks, not errors. The thorax, neck and head are rules of thumb (2-5 cm).

Letters: ``T`` frames, ``M`` markers.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from eetorch.data.keraal import NECK_FRACTION
from eetorch.data.sequence import STANDARD_JOINTS
from eetorch.errors import InputError

__all__ = [
    "BELL_HIP",
    "HDM05_MARKERS",
    "C3DFormatError",
    "MarkerJoints",
    "Markers",
    "marker_standard_joints",
    "read_c3d_joints",
    "read_markers",
    "sphere_centre_in_frame",
]

HDM05_MARKERS: tuple[str, ...] = (
    "LFHD", "RFHD", "LBHD", "RBHD", "C7", "T10", "CLAV", "STRN",
    "LSHO", "LUPA", "LELB", "LWRA", "LWRB", "RSHO", "RUPA", "RELB", "RWRA", "RWRB",
    "LFWT", "RFWT", "LBWT", "RBWT",
)  # fmt: skip
"""The markers :func:`marker_standard_joints` needs."""

BELL_HIP = (0.19, 0.30, 0.36)
"""Hip joint centre from the midpoint of the ASIS markers, fractions of the inter-ASIS
distance: (behind, below, to the side) (Bell, Pedersen and Brand 1990)."""

_UNITS = {"mm": 0.001, "cm": 0.01, "m": 1.0}


class C3DFormatError(InputError):
    """A C3D file that cannot be read or lacks what is needed; the message names the file."""


@dataclass
class Markers:
    """Marker trajectories.

    Attributes:
        labels: ``(M,)`` labels (``Subject:`` prefixes removed).
        positions: ``(T, M, 3)`` metres, lab axes, NaN where missing.
        rate: samples per second.
        path: the file read.
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    rate: float
    path: Path | None = None

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def marker(self, name: str) -> np.ndarray:
        """``(T, 3)`` positions of marker ``name``."""
        try:
            return self.positions[:, self.labels.index(name)]
        except ValueError:
            raise C3DFormatError(f"{self.path}: no marker {name!r}") from None


@dataclass
class MarkerJoints:
    """Standard joints estimated from markers (:func:`marker_standard_joints`).

    Attributes:
        standard: ``(T, 10, 3)`` in :data:`~eetorch.data.sequence.STANDARD_JOINTS` order,
            metres, NaN in frames where a needed marker is missing.
        fps: frame rate.
        quality: measure -> millimetres (the shoulder fits' RMS residuals, the standard
            deviations of the upper arm and forearm lengths).
        hips: ``(T, 2, 3)`` left and right hip joint centres.
    """

    standard: np.ndarray
    fps: float
    quality: dict[str, float] = field(default_factory=dict)
    hips: np.ndarray | None = None


def read_markers(path: str | os.PathLike) -> Markers:
    """Read the labelled markers of a C3D file (see the module docstring).

    Raises:
        C3DFormatError: ezc3d missing, an unreadable file, no points, unknown units, two
            markers of one label.
    """
    p = Path(path)
    try:
        import ezc3d
    except ImportError:
        raise C3DFormatError(f"{p}: reading C3D needs ezc3d (pip install ezc3d)") from None
    if not p.is_file():
        raise C3DFormatError(f"{p}: C3D file not found")
    try:
        c = ezc3d.c3d(str(p))
    except Exception as e:  # ezc3d raises bare RuntimeErrors / IOErrors
        raise C3DFormatError(f"{p}: cannot read as C3D ({str(e).splitlines()[0] if str(e) else type(e).__name__})") from None  # fmt: skip
    try:
        pt = c["parameters"]["POINT"]
        labels = list(pt["LABELS"]["value"])
        rate = float(np.asarray(pt["RATE"]["value"]).ravel()[0])
        units = str(pt["UNITS"]["value"][0]).strip().lower() if "UNITS" in pt else "mm"
    except (KeyError, IndexError):
        raise C3DFormatError(f"{p}: no POINT:LABELS / POINT:RATE parameters") from None
    if units not in _UNITS:
        raise C3DFormatError(f"{p}: POINT:UNITS {units!r} is not one of mm, cm, m")
    if not rate > 0:
        raise C3DFormatError(f"{p}: POINT:RATE must be positive, got {rate}")
    pts = np.asarray(c["data"]["points"], dtype=np.float64)  # (4, M, T)
    if pts.ndim != 3 or pts.shape[1] == 0 or pts.shape[2] == 0:
        raise C3DFormatError(f"{p}: no marker data")
    X = pts[:3].transpose(2, 1, 0) * _UNITS[units]
    X[np.all(X == 0.0, axis=-1)] = np.nan
    keep, names = [], []
    for k, lab in enumerate(labels[: X.shape[1]]):
        name = lab.strip().rsplit(":", 1)[-1]
        if not name or name.startswith("*"):
            continue
        if name in names:
            raise C3DFormatError(f"{p}: two markers labelled {name!r}")
        keep.append(k)
        names.append(name)
    if not keep:
        raise C3DFormatError(f"{p}: no labelled markers")
    return Markers(labels=tuple(names), positions=X[:, keep], rate=rate, path=p)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _frame(origin, up, forward) -> np.ndarray:
    """``(T, 3, 3)`` rotations with columns (left, up, forward) from rough up and forward."""
    u = _unit(up)
    f = _unit(forward - np.sum(forward * u, axis=-1, keepdims=True) * u)
    return np.stack([np.cross(u, f), u, f], axis=-1)


def sphere_centre_in_frame(
    origin: np.ndarray, R: np.ndarray, points: list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The point fixed in a moving frame about which each of ``points`` keeps its distance.

    A linear least-squares sphere fit in the frame's coordinates with one centre and one
    radius per point: ``|q_k - c|^2 = r_k^2`` with ``q_k = R^T (x_k - origin)``.

    Args:
        origin: ``(T, 3)``; R: ``(T, 3, 3)`` frame -> world; points: ``(T, 3)`` each.

    Returns:
        ``(centre, radii, residual)``: the centre ``(T, 3)`` in the world, the radii ``(K,)``
        and the radial residuals ``(T, K)`` (NaN in frames with missing data).
    """
    ok = np.isfinite(origin).all(-1) & np.isfinite(R).all((-1, -2))
    for x in points:
        ok &= np.isfinite(x).all(-1)
    if ok.sum() < 10:
        raise InputError("too few frames with every marker for a sphere fit")
    K = len(points)
    rows, rhs = [], []
    qs = []
    for k, x in enumerate(points):
        q = np.einsum("tji,tj->ti", R[ok], x[ok] - origin[ok])
        qs.append(q)
        e = np.zeros((len(q), K))
        e[:, k] = 1.0
        rows.append(np.concatenate([2.0 * q, e], axis=1))
        rhs.append(np.sum(q * q, axis=1))
    sol, *_ = np.linalg.lstsq(np.concatenate(rows), np.concatenate(rhs), rcond=None)
    c = sol[:3]
    radii = np.sqrt(sol[3:] + c @ c)
    res = np.full((len(origin), K), np.nan)
    for k, q in enumerate(qs):
        res[ok, k] = np.linalg.norm(q - c, axis=1) - radii[k]
    return origin + R @ c, radii, res


def marker_standard_joints(markers: Markers) -> MarkerJoints:
    """The ten standard joints from the HDM05 marker set (see the module docstring).

    Raises:
        C3DFormatError: a marker of :data:`HDM05_MARKERS` is not in the file.
    """
    missing = [m for m in HDM05_MARKERS if m not in markers.labels]
    if missing:
        raise C3DFormatError(
            f"{markers.path}: lacks the markers {', '.join(missing)} of the HDM05 marker set"
        )
    m = markers.marker
    top = 0.5 * (m("CLAV") + m("C7"))
    low = 0.5 * (m("STRN") + m("T10"))
    R = _frame(top, top - low, m("CLAV") - m("C7"))
    quality: dict[str, float] = {}
    out: dict[str, np.ndarray] = {}
    for s in "LR":
        side = s.lower()
        centre, _, res = sphere_centre_in_frame(top, R, [m(f"{s}UPA"), m(f"{s}ELB")])
        out[f"{side}_shoulder"] = centre
        out[f"{side}_elbow"] = m(f"{s}ELB")
        out[f"{side}_wrist"] = 0.5 * (m(f"{s}WRA") + m(f"{s}WRB"))
        quality[f"{side}_shoulder_fit_rms"] = float(1000 * np.sqrt(np.nanmean(res**2)))
        upper = np.linalg.norm(out[f"{side}_elbow"] - centre, axis=1)
        fore = np.linalg.norm(out[f"{side}_wrist"] - out[f"{side}_elbow"], axis=1)
        quality[f"{side}_upper_arm_std"] = float(1000 * np.nanstd(upper))
        quality[f"{side}_forearm_std"] = float(1000 * np.nanstd(fore))
    # pelvis: Bell et al.'s hip centres from the ASIS (front waist) markers
    lasi, rasi = m("LFWT"), m("RFWT")
    mid_asi = 0.5 * (lasi + rasi)
    mid_psi = 0.5 * (m("LBWT") + m("RBWT"))
    left = _unit(lasi - rasi)
    fwd = _unit((mid_asi - mid_psi) - np.sum((mid_asi - mid_psi) * left, -1, keepdims=True) * left)
    up = np.cross(fwd, left)
    iad = np.linalg.norm(lasi - rasi, axis=1, keepdims=True)
    back, down, side = BELL_HIP
    base = mid_asi - iad * (back * fwd + down * up)
    hips = np.stack([base + iad * side * left, base - iad * side * left], axis=1)
    thorax = top
    head = 0.25 * (m("LFHD") + m("RFHD") + m("LBHD") + m("RBHD"))
    out.update(
        pelvis=base,
        thorax=thorax,
        neck=thorax + NECK_FRACTION * (head - thorax),
        head=head,
    )
    standard = np.stack([out[n] for n in STANDARD_JOINTS], axis=1)
    return MarkerJoints(
        standard=standard,
        fps=markers.rate,
        quality={k: round(v, 1) for k, v in quality.items()},
        hips=hips,
    )


def read_c3d_joints(path: str | os.PathLike) -> MarkerJoints:
    """Read a C3D file of the HDM05 marker set and estimate its standard joints."""
    return marker_standard_joints(read_markers(path))
