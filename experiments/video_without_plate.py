"""The mocap benchmark tracked as a user's video: no plate, no start pose, no sequence.json.

For every sequence of a split (data/mocap/dev, data/mocap/test) the first N frames are written
as a plain mp4 (outputs/video_without_plate/videos/, git-ignored) and tracked as a user would
(``video=...``), in these variants, beside the normal run (plate + known start pose):

- ``calib_<init>``: the true intrinsics given as a calibration file (``camera.file``);
- ``hfov_<init>``: only the default field-of-view guess (``camera.hfov_deg=60``);

with ``<init>`` the start posture searched (``neutral``) or the MediaPipe initialisation
(``keypoints``); ``_forced`` tracks even where the initialisation's own check refuses
(``init_search.max_error=100 init_search.min_iou=0``); ``_height`` gives the subject's true
size as ``subject.height`` (the height whose anthropometric torso, shoulder and arm lengths
sum to the ground truth's: a diagnostic of the size-distance trade-off); ``_accurate`` adds
``+preset=accurate`` (MediaPipe keypoints as a likelihood term while tracking), also to the
normal run (``normal_accurate``); ``_smoothed`` adds the session smoother (``smoother=sequence``); ``_pitchN`` finds the camera
pitch from the median trunk of the first N frames (``init_search.pitch_frames=N``); ``_distN`` the
start's distance from the median placed pelvis depth of the first N frames
(``init_search.distance_frames=N``);
``_camheight`` gives the camera's true height (``camera.height``, as a user who measured it
would), ``_floor`` that and the start's pitch from the floor (``init_search.pitch_from=floor``). The tracker's world differs from the ground truth's, so every run is scored
in its own camera frame (the tracker's camera from ``metrics.json`` ``init.camera``, the true
one from sequence.json):

- ``rr_mm``: root-relative MPJPE (pelvis aligned per frame) in camera coordinates;
- ``pa_mm``: PA-MPJPE (per-frame similarity Procrustes on the ten joints);
- ``cam_mm``: MPJPE in camera coordinates without alignment (depth and placement included);
- ``px``: 2-D error, the estimate projected through the tracker's camera against the ground
  truth projected through the true camera (both are image coordinates);
- ``angle_deg``, ``elbow_deg``, ``angles_deg``: the clinical angles' mean absolute error
  (``eetorch.metrics.angle_mae``), each pose in its own world: the trunk inclination of a
  ``video=`` run is measured against the up direction of the camera pitch it found;

all over frames 1..N-1 and the ten standard joints. Usage (one core)::

    OMP_NUM_THREADS=1 python experiments/video_without_plate.py --split dev --frames 100
    OMP_NUM_THREADS=1 python experiments/video_without_plate.py --split test --frames 100

Results: outputs/video_without_plate/<split>/<variant>/<sequence>/ (each a normal run
directory) and outputs/video_without_plate/<split>.json (the table's numbers).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import cv2
import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import eetorch.run  # noqa: F401  (registers the config's resolvers)
from eetorch.data import load_sequence
from eetorch.metrics import angle_errors_per_frame, angle_mae, project_points
from eetorch.session.pipeline import run_tracking

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "outputs" / "video_without_plate"
PELVIS = 0
VARIANTS = (
    "normal",
    "calib_neutral",
    "hfov_neutral",
    "calib_keypoints",
    "hfov_keypoints",
    "calib_neutral_forced",
)


def write_mp4(seq, path: Path, frames: int) -> Path:
    """The sequence's first ``frames`` frames as a plain mp4 (OpenCV mp4v)."""
    if path.is_file():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    w, h = seq.image_size
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), seq.fps, (w, h))
    for i in range(min(frames, seq.num_frames)):
        wr.write(cv2.cvtColor(seq.frames[i], cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def write_calibration(seq, path: Path) -> Path:
    """The true intrinsics as an OpenCV calibration file (no extrinsics)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("camera_matrix", np.asarray(seq.camera_dict["K"], dtype=np.float64))
    fs.write("distortion_coefficients", np.asarray(seq.camera_dict["dist"], dtype=np.float64))
    fs.write("image_width", int(seq.image_size[0]))
    fs.write("image_height", int(seq.image_size[1]))
    fs.release()
    return path


def equivalent_height(joints: np.ndarray) -> float:
    """The ``subject.height`` whose anthropometric torso, shoulder and arm lengths sum to
    those of ``joints (10, 3)`` (the ground truth's frame 0)."""
    from eetorch.body.anthropometry import bone_lengths, posture_joints

    # torso, shoulder width, upper arms, forearms
    return 1.70 * bone_lengths(joints).sum() / bone_lengths(posture_joints(1.70)).sum()


def overrides(
    variant: str,
    seq_dir: Path,
    video: Path,
    calib: Path,
    frames: int,
    plots: bool,
    height: float,
    camera_height: float | None = None,
):
    common = [f"sequence.max_frames={frames}", "outputs.progress=false", "seed=0"]
    common += [f"outputs.video={str(plots).lower()}", "outputs.plots=false"]
    if variant.startswith("normal"):
        extra = variant.split("_")[1:]
        ov = [f"sequence.path={seq_dir}", *common]
    else:
        cam, init, *extra = variant.split("_")
        ov = [f"video={video}", f"init={init}", *common]
        if cam == "calib":
            ov.append(f"camera.file={calib}")
    if "accurate" in extra:  # the accurate preset: MediaPipe keypoints while tracking
        ov.append("+preset=accurate")
    if "forced" in extra:  # track even where the initialisation's own check refuses
        ov += ["init_search.max_error=100", "init_search.min_iou=0"]
    if "height" in extra:  # the subject's true size (a diagnostic: a user does not know it)
        ov.append(f"subject.height={height:.4f}")
    if "smoothed" in extra:  # the session smoother after the online fit (poses.npz smoothed)
        ov.append("smoother=sequence")
    if "held" in extra:  # ... holding the found start (smoother.free_start=false)
        ov.append("smoother.free_start=false")
    if "camheight" in extra or "floor" in extra:  # the camera's true height, as measured
        ov.append(f"camera.height={camera_height:.4f}")
    if "floor" in extra:  # ... and the start's pitch from the floor (init_search.pitch_from)
        ov.append("init_search.pitch_from=floor")
    for e in extra:  # pitchN: the start's pitch from the median trunk of the first N frames
        if e.startswith("pitch") and e[5:].isdigit():
            ov.append(f"init_search.pitch_frames={int(e[5:])}")
        if e.startswith("dist") and e[4:].isdigit():  # distN: its distance from N frames
            ov.append(f"init_search.distance_frames={int(e[4:])}")
    return ov


def to_camera(X: np.ndarray, cam: dict) -> np.ndarray:
    R, t = np.asarray(cam["R"]), np.asarray(cam["t"])
    return X @ R.T + t


def procrustes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (J, 3)`` aligned to ``b`` by the best similarity transform (Umeyama)."""
    ma, mb = a.mean(0), b.mean(0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(A.T @ B)
    d = np.sign(np.linalg.det(U @ Vt))
    D = np.diag([1.0, 1.0, d])
    R = U @ D @ Vt
    s = (S * np.diag(D)).sum() / (A**2).sum()
    return s * A @ R + mb


def score(est: np.ndarray, est_cam: dict, gt: np.ndarray, gt_cam: dict) -> dict[str, float]:
    """The four errors of the module docstring over frames 1.. (mm, px), and the estimated
    over the true pelvis depth in frame 0 (``depth0_ratio``)."""
    e, g = to_camera(est[1:], est_cam), to_camera(gt[1:], gt_cam)
    ok = np.isfinite(e).all((1, 2)) & np.isfinite(g).all((1, 2))
    e, g = e[ok], g[ok]
    rr = e - e[:, PELVIS : PELVIS + 1] - (g - g[:, PELVIS : PELVIS + 1])
    pa = np.stack([procrustes(a, b) for a, b in zip(e, g)]) - g
    px = project_points(est_cam, est[1:][ok]) - project_points(gt_cam, gt[1:][ok])
    e0, g0 = to_camera(est[0], est_cam), to_camera(gt[0], gt_cam)
    # the clinical angles, each in its own world (the tracker's up is the one it assumed)
    ang = angle_mae(angle_errors_per_frame(est[1:][ok], gt[1:][ok]), frames=slice(None))
    return {
        "angle_deg": ang["angle_mae_deg"],
        "elbow_deg": ang["elbow_flexion_mae_deg"],
        "angles_deg": ang["angle_mae_per_angle_deg"],
        "depth0_ratio": float(e0[PELVIS, 2] / g0[PELVIS, 2]),
        "rr_mm": 1e3 * float(np.linalg.norm(rr, axis=-1).mean()),
        "pa_mm": 1e3 * float(np.linalg.norm(pa, axis=-1).mean()),
        "cam_mm": 1e3 * float(np.linalg.norm(e - g, axis=-1).mean()),
        "px": float(np.linalg.norm(px, axis=-1).mean()),
        "frames": int(ok.sum()),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="dev")
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--only", default="", help="comma-separated sequence names")
    ap.add_argument("--overlay", default="", help="sequences that also write overlay.mp4")
    ap.add_argument("--foreground", action="store_true", help="only compare median and MOG2")
    ap.add_argument("--table", action="store_true", help="only print the tables of a split")
    ap.add_argument("--rescore", action="store_true", help="score the existing runs again")
    ap.add_argument("--rerun", action="store_true", help="track again (resume=false)")
    args = ap.parse_args()
    if args.table:
        table = json.loads((OUT / f"{args.split}.json").read_text())
        return summarise(table, args.variants.split(","))
    if args.foreground:
        return foreground_check(args.split, args.frames)
    variants = args.variants.split(",")
    seq_dirs = sorted(
        p.parent for p in (ROOT / "data" / "mocap" / args.split).glob("*/sequence.json")
    )
    if args.only:
        seq_dirs = [d for d in seq_dirs if d.name in args.only.split(",")]
    table_path = OUT / f"{args.split}.json"
    table = json.loads(table_path.read_text()) if table_path.is_file() else {}
    with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
        for d in seq_dirs:
            seq = load_sequence(d)
            video = write_mp4(seq, OUT / "videos" / args.split / f"{d.name}.mp4", args.frames)
            calib = write_calibration(seq, OUT / "calib" / args.split / f"{d.name}.yml")
            gt = seq.gt_joints[: args.frames]
            for v in variants:
                out = OUT / args.split / v / d.name
                if args.rescore:
                    key = f"{v}/{d.name}"
                    if key in table and (out / "metrics.json").is_file():
                        m = json.loads((out / "metrics.json").read_text())
                        with np.load(out / "poses.npz") as z:
                            est = z["joints3d"]
                        cam = m["init"]["camera"] if "init" in m else seq.camera_dict
                        table[key].update(score(est, cam, gt, seq.camera_dict))
                        table_path.write_text(json.dumps(table, indent=1))
                    continue
                plots = d.name in args.overlay.split(",")
                height = equivalent_height(gt[0])
                cam_h = float(seq.camera.center.detach().double().numpy()[2])
                ov = overrides(v, d, video, calib, args.frames, plots, height, cam_h)
                if args.rerun:
                    ov.append("resume=false")
                cfg = OmegaConf.to_container(compose("run", overrides=ov), resolve=False)
                cfg.pop("hydra", None)
                cfg = OmegaConf.to_container(OmegaConf.create(cfg), resolve=True)
                t0 = time.perf_counter()
                row: dict = {"variant": v, "sequence": d.name}
                try:
                    m = run_tracking(cfg, out)
                    with np.load(out / "poses.npz") as z:
                        est = z["joints3d"]
                    cam = m["init"]["camera"] if "init" in m else seq.camera_dict
                    row.update(score(est, cam, gt, seq.camera_dict))
                    if "init" in m:
                        row["init"] = {
                            k: m["init"][k]
                            for k in ("method", "reprojection_px", "pitch_deg", "yaw_deg")
                        }
                    row["error"] = m.get("error")
                except Exception as err:  # an initialisation refused: a result of its own
                    row["error"] = f"{type(err).__name__}: {err}"
                row["seconds"] = time.perf_counter() - t0
                table[f"{v}/{d.name}"] = row
                table_path.parent.mkdir(parents=True, exist_ok=True)
                table_path.write_text(json.dumps(table, indent=1))
                print(json.dumps(row), flush=True)
            seq.close()
    summarise(table, variants)


def foreground_check(split: str, frames: int, samples: int = 25) -> None:
    """Frame 0's foreground without a plate against the one with it (IoU), per sequence.

    ``median``: the likelihood's mask (max-channel difference > 0.1, at half resolution as in
    the initialisation) against the temporal median of ``samples`` of the first ``frames``
    frames; ``mog2``: OpenCV's MOG2 subtractor (no shadows) fed frames ``frames - 1`` down to
    1, then asked for frame 0 without learning it (fed frame 0 too, its mixture keeps the
    person: IoU 0.02). The reference is the same likelihood mask against the plate.
    """
    from eetorch.background import median_background
    from eetorch.likelihood import LikelihoodConfig
    from eetorch.session.init import _foreground

    lk = LikelihoodConfig()
    rows = []
    for d in sorted(p.parent for p in (ROOT / "data" / "mocap" / split).glob("*/sequence.json")):
        seq = load_sequence(d)
        if seq.background is None:  # no plate, no reference
            print(f"{d.name:32s} (no plate)")
            continue
        n = min(frames, seq.num_frames)
        f0 = seq.frames[0]
        ref = _foreground(f0, seq.background, lk)
        med = _foreground(f0, median_background([seq.frames[i] for i in range(n)], samples), lk)
        mog = cv2.createBackgroundSubtractorMOG2(history=n, detectShadows=False)
        for i in range(n - 1, 0, -1):  # frames 1.. (backwards, frame 0 last is the newest)
            mog.apply(cv2.cvtColor(seq.frames[i], cv2.COLOR_RGB2BGR))
        m = mog.apply(cv2.cvtColor(f0, cv2.COLOR_RGB2BGR), learningRate=0)
        m = cv2.resize(m, (ref.shape[1], ref.shape[0]), interpolation=cv2.INTER_AREA) > 127

        def iou(a, b):
            return float((a & b).sum() / max((a | b).sum(), 1))

        rows.append((d.name, iou(med, ref), iou(m, ref)))
        print(f"{d.name:32s} median IoU {rows[-1][1]:.2f}  MOG2 IoU {rows[-1][2]:.2f}", flush=True)
        seq.close()
    print(
        f"mean over {len(rows)}: median {np.mean([r[1] for r in rows]):.2f}, "
        f"MOG2 {np.mean([r[2] for r in rows]):.2f}"
    )


def ratio(rows: list[dict]) -> str:
    """Median and range of the estimated / true pelvis depth in frame 0."""
    r = [x["depth0_ratio"] for x in rows if "depth0_ratio" in x]
    return f"{np.median(r):.2f} ({min(r):.2f}-{max(r):.2f})" if r else ""


def summarise(table: dict, variants) -> None:
    """Markdown: per variant the mean of each error over the sequences it tracked (and over
    those every variant tracked), its refusals, then one row per sequence (rr / cam mm)."""
    rows = {v: {r["sequence"]: r for r in table.values() if r["variant"] == v} for v in variants}
    seqs = sorted({r["sequence"] for r in table.values()})
    common = [s for s in seqs if all("rr_mm" in rows[v].get(s, {}) for v in variants)]
    keys = ("rr_mm", "pa_mm", "cam_mm", "px", "angle_deg", "elbow_deg")
    print("| variant | tracked | refused | rr mm | PA mm | cam mm | 2-D px | angle deg | "
          f"elbow deg | depth frame 0 | rr / cam mm on the {len(common)} all tracked |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for v in variants:
        ok = [r for r in rows[v].values() if "rr_mm" in r]
        refused = sum(1 for r in rows[v].values() if "rr_mm" not in r)
        if not ok:
            print(f"| {v} | 0 | {refused} | | | | | | | | |")
            continue
        m = {k: np.mean([r.get(k, np.nan) for r in ok]) for k in keys}
        c = [rows[v][s] for s in common]
        cc = f"{np.mean([r['rr_mm'] for r in c]):.0f} / {np.mean([r['cam_mm'] for r in c]):.0f}"
        print(
            f"| {v} | {len(ok)} | {refused} | {m['rr_mm']:.0f} | {m['pa_mm']:.0f} | "
            f"{m['cam_mm']:.0f} | {m['px']:.1f} | {m['angle_deg']:.1f} | {m['elbow_deg']:.1f} | "
            f"{ratio(ok)} | {cc if c else ''} |"
        )
    print()  # the angles one by one: where a video run loses against the normal run
    names = sorted({k for v in variants for r in rows[v].values() for k in r.get("angles_deg", {})})
    if names:
        print("| variant | " + " | ".join(names) + " |")
        print("|---|" + "---|" * len(names))
        for v in variants:
            ok = [r for r in rows[v].values() if "angles_deg" in r]
            cells = [np.nanmean([np.nan if r["angles_deg"].get(n) is None else r["angles_deg"][n]
                                 for r in ok]) for n in names]  # fmt: skip
            print(f"| {v} | " + " | ".join(f"{c:.1f}" for c in cells) + " |")
    print()
    print("| sequence | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for s in seqs:
        cells = []
        for v in variants:
            r = rows[v].get(s, {})
            cells.append(f"{r['rr_mm']:.0f} / {r['cam_mm']:.0f}" if "rr_mm" in r else "refused")
        print(f"| {s} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
