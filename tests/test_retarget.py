"""BVH retargeting (eetorch.data.retarget): CMU clip, round trip through the body model."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from scipy.interpolate import interp1d
from system import SHARED_BVH

from eetorch.body import BodyModel, BoneLengths
from eetorch.data.bvh import bvh_standard_joints, parse_bvh
from eetorch.data.retarget import retarget_bvh, retarget_joints
from eetorch.synth.motions import make_motion

BVH = SHARED_BVH / "cmu_131_01.bvh"


@pytest.fixture(scope="module")
def cmu():
    """Two seconds of cmu_131_01 at 25 fps."""
    return retarget_bvh(BVH, fps=25.0, max_frames=50)


@pytest.mark.shared_data
def test_cmu_targets_are_the_resampled_clip(cmu):
    bvh = parse_bvh(BVH)
    raw = bvh_standard_joints(bvh)
    t_src = np.arange(raw.shape[0]) / bvh.fps
    ref = interp1d(t_src, raw, axis=0)(np.arange(50) / 25.0)  # scipy's linear interpolation
    assert cmu.joints.shape == (50, 10, 3)
    np.testing.assert_allclose(cmu.joints, ref, atol=1e-9)
    assert cmu.fps == 25.0 and cmu.source == BVH


@pytest.mark.shared_data
def test_cmu_residual_small_and_reported_correctly(cmu):
    body, theta, joints = cmu  # unpacks as (body, theta, joints)
    assert theta.shape == (50, body.dof)
    assert torch.all(theta >= body.lower) and torch.all(theta <= body.upper)
    # the reported residual is the model's distance to the targets, recomputed here
    model = body.points(theta)[:, body.standard_index].numpy()
    resid = 1000 * np.linalg.norm(model - joints, axis=-1)
    np.testing.assert_allclose(cmu.residual_mm, resid, atol=1e-6)
    np.testing.assert_allclose(cmu.fitted, model, atol=1e-9)
    assert cmu.mean_mm == pytest.approx(resid.mean())
    assert cmu.max_mm == pytest.approx(resid.max())
    assert cmu.per_frame_mm.shape == (50,)
    assert cmu.mean_mm < 20.0  # measured: about 1 mm on these frames
    assert cmu.residual_mm[0].max() < 1.0  # frame 0 is fitted exactly (bone lengths from it)
    # the subject's bone lengths are those of frame 0
    j0 = joints[0]
    assert body.bones.l_upper_arm == pytest.approx(np.linalg.norm(j0[4] - j0[6]))


@pytest.mark.shared_data
def test_cmu_motion_is_continuous(cmu):
    # Warm starts keep the trunk on one IK branch: root and spine angles change little per
    # frame. (The arms' axial rotations can switch branches where the humeral rotation is
    # ill-determined by joint positions: abduction near 90 degrees, elbow nearly straight.)
    names = cmu.body.dof_names
    trunk = [k for k, n in enumerate(names) if n.startswith(("root_", "spine_"))]
    step = (cmu.theta[1:, trunk] - cmu.theta[:-1, trunk]).abs().amax(0)
    assert float(step.max()) < 0.35
    # the model's joints move as the clip's do (to within the residual)
    d_fit = np.diff(cmu.fitted, axis=0)
    d_ref = np.diff(cmu.joints, axis=0)
    assert np.abs(d_fit - d_ref).max() < 2e-3 * cmu.max_mm


def test_round_trip_of_a_model_motion():
    bones = BoneLengths(spine=0.46, l_upper_arm=0.31, r_upper_arm=0.30, l_forearm=0.25)
    src = BodyModel(bones, dtype=torch.float64)
    theta = make_motion("reach_across", src, frames=30, yaw=30.0, position=(0.4, -0.2))
    joints = src.points(theta)[:, src.standard_index].numpy()
    r = retarget_joints(joints, fps=25.0)
    assert r.max_mm < 1.0
    assert r.body.bones.l_upper_arm == pytest.approx(0.31)
    # the retargeted model reproduces the source joints (independent recompute)
    again = r.body.points(r.theta)[:, r.body.standard_index].numpy()
    np.testing.assert_allclose(again, joints, atol=1e-3)


@pytest.mark.shared_data
def test_bad_inputs():
    with pytest.raises(ValueError, match=r"\(T, 10, 3\)"):
        retarget_joints(np.zeros((5, 9, 3)), 25.0)
    j = np.random.default_rng(0).normal(size=(3, 10, 3))
    j[1, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        retarget_joints(j, 25.0)
    with pytest.raises(ValueError, match="max_frames"):
        retarget_bvh(BVH, max_frames=0)


@pytest.mark.shared_data
def test_retarget_a_daz_clip_in_metres():
    """The Daz clips are in centimetres: the retarget takes the file's own unit by default."""
    from eetorch.data.retarget import retarget_bvh
    from eetorch.synth.mocap_suite import find_bvh_dir

    r = retarget_bvh(find_bvh_dir() / "cmu_14_04.bvh", max_frames=2)
    assert 1.3 < r.joints[0, 3, 2] < 2.0  # head height, metres
    assert r.max_mm < 60.0
