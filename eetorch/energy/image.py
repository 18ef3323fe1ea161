"""The paper's image likelihood as a term (Sec. 4, eq. (12)-(21)).

``log l(theta) = -E_image(theta) / temperature``: per limb, the earth mover's distances of the
aperture-weighted saturation and gradient-orientation histograms to the first frame's model
histograms, plus the background-subtraction term (:func:`eetorch.likelihood.energy_terms`).
By default not a least-squares term: the fit uses it to choose between its hypotheses, the
particle filter to weigh its particles. With ``solve=True`` it is a least-squares term inside
the fit's solve, in its smooth form (the soft background silhouette,
:func:`eetorch.likelihood.energy_terms` ``soft=True``): one residual per pose,
``r = sqrt(2 E_image / temperature)``, so that ``w r^2 = -2 w log l``, with the Jacobian
``(dE / dtheta) / (temperature r)`` by autograd through the projection, the apertures, the soft
histograms and the earth mover's distances. The appearance is learnt in frame 0 at the known
pose (:meth:`ImageLikelihood.learn`).
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics, LeastSquares
from eetorch.features import compute_features
from eetorch.likelihood import AppearanceModel, LikelihoodConfig, energy_terms, train_appearance

__all__ = ["ImageLikelihood"]


class ImageLikelihood:
    """The image term (see the module docstring).

    Args:
        body, camera: the subject's model and the camera.
        config: likelihood settings (``conf/likelihood``).
        background: ``(3, H, W)`` float image of the empty scene, or ``None``.
        weight: factor on the log-likelihood.
        solve: a least-squares term inside the fit's solve (see the module docstring).
    """

    name = "image"

    def __init__(
        self,
        body: BodyModel,
        camera: Camera,
        config: LikelihoodConfig,
        background: Tensor | None,
        weight: float = 1.0,
        solve: bool = False,
    ) -> None:
        self.least_squares = bool(solve)
        self.body, self.camera, self.config = body, camera, config
        self.background, self.weight = background, float(weight)
        self.appearance: AppearanceModel | None = None
        self._li = body.limb_index()
        self._width = body.limb_widths()

    def features(self, frame: np.ndarray):
        """The frame's image features (computed once per frame, shared by all poses)."""
        from eetorch.features import image_to_tensor

        c = self.config
        img = image_to_tensor(frame, self.body.dtype, self.body.device)
        return compute_features(img, self.background, c.bg_threshold, c.bg_scale, c.gradient)

    def learn(self, frame0: np.ndarray, theta0: Tensor) -> None:
        """Learn the limbs' appearance in frame 0 at the pose ``theta0 (1, D)``."""
        f0 = self.features(frame0)
        pts = self.body.points(theta0)
        seg = self.camera.project(pts[:, self._li])
        self.appearance = train_appearance(f0, seg, self._width, self.config)

    def _energy(self, theta: Tensor, features, soft: bool) -> Tensor:
        """``E_image`` ``(P,)`` of poses ``theta (P, D)``."""
        seg = self.camera.project(self.body.points(theta)[:, self._li])
        return energy_terms(features, seg, self._width, self.appearance, soft=soft).total

    def log_density(self, kin: Kinematics, frame: Frame) -> Tensor:
        if frame.image is None or self.appearance is None or self.weight == 0:
            return kin.X.new_zeros(kin.P)
        e = self._energy(kin.theta, frame.image, soft=self.least_squares)
        return -self.weight * e / self.appearance.temperature

    def residuals(self, kin: Kinematics, frame: Frame, jacobian: bool) -> LeastSquares | None:
        """``r = sqrt(2 E / temperature)`` ``(P, 1, 1)`` and its Jacobian ``(P, 1, 1, D)``
        (``solve=True``; see the module docstring)."""
        if frame.image is None or self.appearance is None or self.weight == 0:
            return None
        T = float(self.appearance.temperature)
        if not jacobian:
            e = self._energy(kin.theta, frame.image, soft=True)
            r = (2.0 * e.clamp_min(0.0) / T).sqrt()
            return LeastSquares(r[:, None, None], None, r.new_ones(1), "l2", self.weight)
        with torch.enable_grad():
            th = kin.theta.detach().requires_grad_(True)
            e = self._energy(th, frame.image, soft=True)
            (g,) = torch.autograd.grad(e.sum(), th)  # each pose's energy is its own: (P, D)
        e = e.detach().clamp_min(0.0)
        r = (2.0 * e / T).sqrt()
        J = g / (T * r.clamp_min(1e-9))[:, None]
        return LeastSquares(r[:, None, None], J[:, None, None, :], r.new_ones(1), "l2", self.weight)
