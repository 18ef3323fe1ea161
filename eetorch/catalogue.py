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
  return of it (the sit-to-stand: standing up and sitting down again), side ``"both"``; the
  chair-stand tests' outcomes are read from it (:mod:`eetorch.exercise.chair_stand`).
- ``single``: one carrier without sides, an angle (the trunk's flexion of a toe touch) or a
  body measure (the pelvis's height of a squat); a repetition is one rise and return of it
  (``direction="fall"``: one fall and return), side ``"both"``; no chair-stand test.

The exercises of the captured sessions (``../shared/data/exercises/README.md``: jumping jacks,
toe touches, knee raises, marching, squats) need angles of the legs: hip abduction, hip and
knee flexion. The ten standard joints (:data:`eetorch.joints.STANDARD_JOINTS`) end at the
pelvis and have no hips, knees or ankles, so such an exercise is counted on what they do show
or on what the detector sees beside them, and its entry says so (:attr:`Exercise.proxy`):
jumping jacks on the arms' elevation (the legs' abduction is not measured), squats on the
pelvis's height (its fall in cm, not the knee's angle), knee raises and marching on the hip's
flexion read from the detector's own hips, knees and shoulders
(:func:`eetorch.angles.hip_flexion_image`), and where the legs are out of the picture in most
frames, on the forward swing of the arm opposite the raised knee (:attr:`Exercise.fallback`,
:func:`counted_on`: a count, not the hip's range of motion, and the report says so).
:func:`catalogue_labels` maps the mocap6 label names of those sessions
(:data:`MOCAP6_EXERCISES`) to catalogue exercises and names the labels it skips.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

MODES = ("bilateral", "alternating", "unilateral", "axial", "whole", "single")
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
        direction: ``"rise"``: the carrier rises and returns at each repetition; ``"fall"``: it
            falls and returns (the squat's pelvis height); the counters count the carrier's
            negative, the figures are the carrier's own (the peak is the lowest point, the range
            of motion the fall, positive).
        contralateral: an ``alternating`` exercise counted on the limb opposite the one
            exercised (knee raises on the opposite arm's swing): a repetition of the left
            carrier is the right side's.
        limb: the limb the sides of the patient's messages name (``"arm"``, ``"leg"``).
        proxy: where the exercise's clinical angle is not in the standard joints: which angle
            that is and what the carrier measures instead (empty: the carrier is it).
        note: one sentence for the patient on what is measured (empty: none), the comparison's
            second line.
        fallback: what to count on where this entry's carrier is not seen in most frames
            (:func:`counted_on`; knee raises on the opposite arm's swing where the legs are out
            of the picture): an entry whose ``angle``, ``contralateral``, ``proxy`` and
            ``note`` replace these; ``None``: none.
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
    direction: str = "rise"
    contralateral: bool = False
    limb: str = "arm"
    proxy: str = ""
    note: str = ""
    fallback: Exercise | None = None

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
        if self.direction not in ("rise", "fall"):
            raise ValueError(f"direction must be 'rise' or 'fall', got {self.direction!r}")
        if self.contralateral and self.mode != "alternating":
            raise ValueError(f"contralateral needs mode 'alternating', got {self.mode!r}")
        if self.direction == "fall" and self.mode not in ("single", "whole", "unilateral"):
            raise ValueError(
                f"direction 'fall' needs mode single, whole or unilateral, got {self.mode!r}"
            )

    @property
    def judged_by_rom(self) -> bool:
        """Whether a repetition is judged by its range of motion (a whole-body measure's rise, a
        falling carrier's fall: independent of where the camera puts the floor) rather than
        by its peak."""
        return self.mode == "whole" or self.direction == "fall"

    @property
    def unit_word(self) -> str:
        """The unit as the patient's messages write it (``degrees``, ``cm``)."""
        return UNITS[self.unit]

    def carriers(self) -> tuple[str, ...]:
        """The angle names the exercise is counted on (one per side that takes part)."""
        if self.mode in ("axial", "whole", "single"):
            return (self.angle,)
        if self.mode == "unilateral":
            return (f"{self.side}_{self.angle}",)
        return (f"l_{self.angle}", f"r_{self.angle}")

    def with_overrides(self, **kw) -> Exercise:
        """A copy with some fields replaced (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in kw.items() if v is not None})


_ARM_SWING = Exercise(
    "legs_unseen",
    "shoulder_flexion",
    "alternating",
    contralateral=True,
    limb="leg",
    proxy="the legs were not seen in most frames: counted on the forward swing (shoulder "
    "flexion) of the arm opposite the raised knee; the range of motion is the arm's, not the hip's",
    note="Your legs were out of view, so this was counted from your arms: swing the opposite "
    "arm forward with each knee. The camera did not measure your hips or knees.",
)
"""What a leg exercise (:attr:`Exercise.fallback`) is counted on where the legs are not seen."""

MIN_SEEN_FRACTION = 0.5
"""A carrier is used where it is seen (finite) in at least this fraction of a session's
frames; else the entry's :attr:`Exercise.fallback`, said in the report (:func:`counted_on`)."""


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
            # 12 took a held arm's wobbles for circles (the captured dev sessions: +2, +2, +3,
            # +3 on the capture itself); 20: exact there, the tracked 0 -> 2 of 4 (docs/exercise.md)
            min_rom=20.0,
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
            # a turn half the session's largest or more (the captured dev sessions: the tracked
            # counts exact 1 -> 3 of 4 from the sequences, 2 of 2 from the videos kept)
            min_rom_fraction=0.5,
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
        Exercise(
            "jumping_jacks",
            "shoulder_elevation",
            "bilateral",
            min_rom=30.0,
            smooth_s=0.2,
            min_interval_s=0.3,
            description="Jumping jacks: jump the feet apart raising both arms above the head, "
            "and back together",
            target=150.0,
            proxy="hip abduction (the legs' jump apart) needs hips and ankles, which the "
            "standard joints lack: counted and measured on the arms' thoraco-humeral elevation "
            "(ISB, in any plane: overhead the arms leave the frontal plane)",
            note="Jumping jacks are counted from your arms: raise them above your head every "
            "time. The camera does not measure your legs.",
        ),
        Exercise(
            "toe_touch",
            "trunk_flexion",
            "single",
            min_rom=30.0,
            smooth_s=0.4,
            min_interval_s=1.0,
            description="Bend forward to touch the toes with both hands, knees straight, and "
            "come back up",
            target=80.0,
            proxy="the trunk's forward inclination (pelvis-thorax axis against the vertical): "
            "the spine's and the hips' flexion together, as an inclinometer on the back reads "
            "it; the hips' share needs the thighs, which the standard joints lack",
        ),
        Exercise(
            "toe_touch_one_hand",
            "trunk_flexion",
            "single",
            min_rom=30.0,
            smooth_s=0.4,
            min_interval_s=1.0,
            description="Bend forward to touch the opposite foot with one hand, the left and "
            "the right hand in turn (each bend is one repetition)",
            target=80.0,
            proxy="as toe_touch; which hand reached down is not told apart (side both)",
        ),
        Exercise(
            "knee_raise",
            "hip_flexion",
            "alternating",
            min_rom=25.0,
            min_interval_s=0.5,
            description="Standing knee raises, the left and the right knee in turn",
            target=45.0,
            limb="leg",
            proxy="hip flexion as the detector's own hips, knees and shoulders show it (the "
            "thigh against the trunk's axis, read from its foreshortening in the image, "
            "eetorch.angles.hip_flexion_image), not the tracked model's: the standard joints "
            "end at the pelvis",
            note="Knee raises are measured from your hips and knees: keep your legs in view.",
            fallback=_ARM_SWING,
        ),
        Exercise(
            "marching",
            "hip_flexion",
            "alternating",
            min_rom=20.0,
            min_interval_s=0.4,
            description="Marching on the spot (or forward), high knees, the arms swinging",
            target=30.0,
            limb="leg",
            proxy="as knee_raise: the thigh against the trunk's axis from the detector's points",
            note="Marching is measured from your hips and knees: keep your legs in view.",
            fallback=_ARM_SWING,
        ),
        Exercise(
            "squat",
            "pelvis_height",
            "single",
            min_rom=10.0,
            smooth_s=0.5,
            min_interval_s=1.0,
            description="Squats: bend the knees and hips to lower the pelvis, and stand up "
            "again; counted on the pelvis's height above the floor",
            target=30.0,
            unit="cm",
            direction="fall",
            proxy="knee flexion needs the knees and ankles, which the standard joints lack: "
            "measured by how far the pelvis goes down (cm) and comes back",
            note="Squats are measured by how far your hips go down, in cm. The camera does not "
            "measure your knees.",
        ),
    )
}
"""Exercise name -> :class:`Exercise`."""


MOCAP6_EXERCISES: dict[str, str] = {
    "JumpJack": "jumping_jacks",
    "Squat": "squat",
    "KneeRaise": "knee_raise",
    "ArmCircle": "arm_circles",
    "Twist": "trunk_rotation",
    "ToeTouchOneHand": "toe_touch_one_hand",
    "ToeTouchTwoHands": "toe_touch",
}
"""mocap6 label name (:data:`eetorch.data.labels.MOCAP6_CODES`) -> catalogue exercise. The
others (``Jog``, ``Box``, ``UpDown``, ``SideReach``, ``SideBend``) are no exercise of the
catalogue: :func:`catalogue_labels` skips them."""


def catalogue_exercise(label: str) -> str | None:
    """The catalogue exercise of a segment's label: a mocap6 name (:data:`MOCAP6_EXERCISES`)
    or a catalogue name itself (the YAML segments of other clips, ``marching``); ``None`` for a
    motion the catalogue has no exercise for."""
    label = str(label).strip()
    if label in CATALOGUE:
        return label
    return MOCAP6_EXERCISES.get(label)


def catalogue_labels(segments) -> tuple[list[tuple[Any, str]], list[str]]:
    """Sort labelled segments into those of catalogue exercises and the labels skipped.

    Args:
        segments: labels (``str``) or labelled segments (anything with an ``exercise``
            attribute: :class:`eetorch.data.labels.Segment`), in time order.

    Returns:
        ``(kept, skipped)``: ``kept`` the ``(segment, exercise name)`` pairs of the segments
        whose label :func:`catalogue_exercise` maps, in their order; ``skipped`` the labels of
        the others, each once, in order of first appearance (``["Jog", "UpDown"]``).

    Example:
        >>> kept, skipped = catalogue_labels(["JumpJack", "Jog", "Squat", "Jog"])
        >>> [e for _, e in kept], skipped
        (['jumping_jacks', 'squat'], ['Jog'])
    """
    kept: list[tuple[Any, str]] = []
    skipped: list[str] = []
    for seg in segments:
        label = seg if isinstance(seg, str) else seg.exercise
        name = catalogue_exercise(label)
        if name is not None:
            kept.append((seg, name))
        elif str(label) not in skipped:
            skipped.append(str(label))
    return kept, skipped


def counted_on(exercise: Exercise, angles) -> tuple[Exercise, float]:
    """The entry a session is counted with: ``exercise`` where its carriers are seen (finite)
    in at least :data:`MIN_SEEN_FRACTION` of the frames of ``angles`` (``{name: (T,)}``), else
    its :attr:`Exercise.fallback` (name, prescription fields and settings kept; its carrier,
    ``contralateral``, ``proxy`` and ``note`` taken); and the fraction of frames seen (a frame
    counts where every carrier of it is finite; 0 where a carrier is missing)."""
    import numpy as np

    car = exercise.carriers()
    if all(c in angles for c in car):
        fin = np.stack([np.isfinite(np.asarray(angles[c], dtype=np.float64)) for c in car])
        seen = float(fin.all(axis=0).mean()) if fin.shape[1] else 0.0
    else:
        seen = 0.0
    fb = exercise.fallback
    if fb is None or seen >= MIN_SEEN_FRACTION:
        return exercise, seen
    return replace(
        exercise, angle=fb.angle, contralateral=fb.contralateral, proxy=fb.proxy, note=fb.note,
        fallback=None,
    ), seen  # fmt: skip


def get_exercise(name: str, **overrides) -> Exercise:
    """The catalogue entry ``name`` with optional field overrides (``None`` ignored)."""
    if name not in CATALOGUE:
        raise KeyError(f"unknown exercise {name!r}; known: {', '.join(sorted(CATALOGUE))}")
    return CATALOGUE[name].with_overrides(**overrides)


__all__ = [
    "CATALOGUE",
    "MIN_SEEN_FRACTION",
    "MOCAP6_EXERCISES",
    "MODES",
    "UNITS",
    "Exercise",
    "catalogue_exercise",
    "catalogue_labels",
    "counted_on",
    "get_exercise",
]
