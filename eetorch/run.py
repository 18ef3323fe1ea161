"""Entry point: ``python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]``.

A thin Hydra wrapper around :func:`eetorch.session.pipeline.run_tracking`.

When the input is wrong (an :class:`~eetorch.errors.InputError`: a sequence that breaks the
format, a setting out of range; or a Hydra configuration error: an unknown config group
option, an override that does not parse), the run prints one line
``eetorch: error: <file or setting>: <what is wrong>`` to stderr and exits with status 2;
``verbose=true`` (or ``HYDRA_FULL_ERROR=1``) prints the exception's traceback instead.
A run whose tracking stops early (a frame that cannot be read mid-sequence) first writes its
results (the frames tracked so far, NaN after, and the error in ``metrics.json``), then
prints the one line and exits with status 2. Any other exception is a bug and keeps its
traceback (exit status 1). In a sweep (``-m``) a failed job logs its line and the sweep goes
on; the exit status is 2 when any job failed. Every entry point shares this contract
(:mod:`eetorch.cli`).
"""

from __future__ import annotations

import logging
import os
import sys

# Busy-waiting OpenMP threads make small tensor work up to 50x slower on a shared CPU;
# passive waiting costs nothing measurable when the cores are free. Must precede torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from eetorch.cli import HydraEntry, resolved  # noqa: E402
from eetorch.errors import StoppedEarlyError  # noqa: E402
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

ENTRY = HydraEntry("eetorch", log)
"""The one-line error contract (:mod:`eetorch.cli`); errors start ``eetorch: error:``."""


@hydra.main(config_path="../conf", config_name="run", version_base="1.3")
@ENTRY.task
def main(cfg: DictConfig) -> float | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    plain = resolved(cfg)
    job = prepare_job(plain, launcher_config(hc.launcher), multirun=hc.mode == RunMode.MULTIRUN)
    done = completed_job(job, hc.runtime.output_dir)  # checked before torch loads: cheap
    if done is not None:
        log.info("skipped: complete results in %s", hc.runtime.output_dir)
        return done["mpjpe_mm"]
    check_run_config(job)  # one line for particles=0 etc. (scalar settings before torch loads)
    # run_tracking also checks, for callers other than this one
    from eetorch.session.pipeline import run_tracking

    metrics = run_tracking(job, hc.runtime.output_dir)
    if metrics.get("error"):
        raise StoppedEarlyError(
            f"{metrics['error']} (tracking stopped there; the frames before it are saved in "
            f"{hc.runtime.output_dir})"
        )
    return metrics["mpjpe_mm"]


def cli() -> int:
    """``python -m eetorch.run``: :func:`main` with bad input reported as one line.

    Returns:
        The exit status: 0, or 2 after printing ``eetorch: error: <message>`` for an
        :class:`~eetorch.errors.InputError`, a Hydra configuration error or a run that
        stopped early (its traceback instead with ``verbose=true`` or
        ``HYDRA_FULL_ERROR=1``). Other exceptions propagate (:meth:`eetorch.cli.HydraEntry.cli`).
    """
    return ENTRY.cli(main)


if __name__ == "__main__":
    sys.exit(cli())
