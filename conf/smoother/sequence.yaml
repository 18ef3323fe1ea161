# The session smoother (eetorch.inference.smoother): all frames fitted jointly on the online
# fit's terms (conf/energy, without its temporal prior) plus an acceleration prior, started
# from the online result. poses.npz is then the smoothed estimate, poses_online.npz the causal
# one (metrics.json: the contract's keys for the smoothed one, "online" for the causal one).
name: sequence
iterations: 6            # Gauss-Newton iterations per window
damping: 0.001           # Levenberg-Marquardt damping (relative to the diagonal)
window: 600              # frames solved at once; longer sessions in overlapping windows
overlap: 30
free_start: true         # a start found by the detector (video=, live without a sequence) is smoothed
                         # with the rest; a sequence's known first pose is held (test video, smoothed,
                         # first 100 frames: angles 16.3 -> 16.2 deg, PA-MPJPE 71 both; dev 13.7 -> 13.6)
velocity_weight: 1.0     # > 0: also a velocity prior with conf/energy's prior noise (divided by
                         # sqrt(weight)): a damped motion, not free constant velocity (0 = off).
                         # 3 gains 0.2 deg on dev but, with the arms' prior at 0.11, damps a wave
                         # so much that 1 of 6 is counted (docs/exercise.md)
default: 0.05            # acceleration noise (rad / frame^2; m for the root translation), unless a
sigma:                   # prefix below matches (with or without the side)
  root_t: 0.01
  root: 0.02
  spine: 0.01
  neck: 0.03
  head: 0.03
  clavicle: 0.03
  shoulder: 0.08
  elbow: 0.08
  wrist: 0.08
