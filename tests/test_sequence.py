"""Tests of the sequence format reader/writer/validator (eetorch.data.sequence)."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from eetorch.camera import Camera
from eetorch.data import (
    STANDARD_JOINTS,
    ImageFolderFrames,
    SequenceFormatError,
    VideoFrames,
    load_sequence,
    write_results,
    write_sequence,
)

W, H, T = 32, 24, 6

CAMERA = {
    "K": [[300.0, 0.0, 16.0], [0.0, 300.0, 12.0], [0.0, 0.0, 1.0]],
    "R": [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]],
    "t": [0.0, 1.2, 3.0],
    "dist": [0.01, -0.002, 0.0, 0.0, 0.0],
}


def _frames(rng: np.random.Generator, n: int = T, w: int = W, h: int = H) -> list[np.ndarray]:
    return [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(n)]


def _smooth_frames(n: int = T, w: int = W, h: int = H) -> list[np.ndarray]:
    """Smooth, distinct frames (video codecs reproduce these closely)."""
    yy, xx = np.mgrid[0:h, 0:w]
    out = []
    for i in range(n):
        r = (xx * 255 / (w - 1)).astype(np.uint8)
        g = (yy * 255 / (h - 1)).astype(np.uint8)
        b = np.full((h, w), (20 + 35 * i) % 256, dtype=np.uint8)
        out.append(np.stack([r, g, b], axis=-1))
    return out


def _pose(rng: np.random.Generator) -> np.ndarray:
    return rng.normal(size=(len(STANDARD_JOINTS), 3))


def _make(tmp_path: Path, rng=None, **kw) -> Path:
    rng = rng or np.random.default_rng(0)
    args = dict(
        name="toy",
        fps=25.0,
        camera=CAMERA,
        frames=_frames(rng),
        initial_joints=_pose(rng),
    )
    args.update(kw)
    return write_sequence(tmp_path / "seq", **args)


def _edit_json(seq: Path, fn) -> None:
    p = seq / "sequence.json"
    meta = json.loads(p.read_text())
    fn(meta)
    p.write_text(json.dumps(meta))


def _raises(file: str, field: str):
    """pytest.raises for a SequenceFormatError naming ``file`` and ``field``."""
    return pytest.raises(SequenceFormatError, match=rf"{re.escape(file)}.*: .*{re.escape(field)}")


# ---------------------------------------------------------------------------------------
# Round trips
# ---------------------------------------------------------------------------------------


def test_round_trip_all_parts(tmp_path):
    rng = np.random.default_rng(1)
    frames = _frames(rng)
    bg = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    names = ["nose", *STANDARD_JOINTS[::-1]]  # extra joint, reversed order
    j3 = rng.normal(size=(T, len(names), 3))
    j3[2, 3] = np.nan  # unknown joint in frame 2 (names[3] == "r_elbow")
    init = {n: _pose(rng)[0].tolist() for n in STANDARD_JOINTS}
    init["extra_joint"] = [9.0, 9.0, 9.0]
    angles = rng.normal(size=(T, 7))
    seq_dir = write_sequence(
        tmp_path / "s",
        name="round",
        fps=30.0,
        camera=CAMERA,
        frames=iter(frames),  # a one-shot iterator: must be streamed
        background=bg,
        joints3d=j3,
        joint_names=names,
        initial_joints=init,
        extra_npz={"angles.npz": {"theta": angles}},
    )
    s = load_sequence(seq_dir)
    assert (s.name, s.fps, s.image_size, s.num_frames, len(s.frames)) == (
        "round",
        30.0,
        (W, H),
        T,
        T,
    )
    for i in range(T):
        np.testing.assert_array_equal(s.frames[i], frames[i])  # PNG is lossless
    np.testing.assert_array_equal(s.background, bg)
    assert s.camera.K.dtype == torch.float64
    for k in ("K", "R", "t", "dist"):
        np.testing.assert_array_equal(np.asarray(s.camera_dict[k]), np.asarray(CAMERA[k]))
        np.testing.assert_array_equal(getattr(s.camera, k).numpy(), np.asarray(CAMERA[k]))
    assert s.camera.image_size == (W, H)
    assert s.gt_joints.shape == (T, 10, 3)
    for k, n in enumerate(STANDARD_JOINTS):
        np.testing.assert_array_equal(s.gt_joints[:, k], j3[:, names.index(n)])
    assert np.isnan(s.gt_joints[2, STANDARD_JOINTS.index("r_elbow")]).all()
    np.testing.assert_array_equal(s.initial_joints, np.array([init[n] for n in STANDARD_JOINTS]))
    np.testing.assert_array_equal(s.load_npz("angles.npz")["theta"], angles)
    z = np.load(seq_dir / "joints3d.npz")
    assert z["joint_names"].dtype.kind == "U"  # readable without pickle


def test_written_json_follows_format(tmp_path):
    seq = _make(tmp_path)
    meta = json.loads((seq / "sequence.json").read_text())
    assert meta["format"] == "eetorch-sequence/1"
    assert meta["image_size"] == [W, H] and meta["num_frames"] == T and meta["video"] is None
    assert set(meta["initial_pose"]["joints3d"]) == set(STANDARD_JOINTS)
    assert sorted(os.listdir(seq / "frames")) == [f"{i:06d}.png" for i in range(T)]


def test_initial_pose_from_ground_truth_frame0(tmp_path):
    rng = np.random.default_rng(2)
    j3 = rng.normal(size=(T, 10, 3))
    seq = _make(tmp_path, joints3d=j3, initial_joints=None)
    assert "initial_pose" not in json.loads((seq / "sequence.json").read_text())
    np.testing.assert_array_equal(load_sequence(seq).initial_joints, j3[0])


def test_jpeg_frames_and_extra_files_are_read(tmp_path):
    rng = np.random.default_rng(3)
    frames = _smooth_frames()
    seq = _make(tmp_path, rng=rng, frames=frames, frame_format="jpg")
    (seq / "notes.txt").write_text("extra file, ignored")
    (seq / "frames" / "thumbs.db").write_text("ignored too")
    s = load_sequence(seq)
    assert isinstance(s.frames, ImageFolderFrames) and s.frames.paths[0].suffix == ".jpg"
    for i in range(T):
        assert np.abs(s.frames[i].astype(int) - frames[i]).mean() < 3.0


def test_write_refuses_to_overwrite_unless_asked(tmp_path):
    seq = _make(tmp_path)
    with pytest.raises(FileExistsError):
        _make(tmp_path)
    rng = np.random.default_rng(5)
    frames = _frames(rng, n=3)
    _make(tmp_path, frames=frames, overwrite=True)
    s = load_sequence(seq)
    assert s.num_frames == 3
    np.testing.assert_array_equal(s.frames[2], frames[2])


def test_write_validates_inputs(tmp_path):
    rng = np.random.default_rng(6)
    with pytest.raises(ValueError, match="frame 1 is"):
        _make(tmp_path, frames=[_frames(rng, 1)[0], _frames(rng, 1, w=W + 2)[0]])
    with pytest.raises(ValueError, match="uint8"):
        _make(tmp_path / "b", frames=[np.zeros((H, W, 3), np.float32)])
    with pytest.raises(ValueError, match="camera.R"):
        _make(tmp_path / "c", camera={**CAMERA, "R": np.diag([1.0, 1.0, -1.0])})
    with pytest.raises(ValueError, match="initial_joints or joints3d"):
        _make(tmp_path / "d", initial_joints=None)
    with pytest.raises(ValueError, match="joints3d has 2 frames"):
        _make(tmp_path / "e", joints3d=np.zeros((2, 10, 3)))


# ---------------------------------------------------------------------------------------
# Lazy frames and video
# ---------------------------------------------------------------------------------------


def test_frames_are_lazy(tmp_path):
    rng = np.random.default_rng(7)
    frames = _frames(rng)
    seq = _make(tmp_path, frames=frames)
    s = load_sequence(seq)
    (seq / "frames" / f"{T - 1:06d}.png").unlink()  # deleted after loading
    np.testing.assert_array_equal(s.frames[0], frames[0])
    np.testing.assert_array_equal(s.frames[-2], frames[T - 2])
    with pytest.raises(SequenceFormatError, match=f"{T - 1:06d}.png"):
        s.frames[T - 1]
    with pytest.raises(IndexError):
        s.frames[T]


def test_frames_iterate_sequentially(tmp_path):
    rng = np.random.default_rng(8)
    frames = _frames(rng)
    s = load_sequence(_make(tmp_path, frames=frames))
    it = iter(s.frames)
    np.testing.assert_array_equal(next(it), frames[0])  # a generator: yields on demand
    rest = list(it)
    assert len(rest) == T - 1
    for a, b in zip(rest, frames[1:]):
        np.testing.assert_array_equal(a, b)


def test_video_round_trip(tmp_path):
    frames = _smooth_frames(n=12, w=64, h=48)
    seq = write_sequence(
        tmp_path / "v",
        name="vid",
        fps=25.0,
        camera=CAMERA,
        frames=iter(frames),
        initial_joints=np.zeros((10, 3)),
        video="video.mp4",
    )
    assert not (seq / "frames").exists()
    s = load_sequence(seq)
    assert isinstance(s.frames, VideoFrames)
    assert s.video == "video.mp4" and s.num_frames == 12 and s.image_size == (64, 48)
    seq_frames = list(s.frames)
    assert len(seq_frames) == 12
    for a, b in zip(seq_frames, frames):
        assert a.shape == (48, 64, 3) and a.dtype == np.uint8
        assert np.abs(a.astype(int) - b).mean() < 6.0
    # random access (seeks) and sequential access give the same frames as streaming
    for i in (7, 2, 3, 11, 0):
        np.testing.assert_array_equal(s.frames[i], seq_frames[i])
    s.close()


def test_video_written_by_user_is_read(tmp_path):
    frames = _smooth_frames(n=5, w=64, h=48)
    seq = tmp_path / "u"
    seq.mkdir()
    vw = cv2.VideoWriter(str(seq / "clip.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, (64, 48))
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    vw.release()
    meta = {
        "format": "eetorch-sequence/1",
        "name": "u",
        "fps": 25.0,
        "image_size": [64, 48],
        "num_frames": 5,
        "video": "clip.mp4",
        "camera": {k: CAMERA[k] for k in ("K", "R", "t")},  # dist omitted: zeros
        "initial_pose": {"joints3d": {n: [0.0, 0.0, 1.0] for n in STANDARD_JOINTS}},
    }
    (seq / "sequence.json").write_text(json.dumps(meta))
    s = load_sequence(seq)
    assert s.camera_dict["dist"] == [0.0] * 5
    assert np.abs(s.frames[4].astype(int) - frames[4]).mean() < 6.0


# ---------------------------------------------------------------------------------------
# Validation errors: one per rule
# ---------------------------------------------------------------------------------------


def test_error_missing_sequence_json(tmp_path):
    (tmp_path / "empty").mkdir()
    with _raises("empty/sequence.json", "not found"):
        load_sequence(tmp_path / "empty")


def test_error_invalid_json(tmp_path):
    seq = _make(tmp_path)
    (seq / "sequence.json").write_text('{"format": "eetorch-sequence/1", ')
    with _raises("seq/sequence.json", "invalid JSON"):
        load_sequence(seq)


def test_error_unknown_format_version(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.update(format="eetorch-sequence/2"))
    with _raises("sequence.json", "format"):
        load_sequence(seq)


@pytest.mark.parametrize(
    "key", ["format", "name", "fps", "image_size", "num_frames", "camera", "camera.K", "camera.t"]
)
def test_error_missing_required_field(tmp_path, key):
    seq = _make(tmp_path)

    def drop(m):
        parts = key.split(".")
        (m[parts[0]] if len(parts) == 2 else m).pop(parts[-1])

    _edit_json(seq, drop)
    with _raises("sequence.json", f"missing required field {key}"):
        load_sequence(seq)


def test_error_K_not_3x3(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(K=[[300.0, 0, 16], [0, 300.0, 12]]))
    with _raises("sequence.json", "camera.K must be 3x3, got 2x3"):
        load_sequence(seq)


def test_error_R_not_3x3(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(R=[[1.0, 0.0], [0.0, 1.0]]))
    with _raises("sequence.json", "camera.R must be 3x3, got 2x2"):
        load_sequence(seq)


def test_error_R_not_orthonormal(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(R=[[1.0, 1e-4, 0], [0, 1, 0], [0, 0, 1]]))
    with _raises("sequence.json", "camera.R must be a rotation"):
        load_sequence(seq)


def test_error_R_reflection(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(R=[[1.0, 0, 0], [0, 1, 0], [0, 0, -1]]))
    with _raises("sequence.json", "camera.R must be a rotation with det +1"):
        load_sequence(seq)


def test_error_t_not_3(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(t=[0.0, 1.0]))
    with _raises("sequence.json", "camera.t must be 3 numbers, got 2"):
        load_sequence(seq)


def test_error_dist_not_5(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["camera"].update(dist=[0.0, 0.0, 0.0, 0.0]))
    with _raises("sequence.json", "camera.dist must be 5 numbers, got 4"):
        load_sequence(seq)


@pytest.mark.parametrize("size", [[W], [W, -H], [W, 24.5], "32x24", [W, H, 3]])
def test_error_bad_image_size(tmp_path, size):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.update(image_size=size))
    with _raises("sequence.json", "image_size must be two positive integers"):
        load_sequence(seq)


@pytest.mark.parametrize("fps", [0, -25.0, "25"])
def test_error_bad_fps(tmp_path, fps):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.update(fps=fps))
    with _raises("sequence.json", "fps must be a positive number"):
        load_sequence(seq)


def test_error_num_frames_vs_frame_files(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.update(num_frames=T + 1))
    with _raises("sequence.json", f"num_frames is {T + 1}, but"):
        load_sequence(seq)


def test_error_frame_file_gap(tmp_path):
    seq = _make(tmp_path)
    os.rename(seq / "frames" / "000002.png", seq / "frames" / f"{T:06d}.png")
    with _raises("frames/000002.png", "frame 2 missing"):
        load_sequence(seq)


def test_error_frames_directory_missing(tmp_path):
    seq = _make(tmp_path)
    for p in (seq / "frames").iterdir():
        p.unlink()
    (seq / "frames").rmdir()
    with _raises("seq/frames", "frames directory missing"):
        load_sequence(seq)


def test_error_num_frames_vs_video(tmp_path):
    seq = _make(tmp_path, frames=_smooth_frames(n=4, w=64, h=48), video="v.mp4")
    _edit_json(seq, lambda m: m.update(num_frames=9))
    with _raises("sequence.json", "num_frames is 9, but video v.mp4 has 4 frames"):
        load_sequence(seq)


def test_error_first_frame_size(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.update(image_size=[W + 1, H]))
    with _raises("frames/000000.png", f"does not match image_size {W + 1}x{H}"):
        load_sequence(seq)


def test_error_video_frame_size(tmp_path):
    seq = _make(tmp_path, frames=_smooth_frames(n=3, w=64, h=48), video="v.mp4")
    _edit_json(seq, lambda m: m.update(image_size=[64, 50]))
    with _raises("v.mp4", "does not match image_size 64x50"):
        load_sequence(seq)


def test_error_background_size(tmp_path):
    seq = _make(tmp_path)
    cv2.imwrite(str(seq / "background.png"), np.zeros((H + 2, W, 3), np.uint8))
    with _raises("background.png", f"does not match image_size {W}x{H}"):
        load_sequence(seq)


def test_error_joints_npz_missing_key(tmp_path):
    seq = _make(tmp_path)
    np.savez(seq / "joints3d.npz", joints3d=np.zeros((T, 10, 3)))
    with _raises("joints3d.npz", "missing key 'joint_names'"):
        load_sequence(seq)


def test_error_joints_npz_bad_shape(tmp_path):
    seq = _make(tmp_path)
    np.savez(seq / "joints3d.npz", joints3d=np.zeros((T, 10, 2)), joint_names=STANDARD_JOINTS)
    with _raises("joints3d.npz", "joints3d must be a float array of shape"):
        load_sequence(seq)


def test_error_joints_npz_names_mismatch(tmp_path):
    seq = _make(tmp_path)
    np.savez(seq / "joints3d.npz", joints3d=np.zeros((T, 10, 3)), joint_names=STANDARD_JOINTS[:9])
    with _raises("joints3d.npz", "joint_names must be a string array of shape (J,) = (10,)"):
        load_sequence(seq)


def test_error_joints_npz_pickled_names(tmp_path):
    seq = _make(tmp_path)
    names = np.array(list(STANDARD_JOINTS), dtype=object)  # would need pickle to load
    np.savez(seq / "joints3d.npz", joints3d=np.zeros((T, 10, 3)), joint_names=names)
    with _raises("joints3d.npz", "joint_names must be plain arrays"):
        load_sequence(seq)


def test_error_later_frame_size_on_access(tmp_path):
    s = load_sequence(_make(tmp_path))
    cv2.imwrite(str(s.path / "frames" / "000003.png"), np.zeros((H, W + 4, 3), np.uint8))
    with _raises("frames/000003.png", f"frame size {W + 4}x{H}"):
        s.frames[3]
    assert s.frames[2].shape == (H, W, 3)


def test_error_joints_npz_frame_count(tmp_path):
    seq = _make(tmp_path)
    np.savez(seq / "joints3d.npz", joints3d=np.zeros((T - 1, 10, 3)), joint_names=STANDARD_JOINTS)
    with _raises("joints3d.npz", f"joints3d has {T - 1} frames but sequence.json num_frames"):
        load_sequence(seq)


def test_error_initial_pose_missing_joint(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["initial_pose"]["joints3d"].pop("r_wrist"))
    with _raises("sequence.json", "initial_pose.joints3d.r_wrist missing"):
        load_sequence(seq)


def test_error_initial_pose_nan(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m["initial_pose"]["joints3d"].update(head=[0.0, float("nan"), 1.0]))
    with _raises("sequence.json", "initial_pose.joints3d.head must be 3 finite numbers"):
        load_sequence(seq)


def test_error_initial_pose_omitted_without_ground_truth(tmp_path):
    seq = _make(tmp_path)
    _edit_json(seq, lambda m: m.pop("initial_pose"))
    with _raises("sequence.json", "initial_pose missing"):
        load_sequence(seq)


def test_error_initial_pose_omitted_and_gt_frame0_incomplete(tmp_path):
    j3 = np.random.default_rng(9).normal(size=(T, 10, 3))
    seq = _make(tmp_path, joints3d=j3, initial_joints=None)
    j3[0, STANDARD_JOINTS.index("l_elbow")] = np.nan
    np.savez(seq / "joints3d.npz", joints3d=j3, joint_names=np.asarray(STANDARD_JOINTS))
    with _raises("joints3d.npz", "frame 0 must give all standard joints"):
        load_sequence(seq)
    np.savez(seq / "joints3d.npz", joints3d=j3[:, 1:], joint_names=np.asarray(STANDARD_JOINTS[1:]))
    with pytest.raises(SequenceFormatError, match="missing or NaN: pelvis, l_elbow"):
        load_sequence(seq)


def test_error_unreadable_video(tmp_path):
    seq = _make(tmp_path, frames=_smooth_frames(n=3, w=64, h=48), video="v.mp4")
    (seq / "v.mp4").write_bytes(b"this is not a video" * 50)
    with _raises("v.mp4", "unreadable video"):
        load_sequence(seq)


def test_error_video_file_missing(tmp_path):
    seq = _make(tmp_path, frames=_smooth_frames(n=3, w=64, h=48), video="v.mp4")
    (seq / "v.mp4").unlink()
    with _raises("sequence.json", "video file"):
        load_sequence(seq)


# ---------------------------------------------------------------------------------------
# Result files
# ---------------------------------------------------------------------------------------


def _metrics(n: int) -> dict:
    return {
        "sequence": "toy",
        "space": "ee",
        "particles": 25,
        "seed": np.int64(0),
        "num_frames": n,
        "seconds_per_frame": 0.031,
        "mpjpe_mm": np.float64(52.3),
        "per_frame_mpjpe_mm": np.array([0.0, 12.1, np.nan]),
        "mpjpe_2d_px": 3.4,
        "lost_frames": 0,
    }


def test_write_results_format(tmp_path):
    j3 = np.random.default_rng(10).normal(size=(3, 10, 3))
    out = write_results(tmp_path / "run", j3, STANDARD_JOINTS, _metrics(3))
    z = np.load(out / "poses.npz", allow_pickle=False)
    np.testing.assert_array_equal(z["joints3d"], j3)
    assert z["joint_names"].tolist() == list(STANDARD_JOINTS)
    m = json.loads((out / "metrics.json").read_text())
    assert m["per_frame_mpjpe_mm"] == [0.0, 12.1, None] and m["seed"] == 0
    assert m["mpjpe_mm"] == 52.3
    assert sorted(os.listdir(out)) == ["metrics.json", "poses.npz"]  # no temp files left


def test_write_results_atomic_on_error(tmp_path):
    out = tmp_path / "run"
    j3 = np.zeros((3, 10, 3))
    write_results(out, j3, STANDARD_JOINTS, _metrics(3))
    before = {p: (out / p).read_bytes() for p in ("poses.npz", "metrics.json")}
    bad = {**_metrics(3), "extra": object()}  # not JSON-serialisable
    with pytest.raises(TypeError):
        write_results(out, j3 + 1.0, STANDARD_JOINTS, bad)
    with pytest.raises(ValueError, match="missing required keys: lost_frames"):
        incomplete = {k: v for k, v in _metrics(3).items() if k != "lost_frames"}
        write_results(out, j3 + 1.0, STANDARD_JOINTS, incomplete)
    with pytest.raises(ValueError, match="num_frames is 3, joints3d has 4 frames"):
        write_results(out, np.zeros((4, 10, 3)), STANDARD_JOINTS, _metrics(3))
    after = {p: (out / p).read_bytes() for p in ("poses.npz", "metrics.json")}
    assert before == after
    assert sorted(os.listdir(out)) == ["metrics.json", "poses.npz"]


def test_camera_of_sequence_projects_like_dict(tmp_path):
    s = load_sequence(_make(tmp_path))
    cam = Camera.from_arrays(
        **{k: CAMERA[k] for k in CAMERA}, image_size=(W, H), dtype=torch.float64
    )
    X = torch.tensor([[0.1, 0.2, 1.0], [-0.3, 0.5, 1.5]], dtype=torch.float64)
    torch.testing.assert_close(s.camera.project(X), cam.project(X))
