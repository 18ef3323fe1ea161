"""The live start and tracking on upper-body framings: crops of the mocap benchmark, waist up.

A laptop's webcam at home sees a person at a desk from the waist up. This crops every
sequence of a split of the mocap benchmark to such a framing (a fixed window over the clip:
from above the highest head or wrist to a little above the hips, 4:3, resized to 320x240, so
that the hips are outside the picture), writes it as a plain mp4 and runs
``python -m eetorch.live`` on it as a user would (:func:`eetorch.exercise.live.run_live`, no
sequence directory: the camera from ``camera.*``, the start pose found in the first frame,
the default tracker), beside the same clip uncropped, in these variants:

- ``full_calib``: the whole frame, the true intrinsics given (``camera.file``);
- ``crop_calib``: the crop, its true intrinsics given (the crop shifts and scales ``K``);
- ``crop_hfov``: the crop with only the default guess ``camera.hfov_deg=60`` (a crop is a
  zoom: its true field of view is narrower).

Each run is scored in its own camera frame against the ground truth in the true camera's
(the scoring of ``experiments/video_without_plate.py``), over frames 1.. and the ten standard
joints: ``rr`` root-relative MPJPE, ``PA`` PA-MPJPE, ``cam`` camera-frame MPJPE, and ``upper``
the MPJPE of the head, shoulders, elbows and wrists relative to the thorax (what the arm
exercises measure, without the pelvis that the crop hides); the start's found camera pitch
against the true one, and the runs refused at the start; and whether the reliability marks
tell the truth (:func:`arm_marks`): the arms' angle errors where the marks say an arm, or only
its forearm, was unseen, and the frames they make unsure.

    python experiments/live_upper_body.py [--split dev] [--frames 60] [--only NAME,...] [--sharp]

``--sharp``: the crop from the same sequence rendered again at the smallest whole multiple of
its size whose crop is at least 320 pixels wide (same clip, body, room and camera,
``eetorch.synth.mocap_suite.render_mocap_sequence``, into ``outputs/live_upper_body/hires/``),
downsampled to 320x240: a webcam's own resolution of the upper body, where the plain crop of a
320x240 render is upscaled about twice (blurred); the full frame stays the sequence's.

Writes ``outputs/live_upper_body/<split>.json`` (``<split>_sharp.json``) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

import eetorch.live  # noqa: E402, F401  (the config resolvers)
from eetorch.data import load_sequence  # noqa: E402
from eetorch.errors import InputError  # noqa: E402
from eetorch.exercise.live import run_live  # noqa: E402
from eetorch.joints import STANDARD_JOINTS  # noqa: E402
from eetorch.metrics import project_points  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from video_without_plate import score, to_camera  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "mocap"
OUT = ROOT / "outputs" / "live_upper_body"
J = {n: i for i, n in enumerate(STANDARD_JOINTS)}
UPPER = [J[n] for n in ("head", "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist",
                        "r_wrist")]  # fmt: skip
VARIANTS = ("full_calib", "crop_calib", "crop_hfov")
SIZE = (320, 240)


def crop_window(seq, frames: int) -> tuple[int, int, int, int]:
    """``(x0, y0, w, h)``: waist up over the first ``frames`` (module docstring)."""
    uv = project_points(seq.camera_dict, seq.gt_joints[:frames])  # (T, 10, 2)
    torso = np.nanmedian(np.abs(uv[:, J["thorax"], 1] - uv[:, J["pelvis"], 1]))
    top = np.nanmin(uv[:, [J["head"], J["l_wrist"], J["r_wrist"]], 1]) - 0.35 * torso
    bottom = np.nanmin(uv[:, J["pelvis"], 1]) - 0.15 * torso  # above the hips, always
    W, H = seq.image_size
    top, bottom = max(0.0, top), min(float(H), bottom)
    h = bottom - top
    w = min(float(W), 4.0 / 3.0 * h)
    h = 0.75 * w
    top = bottom - h
    cx = float(np.nanmedian(uv[:, J["thorax"], 0]))
    x0 = int(round(min(max(0.0, cx - w / 2), W - w)))
    return x0, int(round(max(0.0, top))), int(round(w)), int(round(h))


def crop_K(K: np.ndarray, box) -> np.ndarray:
    """Intrinsics of the crop ``box`` resized to :data:`SIZE` (pixel centres at integers)."""
    x0, y0, w, h = box
    s = SIZE[0] / w
    K2 = np.array(K, dtype=np.float64)
    K2[0, 2] = (K2[0, 2] - x0 + 0.5) * s - 0.5
    K2[1, 2] = (K2[1, 2] - y0 + 0.5) * (SIZE[1] / h) - 0.5
    K2[0, 0] *= s
    K2[1, 1] *= SIZE[1] / h
    return K2


def write_video(frames, path: Path, fps: float, box=None) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    size = SIZE if box is not None else (frames[0].shape[1], frames[0].shape[0])
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
    for f in frames:
        if box is not None:
            x0, y0, w, h = box
            f = cv2.resize(f[y0 : y0 + h, x0 : x0 + w], SIZE, interpolation=cv2.INTER_AREA)
        wr.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def write_calibration(K: np.ndarray, size, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", int(size[0]))
    fs.write("image_height", int(size[1]))
    fs.write("camera_matrix", np.asarray(K, dtype=np.float64))
    fs.write("distortion_coefficients", np.zeros((1, 5)))
    fs.release()
    return path


def pitch_deg(cam: dict) -> float:
    z = np.asarray(cam["R"], dtype=np.float64)[2]  # the optical axis in world coordinates
    return float(np.degrees(np.arcsin(np.clip(z[2], -1, 1))))


def upper_mm(est, est_cam, gt, gt_cam, per_joint: bool = False):
    """MPJPE of head, shoulders, elbows, wrists relative to the thorax, frames 1.. (mm);
    ``per_joint``: ``{joint: mm}`` instead (the left and right joints together)."""
    e, g = to_camera(est[1:], est_cam), to_camera(gt[1:], gt_cam)
    ok = np.isfinite(e).all((1, 2)) & np.isfinite(g).all((1, 2))
    e = e[ok][:, UPPER] - e[ok][:, J["thorax"] : J["thorax"] + 1]
    g = g[ok][:, UPPER] - g[ok][:, J["thorax"] : J["thorax"] + 1]
    err = 1e3 * np.linalg.norm(e - g, axis=-1)  # (T, 7)
    if not per_joint:
        return float(err.mean())
    names = [STANDARD_JOINTS[j].removeprefix("l_").removeprefix("r_") for j in UPPER]
    return {n: float(err[:, [i for i, m in enumerate(names) if m == n]].mean()) for n in names}


def arm_marks(out: Path, gt: np.ndarray) -> dict:
    """Per arm-frame (side and frame) of a run's ``angles.csv``, by what the marks say of that
    arm (``seen``; ``forearm``: the wrist unseen, the upper arm seen; ``arm``: the shoulder or
    elbow unseen): ``{mark: [frames, shoulder elevation abs error sum, elbow flexion abs error
    sum]}`` against the truth ``gt (T, 10, 3)`` (both angles read against the trunk, so each
    run's own camera frame does not matter); and the share of frames shoulder abduction
    (the experiment's exercise) is unsure under the marks' rule before the forearm had its own
    (``unsure_before``: any of its arm's joints unseen) and now (``unsure_now``)."""
    import csv

    from eetorch.angles import clinical_angles

    with open(out / "angles.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    truth = clinical_angles(gt[: len(rows)])
    res = {m: [0, 0.0, 0.0] for m in ("seen", "forearm", "arm")}
    before = now = 0
    for t, r in enumerate(rows):
        flags = set(filter(None, (r.get("unsure") or "").split(";")))
        body = any(not f.endswith(("_arm_lost", "_forearm_lost", "_leg_lost")) for f in flags)
        before += body or any(f"{s}_{a}_lost" in flags for s in "lr" for a in ("arm", "forearm"))
        now += body or any(f"{s}_arm_lost" in flags for s in "lr")
        for s in "lr":
            mark = ("arm" if f"{s}_arm_lost" in flags
                    else "forearm" if f"{s}_forearm_lost" in flags else "seen")  # fmt: skip
            errs = []
            for k in (f"{s}_shoulder_elevation", f"{s}_elbow_flexion"):
                v, g = float(r[k]) if r[k] else np.nan, float(truth[k][t])
                errs.append(abs(v - g) if np.isfinite(v) and np.isfinite(g) else np.nan)
            if all(np.isfinite(errs)):
                res[mark][0] += 1
                res[mark][1] += errs[0]
                res[mark][2] += errs[1]
    return {"marks": res, "unsure_before": before / len(rows), "unsure_now": now / len(rows)}


def sharp_source(seq, d: Path, box, T: int):
    """``(sequence, box)``: ``seq`` rendered again at the smallest whole multiple of its size
    whose crop ``box`` is at least :data:`SIZE` wide (itself where it already is), its box."""
    import dataclasses
    import math

    from eetorch.synth.mocap_suite import find_bvh_dir, render_mocap_sequence, suite_plan

    k = math.ceil(SIZE[0] / box[2])
    if k <= 1:
        return seq, box
    info = json.loads((d.parent.parent / "suite.json").read_text(encoding="utf-8"))
    (v,) = [
        v for v in suite_plan(int(info["seed"])) if v.name == d.name and v.split == d.parent.name
    ]
    W, H = v.size
    out = OUT / "hires" / d.parent.name / f"{d.name}_x{k}"
    if not (out / "sequence.json").is_file():
        render_mocap_sequence(out, dataclasses.replace(v, size=(k * W, k * H)),
                              find_bvh_dir("auto"), fps=seq.fps, first_frames=T)  # fmt: skip
    hi = load_sequence(out)
    same = all(np.allclose(hi.camera_dict[key], seq.camera_dict[key]) for key in ("R", "t"))
    if not same or not np.allclose(hi.gt_joints[:T], seq.gt_joints[:T], atol=1e-6):
        raise ValueError(f"{out}: its ground truth or camera pose is not {d}'s")
    return hi, tuple(int(round(k * x)) for x in box)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--split", default="dev")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--only", default="")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--sharp", action="store_true", help="the crop rendered at a webcam's "
                    "resolution (see the module docstring)")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    dirs = sorted(p.parent for p in (DATA / args.split).glob("*/sequence.json"))
    if args.only:
        dirs = [d for d in dirs if d.name in args.only.split(",")]
    table: dict[str, dict] = {}
    for d in dirs:
        seq = load_sequence(d)
        T = min(args.frames, seq.num_frames)
        frames = [seq.frames[i] for i in range(T)]
        box = crop_window(seq, T)
        K = np.asarray(seq.camera_dict["K"], dtype=np.float64)
        src, sbox = (seq, box) if not args.sharp else sharp_source(seq, d, box, T)
        crop_cam = dict(
            seq.camera_dict,
            K=crop_K(np.asarray(src.camera_dict["K"], dtype=np.float64), sbox).tolist(),
        )
        base = OUT / (f"{args.split}_sharp" if args.sharp else args.split) / d.name
        full = write_video(frames, base / "full.mp4", seq.fps)
        crop_frames = frames if src is seq else [src.frames[i] for i in range(T)]
        crop = write_video(crop_frames, base / "crop.mp4", seq.fps, sbox)
        cal_full = write_calibration(K, seq.image_size, base / "full.yml")
        cal_crop = write_calibration(crop_cam["K"], SIZE, base / "crop.yml")
        gt = seq.gt_joints[:T]
        for v in VARIANTS:
            video, cal = (full, cal_full) if v.startswith("full") else (crop, cal_crop)
            over = [f"source={video}", "display.window=false", "record=false",
                    "report.stills=0", "report.all_angles=false", f"threads={args.threads}"]  # fmt: skip
            if v.endswith("calib"):
                over.append(f"camera.file={cal}")
            with initialize_config_dir(str(ROOT / "conf"), version_base="1.3"):
                cfg = OmegaConf.to_container(compose("exercise_live", overrides=over), resolve=True)
            out = base / v
            row: dict = {"box": list(box), "crop_source": list(src.image_size)}
            try:
                rep = run_live(cfg, out)
            except InputError as err:
                row["refused"] = str(err)
                table[f"{v}/{d.name}"] = row
                print(f"{d.name} {v}: refused ({err})", flush=True)
                continue
            with np.load(out / "poses.npz") as z:
                est = z["joints3d"]
            est_cam = rep["assumed"]["camera"]
            true_cam = seq.camera_dict if v.startswith("full") else crop_cam
            k = int(rep["assumed"].get("start_frame", 0))  # frames before had no start
            row["start_frame"] = k
            row.update(score(est, est_cam, gt[k:], true_cam))
            row["upper_mm"] = upper_mm(est, est_cam, gt[k:], true_cam)
            row["upper_joints_mm"] = upper_mm(est, est_cam, gt[k:], true_cam, per_joint=True)
            row["pitch_source"] = rep["assumed"].get("pitch_source")
            row["pitch_error_deg"] = pitch_deg(est_cam) - pitch_deg(true_cam)
            row["reprojection_rel"] = rep["assumed"]["reprojection_rel"]
            row["flags_unsure_fraction"] = json.loads((out / "summary.json").read_text())[
                "reliability"
            ]["fraction_unsure"]
            row["arm_marks"] = arm_marks(out, gt[k:])
            table[f"{v}/{d.name}"] = row
            print(f"{d.name} {v}: rr {row['rr_mm']:.0f} PA {row['pa_mm']:.0f} upper "
                  f"{row['upper_mm']:.0f} cam {row['cam_mm']:.0f} mm, pitch error "
                  f"{row['pitch_error_deg']:+.1f} deg", flush=True)  # fmt: skip
    OUT.mkdir(parents=True, exist_ok=True)
    name = f"{args.split}_sharp" if args.sharp else args.split
    (OUT / f"{name}.json").write_text(json.dumps(table, indent=2) + "\n", encoding="utf-8")
    summarise(table, [d.name for d in dirs])


def summarise(table: dict, names: list[str]) -> None:
    both = [n for n in names if all("rr_mm" in table.get(f"{v}/{n}", {}) for v in VARIANTS)]
    print(f"\n| variant | tracked | refused | rr mm | PA mm | upper mm | cam mm | "
          f"pitch error deg (median abs) | unsure frames | upper mm on the {len(both)} all tracked |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for v in VARIANTS:
        rows = [table[f"{v}/{n}"] for n in names if f"{v}/{n}" in table]
        ok = [r for r in rows if "rr_mm" in r]

        def m(k, rs=ok):
            return statistics.mean(r[k] for r in rs) if rs else float("nan")

        pe = statistics.median(abs(r["pitch_error_deg"]) for r in ok) if ok else float("nan")
        common = [table[f"{v}/{n}"] for n in both]
        print(f"| {v} | {len(ok)} | {len(rows) - len(ok)} | {m('rr_mm'):.0f} | {m('pa_mm'):.0f} | "
              f"{m('upper_mm'):.0f} | {m('cam_mm'):.0f} | {pe:.1f} | "
              f"{100 * m('flags_unsure_fraction'):.0f} % | {m('upper_mm', common):.0f} |")  # fmt: skip
    print("\nupper mm by joint (head, shoulders, elbows, wrists; relative to the thorax):")
    print("| variant | head | shoulder | elbow | wrist |")
    print("|---|---|---|---|---|")
    for v in VARIANTS:
        ok = [table[f"{v}/{n}"] for n in names if "upper_joints_mm" in table.get(f"{v}/{n}", {})]
        cells = [
            statistics.mean(r["upper_joints_mm"][j] for r in ok) if ok else float("nan")
            for j in ("head", "shoulder", "elbow", "wrist")
        ]
        print(f"| {v} | " + " | ".join(f"{c:.0f}" for c in cells) + " |")
    print(
        "\nThe marks against the truth (arm-frames; shoulder elevation / elbow flexion mean "
        "abs error, deg) and shoulder abduction's unsure frames under the rule before / now:"
    )
    print("| variant | arm seen | forearm unseen | arm unseen | unsure before | unsure now |")
    print("|---|---|---|---|---|---|")
    for v in VARIANTS:
        ok = [table[f"{v}/{n}"] for n in names if "arm_marks" in table.get(f"{v}/{n}", {})]
        cells = []
        for mark in ("seen", "forearm", "arm"):
            n = sum(r["arm_marks"]["marks"][mark][0] for r in ok)
            e1 = sum(r["arm_marks"]["marks"][mark][1] for r in ok) / max(n, 1)
            e2 = sum(r["arm_marks"]["marks"][mark][2] for r in ok) / max(n, 1)
            cells.append(f"{n}: {e1:.1f} / {e2:.1f}")
        b = statistics.mean(r["arm_marks"]["unsure_before"] for r in ok) if ok else float("nan")
        w = statistics.mean(r["arm_marks"]["unsure_now"] for r in ok) if ok else float("nan")
        print(f"| {v} | {' | '.join(cells)} | {100 * b:.0f} % | {100 * w:.0f} % |")


if __name__ == "__main__":
    main()
