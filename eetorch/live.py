"""Entry point: ``python -m eetorch.live source=0|clip.mp4 [exercise=NAME] [sequence.path=DIR]``.

A thin Hydra wrapper (``conf/exercise_live.yaml``) around
:func:`eetorch.exercise.live.run_live`; see :mod:`eetorch.exercise.live`.

Bad input (no source named, a camera that cannot be opened, a video that cannot be read, a
start pose that cannot be found, a setting out of range, an unknown option) is one line
``eetorch.live: error: <what>`` on stderr and exit status 2, as for ``python -m eetorch.run``;
``verbose=true`` prints the traceback instead. A frame that cannot be read mid-stream ends the
session: everything tracked before it is written first (live.json, the report), then the one
line and exit status 2. SIGTERM, SIGHUP and Ctrl-C end the session as quitting does (its
frames analysed and written, the record told how it ended); one of them before the first frame
is tracked is one line and exit status 128 + the signal's number.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # must precede torch (see eetorch.run)
# FFmpeg's own lines ("moov atom not found") beside ours: an unreadable video is our one line
os.environ.setdefault("OPENCV_FFMPEG_LOGLEVEL", "-8")

import logging  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

from eetorch.cli import HydraEntry  # noqa: E402

OmegaConf.register_new_resolver(
    "basename", lambda p: Path(str(p)).name if p else "default", replace=True
)
OmegaConf.register_new_resolver(  # as eetorch.run: the run directory's name of a video
    "eetorch.input_name", lambda video, name: Path(str(video)).stem if video else name, replace=True
)

ENTRY = HydraEntry("eetorch.live", logging.getLogger("eetorch.live"))


@hydra.main(config_path="../conf", config_name="exercise_live", version_base="1.3")
@ENTRY.task
def main(cfg: DictConfig) -> int | None:
    from hydra.core.hydra_config import HydraConfig

    from eetorch.exercise.live import run_live
    from eetorch.exercise.settings import exercise_settings

    hc = HydraConfig.get()
    plain = exercise_settings(OmegaConf.to_container(cfg, resolve=True), hc.overrides.task)
    return run_live(plain, hc.runtime.output_dir)["count"]


def cli() -> int:
    """``python -m eetorch.live``: :func:`main` with bad input as one line and exit status 2
    (:class:`eetorch.cli.HydraEntry`)."""
    from eetorch.session.signals import SessionStopped

    try:
        return ENTRY.cli(main)
    except SessionStopped as s:  # before the first frame: nothing tracked, nothing to write
        print(f"eetorch.live: {s} before the first frame was tracked", file=sys.stderr)
        return 128 + s.signum


if __name__ == "__main__":
    sys.exit(cli())
