"""Command line of the synthetic benchmark: ``python -m eetorch.synth out=DIR seed=0``.

The configuration is ``conf/synth.yaml`` (any key can be overridden on the command line,
e.g. ``exercises=[head_turn] frames=50 bvh.path=null``); the resolved configuration of
every run is kept under ``outputs/synth/``.
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("eetorch.synth")


@hydra.main(config_path="../../conf", config_name="synth", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Render the suite described by ``cfg`` (see ``conf/synth.yaml``)."""
    from eetorch.synth.suite import write_suite

    c = OmegaConf.to_container(cfg, resolve=True)
    paths = write_suite(
        c["out"],
        int(c["seed"]),
        exercises=c["exercises"],
        frames=int(c["frames"]),
        fps=float(c["fps"]),
        size=tuple(c["size"]),
        large_size=tuple(c["large_size"]),
        large_exercises=tuple(c["large_exercises"] or ()),
        noise_sigma=float(c["noise_sigma"]),
        illumination_drift=bool(c["illumination_drift"]),
        motion_blur=bool(c["motion_blur"]),
        camera_distance=float(c["camera_distance"]),
        camera_height=float(c["camera_height"]),
        bvh_path=c["bvh"]["path"],
        bvh_frames=c["bvh"]["frames"],
        progress=bool(c["progress"]),
        overwrite=bool(c["overwrite"]),
    )
    log.info("wrote %d sequences to %s", len(paths), c["out"])


if __name__ == "__main__":
    main()
