"""The empty scene behind the subject, when a sequence has no background plate.

The background term of the likelihood (:mod:`eetorch.likelihood`) needs the empty scene.
Rendered and lab sequences may ship one (``background.png``); a user's video does not. Then
the scene is estimated as the per-pixel temporal median of ``samples`` frames spread evenly
over the sequence: wherever the subject leaves a pixel uncovered in more than half of the
sampled frames, the median is the scene there. A subject that stays on one spot covers part
of its own silhouette in most frames, so the estimate keeps some of the subject there and the
background term sees less foreground (it then ranks poses less sharply, it does not bias
them much); a walking subject is removed almost entirely.

:func:`resolve_background` picks the source from ``sequence.background`` of the config:
``auto`` (the plate if there is one, else the median), ``plate``, ``median`` or ``none``.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from eetorch.errors import ConfigError, InputError

__all__ = ["BACKGROUND_SOURCES", "median_background", "resolve_background"]

BACKGROUND_SOURCES = ("auto", "plate", "median", "none")

log = logging.getLogger(__name__)


def median_background(frames: Sequence[np.ndarray], samples: int = 25) -> np.ndarray:
    """Temporal median of ``samples`` frames spread evenly over ``frames``.

    Args:
        frames: indexable uint8 RGB frames ``(H, W, 3)`` (e.g. a sequence's ``FrameSource``).
        samples: frames used (all of them if there are fewer). Unreadable ones (an
            :class:`~eetorch.errors.InputError` of the frame source) are skipped with a warning.

    Returns:
        ``(H, W, 3)`` uint8.

    Raises:
        InputError: none of the sampled frames is readable.
    """
    n = len(frames)
    if n < 1:
        raise ValueError("median_background needs at least one frame")
    idx = np.unique(np.linspace(0, n - 1, min(int(samples), n)).round().astype(int))
    stack, errors = [], []
    for i in idx:
        try:
            stack.append(np.asarray(frames[int(i)]))
        except InputError as err:  # an unreadable frame: the median of the others
            log.warning("background median: skipping an unreadable frame (%s)", err)
            errors.append(err)
    if not stack:
        raise InputError(
            f"no background median: none of the {len(idx)} sampled frames is readable "
            f"(first: {errors[0]})"
        )
    return np.median(np.stack(stack), axis=0).round().astype(np.uint8)


def resolve_background(
    plate: np.ndarray | None,
    frames: Sequence[np.ndarray],
    source: str = "auto",
    samples: int = 25,
) -> tuple[np.ndarray | None, str]:
    """The background image and the name of its source.

    Args:
        plate: the sequence's ``background.png`` or ``None``.
        frames: the sequence's frames (for the median).
        source: ``auto``, ``plate``, ``median`` or ``none``.
        samples: frames of the median.

    Returns:
        ``(image or None, "plate" | "median" | "none")``.
    """
    if source not in BACKGROUND_SOURCES:
        raise ConfigError(
            f"sequence.background must be one of {BACKGROUND_SOURCES}, got {source!r}"
        )
    if source == "none":
        return None, "none"
    if source == "plate" or (source == "auto" and plate is not None):
        if plate is None:
            raise ConfigError("sequence.background=plate, but the sequence has no background.png")
        return plate, "plate"
    return median_background(frames, samples), "median"
