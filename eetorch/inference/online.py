"""The loop every online engine runs: frame 0 starts it, each later frame is one step.

An engine (the particle filter's :class:`eetorch.inference.smc.Tracker`, the online fit's
:class:`eetorch.inference.fit.FitTracker`) has ``start(frame0) -> theta0 (1, D)`` and
``step(frame) -> TrackStep``; :func:`run_online` feeds it a sequence's frames and collects the
poses. A frame that cannot be read or a failure mid-sequence ends tracking there: the frames
tracked before it are kept (NaN after) with the error.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.errors import InputError

__all__ = ["TrackResult", "TrackStep", "run_online", "track_result"]


@dataclass(frozen=True)
class TrackStep:
    """One frame of an online engine.

    Attributes:
        t: frame index.
        theta: the estimated pose ``(1, D)``.
        ess: effective sample size of the frame's weights (a filter; NaN for the fit).
        seconds: tracking time of the frame (features + the engine's step).
        depth_flip: the engine is unsure between hypotheses that look alike in the image (the
            fit: another hypothesis within ``inference.ambiguity`` of the best energy).
        recovered: the engine had left the detector's evidence and came back to it in this
            frame (the fit's ``inference.recover``).
    """

    t: int
    theta: Tensor
    ess: float
    seconds: float
    depth_flip: bool = False
    recovered: bool = False


@dataclass
class TrackResult:
    """Output of :func:`track`.

    Attributes:
        theta: estimated joint angles ``(T, D)``; frame 0 is the initial pose.
        joints: estimated standard joints ``(T, 10, 3)`` in the world frame.
        seconds_per_frame: wall-clock tracking time per frame (features + filter step).
        ess: effective sample size per frame ``(T,)`` (frame 0: P).
        frame_seconds: tracking time of each frame ``(T,)``.
        error: why tracking stopped early (frames after it are NaN), or ``None``.
    """

    theta: np.ndarray
    joints: np.ndarray
    seconds_per_frame: float
    ess: np.ndarray
    frame_seconds: np.ndarray
    error: str | None = None


def run_online(
    engine,
    frames: Iterable[np.ndarray],
    num_frames: int,
    body: BodyModel,
    ess0: float = float("nan"),
    progress: Callable[[int, float], None] | None = None,
) -> TrackResult:
    """Run ``engine`` over the first ``num_frames`` of ``frames`` (uint8 RGB, read lazily).

    Args:
        engine: an object with ``start(frame0)`` and ``step(frame)`` (see the module docstring).
        frames: the frames, frame 0 first.
        num_frames: T, the frames to track (frames beyond are not read).
        body: the engine's body model (for the joints of the estimated poses).
        ess0: the ESS reported for frame 0 (the particle count of a filter).
        progress: called as ``progress(t, seconds)`` after every frame.
    """
    it = iter(frames)
    theta0 = engine.start(next(it))
    D = theta0.shape[1]
    theta = np.full((num_frames, D), np.nan)
    theta[0] = theta0.detach().cpu().double().numpy()[0]
    ess = np.full(num_frames, np.nan)
    ess[0] = float(ess0)
    secs = np.full(num_frames, np.nan)
    secs[0] = 0.0
    error = None
    for t in range(1, num_frames):
        try:  # decoding is guarded too: an unreadable frame ends tracking, keeping the frames before
            res = engine.step(next(it))
        except StopIteration:
            error = f"sequence ended at frame {t}, expected {num_frames} frames"
            break
        except InputError as err:  # an unreadable frame: the message names its file and frame
            error = str(err)
            break
        except Exception as err:  # keep what was tracked so far, and the traceback in the log
            logging.getLogger(__name__).error("tracking failed at frame %d", t, exc_info=True)
            error = f"frame {t}: {type(err).__name__}: {err}"
            break
        theta[t] = res.theta.cpu().double().numpy()[0]
        ess[t] = res.ess
        secs[t] = res.seconds
        if progress is not None:
            progress(t, res.seconds)
    return track_result(body, theta, ess, secs, error)


def track_result(
    body: BodyModel, theta: np.ndarray, ess: np.ndarray, secs: np.ndarray, error: str | None
) -> TrackResult:
    """The :class:`TrackResult` of tracked poses ``theta (T, D)`` (NaN rows not tracked): their
    standard joints by forward kinematics, the mean tracking time over frames ``1..``."""
    done = np.isfinite(theta).all(axis=1)
    joints = np.full((theta.shape[0], 10, 3), np.nan)
    th = torch.as_tensor(theta[done], dtype=body.dtype, device=body.device)
    with torch.no_grad():
        joints[done] = body.points(th)[:, body.standard_index].detach().cpu().double().numpy()
    tracked = secs[1:][np.isfinite(secs[1:])]
    return TrackResult(
        theta=theta,
        joints=joints,
        seconds_per_frame=float(tracked.mean()) if tracked.size else 0.0,
        ess=ess,
        frame_seconds=secs,
        error=error,
    )
