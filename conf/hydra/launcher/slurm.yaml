# A Slurm cluster: Hydra's submitit launcher (pip install -e ".[sweep]"), one job per run,
# submitted as a job array from the login node; the command blocks until the array is done
# (run it under tmux/screen, or re-run it later: finished runs are skipped, see `resume`).
#   python -m eetorch.run -m hydra/launcher=slurm hydra.launcher.partition=cpu \
#       hydra.sweep.dir=outputs/multirun/study1 dataset.root=/data/converted space=ee,fp seed=0,1,2
# Each run uses cpus_per_task torch threads (SLURM_CPUS_PER_TASK). Any sbatch option not
# listed here goes into additional_parameters, e.g. hydra.launcher.additional_parameters.reservation=R.
defaults:
  - submitit_slurm

partition: null         # sbatch --partition; null = the cluster's default
cpus_per_task: 2        # torch threads per run (tracking scales little beyond 2-4)
mem_gb: 8
timeout_min: 240        # per run; fp with 5000 particles on 200 frames needs the most
array_parallelism: 64   # runs of the array running at once
nodes: 1
tasks_per_node: 1
gpus_per_node: null     # e.g. 1 with device=cuda
name: eetorch
submitit_folder: ${hydra.sweep.dir}/.submitit/%j
additional_parameters: {}
setup: []               # shell lines before each run, e.g. ["source ~/eetorch/.venv/bin/activate"]
