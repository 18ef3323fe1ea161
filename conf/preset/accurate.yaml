# @package _global_
# The accurate preset (python -m eetorch.run +preset=accurate ...): the end-effector filter with
# MediaPipe Pose keypoints (pip install -e ".[keypoints]") as one more likelihood term (2-D joints
# and their 3-D shape relative to the pelvis) and as a proposal for the head and wrists; a root
# that follows a subject who walks (latched onto MediaPipe's placed pelvis) and turns (the
# pelvis's yaw filtered); each reported pose refined on the keypoint terms; one annealing layer
# and a head noise that follows a bending trunk. Slower than the real-time default
# (docs/benchmarks.md says by how much); chosen on the development split of the mocap
# benchmark (docs/results.md).
defaults:
  - override /keypoints: mediapipe

space:
  sigma: [0.015, 0.03]
  root: state
  root_dofs: [root_yaw]
  root_sigma: [0.0, 0.05]
filter:
  layers: 1
keypoints:
  proposal: 0.5
  robust: huber
  world_weight: 1.0
  root: follow
  refine: 20
  refine_spread_min: 0.05
