# @package _global_
# The paper's method: end-effector space (head and hands, R^9), 25 particles, its
# training-free likelihood (no keypoints), the root held by the IK (conf/preset/paper.yaml).
# python -m eetorch.run +experiment=ee25 sequence.path=DIR seed=S
defaults:
  - /preset: paper

particles: 25
