"""The keypoint evidence of a sequence: the detector's joints per frame and the settings of
their terms (2-D reprojection, 3-D shape, pelvis depth, the given root, the refinement).

:class:`KeypointTerm` holds the detections of every frame (arrays indexed by frame ``t``) as
:func:`eetorch.session.build.keypoint_term` builds them from ``conf/keypoints``. The inference engines
read one frame at a time, :meth:`KeypointTerm.frame` (a :class:`FrameKeypoints`), at the step that
tracks it, so a stream that fills the rows as the detector delivers them (a live session) gives
the same evidence as a whole sequence detected beforehand.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

FACE_POINTS: tuple[str, ...] = ("nose", "l_eye", "r_eye", "l_ear", "r_ear")
"""The face points of :attr:`KeypointTerm.face` (MediaPipe's ``nose``, ``left_eye``,
``right_eye``, ``left_ear``, ``right_ear``: the subject's left and right)."""


@dataclass(frozen=True)
class FrameKeypoints:
    """The keypoint evidence of one frame as tensors (the engines' device and dtype).

    Attributes:
        uv: ``(10, 2)`` detected standard joints in pixels, NaN where none.
        confidence: ``(10,)`` weights in ``[0, 1]`` (0 where none).
        world: ``(10, 3)`` the detector's 3-D joints relative to its pelvis in the world
            frame's axes (metres), NaN where none; ``None`` when the term is off.
        pelvis: ``(3,)`` the detector's placed pelvis (world), NaN where none; or ``None``.
        root: ``(3,)`` the given pelvis position (the latched root), or ``None`` where the
            root keeps its own dynamics.
        face: ``(5, 2)`` the detected face points (:data:`FACE_POINTS`) in pixels, NaN where
            none; ``None`` when no term reads them.
        face_confidence: ``(5,)`` their confidences, or ``None``.
        hips: ``(3,)`` the detector's hip line (right hip to left hip) as a unit direction in
            the world frame, NaN where none; ``None`` when no term reads it.
        hips_confidence: ``()`` its confidence, or ``None``.
        placed: ``(10, 3)`` the detector's placed 3-D joints in the world (its joints relative
            to its pelvis plus its placed pelvis, whichever terms are on), NaN where none;
            ``None`` where the detections carry no placement (the fit's recovery reads it).
    """

    uv: Tensor
    confidence: Tensor
    world: Tensor | None = None
    pelvis: Tensor | None = None
    root: Tensor | None = None
    face: Tensor | None = None
    face_confidence: Tensor | None = None
    hips: Tensor | None = None
    hips_confidence: Tensor | None = None
    placed: Tensor | None = None

    @property
    def detected(self) -> bool:
        """Whether any joint has a positive confidence (a host sync)."""
        return bool((self.confidence > 0).any())


@dataclass(frozen=True)
class KeypointTerm:
    """Detected 2-D standard joints of every frame and the settings of their likelihood term.

    Attributes:
        uv: ``(T, J, 2)`` detections in pixels (standard-joint order), NaN where none.
        confidence: ``(T, J)`` weights in ``[0, 1]``.
        sigma: detection noise, a fraction of the image height.
        robust: robust loss of :data:`eetorch.energy.robust.ROBUST_LOSSES`.
        weight: factor on the term.
        seconds_per_frame: the detector's time per frame (reported with the tracking time).
        proposal: fraction of particles whose end-effectors are moved onto the detection rays
            (end-effector space only; see the module docstring).
        min_confidence: detections below this confidence do not guide the proposal.
        lr_symmetric: score each particle against the detections or their left/right mirror,
            whichever fits better (detectors confuse a person's front and back).
        gate: a detection farther than this (a fraction of the image height) from where the
            particles put its joint on average counts for nothing (another person, a swap);
            0 turns the gate off.
        gate_mode: ``"joint"`` (each detection gated on its own) or ``"person"`` (the torso's
            detections decide for all; see :meth:`PoseModel._gated`).
        world: ``(T, J, 3)`` the detector's own 3-D joints relative to its pelvis, in the world
            frame's axes (metres; MediaPipe's world landmarks placed by
            :func:`eetorch.detect.mediapipe.world_from_mediapipe`), or ``None``.
        world_sigma: noise (metres) of those relative positions.
        world_weight: factor on the 3-D term (0: off).
        pelvis: ``(T, 3)`` the detector's placed pelvis in the world frame, or ``None``.
        depth_sigma: noise (metres) of its depth along the camera axis; ``> 0`` adds the
            term ``-rho(((z_pelvis - z_det) / depth_sigma)^2) / 2`` that anchors the body's
            distance to the camera (with ``space.root=state``, so that the root can follow).
        root: ``(T, 3)`` a given pelvis position per frame (world, metres; the latched root
            of :func:`eetorch.energy.root.follow_root`), NaN where the root keeps its own dynamics,
            or ``None``.
        refine: L-BFGS iterations of :meth:`PoseModel.refine` on each reported pose (0: off).
        refine_spread_min: the smallest width of the refinement's prior per DOF (radians or
            metres), where the particles' spread is narrower (e.g. right after resampling).
        face: ``(T, 5, 2)`` the detected face points (:data:`FACE_POINTS`, pixels, NaN where
            none) for the head-orientation term, or ``None``.
        face_confidence: ``(T, 5)`` their confidences (MediaPipe's visibilities), or ``None``.
        hips: ``(T, 3)`` the detected hip line's unit direction in the world frame
            (:func:`eetorch.detect.mediapipe.hip_directions`) for the pelvis-orientation term,
            or ``None``.
        hips_confidence: ``(T,)`` its confidences, or ``None``.
        session_root: ``(T, 3)`` the given pelvis position for the session smoother, which may
            look ahead (:func:`eetorch.energy.root.session_root`), or ``None`` (``root`` then).
    """

    uv: np.ndarray
    confidence: np.ndarray
    sigma: float = 0.02
    robust: str = "cauchy"
    weight: float = 1.0
    seconds_per_frame: float = 0.0
    proposal: float = 0.0
    min_confidence: float = 0.5
    lr_symmetric: bool = False
    gate: float = 0.15
    world: np.ndarray | None = None
    world_sigma: float = 0.08
    world_weight: float = 0.0
    pelvis: np.ndarray | None = None
    depth_sigma: float = 0.0
    gate_mode: str = "joint"
    root: np.ndarray | None = None
    refine: int = 0
    refine_spread_min: float = 0.01
    face: np.ndarray | None = None
    face_confidence: np.ndarray | None = None
    hips: np.ndarray | None = None
    hips_confidence: np.ndarray | None = None
    session_root: np.ndarray | None = None

    def __len__(self) -> int:
        return int(np.shape(self.uv)[0])

    def frame(
        self, t: int, dtype: torch.dtype = torch.float64, device=None
    ) -> FrameKeypoints | None:
        """The evidence of frame ``t`` (``None`` outside the detected frames).

        ``world`` and ``pelvis`` are given only where their terms are on (``world_weight > 0``,
        ``depth_sigma > 0``), ``placed`` wherever both are known; ``root`` only where the root
        is given in that frame.
        """
        if not 0 <= t < len(self):
            return None
        kw = {"dtype": dtype, "device": device}
        root = placed = None
        if self.root is not None:
            r = np.asarray(self.root[t], dtype=np.float64)
            root = torch.as_tensor(r, **kw) if np.isfinite(r).all() else None
        if self.world is not None and self.pelvis is not None:
            w, pv = np.asarray(self.world[t]), np.asarray(self.pelvis[t])
            placed = torch.as_tensor(w + pv[None], **kw)
        return self._evidence(
            lambda a: torch.as_tensor(np.asarray(a[t]), **kw),
            lambda a: torch.as_tensor(np.nan_to_num(np.asarray(a[t])), **kw),
            root=root,
            placed=placed,
        )

    def frames(
        self, ts, dtype: torch.dtype = torch.float64, device=None, session: bool = False
    ) -> FrameKeypoints:
        """The evidence of frames ``ts`` stacked ``(T, ...)`` (a whole session's, for the
        smoother): the fields of :meth:`frame` with a leading frame axis, NaN rows (and
        confidence 0) where a frame has no detection or no given root; ``session``: the root
        is :attr:`session_root` where one is given."""
        ts = np.asarray(ts, dtype=np.int64)
        n = len(self)
        inside = (ts >= 0) & (ts < n)
        tt = np.clip(ts, 0, max(n - 1, 0))
        kw = {"dtype": dtype, "device": device}

        def rows(a, fill=np.nan):
            out = np.asarray(a)[tt].astype(np.float64)
            out[~inside] = fill
            return torch.as_tensor(out, **kw)

        given = self.session_root if session and self.session_root is not None else self.root
        return self._evidence(
            rows,
            lambda a: torch.nan_to_num(rows(a, 0.0)),
            root=rows(given) if given is not None else None,
        )

    def _evidence(self, rows, confidence, **given) -> FrameKeypoints:
        """The fields a frame and a stack of frames share, ``rows(array)`` reading the frame(s)
        of an array and ``confidence(array)`` its confidences (NaN as 0), and the ``given``
        ones (``root``, ``placed``)."""
        world = rows(self.world) if self.world is not None and self.world_weight > 0 else None
        pelvis = rows(self.pelvis) if self.pelvis is not None and self.depth_sigma > 0 else None
        face = face_c = hips = hips_c = None
        if self.face is not None:
            face, face_c = rows(self.face), confidence(self.face_confidence)
        if self.hips is not None:
            hips, hips_c = rows(self.hips), confidence(self.hips_confidence)
        return FrameKeypoints(
            uv=rows(self.uv),
            confidence=confidence(self.confidence),
            world=world,
            pelvis=pelvis,
            face=face,
            face_confidence=face_c,
            hips=hips,
            hips_confidence=hips_c,
            **given,
        )
