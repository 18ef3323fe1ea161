"""A root that follows a subject who walks: the pelvis position from a detector, latched.

The end-effector filter holds the pelvis near where it started (the IK's root stiffness),
which is right for exercises on the spot and wrong for a subject who walks: the estimate
then slides along the viewing rays and ends far from the body (docs/notebook/particle-filter.md). A
monocular detector's placed pelvis (:func:`eetorch.detect.mediapipe.world_from_mediapipe`, one
scale from the known depth of frame 0) follows a walking subject, but its depth is noisy:
on the development set of the mocap benchmark its error is 40-180 mm (standard deviation
over frames, 50 mm bias), far more than a subject on the spot moves. Hence a latch:

1. *Identity.* If frame 0's detection places the pelvis more than ``identity`` metres from
   the known initial pelvis, the detector is on someone else (a second person): never
   follow.
2. *Latch.* The root stays at the initial pelvis until the causal median of the last
   ``window`` placed pelvis positions departs from it by more than ``threshold`` metres
   across the camera's viewing direction, or by more than ``depth_threshold`` along it
   (when the camera is given; the detector's depth is the noisy part: on the development
   set the median of a subject who does not move wanders up to 0.36 m in depth but under
   0.1 m across).
3. *Follow.* From then on the root is the least-squares line through the last ``window``
   placed positions, evaluated at the current frame (a causal estimate without the lag
   of a median at walking speed), blended in over ``ramp`` frames. Frames without a
   detection hold the last value.

Everything is causal (a live session can run it frame by frame with :class:`RootFollower`);
:func:`follow_root` runs it over a whole sequence.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np
import torch

from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm
from eetorch.joints import STANDARD_JOINTS

_PELVIS = STANDARD_JOINTS.index("pelvis")

__all__ = [
    "PelvisDepth",
    "RootFollowConfig",
    "RootFollower",
    "RootPosition",
    "follow_root",
    "session_root",
]


@dataclass(frozen=True)
class RootFollowConfig:
    """Settings of the latched root (``conf/keypoints``: ``root_*``).

    Attributes:
        threshold: metres the median detected pelvis must leave the initial one by to latch
            (across the viewing direction when the camera is given, else in any direction).
        depth_threshold: metres along the camera's optical axis that also latch.
        window: detections of the causal median (latch) and line (follow).
        ramp: frames over which the root blends from the initial pelvis into the line.
        identity: frame 0's detected pelvis farther than this (metres) from the known one
            means the detector is on another person: the root never follows.
        hold_depth: the depth (along the camera's optical axis) latches on its own: the root
            follows the detector across the view once the median departs by ``threshold``
            there, and in depth only once it departs by ``depth_threshold`` along the axis
            (``False``: either departure latches all three). A subject on the spot who squats
            or bends moves across the view while the detector's depth of the pelvis runs
            away (it reads the forward lean short, the foreshortened trunk as distance);
            needs the camera (``camera_R``), without which one latch holds.
    """

    threshold: float = 0.3
    window: int = 5
    ramp: int = 5
    identity: float = 0.3
    depth_threshold: float = 0.6
    hold_depth: bool = False

    @classmethod
    def from_keypoints(cls, kcfg) -> RootFollowConfig:
        """The settings ``keypoints.root_*`` of ``conf/keypoints`` (defaults where absent)."""
        return cls(
            threshold=float(kcfg.get("root_threshold", 0.3)),
            window=int(kcfg.get("root_window", 5)),
            ramp=int(kcfg.get("root_ramp", 5)),
            identity=float(kcfg.get("root_identity", 0.3)),
            depth_threshold=float(kcfg.get("root_depth_threshold", 0.6)),
            hold_depth=bool(kcfg.get("root_hold_depth", False)),
        )

    def __post_init__(self) -> None:
        if not self.threshold > 0:
            raise ValueError(f"root threshold must be > 0, got {self.threshold}")
        if int(self.window) < 1 or int(self.ramp) < 1:
            raise ValueError(f"root window and ramp must be >= 1, got {self.window}, {self.ramp}")
        if not self.identity > 0:
            raise ValueError(f"root identity must be > 0, got {self.identity}")
        if not self.depth_threshold > 0:
            raise ValueError(f"root depth_threshold must be > 0, got {self.depth_threshold}")


class RootFollower:
    """The latched root, one frame at a time.

    Args:
        initial: ``(3,)`` the known pelvis of frame 0 (world, metres).
        cfg: the settings.
        first: ``(3,)`` the detector's placed pelvis in frame 0, or ``None`` if frame 0 has
            no detection (the identity check is then skipped).
        camera_R: ``(3, 3)`` world-to-camera rotation: the latch then tells the viewing
            direction (``depth_threshold``) from across it (``threshold``); ``None``: one
            threshold in every direction.
    """

    def __init__(
        self,
        initial: np.ndarray,
        cfg: RootFollowConfig = RootFollowConfig(),
        first=None,
        camera_R: np.ndarray | None = None,
    ) -> None:
        self.initial = np.asarray(initial, dtype=np.float64).reshape(3)
        self.cfg = cfg
        self._R = None if camera_R is None else np.asarray(camera_R, dtype=np.float64)
        self._recent: deque[tuple[int, np.ndarray]] = deque(maxlen=int(cfg.window))
        self.latched_at: int | None = None  # the first frame that follows (in any direction)
        self.split = bool(cfg.hold_depth) and self._R is not None  # the depth latches apart
        self.across_at: int | None = None  # with split: the first frame following across the view
        self.depth_at: int | None = None  # ... and in depth
        self._t = 0
        self._last = self.initial.copy()
        self.identity_ok = True
        if first is not None and np.all(np.isfinite(first)):
            gap = float(np.linalg.norm(np.asarray(first, dtype=np.float64) - self.initial))
            self.identity_ok = gap <= cfg.identity

    def _moved(self, d: np.ndarray) -> bool:
        """Whether a displacement ``d (3,)`` from the initial pelvis latches the root."""
        if self._R is None:
            return float(np.linalg.norm(d)) > self.cfg.threshold
        dc = self._R @ d  # camera axes: x, y across the view, z along it
        across = float(np.linalg.norm(dc[:2]))
        return across > self.cfg.threshold or abs(float(dc[2])) > self.cfg.depth_threshold

    def update(self, observed: np.ndarray | None) -> np.ndarray:
        """Take the next frame's placed pelvis ``(3,)`` (NaN or ``None``: no detection) and
        return the root ``(3,)`` for that frame."""
        t = self._t
        self._t += 1
        if observed is not None and np.all(np.isfinite(observed)) and self.identity_ok:
            self._recent.append((t, np.asarray(observed, dtype=np.float64).reshape(3)))
        if not self._recent or self._recent[-1][0] != t:
            return self._last.copy()  # no detection now: hold
        X = np.stack([x for _, x in self._recent])  # (n, 3)
        if self.split:
            return self._update_split(t, X)
        if self.latched_at is None:
            if self._moved(np.median(X, axis=0) - self.initial):
                self.latched_at = t
            else:
                return self.initial.copy()
        a = min(1.0, (t - self.latched_at + 1) / float(self.cfg.ramp))
        self._last = (1.0 - a) * self.initial + a * self._now(t, X)
        return self._last.copy()

    def _now(self, t: int, X: np.ndarray) -> np.ndarray:
        """The line through the recent detections ``X (n, 3)`` at frame ``t`` (the last one
        with fewer than three)."""
        if len(X) < 3:
            return X[-1]
        dt = np.array([s - t for s, _ in self._recent], dtype=np.float64)
        A = np.stack([np.ones_like(dt), dt], axis=1)
        return np.linalg.lstsq(A, X, rcond=None)[0][0]

    def _update_split(self, t: int, X: np.ndarray) -> np.ndarray:
        """:meth:`update` with the depth latched apart (:attr:`RootFollowConfig.hold_depth`):
        each of the two latches blends its own part of the displacement in camera axes."""
        dc = self._R @ (np.median(X, axis=0) - self.initial)  # x, y across the view, z along it
        if self.across_at is None and float(np.linalg.norm(dc[:2])) > self.cfg.threshold:
            self.across_at = t
        if self.depth_at is None and abs(float(dc[2])) > self.cfg.depth_threshold:
            self.depth_at = t
        if self.across_at is None and self.depth_at is None:
            return self.initial.copy()
        self.latched_at = min(s for s in (self.across_at, self.depth_at) if s is not None)
        d = self._R @ (self._now(t, X) - self.initial)
        for sl, at in ((slice(0, 2), self.across_at), (slice(2, 3), self.depth_at)):
            d[sl] *= 0.0 if at is None else min(1.0, (t - at + 1) / float(self.cfg.ramp))
        self._last = self.initial + self._R.T @ d
        return self._last.copy()

    def run(self, observed: np.ndarray) -> np.ndarray:
        """The root ``(T, 3)`` of a whole sequence's placed pelvis ``(T, 3)`` (row 0 frame 0's
        detection, taken as the known pose), updating this follower frame by frame."""
        obs = np.asarray(observed, dtype=np.float64)
        if obs.ndim != 2 or obs.shape[1] != 3:
            raise ValueError(f"observed must have shape (T, 3), got {obs.shape}")
        out = np.empty_like(obs)
        if len(obs):
            out[0] = self.initial
            self.update(None)  # frame 0 is the known pose
        for t in range(1, len(obs)):
            out[t] = self.update(obs[t])
        return out

    def session(self, observed: np.ndarray, root: np.ndarray, half_window: int) -> np.ndarray:
        """:func:`session_root` of this follower's latch (each part from its own latch where
        the depth latches apart), for the rows ``root (T, 3)`` it gave for ``observed``."""
        if not self.split:
            return session_root(observed, root, self.latched_at, half_window, self.cfg.ramp)
        a = session_root(observed, root, self.across_at, half_window, self.cfg.ramp)
        d = session_root(observed, root, self.depth_at, half_window, self.cfg.ramp)
        ca, cd = a @ self._R.T, d @ self._R.T  # camera axes
        ca[:, 2] = cd[:, 2]
        return ca @ self._R


def follow_root(
    observed: np.ndarray,
    initial: np.ndarray,
    cfg: RootFollowConfig = RootFollowConfig(),
    camera_R: np.ndarray | None = None,
) -> tuple[np.ndarray, int | None]:
    """The latched root of a whole sequence.

    Args:
        observed: ``(T, 3)`` the detector's placed pelvis per frame (world, metres), NaN
            where there is no detection; row 0 is frame 0's detection (identity check).
        initial: ``(3,)`` the known pelvis of frame 0.
        cfg: the settings.
        camera_R: ``(3, 3)`` the camera's world-to-camera rotation (see :class:`RootFollower`).

    Returns:
        ``(root (T, 3), latched_at)``: row 0 is ``initial``; ``latched_at`` is the first frame
        that follows the detector, or ``None`` if the root never left the initial pelvis.
    """
    obs = np.asarray(observed, dtype=np.float64)
    if obs.ndim != 2 or obs.shape[1] != 3:
        raise ValueError(f"observed must have shape (T, 3), got {obs.shape}")
    f = RootFollower(initial, cfg, first=obs[0] if len(obs) else None, camera_R=camera_R)
    return f.run(obs), f.latched_at


def session_root(
    observed: np.ndarray,
    root: np.ndarray,
    latched_at: int | None,
    half_window: int = 12,
    ramp: int = 5,
) -> np.ndarray:
    """The latched root for the session smoother, which may look ahead: from ``half_window``
    frames before the latch on (where a centred median would have departed), the centred
    median of the placed pelvis over ``2 half_window + 1`` frames (none before that start)
    instead of the causal line through the last few, blended in from the initial pelvis over
    ``ramp`` frames as the causal root is; before that start the causal root's rows (the
    initial pelvis).

    Args:
        observed: ``(T, 3)`` the detector's placed pelvis per frame, NaN without a detection.
        root: ``(T, 3)`` the causal latched root of :func:`follow_root` for ``observed``.
        latched_at: its first following frame, or ``None`` (``root`` is then returned).
        half_window: frames on each side of the median (0: ``root``).
        ramp: frames of the blend (:attr:`RootFollowConfig.ramp`).

    Returns:
        ``(T, 3)``; a frame whose window holds no detection keeps the causal root.
    """
    obs = np.asarray(observed, dtype=np.float64)
    out = np.array(root, dtype=np.float64, copy=True)
    if latched_at is None or half_window < 1:
        return out
    init = out[0].copy()
    start = max(1, int(latched_at) - half_window)  # a look-ahead median departs that much earlier
    for t in range(start, len(obs)):
        w = obs[max(start, t - half_window) : t + half_window + 1]
        w = w[np.isfinite(w).all(axis=1)]
        if len(w):
            a = min(1.0, (t - start + 1) / float(max(1, ramp)))
            out[t] = (1.0 - a) * init + a * np.median(w, axis=0)
    return out


class RootPosition(LeastSquaresTerm):
    """The pelvis near the given root: ``r = S B (X_pelvis - root)``, one group of three.

    ``B`` holds three orthonormal axes (rows) and ``S`` their inverse noises. Without
    ``sigma_vertical``, ``B = R_c`` (the camera's rotation) and ``S = diag(1/sigma, 1/sigma,
    1/sigma_depth)``: the pelvis may move across the camera's view (the 2-D keypoints see that)
    more freely than along it (they hardly see depth). With it, the axes are the ground's
    (world ``+z`` up): across the view's horizontal direction (``sigma``), along it
    (``sigma_depth``) and vertical (``sigma_vertical``: a subject on the spot may sit down,
    squat or jump, which the 2-D sees). ``root`` is the latched root of :func:`follow_root` for
    the frame (:attr:`FrameKeypoints.root`); without one the term measures nothing.
    """

    name = "root"

    def __init__(self, camera, sigma: float = 0.05, sigma_depth: float = 0.05, weight: float = 1.0,
                 sigma_vertical: float | None = None):  # fmt: skip
        dt, dev = camera.R.dtype, camera.R.device
        if sigma_vertical is None:
            s = torch.tensor([sigma, sigma, sigma_depth], dtype=dt, device=dev)
            self.A = camera.R / s[:, None]  # (3, 3)
        else:
            up = torch.tensor([0.0, 0.0, 1.0], dtype=dt, device=dev)
            view = camera.R[2] - (camera.R[2] @ up) * up
            if float(view.norm()) < 1e-6:  # a camera looking straight down: any horizontal axis
                view = camera.R[1] - (camera.R[1] @ up) * up
            view = view / view.norm()
            axes = torch.stack([torch.linalg.cross(up, view), view, up])  # across, along, up
            s = torch.tensor([sigma, sigma_depth, sigma_vertical], dtype=dt, device=dev)
            self.A = axes / s[:, None]
        self.weight, self.robust = float(weight), "l2"

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        root = None if fk is None else fk.root
        if root is None:
            root = frame.extra.get("root")
        if root is None:
            return None
        A = self.A.to(kin.X)
        ok = torch.isfinite(root).all(-1)  # () or (P,): frames with a given root
        r = ((kin.X[:, _PELVIS] - torch.nan_to_num(root)) @ A.T)[:, None]  # (P, 1, 3)
        J = (A @ kin.JX[:, _PELVIS])[:, None] if jacobian else None  # (P, 1, 3, D)
        return LeastSquares(r, J, ok.to(r.dtype).reshape(-1, 1), "l2", self.weight)


class PelvisDepth(LeastSquaresTerm):
    """The body's distance to the camera near the detector's placed pelvis:
    ``r = (z(X_pelvis) - z(pelvis_det)) / sigma`` (robust), where the detection is given."""

    name = "depth"

    def __init__(self, camera, sigma: float = 0.15, robust: str = "huber", weight: float = 1.0):
        self.camera, self.sigma, self.robust, self.weight = (
            camera,
            float(sigma),
            robust,
            float(weight),
        )

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        fk = frame.keypoints
        if fk is None or fk.pelvis is None:
            return None
        ok = torch.isfinite(fk.pelvis).all(-1)
        if not bool(ok.any()):
            return None
        zd = torch.nan_to_num(self.camera.depth(torch.nan_to_num(fk.pelvis)))
        r = ((self.camera.depth(kin.X[:, _PELVIS]) - zd) / self.sigma).reshape(-1, 1, 1)
        J = None
        if jacobian:
            J = (self.camera.R[2] @ kin.JX[:, _PELVIS] / self.sigma)[:, None, None]
        c = torch.where(ok, fk.confidence[..., _PELVIS], 0.0).reshape(-1, 1)
        return LeastSquares(r, J, c, self.robust, self.weight)
