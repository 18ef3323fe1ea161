# 2-D keypoints from MediaPipe Pose (pip install -e ".[keypoints]"), detected once per sequence
# and cached ($EETORCH_CACHE/keypoints or ~/.cache/eetorch/keypoints); their reprojection error
# is one more likelihood term (eetorch.energy.keypoints.KeypointTerm).
source: auto             # auto, mediapipe: MediaPipe Pose, refused in one line where it cannot be
                         # imported (its wheel exists up to Python 3.12); none: no detector
sigma: 0.02              # detection noise, fraction of the image height (4.8 px at 240 px)
robust: huber            # l2 | huber | cauchy | geman_mcclure (log(1 + s): a wrong detection costs little)
weight: 1.0              # factor on the term's log-likelihood
model_complexity: 1      # MediaPipe Pose model: 0 lite, 1 full, 2 heavy
follow_subject: true     # keep to the subject (the known first pose, or the first person found) where
                         # MediaPipe locks onto someone else: detect again in a crop around the
                         # subject, else no person in that frame (eetorch.detect.subject)
proposal: 0.5            # end-effector space: fraction of particles whose head/wrist goals are moved
                         # onto the rays through their detections (0 = the dynamics alone)
min_confidence: 0.5      # detections below this confidence guide no particle
lr_symmetric: false      # score against the detections or their left/right mirror, whichever fits
gate: 0.15               # detections farther than this (fraction of the image height) from where
                         # the particles put the joint are ignored (a second person); 0 = off
gate_mode: joint         # joint: each detection gated on its own; person: the torso's detections decide
                         # for all joints (a lost arm's detection still pulls the particles back)
world_weight: 1.0        # MediaPipe's 3-D joints relative to its pelvis as a pose-shape term (0 = off)
world_sigma: 0.08        # their noise, metres
world_scale: bones       # their per-frame size: bones (the subject's known bone lengths) | frame0
depth_sigma: 0.0         # > 0: MediaPipe's placed pelvis depth (scale from frame 0) anchors the body's
                         # distance to the camera with this noise (m); use with space.root=state
root: follow             # fixed: the root is the space's own (held by the IK's stiffness); follow: the
                         # pelvis follows the detector's placed pelvis once its causal median has left
                         # the initial one by root_threshold (a subject who walks; eetorch.energy.root)
root_threshold: 0.3      # metres the median of the recent detected pelvis positions must move across
                         # the camera's viewing direction to latch
root_depth_threshold: 0.6  # ... or along it (the detector's depth is the noisy part)
root_hold_depth: false   # true: the depth latches on its own (root_depth_threshold along the view), the
                         # rest across it; false: either departure latches all three (a subject on the
                         # spot who squats moves across the view while the detector's depth runs away)
root_window: 5           # detections in the causal median (latch) and the line it follows
root_ramp: 5             # frames over which the root blends into the detected pelvis
root_session_window: 12  # > 0: the session smoother's root looks ahead: the centred median of the placed
                         # pelvis over this many frames each side, from as many frames before the
                         # latch on (eetorch.energy.root.session_root); 0: the causal root
root_identity: 0.3       # frame 0's detected pelvis farther than this (m) from the known one: another
                         # person; the root never follows
refine: 5                # > 0: L-BFGS iterations that refine each reported pose on the keypoint terms,
                         # with the particles' spread as its prior (PoseModel.refine); 0 = off
refine_spread_min: 0.05  # the prior's smallest width per DOF (rad or m)
