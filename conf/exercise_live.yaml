# Live feedback: python -m eetorch.live source=0|clip.mp4 [exercise=shoulder_abduction]
# Without a sequence directory the camera comes from camera.* (camera.hfov_deg, camera.height or
# camera.file=calib.yml), the subject from subject.height and the start pose from the first frame
# (init=auto: MediaPipe Pose), as for python -m eetorch.run video=; all of it is logged as assumed.
# sequence.path=DIR instead: the sequence's calibrated camera, known start pose and plate (its own
# frames without source=, or source's frames resized to its pixels). Every tracking key of
# conf/run.yaml applies (space=, particles=, keypoints=, +experiment=ee25 for the paper's filter).
defaults:
  - run
  - per_exercise: default        # one exercise's own tracking settings (conf/per_exercise)
  - override /smoother: sequence   # the report at the end: the whole session smoothed
  - _self_

engine: ${inference.name}  # the tracking engine (eetorch.session.stream.ENGINES): fit, the online fit (the
                         # default, conf/inference/fit.yaml), or smc, the particle filter
                         # (+experiment=ee25: the paper's)
source: null             # a camera index (0) or a video file / frame folder; null: sequence.path's
                         # own frames (one of the two must be given)
exercise: shoulder_abduction
prescription: null       # a prescription file (conf/exercise_prescriptions/); null: the catalogue's
patient: null            # the patient: the session enters their record (no patient, no record)
records: null            # the record (SQLite): null = $EETORCH_RECORDS, else the user's data
                         # directory (python -m eetorch.clinic; docs/record.md)
date: null               # the session's date and time (ISO 8601; null: now)
threads: 1               # torch threads of the tracker (the detector runs beside it)
init_search:
  facing: camera         # the patient faces the screen: a start MediaPipe reads as their back is
                         # turned to face the camera, said in the log (conf/run.yaml)
keypoints:
  root_hold_depth: true        # the root's depth latches on its own (conf/keypoints/mediapipe.yaml):
  root_depth_threshold: 1.0    # a squat's or a bow's foreshortened trunk no longer runs the body
                               # away from the camera on MediaPipe's depth; a patient who walks 1 m
                               # towards it is followed. Captured dev squats' pelvis fall MAE 8.3 ->
                               # 3.3 cm (sequences), 21.0 -> 12.8 (videos); no other session's count
                               # or range moved by more than 0.4 deg (docs/exercise.md); off in eetorch.run
max_frames: null         # stop after this many frames (null: the whole source, or until quit)
display:
  window: auto           # auto: a window when OpenCV has a GUI and a display exists; display=false
  mirror: false          # show the image mirrored (the numbers stay the subject's own left/right)
record: auto             # auto: record live.mp4 (what the window would show) when not displaying
stream:
  worker: thread         # where MediaPipe runs: thread | process | inline (no overlap);
                         # experiments/bench_live.py measures them
  pipelined: true        # detect frame t+1 while frame t is tracked
  ahead: 2               # a file's frames kept submitted to the thread worker (1: only the next;
                         # 2: it starts frame t+2 as soon as t+1 is done, not after the loop has
                         # decoded it); the same poses
start:                   # without sequence.path: the start pose is found in the first frame with a
                         # person (init=auto: MediaPipe Pose); until then the next frames are tried
  frames: 50             # a video: refuse when none of its first this many frames gives a start
  wait_s: 10             # a camera: ... none for this many seconds
reliability:
  min_confidence: 0.5    # a joint the detector sees below this counts as lost (an arm lost)
  max_unsure_fraction: 0.1   # a repetition with more unsure frames than this is marked unsure
report:
  stills: 4              # overlay stills in report.html (a video source; none from a camera)
  all_angles: true

detection:               # overrides of the exercise's counter (eetorch.catalogue)
  min_rom: null
  smooth_s: null
  min_interval_s: null
  side: null

hydra:
  run:
    dir: outputs/live/${now:%Y-%m-%d_%H-%M-%S}_${exercise}
  job:
    chdir: false

energy:
  mirror_depth: true           # the patient faces the camera (init_search.facing), so MediaPipe's
                               # left/right swaps are its front/back confusions: their 3-D read
                               # reflected in depth too (conf/energy/default.yaml); off in eetorch.run
                               # (mocap dev angles 10.73 -> 11.24 deg); docs/exercise.md
  reprojection:
    gate_mode: person          # the gate on the detected torso, not on each joint, so that a fast
                               # arm's own detections count (conf/energy/default.yaml); the captured
                               # dev exercises: ROM within tolerance 54 -> 60 of 126 from the
                               # sequences (MAE 15.2 -> 13.9 deg), 53 -> 54 from the videos (16.4 ->
                               # 15.6), counts the same; off in eetorch.run (mocap dev +0.33 deg)
  head:
    weight: 1.0                # the head's turn from the detector's face points (neck rotation,
                               # the head-turn exercise); off in eetorch.run (conf/energy/default.yaml)
  pelvis:
    weight: 0.0                # the hip line's heading, on in eetorch.run: the exercise renders'
                               # trunk rotation is read worse with it (range-of-motion error 20.7 ->
                               # 23.5 deg, counts the same) and it costs the live loop 2 ms a frame
  prior:
    sigma:
      shoulder: 0.15           # rad a frame (eetorch.run: 0.11, tuned on the mocap benchmark): an
                               # exercise's arm moves faster; the captured dev exercises: counts
                               # exact 18 -> 19 of 22 from the sequences, ROM within tolerance 61 ->
                               # 71 of 126 (MAE 13.6 -> 11.9 deg; jumping jacks 12.6 -> 8.7), from
                               # the videos 54 -> 61 (14.8 -> 14.0); 0.2: 63 of 126, 12.8
      root_pitch: 0.08         # rad a frame (eetorch.run: the root's 0.03): the pelvis's forward pitch,
                               # the hips' flexion of the upper-body model, so that a bend made at the
                               # hips is not curled into the spine (at its 80 deg limit, the chord
                               # short): the captured dev toe touches' ROM MAE 10.2 -> 3.5 deg, all dev
                               # counts 19 of 22 (the same), ROM within tolerance 71 -> 76 of 126, MAE
                               # 11.9 -> 11.5 (docs/notebook/trunk.md; the whole root at 0.08: trunk
                               # rotation 4.2 -> 7.0)
ik:
  max_iter: 2                  # live, the paper's filter (+experiment=ee25; the fit does not use
                               # conf/ik): two IK iterations instead of eetorch.run's five (dev, 3
                               # seeds: MPJPE 281 vs 290 mm, angles 29.1 vs 29.8 deg; 14.7 -> 11.1 ms
                               # a frame; docs/exercise.md); eetorch.run ik.max_iter=2 gives them offline
inference:
  solver:
    iterations: 2              # live: two solver iterations instead of eetorch.run's three (dev:
                               # online 139.4 vs 138.5 mm, angles 11.9 vs 11.8 deg; the live loop
                               # 0.92-0.87x -> 0.96-0.98x MediaPipe's frame rate, latency
                               # 1.9-2.1x -> 1.7x; docs/exercise.md); eetorch.run
                               # inference.solver.iterations=2 gives the live poses offline
