"""Entry point: ``python -m eetorch.live source=0|video.mp4 [exercise=NAME] [sequence.path=DIR]``.

A thin Hydra wrapper (``conf/exercise_live.yaml``) around
:func:`eetorch.exercise.live.run_live`; see :mod:`eetorch.exercise.live`.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # must precede torch (see eetorch.run)

from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)


@hydra.main(config_path="../conf", config_name="exercise_live", version_base="1.3")
def main(cfg: DictConfig) -> int:
    from hydra.core.hydra_config import HydraConfig

    from eetorch.exercise.live import run_live

    out = run_live(OmegaConf.to_container(cfg, resolve=True), HydraConfig.get().runtime.output_dir)
    return out["count"]


if __name__ == "__main__":
    main()
