"""Reader, writer and validator of the shared sequence format, version 1.

The format (``../shared/sequence-format.md``) is a directory::

    <sequence>/
      sequence.json      required
      frames/000000.png  one file per frame (PNG or JPEG), unless sequence.json names a video
      background.png     optional: the empty scene
      joints3d.npz       optional: ground truth (joints3d (T, J, 3), joint_names (J,))

:func:`load_sequence` validates everything that can be checked cheaply at load time (the
frames themselves are read lazily through a :class:`FrameSource`; only the first one is
decoded at load), and every failure raises :class:`SequenceFormatError` naming the file and
the field. :func:`write_sequence` streams frames to disk and writes ``sequence.json`` last,
so that a directory with a ``sequence.json`` is always complete. :func:`write_results`
writes the result files ``poses.npz`` and ``metrics.json`` atomically.

Images are numpy ``(H, W, 3)`` uint8 RGB; joints are numpy float64 in
:data:`STANDARD_JOINTS` order.
"""

from __future__ import annotations

import json
import math
import os
import re
import tempfile
from abc import ABC, abstractmethod
from collections.abc import Iterable, Iterator, Mapping
from collections.abc import Sequence as SequenceABC
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from eetorch.camera import Camera
from eetorch.errors import InputError, WriteError
from eetorch.joints import STANDARD_JOINTS

__all__ = [
    "FORMAT_VERSION",
    "REQUIRED_METRIC_KEYS",
    "STANDARD_JOINTS",
    "FrameSource",
    "ImageFolderFrames",
    "Sequence",
    "SequenceFormatError",
    "VideoFrames",
    "load_sequence",
    "write_results",
    "write_sequence",
]


FORMAT_VERSION = "eetorch-sequence/1"

REQUIRED_METRIC_KEYS: tuple[str, ...] = (
    "sequence",
    "space",
    "particles",
    "seed",
    "num_frames",
    "seconds_per_frame",
    "mpjpe_mm",
    "per_frame_mpjpe_mm",
    "mpjpe_2d_px",
    "lost_frames",
)
"""Keys that ``metrics.json`` must carry (format, "Result files")."""

_FRAME_RE = re.compile(r"^(\d{6})\.(png|jpg|jpeg)$", re.IGNORECASE)
_ROTATION_TOL = 1e-6


class SequenceFormatError(InputError):
    """A sequence directory does not follow the format; the message names file and field."""


def _fail(file: Path | str, what: str) -> SequenceFormatError:
    return SequenceFormatError(f"{file}: {what}")


# --------------------------------------------------------------------------------------
# Frame sources
# --------------------------------------------------------------------------------------


class FrameSource(ABC):
    """Lazy, read-only access to the frames of a sequence.

    ``len(src)`` is the number of frames, ``src[i]`` decodes frame ``i`` as ``(H, W, 3)``
    uint8 RGB, and iterating streams the frames in order without holding more than one.
    """

    def __init__(self, num_frames: int, image_size: tuple[int, int]):
        self._n = int(num_frames)
        self.image_size = (int(image_size[0]), int(image_size[1]))

    def __len__(self) -> int:
        return self._n

    def _index(self, i: int) -> int:
        i = int(i)
        if i < 0:
            i += self._n
        if not 0 <= i < self._n:
            raise IndexError(f"frame index {i} out of range for {self._n} frames")
        return i

    def _check_size(self, img: np.ndarray, where: str) -> np.ndarray:
        w, h = self.image_size
        if img.shape != (h, w, 3):
            raise _fail(
                where,
                f"frame size {img.shape[1]}x{img.shape[0]} (channels {img.shape[2:]}) does not "
                f"match image_size {w}x{h} in sequence.json",
            )
        return img

    @abstractmethod
    def __getitem__(self, i: int) -> np.ndarray: ...

    def __iter__(self) -> Iterator[np.ndarray]:
        for i in range(self._n):
            yield self[i]

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op for image folders
        """Release any open file handles (no-op for image folders)."""


def _read_image(path: Path) -> np.ndarray | None:
    """Read an 8-bit image file as ``(H, W, 3)`` uint8 RGB, or ``None`` if unreadable."""
    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


class ImageFolderFrames(FrameSource):
    """Frames stored as one image file each (``frames/000000.png`` ...).

    Construction only records the paths; every access decodes one file.

    Args:
        paths: one path per frame, in frame order.
        image_size: expected ``(width, height)``.
    """

    def __init__(self, paths: SequenceABC[Path], image_size: tuple[int, int]):
        super().__init__(len(paths), image_size)
        self.paths = [Path(p) for p in paths]

    def __getitem__(self, i: int) -> np.ndarray:
        i = self._index(i)
        p = self.paths[i]
        img = _read_image(p)
        if img is None:
            raise _fail(p, f"frame {i} is missing or not a readable image")
        return self._check_size(img, str(p))


class VideoFrames(FrameSource):
    """Frames decoded from a video file with OpenCV.

    Sequential access (iteration, or ``src[i]`` right after ``src[i - 1]``) reads the next
    frame; other indices seek. Iteration opens its own capture, so it does not disturb
    random access. Only one decoded frame is held at a time.

    Args:
        path: the video file.
        num_frames: the number of frames to expose.
        image_size: expected ``(width, height)``.
    """

    def __init__(self, path: Path | str, num_frames: int, image_size: tuple[int, int]):
        super().__init__(num_frames, image_size)
        self.path = Path(path)
        self._cap: cv2.VideoCapture | None = None
        self._pos = 0  # index of the frame the open capture will return next

    def _open(self) -> cv2.VideoCapture:
        return _open_video(self.path)

    def _decode(self, cap: cv2.VideoCapture, i: int) -> np.ndarray:
        ok, img = cap.read()
        if not ok or img is None:
            raise _fail(
                self.path,
                f"frame {i} cannot be decoded ({self._n} frames expected): the video is "
                "truncated or corrupt there",
            )
        return self._check_size(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), f"{self.path} frame {i}")

    def __getitem__(self, i: int) -> np.ndarray:
        i = self._index(i)
        if self._cap is None:
            self._cap = self._open()
            self._pos = 0
        if i != self._pos:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, float(i))
            self._pos = i
        img = self._decode(self._cap, i)
        self._pos = i + 1
        return img

    def __iter__(self) -> Iterator[np.ndarray]:
        cap = self._open()
        try:
            for i in range(self._n):
                yield self._decode(cap, i)
        finally:
            cap.release()

    def close(self) -> None:
        if self._cap is not None:
            self._cap.release()
            self._cap = None

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


# --------------------------------------------------------------------------------------
# The sequence
# --------------------------------------------------------------------------------------


@dataclass
class Sequence:
    """A loaded, validated sequence.

    Attributes:
        path: the sequence directory.
        name: ``sequence.json`` ``name``.
        fps: frames per second.
        image_size: ``(width, height)`` in pixels.
        num_frames: number of frames ``T``.
        camera: the camera in float64 (CPU).
        camera_dict: the raw camera, ``{"K": 3x3, "R": 3x3, "t": 3, "dist": 5}`` nested lists.
        initial_joints: ``(10, 3)`` float64, the pose of frame 0 in :data:`STANDARD_JOINTS` order.
        frames: lazy frame source, ``len == T``, items ``(H, W, 3)`` uint8 RGB.
        background: ``(H, W, 3)`` uint8 RGB empty scene, or ``None``.
        gt_joints: ``(T, 10, 3)`` float64 ground truth in :data:`STANDARD_JOINTS` order, NaN
            where unknown, or ``None``.
        video: the video file name relative to ``path``, or ``None`` for an image folder.
        metadata: the parsed ``sequence.json`` (extra keys included).
    """

    path: Path
    name: str
    fps: float
    image_size: tuple[int, int]
    num_frames: int
    camera: Camera
    camera_dict: dict[str, list]
    initial_joints: np.ndarray
    frames: FrameSource
    background: np.ndarray | None = None
    gt_joints: np.ndarray | None = None
    video: str | None = None
    metadata: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return self.num_frames

    def load_npz(self, filename: str) -> dict[str, np.ndarray]:
        """Load an extra ``.npz`` file of the sequence directory (e.g. ``"angles.npz"``)."""
        p = self.path / filename
        if not p.is_file():
            raise FileNotFoundError(f"{p}: no such file in sequence {self.name!r}")
        with np.load(p, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}

    def close(self) -> None:
        """Release the frame source's file handles."""
        self.frames.close()


# --------------------------------------------------------------------------------------
# Field validation
# --------------------------------------------------------------------------------------


def _require(d: Mapping[str, Any], key: str, file: Path | str, prefix: str = "") -> Any:
    if key not in d:
        raise _fail(file, f"missing required field {prefix}{key}")
    return d[key]


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _array(value: Any, shape: tuple[int, ...], file: Path | str, fieldname: str) -> np.ndarray:
    """Parse a nested list of finite numbers of a fixed shape."""
    want = "x".join(map(str, shape)) if len(shape) > 1 else f"{shape[0]} numbers"
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise _fail(file, f"{fieldname} must be {want}, got {value!r}") from None
    if a.shape != shape:
        got = "x".join(map(str, a.shape)) if a.ndim > 1 else f"{a.size} numbers"
        raise _fail(file, f"{fieldname} must be {want}, got {got}")
    if not np.all(np.isfinite(a)):
        raise _fail(file, f"{fieldname} must be finite, got {value!r}")
    return a


def _parse_camera(cam: Any, file: Path | str) -> dict[str, np.ndarray]:
    """Validate ``camera`` -> ``{"K": (3,3), "R": (3,3), "t": (3,), "dist": (5,)}`` float64."""
    if not isinstance(cam, Mapping):
        raise _fail(file, f"camera must be an object with K, R, t, got {type(cam).__name__}")
    K = _array(_require(cam, "K", file, "camera."), (3, 3), file, "camera.K")
    R = _array(_require(cam, "R", file, "camera."), (3, 3), file, "camera.R")
    t = _array(_require(cam, "t", file, "camera."), (3,), file, "camera.t")
    dist_raw = cam.get("dist")
    dist = np.zeros(5) if dist_raw is None else _array(dist_raw, (5,), file, "camera.dist")
    ortho = float(np.max(np.abs(R @ R.T - np.eye(3))))
    if ortho > _ROTATION_TOL:
        raise _fail(file, f"camera.R must be a rotation (R R^T = I), max |R R^T - I| = {ortho:.3g}")
    det = float(np.linalg.det(R))
    if abs(det - 1.0) > _ROTATION_TOL:
        raise _fail(file, f"camera.R must be a rotation with det +1, got det {det:.6g}")
    return {"K": K, "R": R, "t": t, "dist": dist}


def _positive_number(x: Any, file: Path | str, fieldname: str) -> float:
    if not _is_number(x) or not math.isfinite(x) or x <= 0:
        raise _fail(file, f"{fieldname} must be a positive number, got {x!r}")
    return float(x)


def _positive_int(x: Any, file: Path | str, fieldname: str) -> int:
    ok = (_is_number(x) and math.isfinite(x) and float(x).is_integer()) and x > 0
    if not ok:
        raise _fail(file, f"{fieldname} must be a positive integer, got {x!r}")
    return int(x)


def _parse_image_size(x: Any, file: Path | str) -> tuple[int, int]:
    if not isinstance(x, (list, tuple)) or len(x) != 2:
        raise _fail(file, f"image_size must be two positive integers [width, height], got {x!r}")
    try:
        return (_positive_int(x[0], file, "image_size"), _positive_int(x[1], file, "image_size"))
    except SequenceFormatError:
        raise _fail(
            file, f"image_size must be two positive integers [width, height], got {x!r}"
        ) from None


def _parse_joint_dict(d: Any, file: Path | str, fieldname: str) -> np.ndarray:
    """``{name: [x, y, z]}`` with all standard joints -> ``(10, 3)``; extra names ignored."""
    if not isinstance(d, Mapping):
        raise _fail(file, f"{fieldname} must be an object {{joint name: [x, y, z]}}, got {d!r}")
    out = np.empty((len(STANDARD_JOINTS), 3))
    for j, name in enumerate(STANDARD_JOINTS):
        if name not in d:
            raise _fail(
                file,
                f"{fieldname}.{name} missing (needs all standard joints: "
                f"{', '.join(STANDARD_JOINTS)})",
            )
        try:
            v = np.asarray(d[name], dtype=np.float64)
        except (TypeError, ValueError):
            v = np.full(0, np.nan)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise _fail(file, f"{fieldname}.{name} must be 3 finite numbers, got {d[name]!r}")
        out[j] = v
    return out


def _to_standard(joints3d: np.ndarray, names: SequenceABC[str]) -> np.ndarray:
    """``(T, J, 3)`` in ``names`` order -> ``(T, 10, 3)`` standard order, NaN where absent."""
    out = np.full((joints3d.shape[0], len(STANDARD_JOINTS), 3), np.nan)
    index = {}
    for j, n in enumerate(names):
        index.setdefault(str(n), j)
    for k, name in enumerate(STANDARD_JOINTS):
        if name in index:
            out[:, k] = joints3d[:, index[name]]
    return out


def _load_joints_npz(path: Path, num_frames: int) -> np.ndarray:
    """Read and validate ``joints3d.npz`` -> ``(T, 10, 3)`` float64 standard order."""
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as e:  # zipfile.BadZipFile, ValueError, OSError...
        raise _fail(path, f"cannot read npz ({type(e).__name__}: {e})") from None
    with z:
        for key in ("joints3d", "joint_names"):
            if key not in z.files:
                raise _fail(path, f"missing key {key!r} (found {sorted(z.files)})")
        try:
            j3 = z["joints3d"]
            names = z["joint_names"]
        except ValueError as e:  # e.g. an object array needing pickle
            raise _fail(path, f"joints3d/joint_names must be plain arrays ({e})") from None
    if j3.ndim != 3 or j3.shape[2] != 3 or j3.dtype.kind not in "fiu":
        raise _fail(
            path,
            f"joints3d must be a float array of shape (num_frames, J, 3), "
            f"got {j3.dtype} {tuple(j3.shape)}",
        )
    if names.ndim != 1 or names.dtype.kind not in "US" or names.shape[0] != j3.shape[1]:
        raise _fail(
            path,
            f"joint_names must be a string array of shape (J,) = ({j3.shape[1]},), "
            f"got {names.dtype} {tuple(names.shape)}",
        )
    if j3.shape[0] != num_frames:
        raise _fail(
            path,
            f"joints3d has {j3.shape[0]} frames but sequence.json num_frames is {num_frames}",
        )
    names = [n.decode() if isinstance(n, bytes) else str(n) for n in names.tolist()]
    return _to_standard(j3.astype(np.float64), names)


def _list_frame_files(frames_dir: Path) -> dict[int, Path]:
    found: dict[int, Path] = {}
    for p in frames_dir.iterdir():
        m = _FRAME_RE.match(p.name)
        if m is None or not p.is_file():
            continue
        i = int(m.group(1))
        if i in found:
            raise _fail(p, f"two files for frame {i}: {found[i].name} and {p.name}")
        found[i] = p
    return found


def _image_frames(root: Path, jf: Path, n: int, size: tuple[int, int]) -> ImageFolderFrames:
    frames_dir = root / "frames"
    if not frames_dir.is_dir():
        raise _fail(frames_dir, "frames directory missing (and sequence.json names no video)")
    found = _list_frame_files(frames_dir)
    if len(found) != n:
        raise _fail(jf, f"num_frames is {n}, but {frames_dir} holds {len(found)} frame files")
    for i in range(n):
        if i not in found:
            raise _fail(frames_dir / f"{i:06d}.png", f"frame {i} missing (num_frames is {n})")
    src = ImageFolderFrames([found[i] for i in range(n)], size)
    src[0]  # decode the first frame only: readable and of the declared image_size
    return src


def _open_video(path: Path) -> cv2.VideoCapture:
    """An open capture of ``path``, or :class:`SequenceFormatError` saying why not."""
    if not path.is_file():
        raise _fail(path, "video file not found")
    if path.stat().st_size == 0:
        raise _fail(path, "video file is empty (0 bytes)")
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise _fail(
            path,
            "unreadable video: OpenCV cannot open it (not a video file, a codec this OpenCV "
            "build lacks, or a truncated file: an MP4 cut short loses its index)",
        )
    return cap


def readable_frames(path: str | os.PathLike, n: float = math.inf) -> int:
    """How many of the first ``n`` frames of the video decode, read in order (all of its
    frames by default)."""
    cap = cv2.VideoCapture(str(path))
    try:
        k = 0
        while k < n and cap.read()[0]:
            k += 1
        return k
    finally:
        cap.release()


def _video_frames(root: Path, jf: Path, video: str, n: int, size: tuple[int, int]) -> VideoFrames:
    """The video's frames after checking, cheaply, that all ``n`` of them can be decoded.

    The container's frame count can lie (a truncated AVI keeps the count of its header), so
    besides frame 0 the last frame is decoded too (and, if that fails, all of them, to tell a
    missed seek from a truncated file); a frame that still fails mid-run ends tracking there
    (:func:`eetorch.inference.smc.track` keeps the frames before).
    """
    vpath = root / video
    if not vpath.is_file():
        raise _fail(jf, f"video file {vpath} not found")
    cap = _open_video(vpath)
    try:
        count = int(round(cap.get(cv2.CAP_PROP_FRAME_COUNT)))
        ok, img = cap.read()
        if not ok or img is None:
            if count == 0:
                raise _fail(vpath, "the video has no frames")
            raise _fail(
                vpath, "OpenCV cannot decode its first frame (corrupt, or a codec it lacks)"
            )
        if count <= 0:  # container without a frame count: count by grabbing (no decoding)
            count = 1
            while cap.grab():
                count += 1
        if count != n:
            raise _fail(jf, f"num_frames is {n}, but video {vpath.name} has {count} frames")
        if n > 1:
            cap.set(cv2.CAP_PROP_POS_FRAMES, float(n - 1))
            if not cap.read()[0]:  # truncated, or a seek that missed: decode them all to know
                readable = readable_frames(vpath, n)
                if readable < n:
                    raise _fail(
                        vpath,
                        f"only {readable} of the {n} frames its header declares can be decoded: "
                        "the file is truncated or corrupt",
                    )
    finally:
        cap.release()
    src = VideoFrames(vpath, n, size)
    src._check_size(cv2.cvtColor(img, cv2.COLOR_BGR2RGB), f"{vpath} frame 0")
    return src


def load_sequence(path: str | os.PathLike) -> Sequence:
    """Load and validate a sequence directory.

    Args:
        path: the sequence directory (holding ``sequence.json``).

    Returns:
        The :class:`Sequence`; frames are read lazily.

    Raises:
        SequenceFormatError: anything that breaks the format, naming the file and the field.
    """
    root = Path(path)
    jf = root / "sequence.json"
    if not jf.is_file():
        raise _fail(jf, "file not found (a sequence directory needs sequence.json)")
    try:
        meta = json.loads(jf.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise _fail(jf, f"invalid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise _fail(jf, f"top level must be a JSON object, got {type(meta).__name__}")

    fmt = _require(meta, "format", jf)
    if fmt != FORMAT_VERSION:
        raise _fail(jf, f"format must be {FORMAT_VERSION!r}, got {fmt!r}")
    name = _require(meta, "name", jf)
    if not isinstance(name, str):
        raise _fail(jf, f"name must be a string, got {name!r}")
    fps = _positive_number(_require(meta, "fps", jf), jf, "fps")
    size = _parse_image_size(_require(meta, "image_size", jf), jf)
    n = _positive_int(_require(meta, "num_frames", jf), jf, "num_frames")
    cam = _parse_camera(_require(meta, "camera", jf), jf)
    video = meta.get("video")
    if video is not None and (not isinstance(video, str) or not video):
        raise _fail(jf, f"video must be null or a relative path, got {video!r}")

    frames = _video_frames(root, jf, video, n, size) if video else _image_frames(root, jf, n, size)

    background = None
    bp = root / "background.png"
    if bp.exists():
        background = _read_image(bp)
        if background is None:
            raise _fail(bp, "background is not a readable image")
        w, h = size
        if background.shape[:2] != (h, w):
            raise _fail(
                bp,
                f"background size {background.shape[1]}x{background.shape[0]} does not match "
                f"image_size {w}x{h} in sequence.json",
            )

    gt = None
    npz = root / "joints3d.npz"
    if npz.exists():
        gt = _load_joints_npz(npz, n)

    init_raw = meta.get("initial_pose")
    if init_raw is not None:
        if not isinstance(init_raw, Mapping):
            raise _fail(jf, f"initial_pose must be an object with joints3d, got {init_raw!r}")
        j = _require(init_raw, "joints3d", jf, "initial_pose.")
        initial = _parse_joint_dict(j, jf, "initial_pose.joints3d")
    elif gt is None:
        raise _fail(jf, "initial_pose missing, and there is no joints3d.npz to take frame 0 from")
    else:
        bad = [
            STANDARD_JOINTS[k]
            for k in range(len(STANDARD_JOINTS))
            if not np.isfinite(gt[0, k]).all()
        ]
        if bad:
            raise _fail(
                npz,
                "joints3d frame 0 must give all standard joints (sequence.json has no "
                f"initial_pose); missing or NaN: {', '.join(bad)}",
            )
        initial = gt[0].copy()

    camera = Camera.from_arrays(
        cam["K"], cam["R"], cam["t"], cam["dist"], image_size=size, dtype=torch.float64
    )
    return Sequence(
        path=root,
        name=name,
        fps=fps,
        image_size=size,
        num_frames=n,
        camera=camera,
        camera_dict={k: v.tolist() for k, v in cam.items()},
        initial_joints=initial,
        frames=frames,
        background=background,
        gt_joints=gt,
        video=video,
        metadata=meta,
    )


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def _atomic_write_bytes(path: Path, write) -> None:
    """Write through ``write(fileobj)`` into a temp file beside ``path``, then rename it."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _check_image(img: Any, what: str) -> np.ndarray:
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
        raise ValueError(f"{what} must be an (H, W, 3) uint8 RGB array, got {a.dtype} {a.shape}")
    return a


def _write_image(path: Path, rgb: np.ndarray) -> None:
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if path.suffix.lower() in (".jpg", ".jpeg") else []
    if not cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), params):
        raise OSError(f"{path}: OpenCV could not write the image")


def _initial_dict(initial_joints: Any, where: str) -> dict[str, list[float]]:
    if isinstance(initial_joints, Mapping):
        arr = _parse_joint_dict(initial_joints, where, "initial_joints")
    else:
        arr = np.asarray(initial_joints, dtype=np.float64)
        if arr.shape != (len(STANDARD_JOINTS), 3) or not np.all(np.isfinite(arr)):
            raise ValueError(
                f"{where}: initial_joints must be a finite (10, 3) array in STANDARD_JOINTS "
                f"order or a dict, got shape {arr.shape}"
            )
    return {name: arr[k].tolist() for k, name in enumerate(STANDARD_JOINTS)}


def _remove_previous(root: Path, names: Iterable[str]) -> None:
    for n in names:
        p = root / n
        if p.is_file():
            p.unlink()
    fd = root / "frames"
    if fd.is_dir():
        for p in fd.iterdir():
            if _FRAME_RE.match(p.name) and p.is_file():
                p.unlink()


def write_sequence(
    path: str | os.PathLike,
    *,
    name: str,
    fps: float,
    camera: Mapping[str, Any],
    frames: Iterable[np.ndarray],
    background: np.ndarray | None = None,
    joints3d: np.ndarray | None = None,
    joint_names: SequenceABC[str] | None = None,
    initial_joints: Mapping[str, Any] | np.ndarray | None = None,
    video: str | None = None,
    extra_npz: Mapping[str, np.ndarray | Mapping[str, np.ndarray]] | None = None,
    frame_format: str = "png",
    overwrite: bool = False,
) -> Path:
    """Write a sequence directory, streaming the frames (one in memory at a time).

    Args:
        path: the sequence directory (created if needed).
        name: sequence name.
        fps: frames per second.
        camera: ``{"K": 3x3, "R": 3x3, "t": 3, "dist": 5 (optional)}`` lists or arrays.
        frames: iterable of ``(H, W, 3)`` uint8 RGB frames, all of one size; ``image_size``
            and ``num_frames`` are taken from them.
        background: ``(H, W, 3)`` uint8 RGB empty scene, written as ``background.png``.
        joints3d: ``(T, J, 3)`` ground truth in metres (NaN where unknown) -> ``joints3d.npz``.
        joint_names: ``(J,)`` names for ``joints3d``; defaults to :data:`STANDARD_JOINTS`
            when ``J == 10``.
        initial_joints: the pose of frame 0, ``{name: [x, y, z]}`` with all standard joints or
            a ``(10, 3)`` array in standard order; ``None`` omits ``initial_pose`` (frame 0 of
            ``joints3d`` is then used, and must give all ten joints).
        video: e.g. ``"video.mp4"``: write the frames as one video (OpenCV ``mp4v``) instead
            of ``frames/NNNNNN.png``. Lossy: decoded frames differ slightly.
        extra_npz: extra files, ``{"angles.npz": {"theta": array, ...}}``; a bare array value
            is stored under its file's stem (``{"angles": a}`` -> ``angles.npz`` key ``angles``).
        frame_format: ``"png"`` or ``"jpg"`` for image frames.
        overwrite: replace an existing sequence in ``path`` (only files of the format and the
            given extra files are removed); otherwise an existing one raises.

    Returns:
        ``path`` as a :class:`~pathlib.Path`.

    Raises:
        ValueError: invalid inputs (camera, shapes, frame sizes, counts).
        FileExistsError: ``path`` already holds a sequence and ``overwrite`` is false.
    """
    root = Path(path)
    jf = root / "sequence.json"
    where = str(jf)
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}: name must be a non-empty string, got {name!r}")
    fps = _positive_number(fps, where, "fps")
    cam = _parse_camera(camera, where)
    if frame_format.lower() not in ("png", "jpg", "jpeg"):
        raise ValueError(f"frame_format must be 'png' or 'jpg', got {frame_format!r}")
    if video is not None and (Path(video).is_absolute() or not video):
        raise ValueError(f"video must be a file name relative to {root}, got {video!r}")

    j3 = None
    if joints3d is not None:
        j3 = np.asarray(joints3d, dtype=np.float64)
        if j3.ndim != 3 or j3.shape[2] != 3:
            raise ValueError(f"joints3d must have shape (T, J, 3), got {j3.shape}")
        if joint_names is None:
            if j3.shape[1] != len(STANDARD_JOINTS):
                raise ValueError(f"joint_names is required for joints3d with J={j3.shape[1]}")
            joint_names = STANDARD_JOINTS
        joint_names = [str(n) for n in joint_names]
        if len(joint_names) != j3.shape[1]:
            raise ValueError(f"joint_names has {len(joint_names)} names, joints3d J={j3.shape[1]}")
        if hasattr(frames, "__len__") and len(frames) != j3.shape[0]:  # type: ignore[arg-type]
            raise ValueError(f"joints3d has {j3.shape[0]} frames, frames has {len(frames)}")  # type: ignore[arg-type]
    if initial_joints is not None:
        init = _initial_dict(initial_joints, where)
    elif j3 is None:
        raise ValueError(f"{where}: give initial_joints or joints3d (frame 0 is the initial pose)")
    else:
        gt0 = _to_standard(j3[:1], joint_names)[0]
        if not np.all(np.isfinite(gt0)):
            raise ValueError(
                f"{where}: initial_joints omitted, so joints3d frame 0 must give all ten "
                "standard joints"
            )
        init = None

    extra_files: dict[str, dict[str, np.ndarray]] = {}
    for fname, val in (extra_npz or {}).items():
        fname = fname if fname.endswith(".npz") else f"{fname}.npz"
        if fname in ("joints3d.npz",) or "/" in fname or "\\" in fname:
            raise ValueError(f"extra_npz file name {fname!r} is reserved or not a plain name")
        extra_files[fname] = (
            {k: np.asarray(v) for k, v in val.items()}
            if isinstance(val, Mapping)
            else {Path(fname).stem: np.asarray(val)}
        )

    own_files = ["sequence.json", "background.png", "joints3d.npz", *extra_files]
    if video:
        own_files.append(video)
    root.mkdir(parents=True, exist_ok=True)
    fdir = root / "frames"
    existing = jf.exists() or (
        fdir.is_dir() and any(_FRAME_RE.match(p.name) for p in fdir.iterdir())
    )
    if existing:
        if not overwrite:
            raise FileExistsError(f"{root}: already holds a sequence (pass overwrite=True)")
        _remove_previous(root, own_files)

    ext = "jpg" if frame_format.lower() in ("jpg", "jpeg") else "png"
    if not video:
        fdir.mkdir(exist_ok=True)
    writer = None
    size = None
    n = 0
    try:
        for i, frame in enumerate(frames):
            img = _check_image(frame, f"frame {i}")
            if size is None:
                size = (img.shape[1], img.shape[0])
                if video:
                    writer = cv2.VideoWriter(
                        str(root / video), cv2.VideoWriter_fourcc(*"mp4v"), fps, size
                    )
                    if not writer.isOpened():
                        raise OSError(f"{root / video}: OpenCV cannot open a video writer")
            elif (img.shape[1], img.shape[0]) != size:
                raise ValueError(
                    f"frame {i} is {img.shape[1]}x{img.shape[0]}, frame 0 is {size[0]}x{size[1]}"
                )
            if writer is not None:
                writer.write(cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
            else:
                _write_image(fdir / f"{i:06d}.{ext}", img)
            n += 1
    finally:
        if writer is not None:
            writer.release()
    if size is None:
        raise ValueError("frames is empty: a sequence needs at least one frame")
    if j3 is not None and j3.shape[0] != n:
        raise ValueError(f"joints3d has {j3.shape[0]} frames, but {n} frames were written")

    if background is not None:
        bg = _check_image(background, "background")
        if (bg.shape[1], bg.shape[0]) != size:
            raise ValueError(
                f"background is {bg.shape[1]}x{bg.shape[0]}, frames are {size[0]}x{size[1]}"
            )
        _write_image(root / "background.png", bg)
    if j3 is not None:
        names_arr = np.asarray(joint_names, dtype=str)
        _atomic_write_bytes(
            root / "joints3d.npz", lambda f: np.savez(f, joints3d=j3, joint_names=names_arr)
        )
    for fname, arrays in extra_files.items():
        _atomic_write_bytes(root / fname, lambda f, a=arrays: np.savez(f, **a))

    meta: dict[str, Any] = {
        "format": FORMAT_VERSION,
        "name": name,
        "fps": fps,
        "image_size": [int(size[0]), int(size[1])],
        "num_frames": n,
        "video": video,
        "camera": {k: v.tolist() for k, v in cam.items()},
    }
    if init is not None:
        meta["initial_pose"] = {"joints3d": init}
    text = json.dumps(meta, indent=2, allow_nan=False)
    _atomic_write_bytes(jf, lambda f: f.write(text.encode("utf-8")))
    return root


def write_results(
    outdir: str | os.PathLike,
    joints3d: np.ndarray,
    joint_names: SequenceABC[str],
    metrics: Mapping[str, Any],
) -> Path:
    """Write ``poses.npz`` and ``metrics.json`` of one tracking run, atomically.

    Both files are first written to temporary files in ``outdir`` and then renamed, so a
    failure (e.g. a metric that is not JSON-serialisable) never leaves half-written results.

    Args:
        outdir: the run's output directory (created if needed).
        joints3d: ``(T, J, 3)`` estimated joints in the world frame; frame 0 is the initial pose.
        joint_names: ``(J,)`` joint names.
        metrics: at least :data:`REQUIRED_METRIC_KEYS`; NaN/inf become ``null``.

    Returns:
        ``outdir`` as a :class:`~pathlib.Path`.
    """
    out = Path(outdir)
    j3 = np.asarray(joints3d, dtype=np.float64)
    names = [str(n) for n in joint_names]
    if j3.ndim != 3 or j3.shape[2] != 3:
        raise ValueError(f"joints3d must have shape (T, J, 3), got {j3.shape}")
    if len(names) != j3.shape[1]:
        raise ValueError(f"joint_names has {len(names)} names, joints3d J={j3.shape[1]}")
    missing = [k for k in REQUIRED_METRIC_KEYS if k not in metrics]
    if missing:
        raise ValueError(f"metrics is missing required keys: {', '.join(missing)}")
    if metrics["num_frames"] != j3.shape[0]:
        raise ValueError(
            f"metrics num_frames is {metrics['num_frames']}, joints3d has {j3.shape[0]} frames"
        )
    text = json.dumps(to_jsonable(dict(metrics)), indent=2, allow_nan=False)  # fails before I/O
    out.mkdir(parents=True, exist_ok=True)
    names_arr = np.asarray(names, dtype=str)
    tmps: list[str] = []
    try:
        for fname, write in (
            ("poses.npz", lambda f: np.savez(f, joints3d=j3, joint_names=names_arr)),
            ("metrics.json", lambda f: f.write(text.encode("utf-8"))),
        ):
            try:
                fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{fname}.", suffix=".tmp")
                tmps.append(tmp)
                with os.fdopen(fd, "wb") as f:
                    write(f)
            except OSError as err:  # a full disk: one line naming the file
                raise WriteError(out / fname, err) from err
        os.replace(tmps[0], out / "poses.npz")
        os.replace(tmps[1], out / "metrics.json")
    finally:
        for tmp in tmps:
            if os.path.exists(tmp):
                os.unlink(tmp)
    return out


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays to plain python, non-finite floats to ``None``."""
    if isinstance(x, Mapping):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return float(x) if math.isfinite(float(x)) else None
    return x
