# Motion-capture benchmark: python -m eetorch.synth --config-name synth_mocap out=data/mocap
# Renders eetorch.synth.mocap_suite.write_mocap_suite: a dev set (to tune on) and a test set
# (never tuned to), split by clip, into OUT/dev/<name>/ and OUT/test/<name>/, plus
# OUT/suite.json. The variants themselves (clips, windows, speeds, cameras, appearance) are
# the plan of eetorch/synth/mocap_suite.py, drawn deterministically from `seed`.

# Selects this suite in `python -m eetorch.synth` (conf/synth.yaml renders the exercise suite).
suite: mocap

# Suite directory (relative paths resolve against the directory you launch from).
out: data/mocap
# Suite seed: every sequence's body shape, clothing, room, noise and drawn camera settings
# derive from it and the sequence's name.
seed: 0

# Folder of the BVH clips; "auto" = ../shared/data/bvh next to the repository.
bvh_dir: auto
# Frame rate of every sequence (clips are resampled to it; slowed variants play at 0.5x).
fps: 25.0
# Render only these sequences (names or split/name, e.g. [dev/cmu_13_26_slow_on_spot]);
# null = all. suite.json lists only what was rendered.
only: null
# Cut every sequence to this many frames (quick looks); null = full windows (4-6 s).
max_frames: null
# Sub-frames averaged per frame in the motion-blurred variants.
blur_samples: 3
# Also write a contact sheet (first and middle frame of every sequence with the ground
# truth drawn) to this PNG; null = none.
contact_sheet: null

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
