"""Repetition segmentation and counting, range of motion, tempo and symmetry.

Offline (:func:`find_repetitions`): the angle curve ``(T,)`` (NaN gaps filled linearly) is
smoothed with a cubic Savitzky-Golay filter and its peaks are found by
``scipy.signal.find_peaks`` with a minimum *prominence* ``min_rom``: a peak counts only if
the angle rose at least ``min_rom`` degrees from the trough before it and falls at least as
much to the trough after it (or the curve's end). That is a hysteresis: jitter smaller
than ``min_rom`` never starts or ends a repetition. A movement that never comes back (the
sequence ends on the way down less than ``min_rom``) is not a repetition; it is reported
as ``partial`` (unless the exercise counts a movement at its peak, ``until="peak"``: the
sit-to-stand's last stand).

Each repetition runs from its onset (the last frame before the peak within 10 % of its
rise above the trough before it) to its return (the first frame after the peak within 10 %
of its fall to the trough after it); its range of motion is the peak minus the trough
before it. Tempo: duration, rise and return times in seconds.

Streaming (:class:`RepetitionCounter`): the same hysteresis, causal and in constant
memory (a running moving average and two running extremes), for live feedback.

A falling carrier (``Exercise.direction == "fall"``: the squat's pelvis height) is counted on
its negative, offline and streaming; the repetitions' values and curves are the carrier's own
(the peak is the lowest point, the range of motion the fall). A ``contralateral`` exercise
(knee raises on the opposite arm's swing) labels each repetition with the side opposite its
carrier's.

Shapes: ``T`` frames.
"""

from __future__ import annotations

import warnings
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from eetorch.catalogue import Exercise

ONSET_FRACTION = 0.1
"""A repetition starts (ends) where the angle is within this fraction of its rise (fall)."""

STALL_S = 0.4
"""The streaming counter counts a movement counted at its peak (``until="peak"``: a stand)
once its running maximum has not grown for this many seconds."""


@dataclass
class Repetition:
    """One repetition of one side (or of the axial angle).

    Angles in degrees, times in seconds from frame 0, frames as indices.
    """

    index: int
    side: str
    start: int
    peak: int
    end: int
    start_angle: float
    peak_angle: float
    end_angle: float
    rom: float
    duration_s: float
    rise_s: float
    return_s: float
    peak_time_s: float
    sides: dict[str, dict[str, float]] = field(default_factory=dict)

    def to_dict(self) -> dict:
        return asdict(self)


def fill_gaps(x: np.ndarray) -> np.ndarray:
    """``x (T,)`` with NaN runs linearly interpolated (held constant at the ends)."""
    x = np.asarray(x, dtype=np.float64).copy()
    ok = np.isfinite(x)
    if ok.all() or not ok.any():
        return x
    i = np.arange(x.size)
    x[~ok] = np.interp(i[~ok], i[ok], x[ok])
    return x


def smooth(x: np.ndarray, fps: float, window_s: float) -> np.ndarray:
    """Robust smoothing of ``x (T,)``: NaN filled, a 5-sample median (removes isolated
    spikes), then a cubic Savitzky-Golay filter over ``window_s`` seconds."""
    from scipy.signal import medfilt, savgol_filter

    x = fill_gaps(x)
    if not np.isfinite(x).any() or x.size < 5 or window_s <= 0:
        return x
    x = np.concatenate([x[:2], medfilt(x, 5)[2:-2], x[-2:]])
    w = int(round(window_s * fps)) | 1  # odd
    if w < 5:
        return x
    w = min(w, x.size if x.size % 2 else x.size - 1)
    return savgol_filter(x, w, 3, mode="interp")


def find_repetitions(
    angle: np.ndarray,
    fps: float,
    min_rom: float,
    smooth_s: float = 0.3,
    min_interval_s: float = 0.5,
    side: str = "",
    rom: str = "rise",
    until: str = "return",
) -> tuple[list[Repetition], np.ndarray, list[int]]:
    """Segment the repetitions of one angle curve (the angle rises at each repetition).

    Args:
        angle: the carrier angle ``(T,)`` in degrees (NaN where unobservable).
        fps: frame rate.
        min_rom: hysteresis, degrees (the prominence a peak needs).
        smooth_s: Savitzky-Golay window, seconds.
        min_interval_s: the shortest time between two peaks.
        side: the side label the repetitions get.
        rom: ``"rise"``: range of motion is the peak minus the trough before it;
            ``"swing"``: the smaller of rise and fall (onset and return are then measured
            from the higher of the two troughs).
        until: ``"return"``: a movement is a repetition once it has come back (else it is
            partial); ``"peak"``: once it has reached its peak (the last one may end there,
            at the curve's end: a stand of the chair-stand test counts without sitting down).

    Returns:
        ``(repetitions, smoothed (T,), partial)``: the repetitions in time order (index from
        1), the smoothed curve they were measured on, and the peak frames of movements that
        rose at least ``min_rom`` but had not come back by the end of the curve.
    """
    from scipy.signal import find_peaks

    if not fps > 0:
        raise ValueError(f"fps must be positive, got {fps}")
    if not min_rom > 0:
        raise ValueError(f"min_rom must be positive, got {min_rom}")
    if until not in ("return", "peak"):
        raise ValueError(f"until must be 'return' or 'peak', got {until!r}")
    y = smooth(angle, fps, smooth_s)
    T = y.size
    if T < 3 or not np.isfinite(y).all():
        return [], y, []
    dist = max(1, int(round(min_interval_s * fps)))
    # pad both ends with the curve's minimum so that a movement cut off by the end of the
    # curve still shows as a peak; the fall check below then calls it partial
    lo_pad = float(np.min(y))
    padded = np.concatenate([[lo_pad], y, [lo_pad]])
    peaks, _ = find_peaks(padded, prominence=min_rom, distance=dist)
    peaks = peaks - 1
    peaks = peaks[(peaks > 0) & (peaks < T - 1)]
    reps: list[Repetition] = []
    partial: list[int] = []
    for k, p in enumerate(peaks):
        lo = peaks[k - 1] if k > 0 else 0
        hi = peaks[k + 1] if k + 1 < len(peaks) else T - 1
        a = lo + int(np.argmin(y[lo : p + 1]))
        b = p + int(np.argmin(y[p : hi + 1]))
        rise, fall = y[p] - y[a], y[p] - y[b]
        if rise < min_rom:
            continue  # a shoulder on a larger movement
        if fall < min_rom and until != "peak":
            partial.append(int(p))
            continue
        unreturned = fall < min_rom  # until="peak": the curve ends at (or near) the peak
        if unreturned:
            b = T - 1
        lo_a, lo_b = y[a], y[b]
        if rom == "swing":
            lo_a = lo_b = max(y[a], y[b])
            rise = fall = y[p] - lo_a
        seg = y[a : p + 1]
        start = a + int(np.flatnonzero(seg <= lo_a + ONSET_FRACTION * (y[p] - lo_a))[-1])
        if unreturned:
            end = T - 1
        else:
            seg = y[p : b + 1]
            end = p + int(np.flatnonzero(seg <= lo_b + ONSET_FRACTION * (y[p] - lo_b))[0])
        reps.append(
            Repetition(
                index=len(reps) + 1,
                side=side,
                start=int(start),
                peak=int(p),
                end=int(end),
                start_angle=float(lo_a),
                peak_angle=float(y[p]),
                end_angle=float(y[b]),
                rom=float(rise),
                duration_s=(end - start) / fps,
                rise_s=(p - start) / fps,
                return_s=(end - p) / fps,
                peak_time_s=p / fps,
            )
        )
    return reps, y, partial


@dataclass
class ExerciseRepetitions:
    """The repetitions of an exercise over all sides.

    Attributes:
        exercise: the catalogue entry.
        repetitions: in time order, index from 1; ``side`` is ``"both"`` for bilateral
            repetitions (with ``sides`` holding each side's figures) and for those of a whole-body
            measure or a single carrier, ``"l"``/``"r"`` otherwise (for axial exercises: the
            side turned to; for contralateral ones: the side exercised, opposite the carrier's).
        curves: the smoothed curves the counting used, by name.
        partial: peak frames of unfinished movements.
        fps: the frame rate of the curves.
    """

    exercise: Exercise
    repetitions: list[Repetition]
    curves: dict[str, np.ndarray]
    partial: list[int]
    fps: float

    @property
    def count(self) -> int:
        return len(self.repetitions)

    def side_roms(self) -> dict[str, list[float]]:
        """Range of motion per repetition for each side that took part."""
        out: dict[str, list[float]] = {}
        for r in self.repetitions:
            if r.sides:
                for s, v in r.sides.items():
                    out.setdefault(s, []).append(v["rom"])
            else:
                out.setdefault(r.side, []).append(r.rom)
        return out

    def symmetry(self) -> dict[str, float | None]:
        """Left/right comparison: mean ROM per side, difference (l - r), ratio min/max (%)."""
        roms = self.side_roms()
        lm = float(np.mean(roms["l"])) if roms.get("l") else None
        rm = float(np.mean(roms["r"])) if roms.get("r") else None
        if lm is None or rm is None:
            return {
                "left_mean_rom": lm,
                "right_mean_rom": rm,
                "difference": None,
                "ratio_pct": None,
            }
        big = max(abs(lm), abs(rm))
        return {
            "left_mean_rom": lm,
            "right_mean_rom": rm,
            "difference": lm - rm,
            "ratio_pct": 100.0 * min(abs(lm), abs(rm)) / big if big > 0 else 100.0,
        }


def _side_figures(y: np.ndarray, r: Repetition, lo: int, hi: int, rom: str) -> dict[str, float]:
    """One side's peak and range of motion within a bilateral repetition.

    The side's peak is its maximum between the repetition's onset and return; its troughs
    are its minima between the neighbouring repetitions' peaks (``lo``, ``hi``) and it.
    """
    p = r.start + int(np.argmax(y[r.start : r.end + 1]))
    base = float(np.min(y[lo : p + 1]))
    if rom == "swing":
        base = max(base, float(np.min(y[p : hi + 1])))
    return {"peak_angle": float(y[p]), "start_angle": base, "rom": float(y[p] - base), "peak": p}


def exercise_repetitions(
    angles: Mapping[str, np.ndarray], fps: float, exercise: Exercise
) -> ExerciseRepetitions:
    """Count and measure the repetitions of ``exercise`` in clinical angle curves.

    Args:
        angles: ``{name: (T,)}`` (see :func:`eetorch.angles.clinical_angles`; with
            :func:`eetorch.angles.body_measures` for a whole-body exercise).
        fps: frame rate.
        exercise: the catalogue entry (its carrier angles must be in ``angles``).
    """
    missing = [c for c in exercise.carriers() if c not in angles]
    if missing:
        raise KeyError(f"angles lack the carrier angles {missing} of {exercise.name!r}")
    if exercise.direction == "fall":  # counted on the negative, the figures its own
        neg = {c: -np.asarray(angles[c], dtype=np.float64) for c in exercise.carriers()}
        res = exercise_repetitions({**angles, **neg}, fps, replace(exercise, direction="rise"))
        return _negated(res, exercise)
    kw = dict(
        fps=fps,
        min_rom=exercise.min_rom,
        smooth_s=exercise.smooth_s,
        min_interval_s=exercise.min_interval_s,
        rom=exercise.rom,
        until=exercise.until,
    )
    curves: dict[str, np.ndarray] = {}
    if exercise.mode == "axial":
        a = np.asarray(angles[exercise.angle], dtype=np.float64)
        reps, y, partial = find_repetitions(np.abs(a), **kw)
        signed = smooth(a, fps, exercise.smooth_s)
        curves[exercise.angle] = signed
        for r in reps:
            r.side = "l" if signed[r.peak] >= 0 else "r"
    elif exercise.mode in ("unilateral", "whole", "single"):
        name = exercise.carriers()[0]
        side = exercise.side if exercise.mode == "unilateral" else "both"
        reps, y, partial = find_repetitions(angles[name], side=side, **kw)
        curves[name] = y
    elif exercise.mode == "alternating":
        reps, partial = [], []
        for name, s in zip(exercise.carriers(), ("l", "r")):
            rs, y, ps = find_repetitions(angles[name], side=s, **kw)
            reps += rs
            partial += ps
            curves[name] = y
        reps = _one_side_at_a_time(sorted(reps, key=lambda r: r.peak))
        partial.sort()
        if exercise.contralateral:  # the left carrier counts the right side's repetitions
            for r in reps:
                r.side = _OTHER[r.side]
    else:  # bilateral
        ln, rn = exercise.carriers()
        with warnings.catch_warnings():  # frames where neither side is observable stay NaN
            warnings.simplefilter("ignore", RuntimeWarning)
            both = np.nanmean(np.stack([fill_gaps(angles[ln]), fill_gaps(angles[rn])]), axis=0)
        reps, _, partial = find_repetitions(both, side="both", **kw)
        yl = smooth(angles[ln], fps, exercise.smooth_s)
        yr = smooth(angles[rn], fps, exercise.smooth_s)
        curves[ln], curves[rn] = yl, yr
        for k, r in enumerate(reps):
            lo = reps[k - 1].peak if k > 0 else 0
            hi = reps[k + 1].peak if k + 1 < len(reps) else len(yl) - 1
            r.sides = {
                s: _side_figures(c, r, lo, hi, exercise.rom) for s, c in (("l", yl), ("r", yr))
            }
            r.peak_angle = max(r.sides["l"]["peak_angle"], r.sides["r"]["peak_angle"])
    if exercise.min_rom_fraction > 0 and reps:  # an incomplete movement is no repetition
        big = max(r.rom for r in reps)
        reps = [r for r in reps if r.rom >= exercise.min_rom_fraction * big]
    for i, r in enumerate(reps):
        r.index = i + 1
    return ExerciseRepetitions(exercise, reps, curves, partial, float(fps))


_OTHER = {"l": "r", "r": "l"}


def _negated(res: ExerciseRepetitions, exercise: Exercise) -> ExerciseRepetitions:
    """The repetitions counted on a falling carrier's negative, with the carrier's own figures:
    start, peak (the lowest point) and end values and the curves negated back; ranges of motion
    (the falls) stay positive."""
    for r in res.repetitions:
        r.start_angle, r.peak_angle, r.end_angle = -r.start_angle, -r.peak_angle, -r.end_angle
        for v in r.sides.values():
            v["peak_angle"], v["start_angle"] = -v["peak_angle"], -v["start_angle"]
    curves = {k: -v for k, v in res.curves.items()}
    return ExerciseRepetitions(exercise, res.repetitions, curves, res.partial, res.fps)


def _one_side_at_a_time(reps: list, overlap: float = 0.5, ratio: float = 0.6) -> list:
    """An alternating exercise's repetitions ``reps`` (time order) without those that the
    other side's repetition covers: where two repetitions of different sides overlap in time
    by more than ``overlap`` of the shorter one and the smaller range of motion is under
    ``ratio`` of the larger, the smaller is the other arm seen moving with it (the detector's
    confusion of crossing arms, or a follow-through), not a turn of its own."""
    drop = set()
    for i, a in enumerate(reps):
        for j in range(i + 1, len(reps)):
            b = reps[j]
            if a.side == b.side:
                continue
            shared = min(a.end, b.end) - max(a.start, b.start)
            shorter = min(a.end - a.start, b.end - b.start)
            if shorter <= 0 or shared <= overlap * shorter:
                continue
            small, big = (a, b) if a.rom < b.rom else (b, a)
            if small.rom < ratio * big.rom:
                drop.add(id(small))
    return [r for r in reps if id(r) not in drop]


class RepetitionCounter:
    """Causal repetition counter in constant memory (the streaming form of the hysteresis).

    The angle is smoothed by a moving average over ``window`` samples; the counter waits
    at a running minimum until the angle has risen ``min_rom`` above it (a repetition
    under way), then follows the running maximum until the angle has fallen ``min_rom``
    below it (the repetition is counted, with its range of motion ``max - min``). With
    ``stall > 0`` a repetition is counted at its top instead: once the running maximum has
    not grown for ``stall`` samples (a stand is counted standing, not at the next sit), and
    the fall only re-arms the counter.

    Args:
        min_rom: hysteresis in degrees.
        window: moving-average length in samples (1: none).
        stall: samples without a new maximum that count a repetition at its top (0: at the
            fall).

    Example:
        >>> c = RepetitionCounter(20.0)
        >>> for a in curve: done = c.update(a)
        >>> c.count
    """

    def __init__(self, min_rom: float, window: int = 5, stall: int = 0):
        if not min_rom > 0:
            raise ValueError(f"min_rom must be positive, got {min_rom}")
        self.min_rom = float(min_rom)
        self.stall = max(0, int(stall))
        self.high_t = 0  # sample index of the running maximum
        self.counted_up = False  # stall: this movement was counted at its top
        self._buf: deque[float] = deque(maxlen=max(1, int(window)))
        self.count = 0
        self.rising = False
        self.low = np.inf
        self.high = -np.inf
        self.last_rom: float | None = None
        self.last_peak: float | None = None
        self.value: float = float("nan")
        self.t = -1  # index of the last sample fed (NaN samples included)
        self.low_t = 0  # sample index of the running minimum: where a repetition starts
        self.last_span: tuple[int, int] | None = None  # (start, end) of the last repetition

    def update(self, angle: float) -> bool:
        """Feed one sample (NaN is skipped); True when this sample completes a repetition."""
        self.t += 1
        if not np.isfinite(angle):
            return False
        self._buf.append(float(angle))
        v = sum(self._buf) / len(self._buf)
        self.value = v
        if not self.rising:
            if v < self.low:
                self.low, self.low_t = v, self.t
            if v >= self.low + self.min_rom:
                self.rising, self.high, self.high_t, self.counted_up = True, v, self.t, False
            return False
        if v > self.high:
            self.high, self.high_t = v, self.t
        if self.stall and not self.counted_up and self.t - self.high_t == self.stall:
            self._count()  # at its top: the maximum has stalled
            self.counted_up = True
            return True
        if v <= self.high - self.min_rom:
            done = not self.counted_up
            if done:
                self._count()
            self.rising, self.low, self.low_t = False, v, self.t
            return done
        return False

    def _count(self) -> None:
        self.count += 1
        self.last_rom, self.last_peak = self.high - self.low, self.high
        self.last_span = (self.low_t, self.t)

    def uncount(self) -> None:
        """Take back the repetition just counted at its top (``stall``): it is counted again
        where the movement goes on to a higher top, or at its fall."""
        self.count -= 1
        self.counted_up = False

    def finish(self) -> bool:
        """End of the stream for a movement counted at its peak (``until="peak"``): a rise of
        ``min_rom`` under way and not yet counted is counted; True if one was."""
        if not self.rising or self.counted_up:
            return False
        self._count()
        self.rising = False
        return True


class ExerciseCounter:
    """Streaming counter of a catalogue exercise over its carrier angles (constant memory).

    An alternating exercise applies the rule of :func:`exercise_repetitions` causally: a
    repetition of one side is held back while the other side has a repetition under way that
    began before it ended, and dropped where an overlapping repetition of the other side
    covers it (:func:`_one_side_at_a_time`: more than ``overlap`` of the shorter in time, less
    than ``ratio`` of its range of motion). Starts and ends are the counters' troughs and
    completions, not the offline onsets, so the overlap is measured a little wider.

    Args:
        exercise: the catalogue entry.
        fps: frame rate (sets the smoothing window from ``exercise.smooth_s``; the moving
            average is half the Savitzky-Golay window, which lags by a quarter of it).
    """

    def __init__(self, exercise: Exercise, fps: float, overlap: float = 0.5, ratio: float = 0.6):
        self.exercise = exercise
        w = max(1, int(round(0.5 * exercise.smooth_s * fps)))
        names = ("both",) if exercise.mode == "bilateral" else exercise.carriers()
        # a movement counted at its peak (until="peak"): at its top, once it has stalled
        # for STALL_S, not at the return
        stall = int(round(STALL_S * fps)) if exercise.until == "peak" else 0
        self.counters = {n: RepetitionCounter(exercise.min_rom, w, stall) for n in names}
        self.overlap, self.ratio = float(overlap), float(ratio)
        self._alternating = exercise.mode == "alternating"
        self._fall = exercise.direction == "fall"  # the counters are fed the negative
        # alternating: (carrier, start, end, rom, peak) of the repetitions held back / counted
        self._pending: list[tuple[str, int, int, float, float]] = []
        self._counted: deque[tuple[str, int, int, float, float]] = deque(maxlen=8)
        self._n_counted = 0
        self._max_rom = 0.0  # min_rom_fraction: the largest range of motion counted so far
        self._dropped = 0  # ... and the movements below its fraction of it, not counted

    @property
    def count(self) -> int:
        if self._alternating:
            return self._n_counted
        return sum(c.count for c in self.counters.values()) - self._dropped

    def _keep(self, c: RepetitionCounter) -> bool:
        """Whether the movement ``c`` just completed counts (``min_rom_fraction``: causally,
        against the largest range of motion counted before it)."""
        rom, frac = float(c.last_rom), self.exercise.min_rom_fraction
        if frac > 0 and rom < frac * self._max_rom:
            if c.counted_up:  # counted at a top: it may still go on higher
                c.uncount()
            else:
                self._dropped += 1
            return False
        self._max_rom = max(self._max_rom, rom)
        return True

    def signal(self, angles: Mapping[str, float]) -> dict[str, float]:
        """The value each counter is fed from one frame's angles."""
        e = self.exercise
        if e.mode == "bilateral":
            vals = [angles[n] for n in e.carriers() if np.isfinite(angles[n])]
            return {"both": float(np.mean(vals)) if vals else float("nan")}
        if e.mode == "axial":
            return {e.angle: abs(float(angles[e.angle]))}
        return {n: float(angles[n]) for n in e.carriers()}

    def update(self, angles: Mapping[str, float]) -> bool:
        """Feed one frame's clinical angles; True when a repetition was counted."""
        done = False
        for n, v in self.signal(angles).items():
            c = self.counters[n]
            if c.update(-v if self._fall else v) and self._keep(c):
                done = True
                if self._alternating:
                    self._pending.append((n, *c.last_span, float(c.last_rom), float(c.last_peak)))
        if self._alternating:
            done = self._resolve(final=False)
        return done

    def flush(self) -> bool:
        """Decide the repetitions still held back (the end of a session: for an exercise
        counted at its peak, ``until="peak"``, the rise under way too); True if any counted."""
        if self.exercise.until == "peak":
            return any([c.finish() and self._keep(c) for c in self.counters.values()])
        return self._resolve(final=True) if self._alternating else False

    def _covered(self, rep, others) -> bool:
        """Whether an overlapping repetition of another side among ``others`` covers ``rep``."""
        _, a0, a1, rom, _ = rep
        for n, b0, b1, brom, _ in others:
            if n == rep[0]:
                continue
            shared, shorter = min(a1, b1) - max(a0, b0), min(a1 - a0, b1 - b0)
            if shorter > 0 and shared > self.overlap * shorter and rom < self.ratio * brom:
                return True
        return False

    def _resolve(self, final: bool) -> bool:
        counted = False
        keep = []
        for rep in sorted(self._pending, key=lambda r: r[2]):
            n, _, end, _, _ = rep
            waiting = not final and any(
                c.rising and c.low_t < end for m, c in self.counters.items() if m != n
            )
            if waiting:
                keep.append(rep)
                continue
            if not self._covered(rep, [*self._counted, *self._pending]):
                self._counted.append(rep)
                self._n_counted += 1
                counted = True
        self._pending = keep
        return counted

    def _last(self, key: str, column: int) -> float | None:
        """The last counted repetition's ``key`` (``last_peak``, ``last_rom``)."""
        if self._alternating:
            return self._counted[-1][column] if self._counted else None
        vals = [getattr(c, key) for c in self.counters.values() if getattr(c, key) is not None]
        return vals[-1] if vals else None

    @property
    def last_peak(self) -> float | None:
        """The peak angle of the last repetition counted (a falling carrier's lowest value)."""
        v = self._last("last_peak", 4)
        return -v if self._fall and v is not None else v

    @property
    def last_side(self) -> str | None:
        """The side of the last repetition counted (``"l"``, ``"r"``: the exercised side of
        a ``contralateral`` exercise, the carrier's other), ``None`` where the sides are not
        counted apart or none was counted."""
        if not self._alternating or not self._counted:
            return None
        side = self._counted[-1][0][0]
        return _OTHER[side] if self.exercise.contralateral else side

    @property
    def last_rom(self) -> float | None:
        """The range of motion of the last repetition counted."""
        return self._last("last_rom", 3)


__all__ = [
    "ExerciseCounter",
    "ExerciseRepetitions",
    "Repetition",
    "RepetitionCounter",
    "exercise_repetitions",
    "fill_gaps",
    "find_repetitions",
    "smooth",
]
