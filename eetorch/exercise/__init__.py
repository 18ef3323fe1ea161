"""Exercise analysis for physiotherapy on top of the tracker.

- :mod:`~eetorch.angles`: clinical joint angles from poses (goniometer definitions).
- :mod:`~eetorch.catalogue`: the exercises and the angle that carries each.
- :mod:`~eetorch.exercise.repetitions`: repetition segmentation, ROM, tempo, symmetry;
  a streaming counter.
- :mod:`~eetorch.exercise.prescription`: prescriptions (YAML) and the comparison in words.
- :mod:`~eetorch.exercise.analysis`: a whole session from poses or a run directory.
- :mod:`~eetorch.exercise.report`: report.html, angles.csv, repetitions.csv, summary.json.
- :mod:`~eetorch.exercise.history`: a patient's progress, a view of the session record.
- :mod:`~eetorch.exercise.live`: the streaming tracker with live feedback.
- :mod:`~eetorch.exercise.overlay`: the live feedback drawn on the frame.
- :mod:`~eetorch.exercise.reliability`: the per-frame reliability flags.

Commands: ``python -m eetorch.exercise`` (analyse a sequence or a run),
``python -m eetorch.exercise.history PATIENT``, ``python -m eetorch.live``. See
``docs/exercise.md``.
"""

from eetorch.angles import ANGLE_NAMES, clinical_angles
from eetorch.catalogue import CATALOGUE, Exercise, get_exercise
from eetorch.exercise.prescription import Prescription, compare, load_prescription
from eetorch.exercise.repetitions import (
    ExerciseCounter,
    ExerciseRepetitions,
    Repetition,
    RepetitionCounter,
    exercise_repetitions,
    find_repetitions,
)

__all__ = [
    "ANGLE_NAMES",
    "CATALOGUE",
    "Exercise",
    "ExerciseCounter",
    "ExerciseRepetitions",
    "Prescription",
    "Repetition",
    "RepetitionCounter",
    "clinical_angles",
    "compare",
    "exercise_repetitions",
    "find_repetitions",
    "get_exercise",
    "load_prescription",
]
