"""Pose2Sim trials -> one sequence per camera.

Layout read (that of the Pose2Sim demo sessions)::

    <session>/
      calibration/Calib_*.toml          (any folder whose name contains "calib", in the
      <participant>/                     trial, participant or session folder)
        <trial>/
          videos/cam01.mp4 ...          (.mp4, .avi, .mov, ...)
          pose-3d/<trial>_0-100.trc     (OpenSim markers, one keypoint set; and the later
                                         steps' <trial>_0-100_filt_butterworth.trc ...)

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

Which TRC (:func:`choose_trc`; ``trc`` overrides). Each processing step writes a new file
named after its input (filtering: ``<stem>_filt_<filter>.trc`` beside ``<stem>.trc``): the
file derived from the most others is taken, marker augmentation's ``_LSTM`` files (extra,
estimated markers) only when nothing else is there, and several unrelated files are an
error. The file used and why is logged (``eetorch.convert: pose2sim: ... used ...``) and kept
in ``source.json`` (``trc``, ``trc_choice``).

Several people. Pose2Sim's multi-person mode writes one TRC per person,
``<trial>_P<n>_<first>-<last>[_filt_...].trc``; a TRC may also hold several people
(:func:`~eetorch.convert.trc.split_people`: the marker list repeated per person, or names
``P1_Nose``, ``Nose_P1``, ``P1:Nose``). ``person`` (a name such as ``P1``, or an index into
the people sorted by name) picks the one whose skeleton becomes the ground truth and the
initial pose (several people and no ``person`` is an error); the sequence's tags record
``people`` (their number), ``person`` and ``other_people``.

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

import logging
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
from eetorch.convert.trc import TRC, read_trc, split_people
from eetorch.data.calibration import read_calibrations
from eetorch.errors import InputError

__all__ = [
    "TRC_TO_CALIBRATION",
    "choose_trc",
    "convert_pose2sim",
    "find_calibration",
    "pair_cameras",
    "pick_person",
    "trc_video_times",
]

log = logging.getLogger(__name__)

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


_PERSON_FILE = re.compile(r"(?:^|_)(P\d+)_\d+-\d+(?:_|$)")
"""A per-person TRC of Pose2Sim's multi-person mode: ``<trial>_P<n>_<first>-<last>...``."""


def _person_of_file(stem: str) -> str | None:
    m = _PERSON_FILE.search(stem)
    return m.group(1) if m else None


def _person_key(name: str) -> tuple[int, str]:
    m = re.fullmatch(r"P(\d+)", name)
    return (int(m.group(1)) if m else 10**9, name)


def pick_person(people: Sequence[str], person: str | None, where: str) -> int:
    """The index of ``person`` (a name, or an index into ``people``) among ``people``.

    Raises:
        InputError: several people and no ``person``, or an unknown one.
    """
    if person is None:
        if len(people) > 1:
            raise InputError(f"{where}: {len(people)} people ({', '.join(people)}); pass --person NAME or INDEX")  # fmt: skip
        return 0
    if person in people:
        return list(people).index(person)
    if str(person).isdigit() and int(person) < len(people):
        return int(person)
    raise InputError(
        f"{where}: no person {person!r} (people: {', '.join(f'{i}: {n}' for i, n in enumerate(people))})"
    )


def _last_step(trcs: Sequence[Path], where: Path) -> tuple[Path, str]:
    """The TRC of the last processing step among one person's files: the one derived from
    the most others (``<stem>_filt_butterworth.trc`` from ``<stem>.trc``); marker
    augmentation's ``_LSTM`` files (estimated extra markers) only when nothing else is there.

    Raises:
        InputError: no single such file (unrelated files, or two filters of one file).
    """
    plain = [t for t in trcs if "_LSTM" not in t.stem] or list(trcs)

    def depth(t: Path) -> int:
        return sum(t.stem.startswith(o.stem + "_") for o in trcs if o != t)

    d = max(depth(t) for t in plain)
    best = [t for t in plain if depth(t) == d]
    if len(best) > 1:
        raise InputError(
            f"{where}: several .trc files ({', '.join(t.name for t in trcs)}) and none is the "
            "last processing step of the others; pass --trc"
        )
    why = "the only .trc" if len(trcs) == 1 else f"the last processing step ({d} file(s) before it)"
    return best[0], why


def _files_by_person(trcs: Sequence[Path]) -> dict[str, list[Path]]:
    """Per-person TRCs by person (``""``: files of no person)."""
    by_person: dict[str, list[Path]] = {}
    for t in trcs:
        by_person.setdefault(_person_of_file(t.stem) or "", []).append(t)
    return by_person


def choose_trc(trial: Path, person: str | None = None) -> tuple[Path, str, list[str], str | None]:
    """The TRC file of a trial's ``pose-3d/`` that becomes the ground truth.

    Returns:
        ``(path, why, people, person)``: the file, why it was chosen, the people that have
        their own files (Pose2Sim's multi-person mode, ``..._P1_0-100.trc``; empty when the
        files are not per person) and the chosen person.

    Raises:
        InputError: no TRC; several people and no (or an unknown) ``person``.
    """
    d = trial / "pose-3d"
    trcs = sorted(d.glob("*.trc")) if d.is_dir() else []
    if not trcs:
        raise InputError(f"{d}: no .trc file (Pose2Sim's triangulation output); pass --trc")
    by_person = _files_by_person(trcs)
    people = sorted((k for k in by_person if k), key=_person_key)
    if not people:
        path, why = _last_step(trcs, d)
        return path, why, [], None
    chosen = people[pick_person(people, person, str(d))] if len(people) > 1 or person else people[0]
    path, why = _last_step(by_person[chosen], d)
    return path, f"{why}, person {chosen}", people, chosen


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
    person: str | None = None,
) -> list[Path]:
    """Convert a Pose2Sim trial folder to one sequence per camera.

    Args:
        trial: the trial folder (with ``videos/`` and ``pose-3d/``).
        out: the output folder; sequences go to ``out/<trial>_<video stem>/``.
        calibration: the calibration TOML (default: :func:`find_calibration`).
        trc: the TRC file (default: :func:`choose_trc`, the last step's output).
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
        person: with several people (one TRC per person, or several in one TRC), the one
            whose skeleton becomes the ground truth: a name (``P1``) or an index into the
            people sorted by name (:func:`choose_trc`, :func:`~eetorch.convert.trc.split_people`).

    Returns:
        The sequence directories written.
    """
    trial = Path(trial)
    if not trial.is_dir():
        raise InputError(f"{trial}: trial folder not found")
    calib = Path(calibration) if calibration else find_calibration(trial)
    if trc:
        trc_path, why = Path(trc), "--trc"
        who = _person_of_file(trc_path.stem)
        siblings = _files_by_person(sorted((trial / "pose-3d").glob("*.trc")))
        people = sorted({k for k in siblings if k} | {who}, key=_person_key) if who else []
    else:
        trc_path, why, people, who = choose_trc(trial, person)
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
    groups = split_people(data.marker_names)
    if len(groups) > 1:  # several people in this one file
        if len(people) > 1:
            raise InputError(f"{trc_path}: holds {len(groups)} people and has per-person siblings; pass --trc")  # fmt: skip
        people = [g[0] for g in groups]
        k = pick_person(people, person, str(trc_path))
        who = people[k]
        idx, marker_names = groups[k][1], groups[k][2]
        why += f", person {who} of {', '.join(people)} in the file"
    else:
        idx, marker_names = groups[0][1], groups[0][2]
    positions = data.positions[:, idx]
    kset = (
        detect_keypoint_set(marker_names, str(trc_path)) if keypoint_set == "auto" else keypoint_set
    )
    mapping = resolve_mapping(kset, marker_names, str(trc_path))
    X = positions @ TRC_TO_CALIBRATION.T
    joints = keypoints_to_standard(X, marker_names, mapping)
    up_axis = detect_up(joints, str(trc_path)) if up == "auto" else up
    M = up_rotation(up_axis)
    joints = joints @ M.T
    person_tags = (
        {"people": len(people), "person": who, "other_people": ",".join(p for p in people if p != who)}
        if len(people) > 1
        else {"people": 1}
    )  # fmt: skip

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
            "trc_choice": why,
            **person_tags,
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
                tags={"converter": "pose2sim", "trial": trial.name, **person_tags},
            )
        )
    log.info("pose2sim: %s: used %s (%s)", trial.name, trc_path, why)
    tags = {"converter": "pose2sim", "trial": trial.name, "keypoint_set": kset, **person_tags}
    update_suite(
        Path(out),
        [{"path": p.name, "camera": p.name[len(trial.name) + 1 :], **tags} for p in written],
    )
    return written
