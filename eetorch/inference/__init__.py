"""Inference engines over the energy's terms: the particle filter of the paper
(:mod:`eetorch.inference.smc`, built on the generic :mod:`eetorch.filter`)."""
