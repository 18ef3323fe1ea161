"""Camera calibration files: OpenCV FileStorage, plain JSON, Pose2Sim/anipose TOML and
HumanEva's ``.cal``.

Formats (chosen by extension, or by the first characters for other extensions):

- ``.yml`` / ``.yaml`` / ``.xml``, and ``.json`` holding ``opencv-matrix`` nodes: OpenCV
  FileStorage (read with :class:`cv2.FileStorage`), keys as OpenCV's calibration sample
  writes them (``camera_matrix``, ``distortion_coefficients``, ``image_width``,
  ``image_height``), or the short names below. Plain YAML without the ``%YAML`` header is read
  by FileStorage too.
- other ``.json``: a plain object ``{"K": 3x3, "dist": [...], "R": 3x3 or Rodrigues 3,
  "t": [...], "image_size": [w, h]}``.
- ``.cal``: HumanEva's ``Calibration_Data/C1.cal`` ...: 22 numbers, one per line, as
  Bouguet's Camera Calibration Toolbox names them: ``fc`` (fx, fy), ``cc`` (cx, cy),
  ``alpha_c`` (skew, ``K[0, 1] = alpha_c fx``), ``kc`` (k1 k2 p1 p2 k3), ``Rc`` (3x3 row by
  row, world to camera), ``Tc`` (millimetres, converted to metres). No image size in the file
  (HumanEva-I's videos are 640 x 480).
- ``.toml``: the Pose2Sim / anipose layout, one table per camera::

      [cam_01]
      name = "cam_01"
      size = [ 1088.0, 1920.0]              # [width, height] pixels
      matrix = [ [ fx, 0, cx], [ 0, fy, cy], [ 0, 0, 1]]
      distortions = [ k1, k2, p1, p2]
      rotation = [ rx, ry, rz]              # Rodrigues vector, world to camera
      translation = [ tx, ty, tz]           # metres, world to camera
      fisheye = false

      [metadata]                            # skipped
      adjusted = false

Any of these files may hold one camera (the keys at the top level) or several (one table or
object per camera, each with its own keys; a ``metadata`` table is skipped). Accepted key
names, first match wins:

============  =====================================================================
field         keys
============  =====================================================================
intrinsics    ``K``, ``camera_matrix``, ``matrix``
distortion    ``dist``, ``D``, ``distortion_coefficients``, ``distortions``
              (4 or 5 numbers ``k1 k2 p1 p2 [k3]``; longer only with trailing zeros)
rotation      ``R``, ``rvec``, ``rotation`` (3x3 matrix or Rodrigues 3-vector)
translation   ``t``, ``tvec``, ``translation`` (3 numbers, metres)
image size    ``image_size`` or ``size`` ([width, height]), or ``image_width`` and
              ``image_height``
============  =====================================================================

All cameras map world to camera as the sequence format does: ``x_c = R @ X + t``. A file
without rotation and translation gives ``R = I``, ``t = 0`` and
:attr:`Calibration.has_extrinsics` false, so that the caller can place the camera itself.

Every malformed file (unreadable, missing key, wrong shape such as a 2x2 matrix, non-finite
numbers, a matrix that is not a rotation, a fisheye model) raises :class:`CalibrationError`
(an :class:`~eetorch.errors.InputError`) naming the file, the camera and the field.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch

from eetorch.camera import Camera
from eetorch.data.sequence import SequenceFormatError, _array, _parse_camera
from eetorch.errors import InputError

__all__ = [
    "Calibration",
    "CalibrationError",
    "read_calibration",
    "read_calibrations",
    "read_camera",
    "read_cameras",
]

_K_KEYS = ("K", "camera_matrix", "matrix")
_DIST_KEYS = ("dist", "D", "distortion_coefficients", "distortions")
_R_KEYS = ("R", "rvec", "rotation")
_T_KEYS = ("t", "tvec", "translation")
_SKIP_SECTIONS = ("metadata",)
_ASPECT_TOL = 0.01


class CalibrationError(InputError):
    """A calibration file is unreadable or malformed; the message names file, camera, field."""


@dataclass(frozen=True)
class Calibration:
    """One calibrated camera of a calibration file.

    Attributes:
        name: the camera's name (its ``name`` key, else its table / object key, else the
            file's stem for a single-camera file).
        camera: the camera, float64 on the CPU. Its ``image_size`` is the file's, else the
            one passed to the reader, else ``(2 cx + 1, 2 cy + 1)`` rounded (the principal
            point taken as the image centre).
        image_size: ``(width, height)`` as stated in the file, or ``None``.
        has_extrinsics: the file gives the camera's rotation and translation (else
            ``R = I``, ``t = 0``).
        source: the calibration file.
    """

    name: str
    camera: Camera
    image_size: tuple[int, int] | None
    has_extrinsics: bool
    source: Path

    def camera_dict(self) -> dict[str, list]:
        """``{"K": 3x3, "R": 3x3, "t": 3, "dist": 5}`` nested lists, as ``sequence.json`` and
        :func:`~eetorch.data.write_sequence` take them."""
        c = self.camera
        return {k: getattr(c, k).tolist() for k in ("K", "R", "t", "dist")}

    def for_image_size(self, image_size: tuple[int, int] | None) -> Camera:
        """The camera for images of ``image_size`` ``(width, height)``: scaled
        (:meth:`Camera.scaled`) when the file states another size of the same aspect ratio
        (calibrated at full resolution, a video at half); ``None``: :attr:`camera`.

        Raises:
            CalibrationError: the file states a size of another aspect ratio.
        """
        return _fit_size(self, image_size)


# --------------------------------------------------------------------------------------
# Reading files into plain Python
# --------------------------------------------------------------------------------------


def _fs_node(node: cv2.FileNode) -> Any:
    """A FileStorage node -> numbers, strings, lists, dicts or numpy arrays (matrices)."""
    if node.isNone():
        return None
    if node.isInt() or node.isReal():
        return node.real()
    if node.isString():
        return node.string()
    if node.isSeq():
        return [_fs_node(node.at(i)) for i in range(node.size())]
    if node.isMap():
        mat = node.mat()
        if mat is not None:
            return np.asarray(mat, dtype=np.float64)
        return {k: _fs_node(node.getNode(k)) for k in node.keys()}
    return None


def _read_filestorage(path: Path) -> dict[str, Any]:
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as e:
        cause = e.__cause__ if isinstance(e, SystemError) and e.__cause__ else e
        msg = str(cause).strip().splitlines()[-1] if str(cause).strip() else type(e).__name__
        raise CalibrationError(f"{path}: not a readable OpenCV FileStorage file ({msg})") from None
    try:
        if not fs.isOpened():
            raise CalibrationError(f"{path}: OpenCV FileStorage cannot open the file")
        root = fs.root()
        if not root.isMap():
            raise CalibrationError(f"{path}: the file must hold a map of camera fields")
        return {k: _fs_node(root.getNode(k)) for k in root.keys()}
    finally:
        fs.release()


def _toml_module(path: Path):
    """The stdlib ``tomllib`` (Python >= 3.11), else the ``tomli`` backport."""
    try:
        import tomllib as toml
    except ImportError:  # Python 3.10
        try:
            import tomli as toml
        except ImportError:
            raise CalibrationError(
                f"{path}: reading TOML needs Python >= 3.11 or the tomli package"
            ) from None
    return toml


def _read_file(path: Path) -> dict[str, Any]:
    """Parse a calibration file into a dict (format by extension, else by content)."""
    if not path.is_file():
        raise CalibrationError(f"{path}: calibration file not found")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        raise CalibrationError(f"{path}: cannot read the file as text ({e})") from None
    ext = path.suffix.lower()
    head = text.lstrip()[:16]
    if ext == ".cal":
        return _read_humaneva_cal(path, text)
    if ext not in (".yml", ".yaml", ".xml", ".json", ".toml"):
        if head.startswith("{"):
            ext = ".json"
        elif head.startswith("["):
            ext = ".toml"
        else:
            ext = ".yml"
    if ext == ".toml":
        toml = _toml_module(path)
        try:
            data: Any = toml.loads(text)
        except toml.TOMLDecodeError as e:
            raise CalibrationError(f"{path}: not a valid TOML file ({e})") from None
    elif ext == ".json" and "opencv-matrix" not in text:
        try:
            data = json.loads(text)
        except json.JSONDecodeError as e:
            raise CalibrationError(f"{path}: not a valid JSON file ({e})") from None
    else:
        data = _read_filestorage(path)
    if not isinstance(data, Mapping) or not data:
        raise CalibrationError(f"{path}: the file must hold camera fields or camera tables")
    return dict(data)


_HUMANEVA_CAL = (("fc", 2), ("cc", 2), ("alpha_c", 1), ("kc", 5), ("Rc", 9), ("Tc", 3))


def _read_humaneva_cal(path: Path, text: str) -> dict[str, Any]:
    """HumanEva's ``Calibration_Data/*.cal``: 22 numbers, one per line, in the order of
    Bouguet's Camera Calibration Toolbox (which made them): ``fc`` (2), ``cc`` (2),
    ``alpha_c`` (skew), ``kc`` (5, OpenCV's order), ``Rc`` (9, row by row, world to camera),
    ``Tc`` (3, millimetres, the mocap's unit)."""
    values = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        for tok in line.split():
            try:
                values.append(float(tok))
            except ValueError:
                raise CalibrationError(
                    f"{path}: line {lineno}: {tok!r} is not a number (a HumanEva .cal file "
                    "holds numbers only)"
                ) from None
    need = sum(n for _, n in _HUMANEVA_CAL)
    if len(values) != need:
        layout = ", ".join(f"{k} {n}" for k, n in _HUMANEVA_CAL)
        raise CalibrationError(
            f"{path}: a HumanEva .cal file holds {need} numbers ({layout}), got {len(values)}"
        )
    f: dict[str, np.ndarray] = {}
    i = 0
    for key, n in _HUMANEVA_CAL:
        f[key] = np.asarray(values[i : i + n])
        i += n
    (fx, fy), (cx, cy), skew = f["fc"], f["cc"], float(f["alpha_c"][0])
    K = [[fx, skew * fx, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]]
    R = f["Rc"].reshape(3, 3).tolist()
    return {"K": K, "dist": f["kc"].tolist(), "R": R, "t": (f["Tc"] / 1000.0).tolist()}


# --------------------------------------------------------------------------------------
# One camera's fields
# --------------------------------------------------------------------------------------


def _get(entry: Mapping[str, Any], keys: tuple[str, ...]) -> tuple[str | None, Any]:
    for k in keys:
        if k in entry and entry[k] is not None:
            return k, entry[k]
    return None, None


def _numbers(value: Any, where: str, field: str) -> np.ndarray:
    """A flat float64 array of finite numbers (any nesting), or a CalibrationError."""
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CalibrationError(f"{where}: {field} must be numbers, got {value!r}") from None
    if not np.all(np.isfinite(a)):
        raise CalibrationError(f"{where}: {field} must be finite, got {a.ravel().tolist()}")
    return a


def _fixed(value: Any, shape: tuple[int, ...], where: str, field: str) -> np.ndarray:
    """:func:`eetorch.data.sequence._array` with a CalibrationError."""
    if isinstance(value, np.ndarray) and len(shape) == 1:
        value = value.reshape(-1)  # OpenCV writes vectors as n x 1 matrices
    try:
        return _array(np.asarray(value).tolist(), shape, where, field)
    except SequenceFormatError as e:
        raise CalibrationError(str(e)) from None


def _distortion(value: Any, where: str, field: str) -> np.ndarray:
    d = _numbers(value, where, field).reshape(-1)
    if d.size < 4 or (d.size > 5 and np.any(d[5:] != 0)):
        raise CalibrationError(
            f"{where}: {field} must be 4 or 5 numbers (k1 k2 p1 p2 [k3]; higher-order "
            f"models are not supported), got {d.size}: {d.tolist()}"
        )
    out = np.zeros(5)
    out[: min(5, d.size)] = d[:5]
    return out


def _rotation(value: Any, where: str, field: str) -> np.ndarray:
    a = _numbers(value, where, field)
    if a.size == 3:
        R, _ = cv2.Rodrigues(a.reshape(3, 1))
        return R
    if a.size == 9 and a.ndim == 2:
        return a
    raise CalibrationError(
        f"{where}: {field} must be a 3x3 rotation matrix or a Rodrigues 3-vector, got shape "
        f"{'x'.join(map(str, a.shape)) or 'scalar'}"
    )


def _size_int(x: Any, where: str, field: str) -> int:
    ok = isinstance(x, (int, float)) and not isinstance(x, bool)
    if not ok or not np.isfinite(x) or x <= 0 or not float(x).is_integer():
        raise CalibrationError(f"{where}: {field} must be a positive integer, got {x!r}")
    return int(x)


def _image_size(entry: Mapping[str, Any], where: str) -> tuple[int, int] | None:
    key, v = _get(entry, ("image_size", "size"))
    if key is not None:
        a = np.asarray(v, dtype=object).reshape(-1).tolist() if not isinstance(v, str) else v
        if not isinstance(a, list) or len(a) != 2:
            raise CalibrationError(f"{where}: {key} must be [width, height], got {v!r}")
        return (_size_int(a[0], where, key), _size_int(a[1], where, key))
    if "image_width" in entry or "image_height" in entry:
        w = _size_int(entry.get("image_width"), where, "image_width")
        h = _size_int(entry.get("image_height"), where, "image_height")
        return (w, h)
    return None


def _parse_entry(
    entry: Mapping[str, Any], path: Path, name: str, image_size: tuple[int, int] | None
) -> Calibration:
    where = f"{path}: camera {name!r}"
    if entry.get("fisheye") in (True, 1):
        raise CalibrationError(f"{where}: fisheye = true, only the pinhole model is supported")
    kk, kv = _get(entry, _K_KEYS)
    if kk is None:
        raise CalibrationError(f"{where}: missing intrinsics ({' or '.join(_K_KEYS)})")
    K = _fixed(kv, (3, 3), where, kk)
    dk, dv = _get(entry, _DIST_KEYS)
    dist = np.zeros(5) if dk is None else _distortion(dv, where, dk)
    rk, rv = _get(entry, _R_KEYS)
    tk, tv = _get(entry, _T_KEYS)
    if (rk is None) != (tk is None):
        have, lack, what = (rk, _T_KEYS, "translation") if tk is None else (tk, _R_KEYS, "rotation")
        raise CalibrationError(f"{where}: {have} given but no {what} ({' or '.join(lack)})")
    if rk is None:
        R, t = np.eye(3), np.zeros(3)
    else:
        R = _rotation(rv, where, rk)
        t = _fixed(tv, (3,), where, tk)
    try:
        cam = _parse_camera({"K": K, "R": R, "t": t, "dist": dist}, where)
    except SequenceFormatError as e:
        raise CalibrationError(str(e).replace("camera.R", rk or "R")) from None
    if K[0, 0] <= 0 or K[1, 1] <= 0 or np.any(K[2] != (0.0, 0.0, 1.0)):
        raise CalibrationError(
            f"{where}: {kk} must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0, "
            f"got {K.tolist()}"
        )
    size = _image_size(entry, where)
    use = size or image_size or (round(2 * K[0, 2] + 1), round(2 * K[1, 2] + 1))
    camera = Camera.from_arrays(
        cam["K"], cam["R"], cam["t"], cam["dist"], image_size=use, dtype=torch.float64
    )
    return Calibration(name, camera, size, rk is not None, path)


def _is_camera(d: Any) -> bool:
    return isinstance(d, Mapping) and any(k in d for k in _K_KEYS)


# --------------------------------------------------------------------------------------
# Public readers
# --------------------------------------------------------------------------------------


def read_calibrations(path: str | os.PathLike) -> dict[str, Calibration]:
    """Every camera of a calibration file, ordered by camera name.

    Args:
        path: the calibration file (see the module docstring for the formats).

    Returns:
        ``{name: Calibration}`` sorted by name.

    Raises:
        CalibrationError: the file is missing, unreadable or malformed (the message names
            the file, the camera and the field).
    """
    p = Path(path)
    data = _read_file(p)
    if _is_camera(data):
        entries = {str(data.get("name") or p.stem): data}
    else:
        entries = {}
        for key, val in data.items():
            if key in _SKIP_SECTIONS:
                continue
            if not isinstance(val, Mapping):
                raise CalibrationError(
                    f"{p}: {key!r} is neither a camera field ({', '.join(_K_KEYS)} ...) nor a "
                    "camera table"
                )
            if not _is_camera(val):
                raise CalibrationError(
                    f"{p}: camera {key!r}: missing intrinsics ({' or '.join(_K_KEYS)})"
                )
            name = str(val.get("name") or key)
            if name in entries:
                raise CalibrationError(f"{p}: camera name {name!r} appears twice")
            entries[name] = val
        if not entries:
            raise CalibrationError(f"{p}: no camera found (only {', '.join(map(repr, data))})")
    return {n: _parse_entry(entries[n], p, n, None) for n in sorted(entries)}


def read_calibration(path: str | os.PathLike, name: str | None = None) -> Calibration:
    """One camera of a calibration file: the only one, or the one called ``name``.

    Raises:
        CalibrationError: malformed file; ``name`` not in the file; no ``name`` given for a
            file with several cameras (the message lists the available names).
    """
    cals = read_calibrations(path)
    if name is None:
        if len(cals) == 1:
            return next(iter(cals.values()))
        raise CalibrationError(
            f"{path}: holds {len(cals)} cameras ({', '.join(cals)}); name the one to use"
        )
    if str(name) not in cals:
        raise CalibrationError(f"{path}: no camera named {name!r} (available: {', '.join(cals)})")
    return cals[str(name)]


def _fit_size(cal: Calibration, image_size: tuple[int, int] | None) -> Camera:
    """The camera for images of ``image_size``: scaled when the file states another size of
    the same aspect ratio (a calibration at full resolution, a video at half)."""
    cam = cal.camera
    if image_size is None:
        return cam
    w, h = int(image_size[0]), int(image_size[1])
    if cal.image_size is None:
        return replace(cam, image_size=(w, h))
    cw, ch = cal.image_size
    if (cw, ch) == (w, h):
        return cam
    fx, fy = w / cw, h / ch
    if abs(fx - fy) > _ASPECT_TOL * max(fx, fy):
        raise CalibrationError(
            f"{cal.source}: camera {cal.name!r} was calibrated at {cw}x{ch}, the images are "
            f"{w}x{h} (another aspect ratio: the calibration does not apply)"
        )
    scaled = cam.scaled(fx)
    return replace(scaled, image_size=(w, h))


def read_cameras(
    path: str | os.PathLike, image_size: tuple[int, int] | None = None
) -> dict[str, Camera]:
    """Every camera of a calibration file as a :class:`~eetorch.camera.Camera` (float64),
    ordered by name.

    Args:
        path: the calibration file.
        image_size: ``(width, height)`` of the images the cameras will see; a camera
            calibrated at another size of the same aspect ratio is scaled to it
            (:meth:`Camera.scaled`), another aspect ratio raises. ``None``: the file's size.
    """
    return {n: _fit_size(c, image_size) for n, c in read_calibrations(path).items()}


def read_camera(
    path: str | os.PathLike,
    name: str | None = None,
    image_size: tuple[int, int] | None = None,
) -> Camera:
    """The one camera of a calibration file, or the one called ``name`` (float64, CPU).

    Args:
        path: the calibration file.
        name: the camera's name; required when the file holds several.
        image_size: see :func:`read_cameras`.

    Raises:
        CalibrationError: malformed file, unknown or missing ``name`` (the message lists the
            available names), or an image size of another aspect ratio.
    """
    return _fit_size(read_calibration(path, name), image_size)
