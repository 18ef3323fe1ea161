"""The keypoint evidence of a sequence: the detector's joints per frame and the settings of
their terms (2-D reprojection, 3-D shape, pelvis depth, the given root, the refinement).

:class:`KeypointTerm` holds the detections of every frame (arrays indexed by frame ``t``) as
:func:`eetorch.pipeline.keypoint_term` builds them from ``conf/keypoints``; the inference
engines read them (:class:`eetorch.inference.smc.PoseModel`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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
