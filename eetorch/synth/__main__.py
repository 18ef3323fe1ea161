"""Command line of the synthetic benchmark: ``python -m eetorch.synth out=DIR seed=0``.

The configuration is ``conf/synth.yaml`` (any key can be overridden on the command line,
e.g. ``exercises=[head_turn] frames=50 bvh.path=null``); the resolved configuration of
every run is kept under ``outputs/synth/``. ``--config-name synth_mocap`` renders the
motion-capture benchmark instead (``conf/synth_mocap.yaml``, e.g.
``python -m eetorch.synth --config-name synth_mocap out=data/mocap``).
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig, OmegaConf

log = logging.getLogger("eetorch.synth")


@hydra.main(config_path="../../conf", config_name="synth", version_base="1.3")
def main(cfg: DictConfig) -> None:
    """Render the suite described by ``cfg`` (see ``conf/synth.yaml``; with
    ``--config-name synth_mocap``, the motion-capture suite of ``conf/synth_mocap.yaml``)."""
    c = OmegaConf.to_container(cfg, resolve=True)
    if c.get("suite") == "mocap":
        _mocap(c)
        return
    from eetorch.synth.suite import write_suite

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


def _mocap(c: dict) -> None:
    from eetorch.synth.mocap_suite import write_mocap_suite

    paths = write_mocap_suite(
        c["out"],
        int(c["seed"]),
        bvh_dir=c["bvh_dir"],
        fps=float(c["fps"]),
        only=c["only"],
        max_frames=c["max_frames"],
        blur_samples=int(c["blur_samples"]),
        progress=bool(c["progress"]),
        overwrite=bool(c["overwrite"]),
    )
    log.info("wrote %d sequences to %s", len(paths), c["out"])
    if c.get("contact_sheet"):
        from eetorch.synth.contact_sheet import contact_sheet

        log.info("contact sheet: %s", contact_sheet(c["out"], c["contact_sheet"]))


if __name__ == "__main__":
    main()
