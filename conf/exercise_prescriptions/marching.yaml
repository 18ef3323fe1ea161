# Example prescription: marching on the spot for about a minute. Counted on the forward swing
# of the arm opposite each raised knee (the standard joints have no hips or knees).
exercise: marching
sets: 1
repetitions: 60     # steps, both legs together
target_angle: 30    # degrees of the opposite arm's forward swing
tolerance: 15
tempo: 1.0
side: both
