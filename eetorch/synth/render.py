"""Ray-cast renderer of a person made of volumetric primitives (the synthetic benchmark).

The person is a set of capsules (a segment ``a -> b`` swept by a sphere of radius ``r``) and
ellipsoids in world coordinates. One ray is cast through every pixel centre (integer pixel
coordinates ``(u, v)``), the nearest hit wins (a z-buffer, so self-occlusion is exact), the
hit is shaded Lambertian (one directional light plus ambient) with a body-attached texture,
and the person is composited over a static background. This deliberately shares nothing
with the tracker's Gaussian-aperture likelihood.

Conventions:

- World frame in metres, ``+z`` up; :class:`eetorch.camera.Camera` (OpenCV, ``x_c = R X + t``).
- Lens distortion: rays are undistorted with ``cv2.undistortPoints``, so a distorted camera
  renders what that camera sees (the screen-space bounds are distorted as well).
- ``depth`` is the camera z-depth (``x_c[2]`` of the hit, the z-buffer value), ``inf`` where
  the ray misses. On the principal ray it equals the distance along the ray.
- Rays start at the optical centre; a primitive that contains the centre is not rendered
  (its surface is only seen from outside).
- Work is restricted to the bounding rectangle of each primitive's projection, so the cost
  is about the person's screen area, not ``pixels x primitives``.

Letters: ``N`` capsules, ``M`` ellipsoids, ``H, W`` image size.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np
import torch

from eetorch.camera import Camera
from eetorch.synth.scene import DEFAULT_LIGHT_DIR, PART_IDS, PATTERNS, Material, material_arrays

_EPS = 1e-12


def _np(x):
    """Arrays, nested lists or (CPU or GPU, grad or not) torch tensors -> numpy."""
    return x.detach().cpu().numpy() if isinstance(x, torch.Tensor) else x


def _f64(x, shape: tuple, name: str) -> np.ndarray:
    a = np.array(_np(x), dtype=np.float64)
    if a.size == 0 and shape[0] == 0:
        a = a.reshape(shape)
    if a.shape != shape:
        raise ValueError(f"{name}: expected shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: must be finite")
    return a


@dataclass(frozen=True, eq=False)
class Body3D:
    """A person made of capsules and ellipsoids, world coordinates (metres).

    Fields accept numpy arrays, nested lists or torch tensors and are stored as numpy
    (float64 geometry, int64 part ids).

    Attributes:
        cap_a: capsule start points ``(N, 3)``.
        cap_b: capsule end points ``(N, 3)`` (``a == b`` gives a sphere).
        cap_radius: capsule radii ``(N,)``.
        cap_part: part id of each capsule ``(N,)`` int (label and material key).
        cap_ref: texture reference vectors ``(N, 3)``, roughly perpendicular to ``b - a``
            (orthogonalised against the axis when rendering); they define ``phi = 0`` and
            should rotate with the limb. ``None``: see :func:`default_refs`.
        ell_center: ellipsoid centres ``(M, 3)``.
        ell_rotation: ellipsoid-to-world rotations ``(M, 3, 3)``: column ``i`` is local axis ``i``.
        ell_axes: semi-axes along the local axes ``(M, 3)``.
        ell_part: part id of each ellipsoid ``(M,)`` int.
    """

    cap_a: np.ndarray
    cap_b: np.ndarray
    cap_radius: np.ndarray
    cap_part: np.ndarray
    cap_ref: np.ndarray | None = None
    ell_center: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ell_rotation: np.ndarray = field(default_factory=lambda: np.zeros((0, 3, 3)))
    ell_axes: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    ell_part: np.ndarray = field(default_factory=lambda: np.zeros((0,), dtype=np.int64))

    def __post_init__(self) -> None:
        a = np.asarray(_np(self.cap_a))
        n = a.shape[0] if a.ndim == 2 else -1
        if n < 0:
            raise ValueError(f"cap_a: expected shape (N, 3), got {a.shape}")
        m_c = np.asarray(_np(self.ell_center))
        m = m_c.shape[0] if m_c.ndim == 2 else -1
        if m < 0:
            raise ValueError(f"ell_center: expected shape (M, 3), got {m_c.shape}")
        s = object.__setattr__
        s(self, "cap_a", _f64(self.cap_a, (n, 3), "cap_a"))
        s(self, "cap_b", _f64(self.cap_b, (n, 3), "cap_b"))
        s(self, "cap_radius", _f64(self.cap_radius, (n,), "cap_radius"))
        s(self, "cap_part", _ints(self.cap_part, n, "cap_part"))
        ref = default_refs(self.cap_a, self.cap_b) if self.cap_ref is None else self.cap_ref
        s(self, "cap_ref", _f64(ref, (n, 3), "cap_ref"))
        s(self, "ell_center", _f64(self.ell_center, (m, 3), "ell_center"))
        s(self, "ell_rotation", _f64(self.ell_rotation, (m, 3, 3), "ell_rotation"))
        s(self, "ell_axes", _f64(self.ell_axes, (m, 3), "ell_axes"))
        s(self, "ell_part", _ints(self.ell_part, m, "ell_part"))
        if np.any(self.cap_radius <= 0) or np.any(self.ell_axes <= 0):
            raise ValueError("capsule radii and ellipsoid semi-axes must be positive")
        if m and not np.allclose(
            self.ell_rotation.transpose(0, 2, 1) @ self.ell_rotation, np.eye(3), atol=1e-5
        ):
            raise ValueError("ell_rotation must hold orthonormal matrices")

    @property
    def num_primitives(self) -> int:
        """``N + M``."""
        return self.cap_a.shape[0] + self.ell_center.shape[0]


def _ints(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(_np(x))
    if a.shape != (n,):
        raise ValueError(f"{name}: expected shape ({n},), got {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"{name}: expected integer part ids, got dtype {a.dtype}")
    if np.any(a < 0):
        raise ValueError(f"{name}: part ids must be >= 0 (-1 is background)")
    return a.astype(np.int64)


def default_refs(
    a: np.ndarray, b: np.ndarray, hint: Sequence[float] = (1.0, 0.0, 0.0)
) -> np.ndarray:
    """Texture reference vectors from a fixed world vector orthogonalised against each axis.

    The reference is ``hint`` minus its component along ``b - a`` (normalised); where the axis
    is within ~18 degrees of ``hint`` the world ``y`` axis is used instead. Such a reference
    does not turn with a limb's rotation about its own axis (and flips where the fallback
    switches), which is invisible for the default wardrobe (stripes across the axis do not
    depend on ``phi``); pass the body model's limb frames as ``cap_ref`` for patterns that do.

    Args:
        a: ``(N, 3)`` start points.
        b: ``(N, 3)`` end points.
        hint: the world vector ``(3,)``.

    Returns:
        ``(N, 3)`` unit vectors perpendicular to the axes.
    """
    a = np.asarray(a, dtype=np.float64)
    ax = np.asarray(b, dtype=np.float64) - a
    u = _safe_axis(ax)
    h = np.broadcast_to(np.asarray(hint, dtype=np.float64), u.shape)
    h2 = np.broadcast_to(np.array([0.0, 1.0, 0.0]), u.shape)
    h = np.where((np.abs(np.sum(u * h, -1)) > 0.95)[:, None], h2, h)
    r = h - np.sum(h * u, -1, keepdims=True) * u
    return r / np.linalg.norm(r, axis=-1, keepdims=True)


def _safe_axis(ax: np.ndarray) -> np.ndarray:
    """Unit axes ``(..., 3)``; world ``z`` for degenerate (sphere) capsules."""
    n = np.linalg.norm(ax, axis=-1, keepdims=True)
    return np.where(n > 1e-9, ax / np.maximum(n, 1e-300), np.array([0.0, 0.0, 1.0]))


def capsules_from_skeleton(
    points: Mapping[str, Sequence[float]],
    segments: Sequence[tuple],
    ellipsoids: Sequence[tuple] = (),
    ref_hint: Sequence[float] = (1.0, 0.0, 0.0),
) -> Body3D:
    """Build a :class:`Body3D` from named 3-D points.

    Args:
        points: ``{name: (3,)}`` world points (e.g. ``"pelvis"``, ``"l_elbow"``, ``"l_knee"``).
        segments: tuples ``(name_a, name_b, radius, part)`` or ``(name_a, name_b, radius, part,
            ref)``; ``part`` is an int id or a name of :data:`eetorch.synth.scene.PART_IDS`;
            ``ref (3,)`` is the texture reference vector (else :func:`default_refs` with
            ``ref_hint``). ``name_a == name_b`` gives a sphere.
        ellipsoids: tuples ``(centre (3,), rotation (3, 3), semi_axes (3,), part)``.
        ref_hint: world vector for the default reference vectors.

    Returns:
        The body.
    """

    def part_id(p) -> int:
        if isinstance(p, str):
            if p not in PART_IDS:
                raise KeyError(f"unknown part name {p!r}; known: {sorted(PART_IDS)}")
            return PART_IDS[p]
        return int(p)

    def point(name: str) -> np.ndarray:
        if name not in points:
            raise KeyError(f"segment names point {name!r}, not in points {sorted(points)}")
        return np.asarray(points[name], dtype=np.float64).reshape(3)

    a = np.array([point(s[0]) for s in segments]).reshape(-1, 3)
    b = np.array([point(s[1]) for s in segments]).reshape(-1, 3)
    refs = default_refs(a, b, ref_hint) if len(segments) else np.zeros((0, 3))
    for i, s in enumerate(segments):
        if len(s) not in (4, 5):
            raise ValueError(f"segment {i}: expected (a, b, radius, part[, ref]), got {s!r}")
        if len(s) == 5 and s[4] is not None:
            refs[i] = np.asarray(s[4], dtype=np.float64).reshape(3)
    return Body3D(
        cap_a=a,
        cap_b=b,
        cap_radius=np.array([float(s[2]) for s in segments]),
        cap_part=np.array([part_id(s[3]) for s in segments], dtype=np.int64),
        cap_ref=refs,
        ell_center=np.array([e[0] for e in ellipsoids], dtype=np.float64).reshape(-1, 3),
        ell_rotation=np.array([e[1] for e in ellipsoids], dtype=np.float64).reshape(-1, 3, 3),
        ell_axes=np.array([e[2] for e in ellipsoids], dtype=np.float64).reshape(-1, 3),
        ell_part=np.array([part_id(e[3]) for e in ellipsoids], dtype=np.int64),
    )


# --------------------------------------------------------------------------- intersections


def _dot(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    return np.sum(x * y, axis=-1)


def ray_sphere_intersect(
    origins: np.ndarray, dirs: np.ndarray, center: np.ndarray, radius: np.ndarray
) -> np.ndarray:
    """First intersection of rays ``o + t d`` with solid spheres (broadcast over ``...``).

    Args:
        origins: ``(..., 3)``.
        dirs: ``(..., 3)``, need not be unit (``t`` is in units of ``d``).
        center: ``(..., 3)``.
        radius: ``(...)``.

    Returns:
        ``t (...)`` of the entry point, ``inf`` on a miss or when the entry is not at ``t > 0``.
    """
    w = origins - center
    dd = _dot(dirs, dirs)
    dw = _dot(dirs, w)
    disc = dw * dw - dd * (_dot(w, w) - radius * radius)
    t = (-dw - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(dd, _EPS)
    return np.where((disc >= 0) & (t > 0), t, np.inf)


def ray_capsule_intersect(
    origins: np.ndarray, dirs: np.ndarray, a: np.ndarray, b: np.ndarray, radius: np.ndarray
) -> np.ndarray:
    """First intersection of rays ``o + t d`` with solid capsules (broadcast over ``...``).

    The capsule is the union of the finite cylinder around ``a -> b`` and the spheres at both
    ends, so its entry point is the nearest of the cylinder's lateral entry (when it lies
    between the end planes) and the two spheres' entries (the flat ends of the cylinder lie
    inside the spheres).

    Args:
        origins: ``(..., 3)``.
        dirs: ``(..., 3)``, need not be unit.
        a: ``(..., 3)`` segment start.
        b: ``(..., 3)`` segment end (``a == b``: a sphere).
        radius: ``(...)``.

    Returns:
        ``t (...)``, ``inf`` on a miss or when the entry is not at ``t > 0``.
    """
    ba = b - a
    w = origins - a
    baba = _dot(ba, ba)
    bd = _dot(ba, dirs)
    bw = _dot(ba, w)
    dd = _dot(dirs, dirs)
    A = baba * dd - bd * bd
    B = baba * _dot(dirs, w) - bw * bd
    C = baba * _dot(w, w) - bw * bw - radius * radius * baba
    disc = B * B - A * C
    ok = (A > 1e-12 * baba * dd) & (disc >= 0)
    t_cyl = (-B - np.sqrt(np.maximum(disc, 0.0))) / np.where(ok, A, 1.0)
    y = bw + t_cyl * bd
    t_cyl = np.where(ok & (y >= 0) & (y <= baba) & (t_cyl > 0), t_cyl, np.inf)
    t_a = ray_sphere_intersect(origins, dirs, a, radius)
    t_b = ray_sphere_intersect(origins, dirs, b, radius)
    return np.minimum(t_cyl, np.minimum(t_a, t_b))


def ray_ellipsoid_intersect(
    origins: np.ndarray,
    dirs: np.ndarray,
    center: np.ndarray,
    rotation: np.ndarray,
    semi_axes: np.ndarray,
) -> np.ndarray:
    """First intersection of rays ``o + t d`` with solid ellipsoids (broadcast over ``...``).

    Args:
        origins: ``(..., 3)``.
        dirs: ``(..., 3)``, need not be unit.
        center: ``(..., 3)``.
        rotation: ``(..., 3, 3)`` local-to-world rotation (columns are the local axes).
        semi_axes: ``(..., 3)``.

    Returns:
        ``t (...)``, ``inf`` on a miss or when the entry is not at ``t > 0``.
    """
    rt = np.swapaxes(rotation, -1, -2)
    o = (rt @ (origins - center)[..., None])[..., 0] / semi_axes
    d = (rt @ dirs[..., None])[..., 0] / semi_axes
    return ray_sphere_intersect(o, d, np.zeros(3), np.ones(()))


# --------------------------------------------------------------------------- camera rays


@dataclass(frozen=True)
class _Cam:
    K: np.ndarray
    R: np.ndarray
    t: np.ndarray
    dist: np.ndarray
    width: int
    height: int
    dirs: np.ndarray  # (H, W, 3) camera-frame ray directions (x_n, y_n, 1)


@lru_cache(maxsize=8)
def _ray_grid(k_bytes: bytes, d_bytes: bytes, width: int, height: int) -> np.ndarray:
    K = np.frombuffer(k_bytes).reshape(3, 3)
    dist = np.frombuffer(d_bytes)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    if np.any(dist != 0):
        pts = np.stack([u.ravel(), v.ravel()], -1)[:, None, :]
        xn = cv2.undistortPoints(pts, K, dist).reshape(height, width, 2)
    else:
        pix = np.stack([u, v, np.ones_like(u)], -1)
        xn = (pix @ np.linalg.inv(K).T)[..., :2]
    dirs = np.concatenate([xn, np.ones((height, width, 1))], axis=-1)
    dirs.setflags(write=False)
    return dirs


def _numpy_camera(camera: Camera) -> _Cam:
    def f(x):
        return x.detach().cpu().to(dtype=torch.float64).numpy()

    K, R, t, dist = f(camera.K), f(camera.R), f(camera.t), f(camera.dist)
    w, h = (int(x) for x in camera.image_size)
    dirs = _ray_grid(K.tobytes(), dist.tobytes(), w, h)
    return _Cam(K, R, t, dist, w, h, dirs)


def _pixel_rects(lo: np.ndarray, hi: np.ndarray, cam: _Cam) -> np.ndarray:
    """Pixel rectangles ``(Q, 4)`` ``[u0, u1, v0, v1)`` holding the projection of camera-frame
    boxes ``lo, hi (Q, 3)`` (the whole image where a box reaches behind the camera)."""
    q = lo.shape[0]
    rects = np.tile(np.array([0, cam.width, 0, cam.height]), (q, 1))
    front = lo[:, 2] > 1e-6
    if not np.any(front):
        return rects
    lo, hi = lo[front], hi[front]
    xs = np.stack(
        [lo[:, 0] / lo[:, 2], lo[:, 0] / hi[:, 2], hi[:, 0] / lo[:, 2], hi[:, 0] / hi[:, 2]]
    )
    ys = np.stack(
        [lo[:, 1] / lo[:, 2], lo[:, 1] / hi[:, 2], hi[:, 1] / lo[:, 2], hi[:, 1] / hi[:, 2]]
    )
    x0, x1, y0, y1 = xs.min(0), xs.max(0), ys.min(0), ys.max(0)
    if np.any(cam.dist != 0):
        # The image of the rectangle's boundary bounds the image of the rectangle.
        s = np.linspace(0.0, 1.0, 17)[None, :]
        ex = np.concatenate(
            [x0[:, None] + s * (x1 - x0)[:, None]] * 2 + [x0[:, None] + 0 * s, x1[:, None] + 0 * s],
            1,
        )
        ey = np.concatenate(
            [y0[:, None] + 0 * s, y1[:, None] + 0 * s] + [y0[:, None] + s * (y1 - y0)[:, None]] * 2,
            1,
        )
        pts = np.stack([ex, ey, np.ones_like(ex)], -1).reshape(-1, 3)
        uv, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), cam.K, cam.dist)
        uv = uv.reshape(ex.shape[0], ex.shape[1], 2)
        umin, umax = uv[..., 0].min(1), uv[..., 0].max(1)
        vmin, vmax = uv[..., 1].min(1), uv[..., 1].max(1)
    else:
        K = cam.K
        cu = np.stack([K[0, 0] * x + K[0, 1] * y + K[0, 2] for x in (x0, x1) for y in (y0, y1)])
        cv = np.stack([K[1, 1] * y + K[1, 2] for y in (y0, y1)])
        umin, umax, vmin, vmax = cu.min(0), cu.max(0), cv.min(0), cv.max(0)
    big = 1e7  # keep the float -> int conversion finite
    r = np.stack(
        [
            np.floor(np.clip(umin, -big, big)),
            np.ceil(np.clip(umax, -big, big)) + 1,
            np.floor(np.clip(vmin, -big, big)),
            np.ceil(np.clip(vmax, -big, big)) + 1,
        ],
        -1,
    ).astype(np.int64)
    r[:, 0:2] = np.clip(r[:, 0:2], 0, cam.width)
    r[:, 2:4] = np.clip(r[:, 2:4], 0, cam.height)
    rects[front] = r
    return rects


# --------------------------------------------------------------------------- rendering


@dataclass(frozen=True)
class RenderResult:
    """One rendered frame.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB (person over background, with sensor noise).
        labels: ``(H, W)`` int32 part id of the visible surface, ``-1`` for background.
        depth: ``(H, W)`` float64 camera z-depth of the visible surface (metres), ``inf``
            for background.
    """

    image: np.ndarray
    labels: np.ndarray
    depth: np.ndarray


def _capsule_pattern(code, s, phi, radius, scale) -> np.ndarray:
    """Pattern mask on capsules from axial ``s`` (m) and angle ``phi`` (rad), all ``(n,)``."""
    cs = np.floor(s / scale)
    n_even = np.maximum(2.0, 2.0 * np.round(np.pi * radius / scale))  # even: checker closes
    n_any = np.maximum(1.0, np.round(2.0 * np.pi * radius / scale))
    ca = np.floor(phi / (2 * np.pi) * n_even)
    fs = s / scale - cs - 0.5
    fa = (phi / (2 * np.pi) * n_any) % 1.0 - 0.5
    masks = {
        "solid": np.zeros(s.shape, dtype=bool),
        "stripes": (cs % 2) == 1,
        "checker": ((cs + ca) % 2) == 1,
        "dots": fs * fs + fa * fa < 0.09,
        "hair": np.zeros(s.shape, dtype=bool),
    }
    return np.select([code == PATTERNS.index(k) for k in masks], list(masks.values()), False)


def _ellipsoid_pattern(code, q, semi_axes, scale) -> np.ndarray:
    """Pattern mask on ellipsoids from local coordinates ``q (n, 3)`` (m)."""
    c = np.floor(q / scale[:, None])
    f = q / scale[:, None] - c - 0.5
    qn = q / semi_axes
    hair = (qn[:, 2] > 0.35) | ((qn[:, 0] < -0.25) & (qn[:, 2] > -0.35))
    masks = {
        "solid": np.zeros(q.shape[0], dtype=bool),
        "stripes": (c[:, 2] % 2) == 1,
        "checker": (c.sum(-1) % 2) == 1,
        "dots": _dot(f, f) < 0.09,
        "hair": hair,
        "face": hair | _face(qn),
    }
    return np.select([code == PATTERNS.index(k) for k in masks], list(masks.values()), False)


def _face(qn: np.ndarray) -> np.ndarray:
    """Eyes, brows and a mouth on the front (local ``+x``) of a head ellipsoid, from the
    normalised local coordinates ``qn (n, 3)`` (the surface point over the semi-axes)."""
    front = qn[:, 0] > 0.55
    y, z = np.abs(qn[:, 1]), qn[:, 2]
    eyes = (y - 0.36) ** 2 + ((z - 0.1) / 1.3) ** 2 < 0.1**2
    brows = (np.abs(z - 0.28) < 0.035) & (y > 0.18) & (y < 0.55)
    mouth = (np.abs(z + 0.45) < 0.04) & (y < 0.26)
    return front & (eyes | brows | mouth)


def render_layers(
    body: Body3D,
    camera: Camera,
    background: np.ndarray,
    materials: Mapping[int, Material],
    light_dir: Sequence[float] = DEFAULT_LIGHT_DIR,
    ambient: float = 0.35,
    diffuse: float = 0.65,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Noise-free render: the composited image in float and the label and depth maps.

    Arguments as :func:`render_frame`.

    Returns:
        ``image (H, W, 3)`` float64 in ``[0, 255]`` (before gain and noise), ``labels (H, W)``
        int32, ``depth (H, W)`` float64.
    """
    cam = _numpy_camera(camera)
    W, H = cam.width, cam.height
    bg = np.asarray(background)
    if bg.shape != (H, W, 3):
        raise ValueError(f"background: expected shape ({H}, {W}, 3), got {bg.shape}")
    parts = np.concatenate([body.cap_part, body.ell_part])
    mat = material_arrays(materials)
    missing = sorted(set(parts.tolist()) - set(mat["parts"].tolist()))
    if missing:
        raise KeyError(f"no material for part ids {missing}")
    L = np.asarray(light_dir, dtype=np.float64).reshape(3)
    if not np.linalg.norm(L) > 0:
        raise ValueError("light_dir must be a non-zero 3-vector")
    L_c = cam.R @ (L / np.linalg.norm(L))

    # Primitives in the camera frame.
    R, t = cam.R, cam.t
    a = body.cap_a @ R.T + t
    b = body.cap_b @ R.T + t
    rad = body.cap_radius
    ref = body.cap_ref @ R.T
    ec = body.ell_center @ R.T + t
    erot = R @ body.ell_rotation  # (M, 3, 3) local -> camera
    eax = body.ell_axes
    n_cap = a.shape[0]

    half = np.sqrt(np.sum((erot * eax[:, None, :]) ** 2, axis=-1))  # (M, 3) AABB half-extents
    lo = np.concatenate([np.minimum(a, b) - rad[:, None], ec - half])
    hi = np.concatenate([np.maximum(a, b) + rad[:, None], ec + half])
    rects = _pixel_rects(lo, hi, cam)

    zbuf = np.full((H, W), np.inf)
    winner = np.full((H, W), -1, dtype=np.int64)
    origin = np.zeros(3)
    for k in range(rects.shape[0]):  # primitives of one body, not particles
        u0, u1, v0, v1 = rects[k]
        if u1 <= u0 or v1 <= v0:
            continue
        d = cam.dirs[v0:v1, u0:u1]
        if k < n_cap:
            tk = ray_capsule_intersect(origin, d, a[k], b[k], rad[k])
        else:
            j = k - n_cap
            tk = ray_ellipsoid_intersect(origin, d, ec[j], erot[j], eax[j])
        zb = zbuf[v0:v1, u0:u1]
        closer = tk < zb
        zb[closer] = tk[closer]
        winner[v0:v1, u0:u1][closer] = k

    image = bg.astype(np.float64)
    labels = np.full((H, W), -1, dtype=np.int32)
    fg = winner >= 0
    if np.any(fg):
        idx = winner[fg]
        labels[fg] = parts[idx]
        p = zbuf[fg][:, None] * cam.dirs[fg]  # (n, 3) hit points, camera frame
        mi = np.searchsorted(mat["parts"], parts[idx])
        code, scale = mat["pattern"][mi], mat["scale"][mi]
        normal = np.empty_like(p)
        mask = np.zeros(idx.shape[0], dtype=bool)

        cap = idx < n_cap
        if np.any(cap):
            k = idx[cap]
            pc, ak = p[cap], a[k]
            u = _safe_axis(b[k] - ak)
            length = np.linalg.norm(b[k] - ak, axis=-1)
            s = _dot(pc - ak, u)
            nrm = pc - (ak + np.clip(s, 0.0, length)[:, None] * u)
            nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), _EPS)
            e1 = ref[k] - _dot(ref[k], u)[:, None] * u
            e1 /= np.maximum(np.linalg.norm(e1, axis=-1, keepdims=True), _EPS)
            e2 = np.cross(u, e1)
            phi = np.arctan2(_dot(nrm, e2), _dot(nrm, e1)) % (2 * np.pi)
            normal[cap] = nrm
            mask[cap] = _capsule_pattern(code[cap], s, phi, rad[k], scale[cap])
        ell = ~cap
        if np.any(ell):
            j = idx[ell] - n_cap
            q = (np.swapaxes(erot[j], 1, 2) @ (p[ell] - ec[j])[..., None])[..., 0]
            nrm = (erot[j] @ (q / eax[j] ** 2)[..., None])[..., 0]
            normal[ell] = nrm / np.linalg.norm(nrm, axis=-1, keepdims=True)
            mask[ell] = _ellipsoid_pattern(code[ell], q, eax[j], scale[ell])

        albedo = np.where(mask[:, None], mat["pattern_color"][mi], mat["base"][mi])
        shade = ambient + diffuse * np.maximum(normal @ L_c, 0.0)
        image[fg] = 255.0 * albedo * shade[:, None]
    depth = zbuf
    return np.clip(image, 0.0, 255.0), labels, depth


def render_frame(
    body: Body3D | Sequence[Body3D],
    camera: Camera,
    background: np.ndarray,
    materials: Mapping[int, Material],
    rng: np.random.Generator | None,
    noise_sigma: float = 2.0,
    gain: float = 1.0,
    light_dir: Sequence[float] = DEFAULT_LIGHT_DIR,
    ambient: float = 0.35,
    diffuse: float = 0.65,
) -> RenderResult:
    """Render one benchmark frame: the person over the background, with sensor effects.

    Shading is Lambertian, ``albedo * (ambient + diffuse * max(0, n . l))``; the albedo is the
    material's base or pattern colour at the hit's body-attached texture coordinates. The
    sensor then applies ``clip(round(gain * image + N(0, noise_sigma^2)))`` per channel.

    Args:
        body: the person, or a list of sub-frame bodies for motion blur (their noise-free
            renders are averaged; labels and depth are those of the middle sub-frame,
            ``body[len(body) // 2]``).
        camera: the camera; ``image_size`` gives ``(W, H)``.
        background: the empty scene ``(H, W, 3)`` uint8 (see ``scene.make_background``).
        materials: ``{part id: Material}`` for every part id in ``body``.
        rng: numpy Generator for the sensor noise (may be ``None`` when ``noise_sigma == 0``).
        noise_sigma: standard deviation of the additive Gaussian noise, grey levels.
        gain: global illumination gain (see ``scene.illumination_gain``); applied to the whole
            frame, background included.
        light_dir: world direction towards the light ``(3,)``.
        ambient: ambient term.
        diffuse: diffuse term.

    Returns:
        :class:`RenderResult` with ``image (H, W, 3)`` uint8, ``labels (H, W)``, ``depth (H, W)``.
    """
    bodies = [body] if isinstance(body, Body3D) else list(body)
    if not bodies or not all(isinstance(x, Body3D) for x in bodies):
        raise TypeError("body must be a Body3D or a non-empty sequence of Body3D")
    if noise_sigma < 0:
        raise ValueError(f"noise_sigma must be >= 0, got {noise_sigma}")
    if noise_sigma > 0 and rng is None:
        raise ValueError("rng (numpy Generator) is required when noise_sigma > 0")
    kw = dict(light_dir=light_dir, ambient=ambient, diffuse=diffuse)
    layers = [render_layers(x, camera, background, materials, **kw) for x in bodies]
    image = layers[0][0] if len(layers) == 1 else np.mean([x[0] for x in layers], axis=0)
    _, labels, depth = layers[len(layers) // 2]
    if gain != 1.0:
        image = image * gain
    if noise_sigma > 0:
        image = image + rng.normal(0.0, noise_sigma, size=image.shape)
    out = np.clip(np.rint(image), 0, 255).astype(np.uint8)
    return RenderResult(out, labels, depth)
