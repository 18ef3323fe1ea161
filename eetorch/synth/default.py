"""The embedded default sequence: a short exercise rendered on first use and cached.

:func:`default_sequence` returns the directory of a short synthetic sequence (a lateral
arm raise, 320x240, 100 frames) that eetorch can track out of the box. It is generated
the first time into a cache directory (``$EETORCH_CACHE``, else ``~/.cache/eetorch``) under
a name that carries :data:`DEFAULT_VERSION` and a hash of the settings, so a change of the
generator or of the settings makes a new one. Concurrent first uses are safe: each process
renders into its own temporary directory beside the target and renames it into place; the
first rename wins and the others discard their copy.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from eetorch.synth.suite import GENERATOR_VERSION

log = logging.getLogger(__name__)

DEFAULT_VERSION = f"{GENERATOR_VERSION}.1"
"""Version of the default sequence; bump it when its content should change."""

DEFAULT_SETTINGS: dict[str, Any] = {
    "motion": "shoulder_abduction",
    "width": 320,
    "height": 240,
    "fps": 25.0,
    "frames": 100,
    "motion_params": {"repetitions": 1},
    "seed": 0,
    "noise_sigma": 2.0,
    "illumination_drift": True,
    "motion_blur": False,
}
"""Settings of the default sequence (keywords of :func:`eetorch.synth.suite.render_sequence`)."""


def default_cache_dir() -> Path:
    """``$EETORCH_CACHE`` if set, else ``~/.cache/eetorch``."""
    env = os.environ.get("EETORCH_CACHE")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "eetorch"


def default_key() -> str:
    """Directory name of the default sequence: version and a hash of the settings."""
    blob = json.dumps({"version": DEFAULT_VERSION, **DEFAULT_SETTINGS}, sort_keys=True)
    return f"default-{DEFAULT_VERSION}-{hashlib.sha1(blob.encode()).hexdigest()[:10]}"


def default_sequence(cache_dir: str | os.PathLike | None = None) -> Path:
    """The default sequence's directory, rendering it on first use.

    Args:
        cache_dir: where to keep it (default :func:`default_cache_dir`).

    Returns:
        A complete sequence directory (readable with :func:`eetorch.data.load_sequence`).
    """
    root = Path(cache_dir).expanduser() if cache_dir is not None else default_cache_dir()
    target = root / default_key()
    if (target / "sequence.json").is_file():
        return target
    root.mkdir(parents=True, exist_ok=True)
    from eetorch.synth.suite import render_sequence

    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=root))
    try:
        s = dict(DEFAULT_SETTINGS)
        log.info("rendering the default sequence into %s (first use)", target)
        render_sequence(
            tmp,
            s.pop("motion"),
            name="default_" + DEFAULT_SETTINGS["motion"],
            progress=False,
            overwrite=True,
            **s,
        )
        if target.exists() and not (target / "sequence.json").is_file():
            # a broken leftover (not written by this function, whose renames are atomic)
            stale = target.with_name(f".{target.name}.stale-{os.getpid()}")
            os.rename(target, stale)
            shutil.rmtree(stale, ignore_errors=True)
        try:
            os.rename(tmp, target)
        except OSError:
            if not (target / "sequence.json").is_file():
                raise
            log.info("another process created %s first; using it", target)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return target


__all__ = [
    "DEFAULT_SETTINGS",
    "DEFAULT_VERSION",
    "default_cache_dir",
    "default_key",
    "default_sequence",
]
