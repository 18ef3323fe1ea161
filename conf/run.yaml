# Main tracking job: python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]
# Every group maps onto a dataclass of the library; eetorch/session/pipeline.py builds them.
defaults:
  - space: ee
  - sequence: default
  - body: upper_body
  - likelihood: default
  - filter: default
  - ik: lm
  - keypoints: mediapipe   # keypoints=none: the paper's training-free likelihood alone
  - inference: fit         # fit: the online fit (conf/energy); smc: the particle filter (conf/space,
                           # conf/filter), the paper's engine (+experiment=ee25 / fp100 / fp5000)
  - energy: default        # the terms the online fit minimises
  - smoother: none         # sequence: the session smoother on top (poses_online.npz: the causal result)
  - _self_

particles: 25
seed: 0
device: cpu
dtype: float32
threads: null            # torch intra-op threads; null = the run's share of the cores:
                         # cores / joblib n_jobs, submitit cpus_per_task, Ray num_cpus, or
                         # torch's default under the basic launcher (eetorch.sweep.default_threads)
resume: true             # skip the run if its directory holds complete results of the same
                         # config (metrics.json config_hash); resume=false always re-runs
verbose: false           # bad input (a sequence, a setting) is one line `eetorch: error: ...`
                         # (exit status 2); true prints its full traceback instead

# A user's own recording (docs/video.md): python -m eetorch.run video=clip.mp4 [camera.file=calib.yml]
# No plate, calibration, start pose or sequence.json: the camera is assumed (camera.*), the
# subject's bone lengths come from subject.height, and the start pose is found in frame 0 (init).
video: null              # a video file OpenCV reads, or a folder of frames (sorted by name);
                         # null = track sequence.path
video_fps: null          # frames per second: null = the video's own (25 for a frame folder)
camera:                  # used with video= only. A calibration file goes in camera.file;
                         # camera=FILE is short for it (replaces this group: default height, pitch)
  file: null             # calibration file for K and distortion (OpenCV YAML/XML/JSON,
                         # Pose2Sim/anipose TOML; eetorch.data.calibration); its extrinsics are
                         # not used. null = K from hfov_deg, principal point at the centre
  name: null             # the camera to use in a file holding several
  hfov_deg: 60           # horizontal field of view (degrees) without a file; a typical webcam
  height: 1.2            # optical centre above the floor (m), e.g. a camera on a table/tripod
  pitch_deg: null        # tilt of the optical axis (degrees, + up, no roll); null = found by
                         # the initialisation (the subject stands upright on the floor)
subject:
  height: 1.70           # body height (m) -> bone lengths (Winter's proportions,
                         # eetorch.body.anthropometry); default about the adult mean
init: auto               # start: keypoints (MediaPipe Pose on frame 0, any posture; the most reliable
                         # on the benchmark, docs/video.md) | neutral (standing, arms at the sides) |
                         # tpose (arms out sideways) -- the postures found by a silhouette search --
                         # | auto: keypoints where MediaPipe is installed, else neutral
init_search:             # the initialisation (eetorch.session.init.InitConfig)
  yaw_range_deg: 90      # yaw searched within +- this of facing the camera (a silhouette does
                         # not tell front from back)
  pitch_range_deg: [-30, 15]   # camera pitch searched when camera.pitch_deg is null
  max_distance: 12.0     # farthest subject distance searched (m)
  levels: 8              # refinements of the coarse grid (each halves the step)
  legs: true             # the silhouette has legs (false when a desk or the frame hides them)
  min_height_px: 40      # refuse to track a person shorter than this in frame 0 (pixels)
  max_error: 0.15        # refuse when the reprojection error exceeds this fraction of the
                         # person's image height
  min_iou: 0.3           # refuse when the fitted silhouette overlaps the foreground less
  proportion_frames: 1   # keypoint start: > 1 takes the body's proportions (torso, shoulders, arms)
                         # from MediaPipe's 3-D over this many first frames (size: subject.height)
  pitch_frames: 100      # keypoint start without camera.pitch_deg: the pitch makes the trunk upright
                         # in the median over this many first frames (1: frame 0 alone; dev: trunk
                         # inclination 5.4 -> 4.1 deg, angles 14.0 -> 13.7). Live: frame 0 alone
  pitch_from: trunk      # what that pitch is read from: trunk (made upright) | floor (a standing
                         # person's heels on the floor, eyes at eye height: needs the true
                         # camera.height and camera.file; with them the mocap dev start's pitch is
                         # 1.2 deg off from one frame, the trunk's 7.1; with the 1.2 m guess 6.7;
                         # the trunk inclination read is no better, 4.0 against 4.1 deg: docs/video.md)
  facing: any            # keypoint start: any (as MediaPipe reads it; a walker may start with their
                         # back to the camera) | camera (a start MediaPipe reads as the subject's
                         # back is turned to face the camera, left and right exchanged: the
                         # exercise commands, whose patient watches the screen)
  distance_frames: 1     # keypoint start: its distance is the median over this many first frames of each
                         # frame's placed pelvis depth (1: frame 0's alone; MediaPipe's first frame
                         # of a video is its least settled). Live: frame 0 alone
  shoulder_width: null   # keypoint start: the shoulder joints apart, a fraction of subject.height
                         # (null: Winter's 0.259, the breadth across the acromia, wider than the
                         # joint centres MediaPipe reports; eetorch.body.anthropometry)

# Data-set sweeps: python -m eetorch.run -m dataset.root=DIR space=ee,fp seed=0,1,2 runs
# every sequence directory (one with a sequence.json) under DIR, via hydra.sweeper.params.
dataset:
  root: null             # the data-set directory; null = no data-set sweep
  include: ["*"]         # globs on paths relative to root, e.g. ["*_320x240"]; their order
                         # is the sweep's order
  exclude: []            # globs to leave out
  where: null            # tag filter, e.g. dataset.where={split:dev} (tags: suite.json, synth.json,
                         # sequence.json "tags"; eetorch.sweep.sequence_tags)

outputs:
  video: true            # overlay.mp4: estimate (and ground truth) drawn on the frames
  plots: true            # error.png, trajectories.png
  progress: true         # tqdm bar with frames per second

hydra:
  run:
    dir: outputs/runs/${now:%Y-%m-%d_%H-%M-%S}_${eetorch.input_name:${video},${sequence.name}}_${inference.name}_${space.name}_p${particles}_s${seed}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${inference.name}_${space.name}_p${particles}_s${seed}
  job:
    chdir: false
  sweeper:
    params:
      # dataset.root's sequences, or sequence.path unchanged (eetorch.sweep.sweep_sequence_paths)
      sequence.path: ${eetorch.dataset:}
