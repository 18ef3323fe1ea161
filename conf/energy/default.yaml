# The terms of the energy the online fit minimises (eetorch/energy/; docs/method.md has the
# equations). weight 0 turns a term off. Noise values are per frame.
mirror_depth: false      # the left/right-exchanged reading of the detector's 3-D (bones, pelvis):
                         # false, labels only | true, also reflected in depth (a detector that took
                         # the front for the back puts every limb's depth the other way;
                         # eetorch.energy.reprojection.lr_mirrored) | both, each a hypothesis of
                         # the online fit
reprojection:            # 2-D keypoints (eetorch.energy.reprojection)
  weight: 1.0
  sigma: 0.02            # detection noise, fraction of the image height
  robust: huber          # l2 | huber | cauchy | geman_mcclure
  gate: 0.15             # detections farther than this (fraction of the image height) from the
                         # prediction's projection count for nothing (a second person); 0 = off
  gate_mode: joint       # joint: each detection against its predicted joint; person: every detection
                         # while the detected torso is within the gate of the predicted one (a fast
                         # arm stays in the evidence, another person's body stays out); track: the
                         # joint gate, opened (torso in place) for a detection that moved less than
                         # the gate since the detector's previous frame (a steady fast arm, not a jump)
  min_confidence: 0.0
bones:                   # the detector's 3-D bone directions (eetorch.energy.bones)
  weight: 1.0
  sigma: 0.08            # metres at the bone's end: the trunk (pelvis-thorax-head, clavicles)
  sigma_arms: 0.08       # the same for the upper arms and forearms
  sigma_trunk_depth: null  # the trunk bones' noise along the camera's axis (m; null: sigma): the
                           # trunk's forward tilt, which only the detector's depth shows
  arms_in_trunk: false   # the arms' directions compared in the trunk's axes (the detector's arm
                         # errors then pull on the arms, not on the trunk)
  robust: huber
  calibration_trunk: false    # inference.calibrate_3d: also frame 0's tilt of the detector's trunk
                              # towards / away from the camera, undone in every frame (notebook/trunk.md)
  calibration_max_turn: 45.0   # inference.calibrate_3d: frame 0's correction holds while the detector's
                               # trunk has turned by less than this (deg)
  calibration_pose_gate: 0.0   # ... scaled down to none where a bone's detected direction (trunk axes)
                               # is this far from frame 0's (deg; 0: the whole correction everywhere)
prior:                   # temporal prior around the constant-velocity prediction (eetorch.energy.prior)
  weight: 1.0
  default: 0.1           # rad (m for the root translation) per frame, unless a prefix below matches
  sigma:
    root_t: 0.03
    root_yaw: 0.05
    root: 0.03
    spine: 0.03
    neck: 0.05
    head: 0.05
    clavicle: 0.05
    shoulder: 0.11       # dev: 0.15 -> 0.11 angles 13.7 -> 13.3 deg online, MPJPE 135 -> 137 mm
    elbow: 0.11
    wrist: 0.1
root:                    # the pelvis near the latched root of conf/keypoints (eetorch.energy.root)
  weight: 1.0
  sigma: 0.05            # m, across the camera's view
  sigma_depth: 0.05      # m, along it
  sigma_vertical: 0.1    # m: the ground's axes (world +z up): across and along the view's horizontal
                         # direction (sigma, sigma_depth) and vertical (this), so that the pelvis of a
                         # subject on the spot may sit down, squat or jump, which the 2-D sees; null:
                         # the camera's axes, vertical under sigma (test online / smoothed: 155.8 / 133.9
                         # -> 150.3 / 129.7 mm, angles 14.0 / 13.0 -> 13.8 / 12.9 deg (MediaPipe 185 mm,
                         # 16.2 deg), lost 38 -> 34 %; sit-to-stand 181 -> 141 mm; docs/notebook/root-and-heading.md)
head:                    # the head's orientation from the detector's face points (eetorch.energy.head)
  weight: 0.0            # off for eetorch.run: on the mocap benchmark it costs 0.3-0.4 deg of angle error
                         # (dev MPJPE 123.5 -> 115.3 mm, test unchanged; docs/notebook/online-fit.md); on (1.0) in
                         # eetorch.exercise and eetorch.live, where the head's turn is read
  sigma: 0.01            # detection noise, fraction of the image height (0.02: 120.5 mm; 0.006: 115.8)
  robust: huber
  gate: 0.15             # face points farther than this from the predicted head count for nothing
  moves: all             # all: the term moves every DOF; head: the neck's and head's angles only
                         # (dev: 134.5 mm, a spin lost)
pelvis:                  # the pelvis's orientation from the detector's hip line (eetorch.energy.pelvis):
  weight: 1.0            # without it only the shoulders see the heading, and a trunk turn is shared
                         # between the root's yaw and the spine; with the yaw free past +-180 deg
                         # (2026-12-22) it holds a spinning subject's heading (dev online 150.0 ->
                         # 134.0 mm, 12.0 -> 11.4 deg; test 156.6 -> 155.8 mm, 13.9 -> 14.0 deg;
                         # docs/notebook/root-and-heading.md); conf/exercise*.yaml turn it off
  sigma: 0.08            # m at a hip
  robust: huber
  width: 0.18            # hip width (m) between the hip joints' centres
depth:                   # the pelvis's depth near the detector's placed pelvis (0 = off)
  weight: 0.0
  sigma: 0.15
  robust: huber
image:                   # the paper's image likelihood, to choose between hypotheses (0 = off)
  weight: 0.0
  solve: false           # true: inside the solve too, in its smooth form (a residual sqrt(2 E / T),
                         # its Jacobian by autograd; eetorch.energy.image)
silhouette:              # every limb inside the background-subtracted silhouette (eetorch.energy.silhouette)
  weight: 0.0
  threshold: 0.1         # foreground where max_c |frame - background| exceeds this (of 255)
  sigma: 0.02            # px of distance outside the silhouette, fraction of the image height
  robust: huber
  samples: 4             # points per limb
  open_px: 1             # opening of the mask against sensor noise (px)
  cover: 0.0             # the silhouette's pixels covered by the limbs, as this many groups (0 = off)
  stride: 4              # grid of the silhouette's pixels for the coverage (px)
  gate: 0.1              # silhouette pixels farther than this from the predicted limbs are not the
                         # subject's (fraction of the image height)
  parts: all             # all: every limb inside the silhouette; arms: the arms only
