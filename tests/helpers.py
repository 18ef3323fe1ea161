"""Small helpers that several test files share: the one-line refusal of a malformed file, a
command run in a process of its own, an experiment's script loaded as a module, numpy
references of the image operations, and a session written into a clinic record."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]


def assert_refused(error: type[Exception], where: str, words: str, call, *args) -> Exception:
    """``call(*args)`` raises ``error`` in one line that starts with ``where: `` (the file, and
    its line where one is named) and contains ``words``; returns the error."""
    with pytest.raises(error) as e:
        call(*args)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{where}: ") and words in msg, msg
    return e.value


def run_python(
    *args: str, env: Mapping[str, str] | None = None, timeout: float = 300
) -> subprocess.CompletedProcess:
    """``python ARGS`` (``-m eetorch.run ...``) in a process of its own, from the repository
    root, its output captured as text; ``timeout`` is a guard against a hang, not a speed
    test."""
    return subprocess.run(
        [sys.executable, *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=timeout
    )


def load_experiment(name: str):
    """``experiments/NAME.py`` loaded as the module ``NAME`` (its ``main`` not run)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "experiments" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def record_session(
    rec,
    sid: str,
    *,
    patient: str,
    started,
    summary: dict | None,
    ended: str = "quit",
    duration_s: float = 30.0,
    frames: int = 750,
    exercise: str | None = None,
    run_dir=None,
    report=None,
    **details,
) -> None:
    """A video session opened and finished in the clinic record ``rec`` as the entry points do:
    its exercise the summary's unless named, ``run_dir`` and ``report`` paths or ``None``,
    ``details`` the rest of what ``Record.open_session`` takes (version, config_hash, input)."""
    rec.open_session(
        sid,
        patient=patient,
        exercise=exercise or summary["exercise"],
        source="video",
        started=started,
        run_dir=None if run_dir is None else str(run_dir),
        **details,
    )
    rec.finish_session(
        sid,
        ended=ended,
        summary=summary,
        duration_s=duration_s,
        frames=frames,
        report=None if report is None else str(report),
    )


def numpy_bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sampling of ``img (H, W)`` at ``x``, ``y`` (pixel centres at integers, edge
    values replicated)."""
    h, w = img.shape
    xc, yc = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0 = np.minimum(np.floor(xc).astype(int), w - 2)
    y0 = np.minimum(np.floor(yc).astype(int), h - 2)
    fx, fy = xc - x0, yc - y0
    return (
        img[y0, x0] * (1 - fx) * (1 - fy)
        + img[y0, x0 + 1] * fx * (1 - fy)
        + img[y0 + 1, x0] * (1 - fx) * fy
        + img[y0 + 1, x0 + 1] * fx * fy
    )
