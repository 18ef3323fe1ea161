"""The temporal prior: the pose stays near the dynamics' prediction.

``r_d = (theta_d - theta^pred_d) / sigma_d``, one group per degree of freedom (L2): the
Gaussian transition density of a constant-velocity model, ``theta^pred = theta_{t-1} +
damping (theta_{t-1} - theta_{t-2})`` (:attr:`Frame.prediction`). ``sigma (D,)`` per DOF from
name prefixes (:func:`sigma_by_prefix`): the DOFs the evidence does not see (wrist, pronation,
the head's roll) stay where they were.
"""

from __future__ import annotations

from collections.abc import Mapping

import torch
from torch import Tensor

from eetorch.energy.base import Frame, Kinematics, LeastSquares, LeastSquaresTerm

__all__ = ["TemporalPrior", "sigma_by_prefix"]


def sigma_by_prefix(
    dof_names: list[str], sigma: Mapping[str, float], default: float, **kw
) -> Tensor:
    """``(D,)`` per-DOF noise: the value of the longest prefix of ``sigma`` matching each
    DOF's name, with or without its side (``{"root_t": 0.05, "root": 0.1, "elbow": 0.3,
    "elbow_pronation": 0.2}``), else ``default``."""
    keys = sorted(sigma, key=len, reverse=True)

    def value(name: str) -> float:
        core = name[2:] if name[:2] in ("l_", "r_") else name
        hit = next((k for k in keys if name.startswith(k) or core.startswith(k)), None)
        return float(default) if hit is None else float(sigma[hit])

    return torch.tensor([value(n) for n in dof_names], **kw)


class TemporalPrior(LeastSquaresTerm):
    """The temporal prior (see the module docstring).

    Args:
        sigma: ``(D,)`` per-DOF noise (radians, metres for the root translation).
        weight: factor on the term.
    """

    name = "prior"

    def __init__(self, sigma: Tensor, weight: float = 1.0) -> None:
        self.sigma, self.weight, self.robust = sigma, float(weight), "l2"

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        if frame.prediction is None:
            return None
        r = ((kin.theta - frame.prediction) / self.sigma)[..., None]  # (P, D, 1)
        J = None
        if jacobian:
            P, D = kin.theta.shape
            eye = torch.diag_embed(1.0 / self.sigma).to(kin.theta)  # (D, D)
            J = eye[None, :, None, :].expand(P, D, 1, D)
        c = torch.ones_like(self.sigma)
        return LeastSquares(r, J, c, "l2", self.weight)
