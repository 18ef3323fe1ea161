"""The tracking settings of one exercise: ``per_exercise`` (``conf/per_exercise/default.yaml``,
composed by ``conf/exercise.yaml`` and ``conf/exercise_live.yaml``).

The exercise commands track every exercise with one configuration, but some motions need a
setting of their own: a wave's forearm swings at 2 Hz, faster than the elbow's temporal prior
and the smoother's acceleration prior let it (docs/exercise.md, *The dev waves tracked*).
``per_exercise: {NAME: {...}}`` holds such settings as a nested mapping over the configuration;
:func:`exercise_settings` merges the session's exercise's into it, under the command line's own
overrides (a key the user set keeps the user's value).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

__all__ = ["exercise_settings", "override_keys"]


def override_keys(overrides: Sequence[str]) -> set[str]:
    """The dotted keys of Hydra command-line overrides (``key=value``, ``+key=value``,
    ``++key=value``, ``~key``)."""
    keys = set()
    for o in overrides:
        k = str(o).split("=", 1)[0].lstrip("+~").strip()
        if k:
            keys.add(k)
    return keys


def exercise_settings(cfg: Mapping[str, Any], overrides: Sequence[str] = ()) -> dict[str, Any]:
    """``cfg`` with ``cfg["per_exercise"][cfg["exercise"]]`` merged in, leaf by leaf, except
    where the command line set the key or a key above it (``overrides``: Hydra's task
    overrides); ``cfg`` itself is not changed.

    Args:
        cfg: the resolved configuration as plain dicts.
        overrides: the command line's overrides.

    Returns:
        The configuration the session tracks with.
    """
    out = _copy(cfg)
    extra = (cfg.get("per_exercise") or {}).get(str(cfg.get("exercise")))
    if not extra:
        return out
    user = override_keys(overrides)

    def merge(dst: dict, src: Mapping, path: str) -> None:
        for k, v in src.items():
            key = f"{path}{k}"
            if any(key == u or key.startswith(f"{u}.") for u in user):
                continue  # the user's own value wins
            if isinstance(v, Mapping):
                node = dst.get(k)
                if not isinstance(node, dict):
                    node = dst[k] = {}
                merge(node, v, f"{key}.")
            else:
                dst[k] = v

    merge(out, extra, "")
    return out


def _copy(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_copy(v) for v in x]
    return x
