# Example prescription (see eetorch/exercise/prescription.py and docs/exercise.md).
exercise: shoulder_abduction
sets: 1
repetitions: 10
target_angle: 150      # degrees of shoulder abduction at every peak
tolerance: 10          # degrees short of the target that still count
tempo: 3.0             # seconds per repetition
tempo_tolerance: 0.5   # fraction of the tempo either way
rest: 8.0              # a pause longer than this (s) starts a new set
side: both
patient: demo
