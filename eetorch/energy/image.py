"""The paper's image likelihood as a term (Sec. 4, eq. (12)-(21)).

``log l(theta) = -E_image(theta) / temperature``: per limb, the earth mover's distances of the
aperture-weighted saturation and gradient-orientation histograms to the first frame's model
histograms, plus the background-subtraction term (:func:`eetorch.likelihood.energy_terms`).
Not a least-squares term: the fit uses it to choose between its hypotheses, the particle
filter to weigh its particles. The appearance is learnt in frame 0 at the known pose
(:meth:`ImageLikelihood.learn`).
"""

from __future__ import annotations

import numpy as np
from torch import Tensor

from eetorch.body.model import BodyModel
from eetorch.camera import Camera
from eetorch.energy.base import Frame, Kinematics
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
    """

    name = "image"
    least_squares = False

    def __init__(
        self,
        body: BodyModel,
        camera: Camera,
        config: LikelihoodConfig,
        background: Tensor | None,
        weight: float = 1.0,
    ) -> None:
        self.body, self.camera, self.config = body, camera, config
        self.background, self.weight = background, float(weight)
        self.appearance: AppearanceModel | None = None
        self._li = body.limb_index()
        self._width = body.limb_widths()

    def features(self, frame: np.ndarray):
        """The frame's image features (computed once per frame, shared by all poses)."""
        from eetorch.inference.smc import image_to_tensor

        c = self.config
        img = image_to_tensor(frame, self.body.dtype, self.body.device)
        return compute_features(img, self.background, c.bg_threshold, c.bg_scale, c.gradient)

    def learn(self, frame0: np.ndarray, theta0: Tensor) -> None:
        """Learn the limbs' appearance in frame 0 at the pose ``theta0 (1, D)``."""
        f0 = self.features(frame0)
        pts = self.body.points(theta0)
        seg = self.camera.project(pts[:, self._li])
        self.appearance = train_appearance(f0, seg, self._width, self.config)

    def log_density(self, kin: Kinematics, frame: Frame) -> Tensor:
        if frame.image is None or self.appearance is None or self.weight == 0:
            return kin.X.new_zeros(kin.P)
        pts = self.body.points(kin.theta)
        seg = self.camera.project(pts[:, self._li])
        e = energy_terms(frame.image, seg, self._width, self.appearance).total
        return -self.weight * e / self.appearance.temperature
