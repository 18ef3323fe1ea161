"""One exercise's tracking settings (eetorch.exercise.settings): merged over the configuration
leaf by leaf, under the command line's own overrides; the shipped configurations' wave."""

from pathlib import Path

import yaml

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
    for name in ("exercise.yaml", "exercise_live.yaml"):
        per = yaml.safe_load((CONF / name).read_text(encoding="utf-8"))["per_exercise"]
        assert set(per) == {"waving"}, name
        assert per["waving"]["energy"]["prior"]["sigma"]["elbow"] == 0.3
        assert per["waving"]["smoother"]["sigma"]["elbow"] == 0.4
