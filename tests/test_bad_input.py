"""Bad input through the real entry point: one line naming the file or setting, exit status 2,
no traceback; a frame that cannot be read mid-run keeps the frames tracked before it.

Each case that reaches the sequence runs ``python -m eetorch.run`` in a subprocess; the cases
that fail at load share one sweep (``-m``, one interpreter start), in which every failed job
logs its own line and the sweep goes on.
"""

import json
import os
import shutil
import subprocess
from pathlib import Path

import cv2
import numpy as np
import pytest
from helpers import run_python
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.run  # noqa: F401  (registers the config resolvers)
from eetorch.background import median_background
from eetorch.data import ImageFolderFrames, SequenceFormatError, load_sequence, write_sequence
from eetorch.errors import ConfigError, InputError
from eetorch.validate import check_run_config

ROOT = Path(__file__).resolve().parents[1]
QUIET = ["outputs.video=false", "outputs.plots=false", "outputs.progress=false", "particles=4"]
T = 8  # frames of the small sequence


def _eetorch(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, EETORCH_CACHE=str(tmp_path / "cache"), OMP_NUM_THREADS="1")
    env.pop("HYDRA_FULL_ERROR", None)
    return run_python("-m", "eetorch.run", *args, env=env)


def _error_line(proc: subprocess.CompletedProcess, *needles: str) -> str:
    """The one ``eetorch: error:`` line of a run that failed on bad input, holding ``needles``."""
    out = proc.stdout + proc.stderr
    assert proc.returncode == 2, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("eetorch: error: ")]
    assert len(lines) == 1, proc.stderr[-3000:]
    for n in needles:
        assert n in lines[0], (n, lines[0])
    return lines[0]


# --------------------------------------------------------------------------------------
# Sequences the tests break
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_sequence(short_sequence, tmp_path_factory):
    """The first 8 frames of the rendered lateral raise, as PNG frames with a plate."""
    seq = load_sequence(short_sequence)
    return write_sequence(
        tmp_path_factory.mktemp("bad_input") / "small",
        name="small",
        fps=seq.fps,
        camera=seq.camera_dict,
        frames=[seq.frames[i] for i in range(T)],
        background=seq.background,
        joints3d=seq.gt_joints[:T],
        initial_joints=seq.initial_joints,
    )


def _copy(src: Path, dst: Path, edit=None) -> Path:
    """A copy of sequence ``src`` in ``dst``; ``edit(meta)`` changes its sequence.json."""
    shutil.copytree(src, dst)
    if edit is not None:
        meta = json.loads((dst / "sequence.json").read_text())
        edit(meta)
        (dst / "sequence.json").write_text(json.dumps(meta))
    return dst


def _write_video(path: Path, frames, fourcc: str = "MJPG") -> Path:
    """``frames`` (RGB) as a video; this OpenCV build writes MJPG (.avi) and mp4v (.mp4)."""
    size = (frames[0].shape[1], frames[0].shape[0]) if len(frames) else (320, 240)
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*fourcc), 25.0, size)
    assert writer.isOpened(), f"this OpenCV build cannot write {fourcc}"
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def _video_sequence(src: Path, dst: Path, name: str, fourcc: str, frames=None) -> Path:
    """``src`` with its frames as one video ``name`` (``frames/`` removed)."""
    seq = load_sequence(src)
    _copy(src, dst, edit=lambda m: m.update(video=name))
    shutil.rmtree(dst / "frames")
    frames = [seq.frames[i] for i in range(len(seq))] if frames is None else frames
    return _write_video(dst / name, frames, fourcc)


def _cut(path: Path, fraction: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * fraction)])


def _zero_mjpeg_frame(path: Path, index: int) -> None:
    """Overwrite the JPEG data of frame ``index`` of an MJPG AVI with zeros (undecodable)."""
    data = bytearray(path.read_bytes())
    soi = [i for i in range(len(data) - 2) if data[i : i + 3] == b"\xff\xd8\xff"]
    a, b = soi[index], soi[index + 1]
    data[a : b - 8] = bytes(b - 8 - a)  # keep the next chunk's header
    path.write_bytes(bytes(data))


# --------------------------------------------------------------------------------------
# Settings: rejected before the sequence is read (and before torch loads)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("override", "needles"),
    [
        ("particles=0", ["particles=0", "integer >= 1"]),
        ("space=xyz", ["space=xyz", "choose one of: ee, fp"]),
        ("particles=abc=", ["cannot parse the override 'particles=abc='"]),
        ("partcles=4", ["Could not override 'partcles'", "Key 'partcles' is not in struct"]),
        ("filter.ess_threshold=1.5", ["filter.ess_threshold=1.5", "[0, 1]"]),
    ],
)
def test_bad_setting_is_one_line(small_sequence, tmp_path, override, needles):
    proc = _eetorch(
        tmp_path, f"sequence.path={small_sequence}", *QUIET, override, f"hydra.run.dir={tmp_path}/r"
    )
    _error_line(proc, *needles)
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_missing_directory_is_one_line(tmp_path):
    proc = _eetorch(tmp_path, f"sequence.path={tmp_path}/nope", *QUIET, f"hydra.run.dir={tmp_path}")
    _error_line(proc, f"sequence.path={tmp_path}/nope", "no such directory")


def test_dataset_root_errors_are_one_line(tmp_path):
    proc = _eetorch(tmp_path, f"dataset.root={tmp_path}", *QUIET, f"hydra.run.dir={tmp_path}/r")
    _error_line(proc, f"dataset.root={tmp_path}", "run with -m")
    proc = _eetorch(tmp_path, "-m", f"dataset.root={tmp_path}/nope", f"hydra.sweep.dir={tmp_path}")
    _error_line(proc, f"dataset.root {tmp_path}/nope is not a directory")


def test_verbose_keeps_the_traceback(small_sequence, tmp_path):
    proc = _eetorch(
        tmp_path, f"sequence.path={small_sequence}", "particles=0", "verbose=true",
        f"hydra.run.dir={tmp_path}",
    )  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" in proc.stderr and "ConfigError: particles=0 is invalid" in proc.stderr


def test_other_failures_keep_their_traceback(tmp_path):
    """Not bad input (the cache for the default sequence is a file): traceback, exit status 1."""
    (tmp_path / "cache").write_text("")
    proc = _eetorch(tmp_path, *QUIET, f"hydra.run.dir={tmp_path}/r")
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback" in proc.stderr and "FileExistsError" in proc.stderr
    assert "eetorch: error:" not in proc.stderr


# --------------------------------------------------------------------------------------
# Sequences: one line naming the file and the field
# --------------------------------------------------------------------------------------


def test_corrupt_png_mid_sequence_keeps_the_frames_before(small_sequence, tmp_path):
    seq = _copy(small_sequence, tmp_path / "seq")
    bad = seq / "frames" / "000004.png"
    bad.write_bytes(bad.read_bytes()[:100])  # a PNG cut short
    out = tmp_path / "r"
    proc = _eetorch(
        tmp_path, f"sequence.path={seq}", *QUIET, "outputs.video=true",
        "sequence.background=median", f"hydra.run.dir={out}",
    )  # fmt: skip
    line = _error_line(proc, str(bad), "frame 4", str(out))
    assert "background median: skipping" in proc.stdout + proc.stderr  # frame 4 is a sample
    metrics = json.loads((out / "metrics.json").read_text())
    assert str(bad) in metrics["error"] and "frame 4" in metrics["error"]
    assert metrics["error"] in line and metrics["background"] == "median"
    with np.load(out / "poses.npz") as z:
        j = z["joints3d"]
    assert j.shape == (T, 10, 3)
    assert np.isfinite(j[:4]).all() and np.isnan(j[4:]).all()
    assert metrics["per_frame_mpjpe_mm"][3] is not None and metrics["per_frame_mpjpe_mm"][4] is None
    cap = cv2.VideoCapture(str(out / "overlay.mp4"))  # the overlay stops at the bad frame
    assert int(cap.get(cv2.CAP_PROP_FRAME_COUNT)) == 4
    cap.release()


def test_every_bad_sequence_in_one_sweep(small_sequence, tmp_path):
    """Each case is a job of one sweep: each logs its line, the sweep goes on, exit status 2."""
    src = small_sequence
    frames = [load_sequence(src).frames[i] for i in range(T)]
    K2 = [[300.0, 0.0], [0.0, 300.0]]
    cases: dict[str, tuple[Path, list[str]]] = {}

    def case(name, seq, *needles):
        cases[name] = (seq, list(needles))

    seq = _copy(src, tmp_path / "malformed_json")
    (seq / "sequence.json").write_text('{"format": "eetorch-sequence/1", "name": ')
    case("malformed_json", seq, "sequence.json", "invalid JSON")
    seq = _copy(src, tmp_path / "camera_2x2", edit=lambda m: m["camera"].update(K=K2))
    case("camera_2x2", seq, "sequence.json", "camera.K must be 3x3, got 2x2")
    seq = _copy(
        src, tmp_path / "missing_joint", edit=lambda m: m["initial_pose"]["joints3d"].pop("l_wrist")
    )
    case("missing_joint", seq, "sequence.json", "initial_pose.joints3d.l_wrist missing")

    seq = _video_sequence(src, tmp_path / "video_missing", "v.avi", "MJPG", frames).parent
    (seq / "v.avi").unlink()
    case("video_missing", seq, "sequence.json", "video file", "v.avi not found")
    seq = _video_sequence(src, tmp_path / "video_empty", "v.avi", "MJPG", frames).parent
    (seq / "v.avi").write_bytes(b"")
    case("video_empty", seq, "v.avi", "empty (0 bytes)")
    _cut(_video_sequence(src, tmp_path / "video_cut_mp4", "v.mp4", "mp4v", frames))
    case("video_cut_mp4", tmp_path / "video_cut_mp4", "v.mp4", "unreadable video")
    # an AVI cut in half still opens and declares all 8 frames: fewer of them decode
    _cut(_video_sequence(src, tmp_path / "video_cut_avi", "v.avi", "MJPG", frames))
    case(
        "video_cut_avi",
        tmp_path / "video_cut_avi",
        "v.avi",
        "of the 8 frames its header",
        "truncated",
    )
    _video_sequence(src, tmp_path / "video_no_frames", "v.avi", "MJPG", frames=[])
    case("video_no_frames", tmp_path / "video_no_frames", "v.avi", "no frames")
    seq = _video_sequence(src, tmp_path / "video_garbage", "v.avi", "MJPG", frames).parent
    (seq / "v.avi").write_bytes(np.random.default_rng(0).bytes(20000))
    case("video_garbage", seq, "v.avi", "unreadable video")
    # a frame that cannot be decoded mid-video: loads, tracks frames 0-4, keeps them
    _zero_mjpeg_frame(
        _video_sequence(src, tmp_path / "video_bad_frame", "v.avi", "MJPG", frames), 5
    )
    case("video_bad_frame", tmp_path / "video_bad_frame", "v.avi", "frame 5 cannot be decoded")

    paths = ",".join(str(seq) for seq, _ in cases.values())
    sweep = tmp_path / "sweep"
    proc = _eetorch(tmp_path, "-m", f"sequence.path={paths}", *QUIET, f"hydra.sweep.dir={sweep}")
    _error_line(proc, f"{len(cases)} jobs of the sweep failed")
    logged = (proc.stdout + proc.stderr).splitlines()
    for name, (seq, needles) in cases.items():
        hits = [ln for ln in logged if f"{seq}/" in ln and all(n in ln for n in needles)]
        assert hits, (name, needles, proc.stdout[-4000:])

    [metrics_file] = [
        p for p in sweep.glob("*/metrics.json") if "video_bad_frame" in p.read_text()
    ]  # the only job that tracked
    metrics = json.loads(metrics_file.read_text())
    assert "v.avi" in metrics["error"] and "frame 5" in metrics["error"]
    with np.load(metrics_file.parent / "poses.npz") as z:
        j = z["joints3d"]
    assert np.isfinite(j[:5]).all() and np.isnan(j[5:]).all()
    assert len(list(sweep.glob("*/metrics.json"))) == 1


# --------------------------------------------------------------------------------------
# A user's own video (video=PATH): no plate, calibration or start pose
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def scene(small_sequence):
    """Frame 0 of the small sequence (a person) and its empty scene, ``(240, 320, 3)`` RGB."""
    seq = load_sequence(small_sequence)
    return seq.frames[0], seq.background


def test_user_video_errors_in_one_sweep(scene, tmp_path):
    """A missing video, a video without a person, a person < 40 px tall (the silhouette start,
    ``init=neutral``), each without and with a calibration file whose matrix is 2x2 (read
    before the person is looked for): one line per job."""
    person, empty = scene
    tiny = [cv2.resize(im, (64, 48), interpolation=cv2.INTER_AREA) for im in (person, empty)]
    calib = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(calib), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", np.eye(2))
    fs.write("distortion_coefficients", np.zeros(5))
    fs.release()
    bad_calib = [str(calib), "camera_matrix must be 3x3, got 2x2"]
    cases = {  # the person is only in frame 0, so the median of the frames is the empty scene
        tmp_path / "nope.avi": (["no such video file or frame folder"],) * 2,
        _write_video(tmp_path / "no_person.avi", [empty] * 8): (
            ["no person found in frame 0"],
            bad_calib,
        ),
        _write_video(tmp_path / "tiny.avi", [tiny[0]] + [tiny[1]] * 7): (
            ["px tall", "too small"],
            bad_calib,
        ),
    }
    paths = ",".join(str(p) for p in cases)
    proc = _eetorch(
        tmp_path, "-m", f"video={paths}", f"camera.file=null,{calib}", "init=neutral", *QUIET,
        f"hydra.sweep.dir={tmp_path}/sw",
    )  # fmt: skip
    _error_line(proc, "6 jobs of the sweep failed")
    logged = (proc.stdout + proc.stderr).splitlines()
    for path, jobs in cases.items():
        for needles in jobs:
            where = str(calib) if needles is bad_calib else str(path)
            hit = any(where in ln and all(n in ln for n in needles) for ln in logged)
            assert hit, (path, needles, proc.stdout[-3000:])
    assert "min_height_px=40" in proc.stdout + proc.stderr
    assert sum(ln.count("camera_matrix must be 3x3") for ln in logged) == 2


# --------------------------------------------------------------------------------------
# The parts, in process
# --------------------------------------------------------------------------------------


def _cfg(*overrides: str) -> dict:
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        cfg = compose("run", overrides=list(overrides))
    return OmegaConf.to_container(cfg, resolve=True)


def _group_options(group: str, prefix: str = "") -> list[list[str]]:
    return [[f"{prefix}{group}={p.stem}"] for p in sorted((ROOT / "conf" / group).glob("*.yaml"))]


@pytest.mark.parametrize(
    "overrides",
    [[]]
    + [o for g in ("space", "ik", "keypoints", "filter", "likelihood") for o in _group_options(g)]
    + _group_options("experiment", "+")
    + _group_options("preset", "+"),
    ids=str,
)
def test_shipped_configs_pass(overrides):
    check_run_config(_cfg(*overrides))


@pytest.mark.parametrize(
    ("override", "value", "allowed"),
    [
        ("particles=2.5", "particles=2.5", "integer >= 1"),
        ("particles=true", "particles=true", "integer >= 1"),
        ("seed=-1", "seed=-1", "integer >= 0"),
        ("energy.mirror_depth=sideways", "energy.mirror_depth=sideways", "false, true, both"),
        ("dtype=float16", "dtype=float16", "float32, float64"),
        ("device=cuda:99", "device=cuda:99", "GPU"),
        ("device=tpu", "device=tpu", "torch device"),
        ("sequence.max_frames=0", "sequence.max_frames=0", ">= 1 or null"),
        ("sequence.background=mog", "sequence.background=mog", "auto, plate, median, none"),
        ("space.sigma=[0.01,-0.1]", "space.sigma=[0.01, -0.1]", "numbers >= 0"),
        ("filter.ess_threshold=-0.1", "filter.ess_threshold=-0.1", "[0, 1]"),
        ("filter.resampler=best", "filter.resampler=best", "multinomial, residual"),
        ("filter.beta=0", "filter.beta=0", "(0, 1]"),
        ("likelihood.temperature=0", "likelihood.temperature=0", "> 0"),
        ("likelihood.bins=1", "likelihood.bins=1", ">= 2"),
        ("ik.method=newton", "ik.method=newton", "lm, gp"),
        ("body.fk_backend=gpu", "body.fk_backend=gpu", "fused, fused_balls, pk"),
        ("keypoints.proposal=2", "keypoints.proposal=2", "[0, 1]"),
        ("energy.root.sigma_vertical=0", "energy.root.sigma_vertical=0", "> 0"),
        ("video=/no/such/clip.mp4", "video=/no/such/clip.mp4", "no such video file"),
        ("+likelihood.bin=8", "likelihood.bin", "is not a setting of likelihood; its settings: "),
        ("+space.sigma_rot=0.1", "space.sigma_rot", "is not a setting of space; its settings: "),
    ],
)
def test_check_run_config_names_key_value_and_range(override, value, allowed):
    extra = ["keypoints=mediapipe"] if override.startswith("keypoints.") else []
    with pytest.raises(ConfigError) as info:
        check_run_config(_cfg(*extra, override))
    msg = str(info.value)
    assert msg.startswith(value) and allowed in msg, msg
    assert msg.startswith(f"{value} is invalid: ") or value.count("=") == 0


def test_the_smoothers_free_start_is_a_flag():
    with pytest.raises(
        ConfigError, match=r"^smoother.free_start=maybe is invalid: must be true or false"
    ):
        check_run_config(_cfg("smoother=sequence", "smoother.free_start=maybe"))
    check_run_config(_cfg("smoother=sequence", "smoother.free_start=false"))


def test_fp_space_settings_are_checked():
    with pytest.raises(ConfigError, match=r"space.limits=wrap is invalid: .*reflect, clamp"):
        check_run_config(_cfg("space=fp", "space.limits=wrap"))
    with pytest.raises(ConfigError, match=r"space.sigma_rot=-1 is invalid: must be a number >= 0"):
        check_run_config(_cfg("space=fp", "space.sigma_rot=-1"))


def test_run_tracking_checks_the_config_first(tmp_path):
    from eetorch.session.pipeline import run_tracking

    with pytest.raises(ConfigError, match="particles=0"):
        run_tracking(_cfg("particles=0", f"sequence.path={tmp_path}/nope"), tmp_path / "out")


def test_truncated_avi_is_caught_at_load_although_its_header_counts_every_frame(
    small_sequence, tmp_path
):
    frames = [load_sequence(small_sequence).frames[i] for i in range(T)]
    path = _video_sequence(small_sequence, tmp_path / "seq", "v.avi", "MJPG", frames)
    _cut(path)
    cap = cv2.VideoCapture(str(path))  # the reference: OpenCV's header count and a plain loop
    declared, decoded = int(cap.get(cv2.CAP_PROP_FRAME_COUNT)), 0
    while cap.read()[0]:
        decoded += 1
    cap.release()
    assert declared == T and 0 < decoded < T
    with pytest.raises(SequenceFormatError, match=rf"v.avi: only {decoded} of the {T} frames"):
        load_sequence(path.parent)


def test_median_background_skips_unreadable_frames(small_sequence, tmp_path):
    seq = _copy(small_sequence, tmp_path / "seq")
    frames = load_sequence(seq).frames
    paths = [seq / "frames" / f"{i:06d}.png" for i in range(T)]
    good = [frames[i] for i in range(T)]
    paths[2].write_bytes(b"not a png")
    src = ImageFolderFrames(paths, (320, 240))
    ref = np.median(np.stack([good[i] for i in range(T) if i != 2]), axis=0).round()
    np.testing.assert_array_equal(median_background(src, samples=T), ref.astype(np.uint8))
    for p in paths:
        p.write_bytes(b"")
    with pytest.raises(InputError, match=r"none of the 8 sampled frames is readable.*000000.png"):
        median_background(src, samples=T)


def test_keypoint_detections_stop_at_an_unreadable_frame(small_sequence, tmp_path):
    from eetorch.detect.sequence import sequence_keypoints

    seq = _copy(small_sequence, tmp_path / "seq")
    (seq / "frames" / "000003.png").write_bytes(b"")
    kp = sequence_keypoints(seq, num_frames=5, cache_dir=tmp_path / "kp", model_complexity=1)
    assert len(kp) == 5 and kp.detected[:3].all() and not kp.detected[3:].any()
    assert np.isfinite(kp.uv[:3]).all() and np.isnan(kp.uv[3:]).all()
    assert (kp.confidence[3:] == 0).all()
    assert not list((tmp_path / "kp").glob("*.npz"))  # a partial detection is not cached
