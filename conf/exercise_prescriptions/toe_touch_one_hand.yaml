# Example prescription: toe touches with one hand, the left and the right in turn (each bend
# is one repetition, so 10 are five with each hand). Target: the trunk's forward inclination.
exercise: toe_touch_one_hand
sets: 1
repetitions: 10
target_angle: 70    # degrees of trunk flexion at each bend
tolerance: 10
tempo: 2.5
side: both
