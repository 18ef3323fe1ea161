# 2-D keypoints from MediaPipe Pose (pip install -e ".[keypoints]"), detected once per sequence
# and cached ($EETORCH_CACHE/keypoints or ~/.cache/eetorch/keypoints); their reprojection error
# is one more likelihood term (eetorch.tracker.KeypointTerm).
source: mediapipe
sigma: 0.03              # detection noise, fraction of the image height (7 px at 240 px)
robust: geman_mcclure    # l2 | huber | cauchy | geman_mcclure (bounded: a wrong detection costs little)
weight: 1.0              # factor on the term's log-likelihood
model_complexity: 1      # MediaPipe Pose model: 0 lite, 1 full, 2 heavy
