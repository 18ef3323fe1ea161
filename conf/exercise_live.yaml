# Live feedback: python -m eetorch.live source=0|video.mp4 exercise=shoulder_abduction [sequence.path=DIR]
# The sequence directory gives the calibrated camera, the known initial pose (the patient
# starts in it) and the empty background; `source` gives the frames (null: the sequence's
# own frames; a camera index; a video file, resized to the sequence's image size).
defaults:
  - run
  - preset: paper        # the paper's filter: the live loop has no per-frame keypoint detector yet
  - _self_

source: null
exercise: shoulder_abduction
prescription: null
max_frames: null         # stop after this many frames (null: the whole source)
display: auto            # auto: a window when OpenCV has a GUI and a display exists
record: auto             # auto: record live.mp4 when not displaying
benchmark: false         # first: plain tracking and the live loop alternately on the same frames, both fps
rounds: 3                # benchmark rounds (each: plain, then live)

detection:
  min_rom: null
  smooth_s: null
  min_interval_s: null
  side: null

hydra:
  run:
    dir: outputs/live/${now:%Y-%m-%d_%H-%M-%S}_${exercise}
  job:
    chdir: false
