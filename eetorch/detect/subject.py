"""Follow the given person: MediaPipe Pose on the subject, not on whoever it locks onto.

MediaPipe Pose (the legacy solution the wheel ships) finds one person per frame and, in video
mode, keeps tracking whoever it found first. With a second person in the room (a relative
walking past a patient at home) it can lock onto that person for the whole session, and every
term built on its detections then pulls the tracker away from the subject.

The tracker knows who the subject is: the first pose (a sequence's ``initial_pose``), or, for a
plain video, the first person the detector finds. :class:`SubjectDetector` keeps the subject's
image region from frame to frame and accepts a whole-frame detection only where its torso lies
in that region (:func:`is_subject`). Otherwise it detects again in a square crop around the
region, with the person MediaPipe did find blacked out (a second MediaPipe in static-image
mode on the crop, resized to ``crop_size``), maps
those landmarks back to the frame, and accepts them under the same test; where neither is the
subject the frame has no person (the tracker's prediction carries it) rather than someone else.

Shapes: ``(33, 3)`` landmarks as :class:`eetorch.detect.mediapipe.Keypoints`; a region is
``(cx, cy, size)`` in pixels: the centre of the shoulders and hips and the torso-and-head
height (:func:`region_of`).
"""

from __future__ import annotations

import time
from typing import Any

import cv2
import numpy as np

from eetorch.joints import STANDARD_JOINTS

__all__ = ["SubjectDetector", "initial_region", "is_subject", "region_of", "region_of_joints"]

_TORSO = [STANDARD_JOINTS.index(n) for n in ("pelvis", "thorax", "l_shoulder", "r_shoulder")]
_HEAD, _PELVIS = STANDARD_JOINTS.index("head"), STANDARD_JOINTS.index("pelvis")


def region_of_joints(uv: np.ndarray) -> np.ndarray | None:
    """``(cx, cy, size)`` of standard joints ``uv (10, 2)`` (pixels): the mean of pelvis, thorax
    and shoulders, and the head-to-pelvis distance; ``None`` where they are not all finite."""
    uv = np.asarray(uv, dtype=np.float64)
    pts = uv[_TORSO + [_HEAD]]
    if not np.isfinite(pts).all():
        return None
    c = uv[_TORSO].mean(0)
    size = float(np.linalg.norm(uv[_HEAD] - uv[_PELVIS]))
    return np.array([c[0], c[1], max(size, 1.0)])


def initial_region(camera, initial_joints: np.ndarray, factor: float = 1.0) -> list[float] | None:
    """The subject's region ``[cx, cy, size]`` in frame 0 (0.1 px): the first pose
    ``initial_joints (10, 3)`` projected by ``camera`` (:class:`eetorch.camera.Camera`), in the
    pixels of frames ``1 / factor`` its size (the detected frames); ``None`` where it does not
    project (the first person found is then the subject)."""
    import torch

    X = torch.as_tensor(np.asarray(initial_joints, dtype=np.float64))
    cam = camera.to(dtype=torch.float64, device="cpu")
    uv = cam.project(X).detach().numpy() / float(factor)
    r = region_of_joints(uv)
    return None if r is None else [round(float(v), 1) for v in r]


def region_of(landmarks_px: np.ndarray) -> np.ndarray | None:
    """:func:`region_of_joints` of MediaPipe landmarks ``(33, 3)`` (or ``None`` without)."""
    from eetorch.detect.mediapipe import landmarks_to_standard

    if not np.isfinite(landmarks_px).all():
        return None
    uv, _ = landmarks_to_standard(np.asarray(landmarks_px)[:, :2])
    return region_of_joints(uv)


def is_subject(region: np.ndarray | None, subject: np.ndarray, distance: float = 0.5,
               scale: float = 2.0) -> bool:  # fmt: skip
    """Whether a detection's ``region`` is the subject's (``subject``, the last accepted
    region): its centre within ``distance`` heights (the larger of the two) and its size within
    a factor ``scale`` of the subject's."""
    if region is None:
        return False
    d = float(np.hypot(region[0] - subject[0], region[1] - subject[1]))
    ratio = float(region[2] / subject[2])
    return d <= distance * max(subject[2], region[2]) and 1.0 / scale <= ratio <= scale


class SubjectDetector:
    """MediaPipe Pose that stays on the subject (see the module docstring).

    Args:
        subject: the subject's region ``(cx, cy, size)`` in frame 0 (from the known first pose,
            :func:`region_of_joints` of its projection), or ``None``: the first person found.
        crop_scale: sides of the re-detection crops in subject heights, tried in turn.
        crop_size: pixels of the (square) crop MediaPipe sees.
        distance, scale: :func:`is_subject`'s.
        growth: ``distance`` grows by this per frame since the subject was last found (a
            subject out of sight may have moved: sat down, walked on).
        **settings: :class:`eetorch.detect.mediapipe.PoseDetector`'s.

    Attributes:
        settings: the detector settings (as :attr:`PoseDetector.settings`, plus these).
        size: ``(width, height)`` of the frames (``None`` before the first).
        recropped: frames whose whole-frame detection was not the subject.
        recovered: of those, frames where the crop found the subject.
    """

    def __init__(
        self,
        subject: np.ndarray | None = None,
        *,
        crop_scale: tuple[float, ...] = (3.0, 2.4),
        crop_size: int = 256,
        distance: float = 0.5,
        scale: float = 2.0,
        growth: float = 0.1,
        **settings: Any,
    ) -> None:
        from eetorch.detect.mediapipe import PoseDetector

        self._full = PoseDetector(**settings)
        self._crop = PoseDetector(**{**settings, "static_image_mode": True})
        self.subject = None if subject is None else np.asarray(subject, dtype=np.float64)
        self.crop_scale = tuple(float(c) for c in np.atleast_1d(crop_scale))
        self.crop_size = int(crop_size)
        self.distance, self.scale, self.growth = float(distance), float(scale), float(growth)
        self._unseen = 0  # frames since the subject was last found
        self.settings = {**self._full.settings, "follow_subject": True}
        self.recropped = self.recovered = 0

    @property
    def size(self) -> tuple[int, int] | None:
        return self._full.size

    def landmarks(self, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
        """As :meth:`PoseDetector.landmarks`, the subject's landmarks (NaN where the subject was
        not found, even if someone else was)."""
        px, vis, world, secs = self._full.landmarks(frame)
        region = region_of(px)
        if self.subject is None:  # a plain video: the first person found is the subject
            if region is not None:
                self.subject = region
            return px, vis, world, secs
        distance = self.distance + self.growth * self._unseen
        if is_subject(region, self.subject, distance, self.scale):
            self.subject, self._unseen = region, 0
            return px, vis, world, secs
        self.recropped += 1
        t0 = time.perf_counter()
        other = px if region is not None else None
        for c in self.crop_scale:
            cpx, cvis, cworld = self._in_crop(np.asarray(frame), c, other)
            cregion = region_of(cpx)
            if is_subject(cregion, self.subject, distance, self.scale):
                self.recovered += 1
                self.subject, self._unseen = cregion, 0
                return cpx, cvis, cworld, secs + time.perf_counter() - t0
        self._unseen += 1
        n = px.shape[0]
        secs += time.perf_counter() - t0
        return np.full((n, 3), np.nan), np.zeros(n), np.full((n, 3), np.nan), secs

    def _in_crop(
        self, frame: np.ndarray, crop_scale: float, other: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """MediaPipe on the square crop (``crop_scale`` subject heights) around the subject's
        region, mapped back to the frame;
        ``other`` ``(33, 3)``: the landmarks of someone else, whose box (grown by 15 % of its
        height) is blacked out first (else MediaPipe finds them again in the crop)."""
        if other is not None:
            (x0, y0), (x1, y1) = other[:, :2].min(0), other[:, :2].max(0)
            m = 0.15 * (y1 - y0)
            H, W = frame.shape[:2]
            xa, xb = int(np.clip(x0 - m, 0, W)), int(np.clip(x1 + m + 1, 0, W))
            ya, yb = int(np.clip(y0 - m, 0, H)), int(np.clip(y1 + m + 1, 0, H))
            frame = frame.copy()
            frame[ya:yb, xa:xb] = 0
        cx, cy, size = self.subject
        side = crop_scale * size
        s = side / self.crop_size  # frame pixels per crop pixel
        x0, y0 = cx - side / 2, cy - side / 2
        M = np.array([[s, 0.0, x0], [0.0, s, y0]])  # crop -> frame
        crop = cv2.warpAffine(
            frame, M, (self.crop_size, self.crop_size), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0),
        )  # fmt: skip
        self._crop.size = None  # each crop is an image of its own
        px, vis, world, _ = self._crop.landmarks(crop)
        px = px * s  # x, y and MediaPipe's z (in units of the image width) to frame pixels
        px[:, 0] += x0
        px[:, 1] += y0
        return px, vis, world

    def warm_up(self, size: tuple[int, int]) -> None:
        """As :meth:`PoseDetector.warm_up`, both of its detectors (the crop's at its size)."""
        self._full.warm_up(size)
        self._crop.warm_up((self.crop_size, self.crop_size))

    def __call__(self, frame: np.ndarray):
        """As :meth:`PoseDetector.__call__`: :class:`Keypoints` of one frame."""
        from eetorch.detect.mediapipe import keypoints_from_landmarks

        px, vis, world, secs = self.landmarks(frame)
        return keypoints_from_landmarks(
            px[None], vis[None], world[None], self.size, secs, self.settings
        )

    def close(self) -> None:
        self._full.close()
        self._crop.close()

    def __enter__(self) -> SubjectDetector:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
