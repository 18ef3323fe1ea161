"""System programs some tests need (a browser): skipped with the reason on a machine without
them, required where CI says so.

A user's machine or a cluster node has no root, so a test that needs a program from the
system's packages (Debian's ``chromium``) must not fail there: it is skipped, naming the
program and how to get it. CI installs the program and sets the environment variable named
by the test (``EETORCH_REQUIRE_BROWSER=1`` in ``.ci/run``); the test then fails without it
instead of skipping, so CI cannot go green by skipping it.
"""

from __future__ import annotations

import os
import shutil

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
