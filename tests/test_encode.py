"""eetorch.data.encode: H.264 in fragmented MP4, read back with OpenCV and Chromium, after
SIGKILL and on a full disk. Real processes and files, no mocks."""

from __future__ import annotations

import inspect
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from system import chromium_exe, chromium_run

from eetorch.data.encode import VideoWriter, WriteError, open_writer

ROOT = Path(__file__).resolve().parents[1]


def pattern(i: int, w: int, h: int, noise: float = 0.0) -> np.ndarray:
    """Frame ``i``: a smooth RGB pattern ``(h, w, 3)`` uint8 that moves with ``i`` (frames
    differ from each other by more than the codec's error), plus sensor-like noise."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    r = 128 + 90 * np.sin(2 * np.pi * (xx / w + i / 40))
    g = 128 + 90 * np.cos(2 * np.pi * (yy / h - i / 25))
    b = 60 + 150 * ((xx + yy + 4 * i) % (w + h)) / (w + h)
    img = np.stack([r, g, b], -1)
    if noise:
        img += np.random.default_rng(i).normal(0, noise, img.shape[:2])[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def read_all(path: Path) -> list[np.ndarray]:
    """Every frame OpenCV decodes from ``path``, RGB ``(H, W, 3)``; ``[]`` when unreadable."""
    cap = cv2.VideoCapture(str(path))
    out = []
    while cap.isOpened():
        ok, bgr = cap.read()
        if not ok:
            break
        out.append(bgr[..., ::-1])
    cap.release()
    return out


def mad(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a.astype(np.int16) - b).mean())


def child_env() -> dict[str, str]:
    return {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }


# ----------------------------------------------------------------------------- read back


@pytest.mark.parametrize("size", [(320, 240), (161, 121)], ids=["even", "odd"])
def test_frames_read_back_with_opencv(tmp_path, size):
    w, h = size
    path = tmp_path / "v.mp4"
    n = 50
    with open_writer(path, 30.0, size) as vw:
        for i in range(n):
            vw.write(pattern(i, w, h))
        assert vw.frames_written == n
    assert vw.encoded_size == (w + w % 2, h + h % 2)
    cap = cv2.VideoCapture(str(path))
    assert cap.get(cv2.CAP_PROP_FRAME_WIDTH) == w + w % 2  # odd sizes: padded by one pixel
    assert cap.get(cv2.CAP_PROP_FRAME_HEIGHT) == h + h % 2
    assert cap.get(cv2.CAP_PROP_FPS) == pytest.approx(30.0)
    cap.release()
    frames = read_all(path)
    assert len(frames) == n
    for i, f in enumerate(frames):
        assert mad(f[:h, :w], pattern(i, w, h)) < 8, i
    if w % 2:  # the padding repeats the last column and row
        assert mad(frames[0][:h, w], frames[0][:h, w - 1]) < 8
        assert mad(frames[0][h, :w], frames[0][h - 1, :w]) < 8


def test_bad_frames_and_a_closed_writer(tmp_path):
    vw = VideoWriter(tmp_path / "v.mp4", 25, (64, 48))
    with pytest.raises(ValueError, match=r"frame 0 is uint8 \(48, 63, 3\), expected"):
        vw.write(np.zeros((48, 63, 3), np.uint8))
    with pytest.raises(ValueError, match="float32"):
        vw.write(np.zeros((48, 64, 3), np.float32))
    vw.write(pattern(0, 64, 48)[:, :, :])
    vw.write(np.asfortranarray(pattern(1, 64, 48)))  # not C-contiguous
    vw.close()
    vw.close()  # a second close does nothing
    with pytest.raises(ValueError, match="closed"):
        vw.write(pattern(2, 64, 48))
    assert len(read_all(tmp_path / "v.mp4")) == 2


def test_a_writer_closed_at_once_leaves_an_mp4_without_frames(tmp_path):
    VideoWriter(tmp_path / "v.mp4", 30, (64, 48)).close()
    cap = cv2.VideoCapture(str(tmp_path / "v.mp4"))
    assert cap.isOpened() and not cap.read()[0]
    cap.release()


def test_bad_settings_raise_value_error_at_once(tmp_path):
    with pytest.raises(ValueError, match="bogus"):
        VideoWriter(tmp_path / "v.mp4", 30, (64, 48), preset="bogus")
    with pytest.raises(ValueError, match="bad video size"):
        VideoWriter(tmp_path / "v.mp4", 0, (64, 48))


def test_a_file_that_cannot_be_created_raises_write_error(tmp_path):
    path = tmp_path / "missing" / "v.mp4"
    with pytest.raises(WriteError) as exc:
        VideoWriter(path, 30, (64, 48))
    assert str(exc.value) == f"{path}: could not be written (No such file or directory)"
    assert isinstance(exc.value, OSError) and exc.value.filename == str(path)


# ----------------------------------------------------------------------------- SIGKILL

WRITER = (
    "import numpy as np\n"
    + inspect.getsource(pattern)
    + r"""
import sys, time
path, kind = sys.argv[1], sys.argv[2]
if kind == "ours":
    from eetorch.data.encode import VideoWriter
    vw = VideoWriter(path, 30.0, (320, 240), fragment_s=1.0)
    write = vw.write
else:  # OpenCV's writer as eetorch uses it today
    import cv2
    vw = cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), 30.0, (320, 240))
    write = lambda rgb: vw.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
t0 = time.perf_counter()
for i in range(100000):
    write(pattern(i, 320, 240, noise=2.0))
    print(i + 1, flush=True)  # frames written
    time.sleep(max(0.0, t0 + (i + 1) / 30.0 - time.perf_counter()))
"""
)


def test_a_recording_survives_sigkill(tmp_path):
    """A writer killed (SIGKILL) after ~3 s at 30 fps, 320x240, a keyframe a second: OpenCV
    reads every frame up to the fragment being filled (about 90 written, 60 to 90 read).
    OpenCV's own mp4v writer, killed the same way, leaves a file without its ``moov`` that
    OpenCV cannot open (0 frames read; checked here as the control)."""
    fps, fragment_s = 30.0, 1.0
    procs = {}
    for kind in ("ours", "opencv"):
        procs[kind] = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(tmp_path / f"{kind}.mp4"), kind],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=child_env(),
        )
    written = {}
    for proc in procs.values():  # the clock starts at the first frame (after the imports)
        first = proc.stdout.readline()
        assert first.strip() == "1", proc.stderr.read()
    time.sleep(3.0)
    for proc in procs.values():
        proc.send_signal(signal.SIGKILL)
    for kind, proc in procs.items():
        out, err = proc.communicate(timeout=30)
        assert proc.returncode == -signal.SIGKILL, err
        written[kind] = int(out.split()[-1]) if out.split() else 1
    n = written["ours"]
    assert n >= 60  # it did run at about 30 fps for about 3 s
    frames = read_all(tmp_path / "ours.mp4")
    assert n - 2 * fps * fragment_s <= len(frames) <= n + 1, (n, len(frames))
    for i, f in enumerate(frames):
        assert mad(f, pattern(i, 320, 240, noise=2.0)) < 8, i
    assert written["opencv"] >= 60
    assert len(read_all(tmp_path / "opencv.mp4")) < len(frames)  # 0: no moov atom


# ----------------------------------------------------------------------------- full disk

FILLER = (
    "import numpy as np\n"
    + inspect.getsource(pattern)
    + r"""
import json, resource, signal, sys
path, limit, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # past the limit, write() fails with EFBIG
resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from eetorch.data.encode import VideoWriter, WriteError
vw = VideoWriter(path, 30.0, (320, 240), fragment_s=0.5)
where = "write"
try:
    for i in range(n):
        vw.write(pattern(i, 320, 240, noise=3.0))
    where = "close"
    vw.close()
    print(json.dumps({"written": vw.frames_written}))
except WriteError as err:
    vw.close()  # after the error: releases the file, raises nothing
    print(json.dumps({"written": vw.frames_written, "where": where, "error": str(err),
                      "errno": err.errno}))
"""
)


def fill(path: Path, limit: int, n: int) -> dict:
    r = subprocess.run(
        [sys.executable, "-c", FILLER, str(path), str(limit), str(n)],
        capture_output=True,
        text=True,
        env=child_env(),
        timeout=120,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    return json.loads(r.stdout.splitlines()[-1])


def test_a_file_size_limit_raises_write_error_from_write(tmp_path):
    """RLIMIT_FSIZE (SIGXFSZ ignored): the write past it fails with EFBIG; ``write()`` raises
    WriteError naming the file, and the fragments written before it stay readable."""
    path, limit = tmp_path / "v.mp4", 400_000
    res = fill(path, limit, 1000)
    assert res["where"] == "write", res
    assert res["error"] == f"{path}: could not be written (File too large)"
    assert res["errno"] == 27  # EFBIG
    assert path.stat().st_size == limit
    frames = read_all(path)
    g = 15  # fragment_s=0.5 at 30 fps
    assert g <= len(frames) <= res["written"], (len(frames), res)
    assert len(frames) >= res["written"] - 2 * g, (len(frames), res)
    for i, f in enumerate(frames):
        assert mad(f, pattern(i, 320, 240, noise=3.0)) < 8, i


def test_a_file_size_limit_hit_by_the_last_fragment_raises_from_close(tmp_path):
    """The last fragment is written by ``close()``: a limit between the size before it and
    the final size makes ``close()`` raise (PyAV's own ``close()`` reports nothing)."""
    n = 40  # fragments of 15 frames: 30 written during write(), 10 by close()
    free = fill(tmp_path / "free.mp4", 2**40, n)
    assert free == {"written": n}
    before = VideoWriter(tmp_path / "probe.mp4", 30.0, (320, 240), fragment_s=0.5)
    for i in range(n):
        before.write(pattern(i, 320, 240, noise=3.0))
    size_before = (tmp_path / "probe.mp4").stat().st_size
    before.close()
    size_after = (tmp_path / "free.mp4").stat().st_size
    assert (tmp_path / "probe.mp4").stat().st_size == size_after  # the encoding is repeatable
    path = tmp_path / "v.mp4"
    res = fill(path, (size_before + size_after) // 2, n)
    assert res == {
        "written": n,
        "where": "close",
        "error": f"{path}: could not be written (File too large)",
        "errno": 27,
    }
    assert 30 <= len(read_all(path)) < n


def test_a_full_tmpfs_raises_write_error(tmp_path):
    """A real full disk: a 600 KiB tmpfs (root only; skipped where mount is not permitted)."""
    if os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    mnt = Path(tempfile.mkdtemp(dir=tmp_path))
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=600k", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        path = mnt / "v.mp4"
        vw = VideoWriter(path, 30.0, (320, 240), fragment_s=0.5)
        with pytest.raises(WriteError) as exc:
            for i in range(10_000):
                vw.write(pattern(i, 320, 240, noise=3.0))
        vw.close()
        assert str(exc.value) == f"{path}: could not be written (No space left on device)"
        assert exc.value.errno == 28  # ENOSPC
        frames = read_all(path)
        assert 15 <= len(frames) <= vw.frames_written
        assert len(frames) >= vw.frames_written - 30
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


# ----------------------------------------------------------------------------- Chromium

PAGE = """<!DOCTYPE html><html><body><pre id="out">pending</pre><script>
const out = document.getElementById('out'), v = document.createElement('video');
v.muted = true; v.preload = 'auto';
function show(ev, more) {
  out.textContent = JSON.stringify(Object.assign({event: ev, readyState: v.readyState,
    videoWidth: v.videoWidth, videoHeight: v.videoHeight, duration: v.duration,
    error: v.error && (v.error.code + ' ' + v.error.message)}, more || {}));
}
// loadeddata does not promise that the frame is ready to draw (headless Chromium on a loaded
// machine gives a black canvas now and then): draw again, 50 ms apart, up to 20 times while
// it is all black; a video that really is black still reads black
function grab(tries) {
  const c = document.createElement('canvas'); c.width = v.videoWidth; c.height = v.videoHeight;
  const g = c.getContext('2d'); g.drawImage(v, 0, 0);
  const p = Array.from(g.getImageData(c.width >> 1, c.height >> 1, 1, 1).data);
  if (p[0] + p[1] + p[2] === 0 && tries > 0) { setTimeout(() => grab(tries - 1), 50); return; }
  show('loadeddata', {pixel: p});
}
v.addEventListener('loadeddata', () => grab(20));
v.addEventListener('error', () => show('error'));
v.src = location.hash.slice(1);
</script></body></html>
"""


def chromium_video(exe: str, video: Path) -> dict:
    """Load ``video`` in a ``<video>`` of a page in headless Chromium ``exe``: what the page
    saw after ``loadeddata`` (or ``error``), read from ``--dump-dom``."""
    page = video.parent / "page.html"
    page.write_text(PAGE)
    r = chromium_run(
        exe,
        f"{page.resolve().as_uri()}#{video.name}",
        "--allow-file-access-from-files",  # the canvas may read the file's pixels
        "--virtual-time-budget=10000",
        "--dump-dom",
    )
    dom = r.stdout
    assert '<pre id="out">' in dom, r.stderr[-2000:]
    text = dom.split('<pre id="out">', 1)[1].split("</pre>", 1)[0]
    assert text != "pending", r.stderr[-2000:]
    return json.loads(text)


def test_chromium_plays_the_recording_and_a_killed_one(tmp_path):
    exe = chromium_exe()
    w, h, colour = 161, 121, (200, 60, 40)
    (tmp_path / "done").mkdir()
    (tmp_path / "killed").mkdir()
    with VideoWriter(tmp_path / "done" / "v.mp4", 30.0, (w, h)) as vw:
        for i in range(45):
            vw.write(np.full((h, w, 3), colour if i < 30 else (40, 60, 200), np.uint8))
        # what is on disk now is what a SIGKILL leaves: the first fragment, no trailer
        shutil.copy(tmp_path / "done" / "v.mp4", tmp_path / "killed" / "v.mp4")
    for name, duration in (("done", 1.5), ("killed", 1.0)):
        res = chromium_video(exe, tmp_path / name / "v.mp4")
        assert res["event"] == "loadeddata", res
        assert res["readyState"] >= 2 and (res["videoWidth"], res["videoHeight"]) == (162, 122)
        assert res["duration"] == pytest.approx(duration, abs=0.05), res
        assert np.abs(np.subtract(res["pixel"][:3], colour)).max() <= 12, res  # BT.601 as tagged
    # the check can fail: OpenCV's mp4v (MPEG-4 Part 2) does not play in Chromium
    (tmp_path / "mp4v").mkdir()
    cvw = cv2.VideoWriter(
        str(tmp_path / "mp4v" / "v.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (160, 120)
    )
    for _ in range(30):
        cvw.write(np.full((120, 160, 3), 100, np.uint8))
    cvw.release()
    res = chromium_video(exe, tmp_path / "mp4v" / "v.mp4")
    assert res["event"] == "error" and res["videoWidth"] == 0, res
