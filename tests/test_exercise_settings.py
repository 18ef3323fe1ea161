"""One exercise's tracking settings (eetorch.exercise.settings): merged over the configuration
leaf by leaf, under the command line's own overrides; the shipped configurations' wave."""

from pathlib import Path

import pytest

from eetorch.exercise.settings import exercise_settings, override_keys

CONF = Path(__file__).resolve().parents[1] / "conf"


def _cfg(exercise="waving"):
    return {
        "exercise": exercise,
        "energy": {"prior": {"sigma": {"elbow": 0.11, "shoulder": 0.15}}, "bones": {"sigma": 0.08}},
        "smoother": {"sigma": {"elbow": 0.08}},
        "per_exercise": {
            "waving": {
                "energy": {"prior": {"sigma": {"elbow": 0.3}}},
                "smoother": {"sigma": {"elbow": 0.4}},
            }
        },
    }


def test_the_exercises_settings_are_merged_leaf_by_leaf():
    cfg = _cfg()
    out = exercise_settings(cfg)
    assert out["energy"]["prior"]["sigma"] == {"elbow": 0.3, "shoulder": 0.15}
    assert out["smoother"]["sigma"]["elbow"] == 0.4 and out["energy"]["bones"]["sigma"] == 0.08
    assert cfg["energy"]["prior"]["sigma"]["elbow"] == 0.11  # the input is not changed
    other = exercise_settings(_cfg("arm_circles"))
    assert other["energy"] == _cfg("arm_circles")["energy"]  # no entry: as configured


def test_the_command_lines_keys_keep_the_users_values():
    """A key the user set (``key=``, ``+key=``, ``++key=``), or a key above it, is not replaced;
    the others are."""
    cfg = _cfg()
    cfg["energy"]["prior"]["sigma"]["elbow"] = 0.2  # as Hydra composed it from the override
    out = exercise_settings(cfg, ["energy.prior.sigma.elbow=0.2", "++outputs.progress=false"])
    assert out["energy"]["prior"]["sigma"]["elbow"] == 0.2
    assert out["smoother"]["sigma"]["elbow"] == 0.4
    out = exercise_settings(cfg, ["smoother=none"])  # the whole group chosen by the user
    assert out["smoother"]["sigma"]["elbow"] == 0.08
    assert override_keys(["+a.b=1", "++c=2", "~d", "e=3=4"]) == {"a.b", "c", "d", "e"}


def test_the_shipped_configurations_free_the_elbow_for_a_wave_only():
    """Both exercise commands compose conf/per_exercise; a wave's session tracks with it, a
    lateral raise's with the command's own elbow."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.live  # noqa: F401  (the config resolvers)

    for name in ("exercise", "exercise_live"):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            cfg = OmegaConf.to_container(compose(name, overrides=["exercise=waving"]))
        per = cfg["per_exercise"]
        assert set(per) == {"waving"}, name
        wave = exercise_settings(cfg)
        assert wave["energy"]["prior"]["sigma"]["elbow"] == 0.3
        assert wave["smoother"]["sigma"]["elbow"] == 0.4
        other = exercise_settings(dict(cfg, exercise="shoulder_abduction"))
        assert other["energy"]["prior"]["sigma"].get("elbow") != 0.3
        assert per["waving"]["energy"]["prior"]["sigma"]["elbow"] == 0.3
        assert per["waving"]["smoother"]["sigma"]["elbow"] == 0.4


def test_the_exercise_commands_assume_the_patient_faces_the_camera():
    """The exercise commands turn a start read as the subject's back and reflect the exchanged
    3-D reading in depth (validated as the runs validate them); eetorch.run keeps the
    detector's reading and the labels-only exchange."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.live  # noqa: F401  (the config resolvers)
    from eetorch.energy.reprojection import mirror_depth_mode
    from eetorch.session.init import InitConfig

    def composed(name):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            return OmegaConf.to_container(compose(name))

    for name in ("exercise", "exercise_live"):
        cfg = composed(name)
        search = dict(cfg["init_search"])
        search["pitch_range_deg"] = tuple(search["pitch_range_deg"])
        assert InitConfig(method="keypoints", **search).facing == "camera", name
        assert mirror_depth_mode(cfg["energy"]["mirror_depth"]) == "true", name
    run = composed("run")
    assert run["init_search"]["facing"] == "any"
    assert mirror_depth_mode(run["energy"]["mirror_depth"]) == "false"


def test_the_exercise_commands_hold_the_roots_depth_apart():
    """The exercise commands latch the root's depth on its own (a squat's detector depth does
    not carry the body away), as RootFollowConfig reads the composed settings; eetorch.run keeps
    one latch."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.live  # noqa: F401  (the config resolvers)
    from eetorch.energy.root import RootFollowConfig
    from eetorch.errors import ConfigError
    from eetorch.validate import check_run_config

    def composed(name):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            return OmegaConf.to_container(compose(name))

    for name in ("exercise", "exercise_live"):
        cfg = composed(name)
        check_run_config(cfg)
        rc = RootFollowConfig.from_keypoints(cfg["keypoints"])
        assert rc.hold_depth and rc.depth_threshold == 1.0, name
    run = composed("run")
    assert not RootFollowConfig.from_keypoints(run["keypoints"]).hold_depth
    bad = composed("exercise")
    bad["keypoints"]["root_hold_depth"] = "yes"
    with pytest.raises(ConfigError, match="keypoints.root_hold_depth=yes"):
        check_run_config(bad)


def test_the_exercise_command_takes_the_starts_distance_from_the_first_frames():
    """eetorch.exercise's video start reads its distance over the first 10 frames (validated as
    InitConfig reads it); eetorch.run keeps frame 0's."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from eetorch.session.init import InitConfig

    def search(name):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            s = dict(OmegaConf.to_container(compose(name))["init_search"])
        s["pitch_range_deg"] = tuple(s["pitch_range_deg"])
        return InitConfig(method="keypoints", **s)

    assert search("exercise").distance_frames == 10
    assert search("run").distance_frames == 1
