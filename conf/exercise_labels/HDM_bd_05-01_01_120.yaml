# HDM05 scene 05-01, actor bd (../shared/data/exercises/HDM_bd_05-01_01_120.c3d): 41 markers at
# 120 Hz, 5920 frames (49.3 s), standing. No skeleton: the suite renders the figure of the
# estimated joint centres (eetorch.data.c3d.read_c3d_joints, eetorch.synth.mocap_figure.
# centre_skeleton). The README's segments, their ends read on the captured curves (the elbows'
# flexion, the shoulders' elevation, abduction and plane of elevation; docs/data.md):
#
# - one arm at a time (README: right about 15-19 s, left about 20-27 s). Each arm does two
#   things: a wave (the upper arm held out, 60-85 deg, the forearm swinging: the elbow 80-115
#   deg, eight swings, right 10.4-14.0 s; 65-105 deg, six swings, left 19.9-22.2 s) and arm
#   circles with the elbow bent (the upper arm circling at 95-145 deg elevation, its plane
#   swinging 40-85 deg, the elbow 15-130 deg: right 14.8-18.8 s, left 23.2-27.5 s; five each).
#   The waves are `waving` (the catalogue's one-sided elbow swing) of that side; the catalogue
#   has no one-arm circles (`arm_circles` is both arms, counted on their mean), so those two
#   are skipped.
# - both arms between wide apart (T, 90 deg) and hands together overhead (150 deg), four
#   times: `shoulder_abduction` (the catalogue's lateral raise).
# - hands together in front (the elbows 90-110 deg, the hands clapping, ~2.5 Hz) and hands
#   above the head (the arms at 130-150 deg, clapping, ~2 Hz): no catalogue exercise, skipped.
segments:
  - {start: 10.0, end: 14.3, exercise: waving, side: r}
  - {start: 14.5, end: 19.0, exercise: right_arm_circles}
  - {start: 19.5, end: 22.5, exercise: waving, side: l}
  - {start: 22.6, end: 27.8, exercise: left_arm_circles}
  - {start: 28.5, end: 32.5, exercise: shoulder_abduction}
  - {start: 33.0, end: 40.0, exercise: clapping_in_front}
  - {start: 41.5, end: 46.0, exercise: clapping_above_head}
