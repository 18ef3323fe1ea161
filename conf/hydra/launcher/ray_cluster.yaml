# A Ray cluster: Hydra's Ray launcher (pip install hydra-ray-launcher; not in the `sweep`
# extra: it pins cloudpickle 2.2.1, which the joblib launcher's joblib >= 1.5 refuses, so
# install it in its own environment). Start or join the cluster first (`ray start --head` on
# one machine, `ray start --address=HEAD:6379` on the others), then from a cluster node:
#   python -m eetorch.run -m hydra/launcher=ray_cluster hydra.sweep.dir=outputs/multirun/study1 \
#       dataset.root=/shared/data/converted space=ee,fp particles=25,100 seed=0,1,2
# Every node must see the code, the data and hydra.sweep.dir at the same paths (a shared
# file system). Each run uses ray.remote.num_cpus torch threads (eetorch.sweep.default_threads).
# Without a cluster, hydra/launcher=ray_cluster hydra.launcher.ray.init.address=null starts a
# local one (what was tried here).
defaults:
  - ray

ray:
  init:
    address: auto       # the running cluster; null = start a local Ray instance
  remote:
    num_cpus: 1         # CPUs Ray reserves per run = torch threads per run
    max_calls: 1        # a fresh worker process per run (frees its memory)
