# @package _global_
# The accurate configuration (python -m eetorch.run +preset=accurate ...) is the default: the
# end-effector filter with MediaPipe Pose keypoints (pip install -e ".[keypoints]"), a latched
# root, the pelvis's yaw filtered, each reported pose refined (conf/keypoints/mediapipe.yaml,
# conf/space/ee.yaml, conf/filter/default.yaml). This preset states it explicitly, so that
# +preset=accurate keeps meaning it; it also makes MediaPipe required (source: mediapipe).
defaults:
  - override /keypoints: mediapipe
  - override /inference: smc

space:
  sigma: [0.015, 0.03]
  root: state
  root_dofs: [root_yaw]
  root_sigma: [0.0, 0.05]
filter:
  layers: 1
keypoints:
  source: mediapipe
  proposal: 0.5
  robust: huber
  world_weight: 1.0
  root: follow
  refine: 5
  refine_spread_min: 0.05
