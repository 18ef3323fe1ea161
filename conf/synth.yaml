# Synthetic benchmark generator: python -m eetorch.synth out=DIR seed=0
# Every key maps onto an argument of eetorch.synth.suite.write_suite.

# Suite directory (relative paths resolve against the directory you launch from).
out: data/synth
seed: 0

# Exercises to render at `size`; null = all of eetorch.synth.motions.EXERCISES.
exercises: null
# Exercises also rendered at `large_size` ([] = none); each must be in `exercises`.
large_exercises: [shoulder_abduction, arm_circles, waving]
size: [320, 240]
large_size: [640, 480]
frames: 200          # per exercise sequence (8 s at 25 fps)
fps: 25.0

# Sensor and scene effects.
noise_sigma: 2.0     # additive Gaussian noise, grey levels
illumination_drift: true
motion_blur: false
face: true           # eyes, brows and a mouth on the head (a head turn can be seen)

# Camera in front of the subject.
camera_distance: 3.2 # metres
camera_height: 1.3   # metres above the floor
camera_azimuth: 0.0  # degrees round the subject from its front, positive to its left (90: its left side)

# Motion-capture sequence: path to a BVH file, "auto" (../shared/data/bvh/cmu_131_01.bvh
# next to the repository; skipped with a log message when absent) or null (none).
bvh:
  path: auto
  frames: 200        # null = the whole clip

progress: true
overwrite: false

hydra:
  run:
    dir: outputs/synth/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/synth/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
