"""What the lab-data converters share: the world's up axis, time alignment, video frames and
writing one camera's sequence.

World frame. The sequence format's world is z-up, metres. A lab whose up axis is another
one (``up="y"``: a y-up lab, ``up="-z"`` ...) is rotated by :func:`up_rotation`, the
smallest proper rotation taking that axis to ``+z``; points and cameras are rotated
together (``X' = M X``, ``R' = R M^T``, ``t' = t``), so every projection is unchanged.
``up="auto"`` (:func:`detect_up`) takes the signed axis closest to the mean pelvis-to-thorax
direction of the ground truth (people stand upright most of the time). The floor is not
moved: the format does not require ``z = 0`` at the floor.

Time. Video frame ``i`` is at ``i / fps``; 3-D sample ``k`` at its own time plus an
optional offset. :func:`align_to_frames` gives every frame the nearest sample within half a
frame interval, else NaN (so a 30 Hz capture under a 60 fps video fills every other frame).

Index. :func:`update_suite` lists converted sequences in ``OUT/suite.json`` with tags
(``converter``, ``trial``, ``camera``, ``keypoint_set`` ...), which ``python -m eetorch.run -m
dataset.root=OUT`` and ``python -m eetorch.report --group-by camera`` pick up
(:func:`eetorch.sweep.sequence_tags`).

Frames. The video is decoded once with OpenCV and written as image files (or re-encoded,
``frames="mp4"``), so that frame ``i`` of the sequence is exactly the ``i``-th frame OpenCV
decodes, whatever the container's seek accuracy. The sequence starts at the first video
frame whose ground truth has all ten standard joints (its pose is the initial pose, taken
by the format from ``joints3d.npz`` frame 0); earlier frames are dropped and the offset is
kept in ``source.json``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eetorch.data.calibration import Calibration
from eetorch.data.sequence import STANDARD_JOINTS, write_sequence
from eetorch.errors import InputError

__all__ = [
    "UP_AXES",
    "FrameOptions",
    "add_tags",
    "align_to_frames",
    "count_video_frames",
    "detect_up",
    "find_videos",
    "first_complete",
    "import_reader",
    "read_video_frames",
    "rotate_camera",
    "up_rotation",
    "update_suite",
    "video_info",
    "write_camera_sequence",
    "write_marker_sequence",
]

UP_AXES: tuple[str, ...] = ("auto", "x", "y", "z", "-x", "-y", "-z")
"""Values of the ``up`` option."""

_VIDEO_EXTS = (".mp4", ".avi", ".mov", ".mkv", ".m4v", ".webm", ".mpg", ".mpeg")


# ----------------------------------------------------------------------------- world frame


def import_reader(module: str, path: Path, what: str):
    """Check that the ``what`` file ``path`` exists and import its optional reader of the
    ``convert`` extra (``ezc3d``, ``cdflib``).

    Raises:
        InputError: no such file, or the reader is not installed (the message names ``path``
            and the install command).
    """
    import importlib

    if not path.is_file():
        raise InputError(f"{path}: {what} file not found")
    try:
        return importlib.import_module(module)
    except ImportError:
        raise InputError(
            f'{path}: reading {what} needs {module} (pip install -e ".[convert]")'
        ) from None


def up_rotation(up: str) -> np.ndarray:
    """The rotation ``M`` ``(3, 3)`` with ``M @ a = +z`` for the lab's up axis ``a``.

    ``"z"``: identity; ``"y"``: ``+90`` degrees about ``x`` (the BVH convention,
    ``(x, y, z) -> (x, -z, y)``); ``"x"``: ``-90`` degrees about ``y``; a ``"-"`` axis turns
    by the opposite angle (``"-z"``: ``180`` degrees about ``x``).
    """
    axes = {
        "z": np.eye(3),
        "y": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
        "-y": np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
        "x": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
        "-x": np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
        "-z": np.diag([1.0, -1.0, -1.0]),
    }
    if up not in axes:
        raise InputError(f"up must be one of {', '.join(UP_AXES)}, got {up!r}")
    return axes[up]


def detect_up(joints: np.ndarray, where: str = "") -> str:
    """The signed axis nearest the mean pelvis-to-thorax direction of ``joints``.

    Args:
        joints: ``(T, 10, 3)`` standard joints (NaN allowed).

    Raises:
        InputError: no frame has both pelvis and thorax.
    """
    d = joints[:, STANDARD_JOINTS.index("thorax")] - joints[:, STANDARD_JOINTS.index("pelvis")]
    d = d[np.all(np.isfinite(d), axis=1)]
    if d.shape[0] == 0:
        raise InputError(f"{where}: no frame has pelvis and thorax, cannot detect up; pass up=")
    m = d.mean(axis=0)
    k = int(np.argmax(np.abs(m)))
    return ("" if m[k] > 0 else "-") + "xyz"[k]


def rotate_camera(camera: Mapping[str, Any], M: np.ndarray) -> dict[str, list]:
    """The camera of a world rotated by ``M`` (``X' = M X``): ``R' = R M^T``, ``t' = t``."""
    R = np.asarray(camera["R"], dtype=np.float64) @ np.asarray(M).T
    out = {k: np.asarray(v, dtype=np.float64).tolist() for k, v in camera.items()}
    out["R"] = R.tolist()
    return out


# ----------------------------------------------------------------------------- time


def align_to_frames(
    sample_times: np.ndarray, values: np.ndarray, frame_times: np.ndarray, tol: float
) -> tuple[np.ndarray, np.ndarray]:
    """For each frame, the nearest sample within ``tol`` seconds, else NaN.

    Args:
        sample_times: ``(N,)`` increasing sample times, seconds.
        values: ``(N, ...)`` samples.
        frame_times: ``(T,)`` frame times, seconds.
        tol: largest accepted time difference (half a frame interval).

    Returns:
        ``(T, ...)`` aligned values and ``(T,)`` the sample index used (``-1``: none).
    """
    st = np.asarray(sample_times, dtype=np.float64)
    ft = np.asarray(frame_times, dtype=np.float64)
    hi = np.clip(np.searchsorted(st, ft), 1, len(st) - 1) if len(st) > 1 else np.zeros(len(ft), int)
    lo = np.maximum(hi - 1, 0)
    pick = np.where(np.abs(st[lo] - ft) <= np.abs(st[hi] - ft), lo, hi)
    ok = np.abs(st[pick] - ft) <= tol + 1e-9
    idx = np.where(ok, pick, -1)
    out = np.full((len(ft), *values.shape[1:]), np.nan)
    out[ok] = values[pick[ok]]
    return out, idx


def first_complete(joints: np.ndarray) -> int | None:
    """Index of the first frame of ``(T, 10, 3)`` with all joints finite, or ``None``."""
    ok = np.all(np.isfinite(joints), axis=(1, 2))
    return int(np.argmax(ok)) if ok.any() else None


# ----------------------------------------------------------------------------- video


def _open(path: Path) -> cv2.VideoCapture:
    if not path.is_file():
        raise InputError(f"{path}: video file not found")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise InputError(f"{path}: unreadable video (OpenCV cannot open it)")
    return cap


def video_info(path: str | os.PathLike) -> tuple[float, tuple[int, int]]:
    """``(fps, (width, height))`` of a video as its container states them (fps may be 0)."""
    cap = _open(Path(path))
    try:
        fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
        size = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
    finally:
        cap.release()
    return (fps if math.isfinite(fps) else 0.0), size


def count_video_frames(path: str | os.PathLike) -> int:
    """The number of frames OpenCV can read (grabbed, not decoded; the container's count is
    not trusted).

    Raises:
        InputError: missing or unreadable video, or no frame.
    """
    p = Path(path)
    cap = _open(p)
    n = 0
    try:
        while cap.grab():
            n += 1
    finally:
        cap.release()
    if n == 0:
        raise InputError(f"{p}: the video has no readable frame")
    return n


def read_video_frames(
    path: str | os.PathLike, start: int = 0, count: int | None = None, step: int = 1
) -> Iterator[np.ndarray]:
    """Decode frames ``start, start + step, ...`` (``count`` of them, or to the end) as
    ``(H, W, 3)`` uint8 RGB, in order; the frames between are grabbed, not decoded."""
    p = Path(path)
    cap = _open(p)
    last = None if count is None else start + (count - 1) * step
    try:
        i = 0
        while last is None or i <= last:
            keep = i >= start and (i - start) % step == 0
            if keep:
                ok, img = cap.read()
            else:
                ok = cap.grab()
            if not ok:
                if count is not None:
                    raise InputError(f"{p}: cannot decode video frame {i}")
                return
            if keep:
                yield cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
            i += 1
    finally:
        cap.release()


def find_videos(folder: Path) -> list[Path]:
    """The video files of a folder, sorted by name."""
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in _VIDEO_EXTS and p.is_file())


# ----------------------------------------------------------------------------- writing


@dataclass(frozen=True)
class FrameOptions:
    """How a converter writes a camera's frames.

    Attributes:
        fps: the video's frame rate (``None``: the container's).
        max_frames: keep at most this many frames (from the first complete one).
        frames: ``"jpg"`` or ``"png"`` image files, or ``"mp4"`` (re-encoded, lossy).
        overwrite: replace an existing sequence.
        every: keep every ``every``-th video frame (the sequence's rate is the video's
            divided by it).
    """

    fps: float | None = None
    max_frames: int | None = None
    frames: str = "jpg"
    overwrite: bool = False
    every: int = 1


def write_camera_sequence(
    out: Path,
    *,
    name: str,
    video: Path,
    calibration: Calibration,
    world_from_lab: np.ndarray,
    sample_times: np.ndarray,
    joints: np.ndarray,
    options: FrameOptions = FrameOptions(),
    source: Mapping[str, Any] | None = None,
    tags: Mapping[str, Any] | None = None,
    frame_npz: Mapping[str, Mapping[str, np.ndarray]] | None = None,
    end_with_3d: bool = False,
) -> Path:
    """Write one camera's sequence: the video's frames, the camera, aligned ground truth.

    Args:
        out: the sequence directory.
        name: the sequence name.
        video: the camera's video file.
        calibration: the camera in the lab frame (scaled to the video's size,
            :meth:`~eetorch.data.Calibration.for_image_size`).
        world_from_lab: ``(3, 3)`` rotation of the lab to the z-up world (:func:`up_rotation`).
        sample_times: ``(N,)`` times of the 3-D samples on the video's clock, seconds.
        joints: ``(N, 10, 3)`` standard joints, world metres (already rotated), NaN where
            unknown.
        options: frame rate, length, storage of the frames, overwriting, frame step.
        source: provenance written to ``source.json`` (the alignment is added).
        tags: written as ``tags`` into ``sequence.json`` (for ``dataset.where`` and the
            report's ``--group-by``).
        frame_npz: extra ``.npz`` files of per-frame data, ``{file: {key: array}}``, each
            array indexed by *video* frame on its first axis; they are cut to the frames the
            sequence keeps (NaN past an array's end). String arrays (names) are stored as
            they are.
        end_with_3d: end the sequence at the last kept frame with any 3-D (data sets
            whose videos run a few frames past the capture).

    Raises:
        InputError: unreadable video, unknown frame rate, no video frame with a complete
            3-D pose, a calibration of another aspect ratio.
    """
    rate, size = video_info(video)
    rate = float(options.fps) if options.fps else rate
    if not rate > 0:
        raise InputError(f"{video}: the video states no frame rate; pass --fps")
    if options.frames not in ("jpg", "png", "mp4"):
        raise InputError(f"frames must be jpg, png or mp4, got {options.frames!r}")
    step = int(options.every)
    if step < 1:
        raise InputError(f"every must be an integer >= 1, got {options.every!r}")
    cam = calibration.for_image_size(size)
    camera = rotate_camera(
        {k: getattr(cam, k).numpy() for k in ("K", "R", "t", "dist")}, world_from_lab
    )
    n_video = count_video_frames(video)
    frame_times = np.arange(n_video) / rate
    gt, idx = align_to_frames(sample_times, joints, frame_times, 0.5 / rate)
    start = first_complete(gt)
    if start is None:
        raise InputError(
            f"{video}: no video frame has 3-D for all ten standard joints within half a frame "
            f"({len(sample_times)} samples at {sample_times[0]:.3f}..{sample_times[-1]:.3f} s, "
            f"{n_video} frames at {rate:g} fps)"
        )
    kept = np.arange(start, n_video, step)
    if end_with_3d:
        has = np.any(np.isfinite(gt[kept]), axis=(1, 2))
        kept = kept[: int(np.nonzero(has)[0][-1]) + 1]
    if options.max_frames is not None:
        kept = kept[: int(options.max_frames)]
    n = len(kept)
    gt = gt[kept]
    write_sequence(
        out,
        name=name,
        fps=rate / step,
        camera=camera,
        frames=read_video_frames(video, start, n, step),
        joints3d=gt,
        joint_names=STANDARD_JOINTS,
        video="video.mp4" if options.frames == "mp4" else None,
        extra_npz=_frame_arrays(frame_npz, kept),
        frame_format="png" if options.frames == "png" else "jpg",
        overwrite=options.overwrite,
    )
    if tags:
        add_tags(out, tags)
    info = {
        **(source or {}),
        "camera": calibration.name,
        "world_from_lab": np.asarray(world_from_lab).tolist(),
        "video": str(video),
        "video_fps": rate,
        "video_size": list(size),
        "first_video_frame": int(start),
        "every": step,
        "num_frames": int(n),
        "frames_with_3d": int(np.sum(np.all(np.isfinite(gt), axis=(1, 2)))),
        "sample_of_frame": idx[kept].tolist(),
    }
    (out / "source.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    return out


def _frame_arrays(
    files: Mapping[str, Mapping[str, np.ndarray]] | None, kept: np.ndarray
) -> dict[str, dict[str, np.ndarray]] | None:
    """Per-video-frame arrays cut to the ``kept`` video frames (NaN past their end)."""
    if not files:
        return None
    out: dict[str, dict[str, np.ndarray]] = {}
    for fname, arrays in files.items():
        out[fname] = {}
        for key, a in arrays.items():
            a = np.asarray(a)
            if a.dtype.kind in "US" or a.ndim == 0:
                out[fname][key] = a
                continue
            cut = np.full((len(kept), *a.shape[1:]), np.nan)
            ok = kept < a.shape[0]
            cut[ok] = a[kept[ok]]
            out[fname][key] = cut
    return out


def add_tags(seq_dir: Path, tags: Mapping[str, Any]) -> None:
    """Merge ``tags`` into the ``tags`` object of ``seq_dir/sequence.json`` (scalars only)."""
    jf = Path(seq_dir) / "sequence.json"
    meta = json.loads(jf.read_text(encoding="utf-8"))
    merged = dict(meta.get("tags") or {})
    merged.update({str(k): v for k, v in tags.items()})
    meta["tags"] = merged
    tmp = jf.with_name(jf.name + ".tmp")
    tmp.write_text(json.dumps(meta, indent=2, allow_nan=False), encoding="utf-8")
    os.replace(tmp, jf)


def update_suite(root: Path, entries: list[dict[str, Any]]) -> Path:
    """Add or replace ``entries`` (each with its ``path`` relative to ``root``) in
    ``root/suite.json`` (``{"sequences": [...]}``), keeping the other entries."""
    p = Path(root) / "suite.json"
    old: list = []
    if p.is_file():
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
            old = data.get("sequences", []) if isinstance(data, dict) else []
        except ValueError:
            old = []
    new = {e["path"]: e for e in entries}
    merged = [e for e in old if isinstance(e, dict) and e.get("path") not in new] + entries
    merged.sort(key=lambda e: str(e.get("path")))
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps({"sequences": merged}, indent=2) + "\n", encoding="utf-8")
    return p


def write_marker_sequence(
    out: str | os.PathLike,
    *,
    labels: Sequence[str],
    positions: np.ndarray,
    sample_times: np.ndarray,
    where: str,
    mapping: Mapping[str, Mapping[str, float]],
    mapping_file: str,
    source: Mapping[str, Any],
    video: str | os.PathLike,
    calibration: str | os.PathLike,
    camera: str | None = None,
    up: str = "auto",
    time_offset: float = 0.0,
    fps: float | None = None,
    max_frames: int | None = None,
    frames: str = "jpg",
    name: str | None = None,
    overwrite: bool = False,
    every: int = 1,
    tags: Mapping[str, Any] | None = None,
) -> Path:
    """Markers (or joints) of a lab capture + one camera's video -> a sequence: the mapping
    to the standard joints, the up axis, time alignment and writing, shared by the C3D, table
    and joint-centre converters, whose options from ``video`` on are these.

    Args:
        out: the sequence directory.
        labels: ``(M,)`` marker names of ``positions``.
        positions: ``(N, M, 3)`` metres, lab axes, NaN where missing.
        sample_times: ``(N,)`` sample times on the capture's clock, seconds (``time_offset``
            is added).
        where: the data file, for messages.
        mapping: standard joint -> ``{marker: weight}``.
        mapping_file: the mapping's file, for messages and ``source.json``.
        source: provenance for ``source.json`` (the mapping, calibration and up axis are
            added).
        video: the camera's video.
        calibration: the camera's calibration file (lab frame).
        camera: the camera's name in a multi-camera calibration file.
        up: the lab's up axis (``auto``, ``z``, ``y`` ...).
        time_offset: seconds added to the sample times (video clock; recorded in
            ``source.json``).
        fps: the video's frame rate (default: the container's).
        max_frames: keep at most this many frames.
        frames: ``jpg``, ``png`` or ``mp4``.
        name: sequence name (default: the output folder's name).
        overwrite: replace an existing sequence.
        every: keep every ``every``-th video frame.
        tags: ``sequence.json`` tags.

    Raises:
        InputError: a mapped marker is not in the data, and the errors of
            :func:`write_camera_sequence`.
    """
    from eetorch.convert.keypoint_sets import keypoints_to_standard
    from eetorch.data.calibration import read_calibration

    absent = sorted({n for w in mapping.values() for n in w} - set(labels))
    if absent:
        raise InputError(
            f"{mapping_file}: marker(s) {', '.join(absent)} not in {where} "
            f"(it has {', '.join(labels)})"
        )
    joints = keypoints_to_standard(positions, labels, mapping)
    up_axis = detect_up(joints, where) if up == "auto" else up
    M = up_rotation(up_axis)
    joints = joints @ M.T
    out = Path(out)
    info = {
        **source,
        "mapping_file": str(mapping_file),
        "mapping": {j: dict(w) for j, w in mapping.items()},
        "calibration": str(calibration),
        "up": up_axis,
        "time_offset_s": float(time_offset),
    }
    return write_camera_sequence(
        out,
        name=name or out.name,
        video=Path(video),
        calibration=read_calibration(str(calibration), camera),
        world_from_lab=M,
        sample_times=sample_times + float(time_offset),
        joints=joints,
        options=FrameOptions(fps, max_frames, frames, overwrite, every),
        source=info,
        tags=tags,
    )
