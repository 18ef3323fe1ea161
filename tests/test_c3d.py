"""Tests of the C3D marker reader and its joint centres (eetorch.data.c3d).

References: a synthetic marker set written through ezc3d, whose shoulder centres, wrists and
hip centres are placed here by construction (the hip centres worked out by hand from Bell et
al.'s fractions on a square pelvis); on HDM05's arm scene the motions its README describes
(T-pose at the start, both hands above the head at 41.5-46 s).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from system import SHARED_BVH, shared_file

from eetorch.data.c3d import (
    HDM05_MARKERS,
    C3DFormatError,
    marker_standard_joints,
    read_c3d_joints,
    read_markers,
    sphere_centre_in_frame,
)
from eetorch.data.sequence import STANDARD_JOINTS

ezc3d = pytest.importorskip("ezc3d")

HDM05 = SHARED_BVH.parent / "exercises" / "HDM_bd_05-01_01_120.c3d"
J = STANDARD_JOINTS.index


def _body(T=240, seed=0):
    """Markers (name -> (T, 3) metres) of a subject facing +y, its left towards -x (a
    right-handed world: forward x left = up), and the joint centres they were placed about."""
    rng = np.random.default_rng(seed)
    t = np.arange(T) / 120.0
    # trunk: standing at the origin, turning slowly about z, swaying a little
    yaw = 0.3 * np.sin(2 * np.pi * 0.2 * t)
    Rt = Rotation.from_euler("z", yaw[:, None]).as_matrix()  # trunk -> world
    pos = np.stack([0.02 * np.sin(t), 0.01 * t, np.zeros(T)], axis=1)

    def trunk(p):  # a point of the trunk (-x: subject's left, y: forward, z: up) -> world
        return pos + Rt @ np.asarray(p, dtype=float)

    M = {
        "CLAV": trunk([0, 0.08, 1.45]),
        "C7": trunk([0, -0.08, 1.50]),
        "STRN": trunk([0, 0.10, 1.30]),
        "T10": trunk([0, -0.11, 1.25]),
        "LFHD": trunk([-0.07, 0.08, 1.68]),
        "RFHD": trunk([0.07, 0.08, 1.68]),
        "LBHD": trunk([-0.07, -0.08, 1.66]),
        "RBHD": trunk([0.07, -0.08, 1.66]),
        # square pelvis: ASIS 0.24 apart at z 1.0, PSIS 0.15 behind
        "LFWT": trunk([-0.12, 0.05, 1.0]),
        "RFWT": trunk([0.12, 0.05, 1.0]),
        "LBWT": trunk([-0.05, -0.10, 1.0]),
        "RBWT": trunk([0.05, -0.10, 1.0]),
    }
    truth = {}
    for s, sign in (("L", -1.0), ("R", 1.0)):
        gh = [sign * 0.17, 0.0, 1.42]
        M[f"{s}SHO"] = trunk([sign * 0.18, 0.0, 1.47])
        # the arm turns about the shoulder centre by a random smooth rotation
        rv = np.stack(
            [0.8 * np.sin(2 * np.pi * f * t + ph) for f, ph in ((0.5, 0), (0.7, 1), (0.3, 2))], 1
        )
        Ra = Rt @ Rotation.from_rotvec(rv).as_matrix()
        centre = trunk(gh)
        arm = lambda v: centre + Ra @ np.asarray(v, dtype=float)  # noqa: E731
        M[f"{s}UPA"] = arm([sign * 0.04, 0.0, -0.14])
        M[f"{s}ELB"] = arm([sign * 0.03, 0.0, -0.29])
        M[f"{s}WRA"] = arm([sign * 0.02, 0.03, -0.55])
        M[f"{s}WRB"] = arm([sign * 0.02, -0.03, -0.55])
        truth[f"{s.lower()}_shoulder"] = centre
        truth[f"{s.lower()}_wrist"] = arm([sign * 0.02, 0.0, -0.55])
    # hip centres by hand: IAD 0.24; mid-ASIS (0, 0.05, 1.0); pelvis forward +y (from the
    # PSIS midpoint (0, -0.1, 1) to it), up +z: base = (0, 0.05 - 0.19 * 0.24, 1 - 0.30 * 0.24)
    truth["pelvis"] = trunk([0.0, 0.05 - 0.0456, 1.0 - 0.072])
    truth["l_hip"] = trunk([-0.36 * 0.24, 0.05 - 0.0456, 0.928])
    truth["thorax"] = trunk([0.0, 0.0, 1.475])
    truth["head"] = trunk([0.0, 0.0, 1.67])
    return M, truth, rng


def _write(path, M, rate=120.0, units="mm", prefix="Bastian:", extra=True):
    names = list(M)
    scale = {"mm": 1000.0, "m": 1.0}[units]
    T = len(next(iter(M.values())))
    labels = [f"{prefix}{n}" for n in names]
    arrays = [M[n] for n in names]
    if extra:  # an unlabelled copy, as HDM05's files carry
        labels = ["*0", *labels]
        arrays = [M["CLAV"], *arrays]
    pts = np.ones((4, len(labels), T))
    pts[:3] = np.stack(arrays, axis=1).transpose(2, 1, 0) * scale
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = np.array([rate])
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c["parameters"]["POINT"]["UNITS"]["value"] = [units]
    c["data"]["points"] = pts
    c.write(str(path))
    return path


def test_read_markers_labels_units(tmp_path):
    M, _, _ = _body(T=20)
    mk = read_markers(_write(tmp_path / "a.c3d", M))
    assert mk.labels == tuple(M) and mk.rate == 120.0 and mk.num_frames == 20
    np.testing.assert_allclose(mk.marker("CLAV"), M["CLAV"], atol=1e-6)  # mm -> m (float32)
    mk_m = read_markers(_write(tmp_path / "b.c3d", M, units="m", prefix="", extra=False))
    np.testing.assert_allclose(mk_m.marker("LELB"), M["LELB"], atol=1e-6)


def test_sphere_fit_exact():
    rng = np.random.default_rng(4)
    T = 100
    R = Rotation.random(T, random_state=5).as_matrix()
    o = rng.normal(size=(T, 3))
    c = np.array([0.1, -0.2, 0.3])
    arm = Rotation.random(T, random_state=6).as_matrix()
    centre = o + R @ c
    p1 = centre + arm @ [0.0, 0.0, -0.15]
    p2 = centre + arm @ [0.02, 0.0, -0.3]
    est, radii, res = sphere_centre_in_frame(o, R, [p1, p2])
    np.testing.assert_allclose(est, centre, atol=1e-9)
    np.testing.assert_allclose(radii, [0.15, np.hypot(0.02, 0.3)], atol=1e-9)
    assert np.nanmax(np.abs(res)) < 1e-9


def test_joint_centres_of_synthetic_body(tmp_path):
    M, truth, _ = _body()
    est = read_c3d_joints(_write(tmp_path / "body.c3d", M))
    S = est.standard
    assert S.shape == (240, 10, 3) and est.fps == 120.0
    for name in ("l_shoulder", "r_shoulder", "l_wrist", "r_wrist", "pelvis", "thorax", "head"):
        np.testing.assert_allclose(S[:, J(name)], truth[name], atol=2e-5, err_msg=name)
    np.testing.assert_allclose(est.hips[:, 0], truth["l_hip"], atol=2e-5)
    np.testing.assert_allclose(S[:, J("l_elbow")], M["LELB"], atol=2e-6)
    neck = truth["thorax"] + 2 / 3 * (truth["head"] - truth["thorax"])
    np.testing.assert_allclose(S[:, J("neck")], neck, atol=2e-5)
    assert est.quality["l_shoulder_fit_rms"] < 0.1 and est.quality["r_upper_arm_std"] < 0.1


def test_missing_marker_and_bad_file_refused(tmp_path):
    M, _, _ = _body(T=20)
    del M["RWRB"]
    p = _write(tmp_path / "few.c3d", M)
    with pytest.raises(C3DFormatError, match=r"few\.c3d: lacks the markers RWRB of the HDM05"):
        read_c3d_joints(p)
    bad = tmp_path / "bad.c3d"
    bad.write_bytes(b"not a c3d file at all" * 10)
    with pytest.raises(C3DFormatError) as e:
        read_markers(bad)
    assert str(e.value).startswith(f"{bad}: ") and "\n" not in str(e.value)
    with pytest.raises(C3DFormatError, match="not found"):
        read_markers(tmp_path / "none.c3d")


@pytest.fixture(scope="module")
def hdm05():
    return read_markers(shared_file(HDM05))


@pytest.mark.shared_data
def test_hdm05_markers(hdm05):
    assert hdm05.num_frames == 5920 and hdm05.rate == 120.0 and len(hdm05.labels) == 41
    assert set(HDM05_MARKERS) <= set(hdm05.labels)


@pytest.mark.shared_data
def test_hdm05_joint_centres(hdm05):
    est = marker_standard_joints(hdm05)
    S = est.standard
    assert np.isfinite(S).all()
    q = est.quality
    assert q["l_shoulder_fit_rms"] < 15 and q["r_shoulder_fit_rms"] < 15
    assert max(q["l_upper_arm_std"], q["r_upper_arm_std"]) < 15
    z = np.median(S[:, :, 2], axis=0)
    assert z[J("pelvis")] < z[J("thorax")] < z[J("neck")] < z[J("head")]
    assert 0.8 < z[J("pelvis")] < 1.1 and 1.55 < z[J("head")] < 1.85
    # the subject's left is on its left: (left - right shoulder) x up points to the face
    left = S[:, J("l_shoulder")] - S[:, J("r_shoulder")]
    facing = np.cross(left, [0.0, 0.0, 1.0])
    face = 0.5 * (hdm05.marker("LFHD") + hdm05.marker("RFHD")) - 0.5 * (
        hdm05.marker("LBHD") + hdm05.marker("RBHD")
    )
    cos = np.sum(facing[:, :2] * face[:, :2], 1) / np.linalg.norm(facing[:, :2], axis=1)
    assert np.median(cos / np.linalg.norm(face[:, :2], axis=1)) > 0.8
    # README: T-pose 0-5 s (wrists at shoulder height, arms spread), hands above the head
    # 41.5-46 s
    tpose = slice(0, 5 * 120)
    for s in "lr":
        dz = S[tpose, J(f"{s}_wrist"), 2] - S[tpose, J(f"{s}_shoulder"), 2]
        assert np.median(np.abs(dz)) < 0.12
    span = np.linalg.norm(S[tpose, J("l_wrist")] - S[tpose, J("r_wrist")], axis=1)
    assert np.median(span) > 1.1
    up = slice(int(42 * 120), int(45.5 * 120))
    for s in "lr":
        assert np.median(S[up, J(f"{s}_wrist"), 2] - S[up, J("head"), 2]) > 0.1
