# Example prescription: squats. Measured by how far the pelvis goes down (cm; the standard
# joints have no knees): a half squat (knees at about 90 degrees) lowers an adult's pelvis by
# 30-40 cm; the captured deep squats of CMU subjects 13 and 14 by 55-65 cm.
exercise: squat
sets: 2
repetitions: 10
target_angle: 30    # cm the pelvis should go down at each squat
tolerance: 5
tempo: 3.0
side: both
