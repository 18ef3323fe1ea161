"""The ten standard joints of the shared sequence format, in eetorch's canonical order.

A module of its own (no heavy imports) so that the data layer and the body model share it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

STANDARD_JOINTS: tuple[str, ...] = (
    "pelvis",
    "thorax",
    "neck",
    "head",
    "l_shoulder",
    "r_shoulder",
    "l_elbow",
    "r_elbow",
    "l_wrist",
    "r_wrist",
)

LR_SWAP: tuple[int, ...] = tuple(
    STANDARD_JOINTS.index(n.replace("l_", "#").replace("r_", "l_").replace("#", "r_"))
    for n in STANDARD_JOINTS
)
"""Index permutation of :data:`STANDARD_JOINTS` exchanging every ``l_*`` joint with its ``r_*``
partner."""

STANDARD_BONES: tuple[tuple[str, str], ...] = (
    ("pelvis", "thorax"),
    ("thorax", "neck"),
    ("neck", "head"),
    ("thorax", "l_shoulder"),
    ("thorax", "r_shoulder"),
    ("l_shoulder", "l_elbow"),
    ("r_shoulder", "r_elbow"),
    ("l_elbow", "l_wrist"),
    ("r_elbow", "r_wrist"),
)
"""The skeleton of the standard joints: ``(parent, child)`` per bone, trunk first."""


def to_standard(joints3d: np.ndarray, names: Sequence[str]) -> np.ndarray:
    """Reorder ``(T, J, 3)`` named joints into :data:`STANDARD_JOINTS` order (NaN if absent)."""
    names = [str(n) for n in names]
    out = np.full((joints3d.shape[0], len(STANDARD_JOINTS), 3), np.nan)
    for k, n in enumerate(STANDARD_JOINTS):
        if n in names:
            out[:, k] = joints3d[:, names.index(n)]
    return out
