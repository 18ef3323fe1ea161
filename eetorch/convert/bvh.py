"""BVH and Acclaim (ASF/AMC) motion capture -> a rendered sequence (the mocap benchmark's
renderer, one clip).

A thin wrapper of :func:`eetorch.synth.mocap_suite.render_mocap_sequence`: the clip (a
skeleton of a known naming, :func:`eetorch.data.bvh.bvh_convention`: the three CMU namings
of ``../shared/data/bvh``, 3dsMax, MotionBuilder, Daz, and Mixamo, LAFAN1, Bandai-Namco; or
any skeleton with a joint mapping file, ``mapping``) is played on a figure built from its own
skeleton, seen by a camera at ``camera_height`` metres, ``camera_distance`` metres in front
of the subject (``azimuth`` degrees from its mean facing), with a background plate unless
``plate`` is false. Ground truth is the skeleton's standard joints
(:data:`eetorch.data.bvh.STANDARD_MAPPINGS`, or the mapping's), ``initial_pose`` its frame 0;
``synth.json`` records the rendering.

:func:`convert_amc` renders an Acclaim motion (an AMC and its subject's ASF, CMU's own
format): :func:`eetorch.data.acclaim.read_acclaim` makes it a BVH in the 3dsMax naming,
written to a temporary folder and rendered as above.

The mapping file (:func:`eetorch.data.joint_mapping.read_joint_mapping`, the format of
``convert table --mapping``'s joints) names the standard joints, the units and, in a
``figure:`` section, the joints the mocap figure hangs on
(:data:`eetorch.data.joint_mapping.FIGURE_JOINTS`). A skeleton of no known naming without
one, a malformed mapping (a field missing or of the wrong type, a joint the BVH lacks), or a
rig whose rest pose does not stand upright (:func:`eetorch.synth.mocap_figure.figure_refusal`)
is refused in one line before anything is written.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from eetorch.data.bvh import (
    NAMING_TITLES,
    STANDARD_MAPPINGS,
    BVHFormatError,
    bvh_convention,
    parse_bvh,
    write_bvh,
)
from eetorch.data.joint_mapping import JointMapping, read_joint_mapping
from eetorch.errors import InputError

__all__ = ["MOTIONS", "convert_amc", "convert_bvh", "naming_refusal"]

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
    mapping: str | os.PathLike | None = None,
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
        mapping: a joint mapping file of the skeleton (YAML or JSON,
            :func:`eetorch.data.joint_mapping.read_joint_mapping`, with a ``figure:`` section
            for a skeleton of no known naming).

    Raises:
        InputError: missing or malformed BVH or mapping file, a skeleton of no known naming
            without a mapping, a rig the figure cannot be built from, bad options.
    """
    from eetorch.synth.mocap_suite import MocapVariant, render_mocap_sequence

    p = Path(bvh)
    if not p.is_file() or p.suffix.lower() != ".bvh":
        raise InputError(f"{p}: BVH file not found (a .bvh file)")
    if motion not in MOTIONS:
        raise InputError(f"motion must be one of {', '.join(MOTIONS)}, got {motion!r}")
    joint_mapping = read_joint_mapping(mapping) if mapping is not None else None
    try:
        clip = parse_bvh(p)
    except BVHFormatError as e:
        raise InputError(str(e)) from None
    refusal = naming_refusal(clip, joint_mapping)
    if refusal:
        raise InputError(refusal)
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
        out, variant, p.parent, fps=float(fps), max_frames=max_frames, overwrite=overwrite,
        mapping=joint_mapping,
    )  # fmt: skip
    return out


def naming_refusal(clip, mapping: JointMapping | None = None) -> str | None:
    """Why the mocap figure cannot be built from this skeleton with this joint mapping (one
    line naming the file), ``None`` if it can.

    Raises:
        JointMappingError: the mapping names a joint the skeleton lacks, or lacks the units
            or ``figure:`` section a skeleton of no known naming needs.
    """
    from eetorch.synth.mocap_figure import figure_refusal

    if mapping is None and bvh_convention(clip) is None:
        known = ", ".join(NAMING_TITLES[n] for n in STANDARD_MAPPINGS)
        return (
            f"{clip.path}: the skeleton follows none of the known namings ({known}): name its "
            "joints in a joint mapping file with a figure: section (convert bvh --mapping "
            "FILE, docs/data.md)"
        )
    return figure_refusal(clip, mapping)


def convert_amc(
    amc: str | os.PathLike,
    out: str | os.PathLike,
    *,
    asf: str | os.PathLike | None = None,
    source_fps: float | None = None,
    **options,
) -> Path:
    """Render an Acclaim motion (AMC with its ASF) into the sequence directory ``out``.

    Args:
        amc: the ``.amc`` file.
        out: the sequence directory.
        asf: its subject's skeleton (default: ``<subject>.asf`` beside the AMC, the subject
            being the AMC's name up to its first ``_``, as CMU names them: ``13_29.amc`` ->
            ``13.asf``).
        source_fps: the AMC's frame rate (not in the file; default CMU's 120).
        **options: as :func:`convert_bvh` (``fps``, ``seconds``, ``start``, ``motion`` ...).

    Raises:
        InputError: missing files, a malformed ASF or AMC (one line naming the file, line and
            field), bad options.
    """
    from eetorch.data.acclaim import CMU_AMC_FPS, read_acclaim

    a = Path(amc)
    if not a.is_file() or a.suffix.lower() != ".amc":
        raise InputError(f"{a}: AMC file not found (a .amc file)")
    s = Path(asf) if asf is not None else a.with_name(f"{a.stem.split('_', 1)[0]}.asf")
    if not s.is_file():
        raise InputError(f"{s}: ASF skeleton not found (give it with --asf FILE)")
    rate = CMU_AMC_FPS if source_fps is None else float(source_fps)
    clip = read_acclaim(s, a, fps=rate)
    with tempfile.TemporaryDirectory(prefix="eetorch-amc-") as tmp:
        bvh = write_bvh(clip, Path(tmp) / f"{a.stem}.bvh")
        return convert_bvh(bvh, out, **options)
