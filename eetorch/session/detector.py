"""The keypoint evidence built causally, frame by frame, as the detector delivers.

The detector itself, frame by frame, is :class:`eetorch.detect.mediapipe.PoseDetector` (what
:func:`~eetorch.detect.sequence.detect_keypoints` runs over a whole sequence).
:class:`KeypointStream` builds the tracker's :class:`~eetorch.energy.keypoints.KeypointTerm`
row by row (a :class:`StreamingKeypointTerm` whose row ``t`` is filled when frame ``t``'s
detection arrives, growing as needed) with exactly the rows that
:func:`eetorch.session.build.keypoint_term` builds offline from the same detections: the 2-D joints
and confidences, the detector's placed 3-D joints relative to its pelvis (``world_scale``), the
placed pelvis and the latched root of :class:`eetorch.energy.root.RootFollower`. Every row
depends only on its own frame and the frames before it: the per-frame placement
(``world_scale=bones``) on its own frame; the one-scale placement of the root and of
``world_scale=frame0`` on its own frame and the first placed one (whose known pelvis depth
sets the scale); the root on the placed pelvis of the frames so far.

The one difference from the offline builder is a whole-sequence check it makes and a stream
cannot: offline, a sequence in which the detector finds nobody at all gets no 3-D terms and no
given root (the root keeps its own dynamics); a stream does not know the frames to come, so
until a detection arrives its rows have no detection (NaN, confidence 0) and the root stays at
the known initial pelvis, which is what the offline rows are before the first detection of
any sequence that has one.

The shapes are those of :class:`~eetorch.energy.keypoints.KeypointTerm` (``T`` frames so far,
``J = 10`` standard joints).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from eetorch.detect.mediapipe import (
    Keypoints,
    face_points,
    hip_directions,
    keypoints_from_landmarks,
)
from eetorch.energy.keypoints import KeypointTerm
from eetorch.joints import STANDARD_JOINTS

log = logging.getLogger(__name__)

__all__ = ["KeypointStream", "StreamingKeypointTerm"]

_PELVIS = STANDARD_JOINTS.index("pelvis")


class StreamingKeypointTerm(KeypointTerm):
    """A :class:`~eetorch.energy.keypoints.KeypointTerm` that grows: its length is the number
    of rows filled so far (a later frame has no evidence yet, :meth:`KeypointTerm.frame` gives
    ``None``), its arrays are replaced by larger ones as rows are appended. Filled by
    :class:`KeypointStream`; the engines read it as any :class:`KeypointTerm`."""

    def __len__(self) -> int:
        return self.__dict__.get("_rows", 0)


class KeypointStream:
    """The keypoint evidence of a stream, one frame's detection at a time.

    Args:
        kcfg: ``conf/keypoints`` (the settings of :func:`eetorch.session.build.keypoint_term`).
        camera: the tracking camera (:class:`~eetorch.camera.Camera`, the pixels of the
            frames the tracker sees).
        initial_joints: ``(10, 3)`` the known (or found) pose of frame 0, world frame.
        factor: the detections are made on frames ``1 / factor`` the size of the tracked
            ones (:func:`eetorch.data.resize.resize_keypoints`; 1: the same frames).
        capacity: rows allocated at first (doubled when full).
        hips: whether to read the detector's hip line (the pelvis-orientation term,
            ``energy.pelvis``); without it ``term.hips`` is ``None`` and no frame computes it.

    Attributes:
        term: the :class:`StreamingKeypointTerm` to give the engine; row ``t`` exists once
            :meth:`push` has been called ``t + 1`` times.

    Example:
        >>> ks = KeypointStream(cfg["keypoints"], camera, initial_joints)  # doctest: +SKIP
        >>> tracker = Tracker(..., keypoints=ks.term)  # doctest: +SKIP
        >>> ks.push(detector(frame0)); tracker.start(frame0)  # doctest: +SKIP
        >>> ks.push(detector(frame1)); tracker.step(frame1)   # doctest: +SKIP
    """

    def __init__(
        self,
        kcfg: Mapping[str, Any],
        camera,
        initial_joints: np.ndarray,
        factor: float = 1.0,
        capacity: int = 256,
        hips: bool = True,
    ) -> None:
        from dataclasses import fields

        from eetorch.energy.root import RootFollowConfig
        from eetorch.session.build import keypoint_term

        self.kcfg = dict(kcfg)
        self.camera = camera
        self.initial_joints = np.asarray(initial_joints, dtype=np.float64)
        self.factor = float(factor)
        n = len(STANDARD_JOINTS)
        empty = keypoint_term(self.kcfg, _no_detection(1), None)  # the settings, checked
        cap = max(1, int(capacity))
        self.world_scale = str(self.kcfg.get("world_scale", "bones"))
        need = float(self.kcfg.get("world_weight", 0.0)) > 0 or (
            float(self.kcfg.get("depth_sigma", 0.0)) > 0
        )
        follow = str(self.kcfg.get("root", "fixed")) == "follow"
        kw = {f.name: getattr(empty, f.name) for f in fields(empty)}
        kw.update(
            uv=np.full((cap, n, 2), np.nan),
            confidence=np.zeros((cap, n)),
            world=np.full((cap, n, 3), np.nan) if need else None,
            pelvis=np.full((cap, 3), np.nan) if need else None,
            root=np.full((cap, 3), np.nan) if follow else None,
            face=np.full((cap, 5, 2), np.nan),
            face_confidence=np.zeros((cap, 5)),
            hips=np.full((cap, 3), np.nan) if hips else None,
            hips_confidence=np.zeros(cap) if hips else None,
            seconds_per_frame=0.0,
        )
        self.term = StreamingKeypointTerm(**kw)
        self._root_cfg = None
        if follow:
            self._root_cfg = RootFollowConfig.from_keypoints(self.kcfg)
        self._follower = None
        self._anchor: Keypoints | None = None  # the first placed frame (one-scale placement)
        self._anchor_ok = True
        self._anchor_scale = float("nan")  # its factor d_0 / z_0 (scale="frame0")
        self._detect_s = 0.0
        self._camera_arrays = None  # (K, R, t, dist) of the camera, converted once
        self._observed: list[np.ndarray] = []  # the one-scale placed pelvis per row (the root's)
        self.rows = 0

    def __len__(self) -> int:
        return self.rows

    def push(self, kp: Keypoints) -> int:
        """Append the next frame's detection (:class:`Keypoints` of one frame, in the pixels of
        the detected frame) and return its row ``t``."""
        if len(kp) != 1:
            raise ValueError(f"push one frame's detection at a time, got {len(kp)} frames")
        if self.factor != 1.0:
            from eetorch.data.resize import resize_keypoints

            kp = resize_keypoints(kp, self.factor)
        t = self.rows
        term = self.term
        self._grow(t + 1)
        term.uv[t] = kp.uv[0]
        term.confidence[t] = kp.confidence[0]
        face, face_c = face_points(kp.landmarks_px, kp.visibility)
        term.face[t], term.face_confidence[t] = face[0], face_c[0]
        if term.hips is not None:
            hips, hips_c = hip_directions(kp.landmarks_world, kp.visibility, self.camera)
            term.hips[t], term.hips_confidence[t] = hips[0], hips_c[0]
        want_one = bool(self._root_cfg) or self.world_scale == "frame0"
        want_bones = term.world is not None and self.world_scale != "frame0"
        # the rigid fit once, placed at both scales below (none where nothing is placed)
        fits = self._fits(kp) if want_one or want_bones else None
        one = self._one_scale(kp, fits) if want_one else None
        if term.world is not None:
            pl = one if self.world_scale == "frame0" else self._place(kp, "bones", fits)
            if pl is not None:
                term.world[t] = pl[0] - pl[0, _PELVIS]
                term.pelvis[t] = pl[0, _PELVIS]
        if term.root is not None:
            self._observed.append(np.full(3, np.nan) if one is None else one[0, _PELVIS].copy())
            term.root[t] = self._root(t, one)
        spf = float(kp.seconds_per_frame)
        if math.isfinite(spf):
            self._detect_s += spf
        object.__setattr__(term, "seconds_per_frame", self._detect_s / (t + 1))
        self.rows = t + 1
        term.__dict__["_rows"] = t + 1
        return t

    def look_ahead(self) -> StreamingKeypointTerm:
        """The session's end: give :attr:`term` the session smoother's root over the rows so
        far (``session_root``: :func:`eetorch.energy.root.session_root` of the placed pelvis,
        half window ``keypoints.root_session_window``), which may look ahead as the causal
        root cannot, as :func:`eetorch.session.build.keypoint_term` gives it offline; none
        where the root is not followed, the window is 0 or the root never latched.

        Returns:
            :attr:`term` (its rows unchanged; only ``session_root`` is set).
        """
        term = self.term
        half = int(self.kcfg.get("root_session_window", 0))
        late = None
        if term.root is not None and half > 0 and self._follower is not None:
            T = self.rows
            late = self._follower.session(np.stack(self._observed[:T]), term.root[:T], half)
        object.__setattr__(term, "session_root", late)
        return term

    # ----------------------------------------------------------------------------------

    def _grow(self, n: int) -> None:
        """Make room for ``n`` rows (doubling; new rows have no detection)."""
        term = self.term
        cap = term.uv.shape[0]
        if n <= cap:
            return
        new = max(n, 2 * cap)
        for name, fill in (
            ("uv", np.nan),
            ("confidence", 0.0),
            ("world", np.nan),
            ("pelvis", np.nan),
            ("root", np.nan),
            ("face", np.nan),
            ("face_confidence", 0.0),
            ("hips", np.nan),
            ("hips_confidence", 0.0),
        ):
            a = getattr(term, name)
            if a is None:
                continue
            b = np.full((new, *a.shape[1:]), fill, dtype=a.dtype)
            b[:cap] = a
            object.__setattr__(term, name, b)

    def _fits(self, kp: Keypoints):
        """The rigid fits of ``kp`` (:func:`~eetorch.detect.mediapipe.rigid_fits`, the camera's
        arrays converted once per stream), or ``None`` where the landmarks are malformed."""
        from eetorch.camera import camera_arrays
        from eetorch.detect.mediapipe import rigid_fits

        if self._camera_arrays is None:
            self._camera_arrays = camera_arrays(self.camera)
        try:
            return rigid_fits(kp.landmarks_world, kp.landmarks_px[..., :2], kp.visibility,
                              self.camera, arrays=self._camera_arrays)  # fmt: skip
        except ValueError:  # malformed landmarks: world_from_mediapipe refuses them itself
            return None

    def _place(self, kp: Keypoints, scale: str | float, fits=None):
        """The standard joints ``(1, 10, 3)`` of ``kp`` placed by
        :func:`~eetorch.detect.mediapipe.world_from_mediapipe` at ``scale`` (``"frame0"``
        for the anchor, whose factor is kept for later frames; ``"bones"``; a factor), or
        ``None`` where it cannot be placed; ``fits`` its rigid fits, shared between the
        scales of one frame."""
        try:
            pl = kp.placed(self.camera, self.initial_joints, scale=scale, fill=None, fits=fits,
                           reprojection=False)  # fmt: skip
        except ValueError:
            return None
        if not pl.placed[-1]:
            return None
        if scale == "frame0":
            self._anchor_scale = float(pl.scale[-1])
        return pl.joints3d[-1:]

    def _one_scale(self, kp: Keypoints, fits=None):
        """``kp`` placed at one scale for the stream (``scale="frame0"``: the first placed
        frame's known pelvis depth), or ``None``."""
        if not self._anchor_ok or not _placeable(kp):
            return None
        if self._anchor is None:
            self._anchor = kp
            pl = self._place(kp, "frame0", fits)
            self._anchor_ok = pl is not None
            if not self._anchor_ok:
                log.warning("keypoints: MediaPipe's 3-D pose cannot be placed at one scale")
            return pl
        # the anchor's factor, d_0 / z_0 of its placement, is the same for every later frame
        return self._place(kp, self._anchor_scale, fits)

    def _root(self, t: int, one) -> np.ndarray:
        """Row ``t`` of the latched root (:func:`eetorch.energy.root.follow_root`, causally)."""
        from eetorch.energy.root import RootFollower

        observed = None if one is None else one[0, _PELVIS]
        if t == 0:
            R = self.camera.R.detach().cpu().double().numpy()
            self._follower = RootFollower(
                self.initial_joints[_PELVIS],
                self._root_cfg,
                first=np.full(3, np.nan) if observed is None else observed,
                camera_R=R,
            )
            self._follower.update(None)  # frame 0 is the known pose
            return self._follower.initial
        return self._follower.update(np.full(3, np.nan) if observed is None else observed)


def _placeable(kp: Keypoints) -> bool:
    """Whether :func:`~eetorch.detect.mediapipe.world_from_mediapipe` can place the frame
    (at least 6 landmarks finite in the image and in 3-D)."""
    ok = np.all(np.isfinite(kp.landmarks_world[0]), -1) & np.all(
        np.isfinite(kp.landmarks_px[0, :, :2]), -1
    )
    return int(ok.sum()) >= 6


def _no_detection(T: int, image_size: tuple[int, int] = (1, 1)) -> Keypoints:
    """:class:`Keypoints` of ``T`` frames without a person."""
    n = 33
    return keypoints_from_landmarks(
        np.full((T, n, 3), np.nan),
        np.zeros((T, n)),
        np.full((T, n, 3), np.nan),
        image_size,
        float("nan"),
        {},
    )
