"""Entry point: ``python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]``.

A thin Hydra wrapper around :func:`eetorch.pipeline.run_tracking`.

When the input is wrong (an :class:`~eetorch.errors.InputError`: a sequence that breaks the
format, a setting out of range; or a Hydra configuration error: an unknown config group
option, an override that does not parse), the run prints one line
``eetorch: error: <file or setting>: <what is wrong>`` to stderr and exits with status 2;
``verbose=true`` (or ``HYDRA_FULL_ERROR=1``) prints the exception's traceback instead.
A run whose tracking stops early (a frame that cannot be read mid-sequence) first writes its
results (the frames tracked so far, NaN after, and the error in ``metrics.json``), then
prints the one line and exits with status 2. Any other exception is a bug and keeps its
traceback (exit status 1). In a sweep (``-m``) a failed job logs its line and the sweep goes
on; the exit status is 2 when any job failed.
"""

from __future__ import annotations

import logging
import os
import re
import sys
import traceback

# Busy-waiting OpenMP threads make small tensor work up to 50x slower on a shared CPU;
# passive waiting costs nothing measurable when the cores are free. Must precede torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from hydra.errors import (  # noqa: E402
    CompactHydraException,
    MissingConfigException,
    OverrideParseException,
)
from omegaconf import DictConfig, OmegaConf  # noqa: E402
from omegaconf.errors import OmegaConfBaseException  # noqa: E402

from eetorch.errors import ConfigError, InputError, StoppedEarlyError  # noqa: E402
from eetorch.sweep import (  # noqa: E402
    completed_job,
    launcher_config,
    prepare_job,
    register_resolvers,
)
from eetorch.validate import check_run_config  # noqa: E402

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)
OmegaConf.register_new_resolver(  # the run directory's name: a video's stem, else the sequence's
    "eetorch.input_name", lambda video, name: Path(str(video)).stem if video else name, replace=True
)
register_resolvers()

log = logging.getLogger("eetorch")

EXIT_INPUT = 2
"""Exit status for bad input and for a run that stopped early (its results are written)."""

_VERBOSE_OVERRIDE = re.compile(r"^\+{0,2}verbose=(true|yes|on|1)$", re.IGNORECASE)
_verbose = False  # the composed config's ``verbose``, set by main()
_failure: Exception | None = None  # a single run's input error, reported by cli()
_failed_jobs: list[str] = []  # errors of a sweep's jobs run in this process (basic launcher)


def _job(cfg: DictConfig) -> float | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    try:
        plain = OmegaConf.to_container(cfg, resolve=True)
    except OmegaConfBaseException as err:  # e.g. an interpolation of a key that does not exist
        raise ConfigError(f"cannot resolve the configuration: {err}") from None
    job = prepare_job(plain, launcher_config(hc.launcher), multirun=hc.mode == RunMode.MULTIRUN)
    done = completed_job(job, hc.runtime.output_dir)  # checked before torch loads: cheap
    if done is not None:
        log.info("skipped: complete results in %s", hc.runtime.output_dir)
        return done["mpjpe_mm"]
    check_run_config(job)  # one line for particles=0 etc. (scalar settings before torch loads)
    from eetorch.pipeline import run_tracking  # also checks, for callers other than this one

    metrics = run_tracking(job, hc.runtime.output_dir)
    if metrics.get("error"):
        raise StoppedEarlyError(
            f"{metrics['error']} (tracking stopped there; the frames before it are saved in "
            f"{hc.runtime.output_dir})"
        )
    return metrics["mpjpe_mm"]


@hydra.main(config_path="../conf", config_name="run", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    global _verbose, _failure
    _verbose = bool(cfg.get("verbose", False))
    try:
        return _job(cfg)
    except (InputError, StoppedEarlyError) as err:
        if HydraConfig.get().mode == RunMode.MULTIRUN:  # the sweep goes on: name this job's error
            _failed_jobs.append(one_line(err))
            log.error("%s", _failed_jobs[-1])
        elif not _verbose:  # cli() prints it as one line (Hydra would add its own report)
            _failure = err
            return None
        raise


def one_line(err: BaseException) -> str:
    """The message of an input or Hydra configuration error as one line.

    An unknown config group option (``space=xyz``) becomes
    ``space=xyz is invalid: no such config in conf/space; choose one of: ee, fp``; other Hydra
    errors keep their text without the config search path, lines joined by ``; ``.
    """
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


def cli() -> int:
    """``python -m eetorch.run``: :func:`main` with bad input reported as one line.

    Returns:
        The exit status: 0, or :data:`EXIT_INPUT` (2) after printing
        ``eetorch: error: <message>`` for an :class:`~eetorch.errors.InputError`, a Hydra
        configuration error or a run that stopped early (its traceback instead with
        ``verbose=true`` or ``HYDRA_FULL_ERROR=1``). Other exceptions propagate.
    """
    full = os.environ.get("HYDRA_FULL_ERROR") == "1" or any(
        _VERBOSE_OVERRIDE.match(a) for a in sys.argv[1:]
    )
    os.environ["HYDRA_FULL_ERROR"] = "1"  # Hydra re-raises instead of printing its own report
    try:
        try:
            main()
        except OmegaConfBaseException as err:  # a resolver failed, e.g. dataset.root's sweep
            inner = err.__cause__ or err.__context__
            if not isinstance(inner, (InputError, FileNotFoundError, NotADirectoryError)):
                raise
            raise ConfigError(str(inner)) from err
        if _failure is not None:
            raise _failure
    except (InputError, StoppedEarlyError, CompactHydraException) as err:
        if full or _verbose:
            traceback.print_exc()
        elif len(_failed_jobs) > 1:
            print(
                f"eetorch: error: {len(_failed_jobs)} jobs of the sweep failed (each one logged "
                f"above); the first: {one_line(err)}",
                file=sys.stderr,
            )
        else:
            print(f"eetorch: error: {one_line(err)}", file=sys.stderr)
        return EXIT_INPUT
    return 0


if __name__ == "__main__":
    sys.exit(cli())
