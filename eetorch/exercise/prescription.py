"""A physiotherapist's prescription and the comparison of a session against it, in words.

A prescription is a small YAML file::

    exercise: shoulder_abduction   # a catalogue name
    sets: 2                        # sets of ...
    repetitions: 10                # ... repetitions each
    target_angle: 90               # degrees the carrier angle should reach at each peak (the
                                   # sit-to-stand: cm the pelvis should rise by at each stand)
    tolerance: 10                  # degrees (cm) short of the target that still count as reached
    tempo: 3.0                     # seconds per repetition (optional)
    tempo_tolerance: 0.5           # fraction of the tempo either way (optional, default 0.5)
    rest: 8.0                      # a pause longer than this many seconds starts a new set
    side: both                     # both | l | r (optional: which side(s) are judged)
    patient: anna                  # optional: the patient whose record the session enters

Every field but ``exercise`` and ``target_angle`` has a default. :func:`compare` judges
every repetition (each side of a bilateral one) and writes the verdicts as sentences a
patient understands: "Repetition 4 (left arm) reached 72 degrees of 90: 18 short."
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from eetorch.catalogue import CATALOGUE, get_exercise
from eetorch.exercise.repetitions import ExerciseRepetitions

SIDE_WORDS = {"l": "left", "r": "right"}


@dataclass(frozen=True)
class Prescription:
    """What a patient should do (see the module docstring for the fields)."""

    exercise: str
    target_angle: float
    sets: int = 1
    repetitions: int = 10
    tolerance: float = 10.0
    tempo: float | None = None
    tempo_tolerance: float = 0.5
    rest: float = 8.0
    side: str = "both"
    patient: str | None = None

    def __post_init__(self) -> None:
        if self.exercise not in CATALOGUE:
            raise ValueError(
                f"prescription: unknown exercise {self.exercise!r}; known: {', '.join(sorted(CATALOGUE))}"
            )
        if self.sets < 1 or self.repetitions < 1:
            raise ValueError("prescription: sets and repetitions must be >= 1")
        if self.tolerance < 0:
            raise ValueError(f"prescription: tolerance must be >= 0, got {self.tolerance}")
        if self.tempo is not None and not self.tempo > 0:
            raise ValueError(f"prescription: tempo must be positive seconds, got {self.tempo}")
        if self.side not in ("both", "l", "r"):
            raise ValueError(f"prescription: side must be both, l or r, got {self.side!r}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "prescription") -> Prescription:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"{where}: unknown fields {sorted(unknown)}; known: {sorted(known)}")
        for key in ("exercise", "target_angle"):
            if key not in d:
                raise ValueError(f"{where}: missing field {key!r}")
        kw = dict(d)
        for k in ("target_angle", "tolerance", "tempo_tolerance", "rest"):
            if k in kw:
                kw[k] = float(kw[k])
        if kw.get("tempo") is not None:
            kw["tempo"] = float(kw["tempo"])
        for k in ("sets", "repetitions"):
            if k in kw:
                kw[k] = int(kw[k])
        if kw.get("patient") is not None:
            kw["patient"] = str(kw["patient"])
        try:
            return cls(**kw)
        except ValueError as err:
            raise ValueError(f"{where}: {err}") from None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_prescription(path: str | Path) -> Prescription:
    """Read a prescription YAML file (errors name the file and the field)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: prescription file not found")
    d = yaml.safe_load(path.read_text(encoding="utf-8"))
    if not isinstance(d, Mapping):
        raise ValueError(f"{path}: a prescription must be a YAML mapping")
    return Prescription.from_dict(d, where=str(path))


def default_prescription(exercise: str, repetitions: int = 10) -> Prescription:
    """The catalogue's typical target for ``exercise`` (used when no prescription is given)."""
    e = get_exercise(exercise)
    return Prescription(exercise=exercise, target_angle=e.target, repetitions=repetitions)


@dataclass
class Verdict:
    """One repetition of one side judged against the prescription."""

    repetition: int
    side: str
    peak_angle: float
    target_angle: float
    short_by: float
    reached: bool
    duration_s: float
    tempo_ok: bool | None
    set: int
    message: str


@dataclass
class Comparison:
    """A session against a prescription.

    Attributes:
        prescription: the prescription.
        verdicts: one per repetition and judged side.
        sets_done: the number of sets (groups of repetitions separated by a rest).
        reps_per_set: repetitions in each set.
        messages: the whole comparison in sentences, summary first.
    """

    prescription: Prescription
    verdicts: list[Verdict]
    sets_done: int
    reps_per_set: list[int]
    messages: list[str] = field(default_factory=list)

    @property
    def reached(self) -> int:
        return sum(v.reached for v in self.verdicts)

    def to_dict(self) -> dict[str, Any]:
        return {
            "prescription": self.prescription.to_dict(),
            "sets_done": self.sets_done,
            "reps_per_set": self.reps_per_set,
            "verdicts": [asdict(v) for v in self.verdicts],
            "reached": self.reached,
            "judged": len(self.verdicts),
            "messages": self.messages,
        }


def _fmt(x: float) -> str:
    return f"{x:.0f}"


def compare(reps: ExerciseRepetitions, prescription: Prescription) -> Comparison:
    """Judge every repetition against ``prescription`` and say so in words.

    A repetition (side) *reached* the target if its peak angle is at least
    ``target_angle - tolerance``; for axial exercises the peak is the size of the turn.
    Its tempo is fine if its duration is within ``tempo * (1 +- tempo_tolerance)``.

    Args:
        reps: the counted repetitions (of the prescription's exercise).
        prescription: the prescription.
    """
    p = prescription
    ex = reps.exercise
    if ex.name != p.exercise:
        raise ValueError(f"the session is {ex.name!r} but the prescription is for {p.exercise!r}")
    # sets: split where the pause between repetitions exceeds p.rest
    set_of: list[int] = []
    k = 1
    for i, r in enumerate(reps.repetitions):
        if i > 0:
            prev = reps.repetitions[i - 1]
            if (r.start - prev.end) / reps.fps > p.rest:
                k += 1
        set_of.append(k)
    sets_done = k if reps.repetitions else 0
    reps_per_set = [set_of.count(s) for s in range(1, sets_done + 1)]

    verdicts: list[Verdict] = []
    limb = ex.limb
    unit = ex.unit_word
    # a whole-body measure is judged by its rise (a falling carrier by its fall): its height
    # depends on where the camera puts the floor (a user's video assumes it), its rise does not
    verb = (
        "rose by" if ex.mode == "whole" else "went down by" if ex.direction == "fall" else "reached"
    )
    for r, s_idx in zip(reps.repetitions, set_of):
        sides = (
            [(s, v["peak_angle"]) for s, v in r.sides.items()]
            if r.sides
            else [(r.side, r.rom if ex.judged_by_rom else abs(r.peak_angle))]
        )
        for side, peak in sides:
            if p.side != "both" and side != p.side:
                continue
            short = p.target_angle - peak
            reached = short <= p.tolerance
            tempo_ok = None
            if p.tempo is not None:
                tempo_ok = bool(abs(r.duration_s - p.tempo) <= p.tempo_tolerance * p.tempo)
            who = f" ({SIDE_WORDS.get(side, side)} {limb})" if side in SIDE_WORDS else ""
            if ex.mode == "axial" and side in SIDE_WORDS:
                who = f" (to the {SIDE_WORDS[side]})"
            did = f"Repetition {r.index}{who} {verb} {_fmt(peak)} {unit} of {_fmt(p.target_angle)}"
            if ex.contralateral and side in SIDE_WORDS:  # counted on the other arm's swing
                arm = SIDE_WORDS["r" if side == "l" else "l"]
                did = (
                    f"Repetition {r.index}{who}: your {arm} arm swung to {_fmt(peak)} {unit} "
                    f"of {_fmt(p.target_angle)}"
                )
            if reached and short <= 0:
                msg = f"{did}: well done."
            elif reached:
                msg = f"{did}: close enough ({_fmt(short)} short)."
            else:
                msg = f"{did}: {_fmt(short)} {unit} short."
            if tempo_ok is False:
                word = "too fast" if r.duration_s < p.tempo else "too slow"
                msg += (
                    f" It took {r.duration_s:.1f} seconds, {word} "
                    f"(aim for about {p.tempo:.1f} seconds)."
                )
            verdicts.append(
                Verdict(
                    repetition=r.index,
                    side=side,
                    peak_angle=float(peak),
                    target_angle=p.target_angle,
                    short_by=float(max(short, 0.0)),
                    reached=bool(reached),
                    duration_s=float(r.duration_s),
                    tempo_ok=tempo_ok,
                    set=s_idx,
                    message=msg,
                )
            )

    prescribed = p.sets * p.repetitions
    n = reps.count
    lines = []
    set_word = "set" if p.sets == 1 else "sets"
    lines.append(
        f"You did {n} of {prescribed} repetitions "
        f"({p.sets} {set_word} of {p.repetitions} prescribed; {sets_done} "
        f"{'set' if sets_done == 1 else 'sets'} done)."
    )
    if verdicts:
        good = sum(v.reached for v in verdicts)
        if good == len(verdicts):
            lines.append(f"Every repetition reached the target of {_fmt(p.target_angle)} {unit}.")
        else:
            lines.append(
                f"{good} of {len(verdicts)} reached the target of {_fmt(p.target_angle)} "
                f"{unit} (within {_fmt(p.tolerance)})."
            )
    if ex.note:
        lines.append(ex.note)
    sym = reps.symmetry()
    if sym["difference"] is not None and abs(sym["difference"]) >= 5.0 and ex.mode != "axial":
        lo, hi = ("left", "right") if sym["difference"] < 0 else ("right", "left")
        diff = f"{abs(sym['difference']):.0f} {unit}"
        if ex.contralateral:
            lines.append(
                f"With your {lo} {limb} your arm swung on average {diff} less than with your {hi}."
            )
        else:
            lines.append(f"Your {lo} {limb} moved on average {diff} less than your {hi}.")
    if reps.partial:
        lines.append(
            f"{len(reps.partial)} movement(s) at the end were not finished (no return to the start)."
        )
    lines += [v.message for v in verdicts if not v.reached or v.tempo_ok is False]
    return Comparison(p, verdicts, sets_done, reps_per_set, lines)


__all__ = [
    "Comparison",
    "Prescription",
    "Verdict",
    "compare",
    "default_prescription",
    "load_prescription",
]
