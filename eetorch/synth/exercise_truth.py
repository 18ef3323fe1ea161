"""The truth of a captured exercise session: repetitions and ranges of motion from the capture.

The captured-exercise suite (:mod:`eetorch.synth.exercise_capture`) renders labelled segments
of real motion capture; what a tracked session is scored against comes from the captured
joints themselves, counted here by a rule of its own that shares nothing with the counter
under test (:mod:`eetorch.exercise.repetitions`: Savitzky-Golay smoothing, peaks of a minimum
prominence ``min_rom``, onsets at 10 % of the rise). What the two share is only what is
measured: the carrier of the exercise (:mod:`eetorch.catalogue`) and its unit, and what a
range of motion is (``rise``: the peak minus the trough before it; ``swing``: the smaller of
the rise and the fall after it).

The rule (:func:`pick_repetitions`, "turning points"), on a carrier curve ``y`` ``(T,)``:

1. ``y`` (NaN gaps filled linearly) is smoothed by a centred moving average of
   :data:`SMOOTH_S` seconds (edges reflected); the turning points are found on that curve,
   the figures are read on ``y`` itself.
2. The turn a turning point needs is ``max(MIN_SPAN, REVERSAL_FRACTION * span)``, ``span``
   the spread between the :data:`LEVEL_PERCENTILES` percentiles of the smoothed curve
   (:data:`AXIAL_REVERSAL_FRACTION` for an axial exercise). A curve whose span is below
   :data:`MIN_SPAN` has no repetition (the subject stands still).
3. Turning points (:func:`pivots`, a zig-zag filter): a peak is a maximum after which the
   curve falls by the turn, a trough a minimum after which it rises by it; the first turn
   seen decides whether the curve starts at a trough or at a peak. A repetition is a peak
   with a trough before it and a fall after it; a peak without a trough before it (the
   session starts on the way down) or the last maximum when the curve ends without falling
   by the turn (it ends mid-movement) is *partial*, not counted.
4. The repetition's window runs from the trough before its peak to the trough after it (the
   curve's last frame for the last). Each side's peak is the maximum of ``y`` in the window;
   its trough before is the minimum of ``y`` from the previous repetition's peak (the curve's
   start for the first) to the peak, its trough after the minimum from the peak to the next
   repetition's peak (the curve's end for the last).

By exercise mode: ``bilateral`` exercises are counted on the mean of the two sides' curves
and each side's figures are read on its own curve in the repetition's window; ``alternating``
ones on each side's curve separately, merged in time order (the legs' exercises, knee raises
and marching, are counted on the raised leg itself, :func:`thigh_elevation` of the capture's
hip and knee against the vertical, and measured on the carrier, the same leg's
:func:`eetorch.angles.hip_flexion` against the trunk, in that leg's window; a
``contralateral`` carrier is the opposite arm's swing; the side is the leg's); ``axial`` ones on the absolute angle, the side the sign at the
peak (``+``: left); ``single`` ones on their one curve, side ``both``; ``direction="fall"``
carriers on their negative, the figures the carrier's own (the peak the lowest point, the
range of motion the fall, positive).

Trunk rotation is the thorax against the pelvis as the capture shows them: the horizontal
heading of the shoulder line against that of the hip line (:func:`capture_carriers`), not the
tracker's reading (the shoulder line against its first frame's, the pelvis assumed still).

Shapes: ``T`` frames, ``J`` joints of the capture.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from eetorch.angles import body_measures, clinical_angles, hip_flexion
from eetorch.catalogue import Exercise

METHOD = "turning-points/1"
"""Name and version of the rule, written into the suite's truth."""

SMOOTH_S = 0.12
"""Width of the centred moving average the crossings are found on, seconds."""

LEVEL_PERCENTILES = (5.0, 95.0)
"""Percentiles of the smoothed curve taken as its low and high levels."""

REVERSAL_FRACTION = 0.25
"""A turning point needs the curve to turn by this fraction of its span (or ``MIN_SPAN``)."""

AXIAL_REVERSAL_FRACTION = 0.5
"""The same for an axial exercise's absolute angle: a turn comes back at least half way to
neutral between two turns (a wobble while held to one side is no second turn)."""

LEG_CARRIER = "thigh_elevation"
"""The legs' curve knee raises and marching are counted on (:func:`thigh_elevation`)."""

MIN_SPAN: dict[str, float] = {"deg": 10.0, "cm": 5.0}
"""A curve whose span (high minus low level) is smaller has no repetition, by unit."""


@dataclass
class TrueSide:
    """One side's figures of a repetition, in the exercise's unit."""

    side: str
    peak: float
    rom: float
    peak_frame: int


@dataclass
class TrueRepetition:
    """One repetition of the truth (times in seconds from the session's first frame)."""

    rep: int
    side: str
    start_s: float
    peak_s: float
    end_s: float
    sides: list[TrueSide] = field(default_factory=list)


@dataclass
class Truth:
    """The truth of one session (:func:`session_truth`)."""

    exercise: str
    unit: str
    carriers: list[str]
    repetitions: list[TrueRepetition]
    partial_s: list[float]
    method: str = METHOD

    @property
    def count(self) -> int:
        return len(self.repetitions)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["count"] = self.count
        d["rule"] = {
            "smooth_s": SMOOTH_S,
            "level_percentiles": list(LEVEL_PERCENTILES),
            "reversal_fraction": REVERSAL_FRACTION,
            "axial_reversal_fraction": AXIAL_REVERSAL_FRACTION,
            "min_span": MIN_SPAN[self.unit],
        }
        return d


def moving_average(y: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average of ``n`` samples (odd, at least 1) ``(T,)``, edges reflected."""
    n = max(1, int(n) | 1)
    if n == 1 or y.shape[0] < 2:
        return y.copy()
    h = min(n // 2, y.shape[0] - 1)
    p = np.pad(y, h, mode="reflect")
    c = np.concatenate([[0.0], np.cumsum(p)])
    return (c[2 * h + 1 :] - c[: -2 * h - 1]) / (2 * h + 1)


def _fill(y: np.ndarray) -> np.ndarray:
    y = np.asarray(y, dtype=np.float64).copy()
    ok = np.isfinite(y)
    if not ok.any():
        return np.zeros_like(y)
    if not ok.all():
        i = np.arange(y.shape[0])
        y[~ok] = np.interp(i[~ok], i[ok], y[ok])
    return y


@dataclass
class _Excursion:
    leave: int  # the trough pivot before the peak
    back: int  # the trough pivot after it
    peak: int  # the peak pivot


def reversal_threshold(
    s: np.ndarray, min_span: float, fraction: float = REVERSAL_FRACTION
) -> float:
    """The turn a pivot needs (step 2): ``max(min_span, fraction * span)``, ``span`` the
    spread between the :data:`LEVEL_PERCENTILES` of the smoothed curve ``s``."""
    low, high = np.percentile(s, LEVEL_PERCENTILES)
    return max(float(min_span), fraction * float(high - low))


def pivots(s: np.ndarray, turn: float) -> tuple[list[tuple[int, int]], tuple[int, int] | None]:
    """Step 3: the confirmed turning points ``(frame, +1 peak / -1 trough)`` of ``s`` in
    time order, and the unconfirmed last extreme (``None`` before the first turn)."""
    hi = lo = 0
    trend, ext = 0, 0
    out: list[tuple[int, int]] = []
    for i in range(1, s.shape[0]):
        if trend == 0:
            hi = i if s[i] > s[hi] else hi
            lo = i if s[i] < s[lo] else lo
            if s[hi] - s[lo] >= turn:
                if hi > lo:
                    out.append((lo, -1))
                    trend, ext = 1, hi
                else:
                    out.append((hi, 1))
                    trend, ext = -1, lo
        elif trend == 1:
            if s[i] > s[ext]:
                ext = i
            elif s[ext] - s[i] >= turn:
                out.append((ext, 1))
                trend, ext = -1, i
        else:
            if s[i] < s[ext]:
                ext = i
            elif s[i] - s[ext] >= turn:
                out.append((ext, -1))
                trend, ext = 1, i
    return out, ((ext, trend) if trend else None)


def turning_repetitions(
    y: np.ndarray, fps: float, min_span: float, fraction: float = REVERSAL_FRACTION
) -> tuple[list[_Excursion], list[int]]:
    """Steps 1-3 of the rule: the completed repetitions of ``y`` ``(T,)`` (trough, peak,
    trough pivots) and the peak frames of partial ones."""
    y = _fill(y)
    s = moving_average(y, int(round(SMOOTH_S * fps)))
    low, high = np.percentile(s, LEVEL_PERCENTILES)
    if float(high - low) < min_span:
        return [], []
    piv, last = pivots(s, reversal_threshold(s, min_span, fraction))
    T = s.shape[0]
    out: list[_Excursion] = []
    partial: list[int] = []
    for k, (i, kind) in enumerate(piv):
        if kind != 1:
            continue
        if k == 0:  # the session starts on the way down: its rise was not seen
            partial.append(i)
            continue
        nxt = piv[k + 1][0] if k + 1 < len(piv) else (last[0] if last else T - 1)
        out.append(_Excursion(piv[k - 1][0], nxt, i))
    if last is not None and last[1] == 1:  # risen, never seen coming back
        partial.append(last[0])
    return out, partial


def _side_figures(y: np.ndarray, ex: _Excursion, lo: int, hi: int, rom: str) -> tuple[int, float]:
    """The side's peak frame and range of motion in the excursion (step 4)."""
    p = ex.leave + int(np.argmax(y[ex.leave : ex.back + 1]))
    rise = float(y[p] - np.min(y[lo : p + 1]))
    if rom == "swing":
        return p, min(rise, float(y[p] - np.min(y[p : hi + 1])))
    return p, rise


def pick_repetitions(
    curves: Mapping[str, np.ndarray], fps: float, exercise: Exercise
) -> tuple[list[TrueRepetition], list[float]]:
    """The repetitions of ``exercise`` in its carrier curves ``{carrier: (T,)}`` by the rule of
    the module; ``(repetitions, partial peak times in seconds)``."""
    sign = -1.0 if exercise.direction == "fall" else 1.0
    min_span = MIN_SPAN[exercise.unit]
    car = exercise.carriers()
    c = {k: sign * _fill(curves[k]) for k in car}
    # streams: (counted curve, [(side, figure curve)], side of the stream)
    if exercise.mode == "bilateral":
        streams = [(0.5 * (c[car[0]] + c[car[1]]), [("l", c[car[0]]), ("r", c[car[1]])], "both")]
    elif exercise.mode == "alternating":
        other = {"l": "r", "r": "l"}
        legs = [f"{s}_{LEG_CARRIER}" for s in ("l", "r")]
        streams = []
        for k, s in zip(car, ("l", "r")):
            side = other[s] if exercise.contralateral else s
            counted = c[k]
            if exercise.limb == "leg" and all(n in curves for n in legs):
                counted = _fill(curves[f"{side}_{LEG_CARRIER}"])  # the raised leg itself
            streams.append((counted, [(side, c[k])], side))
    elif exercise.mode == "axial":
        a = c[car[0]]
        streams = [(np.abs(a), [("axial", np.abs(a))], "axial")]
    else:  # one carrier: a one-sided exercise's repetitions are its side's, the others' both
        side = exercise.side if exercise.mode == "unilateral" else "both"
        streams = [(c[car[0]], [(side, c[car[0]])], side)]
    reps: list[TrueRepetition] = []
    partial: list[float] = []
    for counted, figs, side in streams:
        frac = AXIAL_REVERSAL_FRACTION if exercise.mode == "axial" else REVERSAL_FRACTION
        exc, part = turning_repetitions(counted, fps, min_span, frac)
        partial += [p / fps for p in part]
        T = counted.shape[0]
        for k, e in enumerate(exc):
            lo = exc[k - 1].peak if k > 0 else 0
            hi = exc[k + 1].peak if k + 1 < len(exc) else T - 1
            sides = []
            for s, y in figs:
                p, rom = _side_figures(y, e, lo, hi, exercise.rom)
                if s == "axial":
                    s = "l" if c[car[0]][p] >= 0 else "r"
                sides.append(TrueSide(s, float(sign * y[p]), float(rom), int(p)))
            rep_side = sides[0].side if side == "axial" else side
            if exercise.mode == "axial":
                sides[0].peak = float(c[car[0]][sides[0].peak_frame])
            reps.append(
                TrueRepetition(0, rep_side, e.leave / fps, e.peak / fps, e.back / fps, sides)
            )
    reps.sort(key=lambda r: r.peak_s)
    for i, r in enumerate(reps):
        r.rep = i + 1
    return reps, sorted(partial)


def _heading(v: np.ndarray) -> np.ndarray:
    return np.arctan2(v[:, 1], v[:, 0])


def thigh_elevation(hip: np.ndarray, knee: np.ndarray) -> np.ndarray:
    """The thigh (hip to knee) against the downward vertical, degrees ``(T,)``: 0 standing,
    90 with the thigh horizontal (the hip's flexion when the trunk is upright)."""
    v = np.asarray(knee, dtype=np.float64) - np.asarray(hip, dtype=np.float64)
    n = np.linalg.norm(v, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.degrees(np.arccos(np.clip(-v[:, 2] / n, -1.0, 1.0)))


def capture_carriers(
    standard: np.ndarray,
    hips: tuple[np.ndarray, np.ndarray] | None = None,
    knees: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, np.ndarray]:
    """Every carrier curve of the catalogue from captured joints, each ``(T,)``.

    Args:
        standard: the capture's standard joints ``(T, 10, 3)`` (world, metres, floor at
            ``z = 0``).
        hips: the capture's left and right hip joint centres ``(T, 3)`` each; with them
            ``trunk_rotation`` is the shoulder line's heading against the hip line's
            (degrees, ``+`` to the left), else the clinical angle's own (against the first
            frame's heading).

        knees: the left and right knee joint centres ``(T, 3)``; with ``hips``, the legs'
            :func:`thigh_elevation` ``l_thigh_elevation``, ``r_thigh_elevation`` (what
            knee raises and marching are counted on) and their
            :func:`eetorch.angles.hip_flexion` (the figures of each repetition, the carrier of
            the catalogue's entries).

    Returns:
        The clinical angles (:func:`eetorch.angles.clinical_angles`) and body measures.
    """
    out = dict(clinical_angles(standard))
    out.update(body_measures(standard))
    if hips is not None:
        from eetorch.joints import STANDARD_JOINTS

        j = {n: i for i, n in enumerate(STANDARD_JOINTS)}
        sh = standard[:, j["l_shoulder"]] - standard[:, j["r_shoulder"]]
        hp = np.asarray(hips[0]) - np.asarray(hips[1])
        a = _heading(sh) - _heading(hp)
        out["trunk_rotation"] = np.degrees(np.angle(np.exp(1j * a)))
        if knees is not None:
            for s, h, k in zip(("l", "r"), hips, knees):
                out[f"{s}_{LEG_CARRIER}"] = thigh_elevation(h, k)
            pts = np.stack([standard[:, j["l_shoulder"]], standard[:, j["r_shoulder"]],
                            *hips, *knees], axis=1)  # fmt: skip
            out.update(hip_flexion(pts))  # the knee raises' figures, as eetorch reads them
    return out


def session_truth(curves: Mapping[str, np.ndarray], fps: float, exercise: Exercise) -> Truth:
    """The truth of a session of ``exercise`` from its carrier curves (:func:`capture_carriers`)."""
    reps, partial = pick_repetitions(curves, fps, exercise)
    return Truth(
        exercise=exercise.name,
        unit=exercise.unit,
        carriers=list(exercise.carriers()),
        repetitions=reps,
        partial_s=[round(p, 3) for p in partial],
    )


def truth_rows(truth: Truth | Mapping) -> Sequence[dict]:
    """The truth as rows ``{"rep", "side", "rom_true", "peak_true"}`` (one per repetition and
    side), the form of the benchmark's ``sides``."""
    d = truth.to_dict() if isinstance(truth, Truth) else truth
    return [
        {"rep": r["rep"], "side": s["side"], "rom_true": s["rom"], "peak_true": s["peak"]}
        for r in d["repetitions"]
        for s in r["sides"]
    ]


__all__ = [
    "AXIAL_REVERSAL_FRACTION",
    "LEG_CARRIER",
    "LEVEL_PERCENTILES",
    "METHOD",
    "MIN_SPAN",
    "SMOOTH_S",
    "REVERSAL_FRACTION",
    "TrueRepetition",
    "TrueSide",
    "Truth",
    "turning_repetitions",
    "capture_carriers",
    "moving_average",
    "pick_repetitions",
    "session_truth",
    "truth_rows",
]
