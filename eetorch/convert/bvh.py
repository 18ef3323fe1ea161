"""BVH motion capture -> a rendered sequence (the mocap benchmark's renderer, one clip).

A thin wrapper of :func:`eetorch.synth.mocap_suite.render_mocap_sequence`: the clip (any of
the three CMU namings of ``../shared/data/bvh``, :func:`eetorch.data.bvh.bvh_convention`:
3dsMax, MotionBuilder, Daz) is played on a figure built from its own skeleton, seen by a
camera at ``camera_height`` metres, ``camera_distance`` metres in front of the subject
(``azimuth`` degrees from its mean facing), with a background plate unless ``plate`` is
false. Ground truth is the skeleton's standard joints (:data:`eetorch.data.bvh.STANDARD_MAPPINGS`),
``initial_pose`` its frame 0; ``synth.json`` records the rendering.
"""

from __future__ import annotations

import os
from pathlib import Path

from eetorch.data.bvh import BVHFormatError, bvh_convention, parse_bvh
from eetorch.errors import InputError

__all__ = ["MOTIONS", "convert_bvh"]

MOTIONS: dict[str, str] = {
    "on_spot": "natural_on_spot",
    "moving": "moving",
    "slow": "slow_on_spot",
}
"""``motion`` option -> the benchmark's variant tag (``slow``: half speed, on the spot)."""


def convert_bvh(
    bvh: str | os.PathLike,
    out: str | os.PathLike,
    *,
    fps: float = 25.0,
    seconds: float | None = None,
    start: float | None = None,
    motion: str = "on_spot",
    size: tuple[int, int] = (320, 240),
    azimuth: float = 0.0,
    camera_height: float = 1.3,
    camera_distance: float = 3.2,
    plate: bool = True,
    seed: int = 0,
    max_frames: int | None = None,
    overwrite: bool = False,
) -> Path:
    """Render a BVH clip into the sequence directory ``out``.

    Args:
        bvh: the ``.bvh`` file.
        out: the sequence directory (its name is the sequence name).
        fps: frame rate of the sequence.
        seconds: the window of the clip to play, source seconds (``None``: the whole clip).
        start: start in the clip, seconds (``None``: the whole clip from its start, or the
            most active window of ``seconds``).
        motion: ``on_spot`` (pelvis translation removed), ``moving`` (as captured) or
            ``slow`` (on the spot at half speed).
        size: ``(width, height)`` of the frames.
        azimuth: camera azimuth from the subject's mean facing, degrees.
        camera_height: metres above the floor.
        camera_distance: metres in front of the subject.
        plate: write ``background.png``.
        seed: appearance seed (body shape, clothing, room, noise).
        max_frames: cut the sequence to this many frames.
        overwrite: replace an existing sequence.

    Raises:
        InputError: missing or malformed BVH, a skeleton of no known naming, bad options.
    """
    from eetorch.synth.mocap_suite import MocapVariant, render_mocap_sequence

    p = Path(bvh)
    if not p.is_file() or p.suffix.lower() != ".bvh":
        raise InputError(f"{p}: BVH file not found (a .bvh file)")
    if motion not in MOTIONS:
        raise InputError(f"motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
    try:
        clip = parse_bvh(p)
    except BVHFormatError as e:
        raise InputError(str(e)) from None
    if bvh_convention(clip) is None:
        raise InputError(
            f"{p}: the skeleton follows none of the CMU namings (3dsMax, MotionBuilder, Daz)"
        )
    total = (clip.num_frames - 1) / clip.fps
    if seconds is None:
        seconds, start = total, 0.0 if start is None else start
    if not seconds > 0:
        raise InputError(f"seconds must be positive, got {seconds}")
    out = Path(out)
    variant = MocapVariant(
        name=out.name,
        split="convert",
        clip=p.stem,
        tag=MOTIONS[motion],
        seconds=float(seconds) / (0.5 if motion == "slow" else 1.0),
        start=start,
        size=(int(size[0]), int(size[1])),
        azimuth=float(azimuth),
        camera_height=float(camera_height),
        camera_distance=float(camera_distance),
        plate=bool(plate),
        seed=int(seed),
    )
    render_mocap_sequence(
        out, variant, p.parent, fps=float(fps), max_frames=max_frames, overwrite=overwrite
    )
    return out
