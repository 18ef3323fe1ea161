# CMU 13_26 (../shared/data/bvh/cmu_13_26.bvh, the mocap benchmark's dev clip "direct traffic,
# wave"): 600 frames at 30 fps (20 s), standing, both arms signalling throughout. Two stretches
# hold the upper arms out (shoulder elevation 75-105 deg) while the forearms swing: waves, read
# on the captured curves (the elbows' flexion and the shoulders' elevation): both elbows 35 <->
# 110 deg, four swings, 0.3-2.7 s (counted on the left), and 30 <-> 85 deg, three to four
# swings, 3.8-5.6 s (counted on the right). The rest (whole-arm signals, the shoulder sweeping
# 15-125 deg) is no catalogue exercise and is not labelled. A dev clip (eetorch.synth.
# exercise_capture.DEV_CLIPS): the suite's waves to tune on.
segments:
  - {start: 0.3, end: 2.7, exercise: waving, side: l}
  - {start: 3.8, end: 5.6, exercise: waving, side: r}
