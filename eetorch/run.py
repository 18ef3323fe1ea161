"""Entry point: ``python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]``.

A thin Hydra wrapper around :func:`eetorch.pipeline.run_tracking`.
"""

from __future__ import annotations

import os

# Busy-waiting OpenMP threads make small tensor work up to 50x slower on a shared CPU;
# passive waiting costs nothing measurable when the cores are free. Must precede torch.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)


@hydra.main(config_path="../conf", config_name="run", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    from hydra.core.hydra_config import HydraConfig

    from eetorch.pipeline import run_tracking

    outdir = HydraConfig.get().runtime.output_dir
    metrics = run_tracking(OmegaConf.to_container(cfg, resolve=True), outdir)
    return metrics["mpjpe_mm"]


if __name__ == "__main__":
    main()
