"""Clinical joint angles from poses, defined as a goniometer measures them.

Every angle is computed per frame from the ten standard joints of the sequence format
(world frame, metres, ``+z`` up) and, for the two axial rotations that the standard joints
cannot show (the head point lies on the axis of neck rotation, and the standard joints
carry no pelvis line), from the model's joint angles when they are given. Angles are in
degrees; an angle that is not observable in a frame is NaN. The definitions follow the
goniometric conventions of the American Academy of Orthopaedic Surgeons (Greene & Heckman,
*The Clinical Measurement of Joint Motion*, AAOS 1994; Norkin & White, *Measurement of
Joint Motion*, 5th ed. 2016) and, for the segment frames and the shoulder's globe
coordinates, the ISB recommendations (Wu et al., *J. Biomech.* 38:981-992, 2005). The full
table with each definition is in ``docs/exercise.md``.

Trunk frame ``(x forward, y left, z up)``, per frame: ``z`` is the unit vector from the
pelvis to the thorax (the ISB thorax's longitudinal axis, approximated by the
pelvis-thorax chord), ``y`` the shoulder line (right to left shoulder) made orthogonal to
``z``, ``x = y x z``. The horizontal heading (used by the trunk's angles against gravity)
is ``y`` projected onto the world's horizontal plane.

Shapes: ``T`` frames, ``D`` joint angles of the model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from eetorch.joints import STANDARD_JOINTS

SIDES: tuple[str, str] = ("l", "r")

ANGLE_NAMES: tuple[str, ...] = (
    "l_shoulder_flexion",
    "r_shoulder_flexion",
    "l_shoulder_abduction",
    "r_shoulder_abduction",
    "l_shoulder_rotation",
    "r_shoulder_rotation",
    "l_shoulder_elevation",
    "r_shoulder_elevation",
    "l_shoulder_plane",
    "r_shoulder_plane",
    "l_elbow_flexion",
    "r_elbow_flexion",
    "trunk_flexion",
    "trunk_lateral_flexion",
    "trunk_rotation",
    "neck_flexion",
    "neck_lateral_flexion",
    "neck_rotation",
)
"""Every clinical angle :func:`clinical_angles` returns, in this order (columns of angles.csv)."""

ANGLE_INFO: dict[str, str] = {
    "shoulder_flexion": "+ flexion / - extension: humerus against the trunk axis, in the sagittal plane",
    "shoulder_abduction": "+ abduction / - adduction: humerus against the trunk axis, in the frontal plane",
    "shoulder_rotation": "+ internal / - external: forearm about the humerus (elbow bent >= 20 deg)",
    "shoulder_elevation": "ISB thoraco-humeral elevation: humerus against the downward trunk axis",
    "shoulder_plane": "ISB plane of elevation: 0 frontal (abduction), +90 forward (flexion)",
    "elbow_flexion": "0 straight, + flexion: forearm against the humerus",
    "trunk_flexion": "+ forward / - backward: trunk axis against the vertical, sagittal plane",
    "trunk_lateral_flexion": "+ to the left / - to the right: trunk axis against the vertical",
    "trunk_rotation": "+ to the left / - to the right: thorax against the pelvis",
    "neck_flexion": "+ forward / - backward: head segment against the trunk axis",
    "neck_lateral_flexion": "+ to the left / - to the right: head segment against the trunk axis",
    "neck_rotation": "+ to the left / - to the right: head against the thorax (model angles only)",
}
"""What each angle measures (without its side prefix), for tables and plots."""

BODY_MEASURES: tuple[str, ...] = ("pelvis_height",)
"""The whole-body measures :func:`body_measures` returns (centimetres; exercises counted on them,
e.g. the sit-to-stand, carry them like an angle)."""

MEASURE_INFO: dict[str, str] = {
    "pelvis_height": "cm: the pelvis (between the hip joints) above the floor (world z = 0)",
}
"""What each body measure measures, for tables and plots."""

LEG_ANGLES: tuple[str, ...] = ("l_hip_flexion", "r_hip_flexion")
"""The legs' angles :func:`hip_flexion` returns. The standard joints have no legs: these come
from points a detector or a capture gives beside them (:data:`LEG_POINTS`)."""

LEG_INFO: dict[str, str] = {
    "hip_flexion": "0 standing, + raised: the thigh (hip to knee) against the downward trunk "
    "axis (shoulders' centre to hips' centre); flexion and abduction together",
}
"""What each leg angle measures (without its side prefix), for tables and plots."""

LEG_POINTS: tuple[str, ...] = ("l_shoulder", "r_shoulder", "l_hip", "r_hip", "l_knee", "r_knee")
"""The points :func:`hip_flexion` reads, in this order (any frame: the angle is invariant to
rotation, translation and scale)."""

MIN_PLANE_FRACTION = 0.5
"""A planar shoulder angle is reported where the humerus's projection onto its plane is at
least this fraction of its length (0.5: the arm within 60 degrees of that plane)."""

MIN_ROTATION_ELBOW_DEG = 20.0
"""Shoulder rotation needs a bent elbow (the forearm shows the humerus's axial rotation)."""

_J = {n: i for i, n in enumerate(STANDARD_JOINTS)}


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt(np.add.reduce(v * v, axis=-1, keepdims=True))  # np.linalg.norm's own sum
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / n


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products of ``(..., 3)`` vectors: the operations of ``np.cross`` without its
    per-call overhead (the live loop calls these for one frame at a time)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _deg(rad: np.ndarray) -> np.ndarray:
    return np.degrees(rad)


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError(f"side must be 'l' or 'r', got {side!r}")
    return side


def trunk_frame(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The trunk frame's axes ``(x forward, y left, z up)``, each ``(T, 3)`` world frame.

    Args:
        joints: standard joints ``(T, 10, 3)``.
    """
    z = _unit(joints[:, _J["thorax"]] - joints[:, _J["pelvis"]])
    lat = joints[:, _J["l_shoulder"]] - joints[:, _J["r_shoulder"]]
    y = _unit(lat - _dot(lat, z)[:, None] * z)
    x = _cross(y, z)
    return x, y, z


def _horizontal_heading(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Horizontal forward and left unit vectors ``(T, 3)`` from the shoulder line."""
    lat = joints[:, _J["l_shoulder"]] - joints[:, _J["r_shoulder"]]
    lat = lat * np.array([1.0, 1.0, 0.0])
    left = _unit(lat)
    fwd = _cross(left, np.broadcast_to([0.0, 0.0, 1.0], left.shape))
    return fwd, left


def shoulder_angles(joints: np.ndarray, side: str) -> dict[str, np.ndarray]:
    """Flexion, abduction, rotation, elevation and plane of elevation of one shoulder ``(T,)``.

    The humerus ``h`` (shoulder to elbow) is expressed in the trunk frame with its lateral
    component ``h_y'`` pointing outwards on either side. Flexion is ``atan2(h_x, -h_z)``
    (the humerus's projection onto the sagittal plane against the downward trunk axis,
    AAOS), abduction ``atan2(h_y', -h_z)`` (frontal plane), both in ``(-90, 270]``: an arm
    raised past the vertical reads over 180 (195 a little across overhead), never as the
    wrapped -165, which would make a repetition's range 300 degrees. Each is NaN where the
    projection is shorter than :data:`MIN_PLANE_FRACTION` of the humerus, and, above
    shoulder height, where the arm is nearer to the other plane (no goniometer reading
    exists there). Elevation ``acos(-h_z)`` (:func:`shoulder_elevation`) and plane of
    elevation ``atan2(h_x, h_y')`` are the ISB globe coordinates (Wu et al. 2005,
    thorax-humerus Y-X-Y); elbow flexion is :func:`elbow_flexion`.

    Rotation (+ internal, - external) is the angle about ``h`` from a reference direction
    to the forearm: the trunk's forward axis carried from the hanging arm to ``h`` by the
    shortest rotation. With the arm at the side this is the AAOS measurement with the
    elbow bent 90 (0 = forearm pointing forward); with the arm abducted 90 it is the
    measurement in abduction (0 = forearm forward, -90 = forearm pointing up). NaN where
    the elbow is bent less than :data:`MIN_ROTATION_ELBOW_DEG` or the arm points
    within 18 degrees of straight up.

    Args:
        joints: standard joints ``(T, 10, 3)``.
        side: ``"l"`` or ``"r"``.
    """
    s = 1.0 if _side(side) == "l" else -1.0
    x, y, z = trunk_frame(joints)
    sh, el, wr = (joints[:, _J[f"{side}_{n}"]] for n in ("shoulder", "elbow", "wrist"))
    h = _unit(el - sh)
    f = _unit(wr - el)
    hx, hy, hz = _dot(h, x), s * _dot(h, y), _dot(h, z)
    flex = _deg(np.arctan2(hx, -hz))
    abd = _deg(np.arctan2(hy, -hz))
    flex = np.where(flex <= -90.0, flex + 360.0, flex)  # past the vertical: over 180, not wrapped
    abd = np.where(abd <= -90.0, abd + 360.0, abd)
    sag = np.hypot(hx, hz)
    fro = np.hypot(hy, hz)
    flex = np.where(
        (sag >= MIN_PLANE_FRACTION) & ((hz <= 0) | (np.abs(hx) >= np.abs(hy))), flex, np.nan
    )
    abd = np.where(
        (fro >= MIN_PLANE_FRACTION) & ((hz <= 0) | (np.abs(hy) >= np.abs(hx))), abd, np.nan
    )
    elev = shoulder_elevation(joints, side)
    plane = _deg(np.arctan2(hx, hy))
    plane = np.where(elev >= 10.0, plane, np.nan)  # undefined with the arm hanging
    # rotation: reference r = x transported from -z to h by the shortest rotation
    with np.errstate(invalid="ignore", divide="ignore"):
        r = x - (hx / (1.0 - hz))[:, None] * (h - z)
    r = _unit(r - _dot(r, h)[:, None] * h)
    e = _unit(f - _dot(f, h)[:, None] * h)
    elbow = elbow_flexion(joints, side)
    rot = s * _deg(np.arctan2(_dot(_cross(r, e), h), _dot(r, e)))
    ok = (elbow >= MIN_ROTATION_ELBOW_DEG) & (1.0 - hz >= 0.05)
    rot = np.where(ok, rot, np.nan)
    return {
        "shoulder_flexion": flex,
        "shoulder_abduction": abd,
        "shoulder_rotation": rot,
        "shoulder_elevation": elev,
        "shoulder_plane": plane,
        "elbow_flexion": elbow,
    }


def _angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The angle in degrees ``(T,)`` between vectors ``a`` and ``b`` ``(T, 3)``; NaN where
    either is zero or not finite."""
    return _deg(np.arccos(np.clip(_dot(_unit(a), _unit(b)), -1.0, 1.0)))


def elbow_flexion(joints: np.ndarray, side: str) -> np.ndarray:
    """Elbow flexion ``(T,)``: 0 straight, the angle between humerus and forearm (AAOS).

    The angle between the upper arm (elbow minus shoulder) and the forearm (wrist minus
    elbow), 0..180 degrees. :func:`shoulder_angles` and the tracking metrics
    (:func:`eetorch.metrics.angle_errors_per_frame`) use this definition.

    Args:
        joints: standard joints ``(T, 10, 3)``.
        side: ``"l"`` or ``"r"``.
    """
    sh, el, wr = (joints[:, _J[f"{_side(side)}_{n}"]] for n in ("shoulder", "elbow", "wrist"))
    return _angle_between(el - sh, wr - el)


def shoulder_elevation(joints: np.ndarray, side: str) -> np.ndarray:
    """ISB thoraco-humeral elevation ``(T,)``: the humerus against the downward trunk axis.

    The angle between the upper arm (elbow minus shoulder) and the trunk's downward axis
    (pelvis minus thorax, the ISB thorax's longitudinal axis approximated by the
    pelvis-thorax chord), 0..180 degrees: 0 with the arm hanging along the trunk, 90 held
    out in any direction, 180 straight up along the trunk. This is the second angle of the
    ISB thorax-humerus Y-X-Y decomposition (Wu et al. 2005), ``acos(-h_z)`` in the trunk
    frame; :func:`shoulder_angles` and the tracking metrics use this definition.

    Args:
        joints: standard joints ``(T, 10, 3)``.
        side: ``"l"`` or ``"r"``.
    """
    sh, el = (joints[:, _J[f"{_side(side)}_{n}"]] for n in ("shoulder", "elbow"))
    return _angle_between(el - sh, joints[:, _J["pelvis"]] - joints[:, _J["thorax"]])


def trunk_inclination(joints: np.ndarray) -> np.ndarray:
    """Trunk inclination ``(T,)``: the trunk axis against the world's vertical, any direction.

    The angle between the trunk axis (thorax minus pelvis) and the world's ``+z``, 0..180
    degrees: 0 upright, 90 lying. Unlike ``trunk_flexion`` and ``trunk_lateral_flexion`` of
    :func:`clinical_angles` (the same axis read in the body's sagittal and frontal planes),
    it does not depend on the shoulder line. The tracking metrics use this definition.

    Args:
        joints: standard joints ``(T, 10, 3)``, world frame, ``+z`` up.
    """
    u = joints[:, _J["thorax"]] - joints[:, _J["pelvis"]]
    return _angle_between(u, np.broadcast_to([0.0, 0.0, 1.0], u.shape))


def _model_sum(
    theta: np.ndarray | None, dof_names: Sequence[str] | None, names: Sequence[str]
) -> np.ndarray | None:
    if theta is None or dof_names is None:
        return None
    idx = [i for i, n in enumerate(dof_names) if n in names]
    if not idx:
        return None
    return _deg(theta[:, idx].sum(axis=1))


def spine_dofs(dof_names: Sequence[str], axis: str) -> list[str]:
    """The model's spine joint names for one axis (``flexion``, ``lateral``, ``rotation``)."""
    return [n for n in dof_names if n.startswith("spine_") and n.endswith(f"_{axis}")]


def clinical_angles(
    joints: np.ndarray,
    theta: np.ndarray | None = None,
    dof_names: Sequence[str] | None = None,
    heading0: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """All clinical angles of :data:`ANGLE_NAMES`, each ``(T,)`` degrees (NaN: not observable).

    Trunk flexion and lateral flexion are the trunk axis (pelvis to thorax) against the
    world's vertical in the body's sagittal and frontal planes (an inclinometer on the
    spine, AAOS); neck flexion and lateral flexion are the head segment (neck to head)
    against the trunk axis in the trunk's sagittal and frontal planes. Trunk rotation (the
    thorax against the pelvis) and neck rotation (the head against the thorax) are the sums
    of the model's spine, resp. neck and head, rotation angles when ``theta`` is given.
    Without it, trunk rotation is the horizontal heading of the shoulder line against its
    heading in the first frame (``heading0``; the subject starts facing the camera in the
    known initial pose and the pelvis is assumed not to turn) and neck rotation is NaN.

    Args:
        joints: standard joints ``(T, 10, 3)``, world frame, ``+z`` up.
        theta: the model's joint angles ``(T, D)`` in radians, or ``None``.
        dof_names: their names ``(D,)``.
        heading0: the reference left vector ``(3,)`` of the trunk rotation without
            ``theta`` (default: the first finite frame's).

    Returns:
        ``{name: (T,)}`` in the order of :data:`ANGLE_NAMES`.

    Example:
        >>> a = clinical_angles(joints)
        >>> a["l_elbow_flexion"].shape
        (T,)
    """
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(STANDARD_JOINTS), 3):
        raise ValueError(f"joints must be (T, {len(STANDARD_JOINTS)}, 3), got {joints.shape}")
    if theta is not None:
        theta = np.asarray(theta, dtype=np.float64)
        if theta.ndim != 2 or theta.shape[0] != joints.shape[0]:
            raise ValueError(f"theta must be (T={joints.shape[0]}, D), got {theta.shape}")
        if dof_names is None or len(dof_names) != theta.shape[1]:
            raise ValueError("theta needs dof_names of the same length D")
    out: dict[str, np.ndarray] = {}
    per_side = {s: shoulder_angles(joints, s) for s in SIDES}
    for key in ("shoulder_flexion", "shoulder_abduction", "shoulder_rotation"):
        for s in SIDES:
            out[f"{s}_{key}"] = per_side[s][key]
    for key in ("shoulder_elevation", "shoulder_plane", "elbow_flexion"):
        for s in SIDES:
            out[f"{s}_{key}"] = per_side[s][key]

    up = np.array([0.0, 0.0, 1.0])
    fwd_h, left_h = _horizontal_heading(joints)
    u = _unit(joints[:, _J["thorax"]] - joints[:, _J["pelvis"]])
    out["trunk_flexion"] = _deg(np.arctan2(_dot(u, fwd_h), u @ up))
    out["trunk_lateral_flexion"] = _deg(np.arctan2(_dot(u, left_h), u @ up))
    rot = None
    if theta is not None:
        rot = _model_sum(theta, dof_names, spine_dofs(dof_names, "rotation"))
    if rot is None:
        if heading0 is None:
            ok = np.flatnonzero(np.isfinite(left_h).all(axis=1))
            heading0 = left_h[ok[0]] if ok.size else np.array([0.0, 1.0, 0.0])
        h0 = np.asarray(heading0, dtype=np.float64)
        a = np.arctan2(left_h[:, 1], left_h[:, 0]) - np.arctan2(h0[1], h0[0])
        rot = _deg(np.angle(np.exp(1j * a)))
    out["trunk_rotation"] = rot

    x, y, z = trunk_frame(joints)
    n = _unit(joints[:, _J["head"]] - joints[:, _J["neck"]])
    out["neck_flexion"] = _deg(np.arctan2(_dot(n, x), _dot(n, z)))
    out["neck_lateral_flexion"] = _deg(np.arctan2(_dot(n, y), _dot(n, z)))
    neck_rot = None
    if theta is not None:
        neck_rot = _model_sum(theta, dof_names, ("neck_rotation", "head_rotation"))
    out["neck_rotation"] = neck_rot if neck_rot is not None else np.full(joints.shape[0], np.nan)
    return {k: out[k] for k in ANGLE_NAMES}


def pelvis_height(joints: np.ndarray) -> np.ndarray:
    """``(T,)`` the pelvis joint's height above the floor in centimetres: ``100 z`` of the
    standard joints ``(T, 10, 3)`` (world frame, metres, floor at ``z = 0``, ``+z`` up; NaN where
    the pelvis is)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(STANDARD_JOINTS), 3):
        raise ValueError(f"joints must be (T, {len(STANDARD_JOINTS)}, 3), got {joints.shape}")
    return 100.0 * joints[:, _J["pelvis"], 2]


def body_measures(joints: np.ndarray) -> dict[str, np.ndarray]:
    """Every measure of :data:`BODY_MEASURES`, each ``(T,)``, of standard joints ``(T, 10, 3)``."""
    return {"pelvis_height": pelvis_height(joints)}


def hip_flexion(points: np.ndarray, seen: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Each hip's flexion (degrees, ``(T,)``): the thigh against the downward trunk axis.

    The trunk's downward axis runs from the shoulders' centre to the hips' centre, the thigh
    from the hip to the knee; the angle between them is 0 standing and 90 with the thigh at a
    right angle to an upright trunk. It needs no vertical and no camera, so a detector's own
    3-D points (any frame, any scale) give it. Unsigned: a thigh raised sideways reads too.

    Args:
        points: ``(T, 6, 3)`` in :data:`LEG_POINTS` order.
        seen: ``(T, 6)`` bool, where each point was seen; an angle is NaN where any of its
            four points (both shoulders, both hips for the axis; its own hip and knee) was not.

    Returns:
        ``{"l_hip_flexion", "r_hip_flexion"}`` (:data:`LEG_ANGLES`).
    """
    X, i = _leg_array(points, 3, "points")
    down = _leg_axis(X, i)
    return _per_leg(
        lambda s: _angle_between(X[:, i[f"{s}_knee"]] - X[:, i[f"{s}_hip"]], down), seen, i
    )


THIGH_PERCENTILE = 90.0
"""The percentile of a session's thigh-to-trunk length ratio in the image taken as the thigh's
full length (:func:`hip_flexion_image`): the standing frames, where the thigh lies in the
picture's plane."""


def thigh_ratios(pixels: np.ndarray, seen: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Each thigh's length in the image over the trunk's (shoulders' centre to hips' centre),
    ``{"l", "r"}`` ``(T,)``, NaN where a point was not seen (:func:`hip_flexion_image`)."""
    X, i = _leg_array(pixels, 2, "pixels")
    trunk = np.linalg.norm(_leg_axis(X, i), axis=-1)
    out = {}
    for s in SIDES:
        with np.errstate(invalid="ignore", divide="ignore"):
            r = np.linalg.norm(X[:, i[f"{s}_knee"]] - X[:, i[f"{s}_hip"]], axis=-1) / trunk
        out[s] = r if seen is None else np.where(_leg_seen(seen, i, s), r, np.nan)
    return out


def _leg_axis(X: np.ndarray, i: dict[str, int]) -> np.ndarray:
    """The trunk's downward axis (shoulders' centre to hips' centre) of leg points, unnormalised."""
    hips = 0.5 * (X[:, i["l_hip"]] + X[:, i["r_hip"]])
    return hips - 0.5 * (X[:, i["l_shoulder"]] + X[:, i["r_shoulder"]])


def _leg_seen(seen: np.ndarray, i: dict[str, int], s: str) -> np.ndarray:
    need = [i[n] for n in ("l_shoulder", "r_shoulder", "l_hip", "r_hip", f"{s}_hip", f"{s}_knee")]
    return np.asarray(seen, dtype=bool)[:, need].all(axis=1)


def hip_flexion_image(
    pixels: np.ndarray,
    seen: np.ndarray | None = None,
    ratios: Mapping[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """Each hip's flexion (degrees, ``(T,)``) from the 2-D image alone: the thigh's
    foreshortening along the trunk's axis in the picture.

    A detector's 2-D knees are far more reliable than its depth; a thigh raised by ``a``
    towards (or across) the camera shows ``cos a`` of its length along the trunk's axis. With
    the thigh's full length ``r`` trunk lengths (``ratios``, default the session's
    :data:`THIGH_PERCENTILE` percentile of :func:`thigh_ratios`: its standing frames), per
    frame ``a = arccos((v . u) / (r |t|))``, ``v`` the thigh (hip to knee), ``t`` the trunk's
    downward axis (shoulders' centre to hips' centre), ``u = t / |t|``: scale-free (the
    subject's distance may change), 0 standing, 90 with the thigh along the view or level,
    above 90 with the knee above the hip. It assumes the trunk in the picture's plane (a
    person facing the camera or turned up to about 45 degrees).

    Args:
        pixels: ``(T, 6, 2)`` in :data:`LEG_POINTS` order, image pixels.
        seen: ``(T, 6)`` bool, where each point was seen (NaN elsewhere).
        ratios: ``{"l", "r"}`` the thighs' full lengths in trunk lengths (a live session's, so
            far), or ``None`` (the session's own).

    Returns:
        ``{"l_hip_flexion", "r_hip_flexion"}`` (:data:`LEG_ANGLES`).
    """
    X, i = _leg_array(pixels, 2, "pixels")
    t = _leg_axis(X, i)
    n = np.linalg.norm(t, axis=-1)
    if ratios is None:
        rs = thigh_ratios(X, seen)
        ratios = {s: _percentile(rs[s]) for s in SIDES}

    def flexion(s: str) -> np.ndarray:
        v = X[:, i[f"{s}_knee"]] - X[:, i[f"{s}_hip"]]
        with np.errstate(invalid="ignore", divide="ignore"):
            c = (v * t).sum(-1) / (n * n * float(ratios[s]))
        return _deg(np.arccos(np.clip(c, -1.0, 1.0)))

    return _per_leg(flexion, seen, i)


def thigh_lengths(
    rays: np.ndarray, joints_camera: np.ndarray, seen: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Each thigh's length across its knee's ray (metres, ``{"l", "r"}`` ``(T,)``): the ray's
    distance from the hip on its own ray at the pelvis's depth, the whole thigh where it lies
    across the view and less elsewhere (:func:`hip_flexion_rays` takes a high percentile of
    it); NaN where a point was not seen. Arguments as :func:`hip_flexion_rays`'."""
    X, i = _leg_array(rays, 2, "rays")
    out = {}
    for s in SIDES:
        hip, u = _hip_and_knee_ray(X, i, joints_camera, s)
        along = _dot(hip, u)
        across = np.sqrt(np.maximum(_dot(hip, hip) - along**2, 0.0))
        out[s] = across if seen is None else np.where(_leg_seen(seen, i, s), across, np.nan)
    return out


def _hip_and_knee_ray(
    X: np.ndarray, i: dict[str, int], joints_camera: np.ndarray, s: str
) -> tuple[np.ndarray, np.ndarray]:
    """The hip of side ``s`` on its ray at the pelvis's depth ``(T, 3)`` and its knee's unit
    ray ``(T, 3)``, in the camera's frame."""
    Jc = np.asarray(joints_camera, dtype=np.float64)
    if Jc.shape != (X.shape[0], len(STANDARD_JOINTS), 3):
        raise ValueError(
            f"joints_camera must be {(X.shape[0], len(STANDARD_JOINTS), 3)}, got {Jc.shape}"
        )
    ray = np.concatenate([X, np.ones(X.shape[:2] + (1,))], axis=-1)  # (T, 6, 3), z = 1
    hip = ray[:, i[f"{s}_hip"]] * Jc[:, _J["pelvis"], 2:3]
    return hip, _unit(ray[:, i[f"{s}_knee"]])


def hip_flexion_rays(
    rays: np.ndarray,
    joints_camera: np.ndarray,
    guide: np.ndarray,
    seen: np.ndarray | None = None,
    lengths: Mapping[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """Each hip's flexion (degrees, ``(T,)``) from the knee's ray and the thigh's length: the
    2-D knee placed in 3-D where a calibrated camera sees it.

    The hip lies on its own ray at the tracked pelvis's depth; the knee lies on its ray at the
    thigh's length ``L`` from the hip: two points (a sphere met by a line), the thigh raised
    towards the camera and the thigh the same angle on the other side of the ray's
    perpendicular, which the image cannot tell apart. The detector's own 3-D (``guide``,
    however poor its depth) picks between the two: the one whose signed flexion (forward +)
    is nearer the guide's. Where the ray passes farther than ``L`` from the hip (a 2-D knee
    farther out than the thigh reaches) the knee is the ray's nearest point. The angle is
    then :func:`hip_flexion`'s, the thigh against the tracked trunk's downward axis
    (shoulders' centre to the pelvis), in 3-D: unlike :func:`hip_flexion_image` it reads the
    camera's own tilt and perspective right (a camera above the hips sees a thigh raised
    level point down in the picture, which the image reading takes for a lower knee).

    Args:
        rays: ``(T, 6, 2)`` the :data:`LEG_POINTS`' normalised, undistorted image coordinates
            (``x / z, y / z`` in the camera's frame).
        joints_camera: ``(T, 10, 3)`` the tracked standard joints in the camera's frame
            (``x`` right, ``y`` down, ``z`` along the optical axis; metres): the pelvis's
            depth places the hips, the pelvis and shoulders give the trunk's axes.
        guide: ``(T, 6, 3)`` the detector's own 3-D points (any frame, any scale).
        seen: ``(T, 6)`` bool, where each point was seen (NaN elsewhere).
        lengths: ``{"l", "r"}`` each thigh's length (metres; a live session's so far), or
            ``None``: the session's :data:`THIGH_PERCENTILE` percentile of
            :func:`thigh_lengths`.

    Returns:
        ``{"l_hip_flexion", "r_hip_flexion"}`` (:data:`LEG_ANGLES`).
    """
    X, i = _leg_array(rays, 2, "rays")
    Jc = np.asarray(joints_camera, dtype=np.float64)
    G, _ = _leg_array(guide, 3, "guide")
    if G.shape[0] != X.shape[0]:
        raise ValueError(f"guide must have {X.shape[0]} frames, got {G.shape[0]}")
    if lengths is None:
        lengths = {k: _percentile(v) for k, v in thigh_lengths(X, Jc, seen).items()}
    down = _unit(Jc[:, _J["pelvis"]] - 0.5 * (Jc[:, _J["l_shoulder"]] + Jc[:, _J["r_shoulder"]]))
    fwd = _unit(_cross(Jc[:, _J["l_shoulder"]] - Jc[:, _J["r_shoulder"]], -down))
    g_down = _leg_axis(G, i)
    g_fwd = _unit(_cross(G[:, i["l_shoulder"]] - G[:, i["r_shoulder"]], -g_down))
    g_down = _unit(g_down)

    def signed(v: np.ndarray, f: np.ndarray, d: np.ndarray) -> np.ndarray:
        return _deg(np.arctan2(_dot(v, f), _dot(v, d)))

    def flexion(s: str) -> np.ndarray:
        hip, u = _hip_and_knee_ray(X, i, Jc, s)
        along = _dot(hip, u)
        across = np.sqrt(np.maximum(_dot(hip, hip) - along**2, 0.0))
        L = float(lengths[s])
        half = np.sqrt(np.maximum(L * L - across**2, 0.0))
        near = (along - half)[:, None] * u - hip
        far = (along + half)[:, None] * u - hip
        gv = G[:, i[f"{s}_knee"]] - G[:, i[f"{s}_hip"]]
        g = signed(gv, g_fwd, g_down)
        pick = np.abs(signed(near, fwd, down) - g) <= np.abs(signed(far, fwd, down) - g)
        return _angle_between(np.where(pick[:, None], near, far), down)

    return _per_leg(flexion, seen, i)


def _leg_array(x: np.ndarray, dims: int, what: str) -> tuple[np.ndarray, dict[str, int]]:
    """``x`` as float64 ``(T, 6, dims)`` (refused otherwise) and the index of each point."""
    X = np.asarray(x, dtype=np.float64)
    if X.ndim != 3 or X.shape[1:] != (len(LEG_POINTS), dims):
        raise ValueError(f"{what} must be (T, {len(LEG_POINTS)}, {dims}), got {X.shape}")
    return X, {n: k for k, n in enumerate(LEG_POINTS)}


def _per_leg(angle, seen: np.ndarray | None, i: dict[str, int]) -> dict[str, np.ndarray]:
    """``{"l_hip_flexion", "r_hip_flexion"}`` of ``angle(side) -> (T,)``, NaN where its points
    were not seen."""
    out = {}
    for s in SIDES:
        a = angle(s)
        out[f"{s}_hip_flexion"] = a if seen is None else np.where(_leg_seen(seen, i, s), a, np.nan)
    return out


def _percentile(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(np.percentile(x, THIGH_PERCENTILE)) if x.size else float("nan")


def angles_table(angles: Mapping[str, np.ndarray]) -> np.ndarray:
    """The angles as one array ``(T, len(ANGLE_NAMES))`` in :data:`ANGLE_NAMES` order."""
    return np.stack([np.asarray(angles[k], dtype=np.float64) for k in ANGLE_NAMES], axis=1)


__all__ = [
    "ANGLE_INFO",
    "ANGLE_NAMES",
    "BODY_MEASURES",
    "LEG_ANGLES",
    "LEG_INFO",
    "LEG_POINTS",
    "MEASURE_INFO",
    "MIN_PLANE_FRACTION",
    "MIN_ROTATION_ELBOW_DEG",
    "THIGH_PERCENTILE",
    "angles_table",
    "body_measures",
    "clinical_angles",
    "elbow_flexion",
    "hip_flexion",
    "hip_flexion_image",
    "hip_flexion_rays",
    "pelvis_height",
    "shoulder_angles",
    "shoulder_elevation",
    "spine_dofs",
    "thigh_lengths",
    "thigh_ratios",
    "trunk_frame",
    "trunk_inclination",
]
