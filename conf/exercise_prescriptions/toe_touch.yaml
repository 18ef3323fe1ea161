# Example prescription: standing toe touches with both hands. The target is the trunk's
# forward inclination (pelvis-thorax axis against the vertical: spine and hips together).
exercise: toe_touch
sets: 1
repetitions: 8
target_angle: 80    # degrees of trunk flexion at each bend
tolerance: 10
tempo: 3.0
side: both
