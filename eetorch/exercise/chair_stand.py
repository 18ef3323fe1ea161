"""The chair-stand tests' outcomes from a sit-to-stand session.

Two standard tests of lower-limb strength and fall risk read a session of stands from a chair:

- the *five-times sit-to-stand test* (5xSTS; Csuka & McCarty, *Am. J. Med.* 78:77-81, 1985):
  the time from the start to standing after the fifth stand, done as fast as possible;
- the *30-second chair-stand test* (30s-CST; Jones, Rikli & Beam, *Res. Q. Exerc. Sport*
  70:113-119, 1999): the stands completed within 30 seconds; a stand more than halfway up when
  the time runs out counts.

From the stands of :func:`eetorch.exercise.repetitions.exercise_repetitions` (``sit_to_stand``,
counted on the pelvis's height): each stand *begins* at its onset (the last frame within 10 %
of its rise above the seated trough), is *halfway* where the smoothed pelvis height first
reaches half its rise and is *up* where it first reaches 90 % of it. The clock starts at the
first stand's onset (a recording has no starting signal; the tests start at the tester's "go",
a reaction time earlier). Times in seconds.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from eetorch.exercise.repetitions import ExerciseRepetitions

__all__ = ["ChairStand", "chair_stand", "live_text"]

UP_FRACTION = 0.9
"""A stand is up where the pelvis has risen by this fraction of its rise."""


@dataclass(frozen=True)
class ChairStand:
    """The chair-stand outcomes of a session (see the module docstring).

    Attributes:
        start_s: the clock's start: the first stand's onset (s from frame 0).
        up_s: per stand, when it was up (s from ``start_s``).
        halfway_s: per stand, when it was halfway up (s from ``start_s``).
        five_stands_s: the five-times sit-to-stand time (up after the fifth stand), or
            ``None`` with fewer than five stands.
        stands_in_30_s: the stands more than halfway up within 30 s of the start, or ``None``
            where the session ends before 30 s (the count would be a lower bound).
        session_s: the session's length from the start.
    """

    start_s: float
    up_s: list[float]
    halfway_s: list[float]
    five_stands_s: float | None
    stands_in_30_s: int | None
    session_s: float

    def to_dict(self) -> dict:
        return asdict(self)

    def messages(self) -> list[str]:
        """The outcomes in sentences."""
        n = len(self.up_s)
        if self.five_stands_s is not None:
            five = f"Five stands took {self.five_stands_s:.1f} seconds (the five-times sit-to-stand test)."
        else:
            five = f"{n} stand{'s' if n != 1 else ''}: fewer than five, so no five-times sit-to-stand time."
        if self.stands_in_30_s is not None:
            thirty = (
                f"{self.stands_in_30_s} stands within 30 seconds (the 30-second chair-stand test)."
            )
        else:
            thirty = (
                f"The session lasted {self.session_s:.1f} seconds from the first stand: "
                "too short for the 30-second chair-stand test."
            )
        return [five, thirty]


def _first_reach(y: np.ndarray, start: int, end: int, level: float) -> int:
    """The first frame in ``start..end`` where ``y`` reaches ``level`` (``end`` if none)."""
    hit = np.flatnonzero(y[start : end + 1] >= level)
    return start + int(hit[0]) if hit.size else end


def chair_stand(reps: ExerciseRepetitions) -> ChairStand | None:
    """The chair-stand outcomes of a ``sit_to_stand`` session's stands, or ``None`` without a
    stand (or for another exercise)."""
    ex = reps.exercise
    if ex.mode != "whole" or not reps.repetitions:
        return None
    y = reps.curves[ex.angle]
    fps = reps.fps
    t0 = reps.repetitions[0].start
    up, half = [], []
    for r in reps.repetitions:
        base = r.start_angle
        half.append((_first_reach(y, r.start, r.peak, base + 0.5 * r.rom) - t0) / fps)
        up.append((_first_reach(y, r.start, r.peak, base + UP_FRACTION * r.rom) - t0) / fps)
    session = (len(y) - 1 - t0) / fps
    return ChairStand(
        start_s=t0 / fps,
        up_s=up,
        halfway_s=half,
        five_stands_s=up[4] if len(up) >= 5 else None,
        stands_in_30_s=int(sum(h <= 30.0 for h in half)) if session >= 30.0 else None,
        session_s=session,
    )


def live_text(clock_s: float | None, stands_s: list[float] | tuple[float, ...]) -> str:
    """The chair-stand tests as the live overlay writes them: ``clock_s`` seconds since the
    first stand began (``None``: none yet) and each stand's time on that clock (its top)."""
    if clock_s is None:
        return "stand up to start the clock"
    n30 = sum(t <= 30.0 for t in stands_s)
    parts = [f"{min(clock_s, 30.0):.1f} s: {n30} in 30 s" if clock_s < 30.0 else f"{n30} in 30 s"]
    if len(stands_s) >= 5:
        parts.append(f"5 stands {stands_s[4]:.1f} s")
    return "   ".join(parts)
