"""Pinhole camera of the shared sequence format (OpenCV convention).

A world point ``X`` maps to camera coordinates ``x_c = R @ X + t`` and to pixels
``u = K @ x_c / x_c[2]``, with optional OpenCV lens distortion ``(k1, k2, p1, p2, k3)``
applied to the normalised coordinates before ``K``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch
from torch import Tensor

from eetorch.errors import ConfigError


@dataclass(frozen=True)
class Camera:
    """A calibrated pinhole camera.

    Attributes:
        K: intrinsics ``(3, 3)``.
        R: world-to-camera rotation ``(3, 3)``.
        t: world-to-camera translation ``(3,)``.
        dist: OpenCV distortion ``(5,)`` (``k1 k2 p1 p2 k3``).
        image_size: ``(width, height)`` in pixels.
    """

    K: Tensor
    R: Tensor
    t: Tensor
    dist: Tensor
    image_size: tuple[int, int]

    @classmethod
    def from_arrays(
        cls,
        K,
        R,
        t,
        dist=None,
        image_size: tuple[int, int] = (320, 240),
        dtype: torch.dtype = torch.float32,
        device: torch.device | str | None = None,
    ) -> Camera:
        """Build from nested lists or arrays (as read from ``sequence.json``)."""

        def as_t(x, shape):
            return torch.as_tensor(x, dtype=dtype, device=device).reshape(shape)

        d = torch.zeros(5, dtype=dtype, device=device) if dist is None else as_t(dist, (5,))
        return cls(as_t(K, (3, 3)), as_t(R, (3, 3)), as_t(t, (3,)), d, tuple(image_size))

    def to(self, device=None, dtype=None) -> Camera:
        """Move every tensor to ``device`` and ``dtype``."""
        f = lambda x: x.to(device=device, dtype=dtype)  # noqa: E731
        return replace(self, K=f(self.K), R=f(self.R), t=f(self.t), dist=f(self.dist))

    def scaled(self, factor: float) -> Camera:
        """The same camera for an image resized by ``factor`` (e.g. 0.5 for half resolution).

        Pixel centres follow OpenCV's resize convention: ``u' = (u + 0.5) * f - 0.5``.
        """
        S = torch.diag(
            torch.tensor([factor, factor, 1.0], dtype=self.K.dtype, device=self.K.device)
        )
        K = S @ self.K
        K = K.clone()
        K[0, 2] += 0.5 * factor - 0.5
        K[1, 2] += 0.5 * factor - 0.5
        w, h = self.image_size
        return replace(self, K=K, image_size=(round(w * factor), round(h * factor)))

    @property
    def center(self) -> Tensor:
        """Optical centre in world coordinates ``(3,)``."""
        return -self.R.T @ self.t

    def world_to_camera(self, X: Tensor) -> Tensor:
        """World points ``(..., 3)`` to camera coordinates ``(..., 3)``."""
        return X @ self.R.T + self.t

    def project(self, X: Tensor) -> Tensor:
        """World points ``(..., 3)`` to pixel coordinates ``(..., 2)``.

        Points behind the camera are clamped to a small positive depth so that the
        result stays finite (they land far outside the image).
        """
        xc = self.world_to_camera(X)
        z = xc[..., 2:3].clamp_min(1e-6)
        xn = xc[..., :2] / z
        if bool(torch.any(self.dist != 0)):
            xn = self._distort(xn)
        return xn @ self.K[:2, :2].T + self.K[:2, 2]

    def _distort(self, xn: Tensor) -> Tensor:
        k1, k2, p1, p2, k3 = self.dist.unbind()
        x, y = xn[..., 0], xn[..., 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return torch.stack([xd, yd], dim=-1)

    def project_and_jacobian(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """Pixels ``(..., 2)`` of world points ``X (..., 3)`` and their Jacobian ``(..., 2, 3)``.

        ``d u / d X = K_2x2 (d x_d / d x_n) (d x_n / d x_c) R`` with ``x_n = x_c[:2] / z``
        and ``x_d`` the distorted normalised coordinates (identity without distortion); the
        same clamp of the depth as :meth:`project` (its Jacobian there is that of the
        clamped point). Tested against autograd.
        """
        xc = self.world_to_camera(X)
        z = xc[..., 2:3].clamp_min(1e-6)
        xn = xc[..., :2] / z
        zi = 1.0 / z[..., 0]
        zero = torch.zeros_like(zi)
        dn = torch.stack(  # d x_n / d x_c: (..., 2, 3)
            [
                torch.stack([zi, zero, -xn[..., 0] * zi], -1),
                torch.stack([zero, zi, -xn[..., 1] * zi], -1),
            ],
            -2,
        )
        if bool(torch.any(self.dist != 0)):
            dn = self._distortion_jacobian(xn) @ dn
            xn = self._distort(xn)
        A = self.K[:2, :2]
        return xn @ A.T + self.K[:2, 2], A @ dn @ self.R

    def _distortion_jacobian(self, xn: Tensor) -> Tensor:
        """``d x_d / d x_n`` ``(..., 2, 2)`` of :meth:`_distort`."""
        k1, k2, p1, p2, k3 = self.dist.unbind()
        x, y = xn[..., 0], xn[..., 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
        dr = 2.0 * (k1 + 2 * k2 * r2 + 3 * k3 * r2 * r2)  # d radial / d r2, times 2
        xx = radial + x * x * dr + 2 * p1 * y + 6 * p2 * x
        xy = x * y * dr + 2 * p1 * x + 2 * p2 * y
        yx = x * y * dr + 2 * p1 * x + 2 * p2 * y
        yy = radial + y * y * dr + 6 * p1 * y + 2 * p2 * x
        return torch.stack([torch.stack([xx, xy], -1), torch.stack([yx, yy], -1)], -2)

    def depth(self, X: Tensor) -> Tensor:
        """Depth along the optical axis of world points ``(..., 3)`` -> ``(...)``."""
        return self.world_to_camera(X)[..., 2]


def camera_arrays(camera: Camera | Mapping[str, Any]) -> tuple[np.ndarray, ...]:
    def arr(x):
        if hasattr(x, "detach"):
            x = x.detach().cpu().numpy()
        return np.asarray(x, dtype=np.float64)

    if isinstance(camera, Mapping):
        dist = camera.get("dist")
        return (
            arr(camera["K"]).reshape(3, 3),
            arr(camera["R"]).reshape(3, 3),
            arr(camera["t"]).reshape(3),
            np.zeros(5) if dist is None else arr(dist).reshape(5),
        )
    return arr(camera.K), arr(camera.R), arr(camera.t), arr(camera.dist)


def project_points(camera: Camera | Mapping[str, Any], X: np.ndarray) -> np.ndarray:
    """Project world points to pixels, as :meth:`eetorch.camera.Camera.project` does.

    ``x_c = R X + t``, normalised coordinates ``x_c[:2] / max(x_c[2], 1e-6)``, OpenCV
    distortion ``(k1, k2, p1, p2, k3)``, then ``K``.

    Args:
        camera: a :class:`~eetorch.camera.Camera` or a dict with ``K, R, t`` (and ``dist``).
        X: ``(..., 3)`` world points.

    Returns:
        ``(..., 2)`` pixel coordinates.
    """
    K, R, t, dist = camera_arrays(camera)
    X = np.asarray(X, dtype=np.float64)
    if X.shape[-1] != 3:
        raise ValueError(f"X must have shape (..., 3), got {X.shape}")
    xc = X @ R.T + t
    xn = xc[..., :2] / np.maximum(xc[..., 2:3], 1e-6)
    if np.any(dist != 0):
        k1, k2, p1, p2, k3 = dist
        x, y = xn[..., 0], xn[..., 1]
        r2 = x * x + y * y
        radial = 1 + k1 * r2 + k2 * r2**2 + k3 * r2**3
        xn = np.stack(
            [
                x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
                y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
            ],
            axis=-1,
        )
    return xn @ K[:2, :2].T + K[:2, 2]


def detection_rays(camera: Camera, uv: np.ndarray) -> np.ndarray:
    """Normalised, undistorted image coordinates ``(..., 2)`` of pixels ``uv (..., 2)`` (NaN kept)."""
    import cv2

    pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
    K = camera.K.detach().cpu().double().numpy()
    dist = camera.dist.detach().cpu().double().numpy()
    good = np.isfinite(pts).all(-1)[:, 0]
    out = np.full(pts.shape, np.nan)
    if good.any():
        out[good] = cv2.undistortPoints(pts[good], K, dist)
    return out.reshape(np.shape(uv))


def intrinsics_from_hfov(image_size: tuple[int, int], hfov_deg: float) -> np.ndarray:
    """``K (3, 3)`` of a pinhole with horizontal field of view ``hfov_deg`` over the width.

    Principal point at the image centre ``((W - 1) / 2, (H - 1) / 2)`` (pixel centres at
    integers), square pixels: ``f = (W / 2) / tan(hfov / 2)``.
    """
    if not 1.0 <= float(hfov_deg) <= 170.0:
        raise ConfigError(f"camera.hfov_deg must be in [1, 170] degrees, got {hfov_deg!r}")
    w, h = image_size
    f = 0.5 * w / math.tan(math.radians(float(hfov_deg)) / 2.0)
    return np.array([[f, 0.0, (w - 1) / 2.0], [0.0, f, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def level_rotation(pitch_rad: float) -> np.ndarray:
    """World-to-camera rotation of a camera looking along world ``+y`` pitched up by ``pitch``."""
    s, c = math.sin(pitch_rad), math.cos(pitch_rad)
    return np.array([[1.0, 0.0, 0.0], [0.0, s, -c], [0.0, c, s]])


def scene_camera(
    K: np.ndarray,
    image_size: tuple[int, int],
    height: float,
    pitch_deg: float = 0.0,
    dist: np.ndarray | None = None,
) -> Camera:
    """The camera of the scene assumption (module docstring), float64 on the CPU.

    Args:
        K: ``(3, 3)`` intrinsics.
        image_size: ``(width, height)`` pixels.
        height: optical centre above the floor (m).
        pitch_deg: tilt of the optical axis, positive up.
        dist: ``(5,)`` OpenCV distortion or ``None``.
    """
    if not 0.05 <= float(height) <= 20.0:
        raise ConfigError(
            f"camera.height must be in metres above the floor (0.05-20), got {height!r}"
        )
    R = level_rotation(math.radians(float(pitch_deg)))
    C = np.array([0.0, 0.0, float(height)])
    return Camera.from_arrays(K, R, -R @ C, dist, tuple(image_size), dtype=torch.float64)
