"""Pose2Sim trials -> one sequence per camera.

Layout read (that of the Pose2Sim demo sessions)::

    <session>/
      calibration/Calib_*.toml          (any folder whose name contains "calib", in the
      <participant>/                     trial, participant or session folder)
        <trial>/
          videos/cam01.mp4 ...          (.mp4, .avi, .mov, ...)
          pose-3d/<trial>_0-100.trc     (OpenSim markers, one keypoint set)

Output: ``OUT/<trial>_<video stem>/`` for every video, a sequence directory of the shared
format: the video's frames (see :mod:`eetorch.convert.lab`), the camera from the TOML
(:func:`eetorch.data.read_cameras`, scaled when the video is smaller than the calibration),
the ten standard joints from the TRC as ``joints3d.npz`` (keypoint set mapping of
:mod:`eetorch.convert.keypoint_sets`), ``source.json`` (files, keypoint set, mapping,
rotation, alignment); ``OUT/suite.json`` lists the sequences with the tags ``converter``,
``trial``, ``camera`` and ``keypoint_set`` (for ``eetorch.report --group-by camera``).

Axes. Pose2Sim's writer turns its z-up calibration world into OpenSim's y-up before writing
the TRC (``zup2yup``: ``(X, Y, Z)_trc = (y, z, x)_world``); the reader undoes it with
:data:`TRC_TO_CALIBRATION` (a proper rotation), so the 3-D points land back in the frame the
cameras are calibrated in. ``up`` then rotates that frame to z-up when the calibration's
world is not z-up (:mod:`eetorch.convert.lab`; ``auto`` looks at the data).

Cameras and videos are paired by the last number in their names (``cam01.mp4`` with
``int_cam01_img`` or ``cam_01``), else in sorted order when the counts agree.

Time (:func:`trc_video_times`). Current Pose2Sim versions write ``Frame#`` = the video frame
and ``Time = Frame# / DataRate``, and the ``Time`` column is used. Older versions (e.g. the
demo trials of Pose2Sim 0.4-0.8) numbered the rows from 1 whatever the first triangulated
frame (``OrigDataStartFrame``) was, still with ``Time = Frame# / DataRate``, so the first row
is video frame ``OrigDataStartFrame``, not ``Frame# = 1``; a TRC whose first ``Frame#`` is 1
and whose ``Time`` is ``Frame# / DataRate`` gets the times
``(OrigDataStartFrame + Frame# - 1) / DataRate`` (both conventions agree when
``OrigDataStartFrame`` is 1). ``source.json`` ``trc_time`` says which was used;
``time_offset`` is added on top.
"""

from __future__ import annotations

import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from eetorch.convert.keypoint_sets import (
    detect_keypoint_set,
    keypoints_to_standard,
    resolve_mapping,
)
from eetorch.convert.lab import (
    FrameOptions,
    detect_up,
    find_videos,
    up_rotation,
    update_suite,
    write_camera_sequence,
)
from eetorch.convert.trc import TRC, read_trc
from eetorch.data.calibration import read_calibrations
from eetorch.errors import InputError

__all__ = [
    "TRC_TO_CALIBRATION",
    "convert_pose2sim",
    "find_calibration",
    "pair_cameras",
    "trc_video_times",
]

TRC_TO_CALIBRATION = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
"""``X_calibration = TRC_TO_CALIBRATION @ X_trc``: the inverse of Pose2Sim's ``zup2yup``."""


def find_calibration(trial: Path) -> Path:
    """The calibration TOML of a trial: in a folder whose name contains ``calib`` in the
    trial folder or up to two levels above it (the newest file if there are several)."""
    for folder in (trial, trial.parent, trial.parent.parent):
        if not folder.is_dir():
            continue
        for d in sorted(folder.iterdir()):
            if d.is_dir() and "calib" in d.name.lower():
                tomls = sorted(d.glob("*.toml"), key=lambda p: (p.stat().st_mtime, p.name))
                if tomls:
                    return tomls[-1]
    raise InputError(
        f"{trial}: no calibration TOML found (a folder named *calib* holding a .toml in the "
        "trial, participant or session folder); pass --calibration"
    )


def _find_trc(trial: Path) -> Path:
    d = trial / "pose-3d"
    trcs = sorted(d.glob("*.trc")) if d.is_dir() else []
    if len(trcs) == 1:
        return trcs[0]
    if not trcs:
        raise InputError(f"{d}: no .trc file (Pose2Sim's triangulation output); pass --trc")
    raise InputError(f"{d}: several .trc files ({', '.join(p.name for p in trcs)}); pass --trc")


def trc_video_times(trc: TRC) -> tuple[np.ndarray, str]:
    """``(N,)`` times of the TRC rows on the video clock, and which convention gave them.

    ``"Time column"``, or for Pose2Sim's older 1-based row numbering ``"(OrigDataStartFrame +
    Frame# - 1) / DataRate"`` (see the module docstring).
    """
    try:
        start = float(trc.header.get("OrigDataStartFrame", ""))
    except ValueError:
        start = None
    pose2sim_time = np.allclose(trc.times, trc.frames / trc.rate, atol=1e-6)
    if start is not None and trc.frames[0] == 1 and pose2sim_time:
        return (start + trc.frames - 1) / trc.rate, "(OrigDataStartFrame + Frame# - 1) / DataRate"
    return trc.times.copy(), "Time column"


def _number(name: str) -> int | None:
    m = re.findall(r"\d+", name)
    return int(m[-1]) if m else None


def pair_cameras(
    videos: Sequence[Path], cameras: Sequence[str], where: str = ""
) -> list[tuple[Path, str]]:
    """Pair videos with calibrated cameras by the last number in their names, else by
    sorted order when the counts agree.

    Raises:
        InputError: a video has no camera.
    """
    vnum = [_number(v.stem) for v in videos]
    cnum = {c: _number(c) for c in cameras}
    by_num = {n: c for c, n in cnum.items() if n is not None}
    if None not in vnum and len(by_num) == len(cameras) and all(n in by_num for n in vnum):
        return [(v, by_num[n]) for v, n in zip(videos, vnum)]
    if len(videos) == len(cameras):
        return list(zip(sorted(videos), sorted(cameras)))
    raise InputError(
        f"{where}: cannot pair videos ({', '.join(v.name for v in videos)}) with the "
        f"calibrated cameras ({', '.join(cameras)})"
    )


def convert_pose2sim(
    trial: str | os.PathLike,
    out: str | os.PathLike,
    *,
    calibration: str | os.PathLike | None = None,
    trc: str | os.PathLike | None = None,
    keypoint_set: str = "auto",
    up: str = "auto",
    time_offset: float = 0.0,
    fps: float | None = None,
    cameras: Sequence[str] | None = None,
    max_frames: int | None = None,
    frames: str = "jpg",
    overwrite: bool = False,
    every: int = 1,
) -> list[Path]:
    """Convert a Pose2Sim trial folder to one sequence per camera.

    Args:
        trial: the trial folder (with ``videos/`` and ``pose-3d/``).
        out: the output folder; sequences go to ``out/<trial>_<video stem>/``.
        calibration: the calibration TOML (default: :func:`find_calibration`).
        trc: the TRC file (default: the only one in ``pose-3d/``).
        keypoint_set: ``HALPE_26``, ``COCO_17``, ``BODY_25``, ``BLAZEPOSE_33`` or ``auto``
            (:func:`~eetorch.convert.keypoint_sets.detect_keypoint_set`).
        up: the calibration world's up axis (``auto``, ``z``, ``y``, ``-y`` ...).
        time_offset: seconds added to the TRC times to put them on the video's clock.
        fps: the videos' frame rate (default: the container's).
        cameras: convert only the videos of these stems (e.g. ``["cam01"]``).
        max_frames: keep at most this many frames per sequence.
        frames: ``jpg``, ``png`` or ``mp4`` (see :func:`~eetorch.convert.lab.write_camera_sequence`).
        overwrite: replace existing sequences.
        every: keep every ``every``-th video frame.

    Returns:
        The sequence directories written.
    """
    trial = Path(trial)
    if not trial.is_dir():
        raise InputError(f"{trial}: trial folder not found")
    calib = Path(calibration) if calibration else find_calibration(trial)
    trc_path = Path(trc) if trc else _find_trc(trial)
    vdir = trial / "videos"
    videos = find_videos(vdir) if vdir.is_dir() else []
    if not videos:
        raise InputError(f"{vdir}: no video files (.mp4, .avi, ...)")
    if cameras:
        want = set(cameras)
        unknown = want - {v.stem for v in videos}
        if unknown:
            raise InputError(
                f"{vdir}: no video {', '.join(sorted(unknown))} (have {', '.join(v.stem for v in videos)})"
            )
        videos = [v for v in videos if v.stem in want]

    data = read_trc(trc_path)
    kset = (
        detect_keypoint_set(data.marker_names, str(trc_path))
        if keypoint_set == "auto"
        else keypoint_set
    )
    mapping = resolve_mapping(kset, data.marker_names, str(trc_path))
    X = data.positions @ TRC_TO_CALIBRATION.T
    joints = keypoints_to_standard(X, data.marker_names, mapping)
    up_axis = detect_up(joints, str(trc_path)) if up == "auto" else up
    M = up_rotation(up_axis)
    joints = joints @ M.T

    times, time_rule = trc_video_times(data)
    cals = read_calibrations(calib)
    opts = FrameOptions(fps, max_frames, frames, overwrite, every)
    written = []
    for video, cam_name in pair_cameras(videos, list(cals), str(trial)):
        name = f"{trial.name}_{video.stem}"
        source = {
            "converter": "pose2sim",
            "trial": str(trial),
            "calibration": str(calib),
            "trc": str(trc_path),
            "keypoint_set": kset,
            "mapping": mapping,
            "up": up_axis,
            "world_from_trc": (M @ TRC_TO_CALIBRATION).tolist(),
            "trc_time": time_rule,
            "time_offset_s": float(time_offset),
        }
        written.append(
            write_camera_sequence(
                Path(out) / name,
                name=name,
                video=video,
                calibration=cals[cam_name],
                world_from_lab=M,
                sample_times=times + float(time_offset),
                joints=joints,
                options=opts,
                source=source,
            )
        )
    tags = {"converter": "pose2sim", "trial": trial.name, "keypoint_set": kset}
    update_suite(
        Path(out),
        [{"path": p.name, "camera": p.name[len(trial.name) + 1 :], **tags} for p in written],
    )
    return written
