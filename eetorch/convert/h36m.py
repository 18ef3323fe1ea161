"""Human3.6M -> one sequence per subject, action and camera.

Inputs, as the research community holds the data set (``ROOT``)::

    ROOT/S9/Videos/Walking 1.54138969.mp4              the original videos (1000 x 1002 or
                                                        1000 x 1000, 50 fps)
    ROOT/S9/MyPoseFeatures/D3_Positions/Walking 1.cdf  the original 3-D poses: variable Pose,
                                                        (1, T, 96) = 32 joints x (x, y, z) mm
    ROOT/S9/MyPoseFeatures/D2_Positions/Walking 1.54138969.cdf   optional: (1, T, 64) pixels
    ROOT/data_3d_h36m.npz                               or the VideoPose3D file: positions_3d,
                                                        subject -> action -> (T, 32, 3) metres
    ROOT/data_2d_h36m_<name>.npz                        optional 2-D keypoints (VideoPose3D
                                                        layout: positions_2d, subject -> action
                                                        -> one (T, J, 2) array per camera)

(h36m-fetch's extracted folder names ``S9/Poses_D3_Positions/``, ``S9/Poses_D2_Positions/``
are accepted too.) The CDF files are read with ``cdflib`` (``pip install -e ".[convert]"``).
The VideoPose3D file names two actions differently from the videos (``Photo``,
``WalkDog`` for ``TakingPhoto``, ``WalkingDog``); the video is found under either name.

Cameras: the published parameters (:mod:`eetorch.convert.h36m_cameras`, cited there);
Human3.6M's tangential distortion is not OpenCV's, so OpenCV's ``p1 p2`` are fitted to it
by least squares over the image (the radial ``k1 k2 k3`` are kept): the worst residual over
the image is 0.22-0.41 px at the corners (0.05-0.10 px on average), written to
``source.json`` as ``distortion_fit_px``. The world is the data set's: z up, metres.

Skeleton: the 32 joints of the motion-capture skeleton (:data:`H36M_JOINTS`) become the ten
standard joints by :data:`STANDARD_FROM_H36M`; shoulders, elbows and wrists are the skeleton's
joint centres, pelvis, thorax, neck and head are approximations (``docs/data.md``).

Check. Where ``D2_Positions`` (or VideoPose3D's ``data_2d_h36m_gt.npz``) is present, all
joints of every frame are projected through the converted camera and compared with it; a
worst error above :data:`CHECK_PX` pixels (a wrong camera, axis convention or unit) is an
error, and the errors are kept in ``source.json`` (``check_2d``).

Output: ``OUT/<subject>/<action>.<camera>/`` (spaces in the action replaced by ``_``), the
frames (every ``every``-th, up to the last with 3-D), ``joints3d.npz`` (50 fps / ``every``),
``keypoints2d_<name>.npz`` for each 2-D file (``keypoints2d`` (T, J, 2) in the sequence's
pixels, NaN past its end, ``joint_names``, ``layout``), ``source.json``, and the tags
``dataset: h36m``, ``subject``, ``action``, ``activity`` (the action without its take
number), ``camera``, ``split`` (``train``: S1, S5, S6, S7, S8; ``test``: S9, S11, the usual
protocol) in ``sequence.json`` and ``OUT/suite.json``.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from eetorch.camera import Camera
from eetorch.convert import h36m_cameras
from eetorch.convert.keypoint_sets import keypoints_to_standard
from eetorch.convert.lab import (
    FrameOptions,
    import_reader,
    update_suite,
    video_info,
    write_camera_sequence,
)
from eetorch.data.calibration import Calibration
from eetorch.errors import InputError

__all__ = [
    "CHECK_PX",
    "FPS",
    "H36M_17",
    "H36M_JOINTS",
    "STANDARD_FROM_H36M",
    "TEST_SUBJECTS",
    "TRAIN_SUBJECTS",
    "convert_h36m",
    "h36m_calibration",
    "read_keypoints_npz",
    "read_pose_cdf",
    "read_positions_npz",
]

log = logging.getLogger(__name__)

FPS = 50.0
"""Frame rate of the videos and the poses."""

CHECK_PX = 5.0
"""Largest accepted reprojection error against ``D2_Positions``, pixels (the OpenCV fit of
the distortion accounts for < 0.5 px; a wrong axis or unit for hundreds)."""

TRAIN_SUBJECTS = ("S1", "S5", "S6", "S7", "S8")
TEST_SUBJECTS = ("S9", "S11")

H36M_JOINTS: tuple[str, ...] = (
    "Hips", "RightUpLeg", "RightLeg", "RightFoot", "RightToeBase", "RightToeBase_end",
    "LeftUpLeg", "LeftLeg", "LeftFoot", "LeftToeBase", "LeftToeBase_end",
    "Spine", "Spine1", "Neck", "Head", "Head_end",
    "LeftShoulder", "LeftArm", "LeftForeArm", "LeftHand", "LeftHandThumb",
    "LeftHandThumb_end", "L_Wrist_End", "L_Wrist_End_end",
    "RightShoulder", "RightArm", "RightForeArm", "RightHand", "RightHandThumb",
    "RightHandThumb_end", "R_Wrist_End", "R_Wrist_End_end",
)  # fmt: skip
"""The 32 joints of a ``D3_Positions`` row, in order (the motion-capture skeleton; its
parents as in VideoPose3D's ``h36m_skeleton``). Commonly used 17-joint names: ``Hip`` = Hips,
``Spine`` = Spine1, ``Thorax`` = Neck, ``Neck/Nose`` = Head, ``Head`` = Head_end,
``L/RShoulder`` = Left/RightArm, ``L/RElbow`` = Left/RightForeArm, ``L/RWrist`` =
Left/RightHand."""

H36M_17: tuple[int, ...] = (0, 1, 2, 3, 6, 7, 8, 12, 13, 14, 15, 17, 18, 19, 25, 26, 27)
"""The 17 joints of the usual protocol (VideoPose3D's ``h36m`` 2-D layout), as indices into
:data:`H36M_JOINTS`."""

LAYOUTS: dict[str, tuple[str, ...]] = {
    "h36m": (
        "Hip", "RHip", "RKnee", "RFoot", "LHip", "LKnee", "LFoot", "Spine", "Thorax",
        "Neck/Nose", "Head", "LShoulder", "LElbow", "LWrist", "RShoulder", "RElbow", "RWrist",
    ),
    "coco": (
        "nose", "left_eye", "right_eye", "left_ear", "right_ear", "left_shoulder",
        "right_shoulder", "left_elbow", "right_elbow", "left_wrist", "right_wrist", "left_hip",
        "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
    ),
}  # fmt: skip
"""Joint names of the 2-D keypoint layouts VideoPose3D's files name in ``metadata``."""

STANDARD_FROM_H36M: dict[str, dict[str, float]] = {
    "pelvis": {"RightUpLeg": 0.5, "LeftUpLeg": 0.5},
    "thorax": {"Neck": 1.0},
    "neck": {"Head": 1.0},
    "head": {"Head": 0.5, "Head_end": 0.5},
    "l_shoulder": {"LeftArm": 1.0},
    "r_shoulder": {"RightArm": 1.0},
    "l_elbow": {"LeftForeArm": 1.0},
    "r_elbow": {"RightForeArm": 1.0},
    "l_wrist": {"LeftHand": 1.0},
    "r_wrist": {"RightHand": 1.0},
}
"""Standard joint -> ``{H36M joint: weight}``. Pelvis: mid hip joints (the definition);
thorax: the root of the neck, where the clavicles start (the protocol's ``Thorax``); neck:
the head segment's root, the top of the cervical spine (``Neck/Nose``); head: the middle of
the head segment (its root and the top of the head)."""

_RENAMED = {"Photo": "TakingPhoto", "WalkDog": "WalkingDog"}
"""VideoPose3D's action names -> the data set's, for finding the videos."""

KNOWN_BAD: frozenset[tuple[str, str, str]] = frozenset({("S11", "Directions", "54138969")})
"""(subject, action, camera) whose video is corrupt in the distributed data set: skipped
(VideoPose3D leaves out S11 ``Directions``, h36m-fetch takes ``Directions 1`` instead)."""


# ----------------------------------------------------------------------------- cameras


def _quaternion_matrix(q: Sequence[float]) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def opencv_distortion(intrinsics: Mapping[str, Any]) -> tuple[np.ndarray, float]:
    """OpenCV's ``(k1, k2, p1, p2, k3)`` for Human3.6M's distortion model, and the worst
    residual over the image in pixels.

    ``k1 k2 k3`` are the published ones; ``p1 p2`` are the least-squares fit (in pixels, on
    a 60 x 60 grid over the image) of OpenCV's tangential terms to Human3.6M's
    (:mod:`eetorch.convert.h36m_cameras`).
    """
    f = np.asarray(intrinsics["focal_length"], dtype=np.float64)
    c = np.asarray(intrinsics["center"], dtype=np.float64)
    k = np.asarray(intrinsics["radial_distortion"], dtype=np.float64)
    p = np.asarray(intrinsics["tangential_distortion"], dtype=np.float64)
    w, h = int(intrinsics["res_w"]), int(intrinsics["res_h"])
    u, v = np.meshgrid(np.linspace(0, w - 1, 60), np.linspace(0, h - 1, 60))
    x, y = ((u - c[0]) / f[0]).ravel(), ((v - c[1]) / f[1]).ravel()
    r2 = x * x + y * y
    tan = p[0] * x + p[1] * y
    bx, by = x * tan + p[0] * r2, y * tan + p[1] * r2  # Human3.6M's tangential part (the
    # radial part is the same in both models)
    A = np.concatenate([np.c_[2 * x * y, r2 + 2 * x * x], np.c_[r2 + 2 * y * y, 2 * x * y]])
    wt = np.concatenate([np.full_like(x, f[0]), np.full_like(y, f[1])])
    b = np.concatenate([bx, by])
    sol = np.linalg.lstsq(A * wt[:, None], b * wt, rcond=None)[0]
    res = (A @ sol - b) * wt
    worst = float(np.max(np.hypot(res[: x.size], res[x.size :])))
    return np.array([k[0], k[1], sol[0], sol[1], k[2]]), worst


def h36m_calibration(subject: str, camera: str) -> tuple[Calibration, float]:
    """The camera of ``subject``'s session, OpenCV convention, metres, full resolution, and
    the worst residual (px) of its distortion fit (:func:`opencv_distortion`).

    Raises:
        InputError: no published parameters for this subject or camera.
    """
    if subject not in h36m_cameras.EXTRINSICS:
        raise InputError(
            f"h36m: no published camera parameters for subject {subject!r} "
            f"(have {', '.join(h36m_cameras.EXTRINSICS)})"
        )
    if camera not in h36m_cameras.INTRINSICS:
        raise InputError(
            f"h36m: unknown camera {camera!r} (cameras: {', '.join(h36m_cameras.CAMERA_IDS)})"
        )
    intr = h36m_cameras.INTRINSICS[camera]
    ext = h36m_cameras.EXTRINSICS[subject][camera]
    R = _quaternion_matrix(ext["orientation"]).T  # world -> camera
    t = -R @ (np.asarray(ext["translation"], dtype=np.float64) / 1000.0)
    (fx, fy), (cx, cy) = intr["focal_length"], intr["center"]
    K = np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])
    dist, worst = opencv_distortion(intr)
    size = (int(intr["res_w"]), int(intr["res_h"]))
    cam = Camera.from_arrays(K, R, t, dist, image_size=size, dtype=torch.float64)
    return Calibration(camera, cam, size, True, Path(h36m_cameras.__file__)), worst


# ----------------------------------------------------------------------------- readers


def read_pose_cdf(path: str | os.PathLike, dims: int) -> np.ndarray:
    """The ``Pose`` variable of a Human3.6M CDF file as ``(T, 32, dims)`` float64, as written
    (``D3_Positions``: millimetres, ``dims=3``; ``D2_Positions``: pixels, ``dims=2``).

    Raises:
        InputError: missing or unreadable file, no ``Pose`` variable, a size that is not
            ``T x 32 x dims``.
    """
    p = Path(path)
    cdflib = import_reader("cdflib", p, "CDF")
    try:
        cdf = cdflib.CDF(str(p))
        info = cdf.cdf_info()
        names = [*info.zVariables, *info.rVariables]
    except Exception as e:  # cdflib raises OSError / ValueError / struct errors on bad files
        raise InputError(f"{p}: not a readable CDF file ({type(e).__name__}: {e})") from None
    if "Pose" not in names:
        raise InputError(f"{p}: no variable Pose (it has {', '.join(names) or 'none'})")
    try:
        a = np.asarray(cdf.varget("Pose"), dtype=np.float64)
    except Exception as e:
        raise InputError(f"{p}: Pose: unreadable ({type(e).__name__}: {e})") from None
    if a.size == 0 or a.size % (32 * dims) != 0 or a.shape[-1] != 32 * dims:
        raise InputError(
            f"{p}: Pose must hold 32 joints x {dims} coordinates per frame "
            f"(last axis {32 * dims}), got shape {a.shape}"
        )
    return a.reshape(-1, 32, dims)


def _load_npz_dict(path: Path, key: str) -> tuple[dict, dict]:
    if not path.is_file():
        raise InputError(f"{path}: file not found")
    try:
        z = np.load(path, allow_pickle=True)
        files = list(z.files)
    except Exception as e:
        raise InputError(f"{path}: not a readable .npz file ({type(e).__name__}: {e})") from None
    if key not in files:
        raise InputError(f"{path}: no {key} (it has {', '.join(files)})")
    try:
        data = z[key].item()
        meta = z["metadata"].item() if "metadata" in files else {}
    except Exception as e:
        raise InputError(
            f"{path}: {key} must be a pickled dict ({type(e).__name__}: {e})"
        ) from None
    if not isinstance(data, dict) or not all(isinstance(v, dict) for v in data.values()):
        raise InputError(f"{path}: {key} must map subject -> action -> poses")
    return data, meta if isinstance(meta, dict) else {}


def read_positions_npz(path: str | os.PathLike) -> dict[str, dict[str, np.ndarray]]:
    """VideoPose3D's ``data_3d_h36m.npz``: ``positions_3d`` subject -> action -> ``(T, 32,
    3)`` metres (float64 here).

    Raises:
        InputError: unreadable file, no ``positions_3d``, an entry of another shape.
    """
    p = Path(path)
    data, _ = _load_npz_dict(p, "positions_3d")
    out: dict[str, dict[str, np.ndarray]] = {}
    for subject, actions in data.items():
        out[str(subject)] = {}
        for action, a in actions.items():
            a = np.asarray(a, dtype=np.float64)
            if a.ndim != 3 or a.shape[1:] != (32, 3):
                raise InputError(
                    f"{p}: positions_3d[{subject!r}][{action!r}] must have shape (T, 32, 3), "
                    f"got {a.shape}"
                )
            out[str(subject)][str(action)] = a
    return out


@dataclass(frozen=True)
class Keypoints2D:
    """A VideoPose3D 2-D keypoint file.

    Attributes:
        path: the file.
        name: the part of its name after ``data_2d_h36m_`` (``cpn_ft_h36m_dbb``, ``gt`` ...).
        layout: ``metadata['layout_name']`` (``h36m`` when absent: the ground-truth file).
        joint_names: the layout's joint names (``0``, ``1`` ... for unknown layouts).
        positions: subject -> action -> one ``(T, J, 2)`` pixel array per camera, in the
            order of :data:`~eetorch.convert.h36m_cameras.CAMERA_IDS`.
    """

    path: Path
    name: str
    layout: str
    joint_names: tuple[str, ...]
    positions: dict[str, dict[str, list[np.ndarray]]]


def read_keypoints_npz(path: str | os.PathLike) -> Keypoints2D:
    """Read a ``data_2d_h36m_*.npz`` file (``positions_2d``, ``metadata``).

    Raises:
        InputError: unreadable file, no ``positions_2d``, an entry that is not four
            ``(T, J, 2)`` arrays.
    """
    p = Path(path)
    data, meta = _load_npz_dict(p, "positions_2d")
    layout = str(meta.get("layout_name", "h36m"))
    J = None
    out: dict[str, dict[str, list[np.ndarray]]] = {}
    for subject, actions in data.items():
        out[str(subject)] = {}
        for action, cams in actions.items():
            where = f"{p}: positions_2d[{subject!r}][{action!r}]"
            if not isinstance(cams, (list, tuple)) or len(cams) != len(h36m_cameras.CAMERA_IDS):
                raise InputError(f"{where} must be a list of 4 arrays (one per camera)")
            arrays = []
            for k, a in enumerate(cams):
                a = np.asarray(a, dtype=np.float64)
                if a.ndim != 3 or a.shape[2] < 2 or (J is not None and a.shape[1] != J):
                    raise InputError(f"{where}[{k}] must have shape (T, J, 2), got {a.shape}")
                J = a.shape[1]
                arrays.append(a[..., :2])
            out[str(subject)][str(action)] = arrays
    names = LAYOUTS.get(layout)
    if names is None or len(names) != J:
        names = tuple(str(i) for i in range(J or 0))
    stem = p.stem
    name = stem[len("data_2d_h36m_") :] if stem.startswith("data_2d_h36m_") else stem
    return Keypoints2D(p, name, layout, names, out)


# ----------------------------------------------------------------------------- layout


def _subject_dir(root: Path, subject: str, kind: str) -> Path | None:
    """``S9/MyPoseFeatures/D3_Positions`` or h36m-fetch's ``S9/Poses_D3_Positions``."""
    for d in (root / subject / "MyPoseFeatures" / kind, root / subject / f"Poses_{kind}"):
        if d.is_dir():
            return d
    return None


def _subject_key(name: str) -> tuple[int, str]:
    m = re.fullmatch(r"S(\d+)", name)
    return (int(m.group(1)) if m else 10**6, name)


def _activity(action: str) -> str:
    return re.sub(r"\s+\d+$", "", action)


def _select(have: Sequence[str], want: Sequence[str] | None, what: str, where: str) -> list[str]:
    if not want:
        return list(have)
    out = []
    for w in want:
        hit = [h for h in have if h == w or _activity(h) == w]
        if not hit:
            raise InputError(f"{where}: no {what} {w!r} (have {', '.join(have)})")
        out += [h for h in hit if h not in out]
    return out


def _video_names(action: str) -> list[str]:
    base = _activity(action)
    names = [action]
    if base in _RENAMED:
        names.append(_RENAMED[base] + action[len(base) :])
    return names


def _find_video(root: Path, subject: str, action: str, camera: str) -> Path:
    d = root / subject / "Videos"
    for n in _video_names(action):
        v = d / f"{n}.{camera}.mp4"
        if v.is_file():
            return v
    raise InputError(f"{d / f'{action}.{camera}.mp4'}: video not found")


def _split_list(values: Sequence[str] | None) -> list[str] | None:
    if not values:
        return None
    return [v.strip() for x in values for v in str(x).split(",") if v.strip()]


# ----------------------------------------------------------------------------- check


def _check_2d(
    cal: Calibration, X: np.ndarray, uv: np.ndarray, joints: Sequence[int], source: Path
) -> dict[str, Any]:
    """Reprojection of ``X`` ``(T, 32, 3)`` through ``cal`` against ``uv`` ``(T', J, 2)``."""
    n = min(len(X), len(uv))
    pts = X[:n][:, list(joints)]
    ok = np.all(np.isfinite(pts), axis=-1) & np.all(np.isfinite(uv[:n]), axis=-1)
    ours = cal.camera.project(torch.as_tensor(pts[ok])).numpy()
    err = np.linalg.norm(ours - uv[:n][ok], axis=-1)
    if err.size == 0:
        raise InputError(f"{source}: no frame to compare the 3-D poses with")
    res = {
        "file": str(source),
        "frames": int(n),
        "median_px": float(np.median(err)),
        "max_px": float(err.max()),
    }
    if res["max_px"] > CHECK_PX:
        raise InputError(
            f"{source}: the 3-D poses through camera {cal.name} miss these 2-D positions by up "
            f"to {res['max_px']:.1f} px (median {res['median_px']:.1f} px; at most {CHECK_PX:g} "
            "expected): wrong camera, axes, units or frames"
        )
    return res


def _scaled_2d(uv: np.ndarray, src: tuple[int, int], dst: tuple[int, int]) -> np.ndarray:
    """Pixels of a ``src`` image in a ``dst`` image (OpenCV's pixel-centre convention)."""
    s = dst[0] / src[0]
    return (uv + 0.5) * s - 0.5


# ----------------------------------------------------------------------------- converter


def convert_h36m(
    root: str | os.PathLike,
    out: str | os.PathLike,
    *,
    subjects: Sequence[str] | None = None,
    actions: Sequence[str] | None = None,
    cameras: Sequence[str] | None = None,
    every: int = 1,
    poses: str | os.PathLike | None = None,
    keypoints2d: Sequence[str | os.PathLike] | None = None,
    fps: float | None = None,
    max_frames: int | None = None,
    frames: str = "jpg",
    overwrite: bool = False,
) -> list[Path]:
    """Convert Human3.6M to one sequence per subject, action and camera.

    Args:
        root: the data set folder (``S*/Videos``, and ``S*/MyPoseFeatures/D3_Positions`` or
            ``data_3d_h36m.npz``).
        out: the output folder.
        subjects: e.g. ``["S9", "S11"]`` (comma-separated items allowed; default: all).
        actions: action names (``"Walking 1"``) or activities (``"Walking"``: every take).
        cameras: camera ids (default: all four).
        every: keep every ``every``-th frame (50 fps / ``every``).
        poses: a ``data_3d_h36m.npz`` (default: the CDF files, else ``ROOT/data_3d_h36m.npz``).
        keypoints2d: ``data_2d_h36m_*.npz`` files (default: those in ``ROOT`` and beside
            ``poses``).
        fps: the videos' frame rate (default: the container's).
        max_frames: keep at most this many frames per sequence.
        frames: ``jpg``, ``png`` or ``mp4``.
        overwrite: replace existing sequences.

    Returns:
        The sequence directories written.

    Raises:
        InputError: missing folders or files, unknown subjects, actions or cameras, malformed
            files (naming the file and the field), a failed reprojection check.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(f"{root}: Human3.6M folder not found")
    subjects, actions, cameras = map(_split_list, (subjects, actions, cameras))
    poses_npz = Path(poses) if poses else None
    cdf_subjects = sorted(
        (d.name for d in root.iterdir() if d.is_dir() and _subject_dir(root, d.name, "D3_Positions")),
        key=_subject_key,
    )  # fmt: skip
    if poses_npz is None and not cdf_subjects and (root / "data_3d_h36m.npz").is_file():
        poses_npz = root / "data_3d_h36m.npz"
    if poses_npz is not None:
        npz = read_positions_npz(poses_npz)
        available = sorted(npz, key=_subject_key)
        source_kind = "npz"
    elif cdf_subjects:
        npz, available, source_kind = {}, cdf_subjects, "cdf"
    else:
        raise InputError(
            f"{root}: no S*/MyPoseFeatures/D3_Positions/*.cdf and no data_3d_h36m.npz "
            "(pass --poses FILE)"
        )
    where = str(poses_npz or root)
    chosen = _select(available, subjects, "subject", where)
    cams = _select(h36m_cameras.CAMERA_IDS, cameras, "camera", "h36m")
    kp_files = [Path(k) for k in keypoints2d] if keypoints2d is not None else None
    if kp_files is None:
        dirs = {root, *([poses_npz.parent] if poses_npz else [])}
        kp_files = sorted({f for d in dirs for f in d.glob("data_2d_h36m_*.npz")})
    kps = [read_keypoints_npz(f) for f in kp_files]
    opts = FrameOptions(fps, max_frames, frames, overwrite, int(every))
    written: list[Path] = []
    entries: list[dict[str, Any]] = []
    skipped: list[str] = []
    matched_actions = False
    for subject in chosen:
        if source_kind == "npz":
            seqs = {a: (None, x) for a, x in npz[subject].items()}
        else:
            d3 = _subject_dir(root, subject, "D3_Positions")
            seqs = {f.stem: (f, None) for f in sorted(d3.glob("*.cdf"))} if d3 else {}
        try:
            names = _select(sorted(seqs), actions, "action", f"{where}: {subject}")
        except InputError:
            if len(chosen) > 1:
                continue  # another subject may have the take
            raise
        matched_actions = matched_actions or bool(names)
        for action in names:
            cdf, X = seqs[action]
            X = read_pose_cdf(cdf, 3) / 1000.0 if X is None else X
            for camera in cams:
                if (subject, action, camera) in KNOWN_BAD:
                    skipped.append(f"{subject} {action} {camera}: corrupt video in the distributed data set")  # fmt: skip
                    continue
                try:
                    video = _find_video(root, subject, action, camera)
                except InputError as e:
                    if cameras:  # asked for: an error
                        raise
                    skipped.append(str(e))
                    continue
                path = _convert_one(Path(out), subject, action, camera, video, root, X, cdf or poses_npz, kps, opts)  # fmt: skip
                written.append(path)
                entries.append(
                    {"path": path.relative_to(Path(out)).as_posix(), **_tags(subject, action, camera)}
                )  # fmt: skip
    if actions and not matched_actions:
        raise InputError(f"{where}: no action {', '.join(actions)} for {', '.join(chosen)}")
    if not written:
        raise InputError(
            f"{root}: no video of the chosen subjects, actions and cameras "
            f"(S*/Videos/<action>.<camera>.mp4; skipped: {'; '.join(skipped[:4])})"
        )
    update_suite(Path(out), entries)
    for msg in skipped:
        log.warning("h36m: skipped %s", msg)
    return written


def _tags(subject: str, action: str, camera: str) -> dict[str, str]:
    return {
        "dataset": "h36m",
        "converter": "h36m",
        "subject": subject,
        "action": action,
        "activity": _activity(action),
        "camera": camera,
        "split": "test" if subject in TEST_SUBJECTS else "train",
    }


def _convert_one(
    out: Path,
    subject: str,
    action: str,
    camera: str,
    video: Path,
    root: Path,
    X: np.ndarray,
    poses_file: Path,
    kps: Sequence[Keypoints2D],
    opts: FrameOptions,
) -> Path:
    cal, fit_px = h36m_calibration(subject, camera)
    checks = []
    d2 = _subject_dir(root, subject, "D2_Positions")
    d2_file = d2 / f"{video.name[: -len('.mp4')]}.cdf" if d2 else None
    if d2_file is not None and d2_file.is_file():
        checks.append(_check_2d(cal, X, read_pose_cdf(d2_file, 2), range(32), d2_file))
    _, size = video_info(video)
    cam_index = h36m_cameras.CAMERA_IDS.index(camera)
    frame_npz: dict[str, dict[str, np.ndarray]] = {}
    for kp in kps:
        uv = kp.positions.get(subject, {}).get(action)
        if uv is None:
            continue
        uv = uv[cam_index]
        if kp.name == "gt" and kp.layout == "h36m" and uv.shape[1] == len(H36M_17):
            checks.append(_check_2d(cal, X, uv, H36M_17, kp.path))
        frame_npz[f"keypoints2d_{kp.name}.npz"] = {
            "keypoints2d": _scaled_2d(uv, cal.image_size, size),
            "joint_names": np.asarray(kp.joint_names),
            "layout": np.asarray(kp.layout),
        }
    joints = keypoints_to_standard(X, H36M_JOINTS, STANDARD_FROM_H36M)
    name = f"{subject}_{action.replace(' ', '_')}.{camera}"
    seq_dir = out / subject / f"{action.replace(' ', '_')}.{camera}"
    source = {
        "converter": "h36m",
        "subject": subject,
        "action": action,
        "poses": str(poses_file),
        "cameras": "eetorch/convert/h36m_cameras.py (VideoPose3D's published tables)",
        "distortion_fit_px": fit_px,
        "mapping": STANDARD_FROM_H36M,
        "check_2d": checks,
        "keypoints2d": [str(k.path) for k in kps if f"keypoints2d_{k.name}.npz" in frame_npz],
    }
    return write_camera_sequence(
        seq_dir,
        name=name,
        video=video,
        calibration=cal,
        world_from_lab=np.eye(3),
        sample_times=np.arange(len(joints)) / FPS,
        joints=joints,
        options=opts,
        source=source,
        tags=_tags(subject, action, camera),
        frame_npz=frame_npz,
        end_with_3d=True,
    )
