"""Outputs for people: the overlay video and the plots of a tracking run.

Only this module and :mod:`eetorch.data` touch files; matplotlib is imported lazily
(Agg backend, headless).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from pathlib import Path

import cv2
import numpy as np

from eetorch.body.skeleton import STANDARD_JOINTS
from eetorch.camera import Camera
from eetorch.errors import InputError
from eetorch.joints import STANDARD_BONES

log = logging.getLogger(__name__)

BONES = list(STANDARD_BONES)
_BI = [(STANDARD_JOINTS.index(a), STANDARD_JOINTS.index(b)) for a, b in BONES]


def project_numpy(camera: Camera, X: np.ndarray) -> np.ndarray:
    """World points ``(..., 3)`` to pixels ``(..., 2)`` (numpy in, numpy out)."""
    import torch

    t = torch.as_tensor(X, dtype=camera.K.dtype)
    return camera.project(t).numpy()


def draw_skeleton(img: np.ndarray, uv: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Draw standard joints ``uv (10, 2)`` as a stick figure on an RGB image (in place)."""
    if not np.isfinite(uv).all():
        return img
    th = max(1, img.shape[1] // 200)
    for a, b in _BI:
        pa, pb = tuple(int(round(v)) for v in uv[a]), tuple(int(round(v)) for v in uv[b])
        cv2.line(img, pa, pb, color, th, cv2.LINE_AA)
    for p in uv:
        cv2.circle(img, tuple(int(round(v)) for v in p), th + 1, color, -1, cv2.LINE_AA)
    return img


def write_overlay_video(
    path: str | Path,
    frames: Iterable[np.ndarray],
    est: np.ndarray,
    camera: Camera,
    fps: float,
    gt: np.ndarray | None = None,
) -> Path:
    """Overlay video: the estimate (green) on the frames; ground truth (red) in a panel beside.

    Args:
        path: output ``.mp4``.
        frames: RGB uint8 frames ``(H, W, 3)``.
        est: estimated standard joints ``(T, 10, 3)``.
        camera: the sequence camera.
        fps: frame rate.
        gt: ground-truth joints ``(T, 10, 3)`` or ``None``.

    A frame that cannot be read (an :class:`~eetorch.errors.InputError` of the frame source)
    ends the video there, with a warning. H.264 in fragmented MP4 (:mod:`eetorch.data.encode`):
    a file system that takes no more raises :class:`~eetorch.errors.WriteError` naming it.
    """
    from eetorch.data.encode import VideoWriter

    path = Path(path)
    uv_est = project_numpy(camera, est)
    uv_gt = None if gt is None else project_numpy(camera, gt)
    writer = None
    it = iter(frames)
    try:
        for t in range(len(est)):
            try:
                frame = next(it)
            except StopIteration:
                break
            except InputError as err:  # the video ends at an unreadable frame
                log.warning("overlay video stops at frame %d: %s", t, err)
                break
            left = draw_skeleton(frame.copy(), uv_est[t], (0, 255, 0))
            cv2.putText(
                left, f"estimate {t}", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1
            )
            panel = left
            if uv_gt is not None:
                right = draw_skeleton(frame.copy(), uv_gt[t], (255, 0, 0))
                draw_skeleton(right, uv_est[t], (0, 255, 0))
                cv2.putText(
                    right, "truth (red)", (4, 14), cv2.FONT_HERSHEY_SIMPLEX, 0.4, (255, 255, 255), 1
                )
                panel = np.concatenate([left, right], axis=1)
            if writer is None:  # H.264, fragmented: readable up to its last second after any stop
                h, w = panel.shape[:2]
                writer = VideoWriter(path, fps, (w, h))
            writer.write(panel)
    finally:
        if writer is not None:
            writer.close()
    return path


def plot_error(path: str | Path, per_frame_mm: list[float | None], title: str) -> Path:
    """Per-frame mean 3-D joint error (mm) with the lost-frame threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    e = np.array([np.nan if v is None else v for v in per_frame_mm], dtype=float)
    fig, ax = plt.subplots(figsize=(7, 3))
    ax.plot(e, lw=1.2)
    ax.axhline(150, color="r", ls="--", lw=0.8, label="lost (150 mm)")
    ax.set_xlabel("frame")
    ax.set_ylabel("mean 3-D joint error (mm)")
    ax.set_title(title)
    ax.legend(loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_trajectories(
    path: str | Path, est: np.ndarray, gt: np.ndarray | None, fps: float, title: str
) -> Path:
    """x, y, z of head and wrists over time: estimate solid, ground truth dashed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = ("head", "l_wrist", "r_wrist")
    idx = [STANDARD_JOINTS.index(n) for n in names]
    t = np.arange(len(est)) / fps
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True)
    for ax, c in zip(axes, "xyz"):
        k = "xyz".index(c)
        for n, i, col in zip(names, idx, ("C0", "C1", "C2")):
            ax.plot(t, est[:, i, k], color=col, lw=1.2, label=f"{n}")
            if gt is not None:
                ax.plot(t, gt[:, i, k], color=col, lw=1.0, ls="--")
        ax.set_ylabel(f"{c} (m)")
    axes[0].set_title(title + ("  (dashed: ground truth)" if gt is not None else ""))
    axes[0].legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)
