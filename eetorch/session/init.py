"""Initialisation without a known start pose: where the subject stands in the first frame.

A user's video has no ``initial_pose``: the subject is assumed to start standing on the floor
in a stated posture (:mod:`eetorch.body.anthropometry`), and this module finds where.

Scene assumption (:func:`scene_camera`): world frame z-up in metres, floor ``z = 0``; the
camera's optical centre at ``(0, 0, camera_height)``, its optical axis along world ``+y``
tilted by ``pitch`` (positive looks up), no roll; world ``x`` is the camera's right. Without a
calibration file the intrinsics come from a horizontal field of view
(:func:`intrinsics_from_hfov`: principal point at the image centre, square pixels, no
distortion).

Two methods:

- **silhouette** (postures ``neutral`` and ``tpose``): the foreground mask of frame 0 (the
  likelihood's background subtraction, :func:`eetorch.features.compute_features`, against an
  estimated empty scene) against the silhouette of the posture's limbs (the likelihood's
  Gaussian apertures, plus two straight legs from the same table: the model has none), scored
  by :func:`eetorch.likelihood.background_distance` (exact XOR pixel count) for all candidates
  at once. A coarse-to-fine grid search runs over the subject's bearing (the ray through the
  pelvis, starting at the column of the largest foreground blob), ground distance, yaw
  (``+-yaw_range_deg`` about facing the camera: a silhouette does not tell front from back)
  and, when not given, the camera pitch. The appearance model is learnt at the found pose,
  so nothing here may use it.
- **keypoints**: MediaPipe Pose on frame 0 (:mod:`eetorch.detect.mediapipe`, optional extra
  ``[keypoints]``), its metric landmarks placed through the camera at the subject's
  anthropometric bone lengths (:func:`eetorch.detect.mediapipe.world_from_mediapipe`,
  ``scale="bones"``); the camera pitch, when not given, is the one that makes the placed trunk
  (pelvis -> neck) vertical; the body model (anthropometric bones) is then fitted to the placed
  joints by IK, so the posture is the detected one. A single picture does not tell a person
  facing the camera from one seen from the back with left and right exchanged (the same 2-D
  points); the detector decides from appearance, and sometimes reads a person facing it as
  their back. ``facing="camera"`` (the exercise commands: the patient watches the screen)
  turns a start read as facing away to face the camera (:func:`face_the_camera`), said in
  the log; ``"any"`` keeps the detector's reading.

Each result carries its own reprojection error (:class:`Initialisation`) and
:func:`check_plausible` refuses implausible ones with :class:`InitialisationError`.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import cv2
import numpy as np
import torch

from eetorch.body.anthropometry import (
    POSTURES,
    SHOULDER_WIDTH_RANGE,
    bone_lengths,
    leg_points,
    posture_joints,
)
from eetorch.camera import Camera, intrinsics_from_hfov, scene_camera
from eetorch.errors import ConfigError, InputError
from eetorch.joints import LR_SWAP, STANDARD_JOINTS
from eetorch.likelihood import LikelihoodConfig

log = logging.getLogger(__name__)

__all__ = [
    "INIT_METHODS",
    "InitConfig",
    "Initialisation",
    "InitialisationError",
    "FACINGS",
    "check_plausible",
    "face_the_camera",
    "floor_pitch",
    "hips_in_view",
    "initialise",
    "intrinsics_from_hfov",
    "keypoint_init",
    "scene_camera",
    "silhouette_init",
    "standing_straightness",
]

INIT_METHODS: tuple[str, ...] = ("auto", *POSTURES, "keypoints")
PITCH_SOURCES: tuple[str, ...] = ("trunk", "floor")

FACINGS: tuple[str, ...] = ("any", "camera")
"""The keypoint start's facing (:attr:`InitConfig.facing`): the detector's reading, or turned to
face the camera where the detector reads the subject's back."""
"""What the keypoint start reads the camera pitch from (``InitConfig.pitch_from``)."""

EYE_HEIGHT = 0.936
"""Eye height over stature, standing (Drillis and Contini's segment proportions)."""
HEEL_HEIGHT = 0.02
"""MediaPipe's heel landmark above the floor (m): the back of the heel, near the ground."""

_TORSO = ("pelvis", "thorax", "l_shoulder", "r_shoulder", "neck")

# A fitted subject: joints (10, 3) -> (body, theta (1, D), fit result), as build.build_subject.
SubjectFit = Callable[[np.ndarray], tuple[Any, torch.Tensor, Any]]


class InitialisationError(InputError):
    """The subject could not be placed in the first frame (not found, too small, poor fit)."""


@dataclass(frozen=True)
class InitConfig:
    """Settings of the initialisation (``init*`` keys of ``conf/run.yaml``).

    Attributes:
        method: ``auto`` (``keypoints`` where MediaPipe is installed, else ``neutral``) |
            ``neutral`` | ``tpose`` (silhouette search in that posture) | ``keypoints``.
        yaw_range_deg: yaw searched within ``+-`` this about facing the camera.
        pitch_range_deg: ``(low, high)`` camera pitch searched when the pitch is not given.
        max_distance: farthest ground distance searched (m).
        levels: grid refinements after the coarse grid.
        legs: add straight legs to the silhouette (turn off when the legs are hidden).
        min_height_px: refuse a person shorter than this in the image.
        max_error: refuse a fit whose reprojection error exceeds this fraction of the
            person's image height.
        min_iou: refuse a silhouette fit overlapping the foreground less than this.
        proportion_frames: the keypoint start takes the body's proportions from MediaPipe's
            3-D over this many first frames (1: the height's average proportions).
        pitch_frames: the keypoint start's camera pitch (when not given) makes the trunk
            upright in the median over this many first frames, not in frame 0 alone (1).
        pitch_from: what the keypoint start's pitch (when not given) is read from: ``trunk``
            (the placed trunk made upright) or ``floor`` (:func:`floor_pitch`: a standing
            person's heels on the floor and eyes at eye height, which needs the camera's
            true height, ``camera.height``, and its calibration, ``camera.file``: it reads
            angles in pixels; the trunk where no frame shows a standing person's heels and
            eyes, said in the log).
        facing: the keypoint start's facing (:data:`FACINGS`): ``any``, as the detector reads
            it; ``camera``, a start read as facing away turned to face the camera
            (:func:`face_the_camera`; a patient exercising in front of a screen faces it).
        shoulder_width: the keypoint start's shoulder joints apart, as a fraction of the
            height (:func:`eetorch.body.anthropometry.posture_joints`; ``None``: Winter's
            0.259, the breadth across the acromia).
        distance_frames: the keypoint start's distance from the camera is the median over
            this many first frames of each frame's placed pelvis depth, not frame 0's alone
            (1): MediaPipe's first frame of a video is its least settled.
    """

    method: str = "neutral"
    yaw_range_deg: float = 90.0
    pitch_range_deg: tuple[float, float] = (-30.0, 15.0)
    max_distance: float = 12.0
    levels: int = 8
    legs: bool = True
    min_height_px: float = 40.0
    max_error: float = 0.15
    min_iou: float = 0.3
    proportion_frames: int = 1
    pitch_frames: int = 1
    pitch_from: str = "trunk"
    facing: str = "any"
    shoulder_width: float | None = None
    distance_frames: int = 1

    def __post_init__(self) -> None:
        if self.method not in INIT_METHODS:
            raise ConfigError(f"init must be one of {', '.join(INIT_METHODS)}, got {self.method!r}")
        for key in ("proportion_frames", "pitch_frames", "distance_frames"):
            if int(getattr(self, key)) < 1:
                raise ConfigError(
                    f"init_search.{key}={getattr(self, key)} is invalid: must be >= 1"
                )
        if self.pitch_from not in PITCH_SOURCES:
            raise ConfigError(
                f"init_search.pitch_from must be one of {', '.join(PITCH_SOURCES)}, "
                f"got {self.pitch_from!r}"
            )
        if self.facing not in FACINGS:
            raise ConfigError(
                f"init_search.facing must be one of {', '.join(FACINGS)}, got {self.facing!r}"
            )
        sw, (lo, hi) = self.shoulder_width, SHOULDER_WIDTH_RANGE
        if sw is not None and not (
            isinstance(sw, (int, float)) and not isinstance(sw, bool) and lo <= sw <= hi
        ):
            raise ConfigError(
                f"init_search.shoulder_width={sw} is invalid: a fraction of the height in "
                f"[{lo}, {hi}], or null (Winter's 0.259)"
            )
        lo, hi = self.pitch_range_deg
        if not (-89.0 < lo <= hi < 89.0):
            raise ConfigError(
                f"init_search.pitch_range_deg must be low <= high in (-89, 89), got {lo}, {hi}"
            )
        if self.levels < 0 or self.max_distance <= 0.5 or self.yaw_range_deg < 0:
            raise ConfigError(
                "init_search: levels >= 0, max_distance > 0.5 m and yaw_range_deg >= 0 needed, "
                f"got {self.levels}, {self.max_distance}, {self.yaw_range_deg}"
            )


@dataclass
class Initialisation:
    """Where the subject stands in frame 0.

    Attributes:
        joints: ``(10, 3)`` world standard joints of frame 0 (float64).
        camera: the scene camera (float64), with the found pitch.
        method: ``silhouette`` or ``keypoints``.
        posture: ``neutral``, ``tpose`` or ``detected``.
        reprojection_px: the method's own error in pixels: silhouette, the symmetric chamfer
            distance between the fitted silhouette and the foreground blob; keypoints, the
            confidence-weighted mean distance of the fitted joints to the detections.
        height_px: the person's height in the image (pixels).
        pitch_deg, yaw_deg, distance_m, lateral_m: the found camera pitch, the subject's yaw
            (0 = facing the camera, positive turns to the subject's left), ground distance
            and lateral offset (world ``x``) of the pelvis.
        details: method-specific numbers (IoU, candidates scored, ...).
    """

    joints: np.ndarray
    camera: Camera
    method: str
    posture: str
    reprojection_px: float
    height_px: float
    pitch_deg: float
    yaw_deg: float
    distance_m: float
    lateral_m: float
    details: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers for ``metrics.json`` (``init``), with the camera that was assumed
        and found (``camera``: ``K``, ``R``, ``t``, ``dist`` as in ``sequence.json``)."""
        d = {k: v for k, v in asdict(self).items() if k not in ("joints", "camera", "details")}
        d.update(self.details)
        d["reprojection_rel"] = self.reprojection_px / max(self.height_px, 1e-9)
        c = self.camera
        d["camera"] = {k: getattr(c, k).tolist() for k in ("K", "R", "t", "dist")}
        return d


# --------------------------------------------------------------------------------------
# The scene camera
# --------------------------------------------------------------------------------------


def _camera_height(camera: Camera) -> float:
    return float(camera.center[2])


# --------------------------------------------------------------------------------------
# Silhouette search
# --------------------------------------------------------------------------------------


def _yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """``(N,)`` angles -> ``(N, 3, 3)`` rotations about world z."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    z, o = torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack([c, -s, z, s, c, z, z, z, o], -1).reshape(-1, 3, 3)


def _pitch_matrix(pitch: torch.Tensor) -> torch.Tensor:
    """``(N,)`` angles -> ``(N, 3, 3)`` ``M = R_level^T R(pitch)`` (a rotation about world x).

    Points moved by ``M`` about the camera centre ``C`` look to the level camera as the
    unmoved points look to the pitched one: ``R_level M (X - C) = R(pitch) (X - C)``.
    """
    c, s = torch.cos(pitch), torch.sin(pitch)
    z, o = torch.zeros_like(pitch), torch.ones_like(pitch)
    return torch.stack([o, z, z, z, c, s, z, -s, c], -1).reshape(-1, 3, 3)


# Capsule radii as fractions of body height H (the silhouette of the search; the body model's
# apertures are a likelihood, not a shape). Torso: half of Winter's chest width 0.174 H; the
# rest are typical adult breadths (head 0.09 H, upper arm 0.05 H, forearm and hand 0.04 H,
# thigh 0.08 H, shank 0.054 H, neck and shoulder girdle 0.06-0.07 H, pelvis 0.12 H deep).
_CAPSULES: tuple[tuple[str, str, float], ...] = (
    ("l_waist", "l_chest", 0.055),  # the torso as two capsules side by side, 0.11 H deep
    ("r_waist", "r_chest", 0.055),  # (a silhouette that changes with yaw)
    ("l_shoulder", "r_shoulder", 0.035),
    ("thorax", "neck", 0.03),
    ("neck", "head_top", 0.045),
    ("l_shoulder", "l_elbow", 0.025),
    ("r_shoulder", "r_elbow", 0.025),
    ("l_elbow", "l_wrist", 0.02),
    ("r_elbow", "r_wrist", 0.02),
    ("l_wrist", "l_hand", 0.02),
    ("r_wrist", "r_hand", 0.02),
)
_LEG_CAPSULES: tuple[tuple[str, str, float], ...] = (
    ("l_hip", "r_hip", 0.06),
    ("l_hip", "l_knee", 0.04),
    ("r_hip", "r_knee", 0.04),
    ("l_knee", "l_ankle", 0.027),
    ("r_knee", "r_ankle", 0.027),
)
_LEG_POINTS = ("l_hip", "l_knee", "l_ankle", "r_hip", "r_knee", "r_ankle")
_TORSO_OFFSET = (0.03, 0.045)  # lateral offsets (fractions of H) of the two torso capsules'
# axes at the waist and the chest: outer edges at 0.085 H and 0.10 H (chest 0.2 H wide)
_LEG_INSET = 0.04  # leg axes this far (fraction of H) inside Winter's hip width: the thighs'
# outer edges span the 0.191 H
_COARSE_ROWS = 40  # ... and the coarse grid at no more than this
_SEARCH_ROWS = 120  # the foreground mask is scored at no more rows than this
_MASK_SCALE = 0.5  # resolution of the foreground mask before that


@dataclass(frozen=True)
class _Figure:
    """Body-frame points (pelvis above the origin, facing +x) and the silhouette's capsules."""

    points: torch.Tensor  # (Q, 3)
    caps: torch.Tensor  # (C, 2) indices into points
    radii: torch.Tensor  # (C,) metres
    standard: torch.Tensor  # (10,) indices of the standard joints


def _figure(joints: np.ndarray, fit: SubjectFit, height: float, legs: bool) -> _Figure:
    """The posture's body-model points (fitted as the tracker fits them), legs, capsules."""
    body, theta, _ = fit(joints)
    pts = body.points(theta)[0].detach().to(torch.float64).cpu()  # (J, 3)
    names = list(body.point_names)
    ow, oc = (torch.tensor([0.0, o * height, 0.0], dtype=torch.float64) for o in _TORSO_OFFSET)
    p, t = pts[names.index("pelvis")], pts[names.index("thorax")]
    pts = torch.cat([pts, torch.stack([p + ow, t + oc, p - ow, t - oc])])  # body y: left
    names += ["l_waist", "l_chest", "r_waist", "r_chest"]
    caps = list(_CAPSULES)
    if legs:
        legs_ = leg_points(height)
        legs_[..., 1] -= np.sign(legs_[..., 1]) * _LEG_INSET * height
        pts = torch.cat([pts, torch.as_tensor(legs_).reshape(6, 3)])
        names += list(_LEG_POINTS)
        caps += list(_LEG_CAPSULES)
    idx = torch.tensor([(names.index(a), names.index(b)) for a, b, _ in caps])
    radii = torch.tensor([r * height for _, _, r in caps], dtype=torch.float64)
    return _Figure(pts, idx, radii, body.standard_index.cpu())


def _place(fig_points: torch.Tensor, q: torch.Tensor, cam_height: float) -> torch.Tensor:
    """Candidate world points ``(N, Q, 3)`` seen by the level camera (pitch folded in).

    ``q (N, 4)``: bearing (rad, about the optical axis, positive right), ground distance (m),
    yaw relative to facing the camera (rad), camera pitch (rad).
    """
    X = _world_points(fig_points, q)
    C = X.new_tensor([0.0, 0.0, cam_height])
    return C + (X - C) @ _pitch_matrix(q[:, 3]).transpose(1, 2)


def _world_points(fig_points: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """The candidates' points in the world of the scene assumption, ``(N, Q, 3)``."""
    bearing, dist, yaw, _ = q.unbind(-1)
    R = _yaw_matrix(yaw - math.pi / 2)  # body +x towards world -y: facing the camera
    pos = torch.stack([dist * torch.tan(bearing), dist, torch.zeros_like(dist)], -1)
    return fig_points @ R.transpose(1, 2) + pos[:, None, :]


def _foreground(frame: np.ndarray, background: np.ndarray, lk: LikelihoodConfig) -> np.ndarray:
    """The likelihood's 0/1 foreground mask ``(h, w)`` of ``frame`` against ``background``
    (its threshold, at half resolution)."""
    from eetorch.features import compute_features, image_to_tensor

    img = image_to_tensor(frame, torch.float32, "cpu")
    bg = image_to_tensor(background, torch.float32, "cpu")
    f = compute_features(img, bg, lk.bg_threshold, _MASK_SCALE, lk.gradient)
    return f.foreground.numpy() > 0


def _largest_blob(mask: np.ndarray) -> tuple[np.ndarray, tuple[int, int, int, int]] | None:
    """The largest 8-connected component of a 0/1 mask: ``(blob mask, (x, y, w, h))``."""
    m = (mask > 0).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    if n < 2:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    x, y, w, h = (int(stats[k, i]) for i in range(4))
    return labels == k, (x, y, w, h)


def _capsule_masks(
    uv: torch.Tensor, rad: torch.Tensor, caps: torch.Tensor, grid: torch.Tensor
) -> torch.Tensor:
    """Silhouettes ``(N, G)`` (bool) of projected capsules at pixel centres ``grid (G, 2)``.

    ``uv (N, Q, 2)`` projected points, ``rad (N, Q)`` the capsules' radius in pixels at each
    point's depth (per capsule, the endpoints' radii interpolated along the segment),
    ``caps (C, 2)`` point indices. Memory ``O(N C G)``: callers chunk ``N``.
    """
    gx, gy = grid[:, 0], grid[:, 1]
    inside = None
    for c in range(caps.shape[0]):
        i, j = int(caps[c, 0]), int(caps[c, 1])
        ax, ay = uv[:, i, 0, None], uv[:, i, 1, None]  # (N, 1)
        bx, by = uv[:, j, 0, None] - ax, uv[:, j, 1, None] - ay
        ra, rb = rad[:, i, c, None], rad[:, j, c, None]
        px, py = gx - ax, gy - ay  # (N, G)
        t = ((px * bx + py * by) / (bx * bx + by * by).clamp_min(1e-12)).clamp_(0.0, 1.0)
        dx, dy = px.sub_(t * bx), py.sub_(t * by)
        r = (rb - ra).mul(t).add_(ra)
        hit = dx.mul_(dx).add_(dy.mul_(dy)) <= r.mul_(r)
        inside = hit if inside is None else inside.logical_or_(hit)
    return inside


def _silhouettes(fig: _Figure, q: torch.Tensor, cam: Camera, cam_h: float, grid) -> torch.Tensor:
    """``(N, G)`` capsule silhouettes of candidates ``q (N, 4)`` seen by the level camera."""
    pts = _place(fig.points, q, cam_h)  # (N, Q, 3)
    uv = cam.project(pts)
    z = cam.depth(pts).clamp_min(1e-3)  # (N, Q)
    f = float(cam.K[0, 0])
    rad = f * fig.radii[None, None, :] / z[..., None]  # (N, Q, C): capsule c's radius at point q
    return _capsule_masks(uv.to(grid.dtype), rad.to(grid.dtype), fig.caps, grid)


def _mask_level(fg: np.ndarray, rows: int, image_size: tuple[int, int]):
    """The foreground at no more than ``rows`` rows (area-averaged, then >= 0.5).

    Returns:
        ``(mask (h, w) bool, pixel centres (h w, 2) in full-resolution pixels, mask (h w,)
        tensor, (sx, sy) mask / full-resolution scale)``.
    """
    if fg.shape[0] > rows:
        k = rows / fg.shape[0]
        size = (max(1, round(fg.shape[1] * k)), rows)
        fg = cv2.resize(fg.astype(np.float32), size, interpolation=cv2.INTER_AREA) >= 0.5
    h, w = fg.shape
    sx, sy = w / image_size[0], h / image_size[1]
    ys, xs = torch.meshgrid(
        torch.arange(h, dtype=torch.float64), torch.arange(w, dtype=torch.float64), indexing="ij"
    )
    grid = torch.stack([(xs + 0.5) / sx - 0.5, (ys + 0.5) / sy - 0.5], -1).reshape(-1, 2)
    return fg, grid.float(), torch.from_numpy(fg.reshape(-1)), (sx, sy)


def _chamfer_px(a: np.ndarray, b: np.ndarray, scale: float) -> float:
    """Symmetric mean distance between the outlines of masks ``a`` and ``b`` (full-res px)."""
    if not a.any() or not b.any():
        return float("inf")
    kernel = np.ones((3, 3), np.uint8)

    def outline(m):
        m = m.astype(np.uint8)
        return (m - cv2.erode(m, kernel, borderType=cv2.BORDER_CONSTANT, borderValue=0)) > 0

    oa, ob = outline(a), outline(b)

    def one_way(src, dst):
        dt = cv2.distanceTransform((~dst).astype(np.uint8), cv2.DIST_L2, 5)
        return float(dt[src].mean())

    return 0.5 * (one_way(oa, ob) + one_way(ob, oa)) / scale


def _grid(lo: torch.Tensor, hi: torch.Tensor, steps: tuple[int, ...]) -> torch.Tensor:
    axes = [torch.linspace(float(a), float(b), n, dtype=torch.float64) if n > 1 else
            torch.tensor([(float(a) + float(b)) / 2], dtype=torch.float64)
            for a, b, n in zip(lo, hi, steps)]  # fmt: skip
    return torch.cartesian_prod(*axes).reshape(-1, len(steps))


def silhouette_init(
    frame: np.ndarray,
    background: np.ndarray,
    camera: Camera,
    height: float,
    fit: SubjectFit,
    cfg: InitConfig,
    pitch_deg: float | None = None,
    likelihood: LikelihoodConfig | None = None,
) -> Initialisation:
    """Place the posture ``cfg.method`` in frame 0 by fitting its silhouette (module docstring).

    Args:
        frame: ``(H, W, 3)`` uint8 RGB, frame 0.
        background: ``(H, W, 3)`` uint8 RGB estimate of the empty scene.
        camera: the scene camera (:func:`scene_camera`; its pitch is replaced when searched).
        height: subject height (m).
        fit: builds the body model from standard joints (``build.build_subject``).
        cfg: search settings.
        pitch_deg: the camera pitch if known, else ``None`` (searched).
        likelihood: background-subtraction settings (threshold, mask scale).

    Returns:
        :class:`Initialisation` (``method="silhouette"``).

    Raises:
        InitialisationError: no foreground blob (no person found).
    """
    lk = likelihood or LikelihoodConfig()
    fg_full = _foreground(frame, background, lk)
    W, H = camera.image_size
    fine_level, coarse_level = (
        _mask_level(fg_full, r, (W, H)) for r in (_SEARCH_ROWS, _COARSE_ROWS)
    )
    fg_np, grid, fg_t, (sx, sy) = fine_level
    h, w = fg_np.shape
    blob = _largest_blob(fg_np)
    if blob is None or blob[0].sum() < 4:
        raise InitialisationError("no person found in frame 0: the foreground mask is empty")
    blob_mask, (bx, _, bw, bh) = blob
    if bh / sy < cfg.min_height_px:
        raise InitialisationError(
            f"the person is {bh / sy:.0f} px tall in frame 0 (largest foreground blob), too "
            f"small to track (init_search.min_height_px={cfg.min_height_px:g}); move the "
            "camera closer or use a higher resolution"
        )
    cam_h = _camera_height(camera)
    base = replace_pitch(camera, 0.0)
    K = base.K.numpy()
    fig = _figure(posture_joints(height, cfg.method), fit, height, cfg.legs)
    # bearing of the blob's centre column (positive right)
    u_c = (bx + 0.5 * bw + 0.5) / sx - 0.5
    b0 = math.atan2(u_c - K[0, 2], K[0, 0])
    half_fov = math.atan2(0.5 * W, K[0, 0])
    deg = math.pi / 180.0
    yr = cfg.yaw_range_deg * deg
    if pitch_deg is None:
        plo, phi = (v * deg for v in cfg.pitch_range_deg)
        p_steps = max(2, int(round((phi - plo) / (5 * deg))) + 1)
    else:
        plo = phi = float(pitch_deg) * deg
        p_steps = 1
    lo = torch.tensor([b0 - 0.25 * half_fov, math.log(0.5), -yr, plo], dtype=torch.float64)
    hi = torch.tensor(
        [b0 + 0.25 * half_fov, math.log(cfg.max_distance), yr, phi], dtype=torch.float64
    )
    steps = (3, 12, 3 if yr > 0 else 1, p_steps)

    def score(q: torch.Tensor, level) -> torch.Tensor:
        """XOR fraction of silhouette and foreground, ``(N,)``."""
        _, g, f, _ = level
        chunk = max(1, 2_000_000 // (fig.caps.shape[0] * g.shape[0]))
        qq = q.clone()
        qq[:, 1] = q[:, 1].exp()
        out = []
        for i in range(0, qq.shape[0], chunk):
            sil = _silhouettes(fig, qq[i : i + chunk], base, cam_h, g)
            out.append((sil != f).to(torch.float64).mean(-1))
        return torch.cat(out)

    q = _grid(lo, hi, steps)
    d = score(q, coarse_level)
    n_scored = q.shape[0]
    best = q[int(torch.argmin(d))]
    span = (hi - lo) / torch.tensor([max(s - 1, 1) for s in steps], dtype=torch.float64)
    fine = (3, 3, 3 if yr > 0 else 1, 3 if pitch_deg is None else 1)
    d = score(best[None], fine_level)
    for _ in range(cfg.levels):
        q = _grid(torch.maximum(best - span, lo), torch.minimum(best + span, hi), fine)
        q = torch.cat([q, best[None]])  # the refinement stays inside the searched ranges
        d = score(q, fine_level)
        n_scored += q.shape[0]
        best = q[int(torch.argmin(d))]
        span = span * 0.5
    d_best = float(d.min())
    qb = best.clone()
    qb[1] = best[1].exp()
    sil = _silhouettes(fig, qb[None], base, cam_h, grid)[0].numpy().reshape(h, w)
    if not sil.any():
        raise InitialisationError(
            "no person found in frame 0: no placement of the figure matches the foreground "
            "better than leaving it out of view"
        )
    uv = base.project(_place(fig.points, qb[None], cam_h))[0].numpy()
    height_px = float(uv[:, 1].max() - uv[:, 1].min())
    union = float((sil | fg_np).sum())
    world = _world_points(fig.points, qb[None])[0]
    bearing, dist, yaw, pitch = (float(v) for v in qb)
    return Initialisation(
        joints=world[fig.standard].numpy().copy(),
        camera=replace_pitch(camera, math.degrees(pitch)),
        method="silhouette",
        posture=cfg.method,
        reprojection_px=_chamfer_px(sil, blob_mask, 0.5 * (sx + sy)),
        height_px=height_px,
        pitch_deg=math.degrees(pitch),
        yaw_deg=math.degrees(yaw),
        distance_m=dist,
        lateral_m=dist * math.tan(bearing),
        details={
            "iou": float((sil & fg_np).sum()) / union if union > 0 else 0.0,
            "silhouette_xor": d_best,
            "candidates": n_scored,
            "foreground_fraction": float(fg_np.mean()),
        },
    )


def replace_pitch(camera: Camera, pitch_deg: float) -> Camera:
    """The same camera (intrinsics, optical centre) with another pitch (float64, CPU)."""
    c = camera.to(dtype=torch.float64, device="cpu")
    return scene_camera(c.K.numpy(), c.image_size, _camera_height(c), pitch_deg, c.dist.numpy())


# --------------------------------------------------------------------------------------
# Keypoints
# --------------------------------------------------------------------------------------


def face_the_camera(joints: np.ndarray, center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Standard joints turned to face the camera where they face away from it.

    A body seen from the back with its left and right exchanged and the same body reflected in
    depth, facing the camera, make the same picture (exactly for a distant camera): what the
    detector's appearance decides. Per frame whose body faces away from the camera at
    ``center`` (its forward, the shoulders' left ``l - r`` crossed with up ``+z``, points along
    the horizontal ray from the camera to the pelvis), the joints are reflected through the
    vertical plane through the pelvis across that ray and their left and right exchanged
    (:data:`eetorch.joints.LR_SWAP`): the same 2-D joints, the body facing the camera, each
    joint's angles now on the other side.

    Args:
        joints: ``(N, 10, 3)`` or ``(10, 3)`` standard joints, world frame (z up).
        center: ``(3,)`` the camera's optical centre in the same frame.

    Returns:
        The joints (same shape; frames facing the camera, or not finite, unchanged) and which
        frames were turned, ``(N,)`` (or ``()``) bool.
    """
    X = np.asarray(joints, dtype=np.float64)
    one = X.ndim == 2
    X = X[None] if one else X
    P = X[:, STANDARD_JOINTS.index("pelvis")]
    a = P - np.asarray(center, dtype=np.float64)
    a[:, 2] = 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    left = X[:, STANDARD_JOINTS.index("l_shoulder")] - X[:, STANDARD_JOINTS.index("r_shoulder")]
    forward = np.cross(left, np.array([0.0, 0.0, 1.0]))
    away = np.nan_to_num((forward * a).sum(-1), nan=-1.0) > 0
    depth = ((X - P[:, None]) * a[:, None]).sum(-1, keepdims=True)
    turned = (X - 2.0 * depth * a[:, None])[:, list(LR_SWAP)]
    out = np.where(away[:, None, None], turned, X)
    return (out[0], away[0]) if one else (out, away)


def keypoint_init(
    frames,
    camera: Camera,
    height: float,
    fit: SubjectFit,
    pitch_deg: float | None = None,
    model_complexity: int = 1,
    num_frames: int = 1,
    proportion_frames: int = 1,
    pitch_frames: int = 1,
    pitch_range_deg: tuple[float, float] = (-90.0, 90.0),
    pitch_from: str = "trunk",
    facing: str = "any",
    shoulder_width: float | None = None,
    distance_frames: int = 1,
    max_error: float | None = None,
) -> Initialisation:
    """Place and pose the subject from MediaPipe Pose on the first frame(s) (module docstring).

    Args:
        frames: the sequence's frames (indexable ``(H, W, 3)`` uint8 RGB).
        camera: the scene camera; its pitch is replaced unless ``pitch_deg`` is given.
        height: subject height (m), for the bone lengths.
        fit: builds the body model from standard joints (``build.build_subject``).
        pitch_deg: the camera pitch if known, else ``None`` (trunk made vertical).
        model_complexity: MediaPipe's model.
        proportion_frames: > 1: the body's proportions (torso, shoulder width, upper arms,
            forearms) from the median of MediaPipe's 3-D over this many first frames, at the
            size of ``height`` (:func:`eetorch.body.anthropometry.with_proportions`); 1: the
            height's average proportions.
        num_frames: frames given to MediaPipe (its video mode settles over a few frames);
            the placement uses the first with a detection.
        pitch_frames: > 1: the pitch (when not given) is the median over the detected frames
            among this many first ones of the pitch that makes each frame's trunk upright
            (each frame placed as frame 0 is): a subject leaning in frame 0 no longer tilts
            the whole world.
        pitch_range_deg: the found pitch is clamped to this range (``init_search``'s: a
            camera looking down by 47 deg is a subject bent over, not the camera).
        pitch_from: ``trunk`` (above) or ``floor``: the median of :func:`floor_pitch` over the
            same frames (the camera's height as ``camera`` has it, the subject's ``height``),
            the trunk's where no frame shows the heels and eyes (a warning says so).
        facing: ``any`` (the detector's reading) or ``camera``: where the detector reads the
            subject's back, the start (and each pitch frame) turned to face the camera
            (:func:`face_the_camera`), a warning says so.
        shoulder_width: the body's shoulder joints apart as a fraction of ``height``
            (:func:`eetorch.body.anthropometry.posture_joints`; ``None``: Winter's).
        distance_frames: > 1: the start moved along the camera's ray through its pelvis to
            the median, over the detected frames among this many first ones, of each frame's
            placed pelvis depth (each placed as frame 0 is, at the known bone lengths); 1:
            frame 0's own.
        max_error: with ``distance_frames > 1``: a moved start whose reprojection error in
            frame 0 exceeds this fraction of the person's image height (the start's check,
            ``init_search.max_error``) is given up for frame 0's own distance, a warning says
            so (the detector's frame-0 pose then fits only at its own depth).

    Raises:
        InitialisationError: MediaPipe finds no person.
    """
    from eetorch.body.model import BodyModel
    from eetorch.body.subject import rigid_initial_guess
    from eetorch.detect.mediapipe import world_from_mediapipe
    from eetorch.detect.sequence import detect_keypoints
    from eetorch.ik import IKConfig, solve

    most = max(int(num_frames), int(proportion_frames), int(pitch_frames), int(distance_frames))
    n = max(1, min(most, len(frames)))
    kp = detect_keypoints((frames[i] for i in range(n)), model_complexity=model_complexity)
    if not kp.detected.any():
        where = "" if n == 1 else f" in the first {n} frames"  # one frame: the caller names it
        raise InitialisationError(f"no person found{where} by MediaPipe Pose")
    f = int(np.argmax(kp.detected))
    neutral = posture_joints(height, "neutral", shoulder_width)
    if proportion_frames > 1:  # the subject's own proportions, the height's size
        from eetorch.body.anthropometry import with_proportions
        from eetorch.detect.mediapipe import landmarks_to_standard

        mp = landmarks_to_standard(kp.landmarks_world[kp.detected])[0]
        neutral = with_proportions(neutral, np.nanmedian(bone_lengths(mp), axis=0))
    cam0 = replace_pitch(camera, 0.0 if pitch_deg is None else float(pitch_deg))
    pl = kp.rows(f, f + 1).placed(cam0, neutral, scale="bones", fill=None)
    joints = pl.joints3d[0]
    first: dict[str, np.ndarray] = {}

    def first_placed(k: int) -> np.ndarray:
        """``(m, 10, 3)``: the detected frames among the first ``k``, each placed as frame
        ``f`` is (in ``cam0``, at the known bone lengths); all ``n`` placed once, for the
        distance and the pitch alike (each frame's placement is its own)."""
        if not first:
            det = np.flatnonzero(kp.detected)
            first["det"] = det
            first["J"] = world_from_mediapipe(
                kp.landmarks_world[det], kp.landmarks_px[det, :, :2], kp.visibility[det], cam0,
                neutral, scale="bones", fill=None,
            ).joints3d  # fmt: skip
        return first["J"][first["det"] < int(k)]

    distance_source = f"frame {f}"
    shift = None  # the start's move along the ray (world, cam0's frame), to undo it
    if distance_frames > 1:  # the median depth of the first frames' placed pelvis
        z = cam0.depth(torch.as_tensor(first_placed(distance_frames)[:, 0])).numpy()
        z = z[np.isfinite(z) & (z > 0)]
        z0 = float(cam0.depth(torch.as_tensor(joints[0])))
        if len(z) and z0 > 0:
            C = cam0.center.numpy()
            shift = (joints[0] - C) * (float(np.median(z)) / z0 - 1.0)
            joints = joints + shift
            distance_source = (
                f"median of {len(z)} frames ({float(np.median(z)):.2f} m deep; frame {f}'s "
                f"{z0:.2f} m)"
            )
    turned = False
    if facing == "camera":
        joints, turned = face_the_camera(joints, cam0.center.numpy())
        if turned:
            log.warning(
                "initialisation: MediaPipe reads the subject's back in frame %d; an exercise "
                "session assumes the patient faces the camera (init_search.facing=camera): the "
                "start is turned to face it, left and right the other way round "
                "(init_search.facing=any keeps the detector's reading)",
                f,
            )
    cam = cam0
    pitch_source = "given" if pitch_deg is not None else "trunk"
    floor = None
    if pitch_deg is None and pitch_from == "floor":  # a standing person's feet on the floor
        det = np.flatnonzero(kp.detected[: max(1, int(pitch_frames))])
        ps = floor_pitch(
            kp.landmarks_px[det], kp.visibility[det], cam0.K.numpy(), _camera_height(cam0),
            height, landmarks_world=kp.landmarks_world[det],
        )  # fmt: skip
        ps = ps[np.isfinite(ps)]
        if len(ps):
            floor = math.radians(float(np.median(ps)))
            pitch_source = (
                f"floor: the heels and eyes of {len(ps)} standing frames, the camera "
                f"{_camera_height(cam0):.2f} m high, the subject {height:.2f} m tall"
            )
        else:
            log.warning(
                "initialisation: init_search.pitch_from=floor, but no frame of the start shows "
                "the person standing upright with the heels and eyes seen: the camera pitch is "
                "found from the trunk instead"
            )
    if pitch_deg is None and floor is None and not hips_in_view(kp, f):
        pitch_source = "trunk, the hips guessed (not in the picture)"
        log.warning(
            "initialisation: the hips are not in the picture (a seated person seen from the "
            "waist up?): the camera pitch found from the trunk rests on MediaPipe's guess of "
            "where the hips are; give camera.pitch_deg= if the camera's tilt is known"
        )
    if pitch_deg is None:  # the pitch that makes the trunk upright
        # world points of a camera pitched by p: C + M(p)^T (X_level - C); the trunk u is
        # vertical there when c u_y - s u_z = 0, i.e. p = atan2(u_y, u_z)
        C = cam0.center.numpy()
        up = joints[STANDARD_JOINTS.index("neck")] - joints[STANDARD_JOINTS.index("pelvis")]
        p = math.atan2(up[1], up[2]) if floor is None else floor
        # the median over the first frames, each placed as frame f
        if pitch_frames > 1 and floor is None:
            J = first_placed(pitch_frames)
            if facing == "camera":
                J = face_the_camera(J, C)[0]
            u = J[:, STANDARD_JOINTS.index("neck")] - J[:, 0]
            ps = np.arctan2(u[:, 1], u[:, 2])
            ps = ps[np.isfinite(ps)]
            if len(ps):
                p = float(np.median(ps))
            pitch_source = f"trunk, median of {len(ps)} frames"
        lo, hi = (math.radians(float(v)) for v in pitch_range_deg)
        if not lo <= p <= hi:
            log.warning(
                "initialisation: the trunk gives a camera pitch of %.1f deg, outside "
                "init_search.pitch_range_deg [%g, %g]: clamped (a leaning subject?); give "
                "camera.pitch_deg= if the camera's tilt is known",
                math.degrees(p),
                *pitch_range_deg,
            )
            p = min(max(p, lo), hi)
            pitch_source += ", clamped to init_search.pitch_range_deg"
        M = _pitch_matrix(torch.tensor([p], dtype=torch.float64))[0].numpy()
        joints = C + (joints - C) @ M
        if shift is not None:
            shift = shift @ M
        cam = replace_pitch(cam0, math.degrees(p))
    body0, _, _ = fit(neutral)
    body = BodyModel(body0.bones, body0.spine_segments, body0.limbs, torch.float64)
    idx = body.standard_index
    side = list(LR_SWAP) if turned else list(range(len(STANDARD_JOINTS)))  # as the start reads them
    conf, det_uv = kp.confidence[f][side], kp.uv[f][side]
    ok = (conf >= 0.5) & np.isfinite(det_uv).all(-1)
    if not ok.any():
        ok = np.isfinite(det_uv).all(-1)

    def posed(goal_joints):
        """The body's IK fit to ``goal_joints`` and its reprojection error in frame ``f``."""
        theta0 = rigid_initial_guess(body, goal_joints)
        goals = torch.as_tensor(goal_joints, dtype=torch.float64)[None]
        res = solve(
            lambda th: body.points_and_jacobian(th, idx),
            lambda th: body.points(th)[:, idx],
            goals, theta0, body.lower, body.upper, IKConfig(method="lm", max_iter=100, tol=1e-4),
        )  # fmt: skip
        fitted = body.points(res.theta)[0, idx].detach().numpy()
        uv = cam.project(torch.as_tensor(fitted)).numpy()
        err = np.linalg.norm(uv - det_uv, axis=-1)
        return res, fitted, float(np.sum(err[ok] * conf[ok]) / max(np.sum(conf[ok]), 1e-9))

    lm = kp.landmarks_px[f, :, :2]
    vis = kp.visibility[f] >= 0.5
    ys = lm[vis, 1] if vis.sum() >= 2 else lm[:, 1]
    height_px = float(np.nanmax(ys) - np.nanmin(ys))
    res, fitted, rep = posed(joints)
    if shift is not None and max_error is not None and rep > float(max_error) * height_px:
        res0, fitted0, rep0 = posed(joints - shift)
        log.warning(
            "initialisation: at the first frames' median distance the start reprojects %.1f px "
            "(%.2f of the person's height, above init_search.max_error=%g): frame %d's own "
            "distance kept (%.1f px); init_search.distance_frames=%d",
            rep, rep / max(height_px, 1e-9), float(max_error), f, rep0, int(distance_frames),
        )  # fmt: skip
        distance_source = f"frame {f} (the median of the first frames does not fit it)"
        res, fitted, rep = res0, fitted0, rep0
    p = fitted[STANDARD_JOINTS.index("pelvis")]
    left = fitted[STANDARD_JOINTS.index("l_shoulder")] - fitted[STANDARD_JOINTS.index("r_shoulder")]
    yaw = math.atan2(-left[0], left[1]) + math.pi / 2  # body +x is "left" turned by -90 deg
    return Initialisation(
        joints=fitted,
        camera=cam,
        method="keypoints",
        posture="detected",
        reprojection_px=rep,
        height_px=height_px,
        pitch_deg=float(cam_pitch_deg(cam)),
        yaw_deg=math.degrees(math.atan2(math.sin(yaw), math.cos(yaw))),
        distance_m=float(p[1]),
        lateral_m=float(p[0]),
        details={
            "frame": f,
            "ik_error_mm": 1e3 * float(res.error.max()),
            "detected_joints": int(ok.sum()),
            "pitch_source": pitch_source,
            "distance_source": distance_source,
            "turned_to_face_camera": bool(turned),
        },
    )


STANDING_STRAIGHTNESS = 0.9
"""A person stands upright where the heel-to-eye chain of MediaPipe's 3-D is this straight
(:func:`standing_straightness`): standing on the mocap benchmark 0.93-0.96, seated 0.63-0.84."""


def standing_straightness(landmarks_world: np.ndarray) -> np.ndarray:
    """``(T,)`` how straight a person stands in MediaPipe's world landmarks ``(T, 33, 3)``: per
    side the heel-to-eye distance over the length of the chain heel, ankle, knee, hip,
    shoulder, eye (1: all in a line), the mean of the sides; NaN where unseen."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS

    W = np.asarray(landmarks_world, dtype=np.float64)
    sides = []
    for side in ("left", "right"):
        names = [f"{side}_{n}" for n in ("heel", "ankle", "knee", "hip", "shoulder", "eye")]
        P = W[:, [MEDIAPIPE_LANDMARKS.index(n) for n in names]]
        chain = np.linalg.norm(np.diff(P, axis=1), axis=-1).sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            sides.append(np.linalg.norm(P[:, -1] - P[:, 0], axis=-1) / chain)
    return (sides[0] + sides[1]) / 2


def floor_pitch(
    landmarks_px: np.ndarray,
    visibility: np.ndarray,
    K: np.ndarray,
    camera_height: float,
    stature: float,
    min_visibility: float = 0.5,
    pitch_range_deg: tuple[float, float] = (-60.0, 45.0),
    step_deg: float = 0.05,
    landmarks_world: np.ndarray | None = None,
    min_straightness: float = STANDING_STRAIGHTNESS,
) -> np.ndarray:
    """The camera pitch at which a standing person stands on the floor: per frame, the pitch
    (degrees, positive up; the camera level otherwise, as :func:`scene_camera`) for which the
    ray through the heels (the mean of MediaPipe's two heel landmarks) meets the floor
    :data:`HEEL_HEIGHT` above it, and the ray through the eyes passes, above that point, at
    :data:`EYE_HEIGHT` ``* stature``. The camera's height sets the scale and the intrinsics
    the angles: with both known the mocap benchmark's start reads the pitch 0.7-1.8 degrees off
    (median, test; docs/video.md); 0.2 m too high at 3 m reads 3.6-4.2 degrees too low. It
    assumes the person stands upright (a seated or bent person reads a pitch too steep), hence
    ``landmarks_world``.

    Args:
        landmarks_px: ``(T, 33, 2+)`` MediaPipe image landmarks (pixels).
        visibility: ``(T, 33)``.
        K: ``(3, 3)`` intrinsics (no distortion).
        camera_height: the optical centre above the floor (m).
        stature: the person's height (m).
        min_visibility: heels and eyes seen at least this well, else NaN.
        pitch_range_deg, step_deg: the pitches searched (the nearest level crossing is kept).
        landmarks_world: ``(T, 33, 3)`` MediaPipe's world landmarks: only the frames where
            they stand upright (:func:`standing_straightness` at least ``min_straightness``)
            are read; ``None``: every frame.

    Returns:
        ``(T,)`` pitches in degrees, NaN where the heels or eyes are unseen, the person does
        not stand upright, or no pitch fits.
    """
    from eetorch.camera import level_rotation
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS

    heels = [MEDIAPIPE_LANDMARKS.index(n) for n in ("left_heel", "right_heel")]
    eyes = [MEDIAPIPE_LANDMARKS.index(n) for n in ("left_eye", "right_eye")]
    px = np.asarray(landmarks_px, dtype=np.float64)[..., :2]
    vis = np.asarray(visibility, dtype=np.float64)
    T = px.shape[0]
    out = np.full(T, np.nan)
    seen = (vis[:, heels + eyes] >= min_visibility).all(1) & np.isfinite(px[:, heels + eyes]).all(
        (1, 2)
    )
    if landmarks_world is not None:
        with np.errstate(invalid="ignore"):
            seen &= standing_straightness(landmarks_world) >= float(min_straightness)
    if not seen.any():
        return out
    P = np.radians(np.arange(pitch_range_deg[0], pitch_range_deg[1] + 1e-9, step_deg))  # (G,)
    Rt = np.stack([level_rotation(float(x)).T for x in P])  # (G, 3, 3) camera -> world
    Ki = np.linalg.inv(np.asarray(K, dtype=np.float64))
    h = np.ones((int(seen.sum()), 1))
    rf = np.concatenate([px[seen][:, heels].mean(1), h], 1) @ Ki.T  # (S, 3) camera rays
    re = np.concatenate([px[seen][:, eyes].mean(1), h], 1) @ Ki.T
    df = np.einsum("gij,sj->sgi", Rt, rf)  # (S, G, 3) world rays
    de = np.einsum("gij,sj->sgi", Rt, re)
    H = float(camera_height)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (HEEL_HEIGHT - H) / df[..., 2]  # the heels' ray down to the floor
        foot = t[..., None] * df[..., :2]  # horizontal offset from the camera
        se = (de[..., :2] * foot).sum(-1) / (de[..., :2] ** 2).sum(-1)  # the eyes above it
        g = H + se * de[..., 2] - EYE_HEIGHT * float(stature)
    g[~(t > 0)] = np.nan
    level = int(np.argmin(np.abs(P)))
    res = np.full(len(g), np.nan)
    for k, gk in enumerate(g):
        cross = np.flatnonzero(
            np.isfinite(gk[:-1]) & np.isfinite(gk[1:]) & (np.sign(gk[:-1]) != np.sign(gk[1:]))
        )
        if len(cross):
            i = int(cross[np.argmin(np.abs(cross - level))])
            w = gk[i] / (gk[i] - gk[i + 1])
            res[k] = math.degrees(P[i] + w * (P[i + 1] - P[i]))
    out[seen] = res
    return out


def hips_in_view(kp, f: int = 0, min_visibility: float = 0.5) -> bool:
    """Whether MediaPipe sees both hips in frame ``f`` of ``kp`` (visibility at least
    ``min_visibility`` and inside the image): without them the trunk's direction, and the
    pitch found from it, rest on the detector's guess of where the hips are."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS

    i = [MEDIAPIPE_LANDMARKS.index(n) for n in ("left_hip", "right_hip")]
    uv = kp.landmarks_px[f, i, :2]
    w, h = kp.image_size
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    return bool(np.all(inside & (kp.visibility[f, i] >= min_visibility)))


def cam_pitch_deg(camera: Camera) -> float:
    """Pitch (degrees, positive up) of a scene camera's optical axis."""
    z = camera.R[2].detach().cpu().double().numpy()  # optical axis in world coordinates
    return math.degrees(math.asin(max(-1.0, min(1.0, float(z[2])))))


# --------------------------------------------------------------------------------------
# Entry
# --------------------------------------------------------------------------------------


def check_plausible(init: Initialisation, cfg: InitConfig, where: str) -> None:
    """Refuse an implausible initialisation with one clear line naming ``where`` (the video).

    Raises:
        InitialisationError: person smaller than ``cfg.min_height_px``, reprojection error
            above ``cfg.max_error`` of the person's height, or silhouette IoU below
            ``cfg.min_iou``.
    """
    if init.height_px < cfg.min_height_px:
        raise InitialisationError(
            f"{where}: the person is {init.height_px:.0f} px tall in frame 0, too small to track "
            f"(init_search.min_height_px={cfg.min_height_px:g}); move the camera closer"
        )
    rel = init.reprojection_px / init.height_px
    if not rel <= cfg.max_error:
        raise InitialisationError(
            f"{where}: the {init.method} initialisation does not fit frame 0 (reprojection "
            f"error {init.reprojection_px:.1f} px = {rel:.2f} of the person's height, above "
            f"init_search.max_error={cfg.max_error:g}); check init (the starting posture) "
            "and camera settings"
        )
    iou = init.details.get("iou")
    if iou is not None and iou < cfg.min_iou:
        raise InitialisationError(
            f"{where}: no person-shaped foreground in frame 0 (silhouette overlap IoU "
            f"{iou:.2f} < init_search.min_iou={cfg.min_iou:g})"
        )


def initialise(
    frames,
    cfg: InitConfig,
    camera: Camera,
    height: float,
    fit: SubjectFit,
    *,
    background: np.ndarray | None = None,
    pitch_deg: float | None = None,
    likelihood: LikelihoodConfig | None = None,
    where: str = "video",
) -> Initialisation:
    """Run the configured method on the first frame(s) and check the result.

    ``background`` is needed by the silhouette methods (the empty-scene estimate).
    ``method="auto"``: ``keypoints`` where MediaPipe is installed, else ``neutral``.
    """
    if cfg.method == "auto":
        import importlib.util

        has_mediapipe = importlib.util.find_spec("mediapipe") is not None
        cfg = replace(cfg, method="keypoints" if has_mediapipe else "neutral")
    try:
        if cfg.method == "keypoints":
            init = keypoint_init(
                frames, camera, height, fit, pitch_deg,
                proportion_frames=cfg.proportion_frames, pitch_frames=cfg.pitch_frames,
                pitch_range_deg=cfg.pitch_range_deg, pitch_from=cfg.pitch_from,
                facing=cfg.facing, shoulder_width=cfg.shoulder_width,
                distance_frames=cfg.distance_frames, max_error=cfg.max_error,
            )  # fmt: skip
        else:
            if background is None:
                raise ConfigError(f"init={cfg.method} needs a background estimate")
            init = silhouette_init(
                frames[0], background, camera, height, fit, cfg, pitch_deg, likelihood
            )
    except InitialisationError as err:
        raise InitialisationError(f"{where}: {err}") from None
    log.info(
        "initialisation (%s, %s): reprojection %.1f px (%.2f of the person's %.0f px), "
        "pitch %.1f deg, yaw %.0f deg, distance %.2f m, lateral %.2f m",
        init.method, init.posture, init.reprojection_px, init.reprojection_px / max(init.height_px, 1e-9),
        init.height_px, init.pitch_deg, init.yaw_deg, init.distance_m, init.lateral_m,
    )  # fmt: skip
    check_plausible(init, cfg, where)
    return init
