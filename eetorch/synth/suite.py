"""Rendering benchmark sequences in the shared sequence format, one or a whole suite.

:func:`render_sequence` turns joint angles (an exercise of :mod:`eetorch.synth.motions` or
any ``theta (T, D)``) into a sequence directory: the frames, ``background.png`` (the exact
empty scene), ``joints3d.npz`` (the ten standard joints, world frame), ``angles.npz``
(eetorch's own ground truth: ``theta``, ``dof_names``, bone lengths), ``synth.json`` (the
generator's settings) and ``sequence.json`` with the camera and the initial pose.

The camera is a perspective camera in front of the subject (the subject faces it), at
``camera_distance`` metres from the pelvis (its nearest position during the sequence)
and ``camera_height`` metres above the floor, looking at the
centre of the space the figure occupies during the sequence and, by default, of its
reach with both arms raised overhead; its focal length makes all of that fit in the
image with a margin. It is the same for every size up to the pixel scale.

Everything is deterministic from ``seed``: the wardrobe, the background, the sensor noise,
the illumination drift's phase and the exercises' secondary motion.
"""

from __future__ import annotations

import json
import logging
import math
import time
import zlib
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.data.sequence import STANDARD_JOINTS, write_sequence
from eetorch.synth.figure import FigureSequence, FigureShape, build_figure
from eetorch.synth.motions import EXERCISES, make_motion
from eetorch.synth.render import RenderResult, render_frame
from eetorch.synth.scene import (
    DEFAULT_LIGHT_DIR,
    default_materials,
    illumination_gain,
    make_background,
)

log = logging.getLogger(__name__)

GENERATOR_VERSION = "synth-1"
"""Version of the sequence generator (motions, figure, camera, rendering settings)."""

LARGE_EXERCISES: tuple[str, ...] = ("shoulder_abduction", "arm_circles", "waving")
"""Exercises that :func:`write_suite` also renders at the large size by default."""

DEFAULT_BVH = "cmu_131_01.bvh"


# ----------------------------------------------------------------------------- camera


def look_at(eye: Sequence[float], target: Sequence[float], up=(0.0, 0.0, 1.0)):
    """World-to-camera rotation and translation of a camera at ``eye`` looking at ``target``.

    OpenCV convention: camera ``x`` right, ``y`` down, ``z`` forward (towards ``target``);
    ``x_c = R @ X + t``.

    Args:
        eye: camera centre ``(3,)``.
        target: the point on the optical axis ``(3,)``.
        up: world up ``(3,)`` (must not be parallel to the viewing direction).

    Returns:
        ``(R (3, 3), t (3,))`` numpy float64.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = np.asarray(target, dtype=np.float64) - eye
    if not np.linalg.norm(z) > 1e-9:
        raise ValueError("eye and target coincide")
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=np.float64))
    if not np.linalg.norm(x) > 1e-9:
        raise ValueError("the viewing direction is parallel to up")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.stack([x, y, z])
    return R, -R @ eye


def turned_facing(facing: Sequence[float], azimuth_deg: float) -> np.ndarray:
    """``facing`` ``(3,)`` turned by ``azimuth_deg`` about the vertical (anticlockwise seen
    from above; its ``z`` dropped): the horizontal direction from the subject towards a camera
    that stands ``azimuth_deg`` round from the subject's front."""
    az = np.radians(float(azimuth_deg))
    return np.array(
        [
            np.cos(az) * facing[0] - np.sin(az) * facing[1],
            np.sin(az) * facing[0] + np.cos(az) * facing[1],
            0.0,
        ]
    )


def frame_camera(
    points: np.ndarray,
    radii: np.ndarray,
    facing: Sequence[float],
    width: int,
    height: int,
    distance: float = 3.2,
    height_m: float = 1.3,
    margin: float = 0.05,
    anchor: np.ndarray | None = None,
) -> dict[str, list]:
    """A camera in front of a subject that keeps every given sphere in the image.

    The camera stands at ``height_m`` on the horizontal line through the centre of the
    spheres' bounding box along ``facing``, ``distance`` metres (horizontally, along
    ``facing``) in front of the nearest ``anchor`` point, and looks at the box centre. The
    focal length is the largest that keeps every sphere ``margin`` (a fraction of the image
    size) inside the image.

    Args:
        points: sphere centres ``(N, 3)``, world.
        radii: ``(N,)``.
        facing: the subject's facing direction ``(3,)`` (its ``z`` is ignored).
        width, height: image size ``W, H``.
        distance: camera distance in front of the subject, metres.
        height_m: camera height above the floor, metres.
        margin: border left free on every side, fraction of the image size.
        anchor: ``(A, 3)`` the points the distance is measured from, e.g. the pelvis
            trajectory (default ``points``).

    Returns:
        ``{"K", "R", "t", "dist"}`` nested lists (the ``camera`` of ``sequence.json``).
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    r = np.broadcast_to(np.asarray(radii, dtype=np.float64), pts.shape[:1])
    f = np.array([facing[0], facing[1], 0.0], dtype=np.float64)
    if not np.linalg.norm(f) > 1e-9:
        raise ValueError(f"facing must have a horizontal component, got {facing!r}")
    f /= np.linalg.norm(f)
    lo, hi = (pts - r[:, None]).min(0), (pts + r[:, None]).max(0)
    centre = 0.5 * (lo + hi)
    anc = pts if anchor is None else np.asarray(anchor, dtype=np.float64).reshape(-1, 3)
    ahead = float(((anc - centre) @ f).max())  # the anchor point nearest to the camera
    eye = centre + (distance + ahead) * f
    eye[2] = height_m
    R, t = look_at(eye, centre)
    xc = pts @ R.T + t
    if np.any(xc[:, 2] - r <= 0.05):
        raise ValueError("the camera is inside or too close to the subject; increase distance")
    # sphere silhouette half-width in normalised coordinates ~ r / z (exact enough here)
    ext_x = np.max(np.abs(xc[:, 0] / xc[:, 2]) + r / xc[:, 2])
    ext_y = np.max(np.abs(xc[:, 1] / xc[:, 2]) + r / xc[:, 2])
    half_w, half_h = 0.5 * width * (1 - 2 * margin), 0.5 * height * (1 - 2 * margin)
    focal = float(min(half_w / ext_x, half_h / ext_y))
    K = [[focal, 0.0, 0.5 * (width - 1)], [0.0, focal, 0.5 * (height - 1)], [0.0, 0.0, 1.0]]
    return {"K": K, "R": R.tolist(), "t": t.tolist(), "dist": [0.0] * 5}


def _camera(cam: Mapping[str, Any], width: int, height: int):
    from eetorch.camera import Camera

    return Camera.from_arrays(
        cam["K"], cam["R"], cam["t"], cam["dist"], (width, height), dtype=torch.float64
    )


# ----------------------------------------------------------------------------- rendering


def _subframes(theta: np.ndarray, offsets: np.ndarray, root_yaw: int) -> np.ndarray:
    """Joint angles at fractional frames ``i + offsets`` (linear, yaw unwrapped) ``(T*S, D)``."""
    th = theta.copy()
    th[:, root_yaw] = np.unwrap(th[:, root_yaw])
    T = th.shape[0]
    s = np.clip(np.arange(T)[:, None] + offsets[None, :], 0, T - 1).reshape(-1)
    i0 = np.minimum(np.floor(s).astype(np.int64), max(T - 2, 0))
    i1 = np.minimum(i0 + 1, T - 1)
    w = (s - i0)[:, None]
    return (1 - w) * th[i0] + w * th[i1]


def _seeds(seed: int) -> dict[str, int]:
    names = ("materials", "background", "noise", "drift", "motion")
    state = np.random.SeedSequence(int(seed)).generate_state(len(names))
    return {n: int(v) for n, v in zip(names, state)}


def _raised_arms(body: BodyModel, theta0: Tensor) -> Tensor:
    """Frame 0's pose with both arms straight overhead (the framing reference) ``(1, D)``."""
    th = theta0.clone().reshape(1, -1)
    for s in ("l", "r"):
        for name, deg in (("shoulder_abduction", 170.0), ("elbow_flexion", 0.0)):
            th[0, body.dof_names.index(f"{s}_{name}")] = math.radians(deg)
    return body.clamp(th)


def render_frames(
    figure: FigureSequence,
    camera,
    background: np.ndarray,
    materials,
    *,
    seed: int = 0,
    noise_sigma: float = 2.0,
    illumination_drift: bool = True,
    blur: FigureSequence | None = None,
    blur_samples: int = 1,
    light_dir: Sequence[float] = DEFAULT_LIGHT_DIR,
    ambient: float = 0.35,
    diffuse: float = 0.65,
) -> Iterator[RenderResult]:
    """Render a figure frame by frame.

    Args:
        figure: the person, ``T`` frames.
        camera: :class:`eetorch.camera.Camera`.
        background: ``(H, W, 3)`` uint8 empty scene.
        materials: ``{part id: Material}``.
        seed: sensor noise and drift phase.
        noise_sigma: sensor noise, grey levels.
        illumination_drift: slow global gain drift (``scene.illumination_gain``, +-6 %).
        blur: sub-frame figures ``(T * blur_samples)`` for motion blur, or ``None``.
        blur_samples: sub-frames per frame in ``blur``.
        light_dir, ambient, diffuse: lighting (see :func:`~eetorch.synth.render.render_frame`).

    Yields:
        One :class:`RenderResult` per frame.
    """
    sd = _seeds(seed)
    rng = np.random.default_rng(sd["noise"])
    phase = float(np.random.default_rng(sd["drift"]).uniform(0.0, 2.0 * np.pi))
    for i in range(len(figure)):
        gain = illumination_gain(i, phase=phase) if illumination_drift else 1.0
        if blur is not None:
            body3d = [blur.frame(i * blur_samples + k) for k in range(blur_samples)]
        else:
            body3d = figure.frame(i)
        yield render_frame(
            body3d,
            camera,
            background,
            materials,
            rng,
            noise_sigma=noise_sigma,
            gain=gain,
            light_dir=light_dir,
            ambient=ambient,
            diffuse=diffuse,
        )


def generated_repetitions(motion: str, params: Mapping[str, Any]) -> int:
    """The repetitions an exercise of :data:`eetorch.synth.motions.EXERCISES` performs with
    ``params`` (its ``repetitions`` keyword or that keyword's default; the alternating arm
    raise's count is per arm, its repetitions twice that)."""
    import inspect

    n = params.get("repetitions")
    if n is None:
        n = inspect.signature(EXERCISES[motion]).parameters["repetitions"].default
    return 2 * int(n) if motion == "alternating_arm_raises" else int(n)


def render_sequence(
    out_dir: str | Path,
    motion: str | Tensor,
    body: BodyModel | None = None,
    *,
    width: int = 320,
    height: int = 240,
    fps: float = 25.0,
    frames: int | None = None,
    motion_params: Mapping[str, Any] | None = None,
    camera_distance: float = 3.2,
    camera_height: float = 1.3,
    camera_azimuth: float = 0.0,
    seed: int = 0,
    noise_sigma: float = 2.0,
    illumination_drift: bool = True,
    motion_blur: bool = False,
    blur_samples: int = 3,
    face: bool = False,
    frame_raised_arms: bool = True,
    shape: FigureShape | None = None,
    name: str | None = None,
    extra_npz: Mapping[str, Mapping[str, np.ndarray]] | None = None,
    save_labels: bool = False,
    progress: bool = True,
    overwrite: bool = False,
) -> Path:
    """Render one sequence directory in the shared format.

    Args:
        out_dir: the sequence directory.
        motion: an exercise name of :data:`~eetorch.synth.motions.EXERCISES`, or joint
            angles ``theta (T, D)`` of ``body``.
        body: the subject (default ``BodyModel()`` in float64).
        width, height: image size (e.g. 320x240 or 640x480).
        fps: frame rate (an exercise is generated at this rate).
        frames: number of frames (an exercise of ``frames / fps`` seconds; for ``theta``,
            the first ``frames``); default the exercise's 8 s, or all of ``theta``.
        motion_params: extra keyword parameters of the exercise.
        camera_distance: metres from the subject (2.5 to 4 is sensible).
        camera_height: metres above the floor.
        camera_azimuth: degrees about the vertical from the subject's front (frame 0's facing)
            to the camera, positive to the subject's left (90: filmed from the left side).
        seed: wardrobe, background, noise, drift and secondary motion.
        noise_sigma: sensor noise, grey levels.
        illumination_drift: slow global illumination drift.
        motion_blur: average ``blur_samples`` sub-frames over half a frame interval.
        face: eyes, brows, a mouth and a nose on the head (a head turn can be seen), besides
            the hair.
        frame_raised_arms: also keep the subject's raised arms (overhead reach at frame 0's
            position) in the picture, so that all exercises share one framing.
        shape: figure dimensions.
        name: sequence name (default the exercise name, or ``"motion"``).
        extra_npz: more extra files, ``{"file.npz": {key: array}}``.
        save_labels: also write ``labels.npz`` (``labels (T, H, W)`` int16, part ids, -1
            background).
        progress: show a tqdm progress bar.
        overwrite: replace an existing sequence in ``out_dir``.

    Returns:
        ``out_dir`` as a :class:`~pathlib.Path`.
    """
    body = body or BodyModel(dtype=torch.float64)
    if face:
        shape = replace(shape or FigureShape(), nose=True)
    sd = _seeds(seed)
    if isinstance(motion, str):
        params = dict(motion_params or {})
        params.setdefault("seed", sd["motion"])
        if frames is not None:
            params["frames"] = int(frames)
        theta = make_motion(motion, body, fps=fps, **params)
        label = name or motion
    else:
        theta = torch.as_tensor(motion)
        if theta.ndim != 2 or theta.shape[1] != body.dof:
            raise ValueError(f"theta must be (T, {body.dof}), got {tuple(theta.shape)}")
        theta = theta[: int(frames)] if frames is not None else theta
        label = name or "motion"
        params = {}
    theta = theta.to(dtype=body.dtype, device=body.device)
    T = theta.shape[0]
    t_start = time.perf_counter()

    with torch.no_grad():
        joints = body.points(theta)[:, body.standard_index].cpu().double().numpy()
    figure = build_figure(body, theta, shape)
    blur = None
    if motion_blur and blur_samples > 1:
        yaw = body.dof_names.index("root_yaw")
        offs = np.linspace(-0.25, 0.25, blur_samples)
        sub = _subframes(theta.cpu().double().numpy(), offs, yaw)
        blur = build_figure(body, torch.as_tensor(sub, dtype=body.dtype, device=body.device), shape)

    # camera: in front of frame 0's facing direction, framing the whole figure
    pts, radii = figure.bounding_points()
    pts, radii = pts.reshape(-1, 3), np.tile(radii, T)
    if frame_raised_arms:
        up = build_figure(body, _raised_arms(body, theta[:1]), shape).bounding_points()
        pts, radii = np.concatenate([pts, up[0][0]]), np.concatenate([radii, up[1]])
    facing = figure.cap_ref[0, figure.cap_names.index("pelvis")]
    if camera_azimuth:  # the camera turned about the vertical, round the subject
        facing = turned_facing(facing, camera_azimuth)
    cam = frame_camera(
        pts, radii, facing, width, height, camera_distance, camera_height, anchor=joints[:, 0]
    )
    camera = _camera(cam, width, height)

    background = make_background(width, height, sd["background"])
    materials = default_materials(sd["materials"], face=face)
    labels = np.empty((T, height, width), dtype=np.int16) if save_labels else None

    def frames_iter() -> Iterator[np.ndarray]:
        it = render_frames(
            figure,
            camera,
            background,
            materials,
            seed=seed,
            noise_sigma=noise_sigma,
            illumination_drift=illumination_drift,
            blur=blur,
            blur_samples=blur_samples,
        )
        if progress:
            from tqdm.auto import tqdm

            it = tqdm(it, total=T, desc=f"{label} {width}x{height}", unit="frame", leave=False)
        for i, res in enumerate(it):
            if labels is not None:
                labels[i] = res.labels
            yield res.image

    bones = asdict(body.bones)
    angles = {
        "theta": theta.cpu().double().numpy(),
        "dof_names": np.asarray(body.dof_names, dtype=str),
        "bone_names": np.asarray(list(bones), dtype=str),
        "bone_lengths": np.asarray(list(bones.values()), dtype=np.float64),
        "spine_segments": np.asarray(body.spine_segments),
    }
    extras = {"angles.npz": angles, **(extra_npz or {})}
    out = Path(out_dir)
    write_sequence(
        out,
        name=label,
        fps=fps,
        camera=cam,
        frames=frames_iter(),
        background=background,
        joints3d=joints,
        joint_names=STANDARD_JOINTS,
        initial_joints=joints[0],
        extra_npz=extras,
        overwrite=overwrite,
    )
    seconds = time.perf_counter() - t_start
    if labels is not None:
        np.savez_compressed(out / "labels.npz", labels=labels)
    info = {
        "generator": GENERATOR_VERSION,
        "motion": motion if isinstance(motion, str) else None,
        "motion_params": {k: v for k, v in params.items() if _jsonable(v)},
        "seed": int(seed),
        "image_size": [int(width), int(height)],
        "num_frames": int(T),
        "noise_sigma": float(noise_sigma),
        "illumination_drift": bool(illumination_drift),
        "motion_blur": bool(motion_blur),
        "face": bool(face),
        "camera_distance": float(camera_distance),
        "camera_height": float(camera_height),
        "camera_azimuth": float(camera_azimuth),
        "render_seconds": round(seconds, 3),
    }
    if isinstance(motion, str) and motion in EXERCISES:  # the truth the exercise benchmark reads
        info["repetitions"] = generated_repetitions(motion, params)
    (out / "synth.json").write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")
    log.info("%s: %d frames %dx%d in %.1f s", out, T, width, height, seconds)
    return out


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except TypeError:
        return False
    return True


# ----------------------------------------------------------------------------- suite


def _sub_seed(seed: int, name: str) -> int:
    """A per-sequence seed from the suite seed and the sequence name (stable across runs)."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(name.encode())]).generate_state(1)[0])


def find_bvh(path: str | Path | None = "auto") -> Path | None:
    """The BVH file of the suite.

    Args:
        path: ``"auto"`` looks for ``../shared/data/bvh/cmu_131_01.bvh`` next to the
            repository (and ``shared/data/bvh`` inside it); ``None`` means no BVH sequence;
            anything else is the file itself.

    Returns:
        The file, or ``None`` when ``path`` is ``None`` or ``"auto"`` finds nothing.

    Raises:
        FileNotFoundError: an explicit ``path`` that does not exist.
    """
    if path is None:
        return None
    if str(path) != "auto":
        p = Path(path).expanduser()
        if not p.is_file():
            raise FileNotFoundError(f"BVH file {p} not found")
        return p
    repo = Path(__file__).resolve().parents[2]
    for cand in (
        repo.parent / "shared" / "data" / "bvh" / DEFAULT_BVH,
        repo / "shared" / "data" / "bvh" / DEFAULT_BVH,
    ):
        if cand.is_file():
            return cand
    return None


def write_suite(
    out_dir: str | Path,
    seed: int = 0,
    *,
    exercises: Sequence[str] | None = None,
    frames: int = 200,
    fps: float = 25.0,
    size: Sequence[int] = (320, 240),
    large_size: Sequence[int] = (640, 480),
    large_exercises: Sequence[str] = LARGE_EXERCISES,
    noise_sigma: float = 2.0,
    illumination_drift: bool = True,
    motion_blur: bool = False,
    face: bool = False,
    camera_distance: float = 3.2,
    camera_height: float = 1.3,
    camera_azimuth: float = 0.0,
    bvh_path: str | Path | None = "auto",
    bvh_frames: int | None = 200,
    progress: bool = True,
    overwrite: bool = False,
) -> list[Path]:
    """Render the benchmark suite into ``out_dir``.

    Writes ``<exercise>_<W>x<H>/`` for every exercise at ``size``, again at ``large_size``
    for ``large_exercises``, ``bvh_<stem>_<W>x<H>/`` for the BVH clip (retargeted onto its
    own subject's body model), and ``suite.json`` listing them. Each sequence has its own
    seed derived from ``seed`` and its name.

    Args:
        out_dir: the suite directory.
        seed: the suite seed.
        exercises: names (default all of :data:`EXERCISES`).
        frames: frames per exercise sequence (at ``fps``).
        fps: frame rate.
        size: ``(W, H)`` of every exercise.
        large_size: ``(W, H)`` of the large versions.
        large_exercises: which exercises also get a large version (must be in ``exercises``).
        noise_sigma, illumination_drift, motion_blur, face, camera_distance, camera_height,
            camera_azimuth: see :func:`render_sequence`.
        bvh_path: see :func:`find_bvh`; when ``"auto"`` finds nothing the BVH sequence is
            skipped with a log message.
        bvh_frames: frames of the BVH sequence (``None``: the whole clip).
        progress: progress bars.
        overwrite: replace existing sequences.

    Returns:
        The sequence directories written.
    """
    names = list(EXERCISES) if exercises is None else list(exercises)
    unknown = [n for n in [*names, *large_exercises] if n not in EXERCISES]
    if unknown:
        raise KeyError(f"unknown exercises {unknown}; known: {sorted(EXERCISES)}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    common = dict(
        fps=fps,
        noise_sigma=noise_sigma,
        illumination_drift=illumination_drift,
        motion_blur=motion_blur,
        face=face,
        camera_distance=camera_distance,
        camera_height=camera_height,
        camera_azimuth=camera_azimuth,
        progress=progress,
        overwrite=overwrite,
    )
    jobs = [(n, tuple(size)) for n in names]
    jobs += [(n, tuple(large_size)) for n in large_exercises if n in names]
    body = BodyModel(dtype=torch.float64)
    written: list[Path] = []
    index = []
    for ex, (w, h) in jobs:
        tag = f"{ex}_{w}x{h}"
        sub = _sub_seed(seed, ex)  # the same motion and wardrobe at every size
        p = render_sequence(
            out / tag, ex, body, width=w, height=h, frames=frames, seed=sub, name=ex, **common
        )
        written.append(p)
        index.append({"name": tag, "motion": ex, "image_size": [w, h], "seed": sub})

    bvh = find_bvh(bvh_path)
    if bvh is None:
        if bvh_path is not None:
            log.warning(
                "BVH clip %s not found next to the repository (../shared/data/bvh); "
                "skipping the BVH sequence (set bvh_path to include it)",
                DEFAULT_BVH,
            )
    else:
        from eetorch.data.retarget import retarget_bvh

        rt = retarget_bvh(bvh, fps=fps, max_frames=bvh_frames)
        log.info(
            "retargeted %s: %d frames, residual mean %.1f mm, max %.1f mm",
            bvh.name,
            rt.theta.shape[0],
            rt.mean_mm,
            rt.max_mm,
        )
        w, h = tuple(size)
        tag = f"bvh_{bvh.stem}_{w}x{h}"
        sub = _sub_seed(seed, tag)
        mocap = {"mocap.npz": {"joints3d": rt.joints, "residual_mm": rt.residual_mm}}
        p = render_sequence(
            out / tag,
            rt.theta,
            rt.body,
            width=w,
            height=h,
            seed=sub,
            name=f"bvh_{bvh.stem}",
            frame_raised_arms=False,
            extra_npz=mocap,
            **common,
        )
        written.append(p)
        index.append(
            {
                "name": tag,
                "motion": f"bvh:{bvh.name}",
                "image_size": [w, h],
                "seed": sub,
                "retarget_mean_mm": round(rt.mean_mm, 2),
                "retarget_max_mm": round(rt.max_mm, 2),
            }
        )
    suite = {"generator": GENERATOR_VERSION, "seed": int(seed), "sequences": index}
    (out / "suite.json").write_text(json.dumps(suite, indent=2) + "\n", encoding="utf-8")
    return written


__all__ = [
    "GENERATOR_VERSION",
    "LARGE_EXERCISES",
    "find_bvh",
    "frame_camera",
    "look_at",
    "turned_facing",
    "render_frames",
    "render_sequence",
    "write_suite",
]
