"""Background estimation without a plate: the temporal median against numpy, and the sources."""

import numpy as np
import pytest

from eetorch.background import median_background, resolve_background


def _scene_with_walker(T=21, H=20, W=30):
    rng = np.random.default_rng(0)
    scene = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    frames = []
    for t in range(T):
        f = scene.copy()
        x = int(t * (W - 4) / (T - 1))
        f[5:15, x : x + 4] = 255 - scene[5:15, x : x + 4]  # a subject walking left to right
        frames.append(f)
    return scene, frames


def test_median_removes_a_moving_subject():
    scene, frames = _scene_with_walker()
    bg = median_background(frames, samples=21)
    np.testing.assert_array_equal(bg, scene)  # each pixel is covered in < half the frames


def test_median_equals_numpy_on_the_sampled_frames():
    _, frames = _scene_with_walker(T=40)
    bg = median_background(frames, samples=7)
    idx = np.linspace(0, 39, 7).round().astype(int)
    ref = np.median(np.stack([frames[i] for i in idx]), axis=0).round().astype(np.uint8)
    np.testing.assert_array_equal(bg, ref)


def test_sources():
    scene, frames = _scene_with_walker()
    assert resolve_background(scene, frames, "auto")[1] == "plate"
    assert resolve_background(None, frames, "auto")[1] == "median"
    assert resolve_background(scene, frames, "median")[1] == "median"
    assert resolve_background(scene, frames, "none") == (None, "none")
    with pytest.raises(ValueError, match="no background.png"):
        resolve_background(None, frames, "plate")
    with pytest.raises(ValueError, match="sequence.background"):
        resolve_background(None, frames, "mog")
