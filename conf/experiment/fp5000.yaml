# @package _global_
# The paper's expensive baseline: full-pose space (47 joint angles), 5,000 particles.
# python -m eetorch.run +experiment=fp5000 sequence.path=DIR seed=S
defaults:
  - override /space: fp
  - override /keypoints: none
  - override /inference: smc      # the particle filter   # the paper's training-free likelihood

particles: 5000
filter:
  layers: 0                    # no annealing (the paper)
