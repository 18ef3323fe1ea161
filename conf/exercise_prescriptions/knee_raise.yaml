# Example prescription: standing knee raises, left and right in turn. Counted on the forward
# swing of the arm opposite the raised knee (the standard joints have no hips or knees): the
# target is that arm's shoulder flexion, degrees, not the hip's.
exercise: knee_raise
sets: 2
repetitions: 10     # knee raises (both legs together: 5 each)
target_angle: 45    # degrees of the opposite arm's forward swing
tolerance: 15
side: both
