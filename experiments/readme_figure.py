"""The README's picture: a live session's overlay beside the top of its exercise report.

Runs ``python -m eetorch.live`` on the embedded default sequence (a lateral raise of both arms,
320x240, rendered on first use into ``~/.cache/eetorch``; no window, so the overlay is recorded
to ``live.mp4``), takes the overlay frame just after the live count has turned to 1 (the first
repetition's carrier fallen 1.5 ``min_rom`` below its peak), screenshots the session's
``report.html`` in headless Chromium (its title, *How it went* and the angle curve) and writes
the two side by side as one small JPEG.

    python experiments/readme_figure.py [--out docs/readme.jpg] [--size 1000x400] [--keep DIR]

Needs Chromium on ``PATH`` (``chromium`` or ``chromium-browser``); without it the report's
angle curve alone (decoded from ``report.html``) stands in for the screenshot.
"""

from __future__ import annotations

import argparse
import base64
import csv
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXERCISE = "shoulder_abduction"
# the report trimmed to what a reader of the README takes in at a glance
TRIM_CSS = (
    "<style>body{margin:10px 14px;max-width:none} h1{font-size:1.2em;margin:0 0 0.2em}"
    " h2{margin:0.7em 0 0.3em} .box{padding:4px 12px} .box ul{margin:4px 0;padding-left:20px}"
    "</style>"
)


def run_live(seq: Path, outdir: Path) -> None:
    """``python -m eetorch.live`` on ``seq`` into ``outdir`` (live.mp4, report.html, ...)."""
    cmd = [sys.executable, "-m", "eetorch.live", f"sequence.path={seq}", f"exercise={EXERCISE}",
           "display=false", f"hydra.run.dir={outdir}"]  # fmt: skip
    env = dict(os.environ, OMP_NUM_THREADS="1")
    r = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    if r.returncode != 0 or not (outdir / "live.mp4").is_file():
        sys.exit(f"readme_figure: eetorch.live failed ({r.returncode}):\n{r.stderr[-2000:]}")


def overlay_frame(outdir: Path) -> int:
    """The first frame after the first repetition's peak where every carrier has fallen
    1.5 ``min_rom`` below it: the live counter has counted it by then (its count, the last
    range of motion and the dial on the picture)."""
    from eetorch.catalogue import get_exercise

    ex = get_exercise(EXERCISE)
    with open(outdir / "repetitions.csv", newline="") as f:
        reps = list(csv.DictReader(f))
    with open(outdir / "angles.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    if not reps:
        return len(rows) // 2
    carriers = ex.carriers()
    t = np.array([float(r["time_s"]) for r in rows])
    a = np.array([[float(r[c] or "nan") for c in carriers] for r in rows])
    peak_s, peak = float(reps[0]["peak_s"]), min(float(r["peak_angle"]) for r in reps[:2])
    after = (t > peak_s) & np.all(a <= peak - 1.5 * ex.min_rom, axis=1)
    return int(np.argmax(after)) if after.any() else len(rows) - 1


def read_frame(video: Path, index: int) -> np.ndarray:
    """Frame ``index`` of ``video`` (BGR)."""
    cap = cv2.VideoCapture(str(video))
    frame = None
    for _ in range(index + 1):
        ok, img = cap.read()
        if not ok:
            break
        frame = img
    cap.release()
    if frame is None:
        sys.exit(f"readme_figure: {video} has no frames")
    return frame


def content_bottom(img: np.ndarray, background: int = 250) -> int:
    """The last row of ``img`` with anything on it darker than the page's white."""
    rows = np.where((img.min(axis=2) < background).any(axis=1))[0]
    return int(rows[-1]) + 1 if rows.size else img.shape[0]


def report_image(report: Path, work: Path, width: int) -> np.ndarray:
    """The report's title, *How it went* and angle curve as an image ``width`` CSS px wide
    (rendered at twice the pixels; BGR)."""
    html = report.read_text()
    exe = next((p for p in (shutil.which(n) for n in ("chromium", "chromium-browser")) if p), None)
    curve = re.search(r'<img alt="angle curve" src="data:image/png;base64,([^"]+)"', html)
    if exe is None:
        print("readme_figure: no Chromium on PATH; the angle curve alone", file=sys.stderr)
        buf = np.frombuffer(base64.b64decode(curve.group(1)), np.uint8)
        return cv2.imdecode(buf, cv2.IMREAD_COLOR)
    body = html.index("<body>") + len("<body>")
    end = html.index(">", curve.start()) + 1 if curve else len(html)
    part = html[body:end]
    part = re.sub(r'<p class="meta">.*?</p>', "", part, flags=re.S)  # path and date
    part = re.sub(r"<p>Prescription:.*?</p>", "", part, flags=re.S)
    part = part.replace("<h2>Angle over time</h2>", "")  # the curve has its own title
    page = work / "report_top.html"
    page.write_text(html[:body] + TRIM_CSS + part + "</body></html>")
    png = work / "report_top.png"
    with tempfile.TemporaryDirectory() as profile:
        subprocess.run(
            [exe, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
             "--no-first-run", "--disable-background-networking", "--disable-component-update",
             f"--user-data-dir={profile}", "--force-device-scale-factor=2",
             f"--window-size={width},1200", f"--screenshot={png}", page.resolve().as_uri()],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
    img = cv2.imread(str(png))
    if img is None:
        sys.exit(f"readme_figure: Chromium wrote no screenshot of {page}")
    return img[: content_bottom(img) + 12]


def fit(img: np.ndarray, w: int, h: int) -> np.ndarray:
    """``img`` scaled to fit ``w`` x ``h`` (aspect kept), centred on white."""
    s = min(w / img.shape[1], h / img.shape[0])
    size = (max(1, round(img.shape[1] * s)), max(1, round(img.shape[0] * s)))
    small = cv2.resize(img, size, interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_CUBIC)
    out = np.full((h, w, 3), 255, np.uint8)
    y, x = (h - size[1]) // 2, (w - size[0]) // 2
    out[y : y + size[1], x : x + size[0]] = small
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "readme.jpg")
    ap.add_argument("--size", default="1000x400", help="WIDTHxHEIGHT of the picture")
    ap.add_argument("--frame", type=int, default=None, help="the overlay frame (default: above)")
    ap.add_argument("--quality", type=int, default=82, help="JPEG quality")
    ap.add_argument("--keep", type=Path, default=None, help="keep the live session's files here")
    a = ap.parse_args()
    from eetorch.synth.default import default_sequence

    width, height = (int(v) for v in a.size.lower().split("x"))
    left_w = round(height * 4 / 3)  # the overlay's 4:3 at the picture's height
    seq = default_sequence()
    with tempfile.TemporaryDirectory() as tmp:
        work = a.keep if a.keep is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        live = work / "live"
        run_live(seq, live)
        index = a.frame if a.frame is not None else overlay_frame(live)
        frame = read_frame(live / "live.mp4", index)
        report = report_image(live / "report.html", work, width - left_w - 4)
        pic = np.full((height, width, 3), 255, np.uint8)
        pic[:, :left_w] = fit(frame, left_w, height)
        pic[:, left_w : left_w + 4] = 200
        pic[:, left_w + 4 :] = fit(report, width - left_w - 4, height)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(a.out), pic, [cv2.IMWRITE_JPEG_QUALITY, a.quality])
    print(f"{a.out}: {width}x{height}, overlay frame {index}, {a.out.stat().st_size / 1024:.0f} kB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
