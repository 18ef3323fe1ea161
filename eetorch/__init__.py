"""eetorch: 3-D monocular human motion tracking in end-effector space.

An implementation of Hauberg, Lapuyade, Engell-Norregaard, Erleben and Pedersen,
"Three Dimensional Monocular Human Motion Analysis in End-Effector Space"
(EMMCVPR 2009), on PyTorch.
"""

__version__ = "0.1.0"
