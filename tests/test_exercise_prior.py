"""The exercise commands' temporal prior: the root's pitch (the hips' flexion of the upper-body
model) freer than in ``eetorch.run``, so that a forward bend made at the hips (toe touches) is
not curled into the spine."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from eetorch.angles import clinical_angles
from eetorch.body import BodyModel
from eetorch.energy.base import Frame
from eetorch.energy.bones import BoneDirections, bone_lengths
from eetorch.energy.keypoints import FrameKeypoints
from eetorch.energy.prior import TemporalPrior, sigma_by_prefix
from eetorch.inference.solver import SolverConfig, solve

CONF = str(Path(__file__).resolve().parents[1] / "conf")
DT = torch.float64


@pytest.fixture(scope="module")
def body():
    return BodyModel(dtype=DT)


def _prior_sigma(name: str, dof_names: list[str]) -> dict[str, float]:
    with initialize_config_dir(config_dir=CONF, version_base="1.3"):
        p = compose(name).energy.prior
    s = sigma_by_prefix(dof_names, dict(p.sigma), p.default, dtype=DT)
    return dict(zip(dof_names, s.tolist()))


def test_only_the_exercise_commands_free_the_root_pitch(body):
    """``eetorch.run``'s prior is the one before (the pitch under the root's noise, as the roll);
    ``eetorch.exercise`` and ``eetorch.live`` differ from it only in the root's pitch (and the
    shoulders' noise, 0.15), the pitch freer than the roll."""
    names = body.dof_names
    run = _prior_sigma("run", names)
    assert run["root_pitch"] == run["root_roll"] == 0.03
    for name in ("exercise", "exercise_live"):
        ex = _prior_sigma(name, names)
        changed = {n for n in names if ex[n] != run[n]}
        assert changed == {"root_pitch", "l_shoulder_flexion", "l_shoulder_abduction",
                           "l_shoulder_rotation", "r_shoulder_flexion", "r_shoulder_abduction",
                           "r_shoulder_rotation"}, name  # fmt: skip
        assert ex["root_pitch"] > 2 * ex["root_roll"] and ex["root_roll"] == run["root_roll"]


def _track_bend(
    body, sigma_pitch: float, true_final, frames: int = 12, hold: int = 12
) -> np.ndarray:
    """The online fit's per-frame loop on the detector's 3-D bone directions alone: the
    constant-velocity prediction (velocity 0.5), three solver iterations, a bend from upright
    to ``true_final (1, D)`` over ``frames``, then held for ``hold`` frames (the bottom of a toe
    touch); returns the poses ``(frames + hold + 1, D)``."""
    X0 = body.points(body.zero_pose(1))[0, body.standard_index]
    bones = BoneDirections(bone_lengths(X0), sigma=0.08, robust="huber")
    names = body.dof_names
    sig = sigma_by_prefix(names, {"root_t": 0.03, "root_yaw": 0.05, "root": 0.03,
                                  "root_pitch": sigma_pitch, "spine": 0.03}, 0.1, dtype=DT)  # fmt: skip
    prior = TemporalPrior(sig)
    zero = body.zero_pose(1)
    poses = [zero, zero]
    for t in range(1, frames + hold + 1):
        target = zero + (true_final - zero) * min(t / frames, 1.0)
        W = body.points(target)[0, body.standard_index]
        fk = FrameKeypoints(torch.zeros(10, 2, dtype=DT), torch.ones(10, dtype=DT), world=W - W[0])
        pred = body.clamp(poses[-1] + 0.5 * (poses[-1] - poses[-2]))
        res = solve([bones, prior], body, pred, Frame(t=t, keypoints=fk, prediction=pred),
                    SolverConfig(iterations=3))  # fmt: skip
        poses.append(res.theta.detach())
    return torch.cat(poses[1:]).numpy()


def test_a_bend_at_the_hips_is_read_deeper_with_the_pitch_freer(body):
    """A toe touch's bend, mostly at the hips (root pitch 55 deg) with a little spine flexion
    (4 deg a segment): with the pitch's noise as the spine's, the fit curls the bend into the
    spine and the trunk's forward inclination (the pelvis-thorax chord) reads short; with the
    exercise commands' freer pitch it reads within a few degrees."""
    names = body.dof_names
    true = body.zero_pose(1)
    true[0, names.index("root_pitch")] = np.radians(55.0)
    for n in names:
        if n.startswith("spine_") and n.endswith("_flexion"):
            true[0, names.index(n)] = np.radians(4.0)
    idx = body.standard_index
    want = clinical_angles(body.points(true)[:, idx].numpy())["trunk_flexion"][0]
    read, pitch, spine_1 = {}, {}, {}
    for s in (0.03, 0.08):
        th = _track_bend(body, s, true)
        J = body.points(torch.as_tensor(th[-1:]))[:, idx].numpy()
        read[s] = clinical_angles(J)["trunk_flexion"][0]
        pitch[s] = np.degrees(th[-1, names.index("root_pitch")])
        spine_1[s] = np.degrees(th[-1, names.index("spine_1_flexion")])
    limit = np.degrees(float(body.upper[names.index("spine_1_flexion")]))
    assert want > 60.0
    assert spine_1[0.03] > limit - 0.5 and spine_1[0.08] < limit - 5.0  # curled at its limit
    assert pitch[0.08] > pitch[0.03] + 10.0
    assert abs(read[0.08] - want) < abs(read[0.03] - want) - 3.0
    assert abs(read[0.08] - want) < 5.0
