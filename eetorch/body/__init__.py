"""Upper-body kinematic model: skeleton description, URDF/pytorch-kinematics chain, fitting."""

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
from eetorch.body.subject import bone_lengths_from_joints, fit_subject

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
