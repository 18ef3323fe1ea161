"""The reliability marks of a live frame: what the detector did not see, and the angles it
makes unsure.

:func:`frame_flags` reads them from the detector's view of the frame and the engine's step:
``no_person`` (the detector sees nobody), ``l_arm_lost`` / ``r_arm_lost`` (a shoulder or
elbow below the detector's ``min_confidence`` or outside the picture: the upper arm unseen),
``l_forearm_lost`` / ``r_forearm_lost`` (the upper arm seen, the wrist not: a hand below a
webcam's picture while the arm hangs), for the legs' exercises ``l_leg_lost`` /
``r_leg_lost`` (a hip or knee so), ``low_confidence`` (the ten joints' mean confidence below
it), ``out_of_frame`` (the head or a shoulder detected outside the picture: the person is
leaving it) and ``depth_flip`` (the engine's step reports an unresolved front/back ambiguity,
``TrackStep.depth_flip``; the particle filter does not report it). :func:`unsure_angles`: an
angle is unsure when a flag concerns its limb and side (arm flags for the arms' angles, a
forearm's only for the angles that read the forearm, :data:`FOREARM_ANGLES`; leg flags for the
hips') or the whole body (the others); :class:`eetorch.exercise.live.LiveSession` marks a
repetition unsure when more than ``max_unsure_fraction`` of its frames are. Without a detector
(``keypoints=none``, the paper's filter) there are no marks.
"""

from __future__ import annotations

import numpy as np

from eetorch.catalogue import Exercise
from eetorch.joints import STANDARD_JOINTS

__all__ = ["ARM_JOINTS", "FLAGS", "FOREARM_ANGLES", "frame_flags", "unsure_angles"]

FLAGS = (
    "no_person",
    "l_arm_lost",
    "r_arm_lost",
    "l_forearm_lost",
    "r_forearm_lost",
    "l_leg_lost",
    "r_leg_lost",
    "low_confidence",
    "out_of_frame",
    "depth_flip",
)
"""The reliability flags of a frame, in the order the overlay cues them."""

ARM_JOINTS = {
    s: [STANDARD_JOINTS.index(f"{s}_{j}") for j in ("shoulder", "elbow", "wrist")] for s in "lr"
}
"""Each side's (``"l"``, ``"r"``) shoulder, elbow and wrist: indices into the standard joints."""

FOREARM_ANGLES = ("elbow_flexion", "shoulder_rotation")
"""The arm's angles (without their side's ``l_`` / ``r_``) that read the forearm: the elbow's
flexion and the humerus's rotation (the forearm about it, :func:`eetorch.angles.shoulder_angles`).
The others (the shoulder's flexion, abduction, elevation and plane of elevation) are the upper
arm's against the trunk alone; they stay sure while the upper arm is seen. The shoulder's
flexion and abduction are what the arm exercises count on."""
_IN_VIEW = [STANDARD_JOINTS.index(n) for n in ("head", "l_shoulder", "r_shoulder")]


def frame_flags(
    detection,
    image_size: tuple[int, int],
    min_confidence: float = 0.5,
    step=None,
    legs: bool = False,
) -> tuple[str, ...]:
    """The reliability flags (:data:`FLAGS`) of one frame.

    Args:
        detection: the detector's :class:`~eetorch.detect.mediapipe.Keypoints` of the frame
            (one frame), or ``None`` (no detector: no flags from it).
        image_size: ``(width, height)`` of the detected frame.
        min_confidence: a joint below this confidence counts as not seen.
        step: the engine's ``TrackStep`` (its ``depth_flip``, where the engine reports one).
        legs: also the legs' flags (an exercise counted on the legs): a hip or knee of the
            detector's landmarks below ``min_confidence`` (its visibility) or outside the
            picture.
    """
    flags: list[str] = []
    if detection is not None:
        conf = np.asarray(detection.confidence[0], dtype=np.float64)
        if not bool(np.asarray(detection.detected).any()):
            flags.append("no_person")
        else:
            uv = np.asarray(detection.uv[0])
            w, h = image_size
            inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
            seen = (conf >= min_confidence) & inside
            for s in "lr":  # the upper arm (shoulder, elbow), else the forearm (the wrist)
                shoulder, elbow, wrist = seen[ARM_JOINTS[s]]
                if not (shoulder and elbow):
                    flags.append(f"{s}_arm_lost")
                elif not wrist:
                    flags.append(f"{s}_forearm_lost")
            if legs:
                flags += [f"{s}_leg_lost" for s in "lr" if not _leg_seen(detection, s, w, h,
                                                                          min_confidence)]  # fmt: skip
            if float(conf.mean()) < min_confidence:
                flags.append("low_confidence")
            if not inside[_IN_VIEW].all():
                flags.append("out_of_frame")
    if step is not None and bool(getattr(step, "depth_flip", False)):
        flags.append("depth_flip")
    return tuple(flags)


def _leg_seen(detection, side: str, w: int, h: int, min_confidence: float) -> bool:
    """Whether the detection's hip and knee of ``side`` are seen and inside the picture."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS

    word = {"l": "left", "r": "right"}[side]
    idx = [MEDIAPIPE_LANDMARKS.index(f"{word}_{j}") for j in ("hip", "knee")]
    vis = np.nan_to_num(np.asarray(detection.visibility[0], dtype=np.float64)[idx])
    uv = np.asarray(detection.landmarks_px[0], dtype=np.float64)[idx, :2]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    return bool(((vis >= min_confidence) & inside).all())


def unsure_angles(flags: tuple[str, ...], exercise: Exercise) -> tuple[str, ...]:
    """The exercise's carrier angles that ``flags`` make unsure (a limb's flag its side's
    angles of that limb: the hips' for a leg, the others' for an arm, a forearm's only those
    of :data:`FOREARM_ANGLES`; the other flags every angle)."""
    body = any(f for f in flags if not f.endswith(("_arm_lost", "_forearm_lost", "_leg_lost")))
    out = []
    for name in exercise.carriers():
        side = name[0] if name[:2] in ("l_", "r_") else None
        limb = "leg" if name[2:].startswith("hip_") else "arm"
        lost = side is not None and f"{side}_{limb}_lost" in flags
        if side is not None and limb == "arm" and name[2:] in FOREARM_ANGLES:
            lost = lost or f"{side}_forearm_lost" in flags
        if body or lost:
            out.append(name)
    return tuple(out)
