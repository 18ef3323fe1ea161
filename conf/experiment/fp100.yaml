# @package _global_
# The paper's failing baseline: full-pose space (47 joint angles), 100 particles.
# python -m eetorch.run +experiment=fp100 sequence.path=DIR seed=S
defaults:
  - override /space: fp
  - override /keypoints: none
  - override /inference: smc      # the particle filter   # the paper's training-free likelihood

particles: 100
filter:
  layers: 0                    # no annealing (the paper)
