"""A user's own recording, read: its frames and the camera of the configuration.

:func:`open_frames` opens a video file (anything OpenCV reads) or a folder of image files
(sorted by name) as a lazy :class:`~eetorch.data.FrameSource`, with the frame count and
frame rate checked; :func:`camera_from_config` gives the camera (a calibration file, or the
scene assumption of :func:`eetorch.camera.scene_camera` from a field of view and a camera
height). The start pose found in the first frames, and the video as a sequence, are
:mod:`eetorch.session.video`'s.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eetorch.camera import Camera
from eetorch.data.sequence import FrameSource, ImageFolderFrames, VideoFrames
from eetorch.errors import ConfigError, InputError

__all__ = [
    "IMAGE_SUFFIXES",
    "VideoInputError",
    "camera_from_config",
    "open_frames",
]

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


class VideoInputError(InputError):
    """A video or frame folder cannot be used; the message names the path and the problem."""


def _video_frames(path: Path) -> tuple[FrameSource, float]:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoInputError(f"{path}: OpenCV cannot open this video (unknown or corrupt format)")
    try:
        w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
        h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        ok, img = cap.read()
        if not ok or img is None:
            raise VideoInputError(f"{path}: the video has no decodable frame")
        if n > 1:  # the header's count: check that its last frame decodes, else count
            cap.set(cv2.CAP_PROP_POS_FRAMES, float(n - 1))
            ok, _ = cap.read()
        if n < 1 or not ok:
            cap.release()
            cap = cv2.VideoCapture(str(path))
            n = 0
            while cap.grab():
                n += 1
    finally:
        cap.release()
    if n < 1:
        raise VideoInputError(f"{path}: the video has no frames")
    if (w, h) != (img.shape[1], img.shape[0]):
        w, h = img.shape[1], img.shape[0]
    if not (math.isfinite(fps) and fps > 0):
        fps = 25.0
    return VideoFrames(path, n, (w, h)), fps


def open_frames(path: str | Path, fps: float | None = None) -> tuple[FrameSource, float]:
    """A video file or a folder of images as a lazy frame source, with its frame rate.

    Args:
        path: a video file OpenCV reads, or a folder of image files (:data:`IMAGE_SUFFIXES`,
            sorted by name, all of one size).
        fps: frames per second; ``None``: the video's own (25 for a folder or a video
            without a rate).

    Returns:
        ``(frames, fps)``.

    Raises:
        VideoInputError: missing path, no frames, unreadable first frame.
    """
    p = Path(path).expanduser()
    if not p.exists():
        raise VideoInputError(f"{p}: no such video file or frame folder (video=...)")
    if p.is_dir():
        files = sorted(f for f in p.iterdir() if f.suffix.lower() in IMAGE_SUFFIXES and f.is_file())
        if not files:
            raise VideoInputError(
                f"{p}: the folder holds no image files ({', '.join(IMAGE_SUFFIXES)})"
            )
        img = cv2.imread(str(files[0]), cv2.IMREAD_COLOR)
        if img is None:
            raise VideoInputError(f"{files[0]}: not a readable image (first frame)")
        src: FrameSource = ImageFolderFrames(files, (img.shape[1], img.shape[0]))
        rate = 25.0
    else:
        src, rate = _video_frames(p)
    if fps is not None:
        if not (isinstance(fps, (int, float)) and math.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps must be a positive number of frames per second, got {fps!r}")
        rate = float(fps)
    return src, rate


def camera_from_config(cam: Mapping[str, Any], image_size: tuple[int, int]) -> tuple[Camera, str]:
    """The scene camera from ``conf/run.yaml`` ``camera`` and the image size.

    ``camera.file`` (a calibration file read by :func:`eetorch.data.calibration.read_camera`)
    gives the intrinsics and distortion; otherwise ``camera.hfov_deg`` does. The camera is
    placed by the scene assumption (:func:`eetorch.session.init.scene_camera`) at ``camera.height``
    with ``camera.pitch_deg`` (``None``: found by the initialisation; 0 until then).

    Returns:
        ``(camera float64, source)`` with source ``"file"`` or ``"hfov"``.
    """
    from eetorch.camera import intrinsics_from_hfov, scene_camera

    dist = None
    if cam.get("file"):
        K, dist = _calibration(Path(str(cam["file"])).expanduser(), image_size, cam.get("name"))
        source = "file"
    else:
        K = intrinsics_from_hfov(image_size, float(cam.get("hfov_deg", 60.0)))
        source = "hfov"
    pitch = cam.get("pitch_deg")
    return scene_camera(K, image_size, float(cam.get("height", 1.2)), pitch or 0.0, dist), source


def _calibration(
    path: Path, image_size: tuple[int, int], name: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Intrinsics ``K (3, 3)`` and distortion ``(5,)`` of a calibration file (scaled to the
    video's size when calibrated at another size of the same aspect ratio); its extrinsics,
    if any, are not used: the scene assumption places the camera."""
    from eetorch.data.calibration import read_camera

    cam = read_camera(path, None if name is None else str(name), tuple(image_size))
    return cam.K.detach().cpu().double().numpy(), cam.dist.detach().cpu().double().numpy()
