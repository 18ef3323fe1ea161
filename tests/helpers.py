"""Small helpers that several test files share: the one-line refusal of a malformed file, and
numpy references of the image operations."""

from __future__ import annotations

import numpy as np
import pytest


def assert_refused(error: type[Exception], where: str, words: str, call, *args) -> Exception:
    """``call(*args)`` raises ``error`` in one line that starts with ``where: `` (the file, and
    its line where one is named) and contains ``words``; returns the error."""
    with pytest.raises(error) as e:
        call(*args)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith(f"{where}: ") and words in msg, msg
    return e.value


def numpy_bilinear(img: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Bilinear sampling of ``img (H, W)`` at ``x``, ``y`` (pixel centres at integers, edge
    values replicated)."""
    h, w = img.shape
    xc, yc = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
    x0 = np.minimum(np.floor(xc).astype(int), w - 2)
    y0 = np.minimum(np.floor(yc).astype(int), h - 2)
    fx, fy = xc - x0, yc - y0
    return (
        img[y0, x0] * (1 - fx) * (1 - fy)
        + img[y0, x0 + 1] * fx * (1 - fy)
        + img[y0 + 1, x0] * (1 - fx) * fy
        + img[y0 + 1, x0 + 1] * fx * fy
    )
