# Parallel runs on one machine: Hydra's joblib launcher (pip install -e ".[sweep]").
#   python -m eetorch.run -m hydra/launcher=parallel space=ee,fp particles=25,100 seed=0,1,2
#   python -m eetorch.run -m hydra/launcher=parallel hydra.launcher.n_jobs=4 dataset.root=DIR
# Every run gets cores / n_jobs torch threads unless `threads` is set
# (eetorch.sweep.default_threads), so the workers share the cores without oversubscribing.
defaults:
  - joblib

n_jobs: -1              # parallel workers; -1 = one per core (each run then uses 1 thread)
prefer: processes       # loky worker processes: torch is not fork- or thread-safe enough
batch_size: 1           # hand out one run at a time (runs differ a lot in length)
pre_dispatch: n_jobs    # queue no more than the workers can start
