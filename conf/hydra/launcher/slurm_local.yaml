# The Slurm launcher's local twin (submitit's LocalExecutor): each run is a separate local
# process started the way Slurm starts it, handy to try a Slurm sweep before submitting it.
# All runs start at once, so keep sweeps small.
#   python -m eetorch.run -m hydra/launcher=slurm_local particles=25,100
defaults:
  - submitit_local

cpus_per_task: 1        # torch threads per run
mem_gb: 4
timeout_min: 60
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
name: eetorch
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
