"""Configs compose and build; the entry point runs end to end and writes the result contract."""

import json
import os
from pathlib import Path

import numpy as np
import pytest
from helpers import run_python
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.run  # noqa: F401  (registers the config resolvers)
from eetorch.data import REQUIRED_METRIC_KEYS, SequenceFormatError
from eetorch.ik import IKConfig
from eetorch.inference.smc import FilterConfig
from eetorch.likelihood import LikelihoodConfig
from eetorch.session.build import build_space
from eetorch.session.pipeline import run_tracking

CONF = str(Path(__file__).resolve().parents[1] / "conf")


def cfg_dict(*overrides):
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        cfg = compose("run", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.parametrize("space", ["ee", "fp"])
@pytest.mark.parametrize("ik", ["lm", "gp"])
def test_every_group_builds(space, ik):
    from eetorch.body import BodyModel

    cfg = cfg_dict(f"space={space}", f"ik={ik}")
    body = BodyModel()
    s = build_space(cfg["space"], body, IKConfig(**cfg["ik"]))
    assert type(s).__name__ == {"ee": "EndEffectorSpace", "fp": "FullPoseSpace"}[space]
    LikelihoodConfig(**cfg["likelihood"])
    FilterConfig(**cfg["filter"])
    assert cfg["sequence"]["name"] == "default"


def test_sequence_name_from_path():
    assert cfg_dict("sequence.path=/data/seqs/arm_raise")["sequence"]["name"] == "arm_raise"


def test_unknown_space_is_rejected():
    from eetorch.body import BodyModel

    with pytest.raises(ValueError, match="space.name"):
        build_space({"name": "joint"}, BodyModel(), IKConfig())


def _tiny(seq, *extra):
    return cfg_dict(
        f"sequence.path={seq}",
        "sequence.max_frames=6",
        "particles=8",
        "outputs.progress=false",
        *extra,
    )


def test_run_tracking_writes_the_result_contract(short_sequence, tmp_path):
    m = run_tracking(_tiny(short_sequence), tmp_path / "a")
    for key in REQUIRED_METRIC_KEYS:
        assert key in m
    saved = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert saved["num_frames"] == 6 and saved["space"] == "ee" and saved["particles"] == 8
    assert len(saved["per_frame_mpjpe_mm"]) == 6 and saved["per_frame_mpjpe_mm"][0] == 0.0
    with np.load(tmp_path / "a" / "poses.npz") as z:
        assert z["joints3d"].shape == (6, 10, 3)
        assert list(z["joint_names"])[:2] == ["pelvis", "thorax"]
    for f in ("overlay.mp4", "error.png", "trajectories.png", "angles.npz"):
        assert (tmp_path / "a" / f).stat().st_size > 0
    # same config and seed: identical poses.npz
    run_tracking(
        _tiny(short_sequence, "outputs.video=false", "outputs.plots=false"), tmp_path / "b"
    )
    with np.load(tmp_path / "a" / "poses.npz") as a, np.load(tmp_path / "b" / "poses.npz") as b:
        np.testing.assert_array_equal(a["joints3d"], b["joints3d"])


def test_bad_sequence_names_the_file(tmp_path):
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "sequence.json").write_text('{"format": "eetorch-sequence/9"}')
    with pytest.raises(SequenceFormatError, match="sequence.json.*format"):
        run_tracking(_tiny(tmp_path / "bad"), tmp_path / "out")


@pytest.mark.slow
def test_command_line_and_sweep(short_sequence, tmp_path):
    env = dict(os.environ, EETORCH_CACHE=str(tmp_path / "cache"))
    base = [
        "-m",
        "eetorch.run",
        f"sequence.path={short_sequence}",
        "sequence.max_frames=4",
        "outputs.video=false",
        "outputs.progress=false",
    ]
    out = run_python(
        *base, "space=fp", "particles=6", f"hydra.run.dir={tmp_path / 'single'}", env=env
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "mpjpe" in out.stderr + out.stdout
    assert (tmp_path / "single" / "poses.npz").is_file()
    assert (tmp_path / "single" / ".hydra" / "config.yaml").is_file()
    sweep = run_python(
        *base[:2],
        "-m",
        *base[2:],
        "particles=3,5",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        env=env,
    )
    assert sweep.returncode == 0, sweep.stderr[-2000:]
    runs = sorted(p.parent.name for p in (tmp_path / "sweep").glob("*/metrics.json"))
    assert len(runs) == 2 and runs[0].endswith("p3_s0") and runs[1].endswith("p5_s0")


def test_keypoints_auto_and_mediapipe_both_refuse_without_mediapipe(short_sequence, monkeypatch):
    """MediaPipe's absence cannot be produced in this process with it installed: the
    availability check is replaced (tests/test_python_version.py blocks the real import in a
    process of its own). Neither source falls back quietly; ``none`` is no detector."""
    import eetorch.session.build as build
    from eetorch.data import load_sequence
    from eetorch.errors import ConfigError

    seq = load_sequence(short_sequence)
    monkeypatch.setattr(build, "mediapipe_available", lambda: False)
    for source in ("auto", "mediapipe"):
        with pytest.raises(
            ConfigError, match=f"keypoints.source={source}.*needs MediaPipe.*\\+experiment=ee25"
        ):
            build.build_keypoints({"source": source}, seq, 3)
    assert build.build_keypoints({"source": "none"}, seq, 3) is None


def test_the_fit_refuses_without_keypoints(short_sequence, tmp_path, monkeypatch):
    """The online fit has nothing to fit without the detector: one line naming why, before
    anything is tracked (no silent fallback onto another engine)."""
    import eetorch.session.pipeline as pipeline
    from eetorch.errors import ConfigError

    base = [f"sequence.path={short_sequence}", "sequence.max_frames=3", "outputs.video=false"]
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        none = OmegaConf.to_container(
            compose("run", overrides=base + ["keypoints=none"]), resolve=True
        )
        auto = OmegaConf.to_container(compose("run", overrides=base), resolve=True)
    with pytest.raises(
        ConfigError, match="inference=fit needs the detector's keypoints .keypoints.source=none"
    ):
        run_tracking(none, tmp_path / "a")
    monkeypatch.setattr(pipeline, "mediapipe_available", lambda: False)
    with pytest.raises(ConfigError, match="MediaPipe is not installed.*\\+experiment=ee25"):
        run_tracking(auto, tmp_path / "b")
    assert not (tmp_path / "a" / "poses.npz").exists()


def test_the_paper_configurations_are_the_paper_s():
    """+experiment=ee25 / fp5000 and +preset=paper: no keypoints, no annealing, the root held
    by the IK with 5 mm head noise (end-effector space); the default uses all the levers."""

    def cfg(overrides):
        with initialize_config_dir(config_dir=CONF, version_base="1.3"):
            return OmegaConf.to_container(compose("run", overrides=overrides), resolve=False)

    for ov in (["+experiment=ee25"], ["+preset=paper"], ["+experiment=fp5000"]):
        c = cfg(ov)
        assert c["keypoints"]["source"] == "none" and c["filter"]["layers"] == 0, ov
        if c["space"]["name"] == "ee":
            assert c["space"]["root"] == "ik" and c["space"]["sigma"] == [0.005, 0.03], ov
    d = cfg([])
    assert d["keypoints"]["source"] == "auto" and d["keypoints"]["root"] == "follow"
    assert d["space"]["root"] == "state" and d["space"]["root_dofs"] == ["root_yaw"]
    assert cfg(["+experiment=fp5000"])["particles"] == 5000
