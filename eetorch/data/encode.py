"""Session recordings: H.264 in fragmented MP4 that survive any stop up to their last fragment.

OpenCV's ``cv2.VideoWriter`` (fourcc ``mp4v``) writes the MP4 index (``moov``) when it is
released: a process killed (SIGKILL, power loss) leaves a file no player opens; MPEG-4 Part 2
does not play in a browser; and a full disk goes unsaid (frames are dropped silently).

:class:`VideoWriter` encodes with PyAV (FFmpeg's libx264, in PyAV's wheels) into a fragmented
MP4: an empty ``moov`` first (``empty_moov``), then one ``moof`` + ``mdat`` fragment per
keyframe (``frag_keyframe``, a keyframe every ``fragment_s`` seconds). Each fragment reaches
the file when it completes (``flush_packets=1``: without it FFmpeg holds up to 32 KiB in its
I/O buffer) and, with ``sync=True``, the disk (:func:`os.fdatasync`). A stop loses at most the
fragment being filled (``fragment_s`` seconds); ``tune=zerolatency`` keeps the encoder from
holding frames back (no lookahead, no B-frames). The file plays in Chromium (H.264 in MP4).

The bytes go through a file descriptor of our own, not FFmpeg's file protocol: PyAV's
``close()`` swallows a failed last write (the trailer) and returns as if all went well; here
every failure to write (``ENOSPC``, ``EFBIG``, ``EIO``) raises :class:`WriteError` from
:meth:`VideoWriter.write` or :meth:`VideoWriter.close`. The fragments completed before it
stay readable.

Frames are RGB, ``(H, W, 3)`` uint8, converted to yuv420p (BT.601, limited range, tagged so).
yuv420p needs even sizes: an odd width or height is padded by one pixel (the last column or
row repeated), so the video is ``(W + W % 2, H + H % 2)`` (:attr:`VideoWriter.encoded_size`).
"""

from __future__ import annotations

import errno
import os
from fractions import Fraction
from pathlib import Path

import av
import cv2
import numpy as np

from eetorch.errors import WriteError

__all__ = ["MOVFLAGS", "VideoWriter", "WriteError", "open_writer"]

MOVFLAGS = "frag_keyframe+empty_moov+default_base_moof"
"""The MP4 muxer's flags: a fragment per keyframe, the ``moov`` (without samples) first."""


class _File:
    """The file FFmpeg writes into (PyAV calls :meth:`write`): keeps the first error, which
    PyAV may not report, and writes all of each buffer (:func:`os.write` may write less)."""

    def __init__(self, path: Path) -> None:
        flags = os.O_WRONLY | os.O_CREAT | os.O_TRUNC | getattr(os, "O_CLOEXEC", 0)
        self.fd = os.open(path, flags, 0o644)
        self.error: OSError | None = None

    def write(self, data: bytes) -> int:
        view = memoryview(data)
        try:
            while view:
                view = view[os.write(self.fd, view) :]
        except OSError as err:
            self.error = self.error or err
            raise
        return len(data)

    def sync(self) -> None:
        try:
            os.fdatasync(self.fd)
        except OSError as err:
            if err.errno not in (errno.EINVAL, errno.ENOTSUP):  # a pipe, a device: no sync
                self.error = self.error or err
                raise


def _sync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    except OSError as err:
        if err.errno not in (errno.EINVAL, errno.ENOTSUP):
            raise
    finally:
        os.close(fd)


class VideoWriter:
    """H.264 in fragmented MP4, written frame by frame (see the module's docstring).

    Args:
        path: the ``.mp4`` file, created (or truncated) with its header at once: a writer
            closed without a frame leaves a valid MP4 without frames.
        fps: the frame rate; frame ``i`` is shown at ``i / fps`` seconds.
        size: ``(width, height)`` of the frames given to :meth:`write`.
        codec: the FFmpeg encoder; ``preset``, ``crf`` and ``tune=zerolatency`` apply to
            libx264 only.
        fragment_s: seconds between keyframes, so per fragment: the most a stop can lose.
        crf: libx264's constant quality (0 lossless .. 51; 23 is its default).
        preset: libx264's speed; ``ultrafast`` costs less per frame than OpenCV's mp4v
            (``experiments/bench_encode.py``); ``veryfast`` costs 1.2-1.4 times mp4v's time
            and makes files 40-50 % smaller than ``ultrafast``.
        threads: the encoder's threads (0: FFmpeg's choice, one per core and more); one
            costs the least CPU time, and no more wall time, at 320x240 and 640x480.
        sync: :func:`os.fdatasync` after each fragment, so that it survives a power loss
            too (``write()`` waits for the disk once a fragment: 1-2 ms on an SSD).

    Raises:
        WriteError: the file cannot be created, or (from :meth:`write`, :meth:`close`) written.
        ValueError: a bad size, rate or encoder setting (av.ArgumentError for the latter).
    """

    def __init__(
        self,
        path: str | Path,
        fps: float,
        size: tuple[int, int],
        *,
        codec: str = "libx264",
        fragment_s: float = 1.0,
        crf: int = 23,
        preset: str = "ultrafast",
        threads: int = 1,
        sync: bool = True,
    ) -> None:
        w, h = (int(v) for v in size)
        if w < 1 or h < 1 or not fps > 0 or not fragment_s > 0:
            raise ValueError(f"{path}: bad video size {size}, fps {fps} or fragment_s {fragment_s}")
        self.path, self.fps, self.size = Path(path), float(fps), (w, h)
        self.encoded_size = (w + w % 2, h + h % 2)
        self.frames_written = 0
        self._sync, self._error = sync, False
        rate = Fraction(self.fps).limit_denominator(1001)
        self._time_base = 1 / rate
        try:
            self._file = _File(self.path)
            if sync:  # the new name too must survive a power loss
                _sync_dir(self.path.parent)
        except OSError as err:
            raise WriteError(self.path, err) from err
        try:
            opts = {"movflags": MOVFLAGS, "flush_packets": "1"}
            self._out = av.open(self._file, "w", format="mp4", options=opts)
            self._stream = self._out.add_stream(codec, rate=rate)
            cc = self._stream.codec_context
            cc.width, cc.height = self.encoded_size
            cc.pix_fmt, cc.time_base = "yuv420p", self._time_base
            cc.gop_size = max(1, round(fragment_s * self.fps))
            cc.thread_count = threads
            cc.colorspace = cc.color_primaries = cc.color_trc = 6  # SMPTE 170M (BT.601)
            cc.color_range = 1  # limited (MPEG) range, as cv2's RGB -> I420
            if codec.startswith("libx264"):
                cc.options = {"preset": preset, "tune": "zerolatency", "crf": str(crf)}
            cc.open()  # a bad setting raises here: av.ArgumentError, a ValueError
        except BaseException:
            self._abandon()
            raise
        try:
            self._out.start_encoding()  # ftyp and the empty moov
        except (OSError, av.FFmpegError) as err:
            self._fail(err)

    def write(self, rgb: np.ndarray) -> None:
        """Encode one frame: ``rgb`` is ``(H, W, 3)`` uint8 in RGB order, ``(W, H) == size``.

        Raises:
            WriteError: the file could not be written; the writer is then closed (a next
                :meth:`write` raises ValueError), the fragments before stay readable.
            ValueError: the frame's shape or dtype is wrong, or the writer is closed.
        """
        if self._file is None:
            raise ValueError(f"{self.path}: the video writer is closed")
        w, h = self.size
        if rgb.shape != (h, w, 3) or rgb.dtype != np.uint8:
            raise ValueError(
                f"{self.path}: frame {self.frames_written} is {rgb.dtype} {rgb.shape}, "
                f"expected uint8 {(h, w, 3)}"
            )
        rgb = np.ascontiguousarray(rgb)
        if self.encoded_size != self.size:
            pw, ph = self.encoded_size[0] - w, self.encoded_size[1] - h
            rgb = cv2.copyMakeBorder(rgb, 0, ph, 0, pw, cv2.BORDER_REPLICATE)
        frame = av.VideoFrame.from_ndarray(cv2.cvtColor(rgb, cv2.COLOR_RGB2YUV_I420), "yuv420p")
        frame.pts, frame.time_base = self.frames_written, self._time_base
        self._encode(frame)
        self.frames_written += 1

    def close(self) -> None:
        """Encode the frames held back, write the last fragment and close the file.

        Calling it again does nothing. After a :class:`WriteError` from :meth:`write` it only
        releases the file (the error was raised already).

        Raises:
            WriteError: the last fragment could not be written.
        """
        if self._file is None:
            return
        if not self._error:
            self._encode(None)
            try:
                self._out.close()
                if self._file.error is None and self._sync:
                    self._file.sync()
            except (OSError, av.FFmpegError) as err:
                self._fail(err)
            if self._file.error is not None:  # a failed write that PyAV did not raise
                self._fail(self._file.error)
        self._abandon()

    def _encode(self, frame: av.VideoFrame | None) -> None:
        try:
            for packet in self._stream.encode(frame):
                self._out.mux(packet)
                if packet.is_keyframe and self._sync:  # the previous fragment was written
                    self._file.sync()
        except (OSError, av.FFmpegError) as err:
            self._fail(err)

    def _fail(self, err: BaseException) -> None:
        """Release everything and raise :class:`WriteError`: the file's own error first."""
        self._error = True
        cause = self._file.error or err
        self._abandon()
        raise WriteError(self.path, cause) from err

    def _abandon(self) -> None:
        """Close the container and the file without raising (errors are raised before)."""
        out, file = getattr(self, "_out", None), self._file
        self._out, self._file = None, None
        if out is not None:
            try:
                out.close()
            except (OSError, av.FFmpegError):
                pass
        if file is not None:
            os.close(file.fd)

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # a writer never closed: release the file descriptor
        if getattr(self, "_file", None) is not None:
            self._abandon()


def open_writer(path: str | Path, fps: float, size: tuple[int, int], **options) -> VideoWriter:
    """A :class:`VideoWriter` for ``path`` (``options``: its keyword arguments), the call that
    replaces ``cv2.VideoWriter(path, cv2.VideoWriter_fourcc(*"mp4v"), fps, size)``.

    Frames go to :meth:`VideoWriter.write` in RGB order (not OpenCV's BGR).
    """
    return VideoWriter(path, fps, size, **options)
