"""Nothing of a session is lost: kill trials on real ``python -m eetorch.live`` processes.

For each of SIGTERM, SIGHUP and SIGINT, ``--trials`` live sessions from a 10-s clip (the
embedded default's frames, back and forth, 25 fps) are sent the signal after 30-70 % of the
frames (the recording's fragments counted on disk, one a second); a session is lost unless
its live.json, report, angles and record row are written with the right ending and its
recording is readable by OpenCV with at least 90 % of the frames processed. SIGKILL trials:
the record passes ``PRAGMA integrity_check``, every earlier session is still there, and the
next session records. Then the record's own cost: its open and finish against the session's
wall time.

    python experiments/bench_kill.py --trials 5 --out outputs/bench_kill

Prints a Markdown table (docs/record.md quotes it).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import sqlite3
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import cv2

from eetorch.data.sequence import readable_frames

ROOT = Path(__file__).resolve().parents[1]
FAST = ["display=false", "report.stills=1", "exercise=shoulder_abduction", "patient=bench"]


def make_clip(path: Path, frames: int = 250) -> Path:
    from eetorch.data import load_sequence
    from eetorch.synth.default import default_sequence

    seq = load_sequence(default_sequence())
    n = seq.num_frames
    order = list(range(n)) + list(range(n - 1, -1, -1))
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 25.0, seq.image_size)
    for i in range(frames):
        wr.write(cv2.cvtColor(seq.frames[order[i % len(order)]], cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def start(clip: Path, run: Path, records: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "eetorch.live", f"source={clip}", f"records={records}"]
    cmd += [f"hydra.run.dir={run}", *FAST, *extra]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def fragments(path: Path) -> int:
    """The fragments on disk (``moof`` boxes), one a second of the recording."""
    try:
        return path.read_bytes().count(b"moof")
    except FileNotFoundError:
        return 0


def signal_when(proc: subprocess.Popen, run: Path, k: int, sig: int) -> bool:
    """Send ``sig`` once ``k`` fragments are on disk; False if the session ended first."""
    while fragments(run / "live.mp4") < k:
        if proc.poll() is not None:
            return False
        time.sleep(0.02)
    proc.send_signal(sig)
    return True


def trial(clip: Path, run: Path, records: Path, sig: int, k: int) -> dict:
    proc = start(clip, run, records)
    sent = signal_when(proc, run, k, sig)
    proc.wait(timeout=300)
    out = {"signal": signal.Signals(sig).name, "sent_at_s": k, "sent": sent, "rc": proc.returncode}
    if sig == signal.SIGKILL:
        return out
    try:
        live = json.loads((run / "live.json").read_text())
    except (OSError, ValueError):
        return {**out, "lost": True, "why": "no live.json"}
    with sqlite3.connect(records) as c:
        row = c.execute(
            "SELECT ended, frames FROM sessions WHERE run_dir = ?", (str(run),)
        ).fetchone()
    n = int(live["frames"])
    video = readable_frames(run / "live.mp4")
    files = all((run / f).is_file() for f in ("report.html", "angles.csv", "poses.npz"))
    ok = (
        files
        and row is not None
        and row[0] == live["ended"]
        and row[1] == n
        and video >= 0.9 * n
        and proc.returncode == 0
    )
    return {**out, "frames": n, "ended": live["ended"], "readable": video, "lost": not ok}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--out", type=Path, default=Path("outputs/bench_kill"))
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    a.out = a.out.resolve()  # the record keeps run directories as absolute paths
    a.out.mkdir(parents=True, exist_ok=True)
    rng = random.Random(a.seed)
    clip = make_clip(a.out / "clip.mp4")
    records = a.out / f"records_{int(time.time())}.sqlite"
    rows = []
    for sig in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGKILL):
        for i in range(a.trials):
            k = rng.randint(3, 7)  # 30-70 % of a 10-s clip
            run = a.out / f"{signal.Signals(sig).name}_{i}_{int(time.time() * 1000)}"
            r = trial(clip, run, records, sig, k)
            if sig == signal.SIGKILL:
                with sqlite3.connect(records) as c:
                    r["integrity"] = c.execute("PRAGMA integrity_check").fetchone()[0]
                    before = c.execute("SELECT count(*) FROM sessions").fetchone()[0]
                nxt = a.out / f"after_kill_{i}_{int(time.time() * 1000)}"
                p = start(clip, nxt, records, "max_frames=10")
                p.wait(timeout=300)
                with sqlite3.connect(records) as c:
                    after = c.execute("SELECT count(*) FROM sessions").fetchone()[0]
                    ended = c.execute(
                        "SELECT ended FROM sessions WHERE run_dir = ?", (str(nxt),)
                    ).fetchone()
                r["next_recorded"] = after == before + 1 and ended == ("max_frames",)
                r["readable"] = readable_frames(run / "live.mp4")
                r["lost"] = not (r["integrity"] == "ok" and r["next_recorded"])
            rows.append(r)
            print(json.dumps(r), flush=True)
    # the record's cost: open + finish of a session against the sessions' wall time
    from eetorch.clinic.record import Record

    with sqlite3.connect(records) as c:
        summary, walls = c.execute(
            "SELECT summary, duration_s FROM sessions WHERE summary IS NOT NULL LIMIT 1"
        ).fetchone()
    costs = []
    for i in range(20):
        sid = f"cost{i}_{time.time_ns()}"
        t0 = time.perf_counter()
        with Record.open(a.out / "cost.sqlite") as rec:
            rec.open_session(
                sid, patient="bench", exercise="shoulder_abduction", source="video",
                started=datetime.now().astimezone(), run_dir=None,
            )  # fmt: skip
        with Record.open(a.out / "cost.sqlite") as rec:
            rec.finish_session(
                sid, ended="end_of_source", summary=json.loads(summary), duration_s=walls,
                frames=1,
            )  # fmt: skip
        costs.append(time.perf_counter() - t0)
    costs.sort()
    print("\n| signal | trials | lost | frames processed | readable / processed |")
    print("|---|---|---|---|---|")
    for name in ("SIGTERM", "SIGHUP", "SIGINT"):
        rs = [r for r in rows if r["signal"] == name]
        fr = [r.get("frames", 0) for r in rs]
        ratio = [r["readable"] / r["frames"] for r in rs if r.get("frames")]
        print(
            f"| {name} | {len(rs)} | {sum(r['lost'] for r in rs)} | {min(fr)}-{max(fr)} of 250 "
            f"| {min(ratio, default=0):.2f}-{max(ratio, default=0):.2f} |"
        )
    ks = [r for r in rows if r["signal"] == "SIGKILL"]
    print(
        f"| SIGKILL | {len(ks)} | {sum(r['lost'] for r in ks)} | integrity ok in "
        f"{sum(r['integrity'] == 'ok' for r in ks)}, next session recorded in "
        f"{sum(r['next_recorded'] for r in ks)} | recording {min(r['readable'] for r in ks)}-"
        f"{max(r['readable'] for r in ks)} frames readable |"
    )
    med = costs[len(costs) // 2]
    print(
        f"\nthe record's open + finish of a session: median {1e3 * med:.1f} ms "
        f"({100 * med / walls:.2f} % of a {walls:.1f}-s session)"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
