"""Converters of lab data sets and motion capture to sequences of the shared format.

``python -m eetorch.convert FORMAT SRC OUT`` (:mod:`eetorch.convert.cli`), formats:

- ``pose2sim`` (:mod:`~eetorch.convert.pose2sim`): a Pose2Sim trial (calibration TOML,
  ``videos/``, ``pose-3d/*.trc``) -> one sequence per camera;
- ``c3d`` (:mod:`~eetorch.convert.c3d`): C3D markers with a marker-to-joint mapping, a video
  and its calibration -> one sequence;
- ``table`` (:mod:`~eetorch.convert.table`): joints per frame from a CSV or NPZ table (names,
  units, up axis and time base in a mapping file), a video and its calibration -> one
  sequence;
- ``h36m`` (:mod:`~eetorch.convert.h36m`): Human3.6M (the original CDF files or VideoPose3D's
  npz, with the videos; cameras in :mod:`~eetorch.convert.h36m_cameras`) -> one sequence per
  subject, action and camera;
- ``bvh`` (:mod:`~eetorch.convert.bvh`): a BVH clip rendered by the mocap benchmark's
  renderer -> one sequence;
- ``amc`` (:mod:`~eetorch.convert.bvh`): an Acclaim motion (AMC + its ASF) rendered the
  same way -> one sequence;
- ``keraal`` and ``c3d --mapping hdm05`` (:mod:`~eetorch.convert.joint_centres`): joint
  centres estimated from KERAAL targets or HDM05 markers, a video and its calibration -> one
  sequence.

Shared parts: :mod:`~eetorch.convert.trc` (OpenSim marker files),
:mod:`~eetorch.convert.keypoint_sets` (HALPE_26, COCO_17, BODY_25, BlazePose-33 -> the
standard joints), :mod:`~eetorch.convert.lab` (up axis, time alignment, frames, writing).
See ``docs/data.md``.
"""

from eetorch.convert.bvh import convert_amc, convert_bvh
from eetorch.convert.c3d import convert_c3d, read_c3d, read_marker_mapping
from eetorch.convert.h36m import convert_h36m
from eetorch.convert.joint_centres import convert_hdm05, convert_keraal
from eetorch.convert.keypoint_sets import (
    KEYPOINT_SETS,
    STANDARD_FROM_KEYPOINTS,
    detect_keypoint_set,
    keypoints_to_standard,
    resolve_mapping,
)
from eetorch.convert.lab import align_to_frames, detect_up, up_rotation
from eetorch.convert.pose2sim import TRC_TO_CALIBRATION, convert_pose2sim
from eetorch.convert.table import convert_table
from eetorch.convert.trc import TRC, TRCFormatError, read_trc, split_people

__all__ = [
    "KEYPOINT_SETS",
    "STANDARD_FROM_KEYPOINTS",
    "TRC",
    "TRC_TO_CALIBRATION",
    "TRCFormatError",
    "align_to_frames",
    "convert_amc",
    "convert_bvh",
    "convert_c3d",
    "convert_h36m",
    "convert_hdm05",
    "convert_keraal",
    "convert_pose2sim",
    "convert_table",
    "detect_keypoint_set",
    "detect_up",
    "keypoints_to_standard",
    "read_c3d",
    "read_marker_mapping",
    "read_trc",
    "resolve_mapping",
    "split_people",
    "up_rotation",
]
