# @package _global_
# The paper's failing baseline: full-pose space (47 joint angles), 100 particles.
# python -m eetorch.run +experiment=fp100 sequence.path=DIR seed=S
defaults:
  - override /space: fp

particles: 100
