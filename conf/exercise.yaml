# Exercise analysis: python -m eetorch.exercise sequence.path=DIR exercise=shoulder_abduction [prescription=FILE]
#                or: python -m eetorch.exercise run=DIR exercise=...   (analyse an existing run, no tracking)
# Every tracking setting of conf/run.yaml applies (space, particles, sequence, ...); the run's
# own outputs go into <output dir>/tracking/. See docs/exercise.md.
defaults:
  - run
  - per_exercise: default        # one exercise's own tracking settings (conf/per_exercise)
  - override /smoother: sequence   # statistics after the session: the whole session smoothed
  - _self_

exercise: shoulder_abduction   # a name of eetorch.catalogue.CATALOGUE
prescription: null             # path to a prescription YAML (conf/exercise_prescriptions/ has examples)
run: null                      # an existing tracking run directory: analyse its poses.npz/angles.npz
patient: null                  # the session enters this patient's record (null: the prescription's patient, else none)
records: null                  # the record (SQLite): null = $EETORCH_RECORDS, else the user's data directory (docs/record.md)
history_dir: null              # retired (the record replaced the JSON Lines histories): set, it is refused with a pointer
date: null                     # the session's date and time (ISO 8601; null = now)
fps: null                      # frame rate when a run's sequence cannot be found (else the sequence's)
truth: true                    # also analyse the sequence's ground truth, when it has one, and compare
init_search:
  facing: camera         # the patient faces the screen: a start MediaPipe reads as their back is
                         # turned to face the camera, said in the log (conf/run.yaml)
  distance_frames: 10    # the start's distance the median over the first 0.4 s, not MediaPipe's
                         # unsettled frame 0 alone (conf/run.yaml); dev videos: ROM within tolerance
                         # 64 -> 67 of 138, off by >1 4 -> 3, median peak 8.7 -> 7.7 deg, MAE 13.47 ->
                         # 13.69; 100 frames (4 s) takes in the squat itself (docs/exercise.md)
keypoints:
  root_hold_depth: true        # the root's depth latches on its own (conf/keypoints/mediapipe.yaml):
  root_depth_threshold: 1.0    # a squat's or a bow's foreshortened trunk no longer runs the body
                               # away from the camera on MediaPipe's depth; a patient who walks 1 m
                               # towards it is followed. Captured dev squats' pelvis fall MAE 8.3 ->
                               # 3.3 cm (sequences), 21.0 -> 12.8 (videos); no other session's count
                               # or range moved by more than 0.4 deg (docs/exercise.md); off in eetorch.run

detection:                     # override the catalogue's detection settings (null = catalogue)
  min_rom: null                # degrees a repetition must rise and fall (hysteresis)
  smooth_s: null               # Savitzky-Golay window, seconds
  min_interval_s: null         # shortest time between two peaks of one side
  side: null                   # counted side of one-sided exercises (l | r)

report:
  stills: 4                    # overlay stills in report.html
  all_angles: true             # small multiples of every clinical angle

outputs:
  video: false                 # the tracking run's overlay.mp4 (slow); the report has stills
  plots: false
  progress: true

hydra:
  run:
    dir: outputs/exercise/${now:%Y-%m-%d_%H-%M-%S}_${exercise}
  sweep:
    dir: outputs/exercise/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${exercise}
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
