"""One tracking run from plain configuration: load, fit, track, evaluate, write.

The tracking itself is the live session's loop (:func:`eetorch.session.stream.track_frames`,
:func:`~eetorch.session.stream.run_stream`): the frames read from the sequence, its detections
(made once and cached) replayed frame by frame into the causal keypoint evidence; the parts are
built in :mod:`eetorch.session.build`, the pose files written by :mod:`eetorch.session.sinks`.

:func:`run_tracking` is what ``python -m eetorch.run`` calls; it takes a plain dict (the
resolved Hydra config) and an output directory, builds the library's objects, and
returns the metrics. Results (poses.npz, metrics.json) are written before the optional
video and plots, so a failure there never loses them; a failure while tracking still
writes the frames tracked so far (NaN after) with the error in metrics.json.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np
import torch

import eetorch
from eetorch.background import resolve_background
from eetorch.body.skeleton import STANDARD_JOINTS
from eetorch.data import load_sequence, write_results
from eetorch.errors import ConfigError, WriteError
from eetorch.ik import IKConfig
from eetorch.inference.smc import FilterConfig, Tracker
from eetorch.likelihood import LikelihoodConfig
from eetorch.metrics import tracking_metrics
from eetorch.session.build import (
    DTYPES,
    build_fit,
    build_space,
    build_subject,
    mediapipe_available,
    mediapipe_missing,
    run_smoother,
    sequence_detections,
    smoother_holds_start,
)
from eetorch.session.sinks import detector_legs, write_poses
from eetorch.session.stream import track_frames
from eetorch.sweep import (
    atomic_path,
    completed_run,
    config_hash,
    hashed_config,
    remove_temporaries,
    sequence_tags,
)
from eetorch.validate import check_run_config

log = logging.getLogger("eetorch")


def resolve_sequence_path(path: str | None) -> Path:
    """The sequence directory: ``path``, or the embedded default (generated on first use)."""
    if path:
        return Path(path).expanduser()
    from eetorch.synth.default import default_sequence

    return default_sequence()


def load_input(cfg: Mapping[str, Any]):
    """The sequence to track: ``video`` (a user's recording, :mod:`eetorch.data.video`) or
    ``sequence.path`` (a sequence directory, or the embedded default).

    Returns:
        ``(sequence, initialisation)``; the :class:`eetorch.session.init.Initialisation` of a video
        (``None`` for a sequence directory, whose ``initial_pose`` is known).
    """
    seq_cfg = cfg["sequence"]
    if not cfg.get("video"):
        return load_sequence(resolve_sequence_path(seq_cfg.get("path"))), None
    from eetorch.session.init import InitConfig
    from eetorch.session.video import video_sequence

    search = dict(cfg.get("init_search") or {})
    if "pitch_range_deg" in search:
        search["pitch_range_deg"] = tuple(float(v) for v in search["pitch_range_deg"])
    camera = cfg.get("camera") or {}
    if isinstance(camera, str):  # camera=FILE: short for camera.file=FILE (default height, pitch)
        camera = {"file": camera}
    seq, init = video_sequence(
        cfg["video"],
        dict(camera),
        dict(cfg.get("subject") or {}),
        InitConfig(method=str(cfg.get("init", "neutral")), **search),
        lambda joints: build_subject(cfg, joints),
        background=str(seq_cfg.get("background", "auto")),
        background_samples=int(seq_cfg.get("background_samples", 25)),
        likelihood=LikelihoodConfig(**dict(cfg["likelihood"])),
        fps=cfg.get("video_fps"),
    )
    return seq, init


def run_tracking(cfg: Mapping[str, Any], outdir: str | Path) -> dict[str, Any]:
    """Track one sequence and write the run's outputs.

    Args:
        cfg: the resolved configuration (see ``conf/run.yaml``) as plain dicts.
        outdir: the run directory.

    Returns:
        The metrics (also in ``outdir/metrics.json``).
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    check_run_config(cfg)  # ConfigError naming the key, before anything is built or read
    source = str((cfg.get("keypoints") or {}).get("source", "none"))
    if source in ("auto", "mediapipe") and not mediapipe_available():
        raise ConfigError(mediapipe_missing(source))  # before a sequence is rendered or read
    chash = config_hash(cfg)
    if cfg.get("resume", True):
        done = completed_run(outdir, chash, cfg.get("outputs"))
        if done is not None:
            log.info("skipped: %s holds complete results of this config (%s)", outdir, chash)
            return done
    remove_temporaries(outdir)  # left by a killed run
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg["threads"]))
    dtype = DTYPES[cfg.get("dtype", "float32")]
    device = torch.device(cfg.get("device", "cpu"))
    seq_cfg = cfg["sequence"]
    seq, init = load_input(cfg)
    T = (
        seq.num_frames
        if not seq_cfg.get("max_frames")
        else min(seq.num_frames, int(seq_cfg["max_frames"]))
    )
    log.info("sequence %s: %d frames %dx%d at %s fps", seq.path, T, *seq.image_size, seq.fps)
    from eetorch.data.resize import tracking_view

    view, factor = tracking_view(seq, seq_cfg.get("max_size"))
    if factor != 1.0:
        log.info("tracking at %dx%d (sequence.max_size=%s)", *view.image_size, seq_cfg["max_size"])

    body, theta0, fit = build_subject(cfg, seq.initial_joints)
    log.info(
        "subject fitted: %d DOF, initial-pose residual %.1f mm",
        body.dof,
        1e3 * float(fit.error.max()),
    )

    ik = IKConfig(**dict(cfg["ik"]))
    space = build_space(dict(cfg["space"]), body, ik)
    likelihood = LikelihoodConfig(**dict(cfg["likelihood"]))
    filt = FilterConfig(**dict(cfg["filter"]))
    camera = view.camera.to(device=device, dtype=dtype)
    P = int(cfg["particles"])

    bar = None
    if cfg.get("outputs", {}).get("progress", True):
        from tqdm import tqdm

        bar = tqdm(
            total=T - 1,
            desc=(
                "fit"
                if str((cfg.get("inference") or {}).get("name", "smc")) == "fit"
                else f"{cfg['space']['name']} P={P}"
            ),
            unit="frame",
            mininterval=1.0,
        )

    def progress(t: int, seconds: float) -> None:
        if bar is not None:
            bar.set_postfix(fps=f"{1.0 / max(seconds, 1e-9):.1f}")
            bar.update(1)

    background, bg_source = resolve_background(
        view.background,
        view.frames,
        seq_cfg.get("background", "auto"),
        int(seq_cfg.get("background_samples", 25)),
    )
    log.info("background: %s", bg_source)
    kcfg = dict(cfg.get("keypoints") or {})
    if str((cfg.get("inference") or {}).get("name", "smc")) == "fit":  # the fit's terms' evidence
        ecfg = cfg.get("energy") or {}
        if float((ecfg.get("bones") or {}).get("weight", 0.0)) > 0:
            kcfg["world_weight"] = max(float(kcfg.get("world_weight", 0.0)), 1.0)
        if float((ecfg.get("depth") or {}).get("weight", 0.0)) > 0:
            kcfg["depth_sigma"] = float(ecfg["depth"].get("sigma", 0.15))
    detections = sequence_detections(kcfg, seq, T)
    inference = str((cfg.get("inference") or {}).get("name", "smc"))
    if inference == "fit" and detections is None:
        source = kcfg.get("source")  # none (auto or mediapipe without MediaPipe refused above)
        raise ConfigError(
            f"inference=fit needs the detector's keypoints (keypoints.source={source}): pip "
            'install -e ".[keypoints]", or +experiment=ee25 for the paper\'s filter on the '
            "image alone"
        )
    engines = []

    def make_engine(keypoints):
        """The engine on the stream's keypoint term (``None`` without detections)."""
        if inference == "fit":
            engine = build_fit(
                cfg, body, camera, theta0, background, keypoints, seq.initial_joints, init is None
            )
        else:
            engine = Tracker(space, body, camera, theta0, background, likelihood, P, filt,
                             int(cfg.get("seed", 0)), keypoints)  # fmt: skip
        engines.append(engine)
        return engine

    # the same loop as a live session's (session/stream.py): the frames from the file, the
    # detections made beforehand replayed frame by frame into the causal keypoint evidence
    result, keypoints, _ = track_frames(
        view.frames, T, make_engine, body,
        kcfg=None if detections is None else kcfg, camera=view.camera,
        initial_joints=seq.initial_joints, factor=factor, fps=float(seq.fps or 25.0),
        progress=progress, detections=detections, look_ahead=True,
    )  # fmt: skip
    engine = engines[0]
    if bar is not None:
        bar.close()

    est = result.joints
    est[0] = seq.initial_joints  # frame 0 is the known initial pose
    gt = None if seq.gt_joints is None else seq.gt_joints[:T]

    def score(joints: np.ndarray) -> dict[str, Any]:
        return tracking_metrics(
            joints,
            gt,
            seq.camera,
            sequence=seq.name,
            space=cfg["space"]["name"],
            particles=P,
            seed=int(cfg.get("seed", 0)),
            seconds_per_frame=result.seconds_per_frame,
        )

    smoother = str((cfg.get("smoother") or {}).get("name", "none"))
    online = None
    if smoother == "sequence":
        online = (result.theta.copy(), est.copy())
        held = smoother_holds_start(cfg, init is None)
        smoothed_theta, smoother_seconds = run_smoother(
            cfg, body, camera, result, keypoints, engine if inference == "fit" else None,
            known_start=held,
        )  # fmt: skip
        result.theta[:] = smoothed_theta
        done = np.isfinite(smoothed_theta).all(axis=1)
        th = torch.as_tensor(smoothed_theta[done], dtype=body.dtype, device=body.device)
        est = est.copy()
        est[done] = body.points(th)[:, body.standard_index].detach().cpu().double().numpy()
        if held:
            est[0] = seq.initial_joints
    elif smoother != "none":
        raise ValueError(f"smoother.name must be 'none' or 'sequence', got {smoother!r}")
    metrics = score(est)
    metrics["frames_per_second"] = (
        1.0 / result.seconds_per_frame if result.seconds_per_frame > 0 else None
    )
    ess = result.ess[1:][np.isfinite(result.ess[1:])]
    metrics["mean_ess"] = float(ess.mean()) if ess.size else None
    metrics["inference"] = inference
    metrics["background"] = bg_source
    if init is not None:  # a video without a known start pose: how frame 0 was found
        metrics["init"] = init.summary()
    metrics["keypoints"] = "none" if keypoints is None else "mediapipe"
    if keypoints is None and (cfg.get("keypoints") or {}).get("source") == "auto":
        metrics["keypoints"] = "none (MediaPipe not installed)"
    if keypoints is not None:  # the detector is part of the tracking time
        metrics["tracking_seconds_per_frame"] = result.seconds_per_frame
        metrics["keypoint_seconds_per_frame"] = keypoints.seconds_per_frame
        metrics["seconds_per_frame"] = result.seconds_per_frame + keypoints.seconds_per_frame
        metrics["frames_per_second"] = 1.0 / metrics["seconds_per_frame"]
    metrics["smoother"] = smoother
    if online is not None:  # the causal estimate beside the smoothed one
        on = score(online[1])
        metrics["online"] = {k: v for k, v in on.items() if k not in ("config",)}
        metrics["smoother_seconds"] = smoother_seconds
    metrics["error"] = result.error
    metrics["config_hash"] = chash
    metrics["eetorch_version"] = eetorch.__version__
    metrics["threads"] = torch.get_num_threads()
    metrics["sequence_path"] = str(seq.path)
    metrics["tags"] = sequence_tags(seq.path)
    metrics["config"] = hashed_config(cfg)
    # the session's pose files (the live session's sinks too), before metrics.json: resume
    # needs both; the legs are what the legs' exercises are counted on (eetorch.data.legs)
    legs = None if detections is None else detector_legs(detections, est.shape[0])
    write_poses(outdir, result.theta, body.dof_names,
                online=None if online is None else online[1], legs=legs, camera=camera)  # fmt: skip
    write_results(outdir, est, STANDARD_JOINTS, metrics)  # atomic
    if result.error:
        log.error("tracking stopped early: %s (frames tracked so far are saved)", result.error)

    outs = cfg.get("outputs", {})
    title = f"{seq.name}  {cfg['space']['name']}  P={P}  seed={cfg.get('seed', 0)}"
    try:
        from eetorch import viz

        if outs.get("plots", True):
            if metrics.get("per_frame_mpjpe_mm") is not None:
                with atomic_path(outdir / "error.png") as tmp:
                    viz.plot_error(tmp, metrics["per_frame_mpjpe_mm"], title)
            with atomic_path(outdir / "trajectories.png") as tmp:
                viz.plot_trajectories(tmp, est, gt, seq.fps, title)
        if outs.get("video", True):
            with atomic_path(outdir / "overlay.mp4") as tmp:
                viz.write_overlay_video(
                    tmp, islice(iter(seq.frames), T), est, seq.camera, seq.fps, gt
                )
    except WriteError:  # a full disk: the results before it are on disk; one line, exit 2
        raise
    except Exception as err:  # the results are already on disk
        log.error("could not write the video or plots: %s", err)

    def fmt(v):
        return "n/a" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f}"

    log.info(
        "mpjpe %s mm | 2-D %s px | lost frames %s | %.4f s/frame (%s fps)",
        fmt(metrics["mpjpe_mm"]),
        fmt(metrics["mpjpe_2d_px"]),
        metrics["lost_frames"],
        metrics["seconds_per_frame"],
        fmt(metrics["frames_per_second"]),
    )
    log.info("outputs in %s", outdir)
    return metrics
