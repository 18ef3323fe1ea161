"""The error contract of the command lines: bad input is one line, a bug keeps its traceback.

Every entry point (``python -m eetorch.run``, ``eetorch.exercise``, ``eetorch.synth``,
``eetorch.report``, ``eetorch.exercise.benchmark``, ``eetorch.exercise.history``) prints bad
input as one line ``<prog>: error: <file or setting>: <what is wrong>`` on stderr and exits
with :data:`EXIT_INPUT` (2). Bad input is an :class:`~eetorch.errors.InputError` (a file that
breaks its format, a setting out of range, a directory without runs) and, for the Hydra apps,
a Hydra configuration error (an unknown config group option, an override that does not
parse). ``verbose=true`` (Hydra apps, or ``HYDRA_FULL_ERROR=1``) or ``--verbose`` (the others)
prints the traceback instead. Any other exception is a bug and keeps its traceback.

- :class:`HydraEntry`: for a ``@hydra.main`` app; :meth:`HydraEntry.task` decorates the
  task function, :meth:`HydraEntry.cli` runs the app and returns the exit status;
  :func:`resolved` turns its config into plain dicts.
- :func:`run_command`: for an ``argparse`` command.
- :func:`existing_dir`: the check of a directory argument.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import logging
import os
import re
import sys
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from eetorch.errors import ConfigError, InputError, StoppedEarlyError, WriteError, disk_full

__all__ = ["EXIT_INPUT", "HydraEntry", "existing_dir", "one_line", "resolved", "run_command"]

EXIT_INPUT = 2
"""Exit status for bad input (and for a tracking run that stopped early, its results written)."""

_VERBOSE_OVERRIDE = re.compile(r"^\+{0,2}verbose=(true|yes|on|1)$", re.IGNORECASE)
_ANY_VERBOSE = re.compile(r"^\+{0,2}verbose=", re.IGNORECASE)
_REPORTED = (InputError, StoppedEarlyError, WriteError)  # raised by eetorch: one line


@contextlib.contextmanager
def _full_disk_as_write_error():
    """A write refused by a full file system (ENOSPC, EDQUOT, EFBIG) as a :class:`WriteError`
    naming the file: one line and exit 2, never a traceback nor exit 0."""
    try:
        yield
    except OSError as err:
        if disk_full(err) and not isinstance(err, WriteError):
            raise WriteError(err.filename or "a result file", err) from err
        raise


def one_line(err: BaseException) -> str:
    """The message of an input or Hydra configuration error as one line.

    An unknown config group option (``space=xyz``) becomes
    ``space=xyz is invalid: no such config in conf/space; choose one of: ee, fp``; other Hydra
    errors keep their text without the config search path, lines joined by ``; ``.
    """
    from hydra.errors import CompactHydraException, MissingConfigException, OverrideParseException
    from omegaconf.errors import OmegaConfBaseException

    text = str(err)
    if isinstance(err, MissingConfigException) and err.options:
        m = re.search(r"Could not find '([^']+)/([^'/]+)'", text)
        if m:
            group, name = m.groups()
            return (
                f"{group}={name} is invalid: no such config in conf/{group}; choose one of: "
                f"{', '.join(err.options)}"
            )
    lines = text.splitlines()
    if isinstance(err, OverrideParseException):  # "Error parsing override 'x'" or only the detail
        lines = [f"cannot parse the override {err.override!r}"] + [
            ln for ln in lines if not ln.startswith(("Error parsing override", "See https://"))
        ]
    if "Config search path:" in lines:
        lines = lines[: lines.index("Config search path:")]
    cause = err.__cause__
    if isinstance(err, CompactHydraException) and isinstance(cause, OmegaConfBaseException):
        lines.append(str(cause).splitlines()[0])
    parts = [p.strip().rstrip(".:") for p in lines]
    return "; ".join(p for p in parts if p)


def _print_error(prog: str, err: BaseException, verbose: bool, message: str | None = None) -> int:
    if verbose:
        traceback.print_exc()
    else:
        print(f"{prog}: error: {message or one_line(err)}", file=sys.stderr)
    return EXIT_INPUT


class HydraEntry:
    """The error contract of one ``@hydra.main`` app (see the module docstring).

    Example::

        ENTRY = HydraEntry("eetorch.synth", log)

        @hydra.main(config_path="../../conf", config_name="synth", version_base="1.3")
        @ENTRY.task
        def main(cfg): ...

        if __name__ == "__main__":
            sys.exit(ENTRY.cli(main))

    Args:
        prog: the name the error line starts with (``eetorch.synth``).
        log: the logger that names each failed job of a sweep (``-m``), which goes on.
        verbose_key: whether the app's config has a ``verbose`` key; without one a
            ``verbose=...`` override is taken off the command line (it only asks for the
            traceback).
    """

    def __init__(self, prog: str, log: logging.Logger, *, verbose_key: bool = True) -> None:
        self.prog = prog
        self.log = log
        self.verbose_key = verbose_key
        self.verbose = False  # the composed config's ``verbose``, set by the task
        self.failure: Exception | None = None  # a single run's input error, reported by cli()
        self.failed_jobs: list[str] = []  # errors of a sweep's jobs run in this process

    def task(self, fn: Callable[[Any], Any]) -> Callable[[Any], Any]:
        """Decorate the task function (below ``@hydra.main``).

        An input error of a single run is kept for :meth:`cli` (Hydra would add its own
        report); in a sweep it is logged as one line and the sweep goes on.
        """

        @functools.wraps(fn)
        def job(cfg: Any) -> Any:
            from hydra.core.hydra_config import HydraConfig
            from hydra.types import RunMode

            self.verbose = bool(cfg.get("verbose", False))
            try:
                with _full_disk_as_write_error():
                    return fn(cfg)
            except _REPORTED as err:
                if HydraConfig.get().mode == RunMode.MULTIRUN:
                    self.failed_jobs.append(one_line(err))
                    self.log.error("%s", self.failed_jobs[-1])
                elif not self.verbose:
                    self.failure = err
                    return None
                raise

        return job

    def cli(self, main: Callable[[], Any]) -> int:
        """Run the app ``main`` (the ``@hydra.main`` function) on ``sys.argv``.

        Returns:
            The exit status: 0, or :data:`EXIT_INPUT` after printing
            ``<prog>: error: <message>`` for an :class:`~eetorch.errors.InputError`, a Hydra
            configuration error or a run that stopped early (its traceback instead with
            ``verbose=true`` or ``HYDRA_FULL_ERROR=1``). Other exceptions propagate.
        """
        from hydra.errors import CompactHydraException
        from omegaconf.errors import OmegaConfBaseException

        args = sys.argv[1:]
        full = os.environ.get("HYDRA_FULL_ERROR") == "1" or any(
            _VERBOSE_OVERRIDE.match(a) for a in args
        )
        if not self.verbose_key:
            sys.argv[1:] = [a for a in args if not _ANY_VERBOSE.match(a)]
        os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing its own report
        try:
            try:
                main()
            except OmegaConfBaseException as err:  # a resolver failed, e.g. dataset.root's sweep
                inner = err.__cause__ or err.__context__
                if not isinstance(inner, (InputError, FileNotFoundError, NotADirectoryError)):
                    raise
                raise ConfigError(str(inner)) from err
            if self.failure is not None:
                raise self.failure
        except (*_REPORTED, CompactHydraException) as err:
            message = None
            if len(self.failed_jobs) > 1:
                message = (
                    f"{len(self.failed_jobs)} jobs of the sweep failed (each one logged above); "
                    f"the first: {one_line(err)}"
                )
            return _print_error(self.prog, err, full or self.verbose, message)
        return 0


def resolved(cfg: Any) -> dict[str, Any]:
    """A Hydra app's config as plain dicts with its interpolations resolved.

    Raises:
        ConfigError: an interpolation cannot be resolved (e.g. of a key that does not exist).
    """
    from omegaconf import OmegaConf
    from omegaconf.errors import OmegaConfBaseException

    try:
        return OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException as err:
        raise ConfigError(f"cannot resolve the configuration: {err}") from None


def run_command(
    prog: str,
    parser: argparse.ArgumentParser,
    body: Callable[[argparse.Namespace], int],
    argv: Sequence[str] | None = None,
) -> int:
    """Run an ``argparse`` command: ``body(parser.parse_args(argv))`` with ``--verbose`` added.

    Args:
        prog: the name the error line starts with (``eetorch.report``).
        parser: the command's parser (``--verbose`` is added to it).
        body: the command; returns its exit status.
        argv: the arguments (default ``sys.argv[1:]``).

    Returns:
        ``body``'s exit status, or :data:`EXIT_INPUT` after printing
        ``<prog>: error: <message>`` for an :class:`~eetorch.errors.InputError` (its
        traceback instead with ``--verbose``). Other exceptions propagate.
    """
    parser.add_argument(
        "--verbose", action="store_true", help="print the traceback of bad input, not one line"
    )
    args = parser.parse_args(argv)
    try:
        with _full_disk_as_write_error():
            return body(args)
    except (InputError, WriteError) as err:
        return _print_error(prog, err, args.verbose)


def existing_dir(path: str | Path, what: str) -> Path:
    """``path`` as a :class:`~pathlib.Path` when it is a directory.

    Args:
        path: the argument.
        what: what it should be, for the message (``"a folder of runs"``).

    Raises:
        InputError: ``<path>: no such directory (<what>)`` or ``not a directory``.
    """
    p = Path(path)
    if not p.is_dir():
        problem = "not a directory" if p.exists() else "no such directory"
        raise InputError(f"{p}: {problem} ({what})")
    return p
