"""The reliability marks of a live frame: what the detector did not see, and the angles it
makes unsure.

:func:`frame_flags` reads them from the detector's view of the frame and the engine's step:
``no_person`` (the detector sees nobody), ``l_arm_lost`` / ``r_arm_lost`` (a shoulder, elbow
or wrist below the detector's ``min_confidence`` or outside the picture), for the legs'
exercises ``l_leg_lost`` / ``r_leg_lost`` (a hip or knee so), ``low_confidence``
(the ten joints' mean confidence below it), ``out_of_frame`` (the head or a shoulder detected
outside the picture: the person is leaving it) and ``depth_flip`` (the engine's step reports an
unresolved front/back ambiguity, ``TrackStep.depth_flip``; the particle filter does not report
it). :func:`unsure_angles`: an angle is unsure when a flag concerns its limb and side (arm flags
for the arms' angles, leg flags for the hips') or the whole body (the others); :class:`eetorch.exercise.live.LiveSession` marks a repetition unsure
when more than ``max_unsure_fraction`` of its frames are. Without a detector
(``keypoints=none``, the paper's filter) there are no marks.
"""

from __future__ import annotations

import numpy as np

from eetorch.catalogue import Exercise
from eetorch.joints import STANDARD_JOINTS

__all__ = ["ARM_JOINTS", "FLAGS", "frame_flags", "unsure_angles"]

FLAGS = (
    "no_person",
    "l_arm_lost",
    "r_arm_lost",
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
            flags += [f"{s}_arm_lost" for s in "lr" if not seen[ARM_JOINTS[s]].all()]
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
    angles of that limb: the hips' for a leg, the others' for an arm; the other flags every
    angle)."""
    body = any(f for f in flags if not f.endswith(("_arm_lost", "_leg_lost")))
    out = []
    for name in exercise.carriers():
        side = name[0] if name[:2] in ("l_", "r_") else None
        limb = "leg" if name[2:].startswith("hip_") else "arm"
        if body or (side is not None and f"{side}_{limb}_lost" in flags):
            out.append(name)
    return tuple(out)
