"""What some tests need from outside the checkout: a system program (a browser) or the project's
shared data (``../shared/data``, the motion-capture clips beside the checkout); skipped with the
reason on a machine without them, required where CI says so.

A user's machine or a cluster node has no root, so a test that needs a program from the
system's packages (Debian's ``chromium``) must not fail there: it is skipped, naming the
program and how to get it. CI installs the program and sets the environment variable named
by the test (``EETORCH_REQUIRE_BROWSER=1`` in ``.ci/run``); the test then fails without it
instead of skipping, so CI cannot go green by skipping it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import pytest


def required(env: str) -> bool:
    """Whether the environment variable ``env`` asks for the program (``1``, ``true``, ``yes``)."""
    return os.environ.get(env, "").strip().lower() in ("1", "true", "yes", "on")


def system_program(names: tuple[str, ...], env: str, what: str) -> str:
    """The path of the first of ``names`` on ``PATH``.

    Without one: :func:`pytest.fail` when ``env`` is set (:func:`required`), else
    :func:`pytest.skip`, both naming ``what`` and the programs looked for.
    """
    for name in names:
        exe = shutil.which(name)
        if exe:
            return exe
    msg = f"{what} is not installed (looked for {', '.join(names)} on PATH)"
    if required(env):
        pytest.fail(f"{msg}, but {env}=1 requires it")
    pytest.skip(f"{msg}; install Debian's chromium and set {env}=1 to run this test")


SHARED_BVH = Path(__file__).resolve().parents[2] / "shared" / "data" / "bvh"
"""The CMU clips of the project's shared material (``../shared/data/bvh`` beside the checkout)."""


def require_shared_data(env: str = "EETORCH_REQUIRE_SHARED") -> None:
    """Skip the test (fail with ``env`` set) when :data:`SHARED_BVH` holds no BVH clip: a clone
    elsewhere (a user's machine) has no ``../shared``; CI has it and requires it."""
    if SHARED_BVH.is_dir() and any(SHARED_BVH.glob("*.bvh")):
        return
    msg = f"the shared motion-capture clips are not beside the checkout ({SHARED_BVH})"
    if required(env):
        pytest.fail(f"{msg}, but {env}=1 requires them")
    pytest.skip(f"{msg}; set {env}=1 where they must be there")


def shared_file(path: Path) -> Path:
    """``path``, a file of the shared material; the test skipped where it is not there (the
    material of one data set may be missing where the CMU clips are not)."""
    if not path.is_file():
        pytest.skip(f"no {path}")
    return path


CHROMIUM = ("chromium", "chromium-browser")
"""The names headless Chromium goes by on ``PATH``."""


def chromium_exe() -> str:
    """Headless Chromium's path (skipped without it; failed with ``EETORCH_REQUIRE_BROWSER=1``)."""
    return system_program(CHROMIUM, "EETORCH_REQUIRE_BROWSER", "headless Chromium")


def chromium_run(exe: str, url: str, *flags: str) -> subprocess.CompletedProcess:
    """Run headless Chromium ``exe`` on ``url`` with ``flags`` (``--screenshot=...``,
    ``--dump-dom``, ...) in a new profile, offline; stdout and stderr captured as text."""
    with tempfile.TemporaryDirectory() as profile:
        return subprocess.run(
            [
                exe,
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--disable-background-networking",
                "--disable-component-update",
                "--disable-sync",
                "--no-first-run",
                f"--user-data-dir={profile}",
                *flags,
                url,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )


def chromium_screenshot(exe: str, page: Path, png: Path, size: str = "1200,1600") -> list[str]:
    """Load ``page`` in headless Chromium, screenshot it to ``png``; returns its console messages
    and failed loads (what a page that works says nothing of)."""
    r = chromium_run(
        exe, page.resolve().as_uri(), "--enable-logging=stderr", "--v=0",
        f"--window-size={size}", f"--screenshot={png}",
    )  # fmt: skip
    assert png.is_file(), r.stderr[-2000:]
    return [
        ln
        for ln in r.stderr.splitlines()
        if ":CONSOLE" in ln or "Failed to load resource" in ln or "ERR_FILE_NOT_FOUND" in ln
    ]


def blank(png: Path) -> bool:
    """A screenshot is blank when (almost) every pixel has the page's background colour."""
    import cv2
    import numpy as np

    img = cv2.imread(str(png))
    bg = np.median(img.reshape(-1, 3), axis=0)
    differs = np.abs(img.astype(float) - bg).max(axis=2) > 30
    return differs.mean() < 0.02
