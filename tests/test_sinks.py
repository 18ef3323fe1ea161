"""The session's pose sinks (eetorch.session.sinks), shared by a run and a live session: the
files and their arrays as written, whole files only, and the run and the live session writing
the same files."""

import numpy as np
import pytest

from eetorch.data.legs import read_leg_angles
from eetorch.joints import STANDARD_JOINTS
from eetorch.session.sinks import write_poses


def arrays(T=7, D=5, seed=0):
    rng = np.random.default_rng(seed)
    legs = (rng.normal(size=(T, 6, 3)), rng.random((T, 6)) > 0.3, rng.normal(size=(T, 6, 2)))
    return rng.normal(size=(T, D)), [f"dof{i}" for i in range(D)], rng.normal(size=(T, 10, 3)), legs


def test_every_file_holds_what_was_given(tmp_path):
    theta, names, joints, legs = arrays()
    online = joints + 1.0
    write_poses(tmp_path / "run", theta, names, joints=joints, online=online, legs=legs)
    out = tmp_path / "run"
    assert sorted(p.name for p in out.iterdir()) == [
        "angles.npz", "legs.npz", "poses.npz", "poses_online.npz"
    ]  # fmt: skip
    with np.load(out / "poses.npz") as z:
        np.testing.assert_array_equal(z["joints3d"], joints)
        assert tuple(z["joint_names"]) == STANDARD_JOINTS
    with np.load(out / "poses_online.npz") as z:
        np.testing.assert_array_equal(z["joints3d"], online)
    with np.load(out / "angles.npz") as z:
        np.testing.assert_array_equal(z["theta"], theta)
        assert list(z["dof_names"]) == names
    with np.load(out / "legs.npz") as z:
        np.testing.assert_array_equal(z["seen"], legs[1])
        np.testing.assert_allclose(z["pixels"], legs[2].astype(np.float32))
    assert read_leg_angles(out / "legs.npz") is not None


def test_the_legs_keep_the_sessions_camera(tmp_path):
    """With the session's camera the legs' file keeps it (their 2-D is then read on its rays
    with the run's joints: tests/test_legs.py); without 2-D points there is nothing to keep."""
    from eetorch.camera import Camera, camera_arrays
    from eetorch.data.legs import CAMERA_FIELDS

    theta, names, joints, legs = arrays()
    cam = Camera.from_arrays(np.diag([300.0, 300.0, 1.0]), np.eye(3), [0.0, 0.0, 3.0])
    write_poses(tmp_path / "a", theta, names, joints=joints, legs=legs, camera=cam)
    with np.load(tmp_path / "a" / "legs.npz") as z:
        for k, v in zip(CAMERA_FIELDS, camera_arrays(cam), strict=True):
            np.testing.assert_allclose(z[k], v)
    write_poses(tmp_path / "b", theta, names, legs=(legs[0], legs[1], None), camera=cam)
    with np.load(tmp_path / "b" / "legs.npz") as z:
        assert not set(CAMERA_FIELDS) & set(z.files)


def test_a_run_writes_no_poses_here_and_unsmoothed_no_online_file(tmp_path):
    theta, names, _, _ = arrays()
    write_poses(tmp_path, theta, names)  # a run: poses.npz comes with its metrics.json
    assert [p.name for p in tmp_path.iterdir()] == ["angles.npz"]


def test_a_failure_leaves_whole_files_and_no_temporaries(tmp_path):
    """Bad legs stop the writing: the files before them are whole, poses.npz (written last)
    is not there, and nothing half-written or temporary is left."""
    theta, names, joints, legs = arrays()
    bad = (legs[0][:, :4], legs[1], legs[2])  # four leg points instead of six
    with pytest.raises(ValueError, match="points must be"):
        write_poses(tmp_path, theta, names, joints=joints, online=joints, legs=bad)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["angles.npz", "poses_online.npz"]
    with np.load(tmp_path / "angles.npz") as z:
        np.testing.assert_array_equal(z["theta"], theta)


def test_the_run_and_the_live_session_write_the_same_files(short_sequence, tmp_path):
    """One sink for both: a run with the smoother and a live session from the same sequence
    leave the same pose files with the same arrays' names and shapes."""
    pytest.importorskip("mediapipe")
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    import eetorch.live  # noqa: F401  (the config resolvers)
    from eetorch.exercise.live import run_live
    from eetorch.session.pipeline import run_tracking

    conf = str(__import__("pathlib").Path("conf").resolve())
    with initialize_config_dir(config_dir=conf, version_base="1.3"):
        run = compose("run", overrides=[f"sequence.path={short_sequence}",
                                        "sequence.max_frames=5", "smoother=sequence",
                                        "outputs.video=false", "outputs.plots=false",
                                        "outputs.progress=false"])  # fmt: skip
        live = compose("exercise_live", overrides=[f"sequence.path={short_sequence}",
                                                   "max_frames=5", "display=false",
                                                   "report.stills=1"])  # fmt: skip
    run_tracking(OmegaConf.to_container(run, resolve=True), tmp_path / "run")
    run_live(OmegaConf.to_container(live, resolve=True), tmp_path / "live")
    for name in ("poses.npz", "poses_online.npz", "angles.npz", "legs.npz"):
        with np.load(tmp_path / "run" / name) as a, np.load(tmp_path / "live" / name) as b:
            assert sorted(a.files) == sorted(b.files), name
            for k in a.files:
                assert a[k].shape == b[k].shape and a[k].dtype == b[k].dtype, (name, k)
