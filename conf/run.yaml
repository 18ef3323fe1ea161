# Main tracking job: python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]
# Every group maps onto a dataclass of the library; eetorch/pipeline.py builds them.
defaults:
  - space: ee
  - sequence: default
  - body: upper_body
  - likelihood: default
  - filter: default
  - ik: lm
  - keypoints: none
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
                         # (exit status 2); true raises it with the full traceback instead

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
    dir: outputs/runs/${now:%Y-%m-%d_%H-%M-%S}_${sequence.name}_${space.name}_p${particles}_s${seed}
  sweep:
    dir: outputs/multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_${space.name}_p${particles}_s${seed}
  job:
    chdir: false
  sweeper:
    params:
      # dataset.root's sequences, or sequence.path unchanged (eetorch.sweep.sweep_sequence_paths)
      sequence.path: ${eetorch.dataset:}
