"""Checks of a run's configuration before anything is built or read.

:func:`check_run_config` looks at the settings of ``conf/run.yaml`` (as the plain dict that
:func:`eetorch.session.pipeline.run_tracking` takes) and raises :class:`~eetorch.errors.ConfigError`
for the first one that cannot work, naming the key, its value and what is allowed, so that
``particles=0`` or ``device=cuda`` on a machine without a GPU fails at once with one line
instead of deep inside the filter. Only cheap checks are made: types, ranges, names of the
registries (resamplers, estimators, robust losses) and the existence of ``sequence.path``,
``video`` and ``camera.file``; the sequence itself is checked by
:func:`eetorch.data.load_sequence`, a video by :mod:`eetorch.data.video`.

Torch is imported only for registry names and for a device other than the CPU, so the
scalar settings are checked before the entry point loads torch.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any

from eetorch.background import BACKGROUND_SOURCES
from eetorch.errors import ConfigError

__all__ = ["DTYPES", "INFERENCE", "SMOOTHERS", "SPACES", "check_run_config"]

SPACES = ("ee", "fp")
"""``space.name`` values (``conf/space/*.yaml``): end-effector and full-pose space."""

DTYPES = ("float32", "float64")
"""``dtype`` values."""

_MISSING = object()


def _show(value: Any) -> str:
    """A value as it is written on the command line (``null``, ``true``, plain strings)."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _get(cfg: Mapping[str, Any], key: str) -> Any:
    """``cfg["a"]["b"]`` for ``key == "a.b"``, or ``_MISSING`` where a level is absent."""
    node: Any = cfg
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _bad(key: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{key}={_show(value)} is invalid: {allowed}")


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_number(v: Any) -> bool:
    return (isinstance(v, (int, float)) and not isinstance(v, bool)) and math.isfinite(v)


def _int(cfg: Mapping[str, Any], key: str, low: int, high: int | None = None, *, null=False):
    v = _get(cfg, key)
    if v is _MISSING or (null and v is None):
        return
    if not _is_int(v) or v < low or (high is not None and v > high):
        where = f">= {low}" if high is None else f"in {low}..{high}"
        raise _bad(key, v, f"must be an integer {where}" + (" or null" if null else ""))


def _number(
    cfg: Mapping[str, Any],
    key: str,
    low: float,
    high: float = math.inf,
    *,
    open_low: bool = False,
) -> None:
    """A finite number in ``[low, high]`` (``(low, high]`` with ``open_low``), or a list of them."""
    v = _get(cfg, key)
    if v is _MISSING:
        return
    values = list(v) if isinstance(v, (list, tuple)) else [v]
    ok = bool(values) and all(
        _is_number(x) and (x > low if open_low else x >= low) and x <= high for x in values
    )
    if not ok:
        lo = f"> {low:g}" if open_low else f">= {low:g}"
        rng = lo if high == math.inf else f"in {'(' if open_low else '['}{low:g}, {high:g}]"
        what = "numbers" if isinstance(v, (list, tuple)) else "a number"
        raise _bad(key, v, f"must be {what} {rng}")


def _choice(cfg: Mapping[str, Any], key: str, allowed: Collection[str], where: str = "") -> None:
    v = _get(cfg, key)
    if v is _MISSING or v in allowed:
        return
    raise _bad(key, v, f"must be one of {', '.join(map(str, allowed))}{where}")


def _check_device(cfg: Mapping[str, Any]) -> None:
    v = _get(cfg, "device")
    if v is _MISSING or v == "cpu":
        return
    import torch

    try:
        dev = torch.device(str(v))
    except (RuntimeError, TypeError):
        raise _bad("device", v, "not a torch device (cpu, cuda, cuda:N, mps)") from None
    if dev.type == "cuda":
        n = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if n == 0:
            raise _bad("device", v, "no CUDA GPU is available here (use device=cpu)")
        if dev.index is not None and dev.index >= n:
            raise _bad("device", v, f"this machine has {n} CUDA GPU(s), cuda:0..cuda:{n - 1}")
    elif dev.type == "mps" and not torch.backends.mps.is_available():
        raise _bad("device", v, "MPS is not available here (use device=cpu)")
    elif dev.type not in ("cpu", "cuda", "mps"):
        raise _bad("device", v, "must be cpu, cuda, cuda:N or mps")


def _check_sequence(cfg: Mapping[str, Any]) -> None:
    _int(cfg, "sequence.max_frames", 1, null=True)
    _int(cfg, "sequence.max_size", 32, null=True)
    _int(cfg, "sequence.background_samples", 1)
    _choice(cfg, "sequence.background", BACKGROUND_SOURCES)
    _path(cfg, "sequence.path", "no such directory", kind="dir")


def _path(cfg: Mapping[str, Any], key: str, missing: str, kind: str | None = None) -> None:
    """``cfg[key]``, when set, names an existing path (a directory or a file for ``kind``)."""
    v = _get(cfg, key)
    if v is _MISSING or v in (None, ""):
        return
    p = Path(str(v)).expanduser()
    if not p.exists():
        raise _bad(key, v, missing)
    if kind == "dir" and not p.is_dir():
        raise _bad(key, v, "not a directory (a sequence directory holds sequence.json)")
    if kind == "file" and not p.is_file():
        raise _bad(key, v, "not a file")


def _check_video(cfg: Mapping[str, Any]) -> None:
    """A user's recording (``video=PATH``) and the settings used with it."""
    if _get(cfg, "video") in (_MISSING, None, ""):
        return
    _path(cfg, "video", "no such video file or frame folder")
    _path(cfg, "camera.file", "no such calibration file", kind="file")
    if _get(cfg, "video_fps") is not None:
        _number(cfg, "video_fps", 0.0, open_low=True)
    _number(cfg, "subject.height", 0.0, open_low=True)


def _check_space(cfg: Mapping[str, Any]) -> None:
    _choice(cfg, "space.name", SPACES, " (conf/space/*.yaml)")
    name = _get(cfg, "space.name")
    _number(cfg, "space.damping", 0.0)
    _choice(cfg, "space.estimate_mode", ("pose", "state"))
    if name == "ee":
        _number(cfg, "space.sigma", 0.0)
        _number(cfg, "space.root_sigma", 0.0)
        _number(cfg, "space.root_damping", 0.0)
        _choice(cfg, "space.root", ("ik", "state"))
    elif name == "fp":
        _number(cfg, "space.sigma_rot", 0.0)
        _number(cfg, "space.sigma_trans", 0.0)
        _choice(cfg, "space.limits", ("reflect", "clamp"))


def _check_filter(cfg: Mapping[str, Any]) -> None:
    _number(cfg, "filter.ess_threshold", 0.0, 1.0)
    _int(cfg, "filter.layers", 0)
    _number(cfg, "filter.beta", 0.0, 1.0, open_low=True)
    _number(cfg, "filter.shrink", 0.0, 1.0, open_low=True)
    if _get(cfg, "filter") is _MISSING:
        return
    from eetorch.filter import RESAMPLERS
    from eetorch.filter.smc import ESTIMATORS

    _choice(cfg, "filter.resampler", sorted(RESAMPLERS))
    _choice(cfg, "filter.estimator", sorted(ESTIMATORS))


def _check_likelihood(cfg: Mapping[str, Any]) -> None:
    _int(cfg, "likelihood.bins", 2)
    _int(cfg, "likelihood.patch", 2)
    _int(cfg, "likelihood.chunk", 1)
    for key in ("bandwidth", "temperature", "bg_softness"):
        _number(cfg, f"likelihood.{key}", 0.0, open_low=True)
    for key in ("min_length", "bg_threshold", "bg_scale", "bg_mahalanobis", "alpha_B"):
        _number(cfg, f"likelihood.{key}", 0.0)
    _choice(cfg, "likelihood.gradient", ("direct", "kornia"))


def _check_keypoints(cfg: Mapping[str, Any]) -> None:
    _choice(cfg, "keypoints.source", ("auto", "none", "mediapipe"), " (conf/keypoints/*.yaml)")
    if _get(cfg, "keypoints.source") not in ("auto", "mediapipe"):
        return
    for key in ("sigma", "world_sigma"):
        _number(cfg, f"keypoints.{key}", 0.0, open_low=True)
    for key in ("weight", "gate", "world_weight", "depth_sigma"):
        _number(cfg, f"keypoints.{key}", 0.0)
    for key in ("proposal", "min_confidence"):
        _number(cfg, f"keypoints.{key}", 0.0, 1.0)
    _int(cfg, "keypoints.model_complexity", 0, 2)
    _choice(cfg, "keypoints.world_scale", ("bones", "frame0"))
    _choice(cfg, "keypoints.root", ("fixed", "follow"))
    _choice(cfg, "keypoints.gate_mode", ("joint", "person"))
    for key in ("root_threshold", "root_depth_threshold", "root_identity", "refine_spread_min"):
        _number(cfg, f"keypoints.{key}", 0.0, open_low=True)
    hold = _get(cfg, "keypoints.root_hold_depth")
    if hold is not _MISSING and not isinstance(hold, bool):
        raise _bad("keypoints.root_hold_depth", hold, "must be true or false")
    _int(cfg, "keypoints.root_window", 1)
    _int(cfg, "keypoints.root_ramp", 1)
    _int(cfg, "keypoints.refine", 0)
    from eetorch.energy.robust import ROBUST_LOSSES

    _choice(cfg, "keypoints.robust", sorted(ROBUST_LOSSES))


INFERENCE = ("smc", "fit")
"""``inference.name`` values (``conf/inference/*.yaml``)."""

SMOOTHERS = ("none", "sequence")
"""``smoother.name`` values (``conf/smoother/*.yaml``)."""

_FIT_KEYS = ("name", "velocity", "mirror", "flips", "flip_iterations", "flip_tolerance",
             "flip_threshold", "calibrate", "calibrate_3d", "calibrate_3d_raw", "ambiguity",
             "ambiguity_m", "switch_margin", "recover", "recover_confidence", "recover_min_joints",
             "recover_prior", "recover_iterations", "recover_from",
             "recover_margin", "recover_after", "recover_witness", "solver")  # fmt: skip
_SMOOTHER_KEYS = ("name", "iterations", "damping", "window", "overlap", "default", "sigma",
                  "velocity_weight", "free_start")  # fmt: skip
_TERMS = {
    "reprojection": ("weight", "sigma", "robust", "gate", "min_confidence", "gate_mode"),
    "bones": (
        "weight",
        "sigma",
        "sigma_arms",
        "sigma_trunk_depth",
        "arms_in_trunk",
        "calibration_trunk",
        "robust",
        "calibration_max_turn",
        "calibration_pose_gate",
    ),
    "prior": ("weight", "default", "sigma"),
    "root": ("weight", "sigma", "sigma_depth", "sigma_vertical"),
    "depth": ("weight", "sigma", "robust"),
    "head": ("weight", "sigma", "robust", "gate", "moves"),
    "image": ("weight", "solve"),
    "pelvis": ("weight", "sigma", "robust", "width"),
    "silhouette": (
        "weight",
        "threshold",
        "sigma",
        "robust",
        "samples",
        "open_px",
        "cover",
        "stride",
        "gate",
        "parts",
    ),
}


def _unknown(cfg: Mapping[str, Any], group: str, known: Collection[str]) -> None:
    node = _get(cfg, group)
    if not isinstance(node, Mapping):
        return
    unknown = sorted(set(node) - set(known))
    if unknown:
        raise ConfigError(
            f"{group}.{unknown[0]} is not a setting of {group}; its settings: "
            f"{', '.join(sorted(known))}"
        )


def _check_inference(cfg: Mapping[str, Any]) -> None:
    """``inference`` (conf/inference), ``energy`` (conf/energy) and ``smoother`` settings."""
    _choice(cfg, "inference.name", INFERENCE, " (conf/inference/*.yaml)")
    _choice(cfg, "smoother.name", SMOOTHERS, " (conf/smoother/*.yaml)")
    if _get(cfg, "inference.name") == "fit":
        _unknown(cfg, "inference", _FIT_KEYS)
        _number(cfg, "inference.velocity", 0.0, 1.0)
        _number(cfg, "inference.calibrate", 0.0, 1.0)
        _number(cfg, "inference.flip_tolerance", 0.0, open_low=True)
        _int(cfg, "inference.flip_iterations", 0)
        _int(cfg, "inference.solver.iterations", 0)
        _number(cfg, "inference.solver.damping", 0.0)
    if _get(cfg, "smoother.name") == "sequence":
        _unknown(cfg, "smoother", _SMOOTHER_KEYS)
        _int(cfg, "smoother.iterations", 0)
        _int(cfg, "smoother.window", 8)
        _int(cfg, "smoother.overlap", 2)
        _number(cfg, "smoother.damping", 0.0)
        _number(cfg, "smoother.default", 0.0, open_low=True)
        _number(cfg, "smoother.velocity_weight", 0.0)
        free = _get(cfg, "smoother.free_start")
        if free is not _MISSING and not isinstance(free, bool):
            raise _bad("smoother.free_start", free, "must be true or false")
        for prefix in _get(cfg, "smoother.sigma") or {}:
            _number(cfg, f"smoother.sigma.{prefix}", 0.0, open_low=True)
    from eetorch.energy.robust import ROBUST_LOSSES

    _unknown(cfg, "energy", (*_TERMS, "mirror_depth"))
    if _get(cfg, "energy.mirror_depth") is not None:
        from eetorch.energy.reprojection import mirror_depth_mode

        mirror_depth_mode(_get(cfg, "energy.mirror_depth"))
    for term, keys in _TERMS.items():
        _unknown(cfg, f"energy.{term}", keys)
        _number(cfg, f"energy.{term}.weight", 0.0)
        for key in ("sigma", "sigma_arms", "sigma_trunk_depth", "sigma_depth", "sigma_vertical",
                    "default"):  # fmt: skip
            v = _get(cfg, f"energy.{term}.{key}")
            if isinstance(v, Mapping):  # per-DOF noise by name prefix
                for prefix in v:
                    _number(cfg, f"energy.{term}.{key}.{prefix}", 0.0, open_low=True)
            elif key in keys and v is not None:
                _number(cfg, f"energy.{term}.{key}", 0.0, open_low=True)
        if "robust" in keys:
            _choice(cfg, f"energy.{term}.robust", sorted(ROBUST_LOSSES))
    _choice(cfg, "energy.head.moves", ("head", "all"))
    _choice(cfg, "energy.reprojection.gate_mode", ("joint", "person", "track"))
    _number(cfg, "energy.bones.calibration_max_turn", 0.0, 180.0)
    _number(cfg, "energy.bones.calibration_pose_gate", 0.0, 180.0)
    _number(cfg, "energy.silhouette.threshold", 0.0, 1.0, open_low=True)
    _number(cfg, "energy.silhouette.samples", 2.0)
    _number(cfg, "energy.silhouette.open_px", 0.0)
    _number(cfg, "energy.silhouette.cover", 0.0)
    _number(cfg, "energy.silhouette.stride", 1.0)
    _number(cfg, "energy.silhouette.gate", 0.0, open_low=True)
    _choice(cfg, "energy.silhouette.parts", ("all", "arms"))


def _check_body_and_ik(cfg: Mapping[str, Any]) -> None:
    _choice(cfg, "ik.method", ("lm", "gp"), " (conf/ik/*.yaml)")
    _int(cfg, "ik.max_iter", 1)
    _number(cfg, "ik.tol", 0.0)
    _number(cfg, "ik.damping", 0.0)
    _int(cfg, "body.spine_segments", 1)
    for key in ("hand_ratio", "head_top_ratio"):
        _number(cfg, f"body.{key}", 0.0, open_low=True)
    if _get(cfg, "body.limb_widths") is not _MISSING:
        for limb in _get(cfg, "body.limb_widths") or {}:
            _number(cfg, f"body.limb_widths.{limb}", 0.0, open_low=True)
    if _get(cfg, "body.fk_backend") is not _MISSING:
        from eetorch.body.model import FK_BACKENDS

        _choice(cfg, "body.fk_backend", FK_BACKENDS)


def _check_known_keys(cfg: Mapping[str, Any]) -> None:
    """Keys added with ``+group.key=...`` that the group's class does not take."""
    from dataclasses import fields

    from eetorch.ik import IKConfig
    from eetorch.inference.smc import FilterConfig
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.spaces import EndEffectorSpace, FullPoseSpace

    space = {"ee": EndEffectorSpace, "fp": FullPoseSpace}.get(_get(cfg, "space.name"))
    for group, cls, extra in (
        ("likelihood", LikelihoodConfig, ()),
        ("filter", FilterConfig, ()),
        ("ik", IKConfig, ()),
        ("space", space, ("name",)),
    ):
        node = _get(cfg, group)
        if cls is None or not isinstance(node, Mapping):
            continue
        known = {f.name for f in fields(cls) if f.name not in ("body", "ik")} | set(extra)
        unknown = sorted(set(node) - known)
        if unknown:
            raise ConfigError(
                f"{group}.{unknown[0]} is not a setting of {group}; its settings: "
                f"{', '.join(sorted(known))}"
            )


def check_run_config(cfg: Mapping[str, Any]) -> None:
    """Raise :class:`~eetorch.errors.ConfigError` for the first setting that cannot work.

    Args:
        cfg: the resolved run configuration (``conf/run.yaml``) as plain dicts; absent keys
            are not checked (their defaults apply).

    Raises:
        ConfigError: naming the key, its value and what is allowed, e.g.
            ``particles=0 is invalid: must be an integer >= 1``.

    Example:
        >>> check_run_config({"particles": 0})
        Traceback (most recent call last):
        ...
        eetorch.errors.ConfigError: particles=0 is invalid: must be an integer >= 1
    """
    _int(cfg, "particles", 1)
    _int(cfg, "seed", 0)
    _int(cfg, "threads", 1, null=True)
    _choice(cfg, "dtype", DTYPES)
    _check_space(cfg)
    _check_sequence(cfg)
    _check_video(cfg)
    _check_filter(cfg)
    _check_likelihood(cfg)
    _check_keypoints(cfg)
    _check_inference(cfg)
    _check_body_and_ik(cfg)
    _check_known_keys(cfg)
    _check_device(cfg)
