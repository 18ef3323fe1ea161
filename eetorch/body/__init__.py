"""Upper-body kinematic model: skeleton description, URDF/pytorch-kinematics chain, fitting."""

from eetorch.body.fit import bone_lengths_from_joints, fit_subject
from eetorch.body.model import BodyModel, make_urdf
from eetorch.body.skeleton import (
    END_EFFECTORS,
    POINTS,
    STANDARD_JOINTS,
    BallJoint,
    BoneLengths,
    Limb,
    ball_joints,
    default_limbs,
)

__all__ = [
    "END_EFFECTORS",
    "POINTS",
    "STANDARD_JOINTS",
    "BallJoint",
    "BodyModel",
    "BoneLengths",
    "Limb",
    "ball_joints",
    "bone_lengths_from_joints",
    "default_limbs",
    "fit_subject",
    "make_urdf",
]
