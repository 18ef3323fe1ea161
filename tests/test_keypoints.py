"""Tests of MediaPipe keypoints (eetorch.detect.mediapipe): mapping, cache, energy, placement, detection."""

from __future__ import annotations

import math
import os
import shutil

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from eetorch.data import load_sequence
from eetorch.detect.mediapipe import (
    JOINT_RELIABILITY,
    MEDIAPIPE_LANDMARKS,
    Keypoints,
    landmarks_to_standard,
    world_from_mediapipe,
)
from eetorch.detect.sequence import detect_keypoints, sequence_keypoints
from eetorch.energy.robust import ROBUST_LOSSES, keypoint_energy
from eetorch.joints import STANDARD_JOINTS
from eetorch.metrics import project_points
from eetorch.synth.default import default_sequence

# --------------------------------------------------------------------------------------
# Landmark mapping
# --------------------------------------------------------------------------------------


def test_landmark_names_match_mediapipe():
    from mediapipe.python.solutions.pose import PoseLandmark

    assert [p.name.lower() for p in PoseLandmark] == list(MEDIAPIPE_LANDMARKS)
    assert [int(p) for p in PoseLandmark] == list(range(33))


def test_mapping_by_hand():
    rng = np.random.default_rng(0)
    P = rng.normal(size=(4, 33, 3))
    vis = rng.uniform(0.2, 1.0, size=(4, 33))
    P[3, MEDIAPIPE_LANDMARKS.index("left_ear")] = np.nan  # head and neck unknown there
    out, conf = landmarks_to_standard(P, vis)
    assert out.shape == (4, 10, 3) and conf.shape == (4, 10)

    def lm(name):
        return P[:, MEDIAPIPE_LANDMARKS.index(name)]

    def v(name):
        return vis[:, MEDIAPIPE_LANDMARKS.index(name)]

    mid_sh = 0.5 * (lm("left_shoulder") + lm("right_shoulder"))
    mid_ear = 0.5 * (lm("left_ear") + lm("right_ear"))
    expected = {
        "pelvis": 0.5 * (lm("left_hip") + lm("right_hip")),
        "thorax": mid_sh,
        "neck": 0.5 * (mid_sh + mid_ear),
        "head": mid_ear,
        "l_shoulder": lm("left_shoulder"),
        "r_shoulder": lm("right_shoulder"),
        "l_elbow": lm("left_elbow"),
        "r_elbow": lm("right_elbow"),
        "l_wrist": lm("left_wrist"),
        "r_wrist": lm("right_wrist"),
    }
    used = {
        "pelvis": ["left_hip", "right_hip"],
        "thorax": ["left_shoulder", "right_shoulder"],
        "neck": ["left_shoulder", "right_shoulder", "left_ear", "right_ear"],
        "head": ["left_ear", "right_ear"],
    }
    for j, name in enumerate(STANDARD_JOINTS):
        np.testing.assert_allclose(out[:, j], expected[name], atol=1e-12)
        names = used.get(name, [name.replace("l_", "left_").replace("r_", "right_")])
        c = JOINT_RELIABILITY[name] * np.min([v(n) for n in names], axis=0)
        if name in ("neck", "head"):
            c[3] = 0.0  # NaN position -> no confidence
        np.testing.assert_allclose(conf[:, j], c, atol=1e-12)
    # the approximations are trusted less than the direct landmarks
    assert JOINT_RELIABILITY["neck"] < JOINT_RELIABILITY["head"] < 1.0
    assert all(JOINT_RELIABILITY[n] == 1.0 for n in STANDARD_JOINTS[4:])


def test_module_top_imports_are_light():
    """mediapipe and cv2 are imported inside the functions that need them, never at the top."""
    import ast

    import eetorch.detect.mediapipe as kpmod

    tree = ast.parse(open(kpmod.__file__).read())
    top = set()
    for node in tree.body:
        if isinstance(node, ast.Import):
            top.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            top.add((node.module or "").split(".")[0])
    assert "numpy" in top and not top & {"mediapipe", "cv2", "scipy", "matplotlib"}


# --------------------------------------------------------------------------------------
# Detection on a rendered frame, and the cache
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def default_seq():
    return load_sequence(default_sequence())


def test_detection_on_rendered_frames(default_seq):
    T = 4
    kp = detect_keypoints(default_seq.frames[i] for i in range(T))
    assert len(kp) == T and kp.image_size == (320, 240)
    assert kp.detected.all()
    assert kp.landmarks_px.shape == (T, 33, 3) and kp.landmarks_world.shape == (T, 33, 3)
    gt = project_points(default_seq.camera, default_seq.gt_joints[:T])  # (T, 10, 2)
    for name in ("l_wrist", "r_wrist"):
        j = STANDARD_JOINTS.index(name)
        err = np.linalg.norm(kp.uv[:, j] - gt[:, j], axis=-1)
        assert np.all(err < 15.0), (name, err)
        assert np.all(kp.confidence[:, j] > 0.5)
    # world landmarks are metric: shoulder width of an adult
    sw = np.linalg.norm(kp.landmarks_world[:, 11] - kp.landmarks_world[:, 12], axis=-1)
    assert np.all((sw > 0.2) & (sw < 0.6))
    # a blank frame has nobody: NaN and zero confidence
    blank = detect_keypoints([np.zeros((240, 320, 3), np.uint8)])
    assert not blank.detected[0] and np.isnan(blank.uv).all() and (blank.confidence == 0).all()


def test_detection_rejects_bad_frames():
    with pytest.raises(ValueError, match="uint8"):
        detect_keypoints([np.zeros((24, 32, 3), np.float32)])
    with pytest.raises(ValueError, match="frame 1"):
        detect_keypoints([np.zeros((24, 32, 3), np.uint8), np.zeros((20, 32, 3), np.uint8)])
    with pytest.raises(ValueError, match="model_complexity"):
        detect_keypoints([np.zeros((24, 32, 3), np.uint8)], model_complexity=3)


def test_cache_detects_once_per_setting(default_seq, tmp_path, monkeypatch):
    seq_dir = tmp_path / "seq"
    shutil.copytree(default_seq.path, seq_dir)
    cache = tmp_path / "cache"
    calls = []

    def counting(frames, **kw):
        calls.append(kw)
        return detect_keypoints(frames, **kw)

    a = sequence_keypoints(seq_dir, num_frames=3, cache_dir=cache, detect=counting)
    b = sequence_keypoints(seq_dir, num_frames=3, cache_dir=cache, detect=counting)
    assert len(calls) == 1
    sequence_keypoints(seq_dir, num_frames=3, cache_dir=cache, detect=counting, model_complexity=1)
    assert len(calls) == 1  # the default named: the same detection
    np.testing.assert_array_equal(a.uv, b.uv)
    np.testing.assert_array_equal(a.landmarks_world, b.landmarks_world)
    assert a.settings == b.settings and a.image_size == b.image_size
    assert b.seconds_per_frame == a.seconds_per_frame  # the detection's time is kept
    assert len(list(cache.glob("*.npz"))) == 1 and not list(cache.glob(".*"))
    monkeypatch.chdir(tmp_path)  # a relative path names the same sequence: a hit
    sequence_keypoints("seq", num_frames=3, cache_dir=cache, detect=counting)
    assert len(calls) == 1

    sequence_keypoints(
        seq_dir, num_frames=3, cache_dir=cache, detect=counting, min_detection_confidence=0.6
    )
    assert len(calls) == 2 and calls[-1] == {"min_detection_confidence": 0.6}
    sequence_keypoints(seq_dir, num_frames=2, cache_dir=cache, detect=counting)
    assert len(calls) == 3
    frame = seq_dir / "frames" / "000001.png"
    st = frame.stat()
    os.utime(frame, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # an edited frame
    sequence_keypoints(seq_dir, num_frames=3, cache_dir=cache, detect=counting)
    assert len(calls) == 4
    sequence_keypoints(seq_dir, num_frames=3, cache_dir=cache, detect=counting)
    assert len(calls) == 4
    # a corrupt cache file is replaced, not trusted
    for f in cache.glob("*.npz"):
        f.write_bytes(b"not a npz")
    c = sequence_keypoints(seq_dir, num_frames=2, cache_dir=cache, detect=counting)
    assert len(calls) == 5 and isinstance(c, Keypoints) and len(c) == 2


# --------------------------------------------------------------------------------------
# keypoint_energy
# --------------------------------------------------------------------------------------


def _rho_numpy(name: str, s: float) -> float:
    if name == "l2":
        return s
    if name == "huber":
        return s if s <= 1.0 else 2.0 * math.sqrt(s) - 1.0
    if name == "cauchy":
        return math.log(1.0 + s)
    if name == "geman_mcclure":
        return s / (1.0 + s)
    raise KeyError(name)


def _energy_loop(uv_model, uv_det, conf, sigma, robust, normalize=False):
    P, J, _ = uv_model.shape
    sig = np.broadcast_to(np.asarray(sigma, float), (J,))
    out = np.zeros(P)
    for p in range(P):
        e = wsum = 0.0
        for j in range(J):
            if not np.all(np.isfinite(uv_det[j])) or not conf[j] > 0:
                continue
            s = ((uv_model[p, j] - uv_det[j]) ** 2).sum() / sig[j] ** 2
            e += conf[j] * _rho_numpy(robust, s)
            wsum += conf[j]
        out[p] = e / wsum if normalize and wsum > 0 else (0.0 if normalize else e)
    return out


def _energy_data(seed: int, P: int = 6, J: int = 10):
    rng = np.random.default_rng(seed)
    det = rng.uniform(0, 320, size=(J, 2))
    model = det + rng.normal(scale=6.0, size=(P, J, 2))
    conf = rng.uniform(0.2, 1.0, size=J)
    det[2] = np.nan  # unknown detection
    conf[5] = 0.0  # zero confidence
    conf[7] = np.nan  # unusable confidence
    return model, det, conf


@pytest.mark.parametrize("robust", sorted(ROBUST_LOSSES))
@pytest.mark.parametrize("normalize", [False, True])
def test_energy_matches_loop(robust, normalize, dtype, device):
    model, det, conf = _energy_data(1)
    sigma = np.linspace(3.0, 8.0, 10)
    e = keypoint_energy(
        torch.tensor(model, dtype=dtype, device=device),
        det,
        torch.tensor(conf),
        torch.tensor(sigma),
        robust=robust,
        normalize=normalize,
    )
    assert e.shape == (6,) and e.dtype == dtype and e.device.type == device.type
    ref = _energy_loop(model, det, conf, sigma, robust, normalize)
    tol = 1e-10 if dtype == torch.float64 else 1e-4
    np.testing.assert_allclose(e.cpu().double().numpy(), ref, rtol=tol, atol=tol)


@pytest.mark.parametrize("robust", sorted(ROBUST_LOSSES))
def test_energy_gradient_finite_differences(robust):
    model, det, conf = _energy_data(2, P=3)
    x = torch.tensor(model, dtype=torch.float64, requires_grad=True)
    d = torch.tensor(det)
    c = torch.tensor(conf)
    # keep residuals away from Huber's kink at |r| = sigma, where the second derivative jumps
    s = np.nansum((model - det) ** 2, -1) / 25.0
    assert np.all(np.abs(s[:, np.isfinite(s).all(0)] - 1.0) > 1e-3)
    assert torch.autograd.gradcheck(
        lambda u: keypoint_energy(u, d, c, 5.0, robust=robust), (x,), eps=1e-6, atol=1e-7
    )
    (g,) = torch.autograd.grad(keypoint_energy(x, d, c, 5.0, robust=robust).sum(), x)
    assert torch.isfinite(g).all()
    for j in (2, 5, 7):  # ignored joints: no gradient at all
        assert torch.equal(g[:, j], torch.zeros_like(g[:, j]))


def test_energy_batch_equals_loop_and_ignores_unknown_joints():
    model, det, conf = _energy_data(3, P=5)
    x = torch.tensor(model)
    e = keypoint_energy(x, det, conf, 4.0)
    per = torch.stack([keypoint_energy(x[p], det, conf, 4.0) for p in range(5)])
    torch.testing.assert_close(e, per, rtol=1e-12, atol=1e-12)
    # whatever the model says at ignored joints does not matter
    x2 = x.clone()
    x2[:, [2, 5, 7]] += 1000.0
    torch.testing.assert_close(keypoint_energy(x2, det, conf, 4.0), e, rtol=0, atol=0)
    # per-particle detections (P, J, 2) broadcast like (J, 2)
    det_p = np.broadcast_to(det, (5, 10, 2))
    torch.testing.assert_close(keypoint_energy(x, det_p, conf, 4.0), e)
    # nothing detected -> 0 energy, normalised or not
    nothing = np.full((10, 2), np.nan)
    assert torch.equal(keypoint_energy(x, nothing, conf, 4.0), torch.zeros(5, dtype=x.dtype))
    assert torch.equal(
        keypoint_energy(x, nothing, conf, 4.0, normalize=True), torch.zeros(5, dtype=x.dtype)
    )


def test_energy_scale_is_gaussian_near_the_detections():
    """With l2 and unit confidence, E = -2 log N(det; model, sigma^2 I) + 2J (2 log sigma + log 2 pi)."""
    rng = np.random.default_rng(4)
    det = torch.tensor(rng.uniform(0, 300, size=(10, 2)))
    model = det + torch.tensor(rng.normal(scale=3.0, size=(7, 10, 2)))
    sigma = 3.5
    e = keypoint_energy(model, det, torch.ones(10, dtype=det.dtype), sigma, robust="l2")
    logp = torch.distributions.Normal(model, sigma).log_prob(det).sum((-1, -2))
    const = 20 * (2 * math.log(sigma) + math.log(2 * math.pi))
    torch.testing.assert_close(e, -2 * logp - const)
    # every robust loss agrees with l2 for residuals far below sigma
    small = det + 1e-3 * (model - det)
    ref = keypoint_energy(small, det, torch.ones(10, dtype=det.dtype), sigma, robust="l2")
    for name in ROBUST_LOSSES:
        got = keypoint_energy(small, det, torch.ones(10, dtype=det.dtype), sigma, robust=name)
        torch.testing.assert_close(got, ref, rtol=1e-4, atol=0)


def test_energy_rejects_bad_inputs():
    x = torch.zeros(3, 10, 2)
    with pytest.raises(ValueError, match="robust"):
        keypoint_energy(x, torch.zeros(10, 2), torch.ones(10), robust="tukey")
    with pytest.raises(ValueError, match="uv_det"):
        keypoint_energy(x, torch.zeros(9, 2), torch.ones(10))
    with pytest.raises(ValueError, match="confidence"):
        keypoint_energy(x, torch.zeros(10, 2), torch.ones(9))
    with pytest.raises(ValueError, match="sigma_px"):
        keypoint_energy(x, torch.zeros(10, 2), torch.ones(10), 0.0)
    with pytest.raises(ValueError, match="uv_model"):
        keypoint_energy(torch.zeros(3, 10, 3), torch.zeros(10, 2), torch.ones(10))


# --------------------------------------------------------------------------------------
# World placement
# --------------------------------------------------------------------------------------


def _camera(dist: bool) -> dict:
    return {
        "K": np.array([[291.4, 0.0, 159.5], [0.0, 289.0, 119.5], [0.0, 0.0, 1.0]]),
        "R": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
        "t": np.array([0.05, 1.1, 3.2]),
        "dist": np.array([0.04, -0.01, 0.001, -0.002, 0.0]) if dist else np.zeros(5),
    }


def _constructed(method: str, dist: bool, T: int = 4, seed: int = 0, s_true=1.13):
    """Landmarks of a person ~3 m in front of the camera and their MediaPipe-like view."""
    rng = np.random.default_rng(seed)
    cam = _camera(dist)
    base = rng.uniform([-0.3, -0.15, 0.0], [0.3, 0.15, 1.7], size=(33, 3))  # world, z up
    # the same body (constant bone lengths) turning and moving a little from frame to frame
    turn = Rotation.from_rotvec(rng.normal(scale=0.2, size=(T, 3))).as_matrix()
    X = np.einsum("fij,lj->fli", turn, base) + rng.normal(scale=0.1, size=(T, 1, 3))
    xc = X @ cam["R"].T + cam["t"]
    # MediaPipe's metric size is off by this factor (one, or one per frame)
    s_true = np.broadcast_to(np.asarray(s_true, dtype=float), (T,))
    if method == "pnp":
        Rq = Rotation.from_rotvec(rng.normal(scale=0.3, size=(T, 3))).as_matrix()
    else:
        Rq = np.broadcast_to(np.eye(3), (T, 3, 3))
    tq = rng.normal(scale=0.2, size=(T, 3)) + np.array([0.0, 0.0, 2.5])
    # x_c = s (Rq X_mp + tq)  <=>  X_mp = Rq^T (x_c / s - tq)
    X_mp = np.einsum("fji,flj->fli", Rq, xc / s_true[:, None, None] - tq[:, None, :])
    uv = project_points(cam, X)
    return cam, X, X_mp, uv, Rq, tq, s_true


@pytest.mark.parametrize("method", ["pnp", "translation"])
@pytest.mark.parametrize("dist", [False, True])
def test_world_placement_recovers_known_pose(method, dist):
    cam, X, X_mp, uv, Rq, tq, s_true = _constructed(method, dist)
    init, _ = landmarks_to_standard(X[0])
    pl = world_from_mediapipe(X_mp, uv, None, cam, init, method=method)
    assert pl.placed.all()
    np.testing.assert_allclose(pl.scale, s_true, atol=1e-6)
    np.testing.assert_allclose(pl.R, Rq, atol=1e-6)
    np.testing.assert_allclose(pl.t, tq, atol=1e-6)
    np.testing.assert_allclose(pl.landmarks3d, X, atol=1e-6)
    joints, _ = landmarks_to_standard(X)
    np.testing.assert_allclose(pl.joints3d, joints, atol=1e-6)
    assert np.all(pl.reprojection_px < 1e-5)


def test_hip_directions_are_the_world_hip_line():
    """MediaPipe's camera-aligned world landmarks (the translation-only model): their hip line
    rotated into the world is the true one; the confidence is the lower hip's visibility."""
    from eetorch.detect.mediapipe import MEDIAPIPE_LANDMARKS, hip_directions

    cam, X, X_mp, uv, Rq, tq, s_true = _constructed("translation", False)
    il, ir = MEDIAPIPE_LANDMARKS.index("left_hip"), MEDIAPIPE_LANDMARKS.index("right_hip")
    vis = np.full((len(X), 33), 0.9)
    vis[1, ir] = 0.3
    X_mp = X_mp.copy()
    X_mp[2, il] = np.nan
    u, c = hip_directions(X_mp, vis, cam)
    ref = X[:, il] - X[:, ir]
    ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    np.testing.assert_allclose(u[[0, 1, 3]], ref[[0, 1, 3]], atol=1e-9)
    assert np.isnan(u[2]).all() and c[2] == 0.0
    np.testing.assert_allclose(c[[0, 1, 3]], [0.9, 0.3, 0.9])


def test_world_placement_low_visibility_and_missing_frames():
    cam, X, X_mp, uv, Rq, tq, s_true = _constructed("pnp", False, T=4, seed=1)
    vis = np.ones((4, 33))
    uv = uv.copy()
    uv[:, :5] += 40.0  # wrong landmarks, marked invisible: not used
    vis[:, :5] = 0.1
    X_mp = X_mp.copy()
    X_mp[2] = np.nan  # no person in frame 2
    uv[2] = np.nan
    init, _ = landmarks_to_standard(X[0])
    pl = world_from_mediapipe(X_mp, uv, vis, cam, init, method="pnp")
    np.testing.assert_array_equal(pl.placed, [True, True, False, True])
    np.testing.assert_allclose(pl.landmarks3d[[0, 1, 3]], X[[0, 1, 3]], atol=1e-6)
    np.testing.assert_array_equal(pl.landmarks3d[2], pl.landmarks3d[1])  # held
    assert np.isnan(pl.reprojection_px[2])
    nan = world_from_mediapipe(X_mp, uv, vis, cam, init, method="pnp", fill=None)
    assert np.isnan(nan.joints3d[2]).all() and np.isfinite(nan.joints3d[[0, 1, 3]]).all()


@pytest.mark.parametrize("method", ["pnp", "translation"])
def test_world_placement_from_shared_fits_is_the_same(method):
    """One rigid fit (``rigid_fits``) placed at every scale gives, bit for bit, what each
    placement fits itself (a stream's frame is placed at two scales); without the
    reprojection only ``reprojection_px`` differs (NaN)."""
    from eetorch.camera import camera_arrays
    from eetorch.detect.mediapipe import rigid_fits

    cam, X, X_mp, uv, Rq, tq, s_true = _constructed(method, True, T=4, seed=3)
    init, _ = landmarks_to_standard(X[0])
    vis = np.full((4, 33), 0.9)
    vis[:, :4] = 0.2
    fits = rigid_fits(X_mp, uv, vis, cam, method=method)
    kept = rigid_fits(X_mp, uv, vis, cam, method=method, arrays=camera_arrays(cam))
    np.testing.assert_array_equal(fits.R, kept.R)
    for scale in ("frame0", "bones", 1.07):
        ref = world_from_mediapipe(X_mp, uv, vis, cam, init, method=method, scale=scale)
        got = world_from_mediapipe(X_mp, uv, vis, cam, init, method=method, scale=scale,
                                   fits=fits, reprojection=False)  # fmt: skip
        for name in ("joints3d", "landmarks3d", "scale", "R", "t", "placed"):
            np.testing.assert_array_equal(getattr(got, name), getattr(ref, name), err_msg=name)
        assert np.isnan(got.reprojection_px).all() and np.isfinite(ref.reprojection_px).all()
    np.testing.assert_array_equal(fits.placed, np.ones(4, bool))  # not changed by the uses
    with pytest.raises(ValueError, match="shapes"):
        rigid_fits(X_mp[:, :10], uv[:, :10], None, cam)


@pytest.mark.parametrize("method", ["pnp", "translation"])
def test_world_placement_bone_scale_follows_size_changes(method):
    """MediaPipe's size drifting per frame: "bones" recovers it, "frame0" turns it into depth."""
    s_true = np.array([1.13, 1.05, 0.92, 1.2])
    cam, X, X_mp, uv, Rq, tq, _ = _constructed(method, True, T=4, seed=2, s_true=s_true)
    init, _ = landmarks_to_standard(X[0])  # the subject's bones: those of the true pose
    pl = world_from_mediapipe(X_mp, uv, None, cam, init, method=method, scale="bones")
    np.testing.assert_allclose(pl.scale, s_true, atol=1e-6)
    np.testing.assert_allclose(pl.landmarks3d, X, atol=1e-6)
    f0 = world_from_mediapipe(X_mp, uv, None, cam, init, method=method, scale="frame0")
    np.testing.assert_allclose(f0.scale, np.full(4, s_true[0]), atol=1e-6)
    np.testing.assert_allclose(f0.landmarks3d[0], X[0], atol=1e-6)
    err = np.linalg.norm(f0.landmarks3d - X, axis=-1).mean(-1)
    assert np.all(err[1:] > 0.05)  # 5 cm and more off where the size changed
    # still on the rays of the detections: the 2-D fit is exact either way
    assert np.all(f0.reprojection_px < 1e-5)
    # a stream places its later frames one at a time at frame 0's factor: the same placement
    for f in range(1, 4):
        one = world_from_mediapipe(X_mp[f : f + 1], uv[f : f + 1], None, cam, init,
                                   method=method, scale=float(f0.scale[0]))  # fmt: skip
        np.testing.assert_array_equal(one.landmarks3d[0], f0.landmarks3d[f])
    with pytest.raises(ValueError, match="positive"):
        world_from_mediapipe(X_mp, uv, None, cam, init, scale=-1.0)


def test_energy_lr_symmetric():
    model, det, conf = _energy_data(5, P=4)
    from eetorch.energy.robust import _LR_SWAP

    sw = list(_LR_SWAP)
    x = torch.tensor(model)
    plain = keypoint_energy(x, det, conf, 4.0)
    mirrored = keypoint_energy(x, det[sw], conf[sw], 4.0)
    sym = keypoint_energy(x, det[sw], conf[sw], 4.0, lr_symmetric=True)
    torch.testing.assert_close(sym, torch.minimum(plain, mirrored))
    torch.testing.assert_close(sym, plain)  # the model is near the unswapped detections
    assert torch.all(mirrored > plain)
    with pytest.raises(ValueError, match="standard joints"):
        keypoint_energy(x[:, :9], det[:9], conf[:9], lr_symmetric=True)
