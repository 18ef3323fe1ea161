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
