# Example prescription: biceps curls.
exercise: elbow_flexion
sets: 2
repetitions: 8
target_angle: 130
tolerance: 10
tempo: 2.0
side: both
