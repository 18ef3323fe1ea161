"""Tracking at a lower resolution (sequence.max_size): frames, camera and detections agree."""

import numpy as np
import pytest
import torch

from eetorch.data import load_sequence
from eetorch.data.resize import resize_keypoints, tracking_view
from eetorch.detect.mediapipe import Keypoints
from eetorch.metrics import project_points


def test_view_scales_frames_background_and_camera_consistently(short_sequence):
    seq = load_sequence(short_sequence)
    W, H = seq.image_size
    view, f = tracking_view(seq, max(W, H) // 2)
    assert f == pytest.approx(0.5, abs=0.01)
    assert view.image_size == (round(W * f), round(H * f))
    assert view.frames[0].shape == (view.image_size[1], view.image_size[0], 3)
    assert view.background.shape == view.frames[0].shape
    np.testing.assert_array_equal(view.initial_joints, seq.initial_joints)
    # a world point projects where the full-resolution projection lands, moved by
    # OpenCV's resize convention u' = (u + 0.5) f - 0.5
    X = seq.gt_joints[:3]
    full = project_points(seq.camera, X)
    small = project_points(view.camera, X)
    np.testing.assert_allclose(small, (full + 0.5) * f - 0.5, atol=1e-9)
    # the resized image is what cv2.resize gives (an independent reference)
    import cv2

    ref = cv2.resize(seq.frames[2], view.image_size, interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(view.frames[2], ref)
    assert [im.shape for im in view.frames] == [ref.shape] * len(seq)


def test_no_resize_when_the_frames_are_small_enough(short_sequence):
    seq = load_sequence(short_sequence)
    for m in (None, max(seq.image_size), 10_000):
        view, f = tracking_view(seq, m)
        assert view is seq and f == 1.0


def test_keypoints_move_into_the_resized_pixels():
    T = 3
    rng = np.random.default_rng(0)
    uv = rng.uniform(0, 300, (T, 10, 2))
    px = rng.uniform(0, 300, (T, 33, 3))
    kp = Keypoints(
        uv=uv, confidence=np.ones((T, 10)), detected=np.ones(T, bool), landmarks_px=px,
        visibility=np.ones((T, 33)), landmarks_world=np.zeros((T, 33, 3)), image_size=(320, 240),
    )  # fmt: skip
    small = resize_keypoints(kp, 0.25)
    np.testing.assert_allclose(small.uv, (uv + 0.5) * 0.25 - 0.5)
    np.testing.assert_allclose(small.landmarks_px[..., :2], (px[..., :2] + 0.5) * 0.25 - 0.5)
    np.testing.assert_allclose(small.landmarks_px[..., 2], px[..., 2] * 0.25)
    assert small.image_size == (80, 60)
    np.testing.assert_array_equal(small.landmarks_world, kp.landmarks_world)
    assert resize_keypoints(kp, 1.0) is kp


def test_a_run_at_half_resolution_tracks_like_the_full_one(short_sequence, tmp_path):
    """The same world-frame results at half resolution: a few frames, the paper's filter."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.run  # noqa: F401  (config resolvers)
    from eetorch.session.pipeline import run_tracking

    conf = str(__import__("pathlib").Path(__file__).resolve().parents[1] / "conf")
    seq = load_sequence(short_sequence)
    out = {}
    for m in (None, max(seq.image_size) // 2):
        ov = [
            "+experiment=ee25", f"sequence.path={short_sequence}", "sequence.max_frames=6",
            "outputs.video=false", "outputs.plots=false", "outputs.progress=false",
            f"sequence.max_size={m if m else 'null'}",
        ]  # fmt: skip
        with initialize_config_dir(config_dir=conf, version_base="1.3"):
            cfg = OmegaConf.to_container(compose("run", overrides=ov), resolve=True)
        out[m] = run_tracking(cfg, tmp_path / str(m))
    full, half = out[None], out[max(seq.image_size) // 2]
    assert half["num_frames"] == full["num_frames"] == 6
    assert np.isfinite(half["mpjpe_mm"]) and half["mpjpe_mm"] < 3 * full["mpjpe_mm"] + 20
    torch.testing.assert_close(
        torch.tensor(half["per_frame_mpjpe_mm"][0]), torch.tensor(0.0), atol=1e-6, rtol=0
    )
    # the half-resolution estimate is in the same world frame as the full one: every frame
    # on average within 3.5 cm of it (two filters on different images drift apart a little) (a view whose camera did not match its frames would
    # put the body elsewhere entirely)
    with (
        np.load(tmp_path / "None" / "poses.npz") as a,
        np.load(tmp_path / str(m) / "poses.npz") as b,
    ):
        gap = np.linalg.norm(a["joints3d"] - b["joints3d"], axis=-1).mean(-1)
    assert gap.mean() < 0.035, gap  # measured: 0.017 m; with the camera left unscaled 0.048
