"""A user's own recording as a session's input: the camera of the configuration and the start
pose found in its first frames.

:func:`find_start` finds the start (camera, pose) in any frames, a video's or a live camera's
first ones; :func:`video_sequence` makes a video (:func:`eetorch.data.video.open_frames`) a
:class:`~eetorch.data.Sequence` with that start (:func:`eetorch.session.init.initialise`); the
background plate is ``None`` and ground truth is absent.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.data.sequence import Sequence
from eetorch.data.video import camera_from_config, open_frames
from eetorch.errors import ConfigError

__all__ = ["find_start", "video_sequence"]


def find_start(
    frames,
    camera: Mapping[str, Any],
    subject: Mapping[str, Any],
    init,
    fit,
    *,
    background: np.ndarray | None = None,
    likelihood=None,
    where: str = "video",
):
    """The camera of ``conf/run.yaml`` ``camera`` and the start pose found in the first
    frame(s) (:func:`eetorch.session.init.initialise`), for any frames: a video's, or a live
    camera's first frame.

    Args:
        frames: indexable uint8 RGB frames ``(H, W, 3)`` (a list of one frame will do for
            ``init=keypoints``).
        camera, subject, init, fit, likelihood: as in :func:`video_sequence`.
        background: the empty-scene estimate (the silhouette methods need one).
        where: names the input in messages.

    Returns:
        The :class:`eetorch.session.init.Initialisation`, ``details["camera_source"]`` ``"file"`` or
        ``"hfov"``.
    """
    from eetorch.session.init import initialise

    size = getattr(frames, "image_size", None)
    if size is None:
        size = (np.shape(frames[0])[1], np.shape(frames[0])[0])
    cam, cam_source = camera_from_config(camera, tuple(size))
    pitch = camera.get("pitch_deg")
    found = initialise(
        frames,
        init,
        cam,
        float(subject.get("height", 1.70)),
        fit,
        background=background,
        pitch_deg=None if pitch is None else float(pitch),
        likelihood=likelihood,
        where=where,
    )
    found.details["camera_source"] = cam_source
    return found


def video_sequence(
    path: str | Path,
    camera: Mapping[str, Any],
    subject: Mapping[str, Any],
    init,
    fit,
    *,
    background: str = "median",
    background_samples: int = 25,
    likelihood=None,
    fps: float | None = None,
) -> tuple[Sequence, Any]:
    """A user's video as a :class:`~eetorch.data.Sequence` with the initial pose found.

    Args:
        path: video file or frame folder.
        camera: ``conf/run.yaml`` ``camera`` (file, hfov_deg, height, pitch_deg).
        subject: ``conf/run.yaml`` ``subject`` (height).
        init: :class:`eetorch.session.init.InitConfig`.
        fit: builds the body from standard joints (``build.build_subject``).
        background: ``median`` (the empty scene estimated from the video) or ``none``.
        background_samples: frames of the median.
        likelihood: :class:`~eetorch.likelihood.LikelihoodConfig` (foreground settings).
        fps: override of the frame rate.

    Returns:
        ``(sequence, initialisation)``: ``sequence.background`` is ``None`` (no plate; the
        tracker estimates the scene as the initialisation did), ``gt_joints`` ``None``,
        ``initial_joints`` and ``camera`` those found (:class:`eetorch.session.init.Initialisation`).
    """
    from eetorch.background import median_background

    frames, rate = open_frames(path, fps)
    bg = None
    if background not in ("median", "none", "auto"):
        raise ConfigError(
            f"sequence.background={background} needs a plate; a video has none (use median)"
        )
    if init.method != "keypoints":
        bg = median_background(frames, int(background_samples))
    found = find_start(
        frames, camera, subject, init, fit, background=bg, likelihood=likelihood, where=str(path)
    )
    p = Path(path)
    seq = Sequence(
        path=p,
        name=p.stem if p.is_file() else p.name,
        fps=rate,
        image_size=frames.image_size,
        num_frames=len(frames),
        camera=found.camera,
        camera_dict={
            "K": found.camera.K.tolist(),
            "R": found.camera.R.tolist(),
            "t": found.camera.t.tolist(),
            "dist": found.camera.dist.tolist(),
        },
        initial_joints=found.joints,
        frames=frames,
        background=None,
        gt_joints=None,
        video=p.name if p.is_file() else None,
        metadata={"source": "video", "init": found.summary()},
    )
    return seq, found
