"""Benchmark of the image likelihood: ms per frame (features once + energy of all particles).

Runs the batched torch likelihood for 25, 100, 1,000 and 5,000 particles at 320x240 and 640x480
with L = 10 limbs, beside a straightforward per-particle, per-limb loop in numpy/OpenCV (same
maths: cv2 features, cv2.remap sampling, bincount histograms, closed-form EMDs, a cv2.ellipse
silhouette) for the small particle counts only. Reports medians of several repeats, the
loop / batched ratio, microseconds per particle, and the peak resident memory of the largest
run; prints a table and writes JSON.

    python experiments/bench_likelihood.py [--threads N] [--repeats R] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import torch

from eetorch.features import compute_features
from eetorch.likelihood import LikelihoodConfig, energy_terms, train_appearance

L = 10


def make_scene(width: int, height: int, seed: int = 0):
    """Textured background and ten thick, coloured, striped bars; returns HWC float32 images."""
    rng = np.random.default_rng(seed)
    s = width / 320.0
    noise = cv2.GaussianBlur(rng.random((height, width, 3)).astype(np.float32), (0, 0), 2.0 * s)
    bg = np.clip(0.45 + 0.6 * (noise - 0.5), 0, 1).astype(np.float32)
    joints = {  # a frontal upper body in 320x240 coordinates
        "pelvis": (160, 200), "thorax": (160, 80), "neck": (160, 62), "head": (160, 35),
        "l_sh": (190, 85), "r_sh": (130, 85), "l_el": (225, 130), "r_el": (95, 130),
        "l_wr": (250, 175), "r_wr": (70, 175), "l_hip": (180, 200), "r_hip": (140, 200),
    }  # fmt: skip
    bones = [("pelvis", "thorax", 46), ("thorax", "neck", 12), ("neck", "head", 26),
             ("thorax", "l_sh", 12), ("thorax", "r_sh", 12), ("l_sh", "l_el", 16),
             ("r_sh", "r_el", 16), ("l_el", "l_wr", 12), ("r_el", "r_wr", 12),
             ("l_hip", "r_hip", 14)]  # fmt: skip
    frame = bg.copy()
    yy, xx = np.mgrid[0:height, 0:width].astype(np.float32)
    segs, widths = [], []
    for i, (a, b, t) in enumerate(bones):
        p, q = np.array(joints[a], float) * s, np.array(joints[b], float) * s
        t = t * s
        d = np.linalg.norm(q - p)
        n = np.array([-(q - p)[1], (q - p)[0]]) / d
        poly = np.array([p + n * t / 2, q + n * t / 2, q - n * t / 2, p - n * t / 2])
        mask = np.zeros((height, width), np.uint8)
        cv2.fillPoly(mask, [np.round(poly).astype(np.int32)], 1)
        hsv = np.array([[[36.0 * i, 0.3 + 0.065 * i, 1.0]]], np.float32)
        colour = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0]
        ang = 0.6 * i
        phase = (xx * math.cos(ang) + yy * math.sin(ang)) * (2 * math.pi / ((4 + i % 4) * s))
        tex = colour[None, None, :] * (0.55 + 0.45 * (np.sin(phase) > 0))[..., None]
        frame = np.where(mask[..., None] > 0, tex, frame)
        segs.append([p, q])
        widths.append((t / d) ** 2)
    return frame.astype(np.float32), bg, np.array(segs), np.array(widths)


# ------------------------------------------------------------------ per-particle reference loop


def loop_features(img: np.ndarray, bg: np.ndarray, cfg: LikelihoodConfig) -> dict:
    sat = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)[..., 1]
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE) / 8.0
    stack = np.ascontiguousarray(np.dstack([sat, gx, gy, cv2.magnitude(gx, gy)]))
    h, w = round(img.shape[0] * cfg.bg_scale), round(img.shape[1] * cfg.bg_scale)
    diff = np.abs(img - bg).max(-1)
    fg = cv2.resize(diff, (w, h), interpolation=cv2.INTER_AREA) > cfg.bg_threshold
    return {"stack": stack, "fg": fg.astype(np.uint8)}


def _lin_hist(values, weights, k, lo, hi, circular):
    pos = (values - lo) / ((hi - lo) / k) - 0.5
    pos = np.mod(pos, k) if circular else np.clip(pos, 0, k - 1)
    i0 = np.floor(pos).astype(np.int64)
    f = pos - i0
    i1 = (i0 + 1) % k if circular else np.minimum(i0 + 1, k - 1)
    h = np.bincount(i0 % k, weights * (1 - f), k) + np.bincount(i1, weights * f, k)
    return (h + 1e-8 / k) / (h.sum() + 1e-8)


def loop_energy(feats, seg, width, model, cfg: LikelihoodConfig) -> tuple[np.ndarray, np.ndarray]:
    """Appearance energy and background distance of every particle, one particle and limb at
    a time: ``(P,)`` each; the energy is ``app + alpha_B * d_B``."""
    stack, fg = feats["stack"], feats["fg"]
    H, W = stack.shape[:2]
    h, w = fg.shape
    sx, sy = w / W, h / H
    K = cfg.bins
    t = np.linspace(-2.5, 2.5, cfg.patch)
    A, B = np.meshgrid(t, t, indexing="ij")
    gauss = np.exp(-(A**2 + B**2) / 2)
    app, d_b = np.zeros(len(seg)), np.zeros(len(seg))
    for p in range(len(seg)):
        sil = np.zeros((h, w), np.uint8)
        e = 0.0
        for n in range(seg.shape[1]):
            s0, s1 = seg[p, n]
            d = float(np.hypot(*(s1 - s0)))
            v1 = (s1 - s0) / d if d > 0 else np.array([1.0, 0.0])
            v2 = np.array([-v1[1], v1[0]])
            sd1 = max(d, cfg.min_length) / 5.0
            sd2 = sd1 * math.sqrt(width[n])
            mu = (s0 + s1) / 2
            x = (mu[0] + A * sd1 * v1[0] + B * sd2 * v2[0]).astype(np.float32)
            y = (mu[1] + A * sd1 * v1[1] + B * sd2 * v2[1]).astype(np.float32)
            smp = cv2.remap(stack, x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            cov = np.clip(np.minimum(x + 1, W - x), 0, 1) * np.clip(np.minimum(y + 1, H - y), 0, 1)
            wgt = (gauss * cov).ravel()
            sat, gx, gy, beta = (smp[..., c].ravel() for c in range(4))
            psi = np.arctan2(gx * v2[0] + gy * v2[1], gx * v1[0] + gy * v1[1])
            hs = _lin_hist(sat, wgt, K, 0.0, 1.0, False)
            ht = _lin_hist(psi, wgt * beta, K, -math.pi, math.pi, True)
            emd_c = np.abs(np.cumsum(hs - model["sat"][n])[:-1]).sum() / K
            dt = np.cumsum(ht - model["tex"][n])
            emd_t = np.abs(dt - np.median(dt)).sum() / K
            e += model["alpha_T"][n] * emd_t + model["alpha_C"][n] * emd_c
            centre = ((mu[0] + 0.5) * sx - 0.5, (mu[1] + 0.5) * sy - 0.5)
            axes = (2.5 * sd1 * sx, 2.5 * sd2 * sy)
            ang = math.degrees(math.atan2(v1[1], v1[0]))
            sh = 16  # 4 fractional bits
            cv2.ellipse(
                sil,
                (round(centre[0] * sh), round(centre[1] * sh)),
                (round(axes[0] * sh), round(axes[1] * sh)),
                ang, 0, 360, 1, -1, cv2.LINE_8, 4,
            )  # fmt: skip
        app[p] = e
        d_b[p] = np.count_nonzero(sil != fg) / (h * w)
    return app, d_b


# ------------------------------------------------------------------ measurement


def _median_ms(fn, repeats: int) -> tuple[float, object]:
    res = fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * statistics.median(times), res


def _rss_kib(field: str) -> int | None:
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def _reset_peak_rss() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as fh:
            fh.write("5")
        return True
    except OSError:
        return False


def _setup(width: int, height: int, cfg: LikelihoodConfig):
    img_np, bg_np, seg_np, w_np = make_scene(width, height)
    img = torch.from_numpy(img_np).permute(2, 0, 1).contiguous()
    bg = torch.from_numpy(bg_np).permute(2, 0, 1).contiguous()
    seg0 = torch.tensor(seg_np, dtype=torch.float32).unsqueeze(0)
    wid = torch.tensor(w_np, dtype=torch.float32)
    feats = compute_features(img, bg, cfg.bg_threshold, cfg.bg_scale)
    model = train_appearance(feats, seg0, wid, cfg)
    return (img_np, bg_np, seg_np, w_np), (img, bg, seg0, wid), model


def peak_memory(width: int, height: int, P: int) -> float | None:
    """Peak resident memory (MiB) of one frame above the resident memory just before it."""
    cfg = LikelihoodConfig()
    _, (img, bg, seg0, wid), model = _setup(width, height, cfg)
    seg = seg0 + 5.0 * torch.randn(P, L, 2, 2, generator=torch.Generator().manual_seed(0))
    base = _rss_kib("VmRSS:")
    if base is None or not _reset_peak_rss():
        return None
    f = compute_features(img, bg, cfg.bg_threshold, cfg.bg_scale)
    energy_terms(f, seg, wid, model)
    hwm = _rss_kib("VmHWM:")
    return None if hwm is None else (hwm - base) / 1024.0


def _peak_in_fresh_process(width: int, height: int, P: int, threads: int | None) -> float | None:
    cmd = [sys.executable, __file__, "--peak", str(width), str(height), str(P)]
    if threads is not None:
        cmd += ["--threads", str(threads)]
    res = subprocess.run(cmd, capture_output=True, text=True, check=False)
    try:
        return json.loads(res.stdout.strip().splitlines()[-1])["peak_mib"]
    except (IndexError, ValueError, KeyError, TypeError):
        return None


def run(threads: int | None, repeats: int, out: Path) -> dict:
    if threads is not None:
        torch.set_num_threads(threads)
    cfg = LikelihoodConfig()
    gen = torch.Generator().manual_seed(0)
    rows = []
    for width, height in [(320, 240), (640, 480)]:
        (img_np, bg_np, _, w_np), (img, bg, seg0, wid), model = _setup(width, height, cfg)
        model_np = {k: getattr(model, k).numpy().astype(np.float64) for k in
                    ("sat", "tex", "alpha_T", "alpha_C")}  # fmt: skip
        feat_ms, _ = _median_ms(
            lambda: compute_features(img, bg, cfg.bg_threshold, cfg.bg_scale), 4 * repeats
        )
        for P in (25, 100, 1000, 5000):
            scale = width / 320.0
            seg = seg0 + 5.0 * scale * torch.randn(P, L, 2, 2, generator=gen)

            def frame(seg=seg):
                f = compute_features(img, bg, cfg.bg_threshold, cfg.bg_scale)
                return energy_terms(f, seg, wid, model)

            reps = repeats if P <= 1000 else max(3, repeats // 2)
            peak = _peak_in_fresh_process(width, height, P, threads) if P == 5000 else None
            ms, e_t = _median_ms(frame, reps)
            row = {
                "image": f"{width}x{height}", "particles": P, "limbs": L,
                "features_ms": round(feat_ms, 3), "batched_ms_per_frame": round(ms, 3),
                "batched_us_per_particle": round(1e3 * (ms - feat_ms) / P, 2),
                "loop_ms_per_frame": None, "speedup": None,
                "max_abs_diff_appearance": None, "max_abs_diff_background": None,
                "peak_rss_mib_above_baseline": None if peak is None else round(peak, 1),
            }  # fmt: skip
            if P <= 100:
                seg_np_p = seg.numpy().astype(np.float64)

                def loop(seg_np_p=seg_np_p):
                    lf = loop_features(img_np, bg_np, cfg)
                    return loop_energy(lf, seg_np_p, w_np, model_np, cfg)

                lms, e_loop = _median_ms(loop, max(2, repeats // 2))
                row["loop_ms_per_frame"] = round(lms, 2)
                row["speedup"] = round(lms / ms, 1)
                app, d_b = e_loop
                row["max_abs_diff_appearance"] = float(
                    np.abs(app - e_t.limbs.sum(-1).numpy()).max()
                )
                row["max_abs_diff_background"] = float(np.abs(d_b - e_t.background.numpy()).max())
            rows.append(row)
            print(_fmt(row), flush=True)
    result = {
        "torch": torch.__version__, "threads": torch.get_num_threads(),
        "cpu_count": os.cpu_count(), "machine": platform.processor() or platform.machine(),
        "load_average_at_end": os.getloadavg() if hasattr(os, "getloadavg") else None,
        "config": {k: getattr(cfg, k) for k in cfg.__dataclass_fields__},
        "dtype": "float32", "repeats": repeats, "rows": rows,
        "notes": "ms per frame = compute_features + energy_terms of all particles (median); "
                 "loop = numpy/OpenCV per-particle, per-limb reference (features included); "
                 "max_abs_diff_*: batched vs loop (appearance energy; d_B, where the loop's "
                 "cv2.ellipse rasterises the silhouette differently from the exact span count); "
                 "peak = VmHWM - VmRSS of one frame in a fresh process",
    }  # fmt: skip
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    return result


HEADER = (
    f"{'image':>8} {'P':>5} {'feat ms':>8} {'batched ms':>11} {'us/particle':>11} "
    f"{'loop ms':>9} {'speedup':>8} {'d app':>9} {'d bg':>9} {'peak MiB':>9}"
)


def _fmt(r: dict) -> str:
    f = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
    return (
        f"{r['image']:>8} {r['particles']:>5} {r['features_ms']:>8.2f} "
        f"{r['batched_ms_per_frame']:>11.2f} {r['batched_us_per_particle']:>11.1f} "
        f"{f(r['loop_ms_per_frame'], '>9.1f')} {f(r['speedup'], '>8.1f')} "
        f"{f(r['max_abs_diff_appearance'], '>9.1e')} {f(r['max_abs_diff_background'], '>9.1e')} "
        f"{f(r['peak_rss_mib_above_baseline'], '>9.1f')}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's)")
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_likelihood.json"))
    ap.add_argument("--peak", type=int, nargs=3, metavar=("W", "H", "P"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.peak:  # internal: peak memory of one frame, measured in a fresh process
        if args.threads is not None:
            torch.set_num_threads(args.threads)
        print(json.dumps({"peak_mib": peak_memory(*args.peak)}))
        return
    print(f"torch {torch.__version__}, threads {args.threads or torch.get_num_threads()}")
    print(HEADER)
    run(args.threads, args.repeats, args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
