"""The exercise catalogue: for every exercise, the angle (or body measure) that carries it.

An :class:`Exercise` names the clinical angle (:mod:`eetorch.angles`, without the
side prefix) or the whole-body measure (:data:`eetorch.angles.BODY_MEASURES`) whose
rise and return make one repetition, how the sides take part, and the detection settings that
suit its speed and size. The names of the upper-body exercises are those of
:data:`eetorch.synth.motions.EXERCISES` (the synthetic exercise suite); the sit-to-stand is
counted on the pelvis's height, which those renders hold fixed, and is measured on the motion
capture of the benchmark (``experiments/sit_to_stand.py``).

Modes:

- ``bilateral``: both sides move together; repetitions are counted on the mean of the two
  sides' curves, and each repetition reports both sides (range of motion, peak, symmetry).
- ``alternating``: the sides take turns; each side is counted on its own and the
  repetitions are merged in time order (each belongs to one side); a smaller rise of one side
  that the other side's repetition covers in time is not a repetition of its own (the other
  arm seen moving with it).
- ``unilateral``: one side (``side``, overridable) is counted.
- ``axial``: a single signed angle (``+`` to the left) whose turns go to either side; a
  repetition is one turn away from neutral and back (counted on the absolute angle), and
  it belongs to the side it turned to.
- ``whole``: a measure of the whole body (the pelvis's height); a repetition is one rise and
  return of it (the sit-to-stand: standing up and sitting down again), side ``"both"``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

MODES = ("bilateral", "alternating", "unilateral", "axial", "whole")
UNITS = {"deg": "degrees", "cm": "cm"}
"""An exercise's unit -> the word of the patient's messages."""


@dataclass(frozen=True)
class Exercise:
    """One catalogue entry.

    Attributes:
        name: the exercise (a key of :data:`CATALOGUE`).
        angle: the carrier angle without side prefix (``shoulder_abduction``) or, for
            ``axial`` exercises, the full name (``trunk_rotation``); for ``whole`` exercises
            a body measure (``pelvis_height``).
        mode: one of :data:`MODES`.
        side: the counted side of a ``unilateral`` exercise (``"l"`` or ``"r"``).
        min_rom: degrees (the unit's) a movement must rise and fall to count as a repetition (the
            hysteresis of the counter; the prominence of its peak).
        smooth_s: Savitzky-Golay window in seconds (cubic), chosen well below a
            repetition's duration so that peaks keep their height.
        min_interval_s: the shortest time between two peaks of one side.
        description: one line for people.
        target: a typical target in the exercise's unit (the prescription default): the
            peak, or for a whole-body measure the rise (the sit-to-stand's 35 cm: standing up
            from a chair of the usual seat height, 43-46 cm, raises the pelvis by 35-50 cm).
        rom: ``"rise"`` (range of motion = peak minus the trough before it) or ``"swing"``
            (the smaller of the rise and the fall: for oscillations on a held position,
            such as arm circles and waving, where the first rise includes lifting the arm
            into position).
        until: ``"return"``: a repetition counts once the carrier has come back; ``"peak"``:
            once it has reached its peak, so that the session's last one counts without the
            return (the chair-stand test counts the stands; the patient may end standing).
        min_rom_fraction: a movement counts only where its range of motion is at least this
            fraction of the session's largest (0: off; the sit-to-stand's 0.5: a shift on the
            seat, or a half stand, is no stand; the streaming counter compares with the largest
            counted before it).
        unit: the carrier's unit, a key of :data:`UNITS` (``"deg"``; ``"cm"`` for the
            pelvis's height); ranges, peaks, targets and tolerances are in it.
    """

    name: str
    angle: str
    mode: str
    side: str = "r"
    min_rom: float = 25.0
    smooth_s: float = 0.3
    min_interval_s: float = 0.5
    description: str = ""
    target: float = 90.0
    rom: str = "rise"
    until: str = "return"
    min_rom_fraction: float = 0.0
    unit: str = "deg"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {self.mode!r}")
        if self.rom not in ("rise", "swing"):
            raise ValueError(f"rom must be 'rise' or 'swing', got {self.rom!r}")
        if self.side not in ("l", "r"):
            raise ValueError(f"side must be 'l' or 'r', got {self.side!r}")
        if not 0.0 <= self.min_rom_fraction <= 1.0:
            raise ValueError(f"min_rom_fraction must be in [0, 1], got {self.min_rom_fraction}")
        if self.until not in ("return", "peak"):
            raise ValueError(f"until must be 'return' or 'peak', got {self.until!r}")
        if self.unit not in UNITS:
            raise ValueError(f"unit must be one of {tuple(UNITS)}, got {self.unit!r}")

    @property
    def unit_word(self) -> str:
        """The unit as the patient's messages write it (``degrees``, ``cm``)."""
        return UNITS[self.unit]

    def carriers(self) -> tuple[str, ...]:
        """The angle names the exercise is counted on (one per side that takes part)."""
        if self.mode in ("axial", "whole"):
            return (self.angle,)
        if self.mode == "unilateral":
            return (f"{self.side}_{self.angle}",)
        return (f"l_{self.angle}", f"r_{self.angle}")

    def with_overrides(self, **kw) -> Exercise:
        """A copy with some fields replaced (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in kw.items() if v is not None})


CATALOGUE: dict[str, Exercise] = {
    e.name: e
    for e in (
        Exercise(
            "shoulder_abduction",
            "shoulder_abduction",
            "bilateral",
            min_rom=30.0,
            description="Lateral raise of both arms, elbows straight",
            target=150.0,
        ),
        Exercise(
            "shoulder_flexion",
            "shoulder_flexion",
            "bilateral",
            min_rom=30.0,
            description="Forward raise of both arms, elbows straight",
            target=150.0,
        ),
        Exercise(
            "elbow_flexion",
            "elbow_flexion",
            "bilateral",
            min_rom=30.0,
            description="Biceps curl with both arms",
            target=130.0,
        ),
        Exercise(
            "arm_circles",
            "shoulder_abduction",
            "bilateral",
            min_rom=12.0,
            smooth_s=0.4,
            description="Arms out to the sides drawing circles (one circle per repetition)",
            target=80.0,
            rom="swing",
        ),
        Exercise(
            "reach_across",
            "shoulder_flexion",
            "alternating",
            min_rom=30.0,
            description="Reach across the body with each hand in turn",
            target=100.0,
        ),
        Exercise(
            "trunk_rotation",
            "trunk_rotation",
            "axial",
            min_rom=10.0,
            description="Standing trunk rotation to the left and to the right in turn",
            target=35.0,
        ),
        Exercise(
            "head_turn",
            "neck_rotation",
            "axial",
            min_rom=15.0,
            description="Look over the left shoulder, then the right, in turn",
            target=50.0,
        ),
        Exercise(
            "alternating_arm_raises",
            "shoulder_flexion",
            "alternating",
            min_rom=30.0,
            description="Forward raises with the left and the right arm in turn",
            target=150.0,
        ),
        Exercise(
            "waving",
            "elbow_flexion",
            "unilateral",
            side="r",
            min_rom=15.0,
            smooth_s=0.2,
            min_interval_s=0.3,
            description="Waving with one hand (one back-and-forth swing per repetition)",
            target=125.0,
            rom="swing",
        ),
        Exercise(
            "sit_to_stand",
            "pelvis_height",
            "whole",
            min_rom=10.0,
            smooth_s=0.5,
            min_interval_s=1.0,
            description="Stand up from a chair and sit down again (the chair-stand test); "
            "counted on the pelvis's height above the floor",
            target=35.0,
            until="peak",
            min_rom_fraction=0.5,
            unit="cm",
        ),
    )
}
"""Exercise name -> :class:`Exercise`."""


def get_exercise(name: str, **overrides) -> Exercise:
    """The catalogue entry ``name`` with optional field overrides (``None`` ignored)."""
    if name not in CATALOGUE:
        raise KeyError(f"unknown exercise {name!r}; known: {', '.join(sorted(CATALOGUE))}")
    return CATALOGUE[name].with_overrides(**overrides)


__all__ = ["CATALOGUE", "MODES", "UNITS", "Exercise", "get_exercise"]
