# The online fit (eetorch.inference.fit): per frame, Levenberg-Marquardt of the joint angles on
# every term of conf/energy from a constant-velocity prediction, within the joint limits, with
# the left/right and depth-flip hypotheses. Deterministic: `particles` and `seed` do not change it
# (metrics.json still records them, as the result contract requires).
name: fit
velocity: 0.5            # weight of the previous velocity in the prediction (0: the previous pose)
mirror: true             # the detections with left and right exchanged as a second hypothesis
flips: false             # every arm's depth flips (kinematic jumps) as hypotheses: off, they never
                         # won a frame on the mocap dev set (docs/notebook/online-fit.md), at twice the cost
flip_iterations: 4       # solver iterations of a flipped hypothesis
flip_tolerance: 0.03     # a flip the IK cannot reach within this (m) breaks a joint limit: dropped
flip_threshold: 0.0      # propose an arm's flips only where the detector's 3-D direction of its upper
                         # arm or forearm differs from the fit's by more than this (deg; 0 = always)
calibrate: 0.0           # fraction of frame 0's detector offsets removed in later frames
                         # (eetorch.energy.calibration); only where the sequence gives the first pose
calibrate_3d: true       # rotate the detector's 3-D bone directions by frame 0's error of each (same
                         # condition; dev smoothed angles 11.8 -> 10.5 deg, test 13.6 -> 13.0)
calibrate_3d_raw: true   # ... and read them uncorrected too, as a hypothesis of its own: the energy
                         # chooses per frame (without it a spinning subject is lost, dev 94 -> 308 mm)
switch_margin: 0.0       # hysteresis: energy by which a left/right reading other than the previous
                         # frame's must win (0: the lowest energy wins)
ambiguity: 2.0           # a frame is marked unsure (live, the report) where another hypothesis comes
                         # within this energy of the best one
ambiguity_m: 0.05        # ... the other 3-D reading only where it moves a joint by more than this (m)
recover: 0.0             # off the evidence: the median distance of the fit's projected joints to the
                         # detector's confident keypoints above this (fraction of the image height)
                         # adds the detector's placed pose as a hypothesis, scored with no gate
                         # (eetorch.inference.fit, step 5; 0 = off)
recover_confidence: 0.5  # ... the keypoints that count (detector confidence at least this)
recover_min_joints: 4    # ... and at least this many of them, else no check
recover_prior: false     # ... whether the temporal prior counts when the recovered poses (solved on
                         # the frame's evidence alone) are compared with the others
recover_iterations: 8    # ... solver iterations of a recovered pose
recover_margin: 0.0      # ... energy by which a recovered pose must beat the chosen one
recover_after: 1         # ... a part is recovered once it has been off this many frames in a row
recover_from: [placed, arms]   # ... the recovered hypotheses: placed (the detector's placed 3-D pose),
                         # arms (each arm that is off placed as the detector places it), chosen (the
                         # chosen pose itself, every detection counted)
recover_witness: 0.0     # ... the silhouette (energy.silhouette's settings) at this weight in the
                         # recovery's choice only: the image as a third witness of whether the held
                         # pose or the detector's is off the person (0: off; needs the empty scene)
solver:                  # eetorch.inference.solver.SolverConfig
  iterations: 3            # dev: the accuracy of 8 (124.5 vs 124.1 mm smoothed, angles 13.9 both),
                           # a third of the time
  damping: 0.001
  damping_up: 10.0
  damping_down: 0.3
  damping_max: 1.0e8
  eps: 1.0e-6
  tolerance: 1.0e-3       # stop early once no pose's step moved a DOF by more than this (rad, m)
