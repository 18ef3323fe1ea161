"""Contact sheet of a rendered mocap suite (:mod:`eetorch.synth.mocap_suite`): the first and
middle frame of every sequence with the ground-truth joints drawn (red: the subject's left,
blue: its right, yellow: spine and head), one labelled tile per sequence.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from eetorch.data import STANDARD_JOINTS, load_sequence

BONES = [
    ("pelvis", "thorax", (255, 220, 0)),
    ("thorax", "neck", (255, 220, 0)),
    ("neck", "head", (255, 220, 0)),
    ("thorax", "l_shoulder", (255, 60, 60)),
    ("l_shoulder", "l_elbow", (255, 60, 60)),
    ("l_elbow", "l_wrist", (255, 60, 60)),
    ("thorax", "r_shoulder", (60, 120, 255)),
    ("r_shoulder", "r_elbow", (60, 120, 255)),
    ("r_elbow", "r_wrist", (60, 120, 255)),
]
TILE_H = 180


def _project(seq, X: np.ndarray) -> np.ndarray:
    """World points ``(J, 3)`` -> pixels ``(J, 2)`` with the sequence's pinhole camera."""
    c = seq.camera_dict
    K, R, t = (np.asarray(c[k], dtype=np.float64) for k in ("K", "R", "t"))
    xc = X @ R.T + t
    uv = xc @ K.T
    return uv[:, :2] / uv[:, 2:3]


def _annotate(seq, i: int) -> np.ndarray:
    img = np.ascontiguousarray(seq.frames[i])
    uv = _project(seq, seq.gt_joints[i])
    idx = STANDARD_JOINTS.index
    th = max(1, img.shape[1] // 320)
    for a, b, col in BONES:
        pa, pb = uv[idx(a)], uv[idx(b)]
        cv2.line(img, tuple(int(v) for v in pa), tuple(int(v) for v in pb), col, th, cv2.LINE_AA)
    for p in uv:
        cv2.circle(img, tuple(int(v) for v in p), 2 * th, (255, 255, 255), -1, cv2.LINE_AA)
    scale = TILE_H / img.shape[0]
    return cv2.resize(img, (int(round(img.shape[1] * scale)), TILE_H), interpolation=cv2.INTER_AREA)


def contact_sheet(suite_dir: str | Path, out: str | Path, columns: int = 4) -> Path:
    """Write the contact sheet of the suite in ``suite_dir`` (its ``suite.json``) to ``out``."""
    suite_dir, out = Path(suite_dir), Path(out)
    suite = json.loads((suite_dir / "suite.json").read_text())
    tiles = []
    for entry in suite["sequences"]:
        seq = load_sequence(suite_dir / entry["path"])
        pair = np.concatenate([_annotate(seq, 0), _annotate(seq, seq.num_frames // 2)], axis=1)
        bar = np.full((22, pair.shape[1], 3), 30, np.uint8)
        label = f"{entry['path']}  {seq.image_size[0]}x{seq.image_size[1]} az {entry['azimuth_deg']:.0f}"
        label += "" if entry["plate"] else " noplate"
        label += f" {entry['clutter']}" if entry["clutter"] != "none" else ""
        cv2.putText(
            bar, label, (4, 15), cv2.FONT_HERSHEY_SIMPLEX, 0.38, (255, 255, 255), 1, cv2.LINE_AA
        )
        tiles.append(np.concatenate([bar, pair], axis=0))
        seq.close()
    w = max(t.shape[1] for t in tiles)
    tiles = [np.pad(t, ((0, 0), (0, w - t.shape[1]), (0, 0))) for t in tiles]
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[k : k + columns], axis=1) for k in range(0, len(tiles), columns)]
    sheet = np.concatenate(rows, axis=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(out), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    return out


__all__ = ["contact_sheet"]
