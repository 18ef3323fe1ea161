"""The legs a leg exercise is counted on (issue 29): the hip's flexion from a detector's points,
MediaPipe's landmarks picked for it, the run's ``legs.npz``, and the analysis on them or, where
the legs are out of the picture, on the arms (said in the session's meta)."""

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from eetorch.angles import LEG_ANGLES, LEG_POINTS, hip_flexion, hip_flexion_image, thigh_ratios
from eetorch.data.legs import LEGS_FILE, read_leg_angles, write_legs
from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS, leg_points


def _body(flex_l: np.ndarray, flex_r: np.ndarray) -> np.ndarray:
    """Points ``(T, 6, 3)`` of an upright trunk (+z up) whose thighs are raised forward (+x) by
    ``flex`` degrees."""
    T = len(flex_l)
    X = np.zeros((T, 6, 3))
    i = {n: k for k, n in enumerate(LEG_POINTS)}
    for s, y, f in (("l", 0.1, flex_l), ("r", -0.1, flex_r)):
        X[:, i[f"{s}_shoulder"]] = [0.0, 1.8 * y, 0.5]
        X[:, i[f"{s}_hip"]] = [0.0, y, 0.0]
        a = np.radians(f)
        X[:, i[f"{s}_knee"]] = np.stack([0.45 * np.sin(a), np.full(T, y), -0.45 * np.cos(a)], 1)
    return X


def test_hip_flexion_is_the_thighs_angle_to_the_trunk_in_any_frame():
    """The angle the thigh was raised by, and the same after any rotation, scale and shift
    (a detector's own frame); NaN where a point it needs was not seen."""
    fl, fr = np.array([0.0, 30.0, 90.0, 120.0]), np.array([10.0, 45.0, 60.0, 5.0])
    X = _body(fl, fr)
    a = hip_flexion(X)
    assert set(a) == set(LEG_ANGLES)
    np.testing.assert_allclose(a["l_hip_flexion"], fl, atol=1e-9)
    np.testing.assert_allclose(a["r_hip_flexion"], fr, atol=1e-9)
    R = Rotation.from_rotvec([0.3, -1.1, 2.0]).as_matrix()
    b = hip_flexion(0.37 * X @ R.T + np.array([4.0, -2.0, 1.0]))
    np.testing.assert_allclose(b["l_hip_flexion"], fl, atol=1e-9)
    seen = np.ones((4, 6), dtype=bool)
    seen[1, LEG_POINTS.index("r_knee")] = False  # the right knee only: the left still reads
    seen[2, LEG_POINTS.index("l_shoulder")] = False  # a shoulder: the trunk axis is gone
    c = hip_flexion(X, seen)
    assert np.isnan(c["r_hip_flexion"][[1, 2]]).all() and np.isnan(c["l_hip_flexion"][2])
    assert c["l_hip_flexion"][1] == pytest.approx(30.0)
    with pytest.raises(ValueError, match=r"\(T, 6, 3\)"):
        hip_flexion(X[:, :5])


def _front_view(X: np.ndarray, yaw_deg: float = 0.0, scale=100.0) -> np.ndarray:
    """Orthographic image ``(T, 6, 2)`` of points ``(T, 6, 3)`` seen from the front (+x
    towards the camera) turned by ``yaw_deg``: image x = the body's left-right, y = down."""
    a = np.radians(yaw_deg)
    right = np.array([-np.sin(a), np.cos(a), 0.0])
    s = np.asarray(scale, dtype=np.float64).reshape(-1, 1, 1)
    return np.stack([s[..., 0] * (X @ right) + 160, -s[..., 0] * X[..., 2] + 120], axis=-1)


def test_hip_flexion_image_reads_the_thigh_from_its_foreshortening():
    """From the image alone: the flexion a thigh was raised by, seen from the front and turned
    30 degrees (the thigh's sideways part then shows too: within the stated bound), while the
    subject comes closer (the scale doubles); with the full length given (a live session's so
    far) the same; NaN where unseen."""
    fl = np.concatenate([np.zeros(5), np.linspace(0, 110, 12), np.zeros(3)])
    fr = np.concatenate([np.zeros(10), np.linspace(0, 60, 10)])
    X = _body(fl, fr)
    a = hip_flexion_image(_front_view(X))
    np.testing.assert_allclose(a["l_hip_flexion"], fl, atol=1e-4)  # arccos near 0: sqrt-sensitive
    np.testing.assert_allclose(a["r_hip_flexion"], fr, atol=1e-4)  # arccos near 0: sqrt-sensitive
    closer = _front_view(X, scale=np.linspace(100, 200, len(fl)))
    b = hip_flexion_image(closer)
    np.testing.assert_allclose(b["l_hip_flexion"], fl, atol=1e-4)  # arccos near 0: sqrt-sensitive
    r = thigh_ratios(_front_view(X))
    c = hip_flexion_image(closer, ratios={k: np.nanmax(v) for k, v in r.items()})
    np.testing.assert_allclose(c["l_hip_flexion"], fl, atol=1e-4)  # arccos near 0: sqrt-sensitive
    turned = hip_flexion_image(_front_view(X, 30.0))["l_hip_flexion"]
    assert np.abs(turned - fl).max() < 1.0  # a forward thigh stays in its plane turned 30
    seen = np.ones((len(fl), 6), dtype=bool)
    seen[3, LEG_POINTS.index("l_knee")] = False
    assert np.isnan(hip_flexion_image(_front_view(X), seen)["l_hip_flexion"][3])


def test_leg_points_pick_mediapipes_landmarks_by_name():
    """Each point is MediaPipe's landmark of that name (left/right, not mirrored); seen is
    visibility at the threshold and finite."""
    T = 3
    W = np.arange(T * 33 * 3, dtype=np.float64).reshape(T, 33, 3)
    vis = np.full((T, 33), 0.9)
    vis[0, MEDIAPIPE_LANDMARKS.index("left_knee")] = 0.49
    W[1, MEDIAPIPE_LANDMARKS.index("right_hip")] = np.nan
    pts, seen = leg_points(W, vis, min_visibility=0.5)
    words = {"l": "left", "r": "right"}
    for k, n in enumerate(LEG_POINTS):
        j = MEDIAPIPE_LANDMARKS.index(f"{words[n[0]]}_{n[2:]}")
        np.testing.assert_array_equal(pts[0, k], W[0, j])
    assert not seen[0, LEG_POINTS.index("l_knee")] and not seen[1, LEG_POINTS.index("r_hip")]
    assert seen.sum() == T * 6 - 2


def test_legs_file_round_trip_and_refusal(tmp_path, caplog):
    X = _body(np.array([0.0, 50.0]), np.array([20.0, 0.0]))
    seen = np.ones((2, 6), dtype=bool)
    write_legs(tmp_path / LEGS_FILE, X, seen)
    with caplog.at_level("WARNING"):
        a = read_leg_angles(tmp_path / LEGS_FILE)
    assert "no 2-D points" in caplog.text  # the 3-D reading is said, not silent
    np.testing.assert_allclose(a["l_hip_flexion"], [0.0, 50.0], atol=1e-4)  # float32 on disk
    assert read_leg_angles(tmp_path / "none.npz") is None
    np.savez(tmp_path / "bad.npz", points=X, seen=seen, point_names=np.array(["a"] * 6))
    with pytest.raises(ValueError, match=r"bad\.npz: point_names"):
        read_leg_angles(tmp_path / "bad.npz")
    with pytest.raises(ValueError, match="seen must be"):
        write_legs(tmp_path / "x.npz", X, seen[:1])
    # with the 2-D points the angles are read from the image (the analyses' default)
    flat = np.zeros_like(X)  # 3-D points that would read 90 deg everywhere: not used
    flat[..., 0] = 1.0
    write_legs(tmp_path / "px.npz", flat, seen, _front_view(X))
    b = read_leg_angles(tmp_path / "px.npz")
    ref = hip_flexion_image(_front_view(X), seen)
    np.testing.assert_allclose(b["l_hip_flexion"], ref["l_hip_flexion"], atol=1e-3)
    with pytest.raises(ValueError, match="pixels must be"):
        write_legs(tmp_path / "y.npz", X, seen, _front_view(X)[:1])


def test_analysis_counts_knee_raises_on_the_legs_else_on_the_arms(caplog):
    """Standard joints whose arms hang still and legs that rise four times: four knee raises on
    the legs; without the legs, the arms are counted (none here) and the session says so."""
    from test_catalogue_captured import FPS, _in_turn, pose

    from eetorch.exercise.analysis import analyse

    legs = _in_turn("hip_flexion", 4, 2.0, 5.0, 70.0)
    T = legs["l_hip_flexion"].size
    J = np.stack([pose()] * T)
    s = analyse(J, FPS, "knee_raise", legs=legs)
    assert s.reps.count == 4 and [r.side for r in s.reps.repetitions] == ["l", "r", "l", "r"]
    assert s.meta["counted_on"] == {"carrier": "hip_flexion", "seen_fraction": 1.0}
    assert s.exercise.carriers() == ("l_hip_flexion", "r_hip_flexion")
    with caplog.at_level("WARNING"):
        s = analyse(J, FPS, "knee_raise")
    assert s.reps.count == 0 and s.meta["counted_on"]["carrier"] == "shoulder_flexion"
    assert "counted on shoulder_flexion instead" in caplog.text
    assert s.exercise.note in s.comparison.messages


@pytest.mark.parametrize("seen", [1.0, 0.3])
def test_live_session_shows_the_legs_count_while_they_are_seen(seen):
    """The live session feeds both counters of a leg exercise and shows the legs' while they
    were seen in at least half the frames so far, the arms' after; the legs' points of each
    frame are kept for the session's end."""
    from types import SimpleNamespace

    from test_catalogue_captured import FPS, _in_turn

    import eetorch.exercise.live as live_mod
    from eetorch.catalogue import counted_on, get_exercise
    from eetorch.exercise.repetitions import ExerciseCounter

    ex = get_exercise("knee_raise")
    s = live_mod.LiveSession.__new__(live_mod.LiveSession)  # the counters' part only
    s.exercise, s.fps, s.keypoints = ex, FPS, object()
    s._counter = ExerciseCounter(ex, FPS)
    s._fallback = ExerciseCounter(counted_on(ex, {})[0], FPS)
    s._leg_points, s._leg_seen, s._leg_pixels, s._legs_in_view = [], [], [], 0
    s._thigh_ratios = {"l": [], "r": []}
    legs = _in_turn("hip_flexion", 4, 2.0, 5.0, 70.0)
    T = legs["l_hip_flexion"].size
    arms = _in_turn("shoulder_flexion", 2, 2.0, -30.0, 90.0)  # two swings only, then still
    arms = {k: np.pad(v, (0, T - v.size), constant_values=-30.0) for k, v in arms.items()}
    X = _body(legs["l_hip_flexion"], legs["r_hip_flexion"])
    W, PX = np.zeros((T, 33, 3)), np.zeros((T, 33, 3))
    for k, n in enumerate(LEG_POINTS):
        words = {"l": "left", "r": "right"}
        W[:, MEDIAPIPE_LANDMARKS.index(f"{words[n[0]]}_{n[2:]}")] = X[:, k]
        PX[:, MEDIAPIPE_LANDMARKS.index(f"{words[n[0]]}_{n[2:]}"), :2] = _front_view(X)[:, k]
    vis = np.ones((T, 33))
    vis[int(seen * T) :] = 0.0  # the legs (and all) leave the picture
    for t in range(T):
        det = SimpleNamespace(
            landmarks_world=W[t : t + 1], visibility=vis[t : t + 1], landmarks_px=PX[t : t + 1]
        )
        angles = {k: v[t] for k, v in arms.items()}
        angles.update(s._legs(det))
        s._count(angles)
    s.flush()
    assert len(s._leg_points) == T and np.stack(s._leg_seen).shape == (T, 6)
    assert np.stack(s._leg_pixels).shape == (T, 6, 2)
    for v in s._thigh_ratios.values():  # kept sorted, its percentile numpy's
        assert v == sorted(v) and len(v) > 0
        for q in (0.0, 37.0, 90.0, 100.0):
            assert live_mod._sorted_percentile(v, q) == pytest.approx(np.percentile(v, q))
    assert np.isnan(live_mod._sorted_percentile([], 90.0))
    if seen == 1.0:
        assert s.counter is s._counter and s.counter.count == 4
    else:
        assert s.counter is s._fallback and s.counter.count == 2


def _standard_joints(X: np.ndarray) -> np.ndarray:
    """Standard joints ``(T, 10, 3)`` of :func:`_body`'s trunk (the pelvis between its hips,
    its shoulders; arms hanging)."""
    from eetorch.joints import STANDARD_JOINTS

    i = {n: k for k, n in enumerate(LEG_POINTS)}
    J = np.zeros((len(X), len(STANDARD_JOINTS), 3))
    j = {n: k for k, n in enumerate(STANDARD_JOINTS)}
    J[:, j["pelvis"]] = 0.5 * (X[:, i["l_hip"]] + X[:, i["r_hip"]])
    J[:, j["thorax"]] = [0.0, 0.0, 0.3]
    J[:, j["neck"]] = [0.0, 0.0, 0.5]
    J[:, j["head"]] = [0.0, 0.0, 0.7]
    for s in "lr":
        J[:, j[f"{s}_shoulder"]] = X[:, i[f"{s}_shoulder"]]
        J[:, j[f"{s}_elbow"]] = X[:, i[f"{s}_shoulder"]] - [0.0, 0.0, 0.3]
        J[:, j[f"{s}_wrist"]] = X[:, i[f"{s}_shoulder"]] - [0.0, 0.0, 0.55]
    return J


def _camera_above(pitch_deg: float = 15.0, dist=None):
    """A camera 3 m in front of :func:`_body` (facing +x) and 0.8 m above its hips, pitched
    down by ``pitch_deg``: a webcam at standing height looking at a person."""
    from eetorch.camera import Camera

    p = np.radians(pitch_deg)
    z = np.array([-np.cos(p), 0.0, -np.sin(p)])
    up = np.array([0.0, 0.0, 1.0])
    y = -(up - up.dot(z) * z)
    y /= np.linalg.norm(y)
    R = np.stack([np.cross(y, z), y, z])
    t = -R @ np.array([3.0, 0.0, 0.8])
    K = np.array([[337.0, 0.0, 159.5], [0.0, 337.0, 119.5], [0.0, 0.0, 1.0]])
    return Camera.from_arrays(K, R, t, dist, dtype=torch.float64)


def test_hip_flexion_rays_read_the_thigh_where_a_camera_above_sees_it():
    """A thigh raised 0-110 degrees towards a camera 0.8 m above the hips and pitched down 15
    degrees, in perspective: on the knee's ray at the thigh's length the flexion is read within
    0.1 degree (the length given; the session's own, from its frames across the view, within 1
    above 50 degrees and 8 where the ray grazes the thigh's sphere),
    with the detector's 3-D only choosing the ray's point, even a depth halved
    where the two points are far apart;
    the image reading takes the level thigh for a lower one (its peak over 10 degrees short)."""
    from eetorch.angles import hip_flexion_rays
    from eetorch.camera import camera_arrays, detection_rays, project_points

    fl = np.concatenate([np.zeros(6), np.linspace(0, 110, 23), np.linspace(110, 0, 12)])
    fr = np.concatenate([np.linspace(0, 40, 20), np.full(21, 5.0)])
    X = _body(fl, fr)
    cam = _camera_above()
    _, R, t, _ = camera_arrays(cam)
    px = project_points(cam, X)
    rays = detection_rays(cam, px)
    Jc = _standard_joints(X) @ R.T + t
    a = hip_flexion_rays(rays, Jc, X, lengths={"l": 0.45, "r": 0.45})
    np.testing.assert_allclose(a["l_hip_flexion"], fl, atol=0.1)
    np.testing.assert_allclose(a["r_hip_flexion"], fr, atol=0.1)
    b = hip_flexion_rays(rays, Jc, X)["l_hip_flexion"]  # the thigh's length from the session
    assert np.abs(b - fl)[fl >= 50].max() < 1.0  # a few per cent short: off near the tangent
    assert np.abs(b - fl).max() < 8.0
    squashed = X * [0.5, 1.0, 1.0]  # the detector's depth (along +x, towards the camera) poor
    c = hip_flexion_rays(rays, Jc, squashed, lengths={"l": 0.45, "r": 0.45})["l_hip_flexion"]
    clear = (fl >= 50) | (fl == 0)  # the ray's two points far apart (standing, raised high)
    np.testing.assert_allclose(c[clear], fl[clear], atol=0.1)
    image = hip_flexion_image(px)["l_hip_flexion"]
    assert fl.max() - np.nanmax(image) > 10.0  # what the rays mend
    seen = np.ones((len(fl), 6), dtype=bool)
    seen[7, LEG_POINTS.index("l_knee")] = False
    d = hip_flexion_rays(rays, Jc, X, seen, lengths={"l": 0.45, "r": 0.45})
    assert np.isnan(d["l_hip_flexion"][7]) and np.isfinite(d["r_hip_flexion"][7])
    with pytest.raises(ValueError, match="joints_camera"):
        hip_flexion_rays(rays, Jc[:3], X)


def test_legs_file_keeps_its_camera_and_reads_on_its_rays(tmp_path):
    """A run's legs with its camera (a lens with distortion) and its tracked joints: read on the
    rays, as :func:`hip_flexion_rays` reads the undistorted rays; without the joints, from the
    image; a camera without 2-D, or joints of other frames, refused naming the file."""
    from eetorch.angles import hip_flexion_rays
    from eetorch.camera import camera_arrays, project_points
    from eetorch.data.legs import leg_angles

    fl = np.concatenate([np.zeros(4), np.linspace(0, 100, 12)])
    X = _body(fl, np.zeros_like(fl))
    cam = _camera_above(10.0, dist=[0.1, -0.05, 0.001, 0.002, 0.0])
    _, R, t, _ = camera_arrays(cam)
    px = project_points(cam, X)
    J = _standard_joints(X)
    seen = np.ones((len(fl), 6), dtype=bool)
    write_legs(tmp_path / LEGS_FILE, X, seen, px, camera=cam)
    a = read_leg_angles(tmp_path / LEGS_FILE, J)
    undist = (X @ R.T + t)[..., :2] / (X @ R.T + t)[..., 2:]  # the true rays
    ref = hip_flexion_rays(undist, J @ R.T + t, X, seen)
    np.testing.assert_allclose(a["l_hip_flexion"], ref["l_hip_flexion"], atol=0.05)
    assert np.abs(a["l_hip_flexion"] - fl)[fl >= 60].max() < 1.0  # the length is estimated
    np.testing.assert_allclose(
        leg_angles(X, seen, px, cam, J)["l_hip_flexion"], a["l_hip_flexion"], atol=1e-3
    )
    b = read_leg_angles(tmp_path / LEGS_FILE)  # no joints: the image's reading
    np.testing.assert_allclose(b["l_hip_flexion"], hip_flexion_image(px, seen)["l_hip_flexion"],
                               atol=1e-3)  # fmt: skip
    with pytest.raises(ValueError, match="pixels"):
        write_legs(tmp_path / "x.npz", X, seen, camera=cam)
    with pytest.raises(ValueError, match=f"{LEGS_FILE}: pixels has 16 frames"):
        read_leg_angles(tmp_path / LEGS_FILE, J[:5])
