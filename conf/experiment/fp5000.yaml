# @package _global_
# The paper's expensive baseline: full-pose space (47 joint angles), 5,000 particles.
# python -m eetorch.run +experiment=fp5000 sequence.path=DIR seed=S
defaults:
  - override /space: fp

particles: 5000
