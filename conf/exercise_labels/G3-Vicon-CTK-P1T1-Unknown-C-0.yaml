# KERAAL, group 3 (a healthy participant), exercise CTK
# (../shared/data/exercises/G3-Vicon-CTK-P1T1-Unknown-C-0.txt): 17 rigid targets, 390 frames at
# the assumed 60 Hz (6.5 s), seated. No skeleton: the suite renders the figure of the estimated
# joint centres (eetorch.data.keraal.read_keraal, eetorch.synth.mocap_figure.centre_skeleton).
# The whole table is one repetition: both arms raised forward (shoulder flexion 0 -> 80 deg,
# 0.3-0.7 s), the hands brought beside the head, the elbows opened to the sides and closed
# twice (elevation 78 <-> 108 deg, 1.0-4.6 s; the plane of elevation, which no catalogue
# exercise counts), then lowered forward (80 -> 0 deg, 5.0-5.3 s): `shoulder_flexion`, the
# catalogue's forward raise of both arms.
segments:
  - {start: 0.0, end: 6.5, exercise: shoulder_flexion}
