"""The tracker written the way the paper's era would: one particle at a time, numpy and OpenCV.

A working, deliberately straightforward re-implementation of eetorch's tracking method, used by
``experiments/bench.py`` as the speed reference and by ``tests/test_reference_loop.py`` as an
independent check of the batched path. Nothing here uses torch tensors in the hot loop: per
particle, per ball joint and per limb it runs

* forward kinematics from the skeleton description (:func:`eetorch.body.skeleton.ball_joints`,
  the body points of :func:`eetorch.body.model._point_parents` and which DOF moves which point,
  :func:`eetorch.body.model._dof_moves_point`), with the geometric
  Jacobian ``a_i x (p_k - o_i)``, in numpy;
* inverse kinematics by projected Levenberg-Marquardt or by gradient projection with an Armijo
  line search, one problem at a time (the algorithms of :mod:`eetorch.ik`, same stopping rules);
* the features with OpenCV (``cvtColor`` saturation and grey, ``Sobel`` / 8 with replicated
  borders, an ``INTER_AREA`` foreground mask);
* per limb: the Gaussian aperture, its ``S x S`` samples read by ``cv2.remap`` (bilinear,
  replicated border, OpenCV's 1/32-pixel fixed-point weights), the in-image coverage weights,
  linear-interpolation histograms by ``np.bincount``, the closed-form EMDs (cumulative sums; the
  median shift for the circular one);
* the background term from a silhouette of filled ``cv2.ellipse`` (sub-pixel ``shift=4``) at the
  mask resolution, XOR the foreground mask (OpenCV's polygonal rasterisation differs from the
  batched path's exact row-span count by a few boundary pixels);
* the bootstrap filter of :mod:`eetorch.filter.smc` with the same semantics: second-order
  prediction, weights ``exp(-E / temperature)``, the weighted-mean estimate before
  multinomial resampling every frame.

Random numbers come from a numpy Generator, so runs are reproducible but do not draw the same
noise as the torch filter; the two agree in distribution, not particle by particle.

    from reference_loop import track_reference
    res = track_reference(frames, T, "ee", body, camera, theta0, background, likelihood,
                          space_cfg, ik_cfg, num_particles=25, seed=0)
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from eetorch.body.model import _dof_moves_point, _point_parents
from eetorch.body.skeleton import END_EFFECTORS, POINTS, STANDARD_JOINTS, ball_joints

EXTENT = 2.5  # aperture half-extent in standard deviations


# ---------------------------------------------------------------------------- kinematics


@dataclass
class Tree:
    """The kinematic tree as plain numpy tables (built by :func:`tree_from_body`).

    Attributes:
        balls: per ball joint, ``(parent ball index or -1, offset (3,), [(dof, axis (3,),
            prismatic), ...])``, parents first.
        lower, upper: joint limits ``(D,)``.
        point_ball: ``(J,)`` ball carrying each body point; ``point_off``: ``(J, 3)`` offsets.
        moves: ``(D, J)`` bool, DOF ``d`` moves point ``k``.
        dof_names: the D names in state order.
        ee_index: ``(3,)`` head, left and right wrist among the points.
        limb_index: ``(L, 2)`` start and end point of every limb; ``limb_width``: ``(L,)``.
        standard_index: ``(10,)`` the standard joints among the points.
    """

    balls: list
    lower: np.ndarray
    upper: np.ndarray
    point_ball: np.ndarray
    point_off: np.ndarray
    moves: np.ndarray
    dof_names: list
    ee_index: np.ndarray
    limb_index: np.ndarray
    limb_width: np.ndarray
    standard_index: np.ndarray

    @property
    def dof(self) -> int:
        return len(self.dof_names)


def tree_from_body(body) -> Tree:
    """Numpy tables of an :class:`eetorch.body.BodyModel` (bones, spine, limbs, DOF order)."""
    pts = _point_parents(body.bones, body.spine_segments)
    joints = ball_joints(body.spine_segments)
    bidx = {j.name: i for i, j in enumerate(joints)}
    names = list(body.dof_names)
    balls = []
    for j in joints:
        if j.at == "world":
            parent, off = -1, np.zeros(3)
        else:
            parent, off = bidx[pts[j.at][0]], np.asarray(pts[j.at][1], dtype=np.float64)
        axes = [
            (names.index(f"{j.name}_{a.name}"), np.asarray(a.axis, dtype=np.float64), a.prismatic)
            for a in j.axes
        ]
        balls.append((parent, off, axes))
    point_ball = np.array([bidx[pts[p][0]] for p in POINTS])
    point_off = np.array([pts[p][1] for p in POINTS], dtype=np.float64)
    parents = [b[0] for b in balls]
    ball_dofs = [[d for d, _, _ in axes] for _, _, axes in balls]
    moves = np.array(_dof_moves_point(parents, ball_dofs, point_ball.tolist(), len(names)))
    pidx = {p: i for i, p in enumerate(POINTS)}
    return Tree(
        balls=balls,
        lower=body.lower.detach().cpu().double().numpy(),
        upper=body.upper.detach().cpu().double().numpy(),
        point_ball=point_ball,
        point_off=point_off,
        moves=moves,
        dof_names=names,
        ee_index=np.array([pidx[p] for p in END_EFFECTORS]),
        limb_index=np.array([[pidx[lb.start], pidx[lb.end]] for lb in body.limbs]),
        limb_width=np.array([lb.width for lb in body.limbs], dtype=np.float64),
        standard_index=np.array([pidx[p] for p in STANDARD_JOINTS]),
    )


def rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation ``(3, 3)`` by ``angle`` about the unit ``axis``."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


def forward_kinematics(tree: Tree, theta: np.ndarray):
    """One pose: points ``(J, 3)``, DOF world axes ``(D, 3)`` and axis origins ``(D, 3)``."""
    D = tree.dof
    rots, origins = [], []
    axis_w, origin_d = np.zeros((D, 3)), np.zeros((D, 3))
    for parent, off, axes in tree.balls:
        if parent < 0:
            W, o = np.eye(3), off.copy()
        else:
            W, o = rots[parent], origins[parent] + rots[parent] @ off
        for d, a, prismatic in axes:
            axis_w[d] = W @ a
            if prismatic:
                o = o + axis_w[d] * theta[d]
            else:
                W = W @ rodrigues(a, theta[d])
        for d, _, _ in axes:
            origin_d[d] = o  # a DOF's axis passes through its ball joint's origin
        rots.append(W)
        origins.append(o)
    pts = np.array([origins[b] + rots[b] @ off for b, off in zip(tree.point_ball, tree.point_off)])
    return pts, axis_w, origin_d


def points_and_jacobian(tree: Tree, theta: np.ndarray, index: np.ndarray):
    """Points ``(K, 3)`` and geometric Jacobian ``(K, 3, D)`` of the points ``index``."""
    pts, axis_w, origin = forward_kinematics(tree, theta)
    p = pts[index]
    J = np.zeros((len(index), 3, tree.dof))
    prism = {d for _, _, axes in tree.balls for d, _, pr in axes if pr}
    for k, pk_ in enumerate(index):
        for d in range(tree.dof):
            if not tree.moves[d, pk_]:
                continue
            J[k, :, d] = axis_w[d] if d in prism else np.cross(axis_w[d], p[k] - origin[d])
    return p, J


# ---------------------------------------------------------------------------- inverse kinematics


@dataclass
class IKOutcome:
    theta: np.ndarray
    error: float
    iterations: int


def _free(theta, grad, lower, upper):
    eps = 1e-9
    return ~(((theta <= lower + eps) & (grad > 0)) | ((theta >= upper - eps) & (grad < 0)))


def _start(tree, goals, theta0, index) -> tuple:
    """An IK problem's start: ``theta0`` clipped to the limits, its points and Jacobian, the
    objective ``0.5 |goals - points|^2`` and the largest point error."""
    theta = np.clip(theta0, tree.lower, tree.upper)
    pts, J = points_and_jacobian(tree, theta, index)
    f = 0.5 * ((goals - pts) ** 2).sum()
    return theta, pts, J, f, np.linalg.norm(goals - pts, axis=-1).max()


def ik_lm(tree, goals, theta0, index, cfg: Mapping[str, Any], stiffness=None) -> IKOutcome:
    """Projected Levenberg-Marquardt for one problem (the algorithm of ``eetorch.ik``)."""
    lo, hi = tree.lower, tree.upper
    stiff = np.ones(tree.dof) if stiffness is None else stiffness
    lam = float(cfg.get("damping", 1e-3))
    tol = float(cfg.get("tol", 1e-4))
    theta, pts, J, f, err = _start(tree, goals, theta0, index)
    it, max_iter = 0, int(cfg.get("max_iter", 20))
    active = err >= tol
    while active and it < max_iter:
        r = (goals - pts).reshape(-1)
        Jf = J.reshape(-1, tree.dof)
        grad = -Jf.T @ r
        free = _free(theta, grad, lo, hi).astype(float)
        Jm = Jf * free
        if Jm.shape[0] <= tree.dof:  # dual form
            JS = Jm / stiff
            y = np.linalg.solve(JS @ Jm.T + lam * np.eye(Jm.shape[0]), r)
            delta = JS.T @ y
        else:
            delta = np.linalg.solve(Jm.T @ Jm + lam * np.diag(stiff), Jm.T @ r)
        cand = np.clip(theta + delta * free, lo, hi)
        pts_c, J_c = points_and_jacobian(tree, cand, index)
        f_c = 0.5 * ((goals - pts_c) ** 2).sum()
        if f_c < f and np.isfinite(f_c):
            theta, pts, J, f = cand, pts_c, J_c, f_c
            lam = max(
                lam * float(cfg.get("damping_down", 0.3)), float(cfg.get("damping_min", 1e-9))
            )
        else:
            lam *= float(cfg.get("damping_up", 4.0))
        it += 1
        err = np.linalg.norm(goals - pts, axis=-1).max()
        active = err >= tol and lam < 1e10
    return IKOutcome(theta, float(err), it)


def ik_gp(tree, goals, theta0, index, cfg: Mapping[str, Any]) -> IKOutcome:
    """The paper's gradient projection with Armijo backtracking for one problem."""
    lo, hi = tree.lower, tree.upper
    tol = float(cfg.get("tol", 1e-4))
    armijo = float(cfg.get("armijo", 1e-4))

    def objective(th):
        p = forward_kinematics(tree, th)[0][index]
        return 0.5 * ((goals - p) ** 2).sum()

    theta, pts, J, f, err = _start(tree, goals, theta0, index)
    it, max_iter = 0, int(cfg.get("max_iter", 20))
    active = err >= tol
    while active and it < max_iter:
        grad = -np.einsum("ki,kid->d", goals - pts, J)
        g = grad * _free(theta, grad, lo, hi)
        Jg = np.einsum("kid,d->ki", J, g)
        alpha = (g**2).sum() / max((Jg**2).sum(), 1e-30)
        moved = False
        for _ in range(int(cfg.get("backtracks", 12))):
            cand = np.clip(theta - alpha * grad, lo, hi)
            f_c = objective(cand)
            if np.isfinite(f_c) and f_c <= f + armijo * (grad * (cand - theta)).sum():
                theta, moved = cand, True
                break
            alpha *= 0.5
        it += 1
        pts, J = points_and_jacobian(tree, theta, index)
        f = 0.5 * ((goals - pts) ** 2).sum()
        err = np.linalg.norm(goals - pts, axis=-1).max()
        active = moved and err >= tol
    return IKOutcome(theta, float(err), it)


def solve_ik(tree, goals, theta0, index, cfg, stiffness=None) -> IKOutcome:
    """Dispatch on ``cfg["method"]`` (``"lm"`` or ``"gp"``)."""
    method = cfg.get("method", "lm")
    if method == "lm":
        return ik_lm(tree, goals, theta0, index, cfg, stiffness)
    if method == "gp":
        return ik_gp(tree, goals, theta0, index, cfg)
    raise ValueError(f"unknown IK method {method!r}")


def stiffness_vector(tree: Tree, stiffness: Mapping[str, float]) -> np.ndarray:
    """Per-DOF IK damping weights from name prefixes (as ``EndEffectorSpace``)."""
    st = np.ones(tree.dof)
    for prefix, value in stiffness.items():
        st[[i for i, n in enumerate(tree.dof_names) if n.startswith(prefix)]] = float(value)
    return st


# ---------------------------------------------------------------------------- likelihood


@dataclass
class Features:
    stack: np.ndarray  # (H, W, 4) float32: saturation, gx, gy, gradient length
    fg: np.ndarray | None  # (h, w) uint8 0/1, or None


def features(frame: np.ndarray, background: np.ndarray | None, cfg: Mapping[str, Any]) -> Features:
    """OpenCV features of a uint8 RGB frame ``(H, W, 3)``."""
    img = frame.astype(np.float32) / 255.0
    sat = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[..., 1]
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    stack = np.ascontiguousarray(np.dstack([sat, gx, gy, cv2.magnitude(gx, gy)]))
    fg = None
    if background is not None:
        H, W = img.shape[:2]
        s = float(cfg.get("bg_scale", 0.25))
        h, w = max(1, round(H * s)), max(1, round(W * s))
        diff = np.abs(img - background.astype(np.float32) / 255.0).max(-1)
        if (h, w) != (H, W):
            diff = cv2.resize(diff, (w, h), interpolation=cv2.INTER_AREA)
        fg = (diff > float(cfg.get("bg_threshold", 0.1))).astype(np.uint8)
    return Features(stack, fg)


def _histogram(values, weights, k, lo, hi, circular, eps):
    pos = (values - lo) / ((hi - lo) / k) - 0.5
    pos = np.mod(pos, k) if circular else np.clip(pos, 0.0, k - 1.0)
    i0 = np.floor(pos).astype(np.int64)
    f = pos - i0
    i0 = i0 % k
    i1 = (i0 + 1) % k if circular else np.minimum(i0 + 1, k - 1)
    h = np.bincount(i0, weights * (1.0 - f), k) + np.bincount(i1, weights * f, k)
    return (h + eps / k) / (h.sum() + eps)


@dataclass
class Appearance:
    sat: np.ndarray  # (L, K)
    tex: np.ndarray  # (L, K)
    alpha_T: np.ndarray  # (L,)
    alpha_C: np.ndarray  # (L,)


def _aperture(s0, s1, width, min_length):
    delta = s1 - s0
    d = float(math.hypot(delta[0], delta[1]))
    v1 = delta / d if d > 0 else np.array([1.0, 0.0])
    v2 = np.array([-v1[1], v1[0]])
    sd1 = max(d, min_length) / (2.0 * EXTENT)
    return 0.5 * (s0 + s1), v1, v2, sd1, sd1 * math.sqrt(width)


def limb_histograms(feats: Features, seg: np.ndarray, width: np.ndarray, cfg) -> tuple:
    """One particle: saturation and orientation histograms ``(L, K)`` of its limbs ``(L, 2, 2)``."""
    stack = feats.stack
    H, W = stack.shape[:2]
    K, S = int(cfg.get("bins", 16)), int(cfg.get("patch", 14))
    eps = float(cfg.get("eps", 1e-8))
    t = np.linspace(-EXTENT, EXTENT, S)
    A, B = np.meshgrid(t, t, indexing="ij")
    gauss = np.exp(-(A**2 + B**2) / 2.0)
    signed = math.isclose(float(cfg.get("orientation_period", 2 * math.pi)), 2 * math.pi)
    lo, hi = (-math.pi, math.pi) if signed else (0.0, math.pi)
    sats, texs = [], []
    for n in range(seg.shape[0]):
        mu, v1, v2, sd1, sd2 = _aperture(seg[n, 0], seg[n, 1], width[n], cfg.get("min_length", 1.0))
        x = (mu[0] + A * sd1 * v1[0] + B * sd2 * v2[0]).astype(np.float32)
        y = (mu[1] + A * sd1 * v1[1] + B * sd2 * v2[1]).astype(np.float32)
        smp = cv2.remap(stack, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        cov = np.clip(np.minimum(x + 1.0, W - x), 0, 1) * np.clip(np.minimum(y + 1.0, H - y), 0, 1)
        wgt = (gauss * cov).ravel()
        sat, gx, gy, beta = (smp[..., c].ravel().astype(np.float64) for c in range(4))
        psi = np.arctan2(gx * v2[0] + gy * v2[1], gx * v1[0] + gy * v1[1])  # aperture frame
        if not signed:
            psi = np.mod(psi, math.pi)
        sats.append(_histogram(sat, wgt, K, 0.0, 1.0, False, eps))
        texs.append(_histogram(psi, wgt * beta, K, lo, hi, True, eps))
    return np.array(sats), np.array(texs)


def train(feats: Features, seg0: np.ndarray, width: np.ndarray, cfg) -> Appearance:
    """Model histograms and the entropy weights of eq. (21) at the known pose ``(L, 2, 2)``."""
    sat, tex = limb_histograms(feats, seg0, width, cfg)
    ent = lambda p: -(p * np.log(np.maximum(p, 1e-12))).sum(-1)  # noqa: E731
    h_c, h_t = ent(sat), ent(tex)
    tot = np.maximum(h_c + h_t, np.finfo(np.float64).tiny)
    return Appearance(sat, tex, h_c / tot, h_t / tot)


def background_distance(feats: Features, seg: np.ndarray, width: np.ndarray, cfg) -> float:
    """One particle: silhouette of filled ``cv2.ellipse`` XOR foreground, over the mask size."""
    if feats.fg is None:
        return 0.0
    fg = feats.fg
    H, W = feats.stack.shape[:2]
    h, w = fg.shape
    sx, sy = w / W, h / H
    r = float(cfg.get("bg_mahalanobis", 2.5))
    sil = np.zeros((h, w), np.uint8)
    sh = 16  # shift = 4 fractional bits
    for n in range(seg.shape[0]):
        mu, v1, v2, sd1, sd2 = _aperture(seg[n, 0], seg[n, 1], width[n], cfg.get("min_length", 1.0))
        # the aperture's ellipse in mask pixels: axes scaled by (sx, sy), then re-diagonalised
        M = np.diag([sx, sy]) @ np.column_stack([v1 * sd1, v2 * sd2])
        U, sv, _ = np.linalg.svd(M)
        centre = ((mu[0] + 0.5) * sx - 0.5, (mu[1] + 0.5) * sy - 0.5)
        ang = math.degrees(math.atan2(U[1, 0], U[0, 0]))
        cv2.ellipse(
            sil,
            (round(centre[0] * sh), round(centre[1] * sh)),
            (max(0, round(r * sv[0] * sh)), max(0, round(r * sv[1] * sh))),
            ang,
            0,
            360,
            1,
            -1,
            cv2.LINE_8,
            4,
        )
    return float(np.count_nonzero(sil != fg)) / (h * w)


def emd_line(p: np.ndarray, q: np.ndarray) -> float:
    return float(np.abs(np.cumsum(p - q)[:-1]).sum() / p.shape[-1])


def emd_circle(p: np.ndarray, q: np.ndarray) -> float:
    d = np.cumsum(p - q)
    return float(np.abs(d - np.sort(d)[(len(d) - 1) // 2]).sum() / p.shape[-1])  # lower median


def energy(feats: Features, seg: np.ndarray, width, model: Appearance, cfg) -> dict:
    """One particle's energy, eq. (16), with its parts."""
    sat, tex = limb_histograms(feats, seg, width, cfg)
    e_c = np.array([emd_line(sat[n], model.sat[n]) for n in range(len(sat))])
    e_t = np.array([emd_circle(tex[n], model.tex[n]) for n in range(len(tex))])
    limbs = model.alpha_T * e_t + model.alpha_C * e_c
    d_b = background_distance(feats, seg, width, cfg)
    total = float(limbs.sum()) + float(cfg.get("alpha_B", 1.0)) * d_b
    return {
        "total": total,
        "limbs": limbs,
        "emd_texture": e_t,
        "emd_colour": e_c,
        "background": d_b,
    }


# ---------------------------------------------------------------------------- camera


@dataclass
class PinholeCamera:
    K: np.ndarray
    rvec: np.ndarray
    t: np.ndarray
    dist: np.ndarray

    @classmethod
    def from_camera(cls, camera) -> PinholeCamera:
        f = lambda x: x.detach().cpu().double().numpy()  # noqa: E731
        return cls(f(camera.K), cv2.Rodrigues(f(camera.R))[0], f(camera.t), f(camera.dist))

    def project(self, X: np.ndarray) -> np.ndarray:
        """World points ``(N, 3)`` to pixels ``(N, 2)``."""
        uv, _ = cv2.projectPoints(X.reshape(-1, 1, 3), self.rvec, self.t, self.K, self.dist)
        return uv.reshape(-1, 2)


def limb_segments(tree: Tree, camera: PinholeCamera, pts: np.ndarray) -> np.ndarray:
    """Projected limb segments ``(L, 2, 2)`` of one pose's body points ``(J, 3)``."""
    return camera.project(pts[tree.limb_index.reshape(-1)]).reshape(-1, 2, 2)


# ---------------------------------------------------------------------------- the filter


@dataclass
class ReferenceResult:
    """``theta (T, D)``, ``joints (T, 10, 3)``, ``frame_seconds (T,)`` (frame 0: 0),
    ``seconds_per_frame`` (mean over frames 1..), ``ess (T,)``."""

    theta: np.ndarray
    joints: np.ndarray
    frame_seconds: np.ndarray
    seconds_per_frame: float
    ess: np.ndarray


def _reflect(x, lo, hi):
    span = hi - lo
    y = np.mod(x - lo, 2 * span)
    return lo + np.where(y > span, 2 * span - y, y)


def _ee_state(p: np.ndarray) -> np.ndarray:
    return np.concatenate([p[0], p[1] - p[0], p[2] - p[0]])


def _ee_goals(s: np.ndarray) -> np.ndarray:
    return np.stack([s[:3], s[:3] + s[3:6], s[:3] + s[6:9]])


def track_reference(
    frames: Iterable[np.ndarray],
    num_frames: int,
    space: str,
    body,
    camera,
    theta0,
    background: np.ndarray | None,
    likelihood: Mapping[str, Any],
    space_cfg: Mapping[str, Any],
    ik_cfg: Mapping[str, Any],
    num_particles: int,
    seed: int = 0,
) -> ReferenceResult:
    """Track with the per-particle loop.

    Args:
        frames: uint8 RGB frames ``(H, W, 3)``, frame 0 first.
        num_frames: T.
        space: ``"ee"`` or ``"fp"``.
        body: the subject's :class:`eetorch.body.BodyModel` (only its description is used).
        camera: an :class:`eetorch.camera.Camera`.
        theta0: the known initial pose ``(1, D)`` (tensor or array).
        background: the empty scene ``(H, W, 3)`` uint8 or ``None``.
        likelihood: the ``conf/likelihood`` keys (bins, patch, alpha_B, temperature, ...).
        space_cfg: the ``conf/space`` keys (sigma / sigma_rot, sigma_trans, damping, ...).
        ik_cfg: the ``conf/ik`` keys (method, max_iter, tol, ...).
        num_particles: P.
        seed: seed of the numpy Generator.

    Returns:
        A :class:`ReferenceResult`.
    """
    if space not in ("ee", "fp"):
        raise ValueError(f"space must be 'ee' or 'fp', got {space!r}")
    rng = np.random.default_rng(seed)
    tree = tree_from_body(body)
    cam = PinholeCamera.from_camera(camera)
    lik = dict(likelihood)
    temp = float(lik.get("temperature", 0.05))
    width = tree.limb_width
    th0 = np.asarray(
        theta0.detach().cpu().double().numpy() if hasattr(theta0, "detach") else theta0
    )
    th0 = th0.reshape(-1)
    P, D = int(num_particles), tree.dof
    damping = float(space_cfg.get("damping", 0.5))
    it = iter(frames)
    frame0 = next(it)
    f0 = features(frame0, background, lik)
    model = train(f0, limb_segments(tree, cam, forward_kinematics(tree, th0)[0]), width, lik)

    theta = np.repeat(th0[None], P, 0)
    if space == "ee":
        sig = space_cfg.get("sigma", (0.005, 0.03))
        sig = (sig, sig) if isinstance(sig, (int, float)) else tuple(sig)
        sigma = np.array([sig[0]] * 3 + [sig[1]] * 6, dtype=np.float64)
        stiff = stiffness_vector(tree, space_cfg.get("stiffness", {"root": 100.0, "spine": 10.0}))
        project = bool(space_cfg.get("project_state", True))
        mode = space_cfg.get("estimate_mode", "state")
        s = np.repeat(_ee_state(forward_kinematics(tree, th0)[0][tree.ee_index])[None], P, 0)
        s_prev = s.copy()
    else:
        sigma = np.full(D, float(space_cfg.get("sigma_rot", 0.03)))
        for n in ("root_tx", "root_ty", "root_tz"):
            sigma[tree.dof_names.index(n)] = float(space_cfg.get("sigma_trans", 0.005))
        theta_prev = theta.copy()
        limits = space_cfg.get("limits", "reflect")

    est = np.full((num_frames, D), np.nan)
    est[0] = th0
    secs = np.zeros(num_frames)
    ess = np.full(num_frames, float(P))
    for t in range(1, num_frames):
        frame = next(it)
        start = time.perf_counter()
        feats = features(frame, background, lik)
        E = np.zeros(P)
        new_theta = np.empty_like(theta)
        if space == "ee":
            new_s = np.empty_like(s)
        for p in range(P):  # one particle at a time
            if space == "ee":
                pred = s[p] + damping * (s[p] - s_prev[p]) + sigma * rng.standard_normal(9)
                res = solve_ik(tree, _ee_goals(pred), theta[p], tree.ee_index, ik_cfg, stiff)
                th = res.theta
                pts = forward_kinematics(tree, th)[0]
                new_s[p] = _ee_state(pts[tree.ee_index]) if project else pred
            else:
                pred = theta[p] + damping * (theta[p] - theta_prev[p])
                pred = pred + sigma * rng.standard_normal(D)
                th = (
                    _reflect(pred, tree.lower, tree.upper)
                    if limits == "reflect"
                    else np.clip(pred, tree.lower, tree.upper)
                )
                pts = forward_kinematics(tree, th)[0]
            new_theta[p] = th
            E[p] = energy(feats, limb_segments(tree, cam, pts), width, model, lik)["total"]
        lw = -E / temp
        w = np.exp(lw - lw.max())
        w /= w.sum()
        ess[t] = 1.0 / (w**2).sum()
        mean_theta = w @ new_theta
        if space == "ee" and mode == "state":
            goals = _ee_goals(w @ new_s)
            th_est = np.clip(mean_theta, tree.lower, tree.upper)
            est[t] = solve_ik(tree, goals, th_est, tree.ee_index, ik_cfg, stiff).theta
        else:
            est[t] = mean_theta
        anc = rng.choice(P, size=P, p=w)  # multinomial resampling, every frame
        if space == "ee":
            s_prev, s, theta = s[anc], new_s[anc], new_theta[anc]
        else:
            theta_prev, theta = theta[anc], new_theta[anc]
        secs[t] = time.perf_counter() - start
    joints = np.array([forward_kinematics(tree, th)[0][tree.standard_index] for th in est])
    return ReferenceResult(
        est, joints, secs, float(secs[1:].mean()) if num_frames > 1 else 0.0, ess
    )
