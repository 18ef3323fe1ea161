"""State spaces of the tracker: full pose (all joint angles) and end-effector space.

Both expose the same small interface, used by :class:`eetorch.inference.smc.PoseModel`:
``initial_state(theta0, P)``, ``propagate(state, generator)`` and
``estimate(state, weights)``; each state dict carries ``"theta"`` ``(P, D)``, the pose
that the likelihood measures.
"""

from eetorch.spaces.end_effector import EndEffectorSpace, ee_state_from_points
from eetorch.spaces.full_pose import FullPoseSpace, reflect

SPACES = {"fp": FullPoseSpace, "ee": EndEffectorSpace}

__all__ = ["SPACES", "EndEffectorSpace", "FullPoseSpace", "ee_state_from_points", "reflect"]
