"""The refactoring check: the same poses, bit for bit, before and after a commit.

Runs the paper's filters (``+experiment=ee25``, ``+experiment=fp100``), the online fit (the
default), the fit with the session smoother and the live loop from the embedded default
sequence's frames, on the first ``--frames`` frames each, and prints (or saves, or compares)
a SHA-256 of every array of each run's ``poses.npz`` (``live``: ``live_poses.npz`` when
written, else its ``angles.csv``).

    python experiments/poses_unchanged.py --save /tmp/before.json     # on the commit before
    python experiments/poses_unchanged.py --check /tmp/before.json    # after: exit 1 if any differ

Add ``--sequence DIR`` for another sequence (e.g. a mocap benchmark sequence).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

RUNS = {
    "fit": [],
    "smoother": ["smoother=sequence"],
    "ee25": ["+experiment=ee25"],
    "fp100": ["+experiment=fp100"],
}


def _hash_npz(path: Path) -> dict[str, str]:
    with np.load(path, allow_pickle=False) as z:
        return {k: hashlib.sha256(np.ascontiguousarray(z[k]).tobytes()).hexdigest() for k in z}


def _run(module: str, args: list[str], out: Path) -> None:
    cmd = [sys.executable, "-m", module, *args, f"hydra.run.dir={out}"]
    res = subprocess.run(cmd, capture_output=True, text=True)
    if res.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({res.returncode}):\n{res.stderr[-2000:]}")


def hashes(sequence: str | None, frames: int) -> dict[str, dict[str, str]]:
    """``{run: {array: sha256}}`` of every run of :data:`RUNS` and the live loop."""
    from eetorch.synth.default import default_sequence

    seq = sequence or str(default_sequence())
    out: dict[str, dict[str, str]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, extra in RUNS.items():
            d = Path(tmp) / name
            _run(
                "eetorch.run", [f"sequence.path={seq}", f"sequence.max_frames={frames}", *extra], d
            )
            out[name] = _hash_npz(d / "poses.npz")
        d = Path(tmp) / "live"
        _run("eetorch.live", [f"sequence.path={seq}", f"max_frames={frames}", "display=false"], d)
        files = sorted(d.glob("*.npz")) or [d / "angles.csv"]
        out["live"] = {}
        for f in files:
            if f.suffix == ".npz":
                out["live"].update({f"{f.name}:{k}": v for k, v in _hash_npz(f).items()})
            else:
                out["live"][f.name] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sequence", default=None, help="a sequence directory (default: embedded)")
    ap.add_argument("--frames", type=int, default=15)
    ap.add_argument("--save", type=Path, default=None)
    ap.add_argument("--check", type=Path, default=None)
    a = ap.parse_args()
    now = hashes(a.sequence, a.frames)
    if a.save:
        a.save.write_text(json.dumps(now, indent=1) + "\n")
    if a.check:
        before = json.loads(a.check.read_text())
        bad = [
            f"{r}:{k}" for r in before for k in before[r] if now.get(r, {}).get(k) != before[r][k]
        ]
        for b in bad:
            print(f"differs: {b}")
        print(
            f"{sum(len(v) for v in before.values()) - len(bad)} arrays identical, {len(bad)} differ"
        )
        return 1 if bad else 0
    print(json.dumps(now, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
