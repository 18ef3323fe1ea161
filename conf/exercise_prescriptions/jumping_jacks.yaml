# Example prescription: jumping jacks. Counted and measured on the arms' elevation (the
# standard joints have no legs): the target is the arms' thoraco-humeral elevation, degrees.
exercise: jumping_jacks
sets: 2
repetitions: 15
target_angle: 150   # degrees of arm elevation at each jump (180: straight up beside the head)
tolerance: 20
tempo: 1.0          # seconds per jump
rest: 8.0
side: both
