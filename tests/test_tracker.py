"""The tracker end to end on a short synthetic sequence, in both spaces."""

import numpy as np
import pytest
import torch

from eetorch.body.fit import fit_subject
from eetorch.camera import Camera
from eetorch.data import load_sequence
from eetorch.ik import IKConfig
from eetorch.likelihood import LikelihoodConfig
from eetorch.metrics import mpjpe_2d_per_frame, mpjpe_per_frame
from eetorch.spaces import EndEffectorSpace, FullPoseSpace
from eetorch.tracker import FilterConfig, limb_segments, track


def _run(seq, space_name, P, seed=0, frames=None, lik=None):
    body, theta0, _ = fit_subject(seq.initial_joints)
    space = (
        EndEffectorSpace(body, ik=IKConfig(max_iter=5, tol=1e-3))
        if space_name == "ee"
        else FullPoseSpace(body)
    )
    cam = seq.camera.to(dtype=torch.float32)
    T = frames or seq.num_frames
    return track(
        iter(seq.frames),
        T,
        space,
        body,
        cam,
        theta0,
        seq.background,
        lik or LikelihoodConfig(alpha_B=10.0),
        P,
        FilterConfig(),
        seed=seed,
    )


@pytest.mark.slow
@pytest.mark.parametrize("space,P", [("ee", 25), ("fp", 200)])
def test_tracks_short_sequence(short_sequence, space, P):
    """Bounds from measured runs (3 seeds): 2-D 2.3-3.1 px mean, 3-D 79-114 mm mean.

    Standing still at the initial pose would end 25 px / 270 mm off: the arms rise by
    ~60 cm over these frames. The 3-D error is dominated by the wrists' depth, which a
    single camera barely observes.
    """
    seq = load_sequence(short_sequence)
    res = _run(seq, space, P)
    assert res.error is None and np.isfinite(res.theta).all()
    err3 = mpjpe_per_frame(res.joints, seq.gt_joints) * 1e3
    err2 = mpjpe_2d_per_frame(res.joints, seq.gt_joints, seq.camera)
    still = np.repeat(seq.gt_joints[:1], len(err2), 0)
    still2 = mpjpe_2d_per_frame(still, seq.gt_joints, seq.camera)
    assert still2[-1] > 20.0
    assert err2[1:].mean() < 6.0 and err2[-1] < 0.5 * still2[-1]
    assert err3[1:].mean() < 150.0


def test_same_seed_same_poses(short_sequence):
    seq = load_sequence(short_sequence)
    a = _run(seq, "ee", 10, seed=3, frames=6)
    b = _run(seq, "ee", 10, seed=3, frames=6)
    c = _run(seq, "ee", 10, seed=4, frames=6)
    np.testing.assert_array_equal(a.joints, b.joints)
    assert not np.array_equal(a.joints, c.joints)


def test_weights_never_nan_with_vanishing_likelihoods(short_sequence):
    """A temperature of 1e-7 makes every log-likelihood around -1e6: the filter still runs."""
    seq = load_sequence(short_sequence)
    res = _run(seq, "fp", 16, frames=5, lik=LikelihoodConfig(alpha_B=10.0, temperature=1e-7))
    assert res.error is None
    assert np.isfinite(res.joints).all() and np.isfinite(res.ess[1:]).all()


def test_limb_segments_equal_per_particle_projection():
    from eetorch.body import BodyModel

    body = BodyModel(dtype=torch.float64)
    cam = Camera.from_arrays(
        [[300, 0, 160], [0, 300, 120], [0, 0, 1]],
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]],
        [0, 1.2, 3.0],
        dtype=torch.float64,
    )
    th = body.zero_pose(4) + 0.1 * torch.randn(4, body.dof, dtype=torch.float64)
    th[:, body.dof_index(["root_tz"])] = 1.0
    seg = limb_segments(body, cam, th)
    for p in range(4):
        pts = body.points(th[p : p + 1])[0]
        for n, limb in enumerate(body.limbs):
            for k, name in enumerate((limb.start, limb.end)):
                X = pts[body.point_names.index(name)].numpy()
                xc = cam.R.numpy() @ X + cam.t.numpy()
                uv = (cam.K.numpy() @ xc)[:2] / xc[2]
                np.testing.assert_allclose(seg[p, n, k].numpy(), uv, atol=1e-9)


def test_partial_results_when_frames_run_out(short_sequence):
    seq = load_sequence(short_sequence)
    frames = [seq.frames[i] for i in range(4)]
    body, theta0, _ = fit_subject(seq.initial_joints)
    res = track(
        iter(frames),
        8,
        EndEffectorSpace(body),
        body,
        seq.camera.to(dtype=torch.float32),
        theta0,
        seq.background,
        LikelihoodConfig(),
        8,
    )
    assert res.error is not None and "frame 4" in res.error
    assert np.isfinite(res.joints[:4]).all() and np.isnan(res.joints[4:]).all()
