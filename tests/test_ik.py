"""Batched IK against its definition, scipy's bounded least squares, and the limits."""

import numpy as np
import pytest
import torch
from helpers import load_experiment
from scipy.optimize import least_squares

from eetorch.body import BodyModel
from eetorch.ik import IKConfig, solve

bench_ik = load_experiment("bench_ik")


def make_problems(body, n, seed, max_move=0.05):
    """The benchmark's problems (experiments/bench_ik.py): goals from FK of random in-limit
    poses, warm starts one frame of motion away."""
    _, goals, th0, idx = bench_ik.make_problems(body, n, seed, max_move)
    move = (body.points(th0)[:, idx] - goals).norm(dim=-1).amax(-1)
    assert move.max() <= max_move
    return goals, th0, idx


def run(body, goals, th0, idx, cfg):
    return solve(
        lambda t: body.points_and_jacobian(t, idx),
        lambda t: body.points(t)[:, idx],
        goals,
        th0,
        body.lower,
        body.upper,
        cfg,
    )


@pytest.fixture(scope="module")
def body64():
    return BodyModel(dtype=torch.float64)


def test_lm_reaches_1mm_on_1000_problems(dtype):
    body = BodyModel(dtype=dtype)
    goals, th0, idx = make_problems(body, 1000, seed=0)
    res = run(body, goals, th0, idx, IKConfig(method="lm", max_iter=20, tol=1e-4))
    assert (res.error < 1e-3).double().mean() >= 0.99
    assert torch.all(res.theta >= body.lower) and torch.all(res.theta <= body.upper)
    # the reported error is the true one
    true = (body.points(res.theta)[:, idx] - goals).norm(dim=-1).amax(-1)
    torch.testing.assert_close(true, res.error, atol=1e-5, rtol=0)
    assert torch.equal(res.converged, res.error < 1e-4)


def test_lm_no_worse_than_scipy_trf(body64):
    goals, th0, idx = make_problems(body64, 12, seed=1)
    tol = 1e-4
    res = run(body64, goals, th0, idx, IKConfig(method="lm", max_iter=30, tol=tol))
    lo, hi = body64.lower.numpy(), body64.upper.numpy()
    for p in range(goals.shape[0]):
        g = goals[p].numpy().ravel()

        def fun(x):
            return body64.points(torch.from_numpy(x)[None])[0, idx].numpy().ravel() - g

        def jac(x):
            return (
                body64.points_and_jacobian(torch.from_numpy(x)[None], idx)[1][0]
                .reshape(9, -1)
                .numpy()
            )

        ref = least_squares(
            fun, th0[p].numpy(), jac=jac, bounds=(lo, hi), method="trf", max_nfev=200
        )
        ref_err = np.linalg.norm(fun(ref.x).reshape(3, 3), axis=1).max()
        assert res.error[p].item() <= max(ref_err, tol) + 1e-6


def test_gradient_projection_descends_and_respects_limits(body64):
    goals, th0, idx = make_problems(body64, 50, seed=2)
    start = (body64.points(th0)[:, idx] - goals).norm(dim=-1).amax(-1)
    res = run(body64, goals, th0, idx, IKConfig(method="gp", max_iter=300, tol=1e-4))
    assert torch.all(res.error <= start + 1e-12)
    assert res.error.median() < 0.25 * start.median()
    assert torch.all(res.theta >= body64.lower) and torch.all(res.theta <= body64.upper)


def test_limits_hold_when_goals_pull_outside(body64):
    """Goals that require bending an elbow backwards keep the elbow at its bound."""
    th = body64.zero_pose(4)
    idx = body64.end_effector_index
    goals = body64.points(th)[:, idx].clone()
    goals[:, 1, 0] -= 0.25  # left wrist behind the body
    for method in ("lm", "gp"):
        res = run(body64, goals, th, idx, IKConfig(method=method, max_iter=50))
        assert torch.all(res.theta >= body64.lower) and torch.all(res.theta <= body64.upper)
        e = body64.dof_names.index("l_elbow_flexion")
        assert torch.all(res.theta[:, e] >= 0)


def test_unreachable_goals_give_finite_nearest_pose(body64, dtype):
    body = body64 if dtype == torch.float64 else BodyModel(dtype=dtype)
    th = body.zero_pose(3)
    idx = body.end_effector_index
    goals = body.points(th)[:, idx].clone()
    goals[:, 1] += torch.tensor([0.0, 5.0, 0.0], dtype=dtype)  # 5 m to the left of the head
    goals[2] = 1e3  # absurdly far
    for method in ("lm", "gp"):
        res = run(body, goals, th, idx, IKConfig(method=method, max_iter=40))
        assert torch.isfinite(res.theta).all() and torch.isfinite(res.error).all()
        assert not res.converged.any()
        start = (body.points(th)[:, idx] - goals).norm(dim=-1).amax(-1)
        assert torch.all(res.error <= start + 1e-4)


def test_each_problem_stops_on_its_own():
    body = BodyModel(dtype=torch.float64)
    goals, th0, idx = make_problems(body, 6, seed=3)
    th0[0] = body.clamp(th0[0])
    goals[0] = body.points(th0[:1])[0, idx]  # problem 0 is already solved
    res = run(body, goals, th0, idx, IKConfig(method="lm", max_iter=20))
    assert res.iterations[0] == 0
    assert torch.equal(res.theta[0], th0[0])
    assert res.iterations[1:].min() >= 1


def test_bad_shapes():
    body = BodyModel()
    with pytest.raises(ValueError, match="goals must be"):
        run(body, torch.zeros(2, 3), body.zero_pose(2), body.end_effector_index, IKConfig())
    with pytest.raises(ValueError, match="unknown IK method"):
        run(
            body,
            torch.zeros(2, 3, 3),
            body.zero_pose(2),
            body.end_effector_index,
            IKConfig(method="newton"),
        )
