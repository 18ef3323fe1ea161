"""The online fit: per frame, the known skeleton fitted to all the evidence by Gauss-Newton.

Where the evidence is good, optimise; sample only over the ambiguities. Per frame ``t``:

1. *Prediction*: ``theta^pred = theta_{t-1} + velocity (theta_{t-1} - theta_{t-2})`` within
   the joint limits (the temporal prior's mean, :class:`eetorch.energy.prior.TemporalPrior`).
2. *Hypotheses*, solved together as one batch by :func:`eetorch.inference.solver.solve`
   (Levenberg-Marquardt on every least-squares term, within the joint limits): the prediction
   scored against the detections, and (``mirror``) against the detections with left and right
   exchanged (the detector swaps the sides of a person seen from behind or without a face).
3. *Depth flips* (``flips``): from the best solution, every arm's kinematic jumps
   (:func:`eetorch.inference.hypotheses.arm_flips`: the same pixels, the same bone lengths, the
   other depth of the elbow and/or the wrist), each reached by IK within the joint limits (a
   flip the IK cannot reach within ``flip_tolerance`` breaks a limit and is dropped) and
   refined by the solver.
4. *Choice*: the hypothesis of the lowest energy, where the energy adds the non-least-squares
   terms (the paper's image likelihood, ``-2 log l``) to the least-squares ones.
5. *Off the evidence* (``recover``): where an arm (its elbow and wrist) or the trunk of the
   chosen pose projects farther from the detector's confident keypoints than ``recover`` (the
   median over them, a fraction of the image height), the fit has left the person there (a
   fast arm jumps out of the gate around the prediction, which then hides the detections that
   would bring it back). The detector's placed 3-D pose of the frame, and the chosen pose with
   each arm that is off placed as the detector places it, are reached by IK from the chosen
   pose and refined by the solver with the gate around themselves; every hypothesis is scored
   again with no gate, and the lowest wins. The recovered ones are solved without the temporal
   prior that held the fit where it was (``recover_prior``: whether it counts in the choice). A frame so recovered
   is marked (``TrackStep.recovered``) and starts the next prediction without velocity.

It is deterministic (no random numbers) and causal; :meth:`FitTracker.step` has the same
interface as the particle filter's :class:`eetorch.inference.smc.Tracker`, so either serves a
run, a live session or the session smoother's start.

Shapes: ``D`` degrees of freedom, ``H`` hypotheses.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.camera import Camera, detection_rays
from eetorch.energy.base import Frame, Kinematics, energy_of
from eetorch.energy.keypoints import KeypointTerm
from eetorch.energy.reprojection import lr_mirrored, lr_swapped, mirror_depth_mode
from eetorch.ik import IKConfig
from eetorch.ik import solve as ik_solve
from eetorch.inference.hypotheses import ARMS, arm_flips
from eetorch.inference.smc import TrackStep
from eetorch.inference.solver import SolverConfig, solve

__all__ = ["FitConfig", "FitTracker"]


@dataclass(frozen=True)
class FitConfig:
    """Settings of the online fit (``conf/inference/fit.yaml``).

    Attributes:
        solver: the Levenberg-Marquardt settings of the main solve.
        velocity: weight of the previous velocity in the prediction (0: the previous pose).
        mirror: add the left/right-swapped detections as a hypothesis.
        flips: add every arm's depth flips as hypotheses.
        flip_iterations: solver iterations of the flipped hypotheses.
        flip_tolerance: a flip the IK cannot reach within this distance (m) is dropped.
        flip_threshold: an arm's flips are proposed only where the detector's 3-D directions of
            its upper arm or forearm differ from the solution's by more than this (degrees): the
            detector disagrees with the depth chosen (0: always).
        calibrate: fraction of frame 0's detector offsets to remove in later frames
            (:mod:`eetorch.energy.calibration`; 0: off). Only where the first pose is known.
        recover: the fit is off the evidence where the median distance of its projected joints
            to the detector's confident keypoints exceeds this (fraction of the image height):
            step 5 of the module docstring (0: off).
        recover_confidence: the keypoints that count for that check (the detector's
            confidence at least this); at least ``recover_min_joints`` of them.
        recover_min_joints: fewer confident keypoints than this: no check.
        recover_prior: the temporal prior counts when the recovered hypotheses are compared
            with the others (they are solved without it: the frame's evidence alone, which the
            prior's pull towards the lost pose would otherwise hold back).
        recover_iterations: solver iterations of a recovered hypothesis.
        recover_after: a part is recovered once it has been off for this many frames in a
            row (a detector's glitch lasts a frame or two, a drift longer).
        recover_margin: energy by which a recovered hypothesis must score below the chosen one
            (the detector is not always the one that is right).
        recover_witness: weight of the silhouette (``energy.silhouette``'s settings,
            :class:`~eetorch.energy.silhouette.Silhouette`) in the recovery's choice only: a
            third witness, the image itself, of whether the held pose or the detector's is the
            one off the person; added to every hypothesis's energy before the lowest is chosen
            (0: off; without the empty scene it measures nothing).
        recover_from: the recovered hypotheses: ``"placed"`` (the detector's placed 3-D
            pose), ``"arms"`` (the chosen pose with each arm that is off placed as the
            detector places it relative to the shoulder), ``"rays"`` (the chosen pose with
            each arm that is off moved onto its detections' viewing rays at its own depth),
            ``"chosen"`` (the chosen pose itself, solved with every detection counted),
            ``"root"`` (the trunk off: the chosen pose moved whole onto the detector's placed
            pelvis, its own shape kept rather than the detector's).
        switch_margin: energy by which a hypothesis that reads left and right the other way than
            the previous frame must win (hysteresis against a detector flickering between its
            readings; 0: the lowest energy wins).
        ambiguity: a step is marked unsure (``TrackStep.depth_flip``) where another hypothesis
            (the mirror, a flip) comes within this much energy of the best (2: a likelihood
            ratio of e).
        ambiguity_m: the other reading of the detector's 3-D directions (``calibrate_3d_raw``)
            counts for that mark only where it puts a joint farther than this (metres) from
            the best pose's: two readings that agree on the pose are no ambiguity.
        calibrate_3d: rotate the detector's bone directions of later frames by frame 0's
            rotation of each onto the true one (:meth:`BoneDirections.calibrate`); likewise.
        calibrate_3d_raw: with ``calibrate_3d``, keep the detector's directions as they are as
            a hypothesis too, and let the energy choose per frame between the two readings
            of the detector (biased as at frame 0, or not): where the bias of frame 0 does
            not hold, the corrected directions disagree with the 2-D keypoints.
        mirror_depth: how the exchanged reading (``mirror``) reads the detector's 3-D
            (``energy.mirror_depth``, :data:`eetorch.energy.reprojection.MIRROR_DEPTH_MODES`):
            ``"false"`` relabelled only, ``"true"`` also reflected in depth
            (:func:`eetorch.energy.reprojection.lr_mirrored`: a detector that took the front
            for the back), ``"both"`` each a hypothesis of its own. Every hypothesis carries
            its reading (``Frame.extra["lr_mirror"]``), and :attr:`FitTracker.mirrored` the
            chosen one's per frame, for the terms, the recovery, the flips and the smoother.
    """

    solver: SolverConfig = field(default_factory=SolverConfig)
    velocity: float = 0.5
    mirror: bool = True
    flips: bool = True
    flip_iterations: int = 4
    flip_tolerance: float = 0.03
    flip_threshold: float = 0.0
    calibrate: float = 0.0
    calibrate_3d: bool = False
    calibrate_3d_raw: bool = True
    ambiguity: float = 2.0
    ambiguity_m: float = 0.05
    switch_margin: float = 0.0
    recover: float = 0.0
    recover_confidence: float = 0.5
    recover_min_joints: int = 4
    recover_prior: bool = False
    recover_iterations: int = 8
    recover_margin: float = 0.0
    recover_after: int = 1
    recover_from: tuple[str, ...] = ("placed", "arms")
    recover_witness: float = 0.0
    mirror_depth: str = "false"

    def __post_init__(self) -> None:
        object.__setattr__(self, "mirror_depth", mirror_depth_mode(self.mirror_depth))

    @property
    def reflects(self) -> bool:
        """Whether an exchanged reading may be reflected in depth (``mirror_depth`` true or
        both): the hypotheses then carry their reading, ``Frame.extra["lr_mirror"]``."""
        return self.mirror_depth != "false"


def previous_detections(keypoints, t: int, dtype=torch.float64, device=None) -> Tensor | None:
    """The detections ``(10, 2)`` of frame ``t - 1`` (NaN where not confident), for the
    reprojection's track gate (:mod:`eetorch.energy.reprojection`); ``None`` at the start."""
    pk = keypoints.frame(t - 1, dtype, device) if t > 0 else None
    if pk is None:
        return None
    return torch.where((pk.confidence > 0)[:, None], pk.uv, float("nan"))


class FitTracker:
    """The online fit over a stream of frames: :meth:`start` with frame 0, then :meth:`step`.

    Args:
        body: the subject's body model (device and dtype of the computation).
        camera: the camera, on the body's device and dtype.
        theta0: the known (or initialised) pose of frame 0 ``(1, D)``.
        terms: the energy's terms (:mod:`eetorch.energy`).
        keypoints: the detector's evidence, read one frame at a time (``None``: none).
        config: :class:`FitConfig`.
        features: ``frame (H, W, 3) uint8 -> image features`` for terms that read the image
            (the paper's likelihood), or ``None``.
        start_hook: called as ``start_hook(frame0, theta0)`` at :meth:`start` (e.g. to learn the
            image term's appearance in frame 0).
    """

    def __init__(
        self,
        body: BodyModel,
        camera: Camera,
        theta0: Tensor,
        terms: list,
        keypoints: KeypointTerm | None,
        config: FitConfig = FitConfig(),
        features=None,
        start_hook=None,
        witness=None,
    ) -> None:
        self.body, self.camera, self.theta0 = body, camera, theta0.detach()
        self.terms, self.keypoints, self.config = list(terms), keypoints, config
        self.features, self.start_hook = features, start_hook
        self.witness = witness
        self._track_gate = any(getattr(t, "gate_mode", "") == "track" for t in self.terms)
        self._t = 0
        self.prev = self.prev2 = self.theta0
        self._ik = IKConfig(method="lm", max_iter=15, tol=1e-3)
        self._std = body.standard_index
        self.swapped: list[bool] = [False]  # per frame: the chosen hypothesis swapped left/right
        self.mirrored: list[bool] = [False]  # ... and read the detector's 3-D reflected in depth
        self.recovered: list[bool] = [False]  # per frame: off the evidence, the detector's pose won
        self.off_evidence: list[bool] = [False]  # per frame: the check of step 5 fired
        self._off_run: dict[str, int] = {}  # the parts off now: for how many frames in a row
        # per frame: the chosen hypothesis read the detector's 3-D directions with frame 0's
        # correction (None: no 3-D calibration, every frame reads them so)
        self.calibrated: list[bool] | None = None

    @property
    def t(self) -> int:
        """Index of the next frame (0 before :meth:`start`)."""
        return self._t

    def start(self, frame0: np.ndarray) -> Tensor:
        """Begin at the known pose of frame 0; returns it ``(1, D)``."""
        if self.start_hook is not None:
            self.start_hook(frame0, self.theta0)
        if (self.config.calibrate > 0 or self.config.calibrate_3d) and self.keypoints is not None:
            self._calibrate()
        self.prev = self.prev2 = self.theta0
        self._t = 1
        self.swapped, self.mirrored = [False], [False]
        self.recovered, self.off_evidence = [False], [False]
        self._off_run: dict[str, int] = {}
        self.calibrated = [True] if self._two_readings() else None
        return self.theta0

    def _two_readings(self) -> bool:
        """Whether the 3-D directions are read both ways (calibrated and raw) per frame."""
        cfg = self.config
        return bool(cfg.calibrate_3d and cfg.calibrate_3d_raw) and any(
            getattr(term, "correction", None) is not None for term in self.terms
        )

    def _calibrate(self) -> None:
        """Frame 0's detector offsets into the reprojection terms (see :attr:`FitConfig.calibrate`)."""
        from eetorch.energy.calibration import detector_offsets

        b = self.body
        fk0 = self.keypoints.frame(0, b.dtype, b.device)
        if fk0 is None or not fk0.detected:
            return
        X0 = b.points(self.theta0)[0, self._std]
        off = detector_offsets(self.camera, X0, fk0, self.config.calibrate)
        for term in self.terms:
            if term.name == "reprojection" and self.config.calibrate > 0:
                term.calibrate(b, self.theta0, off)
            if term.name == "bones" and self.config.calibrate_3d:
                term.calibrate(b, self.theta0, off, fk0, X0)

    def prediction(self) -> Tensor:
        """``(1, D)`` the constant-velocity prediction of the next pose, within the limits."""
        v = float(self.config.velocity)
        return self.body.fit_clamp(self.prev + v * (self.prev - self.prev2))

    @torch.no_grad()
    def step(self, frame: np.ndarray) -> TrackStep:
        """Fit the next frame (uint8 RGB ``(H, W, 3)``)."""
        if self._t == 0:
            raise RuntimeError("FitTracker.step before FitTracker.start(frame0)")
        begin = time.perf_counter()
        t, b, cfg = self._t, self.body, self.config
        fk = None
        if self.keypoints is not None:
            fk = self.keypoints.frame(t, b.dtype, b.device)
        image = self.features(frame) if self.features is not None else None
        pred = self.prediction()
        gate_at = self.camera.project(b.points(pred)[:, self._std])[0]
        detected = fk is not None and fk.detected
        swaps = [False, True] if (cfg.mirror and detected) else [False]
        mode = cfg.mirror_depth
        mirrors = [s and mode == "true" for s in swaps]  # the exchanged 3-D reflected in depth
        if mode == "both" and len(swaps) == 2:  # ... or both ways, each a hypothesis
            swaps, mirrors = swaps + [True], mirrors + [True]
        two = self.calibrated is not None and detected
        cal = torch.tensor([True] * len(swaps) + [False] * len(swaps) if two else [True] * len(swaps),
                           device=b.device)  # fmt: skip
        swap = torch.tensor(swaps * (2 if two else 1), device=b.device)
        mir = torch.tensor(mirrors * (2 if two else 1), device=b.device)
        extra = {"gate_at": gate_at, "lr_swap": swap, "calibrated": cal}
        if cfg.reflects:
            extra["lr_mirror"] = mir
        if fk is not None and self._track_gate:  # the detector's previous frame (track gate)
            extra["previous_uv"] = previous_detections(self.keypoints, t, b.dtype, b.device)
        for term in self.terms:  # the terms that read the image prepare their evidence
            if hasattr(term, "prepare"):
                extra[term.name] = term.prepare(frame)
        fr = Frame(t, fk, prediction=pred, image=image, extra=extra)
        res = solve(self.terms, b, pred.expand(len(swap), -1), fr, cfg.solver)
        thetas, energies, swapped, readings = [res.theta], [res.energy], [swap], [cal]
        reflected = [mir]
        if cfg.flips and detected:
            k = int(torch.argmin(res.energy))
            sides = self._disputed(res.theta[k : k + 1], fk, bool(swap[k]), bool(mir[k]))
            flipped = self._flips(res.theta[k : k + 1], sides) if sides else None
            if flipped is not None:
                s = swap[k].expand(flipped.shape[0])
                c = cal[k].expand(flipped.shape[0])
                m = mir[k].expand(flipped.shape[0])
                fr.extra["lr_swap"], fr.extra["calibrated"] = s, c
                if cfg.reflects:
                    fr.extra["lr_mirror"] = m
                sub = SolverConfig(**{**cfg.solver.__dict__, "iterations": cfg.flip_iterations})
                r2 = solve(self.terms, b, flipped, fr, sub)
                thetas.append(r2.theta), energies.append(r2.energy), swapped.append(s)
                readings.append(c), reflected.append(m)
        theta = torch.cat(thetas)
        energy = torch.cat(energies)
        sw, rd, mi = torch.cat(swapped), torch.cat(readings), torch.cat(reflected)
        if any(not getattr(term, "least_squares", True) for term in self.terms):
            fr.extra["lr_swap"], fr.extra["calibrated"] = sw, rd
            if cfg.reflects:
                fr.extra["lr_mirror"] = mi
            energy = energy_of(self.terms, Kinematics(b, theta, jacobian=False), fr)
        if cfg.switch_margin > 0:  # hysteresis: the other left/right reading must win clearly
            energy = energy + cfg.switch_margin * (sw != self.swapped[-1]).to(energy.dtype)
        k = int(torch.argmin(energy))
        off = recovered = False
        if cfg.recover > 0:
            parts = self._off_evidence(theta[k : k + 1], fk, bool(sw[k])) if detected else []
            off = bool(parts)
            self._off_run = {p: self._off_run.get(p, 0) + 1 for p in parts}  # consecutive frames
            lasting = [p for p in parts if self._off_run[p] >= cfg.recover_after]
            if lasting:
                got = self._recover(theta, energy, sw, rd, mi, k, lasting, fk, fr, frame)
                if got is not None:
                    theta, energy, sw, rd, mi, k, recovered = got
        best = theta[k : k + 1]
        close = energy - energy[k] < cfg.ambiguity
        close[k] = False
        # the other 3-D reading of the same left/right (calibrated or raw, reflected or not)
        same = (sw == sw[k]) & ((rd != rd[k]) | (mi != mi[k]))
        if bool((close & same).any()):  # ... counts only where it puts a joint elsewhere
            X = b.points(theta[close & same])[:, self._std]
            far = (X - b.points(best)[:, self._std]).norm(dim=-1).amax(-1) > cfg.ambiguity_m
            close[close & same] = far
        unsure = bool(close.any())
        self.swapped.append(bool(sw[k]))
        self.mirrored.append(bool(mi[k]))
        if self.calibrated is not None:
            self.calibrated.append(bool(rd[k]))
        self.recovered.append(recovered)
        self.off_evidence.append(off)
        self.prev2, self.prev = (best, best) if recovered else (self.prev, best)
        self._t += 1
        secs = time.perf_counter() - begin
        return TrackStep(t, best, math.nan, secs, unsure, recovered=recovered)

    def _off_evidence(self, theta: Tensor, fk, swapped: bool) -> list[str]:
        """The parts of the pose ``theta (1, D)`` that are off the detector's confident
        keypoints (read left/right as ``swapped``; :attr:`FitConfig.recover`): ``"l"``, ``"r"``
        (an arm: the median distance over its confident elbow and wrist) and ``"trunk"`` (the
        other joints, at least ``recover_min_joints`` of them confident)."""
        cfg, b = self.config, self.body
        sw = torch.tensor([swapped], device=b.device)
        uv = lr_swapped(fk.uv, sw)[0]
        c = lr_swapped(fk.confidence, sw, vector=False)[0]
        ok = torch.isfinite(uv).all(-1) & (c >= cfg.recover_confidence)
        at = self.camera.project(b.points(theta)[:, self._std])[0]
        d = (at - torch.nan_to_num(uv)).norm(dim=-1)
        limit = cfg.recover * float(self.camera.image_size[1])
        off, arms = [], set()
        for side, (_, e, w) in ARMS.items():
            arms |= {e, w}
            m = ok[[e, w]]
            if bool(m.any()) and float(d[[e, w]][m].median()) > limit:
                off.append(side)
        trunk = ok.clone()
        trunk[sorted(arms)] = False
        if int(trunk.sum()) >= cfg.recover_min_joints and float(d[trunk].median()) > limit:
            off.append("trunk")
        return off

    def _recover(
        self, theta, energy, sw, rd, mi, k: int, off: list[str], fk, fr: Frame, frame=None
    ):
        """Step 5 for the parts ``off``: the hypotheses of :attr:`FitConfig.recover_from` beside
        ``theta (H, D)`` (those from the detector's placed 3-D pose only where it has one in
        this frame), reached by IK and refined by the solver on the frame's evidence. Returns
        ``(theta, energy, sw, rd, mi, k, True)`` of every hypothesis scored without the gate where
        a recovered one scores below the chosen one ``k`` (by ``recover_margin``), else
        ``None``; with a :attr:`witness` (``recover_witness``) its energy on ``frame`` counts
        in that choice for every hypothesis."""
        cfg, b = self.config, self.body
        X = b.points(theta[k : k + 1])[0, self._std]
        goals = []
        placed = fk.placed
        if placed is not None and bool(torch.isfinite(placed).all()):
            P = self._read_3d(placed - placed[:1], sw[k], mi[k]) + placed[:1]  # read as the choice
            if "placed" in cfg.recover_from:
                goals.append(placed)
            if "root" in cfg.recover_from and "trunk" in off:  # the chosen shape, moved
                goals.append(X + (P[:1] - X[:1]))  # onto the detector's pelvis
            for side in off if "arms" in cfg.recover_from else ():
                if side in ARMS:
                    s_, e, w = ARMS[side]
                    g = X.clone()
                    g[e] = X[s_] + (P[e] - P[s_])
                    g[w] = g[e] + (P[w] - P[e])
                    goals.append(g)
        if "rays" in cfg.recover_from:  # each arm off: on its detections' rays
            uv = lr_swapped(fk.uv, sw[k : k + 1])[0]
            for side in off:
                if side in ARMS:
                    goals.append(self._on_rays(X, uv, side))
        starts, gated = [], []
        if goals:
            goals = torch.stack(goals)
            ik = ik_solve(
                lambda th: b.points_and_jacobian(th, self._std),
                lambda th: b.points(th)[:, self._std],
                goals,
                theta[k : k + 1].expand(len(goals), -1),
                b.fit_lower,
                b.fit_upper,
                IKConfig(method="lm", max_iter=30, tol=1e-3),
            )
            starts += [ik.theta[h : h + 1] for h in range(len(goals))]
            gated += [True] * len(goals)
        if "chosen" in cfg.recover_from:  # the chosen pose itself, every detection counted
            starts.append(theta[k : k + 1])
            gated.append(False)
        if not starts:
            return None
        n = len(sw)
        readings = torch.unique(torch.stack([sw, rd, mi], dim=1).to(torch.int8), dim=0).bool()
        s, c, m = readings.unbind(1)  # every reading of the detector among the hypotheses
        thetas, ss, cs, ms = [theta], [sw], [rd], [mi]
        evidence = [x for x in self.terms if x.name != "prior"]  # the frame's evidence alone
        sub = SolverConfig(**{**cfg.solver.__dict__, "iterations": cfg.recover_iterations})
        for start, gate in zip(starts, gated):
            at = self.camera.project(b.points(start)[:, self._std])[0] if gate else None
            fr.extra.update(gate_at=at, lr_swap=s, calibrated=c)
            if cfg.reflects:
                fr.extra["lr_mirror"] = m
            r = solve(evidence, b, start.expand(len(s), -1), fr, sub)
            thetas.append(r.theta), ss.append(s), cs.append(c), ms.append(m)
        theta, sw, rd, mi = torch.cat(thetas), torch.cat(ss), torch.cat(cs), torch.cat(ms)
        terms = self.terms if cfg.recover_prior else evidence
        fr.extra.update(gate_at=None, lr_swap=sw, calibrated=rd)
        if cfg.reflects:
            fr.extra["lr_mirror"] = mi
        witness = self.witness is not None and frame is not None
        if witness:  # the image, a third witness: in this choice only
            fr.extra[self.witness.name] = self.witness.prepare(frame)
            terms = [*terms, self.witness]
        energy = energy_of(terms, Kinematics(b, theta, jacobian=False), fr)
        if witness:  # the best of step 4's hypotheses as the witness sees them too
            k = int(torch.argmin(energy[:n]))
        j = n + int(torch.argmin(energy[n:]))
        if not bool(energy[j] < energy[k] - cfg.recover_margin):  # the choice of step 4 stands
            return None
        return theta, energy, sw, rd, mi, j, True

    def _read_3d(self, W: Tensor, swapped, mirrored) -> Tensor:
        """The detector's 3-D joints relative to its pelvis ``W (10, 3)`` read as one hypothesis
        does: left and right exchanged where ``swapped``, reflected in depth (the camera's
        optical axis) where ``mirrored`` (:func:`eetorch.energy.reprojection.lr_mirrored`)."""
        sw = torch.tensor([bool(swapped)], device=W.device)
        mi = torch.tensor([bool(mirrored)], device=W.device)
        return lr_mirrored(W, sw, self.camera.R[2].to(W), mi)[0]

    def _on_rays(self, X: Tensor, uv: Tensor, side: str) -> Tensor:
        """The joints ``X (10, 3)`` with arm ``side``'s elbow and wrist moved onto the viewing
        rays of their detections ``uv (10, 2)`` at their own depths (the camera's z): the
        detector's place in the image, the fit's depth (the IK then keeps the bone lengths;
        keeping them exactly on the rays measured worse on the mocap dev split). A joint
        without a detection stays."""
        cam, out = self.camera, X.clone()
        xn = torch.as_tensor(detection_rays(cam, uv.detach().cpu().numpy()), dtype=X.dtype)
        xn = xn.to(X.device)
        xc = cam.world_to_camera(X)
        for j in ARMS[side][1:]:
            if bool(torch.isfinite(xn[j]).all()):
                z = xc[j, 2]
                out[j] = cam.R.T @ (torch.stack([xn[j, 0] * z, xn[j, 1] * z, z]) - cam.t)
        return out

    def _disputed(self, theta: Tensor, fk, swapped: bool, mirrored: bool = False) -> list[str]:
        """The arms (``"l"``, ``"r"``) whose flips to propose for the pose ``theta (1, D)``: all
        without a threshold or 3-D evidence, else those where the detector's direction of the
        upper arm or forearm differs from the pose's by more than ``flip_threshold``."""
        thr = float(self.config.flip_threshold)
        if thr <= 0 or fk.world is None:
            return ["l", "r"]
        W = self._read_3d(fk.world, swapped, mirrored)
        X = self.body.points(theta)[0, self._std]
        out = []
        for side, (s, e, w) in ARMS.items():
            cos = []
            for a, c in ((s, e), (e, w)):
                u, v = X[c] - X[a], W[c] - W[a]
                cos.append(float((u @ v) / (u.norm() * v.norm()).clamp_min(1e-9)))
            if math.degrees(math.acos(max(-1.0, min(1.0, min(cos))))) > thr:
                out.append(side)
        return out

    def _flips(self, theta: Tensor, sides=("l", "r")) -> Tensor | None:
        """Poses ``(H, D)`` of the depth flips of the arms ``sides`` of ``theta (1, D)`` that
        the IK reaches within the joint limits, or ``None``."""
        b = self.body
        X = b.points(theta)[0, self._std]
        C = self.camera.center.to(X)
        goals = torch.cat([arm_flips(X, C, side) for side in sides])  # (3 sides, 10, 3)
        ok = torch.isfinite(goals).all(-1).all(-1)
        if not bool(ok.any()):
            return None
        goals = goals[ok]
        th0 = theta.expand(goals.shape[0], -1)
        res = ik_solve(
            lambda th: b.points_and_jacobian(th, self._std),
            lambda th: b.points(th)[:, self._std],
            goals,
            th0,
            b.fit_lower,
            b.fit_upper,
            self._ik,
        )
        keep = res.error <= self.config.flip_tolerance
        if not bool(keep.any()):
            return None
        return res.theta[keep]
