"""Command line of the converters: ``python -m eetorch.convert FORMAT SRC OUT [options]``.

::

    python -m eetorch.convert pose2sim S00_Demo_Session/S00_P00_Participant/S00_P00_T01_Trial data/lab
    python -m eetorch.convert c3d trial.c3d data/lab/trial_cam1 --mapping markers.yaml \\
        --video cam1.mp4 --calibration cam1.yml
    python -m eetorch.convert bvh ../shared/data/bvh/cmu_14_04.bvh data/bvh/cmu_14_04
    python -m eetorch.convert bvh rig.bvh data/bvh/rig --mapping rig.yaml
    python -m eetorch.convert amc ../shared/data/exercises/13_29.amc data/amc/13_29 --seconds 5
    python -m eetorch.convert h36m /data/h36m data/h36m --subjects S9,S11 --every 5
    python -m eetorch.convert table skeleton.csv data/physio/p01 --mapping kinect.yaml \\
        --video rgb.mp4 --calibration rgb.yml
    python -m eetorch.convert keraal G3-Vicon-CTK-P1T1-Unknown-C-0.txt data/keraal/ctk \\
        --video rgb.mp4 --calibration rgb.yml
    python -m eetorch.convert c3d HDM_bd_05-01_01_120.c3d data/hdm05/bd --mapping hdm05 \\
        --video cam.mp4 --calibration cam.yml

Bad input (a missing file, a malformed calibration, a TRC without the markers a keypoint
set needs ...) is printed as one line, ``eetorch.convert: error: <message>``, with exit
status 2 (``--verbose``: the traceback).
"""

from __future__ import annotations

import argparse
import logging
import sys
import traceback
from collections.abc import Sequence

from eetorch.convert.keypoint_sets import KEYPOINT_SETS
from eetorch.convert.lab import UP_AXES
from eetorch.errors import InputError

__all__ = ["EXIT_INPUT", "build_parser", "main"]

EXIT_INPUT = 2
"""Exit status for bad input."""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT, got {text!r}") from None
    return w, h


def _lab_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--up",
        choices=UP_AXES,
        default="auto",
        help="up axis of the lab / calibration world (auto: from the data)",
    )
    p.add_argument(
        "--time-offset",
        type=float,
        default=0.0,
        help="seconds added to the 3-D sample times to put them on the video clock",
    )
    p.add_argument(
        "--fps", type=float, default=None, help="video frame rate (default: the container's)"
    )
    p.add_argument("--max-frames", type=int, default=None, help="keep at most this many frames")
    p.add_argument("--every", type=int, default=1, help="keep every N-th video frame")
    p.add_argument("--frames", choices=("jpg", "png", "mp4"), default="jpg",
                   help="how frames are stored (mp4: re-encoded, lossy)")  # fmt: skip


def _tag(text: str) -> tuple[str, str]:
    key, sep, value = text.partition("=")
    if not sep or not key:
        raise argparse.ArgumentTypeError(f"a tag is KEY=VALUE, got {text!r}")
    return key, value


def _tag_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tag", type=_tag, action="append", default=[], metavar="KEY=VALUE",
                   help="a sequence.json tag (repeatable), e.g. --tag patient=p01")  # fmt: skip


def _render_options(p: argparse.ArgumentParser) -> None:
    """Options of the subcommands that render motion capture (``bvh``, ``amc``)."""
    p.add_argument("--fps", type=float, default=25.0)
    p.add_argument("--seconds", type=float, help="window of the clip, seconds (default: all)")
    p.add_argument("--start", type=float, help="window start, seconds")
    p.add_argument("--motion", choices=("on_spot", "moving", "slow"), default="on_spot")
    p.add_argument("--size", type=_size, default=(320, 240), help="WIDTHxHEIGHT")
    p.add_argument("--azimuth", type=float, default=0.0, help="degrees from the subject's facing")
    p.add_argument("--camera-height", type=float, default=1.3, help="metres")
    p.add_argument("--camera-distance", type=float, default=3.2, help="metres")
    p.add_argument("--no-plate", action="store_true", help="no background.png")
    p.add_argument("--seed", type=int, default=0, help="appearance seed")
    p.add_argument("--max-frames", type=int, default=None)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m eetorch.convert``."""
    ap = argparse.ArgumentParser(
        prog="python -m eetorch.convert",
        description="Convert lab data sets and motion capture to eetorch sequences.",
    )
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--verbose", action="store_true", help="print tracebacks of input errors")
    common.add_argument("--overwrite", action="store_true", help="replace existing sequences")
    sub = ap.add_subparsers(dest="format", required=True, metavar="FORMAT")

    p = sub.add_parser(
        "pose2sim", parents=[common], help="a Pose2Sim trial folder -> one sequence per camera"
    )
    p.add_argument("src", help="the trial folder (videos/, pose-3d/)")
    p.add_argument("out", help="output folder (sequences OUT/<trial>_<camera>/)")
    p.add_argument("--calibration", help="calibration TOML (default: the session's calib folder)")
    p.add_argument("--trc", help="TRC file (default: pose-3d/'s last step, e.g. the filtered one)")
    p.add_argument("--person", help="with several people: the one to convert, by name (P1) or index (0)")  # fmt: skip
    p.add_argument("--keypoints", default="auto", choices=("auto", *KEYPOINT_SETS),
                   help="keypoint set of the TRC markers")  # fmt: skip
    p.add_argument("--cameras", nargs="+", help="video stems to convert (default: all)")
    _lab_options(p)

    p = sub.add_parser(
        "c3d", parents=[common], help="C3D markers + one camera's video -> one sequence"
    )
    p.add_argument("src", help="the .c3d file")
    p.add_argument("out", help="the sequence directory")
    p.add_argument("--mapping", required=True,
                   help="marker-to-joint mapping (YAML or JSON), or hdm05: the joint centres "
                        "estimated from HDM05's marker set")  # fmt: skip
    p.add_argument("--video", required=True, help="the camera's video")
    p.add_argument("--calibration", required=True, help="the camera's calibration file")
    p.add_argument("--camera", help="camera name in a multi-camera calibration file")
    _tag_option(p)
    _lab_options(p)

    p = sub.add_parser(
        "h36m", parents=[common], help="Human3.6M -> one sequence per subject, action, camera"
    )
    p.add_argument("src", help="the data set folder (S*/Videos, S*/MyPoseFeatures or data_3d_h36m.npz)")  # fmt: skip
    p.add_argument("out", help="output folder (sequences OUT/<subject>/<action>.<camera>/)")
    p.add_argument("--subjects", nargs="+", help="e.g. S9,S11 (default: all)")
    p.add_argument("--actions", nargs="+",
                   help='e.g. "Walking 1,Eating" (an action, or an activity: all its takes)')  # fmt: skip
    p.add_argument("--cameras", nargs="+", help="camera ids, e.g. 54138969 (default: all four)")
    p.add_argument("--every", type=int, default=1, help="keep every N-th frame (50 fps / N)")
    p.add_argument("--poses", help="data_3d_h36m.npz (VideoPose3D) instead of the CDF files")
    p.add_argument("--keypoints2d", nargs="*",
                   help="data_2d_h36m_*.npz files (default: those in SRC and beside --poses)")  # fmt: skip
    p.add_argument("--fps", type=float, default=None, help="video frame rate (default: the container's)")  # fmt: skip
    p.add_argument("--max-frames", type=int, default=None, help="keep at most this many frames")
    p.add_argument("--frames", choices=("jpg", "png", "mp4"), default="jpg",
                   help="how frames are stored (mp4: re-encoded, lossy)")  # fmt: skip

    p = sub.add_parser(
        "table", parents=[common], help="a CSV/NPZ joint table + one camera's video -> one sequence"
    )
    p.add_argument("src", help="the .csv or .npz table")
    p.add_argument("out", help="the sequence directory")
    p.add_argument("--mapping", required=True,
                   help="mapping file (YAML or JSON): units, up axis, time, joint names")  # fmt: skip
    p.add_argument("--video", required=True, help="the camera's video")
    p.add_argument("--calibration", required=True, help="the camera's calibration file")
    p.add_argument("--camera", help="camera name in a multi-camera calibration file")
    _tag_option(p)
    _lab_options(p)
    p.set_defaults(up=None)

    p = sub.add_parser(
        "keraal",
        parents=[common],
        help="a KERAAL target table + one camera's video -> one sequence",
    )
    p.add_argument("src", help="the KERAAL Vicon table (.txt)")
    p.add_argument("out", help="the sequence directory")
    p.add_argument("--video", required=True, help="the camera's video")
    p.add_argument("--calibration", required=True, help="the camera's calibration file")
    p.add_argument("--camera", help="camera name in a multi-camera calibration file")
    p.add_argument("--table-fps", type=float, default=None,
                   help="the table's frame rate (not in the file; default 60)")  # fmt: skip
    _tag_option(p)
    _lab_options(p)

    p = sub.add_parser("bvh", parents=[common], help="render a BVH clip to a sequence")
    p.add_argument("src", help="the .bvh file")
    p.add_argument("out", help="the sequence directory")
    p.add_argument("--mapping",
                   help="joint mapping file (YAML or JSON): units, the standard joints "
                        "(joints:, as convert table's) and the mocap figure's joints "
                        "(figure:), for a skeleton of no known naming")  # fmt: skip
    _render_options(p)

    p = sub.add_parser(
        "amc", parents=[common], help="render an Acclaim motion (AMC + its ASF) to a sequence"
    )
    p.add_argument("src", help="the .amc file")
    p.add_argument("out", help="the sequence directory")
    p.add_argument("--asf", help="the subject's skeleton (default: <subject>.asf beside the AMC)")
    p.add_argument("--source-fps", type=float, default=None,
                   help="the AMC's frame rate (not in the file; default CMU's 120)")  # fmt: skip
    _render_options(p)
    return ap


def _run(a: argparse.Namespace) -> list:
    if a.format == "pose2sim":
        from eetorch.convert.pose2sim import convert_pose2sim

        return convert_pose2sim(
            a.src, a.out, calibration=a.calibration, trc=a.trc, keypoint_set=a.keypoints,
            up=a.up, time_offset=a.time_offset, fps=a.fps, cameras=a.cameras,
            max_frames=a.max_frames, frames=a.frames, overwrite=a.overwrite, every=a.every,
            person=a.person,
        )  # fmt: skip
    if a.format == "h36m":
        from eetorch.convert.h36m import convert_h36m

        return convert_h36m(
            a.src, a.out, subjects=a.subjects, actions=a.actions, cameras=a.cameras,
            every=a.every, poses=a.poses, keypoints2d=a.keypoints2d, fps=a.fps,
            max_frames=a.max_frames, frames=a.frames, overwrite=a.overwrite,
        )  # fmt: skip
    if a.format in ("keraal", "c3d", "table"):
        lab = dict(
            video=a.video, calibration=a.calibration, camera=a.camera, up=a.up,
            time_offset=a.time_offset, fps=a.fps, max_frames=a.max_frames, frames=a.frames,
            overwrite=a.overwrite, every=a.every, tags=dict(a.tag),
        )  # fmt: skip
        if a.format == "keraal":
            from eetorch.convert.joint_centres import convert_keraal

            return [convert_keraal(a.src, a.out, table_fps=a.table_fps, **lab)]
        if a.format == "c3d" and a.mapping == "hdm05":
            from eetorch.convert.joint_centres import convert_hdm05

            return [convert_hdm05(a.src, a.out, **lab)]
        if a.format == "c3d":
            from eetorch.convert.c3d import convert_c3d as convert
        else:
            from eetorch.convert.table import convert_table as convert

        return [convert(a.src, a.out, mapping=a.mapping, **lab)]
    from eetorch.convert.bvh import convert_amc, convert_bvh

    render = dict(
        fps=a.fps, seconds=a.seconds, start=a.start, motion=a.motion, size=a.size,
        azimuth=a.azimuth, camera_height=a.camera_height, camera_distance=a.camera_distance,
        plate=not a.no_plate, seed=a.seed, max_frames=a.max_frames, overwrite=a.overwrite,
    )  # fmt: skip
    if a.format == "amc":
        return [convert_amc(a.src, a.out, asf=a.asf, source_fps=a.source_fps, **render)]
    return [convert_bvh(a.src, a.out, mapping=a.mapping, **render)]


class _Stderr(logging.StreamHandler):
    """Writes to the ``sys.stderr`` of the moment (not the one at creation)."""

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def _log_to_stderr() -> None:
    logger = logging.getLogger("eetorch.convert")
    if not any(isinstance(h, _Stderr) for h in logger.handlers):
        h = _Stderr()
        h.setFormatter(logging.Formatter("eetorch.convert: %(message)s"))
        logger.addHandler(h)
    logger.setLevel(logging.INFO)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the converter; returns the exit status (0, or :data:`EXIT_INPUT` on bad input).

    What the converters log (the TRC file chosen, sequences skipped) goes to stderr as
    ``eetorch.convert: <message>`` lines.
    """
    a = build_parser().parse_args(argv)
    _log_to_stderr()
    try:
        written = _run(a)
    except (InputError, FileExistsError) as err:
        if a.verbose:
            traceback.print_exc()
        else:
            msg = "; ".join(str(err).splitlines())
            print(f"eetorch.convert: error: {msg}", file=sys.stderr)
        return EXIT_INPUT
    for p in written:
        print(p)
    return 0
