"""Keypoint sets of 2-D/3-D pose estimators, and their mapping to the ten standard joints.

Sets (marker names as Pose2Sim writes them into its ``.trc`` files; Pose2Sim keeps only the
keypoints of its skeleton tree, e.g. no ears for HALPE_26, so every joint lists fallbacks):

- ``HALPE_26`` (AlphaPose): the 17 COCO keypoints plus ``Head`` (top of the head),
  ``Neck``, ``Hip`` (mid-hip) and six foot points.
- ``COCO_17``: ``Nose``, eyes, ears, shoulders, elbows, wrists, hips, knees, ankles.
- ``BODY_25`` (OpenPose): COCO plus ``Neck``, ``MidHip`` (Pose2Sim: ``CHip``) and feet.
- ``BLAZEPOSE_33`` (MediaPipe Pose): :data:`eetorch.detect.mediapipe.MEDIAPIPE_LANDMARKS`.

Every standard joint is the first alternative whose keypoints are all in the file, each
alternative a convex combination ``{keypoint: weight}`` (the same choices as the MediaPipe
mapping :data:`eetorch.detect.mediapipe.STANDARD_FROM_MEDIAPIPE`, so that a converted data set and
MediaPipe's keypoints agree on what "neck" means):

============  =====================================  =========================================
joint         keypoints                              accuracy
============  =====================================  =========================================
l/r_shoulder  LShoulder / RShoulder                  direct (the annotated joint centre)
l/r_elbow     LElbow / RElbow                        direct
l/r_wrist     LWrist / RWrist                        direct
pelvis        mid(LHip, RHip)                        approximation: detector hips, not the
                                                     functional hip-joint centres
thorax        mid(LShoulder, RShoulder)              approximation of the top of the spine
neck          mid(mid-shoulders, mid-ears); else     approximation: no keypoint is near the
              mid(mid-shoulders, Nose)               base of the skull
head          mid(LEar, REar); else mid(Head, Nose)  approximation of the centre of the head
              (HALPE's Head is the top of the head);
              else mid(LEye, REye); else Nose
============  =====================================  =========================================

(BlazePose names: ``left_shoulder`` ... ``right_wrist``, ``left_hip``, ``left_ear``,
``left_eye``, ``nose``, the same formulas.) The shoulders, elbows and wrists are direct;
evaluate head, neck, thorax and pelvis with care (per-joint errors in ``metrics.json``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS, STANDARD_FROM_MEDIAPIPE
from eetorch.errors import InputError
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "KEYPOINT_SETS",
    "STANDARD_FROM_KEYPOINTS",
    "detect_keypoint_set",
    "keypoints_to_standard",
    "resolve_mapping",
]

_COCO = (
    "Nose", "LEye", "REye", "LEar", "REar", "LShoulder", "RShoulder", "LElbow", "RElbow",
    "LWrist", "RWrist", "LHip", "RHip", "LKnee", "RKnee", "LAnkle", "RAnkle",
)  # fmt: skip
_FEET = ("LBigToe", "LSmallToe", "LHeel", "RBigToe", "RSmallToe", "RHeel")

KEYPOINT_SETS: dict[str, tuple[str, ...]] = {
    "HALPE_26": (*_COCO, "Head", "Neck", "Hip", *_FEET),
    "COCO_17": _COCO,
    "BODY_25": (*_COCO, "Neck", "MidHip", "CHip", *_FEET),
    "BLAZEPOSE_33": MEDIAPIPE_LANDMARKS,
}
"""Keypoint set -> its keypoint names (``BODY_25`` lists OpenPose's ``MidHip`` and Pose2Sim's
``CHip``)."""

Alternatives = tuple[Mapping[str, float], ...]


def _openpose_style() -> dict[str, Alternatives]:
    mid = lambda a, b: {a: 0.5, b: 0.5}  # noqa: E731
    shoulders = {"LShoulder": 0.25, "RShoulder": 0.25}
    m: dict[str, Alternatives] = {
        "pelvis": (mid("LHip", "RHip"),),
        "thorax": (mid("LShoulder", "RShoulder"),),
        "neck": ({**shoulders, "LEar": 0.25, "REar": 0.25}, {**shoulders, "Nose": 0.5}),
        "head": (mid("LEar", "REar"), mid("Head", "Nose"), mid("LEye", "REye"), {"Nose": 1.0}),
    }
    for side, s in (("l", "L"), ("r", "R")):
        for joint, kp in (("shoulder", "Shoulder"), ("elbow", "Elbow"), ("wrist", "Wrist")):
            m[f"{side}_{joint}"] = ({f"{s}{kp}": 1.0},)
    return m


def _blazepose() -> dict[str, Alternatives]:
    shoulders = {"left_shoulder": 0.25, "right_shoulder": 0.25}
    m: dict[str, Alternatives] = {j: (w,) for j, w in STANDARD_FROM_MEDIAPIPE.items()}
    m["neck"] = (*m["neck"], {**shoulders, "nose": 0.5})
    m["head"] = (*m["head"], {"left_eye": 0.5, "right_eye": 0.5}, {"nose": 1.0})
    return m


STANDARD_FROM_KEYPOINTS: dict[str, dict[str, Alternatives]] = {
    "HALPE_26": _openpose_style(),
    "COCO_17": _openpose_style(),
    "BODY_25": _openpose_style(),
    "BLAZEPOSE_33": _blazepose(),
}
"""Keypoint set -> standard joint -> alternatives ``({keypoint: weight}, ...)``, first fit wins."""


def detect_keypoint_set(names: Sequence[str], where: str = "") -> str:
    """The keypoint set whose names cover most of ``names`` (ties: the smaller set).

    Raises:
        InputError: no set maps all ten standard joints from these names.
    """
    have = set(names)
    best = None
    for name, kps in KEYPOINT_SETS.items():
        try:
            resolve_mapping(name, names, where)
        except InputError:
            continue
        score = (len(have & set(kps)), -len(kps))
        if best is None or score > best[0]:
            best = (score, name)
    if best is None:
        raise InputError(
            f"{where}: the markers ({', '.join(names)}) fit none of the keypoint sets "
            f"{', '.join(KEYPOINT_SETS)}; pass a marker-to-joint mapping"
        )
    return best[1]


def resolve_mapping(
    keypoint_set: str, names: Sequence[str], where: str = ""
) -> dict[str, dict[str, float]]:
    """Standard joint -> the ``{keypoint: weight}`` of the first alternative present in
    ``names``.

    Raises:
        InputError: unknown set, or a standard joint none of whose alternatives is present.
    """
    if keypoint_set not in STANDARD_FROM_KEYPOINTS:
        raise InputError(
            f"{where}: unknown keypoint set {keypoint_set!r} (known: {', '.join(KEYPOINT_SETS)})"
        )
    have = set(names)
    out = {}
    for joint in STANDARD_JOINTS:
        alts = STANDARD_FROM_KEYPOINTS[keypoint_set][joint]
        fit = next((a for a in alts if set(a) <= have), None)
        if fit is None:
            need = " or ".join("+".join(a) for a in alts)
            raise InputError(f"{where}: {keypoint_set} joint {joint} needs markers {need}")
        out[joint] = dict(fit)
    return out


def keypoints_to_standard(
    positions: np.ndarray, names: Sequence[str], mapping: Mapping[str, Mapping[str, float]]
) -> np.ndarray:
    """Combine keypoints into the standard joints.

    Args:
        positions: ``(T, M, 3)`` keypoint or marker positions (NaN where missing).
        names: ``(M,)`` their names.
        mapping: standard joint -> ``{name: weight}`` (weights summing to 1), for all ten
            joints (:func:`resolve_mapping`, or a marker mapping file with equal weights).

    Returns:
        ``(T, 10, 3)`` in :data:`~eetorch.joints.STANDARD_JOINTS` order; a joint is NaN in a
        frame where any of its keypoints is.
    """
    X = np.asarray(positions, dtype=np.float64)
    index = {n: i for i, n in enumerate(names)}
    out = np.empty((X.shape[0], len(STANDARD_JOINTS), 3))
    for k, joint in enumerate(STANDARD_JOINTS):
        w = mapping[joint]
        idx = [index[n] for n in w]
        wt = np.asarray([w[n] for n in w], dtype=np.float64)
        out[:, k] = np.einsum("tmc,m->tc", X[:, idx], wt / wt.sum())
    return out
