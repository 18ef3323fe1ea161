"""Labelled segments of a motion clip: which exercise is done when.

Two sources, one result (a list of :class:`Segment`, in time order):

- the mocap6 time labels of the CMU exercise sessions (``<subject>_<trial>_truelabels.txt``,
  ``../shared/data/exercises/README.md``): whitespace-separated integer codes, one per
  :data:`MOCAP6_STEP_S` (0.1 s, 12 frames of the 120 fps AMC), code ``k`` (0-based) covering
  ``[0.1 k, 0.1 (k + 1))`` seconds; codes :data:`MOCAP6_CODES`. Runs of one code are a
  segment. The last code may reach past the end of the motion (13_30: 206 codes for 2465
  frames, 20.54 s): segments are cut at the clip's last frame when ``num_frames`` is given,
  and segments left empty are dropped.
- a small YAML file for any other clip (:func:`read_segments_yaml`)::

      # 138_01.bvh: marching
      segments:
        - {start: 0.0, end: 6.7, exercise: marching}

  (or the list alone at the top level). ``start`` and ``end`` are seconds from the clip's
  first frame, ``0 <= start < end``, in time order and not overlapping; ``exercise`` a
  non-empty name; optional ``side``, ``l`` or ``r``: the side a one-arm (one-sided) segment
  is done with.

Frames: a segment covers the clip's frames ``start_frame <= f < end_frame`` (0-based indices
into the motion array, the frame at time ``f / fps``): ``start_frame = ceil(start fps)`` and
``end_frame = ceil(end fps)``, so that a frame belongs to the segment whose half-open time
interval holds it (to 1e-9 s, so that 0.1 s at 120 fps is exactly 12 frames).

A malformed file raises :class:`LabelFormatError` (an ``InputError``) in one line naming the
file, the line and what is wrong (``13_29_truelabels.txt:1: code 13 at 4.2 s is not a
mocap6 code (1-12)``).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

from eetorch.errors import InputError, read_text

__all__ = [
    "MOCAP6_CODES",
    "MOCAP6_FPS",
    "MOCAP6_STEP_S",
    "LabelFormatError",
    "Segment",
    "find_label_file",
    "read_segments",
    "read_segments_yaml",
    "read_truelabels",
    "segments_from_codes",
]

MOCAP6_CODES: dict[int, str] = {
    1: "JumpJack",
    2: "Jog",
    3: "Squat",
    4: "KneeRaise",
    5: "ArmCircle",
    6: "Twist",
    7: "SideReach",
    8: "Box",
    9: "UpDown",
    10: "ToeTouchOneHand",
    11: "SideBend",
    12: "ToeTouchTwoHands",
}
"""mocap6 label code -> exercise name (Fox, Hughes, Sudderth and Jordan 2014)."""

MOCAP6_STEP_S = 0.1
"""Seconds per mocap6 label code."""

MOCAP6_FPS = 120.0
"""Frame rate of the AMC motions the mocap6 labels describe."""

_EPS_S = 1e-9


class LabelFormatError(InputError):
    """A malformed label file; the message gives ``file:line`` and what is wrong."""


@dataclass(frozen=True)
class Segment:
    """One labelled stretch of a clip.

    Attributes:
        exercise: its name (a mocap6 name such as ``"JumpJack"``, or the YAML's).
        start: start, seconds from the clip's first frame.
        end: end, seconds (exclusive).
        start_frame: first frame (0-based index into the motion).
        end_frame: one past the last frame.
        code: the mocap6 code, ``None`` for a YAML segment.
        side: ``"l"`` or ``"r"``, the side a one-sided segment is done with (``None``: both,
            or not said).
    """

    exercise: str
    start: float
    end: float
    start_frame: int
    end_frame: int
    code: int | None = None
    side: str | None = None

    @property
    def num_frames(self) -> int:
        return self.end_frame - self.start_frame

    @property
    def duration(self) -> float:
        return self.end - self.start


def _frame(t: float, fps: float) -> int:
    """The first frame at or after time ``t`` (1e-9 s tolerance)."""
    return max(0, math.ceil(t * fps - _EPS_S * fps))


def _segment(exercise, start, end, fps, num_frames, code=None, side=None) -> Segment | None:
    if num_frames is not None:
        end = min(end, num_frames / fps)
    f0, f1 = _frame(start, fps), _frame(end, fps)
    if num_frames is not None:
        f1 = min(f1, num_frames)
    if not end > start or f1 <= f0:
        return None
    return Segment(exercise, float(start), float(end), f0, f1, code, side)


def segments_from_codes(
    codes,
    fps: float = MOCAP6_FPS,
    step: float = MOCAP6_STEP_S,
    num_frames: int | None = None,
    names: dict[int, str] | None = None,
) -> list[Segment]:
    """Runs of equal codes, one per ``step`` seconds, as segments.

    Args:
        codes: ``(N,)`` integer codes, code ``k`` covering ``[k step, (k + 1) step)`` seconds.
        fps: the clip's frame rate.
        step: seconds per code.
        num_frames: the clip's frame count: segments are cut at its end (``None``: not cut).
        names: code -> exercise name (default :data:`MOCAP6_CODES`).

    Returns:
        The segments in time order (``code`` set; empty segments past the end dropped).
    """
    names = MOCAP6_CODES if names is None else names
    out: list[Segment] = []
    k = 0
    codes = [int(c) for c in codes]
    while k < len(codes):
        j = k
        while j < len(codes) and codes[j] == codes[k]:
            j += 1
        seg = _segment(names[codes[k]], k * step, j * step, fps, num_frames, codes[k])
        if seg is not None:
            out.append(seg)
        k = j
    return out


def read_truelabels(
    path: str | os.PathLike,
    fps: float = MOCAP6_FPS,
    num_frames: int | None = None,
    step: float = MOCAP6_STEP_S,
) -> list[Segment]:
    """Read a mocap6 ``*_truelabels.txt`` file as segments (:func:`segments_from_codes`).

    Raises:
        LabelFormatError: unreadable, empty, a token that is not an integer, a code not in
            :data:`MOCAP6_CODES`, or more codes than the clip's ``num_frames`` can hold
            (more than one code's worth past its end: the file is not this clip's).
    """
    p = Path(path)
    text = read_text(p, LabelFormatError)
    codes: list[int] = []
    for ln, line in enumerate(text.splitlines(), 1):
        for tok in line.split():
            t = len(codes) * step
            try:
                c = int(tok)
            except ValueError:
                raise LabelFormatError(
                    f"{p}:{ln}: {tok[:20]!r} at {t:.1f} s is not an integer label code"
                ) from None
            if c not in MOCAP6_CODES:
                raise LabelFormatError(
                    f"{p}:{ln}: code {c} at {t:.1f} s is not a mocap6 code "
                    f"({min(MOCAP6_CODES)}-{max(MOCAP6_CODES)})"
                )
            codes.append(c)
    if not codes:
        raise LabelFormatError(f"{p}:1: no label codes (one integer per {step:g} s expected)")
    if num_frames is not None:
        need = math.ceil(num_frames / fps / step - 1e-9)
        if len(codes) > need + 1:
            raise LabelFormatError(
                f"{p}:{len(text.splitlines())}: {len(codes)} codes ({len(codes) * step:.1f} s) "
                f"for a clip of {num_frames} frames ({num_frames / fps:.2f} s)"
            )
    return segments_from_codes(codes, fps=fps, step=step, num_frames=num_frames)


def read_segments_yaml(
    path: str | os.PathLike, fps: float, num_frames: int | None = None
) -> list[Segment]:
    """Read a YAML file of labelled segments (see the module docstring).

    Raises:
        LabelFormatError: a YAML syntax error, no segments, an entry without ``start``,
            ``end`` or ``exercise``, non-numeric or negative times, ``end <= start``, segments
            out of order or overlapping, a segment that starts after the clip's end, or a
            ``side`` other than ``l`` or ``r``.
    """
    import yaml

    p = Path(path)
    text = read_text(p, LabelFormatError)
    try:
        root = yaml.compose(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        ln = mark.line + 1 if mark is not None else 1
        why = getattr(e, "problem", None) or "YAML syntax error"
        raise LabelFormatError(f"{p}:{ln}: {why}") from None

    def err(node, msg: str) -> LabelFormatError:
        ln = node.start_mark.line + 1 if node is not None else 1
        return LabelFormatError(f"{p}:{ln}: {msg}")

    if root is not None and isinstance(root, yaml.MappingNode):
        found = [v for k, v in root.value if k.value == "segments"]
        if not found:
            raise err(root, "no 'segments' list (a list of {start, end, exercise})")
        root = found[0]
    if root is None or not isinstance(root, yaml.SequenceNode) or not root.value:
        raise err(root, "no segments (a list of {start, end, exercise} expected)")
    out: list[Segment] = []
    last_end = 0.0
    for node in root.value:
        if not isinstance(node, yaml.MappingNode):
            raise err(node, "a segment must be a mapping {start, end, exercise}")
        fields = {k.value: v for k, v in node.value}
        for need in ("start", "end", "exercise"):
            if need not in fields:
                raise err(node, f"segment without {need!r}")
        unknown = sorted(set(fields) - {"start", "end", "exercise", "side"})
        if unknown:
            raise err(fields[unknown[0]], f"unknown segment field {unknown[0]!r}")
        times = {}
        for key in ("start", "end"):
            v = fields[key]
            try:
                times[key] = float(v.value) if isinstance(v, yaml.ScalarNode) else None
            except ValueError:
                times[key] = None
            if times[key] is None or not math.isfinite(times[key]) or times[key] < 0:
                raise err(v, f"{key} must be a non-negative number of seconds, got {v.value!r}")
        name = fields["exercise"]
        if not isinstance(name, yaml.ScalarNode) or not str(name.value).strip():
            raise err(name, "exercise must be a name")
        side = fields.get("side")
        if side is not None and not (
            isinstance(side, yaml.ScalarNode) and side.value in ("l", "r")
        ):
            raise err(side, f"side must be l or r, got {getattr(side, 'value', side)!r}")
        start, end = times["start"], times["end"]
        if not end > start:
            raise err(node, f"end {end:g} s is not after start {start:g} s")
        if start < last_end - _EPS_S:
            raise err(node, f"segment at {start:g} s starts before the previous one ends "
                            f"({last_end:g} s)")  # fmt: skip
        if num_frames is not None and start >= num_frames / fps:
            raise err(node, f"segment at {start:g} s starts after the clip's end "
                            f"({num_frames / fps:.2f} s)")  # fmt: skip
        last_end = end
        seg = _segment(str(name.value).strip(), start, end, fps, num_frames,
                       side=None if side is None else side.value)  # fmt: skip
        if seg is not None:
            out.append(seg)
    return out


def read_segments(
    path: str | os.PathLike, fps: float, num_frames: int | None = None
) -> list[Segment]:
    """Read labelled segments: a mocap6 ``.txt`` (:func:`read_truelabels`) or a ``.yaml`` /
    ``.yml`` file (:func:`read_segments_yaml`)."""
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        return read_segments_yaml(p, fps, num_frames)
    if suffix == ".txt":
        return read_truelabels(p, fps, num_frames)
    raise LabelFormatError(f"{p}: not a label file (a mocap6 .txt or a .yaml of segments)")


def find_label_file(clip: str | os.PathLike) -> Path | None:
    """The label file beside a clip: ``<stem>_truelabels.txt``, else ``<stem>.yaml`` /
    ``<stem>.yml`` / ``<stem>_segments.yaml``; ``None`` when there is none."""
    c = Path(clip)
    for name in (
        f"{c.stem}_truelabels.txt",
        f"{c.stem}.yaml",
        f"{c.stem}.yml",
        f"{c.stem}_segments.yaml",
    ):
        if (c.parent / name).is_file():
            return c.parent / name
    return None
