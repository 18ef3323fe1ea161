"""The tracker: a state space, the body model and the image likelihood as one filter model.

:class:`PoseModel` is the :class:`~eetorch.filter.smc.StateSpaceModel` the particle filter
talks to. :func:`track` runs the bootstrap filter over a sequence, frame by frame, and
returns the estimated poses; it reads frames lazily and never writes files.

Optional 2-D keypoint term (:class:`KeypointTerm`): detections of the standard joints in every
frame (MediaPipe Pose, :mod:`eetorch.detect.mediapipe`) add
``-weight * E_kp / 2`` to each particle's log-likelihood, with ``E_kp`` the
confidence-weighted robust reprojection energy of the particle's projected joints
(:func:`eetorch.energy.robust.keypoint_energy`, noise ``sigma`` as a fraction of the image
height). Near the detections this is the Gaussian log-density of the detections, so it needs no
temperature. In partitioned sampling the shoulders and everything on the trunk count for the
torso, each elbow and wrist for its arm. A gate drops detections far from where the particles
put their joints (``KeypointTerm.gate``): a single-person detector may follow a second person
in the room, and without the gate the term drags the tracker after them.

3-D pose term (``KeypointTerm.world_weight > 0``): MediaPipe also predicts each joint's 3-D
position relative to the hips (its "world" landmarks), learnt from people, so it knows which
way an arm points in depth, which the image terms hardly tell. Its absolute placement is poor
(its size changes from frame to frame) but its shape is good, so the term compares shapes: the
particle's joints relative to its pelvis against the detector's joints relative to its pelvis,
``-world_weight/2 sum_j c_j rho(|(X_j - X_pelvis) - W_j|^2 / world_sigma^2)`` with the same
confidences, gate and robust loss as the 2-D term.

Keypoint-guided proposal (end-effector space, ``KeypointTerm.proposal > 0``): the state *is*
the head and wrist positions, so a detection of them tells the proposal where to look. For a
fraction ``proposal`` of the particles, each end-effector goal predicted by the dynamics is
moved, at its own depth, onto the camera ray through its detection (plus image-plane noise
``sigma``), where the detection's confidence is at least ``min_confidence``; the IK then
solves the pose. Depth, the part a single camera hardly sees, stays the dynamics'. The weights
are not corrected for this proposal (as in the annealed particle filter, the filter is then a
stochastic search rather than an exact posterior).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.body.skeleton import STANDARD_JOINTS
from eetorch.camera import Camera, detection_rays
from eetorch.energy.keypoints import FrameKeypoints, KeypointTerm
from eetorch.energy.robust import ROBUST_LOSSES, keypoint_energy
from eetorch.features import FrameFeatures, compute_features, image_to_tensor
from eetorch.filter.smc import ParticleFilter
from eetorch.inference.online import TrackResult, TrackStep, run_online
from eetorch.likelihood import (
    AppearanceModel,
    LikelihoodConfig,
    energy_terms,
    train_appearance,
)


def limb_partition(limb_names: list[str], partitions: tuple[str, ...]) -> Tensor:
    """Partition index of every limb ``(L,)``: ``l_*`` limbs to ``l_arm``, ``r_*`` to ``r_arm``,
    the rest (torso, head) to ``torso``."""

    def part(name: str) -> str:
        return "l_arm" if name.startswith("l_") else "r_arm" if name.startswith("r_") else "torso"

    return torch.tensor([partitions.index(part(n)) for n in limb_names], dtype=torch.long)


def joint_partition(joint_names: tuple[str, ...], partitions: tuple[str, ...]) -> Tensor:
    """Partition index of every standard joint ``(J,)``: elbows and wrists to their arm, the
    rest (pelvis, thorax, neck, head, shoulders) to ``torso``."""

    def part(name: str) -> str:
        if name.endswith("_elbow") or name.endswith("_wrist"):
            return f"{name[0]}_arm"
        return "torso"

    return torch.tensor([partitions.index(part(n)) for n in joint_names], dtype=torch.long)


_TORSO_JOINTS = ("pelvis", "thorax", "neck", "head", "l_shoulder", "r_shoulder")


def limb_segments(body: BodyModel, camera: Camera, theta: Tensor) -> Tensor:
    """Projected limb segments ``(P, L, 2, 2)`` (start, end pixels) of poses ``theta (P, D)``."""
    pts = body.points(theta)  # (P, J, 3)
    li = body.limb_index()  # (L, 2)
    return camera.project(pts[:, li])  # (P, L, 2, 2)


@dataclass
class PoseModel:
    """The state-space model of the tracker.

    Args:
        space: a :class:`~eetorch.spaces.FullPoseSpace` or :class:`~eetorch.spaces.EndEffectorSpace`.
        body: the subject's body model.
        camera: the sequence camera (same device and dtype as the body).
        appearance: per-limb model histograms (from the first frame).
        theta0: the known initial pose ``(1, D)``.
        keypoints: the optional 2-D keypoint term, indexed by frame ``t``.
    """

    space: object
    body: BodyModel
    camera: Camera
    appearance: AppearanceModel
    theta0: Tensor
    keypoints: KeypointTerm | None = None

    def __post_init__(self) -> None:
        self.width = self.body.limb_widths()
        self.partitions: tuple[str, ...] = tuple(getattr(self.space, "partitions", ()))
        dev = self.body.device
        if self.partitions:
            names = [lb.name for lb in self.body.limbs]
            self._limb_part = limb_partition(names, self.partitions).to(dev)
            self._joint_part = joint_partition(STANDARD_JOINTS, self.partitions).to(dev)
        self._li = self.body.limb_index()
        self._std = self.body.standard_index
        self._torso = torch.tensor([n in _TORSO_JOINTS for n in STANDARD_JOINTS])
        self._pelvis = STANDARD_JOINTS.index("pelvis")
        self._cached: tuple[int, FrameKeypoints | None, Tensor | None] | None = None
        if self.keypoints is not None:
            self._kp_sigma = float(self.keypoints.sigma) * float(self.camera.image_size[1])
            ees = getattr(self.space, "end_effectors", ("head", "l_wrist", "r_wrist"))
            self._ee_joints = [STANDARD_JOINTS.index(n) for n in ees]

    def frame(self, t: int) -> FrameKeypoints | None:
        """The keypoint evidence of frame ``t`` (:meth:`KeypointTerm.frame`), read when frame
        ``t`` is tracked, or ``None`` (no keypoints, or none for that frame)."""
        return self._frame_and_rays(t)[0]

    def _frame_and_rays(self, t: int) -> tuple[FrameKeypoints | None, Tensor | None]:
        """Frame ``t``'s evidence and its detections' normalised rays ``(10, 2)``, cached for
        the frame being tracked."""
        if self.keypoints is None:
            return None, None
        if self._cached is None or self._cached[0] != t:
            fk = self.keypoints.frame(t, self.body.dtype, self.body.device)
            rays = None
            if fk is not None:
                uv = np.asarray(self.keypoints.uv[t])
                rays = torch.as_tensor(detection_rays(self.camera, uv), dtype=fk.uv.dtype)
                rays = rays.to(fk.uv.device)
            self._cached = (t, fk, rays)
        return self._cached[1], self._cached[2]

    def initial_state(self, num_particles: int, generator: torch.Generator) -> dict[str, Tensor]:
        return self.space.initial_state(self.theta0, num_particles)

    def propagate(
        self, state: dict[str, Tensor], t: int, generator: torch.Generator, part: int | None = None
    ):
        kw: dict = {} if part is None else {"part": part}
        kp = self.keypoints
        guided = kp is not None and kp.proposal > 0 and hasattr(self.space, "solve_ik")
        if guided and self.frame(t) is not None:
            kw["adjust"] = lambda goals, part: self._onto_rays(goals, part, t, generator)
        root = self._root_at(t)
        if root is not None:
            kw["root_position"] = root
        return self.space.propagate(state, generator, **kw)

    def _root_at(self, t: int) -> Tensor | None:
        """The given pelvis position ``(3,)`` of frame ``t``, or ``None``."""
        fk = self.frame(t)
        return None if fk is None else fk.root

    def _gated(self, uv_mean: Tensor, uv_det: Tensor, joints: list[int] | None = None) -> Tensor:
        """``1`` where a detection ``(J, 2)`` passes the gate around the particles' mean
        projection ``(J, 2)``, else ``0``; ``joints`` are the standard-joint indices of the
        ``J`` rows (default all ten).

        ``gate_mode="joint"``: each detection within ``gate`` of its own joint (NaN: 0).
        ``"person"``: the median distance of the torso's detections (pelvis, thorax, neck,
        head, shoulders) decides for all joints at once: another person is rejected whole,
        while an arm the particles have lost still pulls them back (per joint, a lost arm's
        detection would be gated out for good). Without a torso detection: per joint.
        """
        gate = self.keypoints.gate * float(self.camera.image_size[1])
        if gate <= 0:
            return torch.ones_like(uv_det[:, 0])
        d = (uv_det - uv_mean).norm(dim=-1)
        each = (d <= gate).to(uv_det.dtype)
        if self.keypoints.gate_mode != "person":
            return each
        torso = self._torso if joints is None else self._torso[joints]
        dt = d[torso.to(d.device)]
        dt = dt[torch.isfinite(dt)]
        if dt.numel() == 0:
            return each
        return (dt.median() <= gate).to(uv_det.dtype).expand_as(each)

    def diffuse(
        self,
        state: dict[str, Tensor],
        t: int,
        generator: torch.Generator,
        scale: float,
        part: int | None = None,
    ):
        root = self._root_at(t)
        if root is None:
            return self.space.diffuse(state, generator, scale, part)
        return self.space.diffuse(state, generator, scale, part, root_position=root)

    def _onto_rays(self, goals: Tensor, part: int | None, t: int, generator) -> Tensor:
        """Move a fraction of the end-effector goals ``(P, K, 3)`` onto the detection rays."""
        kp, cam = self.keypoints, self.camera
        P = goals.shape[0]
        j = self._ee_joints
        fk, all_rays = self._frame_and_rays(t)
        rays, conf = all_rays[j], fk.confidence[j]  # (K, 2), (K,)
        conf = conf * self._gated(cam.project(goals).mean(0), fk.uv[j], j)
        xc = cam.world_to_camera(goals)  # (P, 3, 3)
        z = xc[..., 2:3].clamp_min(1e-3)
        sigma_n = self._kp_sigma / float(cam.K[1, 1])
        noise = torch.randn(
            (P, len(j), 2), generator=generator, dtype=goals.dtype, device=goals.device
        )
        onto = torch.cat([(rays + sigma_n * noise) * z, z], dim=-1)
        ok = (conf >= kp.min_confidence) & torch.isfinite(rays).all(-1)  # (K,)
        if part is not None:
            ok = ok & (self._joint_part[j] == part)
        pick = torch.rand((P, 1), generator=generator, dtype=goals.dtype, device=goals.device)
        sel = (pick < kp.proposal) & ok  # (P, K)
        xc = torch.where(sel[..., None], torch.nan_to_num(onto), xc)
        return (xc - cam.t) @ cam.R  # back to the world: R^T (x_c - t)

    def log_likelihood(
        self, state: dict[str, Tensor], observation: FrameFeatures, t: int, part: int | None = None
    ) -> Tensor:
        """``-E / T`` of every particle ``(P,)``; for partition ``part``, the energy of its limbs
        plus ``1 / K`` of the background term, so the ``K`` partitions' terms add up to ``E``."""
        pts = self.body.points(state["theta"])  # (P, J, 3)
        seg = self.camera.project(pts[:, self._li])  # (P, L, 2, 2)
        terms = energy_terms(observation, seg, self.width, self.appearance)
        if part is None:
            e = terms.total
        else:
            sel = (self._limb_part == part).to(terms.limbs.dtype)
            bg = self.appearance.alpha_B * terms.background / len(self.partitions)
            e = (terms.limbs * sel).sum(-1) + bg
        ll = -e / self.appearance.temperature
        if self.frame(t) is not None:
            ll = ll + self.keypoint_log_likelihood(pts[:, self._std], t, part)
        return ll

    def keypoint_log_likelihood(
        self, X: Tensor, t: int, part: int | None = None, gate_at: Tensor | None = None
    ) -> Tensor:
        """The keypoint terms' log-likelihood ``(P,)`` of standard joints ``X (P, 10, 3)`` in
        frame ``t`` (2-D reprojection, and the 3-D shape and pelvis depth where enabled);
        detections are gated around ``gate_at (10, 2)`` (default: the particles' mean
        projection). Differentiable in ``X``."""
        uv = self.camera.project(X)  # (P, 10, 2)
        kp, fk = self.keypoints, self.frame(t)
        centre = uv.mean(0).detach() if gate_at is None else gate_at
        conf = fk.confidence * self._gated(centre, fk.uv)
        if part is not None:
            conf = conf * (self._joint_part == part).to(conf.dtype)
        e_kp = keypoint_energy(
            uv,
            fk.uv,
            conf,
            self._kp_sigma,
            robust=kp.robust,
            lr_symmetric=kp.lr_symmetric,
        )
        ll = -0.5 * kp.weight * e_kp
        if fk.world is not None:
            rel = X - X[:, self._pelvis : self._pelvis + 1]  # (P, 10, 3)
            w = fk.world  # (10, 3)
            ok = torch.isfinite(w).all(-1)
            r2 = (rel - torch.nan_to_num(w)).square().sum(-1) / kp.world_sigma**2
            c3 = torch.where(ok, conf, torch.zeros_like(conf))
            e3 = (c3 * ROBUST_LOSSES[kp.robust](r2)).sum(-1)
            ll = ll - 0.5 * kp.world_weight * e3
        if fk.pelvis is not None:  # conf is 0 outside the torso's partition
            zd = self.camera.depth(fk.pelvis)
            if bool(torch.isfinite(zd)):
                r2 = ((self.camera.depth(X[:, self._pelvis]) - zd) / kp.depth_sigma).square()
                ll = ll - 0.5 * conf[self._pelvis] * ROBUST_LOSSES[kp.robust](r2)
        return ll

    def refine(self, theta: Tensor, t: int, spread: Tensor, iterations: int) -> Tensor:
        """The reported pose, refined: the mode of the keypoint terms times a Gaussian prior.

        ``argmin_theta -ll_kp(theta) + 1/2 sum_d ((theta_d - theta0_d) / spread_d)^2`` by
        L-BFGS (``iterations`` steps, strong-Wolfe line search) from the filter's estimate
        ``theta (1, D)``, the prior's width ``spread (D,)`` the particles' own weighted spread
        (their posterior's), then projected onto the joint limits. The particles themselves
        are not changed. Without a detection in frame ``t`` the estimate is returned as is.
        """
        kp, fk = self.keypoints, self.frame(t)
        if kp is None or iterations <= 0 or fk is None or not fk.detected:
            return theta
        b = self.body
        theta0 = theta.detach()
        with torch.no_grad():
            gate_at = self.camera.project(b.points(theta0)[:, self._std])[0]
        x = theta0.clone().requires_grad_(True)
        opt = torch.optim.LBFGS(
            [x], lr=1.0, max_iter=int(iterations), line_search_fn="strong_wolfe"
        )

        def closure():
            opt.zero_grad()
            X = b.points(x)[:, self._std]
            prior = 0.5 * ((x - theta0) / spread).square().sum()
            loss = prior - self.keypoint_log_likelihood(X, t, gate_at=gate_at).sum()
            loss.backward()
            return loss

        with torch.enable_grad():
            opt.step(closure)
        return b.clamp(x.detach())

    def estimate(self, state: dict[str, Tensor], weights: Tensor) -> Tensor:
        return self.space.estimate(state, weights)


@dataclass(frozen=True)
class FilterConfig:
    """Particle-filter settings (``conf/filter``)."""

    resampler: str = "multinomial"
    ess_threshold: float = 1.0
    estimator: str = "mean"
    partitioned: bool = False
    layers: int = 0
    beta: float = 0.5
    shrink: float = 0.5


def train_first_frame(
    body: BodyModel,
    camera: Camera,
    theta0: Tensor,
    frame0: Tensor,
    background: Tensor | None,
    cfg: LikelihoodConfig,
) -> AppearanceModel:
    """Per-limb appearance model from the first frame at the known initial pose."""
    f0 = compute_features(frame0, background, cfg.bg_threshold, cfg.bg_scale, cfg.gradient)
    seg0 = limb_segments(body, camera, theta0)
    return train_appearance(f0, seg0, body.limb_widths(), cfg)


class Tracker:
    """The particle filter over a stream of frames: :meth:`start` with frame 0, then :meth:`step`.

    :func:`track` runs it over a whole sequence; a live session pushes camera frames one by
    one. Memory is constant in the number of frames.

    Args:
        space, body, camera, theta0, background, likelihood, num_particles, filter_cfg, seed,
        keypoints: as in :func:`track` (``background`` ``(H, W, 3)`` uint8 or ``None``).
    """

    def __init__(
        self,
        space,
        body: BodyModel,
        camera: Camera,
        theta0: Tensor,
        background: np.ndarray | None,
        likelihood: LikelihoodConfig,
        num_particles: int,
        filter_cfg: FilterConfig = FilterConfig(),
        seed: int = 0,
        keypoints: KeypointTerm | None = None,
    ) -> None:
        self.space, self.body, self.camera, self.theta0 = space, body, camera, theta0
        self.likelihood, self.num_particles = likelihood, int(num_particles)
        self.filter_cfg, self.seed, self.keypoints = filter_cfg, int(seed), keypoints
        dt, dev = body.dtype, body.device
        self._bg = None if background is None else image_to_tensor(background, dt, dev)
        self.model: PoseModel | None = None
        self.pf: ParticleFilter | None = None
        self._pool = None  # the thread that computes a frame's features (see step)

    @property
    def t(self) -> int:
        """Index of the next frame (0 before :meth:`start`)."""
        return 0 if self.pf is None else self.pf.t

    def _features(self, frame: np.ndarray):
        lk, b = self.likelihood, self.body
        with torch.no_grad():
            img = image_to_tensor(frame, b.dtype, b.device)
            return compute_features(img, self._bg, lk.bg_threshold, lk.bg_scale, lk.gradient)

    def close(self) -> None:
        """Stop the features' thread (a later :meth:`step` starts it again)."""
        if self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None

    def start(self, frame0: np.ndarray) -> Tensor:
        """Learn the appearance in frame 0 at the known pose; returns that pose ``(1, D)``."""
        b, lk, fc = self.body, self.likelihood, self.filter_cfg
        img = image_to_tensor(frame0, b.dtype, b.device)
        appearance = train_first_frame(b, self.camera, self.theta0, img, self._bg, lk)
        self.model = PoseModel(self.space, b, self.camera, appearance, self.theta0, self.keypoints)
        self.pf = ParticleFilter(
            self.model,
            self.num_particles,
            resampler=fc.resampler,
            ess_threshold=fc.ess_threshold,
            estimator=fc.estimator,
            generator=torch.Generator(device=b.device).manual_seed(self.seed),
            t0=1,
            partitioned=fc.partitioned,
            layers=fc.layers,
            beta=fc.beta,
            shrink=fc.shrink,
        )
        return self.theta0

    @torch.no_grad()
    def step(self, frame: np.ndarray) -> TrackStep:
        """Track the next frame (uint8 RGB ``(H, W, 3)``)."""
        if self.pf is None:
            raise RuntimeError("Tracker.step before Tracker.start(frame0)")
        begin = time.perf_counter()
        # the frame's image features are computed in a thread while the particles propagate
        # (the propagation does not read the frame): the same poses, less time per frame
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(1, thread_name_prefix="eetorch-features")
        feats = self._pool.submit(self._features, frame)
        t = self.pf.t
        res = self.pf.step(feats)
        theta = res.estimate.detach()
        kp = self.keypoints
        if kp is not None and kp.refine > 0:
            spread = particle_spread(self.pf, kp.refine_spread_min)
            theta = self.model.refine(theta, t, spread, kp.refine)
        return TrackStep(t, theta, res.ess, time.perf_counter() - begin)


def particle_spread(pf: ParticleFilter, floor: float) -> Tensor:
    """The filter's particles' weighted standard deviation per DOF ``(D,)``, at least
    ``floor`` (the prior width of :meth:`PoseModel.refine`)."""
    th = pf.state["theta"]
    w = pf.log_weights.normalized.to(th.dtype)[:, None]
    mean = (w * th).sum(0, keepdim=True)
    return ((w * (th - mean).square()).sum(0)).sqrt().clamp_min(floor)


def track(
    frames: Iterable[np.ndarray],
    num_frames: int,
    space,
    body: BodyModel,
    camera: Camera,
    theta0: Tensor,
    background: np.ndarray | None,
    likelihood: LikelihoodConfig,
    num_particles: int,
    filter_cfg: FilterConfig = FilterConfig(),
    seed: int = 0,
    progress: Callable[[int, float], None] | None = None,
    keypoints: KeypointTerm | None = None,
) -> TrackResult:
    """Track a sequence with the bootstrap particle filter.

    Args:
        frames: uint8 RGB frames ``(H, W, 3)``, frame 0 first (read lazily).
        num_frames: number of frames T to track (frames beyond are not read).
        space: the state space (its body is ``body``).
        body: the subject's body model (device and dtype of the computation).
        camera: the camera, on the body's device and dtype.
        theta0: the known initial pose ``(1, D)``.
        background: the empty scene ``(H, W, 3)`` uint8 or ``None``.
        likelihood: likelihood settings.
        num_particles: P.
        filter_cfg: resampling and estimator settings.
        seed: seed of the filter's generator.
        progress: called as ``progress(t, seconds)`` after every frame.
        keypoints: the optional 2-D keypoint term (detections of these frames).

    Returns:
        A :class:`TrackResult`.
    """
    tracker = Tracker(
        space, body, camera, theta0, background, likelihood, num_particles, filter_cfg, seed,
        keypoints,
    )  # fmt: skip
    return run_online(tracker, frames, num_frames, body, float(num_particles), progress)
