# Captured-exercise suite: python -m eetorch.synth --config-name synth_exercises clips=DIR out=DIR
# Renders eetorch.synth.exercise_capture.write_exercise_suite: every labelled segment of the
# clips in `clips` as a session of its catalogue exercise on the mocap figure, from several
# camera views, into OUT/dev/<name>/ (clips 13_29, 14_14: to tune on) and OUT/test/<name>/
# (every other clip: to report on), each with its truth (truth.json), plus OUT/suite.json.
# Rendered outputs go to git-ignored folders (data/, outputs/).

# Selects this suite in `python -m eetorch.synth`.
suite: exercises

# Folder of the clips: CMU <subject>_<trial>.amc beside <subject>.asf and
# <subject>_<trial>_truelabels.txt; BVH clips, C3D marker captures (HDM05's marker set) and
# KERAAL Vicon target tables (*-Vicon-*.txt) with a YAML of labelled segments beside them
# (<stem>.yaml) or in labels_dir. A capture without a skeleton (C3D, KERAAL) is rendered on the
# figure of its estimated joint centres (eetorch.synth.mocap_figure.centre_skeleton).
# "auto" = ../shared/data/exercises next to the repository.
clips: auto
# Clips from elsewhere, labelled in labels_dir, after the folder's (their views leave the others'
# as they were): a bare stem is a BVH of the mocap benchmark's folder (bvh_dir), else a path.
# cmu_13_26 (the mocap benchmark's dev clip "direct traffic, wave"): waves to tune on (dev).
extra_clips: [cmu_13_26]
bvh_dir: auto
# Label files of clips that have none beside them; "auto" = the repository's
# conf/exercise_labels/ (the marching clip's, HDM05's, KERAAL's). null = only beside the clips.
labels_dir: auto
# Suite directory (relative paths resolve against the directory you launch from).
out: data/exercises
# Suite seed: every session's body shape, clothing, room and noise derive from it and its name.
seed: 0
# Frame rate of every session (the 120 fps captures are resampled to it).
fps: 25.0
# [width, height] of the frames.
size: [320, 240]
# Camera views (eetorch.synth.exercise_capture.VIEWS): front_standing, oblique_seated,
# front_seated, oblique_standing. Segment j is seen from views[(j + i) % n], i < views_per_segment.
views: [front_standing, oblique_seated, front_seated, oblique_standing]
views_per_segment: 2
# Render only these sessions (names, split/name, clip names such as 13_30, or exercises such
# as squat); null = all. suite.json lists only what was rendered.
only: null
# Cut every session to this many frames (quick looks; the truth is that of the frames
# rendered); null = whole segments (2-11 s).
max_frames: null
# Also write a plain video (video.mp4, H.264) of every session's frames.
video: false
# Also write a PNG of every segment's carrier curves with the truth marked (to check it by
# eye) to this path; null = none.
truth_sheet: null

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
