"""Entry point: ``python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]``.

A thin Hydra wrapper around :func:`eetorch.pipeline.run_tracking`.
"""

from __future__ import annotations

import logging
import os

# Busy-waiting OpenMP threads make small tensor work up to 50x slower on a shared CPU;
# passive waiting costs nothing measurable when the cores are free. Must precede torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from eetorch.sweep import (  # noqa: E402
    completed_job,
    launcher_config,
    prepare_job,
    register_resolvers,
)

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)
register_resolvers()


@hydra.main(config_path="../conf", config_name="run", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    hc = HydraConfig.get()
    job = prepare_job(
        OmegaConf.to_container(cfg, resolve=True),
        launcher_config(hc.launcher),
        multirun=hc.mode == RunMode.MULTIRUN,
    )
    done = completed_job(job, hc.runtime.output_dir)  # checked before torch loads: cheap
    if done is not None:
        logging.getLogger("eetorch").info("skipped: complete results in %s", hc.runtime.output_dir)
        return done["mpjpe_mm"]
    from eetorch.pipeline import run_tracking  # also checks, for callers other than this one

    metrics = run_tracking(job, hc.runtime.output_dir)
    return metrics["mpjpe_mm"]


if __name__ == "__main__":
    main()
