"""MediaPipe Pose over a whole sequence: detection, the subject followed, the cache.

- :func:`detect_keypoints`: MediaPipe (:class:`eetorch.detect.mediapipe.PoseDetector`, or
  :class:`eetorch.detect.subject.SubjectDetector` to keep to the subject) over frames ->
  :class:`eetorch.detect.mediapipe.Keypoints`.
- :func:`sequence_keypoints`: the same for a sequence directory, cached as a ``.npz``.
- :class:`ReplayDetector`: detections made beforehand served one frame at a time, as a
  detector serves them (what an offline run's stream reads, :mod:`eetorch.session.stream`).

Above both detectors (each one frame at a time), so that neither imports the other's user.
Shapes: as :class:`eetorch.detect.mediapipe.Keypoints` (``T`` frames, 10 standard joints).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from eetorch.detect.mediapipe import (
    CACHE_VERSION,
    Keypoints,
    PoseDetector,
    keypoints_from_landmarks,
)
from eetorch.detect.subject import SubjectDetector
from eetorch.errors import InputError

log = logging.getLogger(__name__)

__all__ = [
    "ReplayDetector",
    "default_keypoint_cache_dir",
    "detect_keypoints",
    "keypoint_cache_key",
    "sequence_keypoints",
]


def detect_keypoints(
    frames: Iterable[np.ndarray],
    *,
    model_complexity: int = 1,
    min_detection_confidence: float = 0.5,
    min_tracking_confidence: float = 0.5,
    smooth_landmarks: bool = True,
    follow_subject: bool = False,
    subject_region: tuple[float, float, float] | None = None,
) -> Keypoints:
    """Run MediaPipe Pose in video mode over frames.

    Video mode (``static_image_mode=False``): the person is detected once and then tracked
    from the previous frame's landmarks, re-detected when tracking confidence drops.

    Args:
        frames: ``T`` frames, each ``(H, W, 3)`` uint8 RGB, all of one size.
        model_complexity: 0 (lite), 1 (full, default, the only one shipped in the wheel) or
            2 (heavy); 0 and 2 need their model file (MediaPipe downloads it).
        min_detection_confidence, min_tracking_confidence, smooth_landmarks: MediaPipe's.
        follow_subject: keep to the subject where another person is in view
            (:class:`eetorch.detect.subject.SubjectDetector`).
        subject_region: the subject's ``(cx, cy, size)`` in frame 0 (pixels; the known first
            pose's :func:`eetorch.detect.subject.region_of_joints`), or ``None``: the first
            person found.

    Returns:
        :class:`Keypoints` of the ``T`` frames.

    Example:
        >>> kp = detect_keypoints(load_sequence(path).frames)  # doctest: +SKIP
        >>> kp.uv.shape, kp.confidence.shape  # doctest: +SKIP
        ((100, 10, 2), (100, 10))
    """
    px: list[np.ndarray] = []
    vis: list[np.ndarray] = []
    world: list[np.ndarray] = []
    elapsed = 0.0
    kw = dict(
        model_complexity=model_complexity,
        min_detection_confidence=min_detection_confidence,
        min_tracking_confidence=min_tracking_confidence,
        smooth_landmarks=smooth_landmarks,
    )
    if follow_subject:
        region = None if subject_region is None else np.asarray(subject_region, dtype=float)
        detector = SubjectDetector(region, **kw)
    else:
        detector = PoseDetector(**kw)
    with detector as pose:
        for img in frames:
            a, b, c, secs = pose.landmarks(img)
            px.append(a)
            vis.append(b)
            world.append(c)
            elapsed += secs
    if pose.size is None:
        raise ValueError("no frames given")
    if follow_subject and pose.recropped:
        log.info(
            "keypoints: %d frames' detection was not the subject; the crop around the subject "
            "found it in %d", pose.recropped, pose.recovered,
        )  # fmt: skip
    return keypoints_from_landmarks(
        np.stack(px), np.stack(vis), np.stack(world), pose.size, elapsed / len(px), pose.settings
    )


# --------------------------------------------------------------------------------------
# Cache
# --------------------------------------------------------------------------------------


def default_keypoint_cache_dir() -> Path:
    """``$EETORCH_CACHE/keypoints`` if set, else ``~/.cache/eetorch/keypoints``."""
    env = os.environ.get("EETORCH_CACHE")
    root = Path(env).expanduser() if env else Path.home() / ".cache" / "eetorch"
    return root / "keypoints"


def _file_stamps(root: Path, seq: Any) -> list[list]:
    """``[name, mtime_ns, size]`` of sequence.json and the frame files or video; for a user's
    video (``seq.path`` the file itself) or frame folder (no sequence.json), of those."""
    if root.is_file():  # a video given with video=PATH
        st = root.stat()
        return [[root.name, st.st_mtime_ns, st.st_size]]
    files = [root / "sequence.json"] if (root / "sequence.json").is_file() else []
    if getattr(seq, "video", None):
        files.append(root / seq.video)
    else:
        files.extend(getattr(seq.frames, "paths", []))
    out = []
    for f in files:
        f = Path(f).resolve()
        st = f.stat()
        out.append([os.path.relpath(f, root), st.st_mtime_ns, st.st_size])
    return out


def keypoint_cache_key(seq: Any, num_frames: int, settings: Mapping[str, Any]) -> str:
    """Hash of the sequence path, frame count, file modification times and settings.

    Args:
        seq: a loaded :class:`eetorch.data.Sequence`.
        num_frames: number of frames detected (the first ``num_frames``).
        settings: detector keywords.

    Returns:
        A 20-hex-digit key.
    """
    root = Path(seq.path).resolve()
    blob = json.dumps(
        {
            "version": CACHE_VERSION,
            "path": str(root),
            "num_frames": int(num_frames),
            "files": _file_stamps(root, seq),
            "settings": dict(settings),
        },
        sort_keys=True,
    )
    return hashlib.sha1(blob.encode()).hexdigest()[:20]


def _detect_defaults() -> dict[str, Any]:
    """The keyword defaults of :func:`detect_keypoints`."""
    import inspect

    return {
        k: p.default
        for k, p in inspect.signature(detect_keypoints).parameters.items()
        if p.kind is inspect.Parameter.KEYWORD_ONLY
    }


def sequence_keypoints(
    sequence: str | os.PathLike | Any,
    *,
    num_frames: int | None = None,
    cache_dir: str | os.PathLike | None = None,
    detect: Callable[..., Keypoints] = detect_keypoints,
    **settings: Any,
) -> Keypoints:
    """MediaPipe keypoints of a sequence, detected once and cached.

    The cache file is ``<cache_dir>/<key>.npz`` with the key of :func:`keypoint_cache_key`
    (resolved sequence path, ``num_frames``, ``[name, mtime_ns, size]`` of ``sequence.json``
    and of every frame file or the video, and the settings with :func:`detect_keypoints`'s
    defaults filled in): editing a frame, changing a setting or the frame count detects
    anew. Files are written atomically, so concurrent
    runs at worst detect twice.

    Args:
        sequence: a sequence directory or a loaded :class:`eetorch.data.Sequence`.
        num_frames: detect the first ``num_frames`` frames (default all).
        cache_dir: default :func:`default_keypoint_cache_dir`.
        detect: the detector, called as ``detect(frames, **settings)`` on a miss.
        **settings: keywords of :func:`detect_keypoints` (e.g. ``model_complexity=1``).

    Returns:
        :class:`Keypoints` of the first ``num_frames`` frames. Detection stops at a frame that
        cannot be read (an :class:`~eetorch.errors.InputError` of the frame source, after
        frame 0): the frames from there on count as without a person, and nothing is cached.
    """
    from eetorch.data import load_sequence

    seq = load_sequence(sequence) if isinstance(sequence, (str, os.PathLike)) else sequence
    T = len(seq) if num_frames is None else int(num_frames)
    if not 1 <= T <= len(seq):
        raise ValueError(f"num_frames must be in 1..{len(seq)}, got {num_frames}")
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_keypoint_cache_dir()
    # defaults filled in: naming a default setting or not is the same detection
    key_settings = {**_detect_defaults(), **settings}
    path = root / f"{keypoint_cache_key(seq, T, key_settings)}.npz"
    if path.is_file():
        try:
            return Keypoints.load(path)
        except Exception as e:  # a corrupt file: detect again and overwrite it
            log.warning("ignoring unreadable keypoint cache %s (%s)", path, e)
    log.info("detecting MediaPipe keypoints of %s (%d frames)", seq.path, T)
    unreadable: list[InputError] = []

    def frames():
        for i in range(T):
            try:
                img = seq.frames[i]
            except InputError as err:  # detections stop here; tracking stops here too
                if i == 0:
                    raise
                log.warning("keypoints: detections stop at an unreadable frame (%s)", err)
                unreadable.append(err)
                return
            yield img

    kp = detect(frames(), **settings)
    if unreadable:  # not cached: frames after it count as without a person
        return _padded(kp, T)
    kp.save(path)
    return kp


def _padded(kp: Keypoints, T: int) -> Keypoints:
    """``kp`` extended to ``T`` frames without a person (NaN positions, zero confidence)."""
    n = T - len(kp)

    def pad(a: np.ndarray, value) -> np.ndarray:
        return np.concatenate([a, np.full((n, *a.shape[1:]), value, dtype=a.dtype)])

    return replace(
        kp,
        uv=pad(kp.uv, np.nan),
        confidence=pad(kp.confidence, 0),
        detected=pad(kp.detected, False),
        landmarks_px=pad(kp.landmarks_px, np.nan),
        visibility=pad(kp.visibility, 0),
        landmarks_world=pad(kp.landmarks_world, np.nan),
    )


class ReplayDetector:
    """Detections made beforehand (a sequence's, :func:`sequence_keypoints`), served as a
    detector serves them: each call returns the next frame's :class:`Keypoints` (one frame,
    ``Keypoints.rows``), whatever the frame given; so an offline run goes through the same
    stream as a live one (:func:`eetorch.session.stream.run_stream`) without detecting again.

    Args:
        detections: ``T`` frames of detections, frame 0 first.

    Raises:
        IndexError: on a call after the ``T``-th (more frames than were detected).
    """

    def __init__(self, detections: Keypoints) -> None:
        self.detections = detections
        self.t = 0

    def __call__(self, frame: np.ndarray | None = None) -> Keypoints:
        t = self.t
        if t >= len(self.detections):
            raise IndexError(f"ReplayDetector: frame {t} asked, {len(self.detections)} detected")
        self.t = t + 1
        return self.detections.rows(t, t + 1)

    def close(self) -> None:
        """Nothing to release (the interface of the live detectors)."""
