# @package _global_
# The paper's end-effector filter (python -m eetorch.run +preset=paper [particles=N]): the
# training-free image likelihood alone (no keypoints), no annealing, the root solved by the IK
# (held by its stiffness), 5 mm head noise; the defaults before the mocap benchmark. End-effector
# space only; the paper's full-pose baselines are +experiment=fp100 / fp5000.
defaults:
  - override /space: ee
  - override /keypoints: none
  - override /inference: smc      # the particle filter

filter:
  layers: 0
space:
  sigma: [0.005, 0.03]
  root: ik
  root_dofs: [root_tx, root_ty, root_tz, root_yaw]
  root_sigma: [0.02, 0.03]
