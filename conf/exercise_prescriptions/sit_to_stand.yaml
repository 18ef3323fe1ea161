# Example prescription: the five-times sit-to-stand (stand up from a chair five times, arms
# crossed, as fast as is safe). For the sit-to-stand the target is the rise of the pelvis (cm):
# a chair of the usual seat height raises a standing adult's pelvis by 35-50 cm.
exercise: sit_to_stand
sets: 1
repetitions: 5
target_angle: 35
tolerance: 10
