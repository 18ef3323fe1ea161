"""Streaming API: equals the batch tracker frame by frame, constant memory, headless command."""

import json
from itertools import islice
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.live  # noqa: F401  (registers the config resolvers)
from eetorch.data import load_sequence
from eetorch.exercise.live import LiveSession, draw_feedback, run_live

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def live_cfg(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("exercise_live", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def test_stream_equals_batch_tracking(short_sequence):
    from eetorch.body.subject import fit_subject
    from eetorch.ik import IKConfig
    from eetorch.inference.smc import FilterConfig, track
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.pipeline import build_space

    cfg = live_cfg("particles=8")
    seq = load_sequence(short_sequence)
    T = 6
    live = LiveSession(
        cfg, seq.camera, seq.initial_joints, "shoulder_abduction", seq.fps, seq.background
    )
    outs = [live.push(f) for f in islice(iter(seq.frames), T)]
    b = cfg["body"]
    body, theta0, _ = fit_subject(
        seq.initial_joints,
        spine_segments=int(b["spine_segments"]),
        hand_ratio=float(b["hand_ratio"]),
        head_top_ratio=float(b["head_top_ratio"]),
    )
    space = build_space(cfg["space"], body, IKConfig(**cfg["ik"]))
    res = track(
        islice(iter(seq.frames), T),
        T,
        space,
        body,
        seq.camera.to(dtype=torch.float32),
        theta0,
        seq.background,
        LikelihoodConfig(**cfg["likelihood"]),
        8,
        FilterConfig(**cfg["filter"]),
        seed=0,
    )
    got = np.stack([o.theta for o in outs])
    np.testing.assert_allclose(got, res.theta, atol=1e-6)
    np.testing.assert_allclose(np.stack([o.joints for o in outs]), res.joints, atol=1e-5)
    assert [o.t for o in outs] == list(range(T))
    assert outs[0].angles["l_shoulder_abduction"] == pytest.approx(8.0, abs=0.5)
    img = draw_feedback(seq.frames[T - 1], outs[-1], seq.camera, live.exercise, 10)
    assert img.shape == seq.frames[0].shape and (img != seq.frames[T - 1]).any()


def reachable_bytes(obj, seen=None) -> int:
    """Bytes of every tensor, array and container element reachable from ``obj``."""
    import collections
    import types

    seen = set() if seen is None else seen
    if id(obj) in seen or isinstance(obj, (type, types.ModuleType, types.FunctionType)):
        return 0
    seen.add(id(obj))
    if isinstance(obj, torch.Tensor):
        return obj.numel() * obj.element_size()
    if isinstance(obj, np.ndarray):
        return obj.nbytes
    if isinstance(obj, (str, bytes, int, float, bool, type(None))):
        return 8
    if isinstance(obj, dict):
        return sum(reachable_bytes(k, seen) + reachable_bytes(v, seen) for k, v in obj.items())
    if isinstance(obj, (list, tuple, set, frozenset, collections.deque)):
        return 8 + sum(reachable_bytes(v, seen) for v in obj)
    d = getattr(obj, "__dict__", None)
    return 8 + (reachable_bytes(d, seen) if d is not None else 0)


def test_stream_memory_is_constant(short_sequence):
    cfg = live_cfg("particles=4")
    seq = load_sequence(short_sequence)
    frames = [seq.frames[t] for t in range(4)]

    class Hoarding(LiveSession):  # the negative control: keeps every frame's result
        def push(self, frame):
            out = super().push(frame)
            self.kept = [*getattr(self, "kept", []), out]
            return out

    for cls, grows in ((LiveSession, False), (Hoarding, True)):
        live = cls(cfg, seq.camera, seq.initial_joints, "waving", seq.fps, seq.background)
        for f in frames * 2:
            live.push(f)
        before = reachable_bytes(live)
        for f in frames * 2:
            live.push(f)
        assert (reachable_bytes(live) > before) == grows, cls.__name__


def test_live_command_records_headless(short_sequence, tmp_path):
    cfg = live_cfg(
        f"sequence.path={short_sequence}",
        "max_frames=5",
        "particles=6",
        "display=false",
        "benchmark=true",
        "exercise=shoulder_abduction",
    )
    rep = run_live(cfg, tmp_path)
    assert (tmp_path / "live.mp4").stat().st_size > 1000
    disk = json.loads((tmp_path / "live.json").read_text())
    assert disk["frames"] == 5 and disk["live_fps"] > 0
    b = disk["benchmark"]
    assert b["frames_per_round"] == 4 and b["plain_fps_median"] > 0 and b["live_fps_median"] > 0
    assert rep["count"] == 0 and rep["displayed"] is False
    import cv2

    cap = cv2.VideoCapture(str(tmp_path / "live.mp4"))
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    cap.release()
