"""Per-frame image features of the likelihood (Sec. 4), computed once and shared by all particles.

* colour: the HSV saturation ``S = (max - min) / max`` (the S channel of kornia's
  ``rgb_to_hsv``, computed alone);
* texture: the Sobel gradient ``(gx, gy)`` of the grey image (ITU-R 601 weights, as OpenCV),
  its length ``beta`` and orientation ``psi = atan2(gy, gx)``;
* background subtraction: a 0/1 foreground mask at a reduced resolution.

Pixel convention (shared with :mod:`eetorch.camera` and OpenCV): the centre of pixel ``(row i,
column j)`` is at the point ``(x, y) = (j, i)``; ``x`` runs along the width, ``y`` down the rows.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor

__all__ = [
    "FrameFeatures",
    "compute_features",
    "saturation",
    "sobel",
    "STACK_CHANNELS",
    "GRADIENTS",
    "foreground_scale",
]

#: Channel order of :attr:`FrameFeatures.stack`.
STACK_CHANNELS = ("saturation", "gx", "gy", "beta")


def _channel(name: str) -> property:
    """The property of :class:`FrameFeatures` that is the map ``name`` ``(H, W)``, a view of
    its ``stack`` at the place :data:`STACK_CHANNELS` gives."""
    i = STACK_CHANNELS.index(name)
    return property(lambda self: self.stack[i])


class FrameFeatures(NamedTuple):
    """Features of one frame.

    Attributes:
        stack: ``(C, H, W)`` the maps of :data:`STACK_CHANNELS`, stacked for ``grid_sample``;
            ``saturation``, ``gx``, ``gy`` and ``beta`` are views of it.
        foreground: ``(h, w)`` 0/1 foreground mask at the reduced resolution, or ``None`` when
            no background image was given (the background term is then zero).

    Properties:
        saturation: ``(H, W)`` HSV saturation in ``[0, 1]``.
        gx: ``(H, W)`` grey-level derivative along ``x`` (columns), in grey units per pixel.
        gy: ``(H, W)`` derivative along ``y`` (rows).
        beta: ``(H, W)`` gradient length ``sqrt(gx^2 + gy^2)``.
        psi: ``(H, W)`` gradient orientation ``atan2(gy, gx)`` in ``(-pi, pi]`` (computed on
            access: the likelihood does not need it per pixel).
    """

    stack: Tensor
    foreground: Tensor | None

    saturation = _channel("saturation")
    gx = _channel("gx")
    gy = _channel("gy")
    beta = _channel("beta")

    @property
    def psi(self) -> Tensor:
        return torch.atan2(self.gy, self.gx)

    @property
    def image_size(self) -> tuple[int, int]:
        """``(width, height)`` of the full-resolution maps."""
        return self.stack.shape[-1], self.stack.shape[-2]

    def to(self, device=None, dtype=None) -> FrameFeatures:
        """Move the maps (the mask keeps its 0/1 values)."""
        fg = None if self.foreground is None else self.foreground.to(device=device, dtype=dtype)
        return FrameFeatures(self.stack.to(device=device, dtype=dtype), fg)


def saturation(image: Tensor, eps: float = 1e-8) -> Tensor:
    """HSV saturation ``(max - min) / max`` of RGB images ``(*, 3, H, W)`` -> ``(*, H, W)``.

    The S channel of ``kornia.color.rgb_to_hsv`` (same ``eps`` guard, 0 for black pixels),
    without computing hue and value, which the likelihood does not use (about 10x cheaper).
    """
    mx = image.amax(-3)
    delta = mx - image.amin(-3)
    return delta / torch.where(mx == 0, torch.ones_like(mx), mx + eps)


GRADIENTS = ("direct", "kornia")


def sobel(grey: Tensor, out: Tensor | None = None) -> Tensor:
    """Normalised 3x3 Sobel derivatives of ``grey (H, W)`` with replicated borders -> ``(2, H, W)``.

    The same values as ``kornia.filters.spatial_gradient(mode="sobel", normalized=True)`` (the
    kernel ``[1, 2, 1]^T [-1, 0, 1] / 8`` along ``x`` and its transpose along ``y``, as OpenCV's
    ``Sobel / 8`` with ``BORDER_REPLICATE``), computed separably by shifted differences of the
    padded image: a few elementwise passes instead of a two-channel convolution.

    Args:
        grey: ``(H, W)`` image.
        out: optional ``(2, H, W)`` output (``gx``, ``gy``).
    """
    H, W = grey.shape
    if out is None:
        out = grey.new_empty((2, H, W))
    p = F.pad(grey[None, None], (1, 1, 1, 1), mode="replicate")[0, 0]  # (H + 2, W + 2)
    dx = p[:, 2:] - p[:, :-2]  # (H + 2, W)
    gx = torch.add(dx[:-2], dx[2:], out=out[0])
    gx.add_(dx[1:-1], alpha=2.0).mul_(0.125)
    dy = p[2:] - p[:-2]  # (H, W + 2)
    gy = torch.add(dy[:, :-2], dy[:, 2:], out=out[1])
    gy.add_(dy[:, 1:-1], alpha=2.0).mul_(0.125)
    return out


def foreground_scale(features: FrameFeatures) -> tuple[float, float]:
    """Exact ``(x, y)`` scale factors between the foreground mask and the full-resolution maps.

    They are ``w / W`` and ``h / H`` (the requested ``bg_scale`` up to rounding of the size).
    A full-resolution point ``u`` maps to ``u' = (u + 0.5) * s - 0.5`` in the mask (pixel-centre
    convention of OpenCV's ``resize`` and :meth:`eetorch.camera.Camera.scaled`).
    """
    if features.foreground is None:
        raise ValueError("features carry no foreground mask")
    h, w = features.foreground.shape
    H, W = features.saturation.shape
    return w / W, h / H


def compute_features(
    image: Tensor,
    background: Tensor | None = None,
    bg_threshold: float = 0.1,
    bg_scale: float = 0.25,
    gradient: str = "direct",
) -> FrameFeatures:
    """Compute the features of one RGB frame.

    Args:
        image: ``(3, H, W)`` float RGB in ``[0, 1]``.
        background: ``(3, H, W)`` image of the empty scene, or ``None``.
        bg_threshold: a mask pixel is foreground where ``max_c |image - background|``, averaged
            down to the reduced resolution, exceeds this value.
        bg_scale: resolution factor of the mask (``h = round(H * bg_scale)``, same for ``w``).
        gradient: ``"direct"`` (:func:`sobel`, the fast path) or ``"kornia"``
            (``kornia.filters.spatial_gradient``, the straightforward path); the same values up
            to rounding.

    Returns:
        The :class:`FrameFeatures`, on the device and in the dtype of ``image``.

    Example:
        >>> f = compute_features(torch.rand(3, 48, 64), torch.rand(3, 48, 64))
        >>> f.stack.shape, f.foreground.shape
        (torch.Size([4, 48, 64]), torch.Size([12, 16]))
    """
    import kornia  # heavy import kept local

    if image.ndim != 3 or image.shape[0] != 3:
        raise ValueError(f"image must be (3, H, W), got {tuple(image.shape)}")
    if not image.is_floating_point():
        raise TypeError(f"image must be a float tensor in [0, 1], got {image.dtype}")
    if background is not None and background.shape != image.shape:
        raise ValueError(
            f"background must have the image's shape {tuple(image.shape)}, "
            f"got {tuple(background.shape)}"
        )
    if not 0 < bg_scale <= 1:
        raise ValueError(f"bg_scale must be in (0, 1], got {bg_scale}")
    if gradient not in GRADIENTS:
        raise ValueError(f"gradient must be one of {GRADIENTS}, got {gradient!r}")
    img = image.unsqueeze(0)
    H, W = image.shape[-2:]
    stack = image.new_empty((len(STACK_CHANNELS), H, W))
    stack[0] = saturation(image)
    grey = kornia.color.rgb_to_grayscale(img)  # (1, 1, H, W), ITU-R 601 weights
    if gradient == "direct":
        sobel(grey[0, 0], out=stack[1:3])
    else:
        g = kornia.filters.spatial_gradient(grey, mode="sobel", order=1, normalized=True)
        stack[1:3] = g[0, 0]
    torch.hypot(stack[1], stack[2], out=stack[3])

    fg = None
    if background is not None:
        size = (max(1, round(H * bg_scale)), max(1, round(W * bg_scale)))
        diff = (image - background.to(image)).abs().amax(0)[None, None]
        if size != (H, W):
            diff = F.interpolate(diff, size=size, mode="area")
        fg = (diff[0, 0] > bg_threshold).to(image.dtype)
    return FrameFeatures(stack, fg)


def image_to_tensor(frame: np.ndarray, dtype: torch.dtype, device) -> Tensor:
    """uint8 RGB ``(H, W, 3)`` to float ``(3, H, W)`` in ``[0, 1]``."""
    return (
        torch.from_numpy(np.ascontiguousarray(frame)).to(device).permute(2, 0, 1).to(dtype) / 255.0
    )
