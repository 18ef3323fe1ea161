# Main tracking job: python -m eetorch.run space=ee particles=25 [sequence.path=DIR] [seed=S]
# Every group maps onto a dataclass of the library; eetorch/pipeline.py builds them.
defaults:
  - space: ee
  - sequence: default
  - body: upper_body
  - likelihood: default
  - filter: default
  - ik: lm
  - _self_

particles: 25
seed: 0
device: cpu
dtype: float32
threads: null            # torch intra-op threads; null = torch's default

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
