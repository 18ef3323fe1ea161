# @package _global_
# End-effector space, 25 particles, with the paper's exact second-order model
# (velocity weight 1, eq. (11)) instead of the default damping 0.5; otherwise as ee25.
# python -m eetorch.run +experiment=ee25_damping1 sequence.path=DIR seed=S
defaults:
  - /preset: paper

particles: 25
space:
  damping: 1.0
