"""Drift episodes: where the tracker's skeleton leaves the person that the detector sees.

    python experiments/drift.py RUNS MEDIAPIPE_RUNS [--select OVERRIDE] [--margin 1.5]
        [--floor 5] [--json FILE]

``RUNS`` and ``MEDIAPIPE_RUNS`` are folders of finished runs (``metrics.json`` and
``poses.npz``; the second as ``experiments/mediapipe_baseline.py`` writes them), matched by
their ``sequence_path``. Per sequence and per frame, the 2-D error (px) of the tracker's
projected standard joints against the projected truth, beside MediaPipe's placed 3-D
projected the same way (:func:`eetorch.metrics.mpjpe_2d_per_frame` for both). A frame *drifts*
where the tracker's error exceeds ``margin`` times MediaPipe's and MediaPipe's plus ``floor``
px; an *episode* is a run of such frames. Per sequence: the mean 2-D errors and their ratio,
the drift frames (%), the episodes and the longest (frames and seconds). Exit 2 if nothing
matches.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from eetorch.data import load_sequence
from eetorch.joints import to_standard
from eetorch.metrics import mpjpe_2d_per_frame
from eetorch.report import find_runs


def _by_sequence(base: Path, select: str | None = None) -> dict[str, Path]:
    out = {}
    for run in find_runs([base]):
        d = Path(run)
        over = d / ".hydra" / "overrides.yaml"
        if select and not (over.is_file() and select in over.read_text().split()):
            continue
        m = json.loads((d / "metrics.json").read_text())
        if (d / "poses.npz").is_file() and m.get("sequence_path"):
            out[str(Path(m["sequence_path"]).resolve())] = d
    return out


def _joints(run: Path) -> np.ndarray:
    with np.load(run / "poses.npz", allow_pickle=False) as z:
        return to_standard(z["joints3d"], [str(n) for n in z["joint_names"]])


def episodes(drift: np.ndarray) -> list[int]:
    """Lengths of the runs of ``True`` in ``drift (T,)``."""
    out, n = [], 0
    for d in drift:
        if d:
            n += 1
        elif n:
            out.append(n)
            n = 0
    if n:
        out.append(n)
    return out


def compare(run: Path, mp: Path, seq_dir: str, margin: float, floor: float) -> dict:
    seq = load_sequence(seq_dir)
    seq.close()
    gt = seq.gt_joints
    a, b = _joints(run), _joints(mp)
    T = min(len(a), len(b), len(gt))
    ea = mpjpe_2d_per_frame(a[1:T], gt[1:T], seq.camera)
    eb = mpjpe_2d_per_frame(b[1:T], gt[1:T], seq.camera)
    ok = np.isfinite(ea) & np.isfinite(eb)
    drift = ok & (ea > margin * eb) & (ea > eb + floor)
    ep = episodes(drift)
    fps = float(seq.fps)
    return {
        "sequence": Path(seq_dir).name,
        "frames": int(ok.sum()),
        "tracker_px": float(np.mean(ea[ok])),
        "mediapipe_px": float(np.mean(eb[ok])),
        "ratio": float(np.mean(ea[ok]) / max(np.mean(eb[ok]), 1e-9)),
        "drift_pct": 100.0 * float(drift.sum()) / max(int(ok.sum()), 1),
        "episodes": len(ep),
        "longest_frames": max(ep, default=0),
        "longest_s": max(ep, default=0) / fps,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    p.add_argument("runs", type=Path)
    p.add_argument("mediapipe", type=Path)
    p.add_argument("--margin", type=float, default=1.5)
    p.add_argument("--floor", type=float, default=5.0)
    p.add_argument("--json", type=Path, default=None)
    p.add_argument("--select", default=None, metavar="OVERRIDE",
                   help="only the runs of a sweep with this override, e.g. inference.recover=0.1")  # fmt: skip
    a = p.parse_args(argv)
    runs, mps = _by_sequence(a.runs, a.select), _by_sequence(a.mediapipe)
    rows = [compare(runs[k], mps[k], k, a.margin, a.floor) for k in sorted(runs) if k in mps]
    if not rows:
        print(f"drift: error: no sequence has a run in both {a.runs} and {a.mediapipe}",
              file=sys.stderr)  # fmt: skip
        return 2
    print("| sequence | tracker px | MediaPipe px | ratio | drift % | episodes | longest s |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['sequence']} | {r['tracker_px']:.1f} | {r['mediapipe_px']:.1f} | "
              f"{r['ratio']:.2f} | {r['drift_pct']:.0f} | {r['episodes']} | {r['longest_s']:.1f} |")  # fmt: skip
    above = sum(r["ratio"] > 1.0 for r in rows)
    above10 = sum(r["ratio"] > 1.1 for r in rows)
    drift = np.mean([r["drift_pct"] for r in rows])
    longest = max(r["longest_s"] for r in rows)
    print(f"\n{len(rows)} sequences: tracker above MediaPipe on {above} ({above10} by > 10 %), "
          f"mean {np.mean([r['tracker_px'] for r in rows]):.1f} vs "
          f"{np.mean([r['mediapipe_px'] for r in rows]):.1f} px, drift {drift:.1f} % of frames, "
          f"longest episode {longest:.1f} s")  # fmt: skip
    if a.json is not None:
        a.json.write_text(json.dumps({"sequences": rows}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
