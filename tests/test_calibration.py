"""Calibration readers (eetorch.data.calibration) against OpenCV's own projection."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
import torch

from eetorch.data.calibration import (
    CalibrationError,
    read_calibration,
    read_calibrations,
    read_camera,
    read_cameras,
)
from eetorch.errors import InputError

K1 = np.array([[1681.2, 0.0, 532.9], [0.0, 1681.0, 948.1], [0.0, 0.0, 1.0]])
D1 = np.array([-0.02, 0.01, 1e-4, -2e-4])
RV1 = np.array([1.688, 1.048, -0.4196])
T1 = np.array([0.321, 0.956, 2.891])
K2 = np.array([[800.0, 0.0, 320.0], [0.0, 790.0, 240.0], [0.0, 0.0, 1.0]])
RV2 = np.array([1.35, -0.6, 0.2])
T2 = np.array([-0.11, 0.78, 3.07])


def _toml_list(a) -> str:
    return json.dumps(np.asarray(a).tolist())


def write_pose2sim_toml(path, cams):
    """Write a calibration in the Pose2Sim layout; ``cams``: ``[(name, size, K, dist, rvec, t)]``."""
    lines = []
    for name, size, K, d, rv, t in cams:
        lines += [
            f"[{name}]",
            f'name = "{name}"',
            f"size = {_toml_list(np.asarray(size, dtype=float))}",
            f"matrix = {_toml_list(K)}",
            f"distortions = {_toml_list(d)}",
            f"rotation = {_toml_list(rv)}",
            f"translation = {_toml_list(t)}",
            "fisheye = false",
            "",
        ]
    lines += ["[metadata]", "adjusted = false", "error = 0.0", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    return path


def _points(n=20, seed=0):
    """World points in front of camera 1 and 2 ``(n, 3)``."""
    rng = np.random.default_rng(seed)
    return rng.uniform(-0.5, 0.5, (n, 3)) + np.array([0.0, 0.0, 1.0])


def _cv_project(X, K, dist, rvec, t):
    uv, _ = cv2.projectPoints(X, np.asarray(rvec, float), np.asarray(t, float), K, dist)
    return uv.reshape(-1, 2)


def _assert_projects_like_opencv(cam, K, dist, rvec, t):
    X = _points()
    ours = cam.project(torch.as_tensor(X)).numpy()
    ref = _cv_project(X, K, np.asarray(dist, float), rvec, t)
    assert np.abs(ours - ref).max() < 1e-6


def test_pose2sim_toml_matches_opencv_projection(tmp_path):
    p = write_pose2sim_toml(
        tmp_path / "Calib_scene.toml",
        [("cam_02", (640, 480), K2, np.zeros(4), RV2, T2),
         ("cam_01", (1088, 1920), K1, D1, RV1, T1)],
    )  # fmt: skip
    cals = read_calibrations(p)
    assert list(cals) == ["cam_01", "cam_02"]  # ordered by name, metadata skipped
    c1 = cals["cam_01"]
    assert c1.image_size == (1088, 1920) and c1.camera.image_size == (1088, 1920)
    assert c1.has_extrinsics and c1.source == p
    np.testing.assert_allclose(c1.camera.R.numpy(), cv2.Rodrigues(RV1)[0], atol=1e-12)
    _assert_projects_like_opencv(c1.camera, K1, D1, RV1, T1)
    _assert_projects_like_opencv(cals["cam_02"].camera, K2, np.zeros(4), RV2, T2)
    assert c1.camera.K.dtype == torch.float64
    d = c1.camera_dict()
    assert np.asarray(d["dist"]).shape == (5,) and d["dist"][:4] == pytest.approx(D1.tolist())


def test_read_camera_by_name_and_errors_listing_names(tmp_path):
    p = write_pose2sim_toml(
        tmp_path / "c.toml",
        [("cam_01", (1088, 1920), K1, D1, RV1, T1), ("cam_02", (640, 480), K2, D1, RV2, T2)],
    )
    cam = read_camera(p, "cam_02")
    np.testing.assert_allclose(cam.K.numpy(), K2)
    assert list(read_cameras(p)) == ["cam_01", "cam_02"]
    with pytest.raises(CalibrationError, match=r"c\.toml.*2 cameras \(cam_01, cam_02\)"):
        read_camera(p)
    with pytest.raises(InputError, match=r"no camera named 'cam_9' \(available: cam_01, cam_02\)"):
        read_camera(p, "cam_9")


@pytest.mark.parametrize("ext", ["yml", "xml", "json"])
def test_opencv_filestorage_as_the_calibration_sample_writes_it(tmp_path, ext):
    p = tmp_path / f"out_camera_data.{ext}"
    dist5 = np.array([[-0.1], [0.05], [1e-3], [-1e-3], [0.01]])  # n x 1, as OpenCV writes it
    fs = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 640)
    fs.write("image_height", 480)
    fs.write("camera_matrix", K2)
    fs.write("distortion_coefficients", dist5)
    fs.write("rvec", RV2.reshape(3, 1))
    fs.write("tvec", T2.reshape(3, 1))
    fs.release()
    cal = read_calibration(p)
    assert cal.name == "out_camera_data" and cal.image_size == (640, 480) and cal.has_extrinsics
    _assert_projects_like_opencv(cal.camera, K2, dist5.ravel(), RV2, T2)


def test_plain_json_and_plain_yaml_with_rotation_matrix(tmp_path):
    R = cv2.Rodrigues(RV2)[0]
    pj = tmp_path / "cam.json"
    pj.write_text(json.dumps({"K": K2.tolist(), "dist": [0.01, 0, 0, 0, 0], "R": R.tolist(),
                              "t": T2.tolist(), "image_size": [640, 480]}))  # fmt: skip
    _assert_projects_like_opencv(read_camera(pj), K2, [0.01, 0, 0, 0, 0], RV2, T2)
    py = tmp_path / "cam.yaml"  # no %YAML header: still read by FileStorage
    py.write_text(f"K: {K2.tolist()}\nD: [0.01, 0, 0, 0]\nR: {R.tolist()}\nt: {T2.tolist()}\n")
    cal = read_calibration(py)
    assert cal.image_size is None
    _assert_projects_like_opencv(cal.camera, K2, [0.01, 0, 0, 0], RV2, T2)
    # several cameras as objects of one JSON file
    pm = tmp_path / "rig.json"
    pm.write_text(json.dumps({"b": {"K": K2.tolist()}, "a": {"K": K1.tolist(), "name": "left"}}))
    assert list(read_calibrations(pm)) == ["b", "left"]


def test_intrinsics_only_and_image_size_fallbacks(tmp_path):
    p = tmp_path / "intr.json"
    p.write_text(json.dumps({"K": K2.tolist()}))
    cal = read_calibration(p)
    assert not cal.has_extrinsics and cal.image_size is None
    np.testing.assert_array_equal(cal.camera.R.numpy(), np.eye(3))
    np.testing.assert_array_equal(cal.camera.t.numpy(), np.zeros(3))
    assert cal.camera.image_size == (641, 481)  # principal point as the image centre
    assert read_camera(p, image_size=(600, 400)).image_size == (600, 400)


def test_scaled_to_the_video_size_like_cv2_resize(tmp_path):
    p = write_pose2sim_toml(tmp_path / "c.toml", [("cam_01", (1088, 1920), K1, D1, RV1, T1)])
    half = read_camera(p, image_size=(544, 960))
    X = _points()
    full_uv = _cv_project(X, K1, D1, RV1, T1)
    want = (full_uv + 0.5) * 0.5 - 0.5  # pixel centres under cv2.resize by 0.5
    np.testing.assert_allclose(half.project(torch.as_tensor(X)).numpy(), want, atol=1e-6)
    assert half.image_size == (544, 960)
    with pytest.raises(CalibrationError, match=r"calibrated at 1088x1920.*640x480"):
        read_camera(p, image_size=(640, 480))


_GOOD = {"size": [640, 480], "matrix": K2.tolist(), "distortions": [0.0, 0.0, 0.0, 0.0],
         "rotation": RV2.tolist(), "translation": T2.tolist()}  # fmt: skip


def _toml_camera(fields: dict) -> str:
    body = "\n".join(f"{k} = {json.dumps(v)}" for k, v in fields.items())
    return f'[cam_07]\nname = "cam_07"\n{body}\n'


@pytest.mark.parametrize(
    "change, field, what",
    [
        ({"matrix": [[800.0, 0.0], [0.0, 790.0]]}, "matrix", "3x3, got 2x2"),
        ({"matrix": None}, "matrix", "missing intrinsics"),
        ({"distortions": [0.1, "nan", 0.0, 0.0]}, "distortions", "must be"),
        ({"distortions": [0.1, 0.0]}, "distortions", "4 or 5 numbers"),
        ({"rotation": [0.1, 0.2]}, "rotation", "Rodrigues"),
        ({"rotation": [[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 1.0]]}, "rotation", "a rotation"),
        ({"rotation": [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "rotation", "det"),
        ({"translation": None}, "rotation", "no translation (t or tvec or translation)"),
        ({"translation": [0.0, 1e400, 3.0]}, "translation", "finite"),
        ({"size": [640]}, "size", "[width, height]"),
        ({"size": [640.5, 480]}, "size", "positive integer"),
        ({"fisheye": True}, "fisheye", "pinhole"),
        ({"matrix": [[800.0, 0.0, 320.0], [0.0, 790.0, 240.0], [0.0, 0.0, 2.0]]}, "matrix", "fx"),
    ],
)  # fmt: skip
def test_malformed_toml_names_file_camera_and_field(tmp_path, change, field, what):
    fields = {k: v for k, v in {**_GOOD, **change}.items() if v is not None}
    text = _toml_camera(fields).replace('"nan"', "nan").replace("Infinity", "inf")
    p = tmp_path / "broken.toml"
    p.write_text(text)
    with pytest.raises(InputError) as e:
        read_cameras(p)
    msg = str(e.value)
    assert "\n" not in msg
    assert str(p) in msg and "cam_07" in msg and field in msg and what in msg, msg


@pytest.mark.parametrize(
    "name, text, what",
    [
        ("syntax.toml", "[cam_01\nmatrix = [", "not a valid TOML"),
        ("syntax.json", '{"K": [[1, 0, 0]', "not a valid JSON"),
        ("syntax.yml", "%YAML:1.0\nK: [[1, 0", "FileStorage"),
        ("empty.json", "{}", "camera fields"),
        ("nocam.toml", "[metadata]\nerror = 0.0\n", "no camera found"),
        ("other.toml", "[cam_01]\nsize = [1, 2]\n", "camera 'cam_01': missing intrinsics"),
        ("binary.yml", None, "cannot read"),
    ],
)
def test_unreadable_files(tmp_path, name, text, what):
    p = tmp_path / name
    if text is None:
        p.write_bytes(b"\xff\xfe\x00\x81garbage")
    else:
        p.write_text(text)
    with pytest.raises(CalibrationError) as e:
        read_calibrations(p)
    assert str(p) in str(e.value) and what in str(e.value), str(e.value)


def test_missing_file(tmp_path):
    with pytest.raises(CalibrationError, match=r"nothere\.toml: calibration file not found"):
        read_camera(tmp_path / "nothere.toml")
