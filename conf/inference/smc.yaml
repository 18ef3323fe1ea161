# The particle filter (eetorch.inference.smc): the paper's engine over conf/space, conf/filter,
# conf/likelihood and conf/keypoints; `particles` is its number of particles.
name: smc
