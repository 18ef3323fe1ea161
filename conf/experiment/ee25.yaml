# @package _global_
# The paper's method: end-effector space (head and hands, R^9), 25 particles.
# python -m eetorch.run +experiment=ee25 sequence.path=DIR seed=S
defaults:
  - override /space: ee

particles: 25
