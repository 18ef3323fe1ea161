"""A live session stopped the ordinary way loses nothing: real ``python -m eetorch.live``
processes on a short clip, sent SIGTERM, SIGHUP and SIGINT mid-session (the report, angles,
poses and the record written, the recording readable), and SIGKILL (the record intact, every
earlier session kept, the next session recorded)."""

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from eetorch.clinic.record import Record
from eetorch.data import load_sequence
from eetorch.data.sequence import readable_frames

ROOT = Path(__file__).resolve().parents[1]
FAST = [
    "display=false",
    "report.stills=1",
    "report.all_angles=false",
    "exercise=shoulder_abduction",
]


@pytest.fixture(scope="module")
def clip(short_sequence, tmp_path_factory):
    """A 6-s clip (150 frames at 25 fps) of the rendered lateral raise, back and forth."""
    pytest.importorskip("mediapipe")
    seq = load_sequence(short_sequence)
    order = list(range(40)) + list(range(39, -1, -1))
    path = tmp_path_factory.mktemp("clip") / "raise.mp4"
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), seq.fps, seq.image_size)
    for i in range(150):
        wr.write(cv2.cvtColor(seq.frames[order[i % 80]], cv2.COLOR_RGB2BGR))
    wr.release()
    return path


def _start(clip, run_dir: Path, records: Path, *extra: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "eetorch.live", f"source={clip}", "patient=anna"]
    cmd += [f"records={records}", f"hydra.run.dir={run_dir}", *FAST, *extra]
    return subprocess.Popen(cmd, cwd=run_dir.parent, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)  # fmt: skip


def _when_recording(proc: subprocess.Popen, run_dir: Path, timeout: float = 120.0) -> None:
    """Wait until the session has tracked a second of frames (its first fragment is on disk)."""
    video = run_dir / "live.mp4"
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"eetorch.live ended before the signal:\n{proc.stdout.read()[-3000:]}")
        if video.is_file() and video.stat().st_size > 2000:
            return
        time.sleep(0.05)
    proc.kill()
    pytest.fail("no recording after 120 s")


@pytest.mark.slow
@pytest.mark.parametrize(
    "sig, ending",
    [(signal.SIGTERM, "terminated"), (signal.SIGHUP, "hangup"), (signal.SIGINT, "interrupted")],
)
def test_a_signal_ends_the_session_like_quitting(clip, tmp_path, sig, ending):
    run_dir, records = tmp_path / "run", tmp_path / "records.sqlite"
    proc = _start(clip, run_dir, records)
    _when_recording(proc, run_dir)
    proc.send_signal(sig)
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    live = json.loads((run_dir / "live.json").read_text())
    assert live["ended"] == ending and 25 <= live["frames"] < 150, live
    for f in ("report.html", "angles.csv", "summary.json", "poses.npz"):
        assert (run_dir / f).is_file(), f
    assert len((run_dir / "angles.csv").read_text().splitlines()) == live["frames"] + 1
    assert readable_frames(run_dir / "live.mp4") >= 0.9 * live["frames"]
    with Record.open(records, create=False) as rec:
        (row,) = rec.sessions("anna")
    assert row["ended"] == ending and row["frames"] == live["frames"]
    assert row["source"] == "video" and row["report"] == str(run_dir / "report.html")
    assert row["count"] == live["report_count"]


@pytest.mark.slow
def test_after_sigkill_the_record_is_intact_and_the_next_session_records(clip, tmp_path):
    records = tmp_path / "records.sqlite"
    first = tmp_path / "first"
    proc = _start(clip, first, records, "max_frames=20")
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out[-3000:]
    killed = tmp_path / "killed"
    proc = _start(clip, killed, records)
    _when_recording(proc, killed)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    with sqlite3.connect(records) as c:
        assert c.execute("PRAGMA integrity_check").fetchone() == ("ok",)
    assert readable_frames(killed / "live.mp4") >= 25  # the recording up to its last second
    last = tmp_path / "last"
    proc = _start(clip, last, records, "max_frames=20")
    out, _ = proc.communicate(timeout=180)
    assert proc.returncode == 0, out[-3000:]
    with Record.open(records, create=False) as rec:
        rows = {Path(r["run_dir"]).name: r for r in rec.sessions("anna")}
    assert set(rows) == {"first", "killed", "last"}
    assert rows["first"]["ended"] == rows["last"]["ended"] == "max_frames"
    assert rows["killed"]["ended"] == "unknown"  # opened at the start, never finished
    assert rows["first"]["frames"] == rows["last"]["frames"] == 20


class _StallingCamera:
    """A camera (the capture interface of ``cv2.VideoCapture``) that gives three frames and
    then hangs, as an unplugged or frozen webcam does; there is no real camera here."""

    def __init__(self):
        import threading

        import numpy as np

        self.frame, self.n, self.released = np.zeros((24, 32, 3), np.uint8), 0, threading.Event()

    def read(self):
        self.n += 1
        if self.n <= 3:
            return True, self.frame
        self.released.wait(30)  # hangs until released
        return False, None

    def release(self):
        self.released.set()


def test_a_camera_that_stops_delivering_is_lost_not_a_hang():
    from eetorch.session.stream import CameraFeed

    feed = CameraFeed(_StallingCamera(), 25.0, "camera 0")
    feed.stall_s = 0.5
    got = []
    t0 = time.monotonic()
    while (f := feed.next()) is not None:
        got.append(f.index)
    assert time.monotonic() - t0 < 5  # the session ends: it does not wait for ever
    assert 1 <= len(got) <= 3 and got == sorted(got)
    feed.close()
