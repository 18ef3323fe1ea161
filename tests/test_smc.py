"""Tests of eetorch.filter.smc: the particle filter against an exact Kalman filter and its contract."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from eetorch.filter import (
    DegenerateWeightsError,
    InvalidWeightsError,
    ParticleFilter,
    StateSpaceModel,
    StepResult,
)

# ---------------------------------------------------------------------------------------------
# A linear-Gaussian toy model and its exact (numpy) Kalman filter.


class LinearGaussian:
    """x_t = A x_{t-1} + N(0, Q), y_t = H x_t + N(0, R), x_{-1} ~ N(m0, P0), in float64.

    ``estimate`` returns the weighted mean (D,) followed by the weighted second moment (D*D,).
    """

    def __init__(self, A, Q, H, R, m0, P0):
        self.A, self.Q, self.H, self.R, self.m0, self.P0 = (
            np.asarray(a, dtype=float) for a in (A, Q, H, R, m0, P0)
        )

        def t(a):
            return torch.as_tensor(a, dtype=torch.float64)

        self._A, self._H, self._m0 = t(self.A), t(self.H), t(self.m0)
        self._Lq, self._L0 = t(np.linalg.cholesky(self.Q)), t(np.linalg.cholesky(self.P0))
        self._Rinv = t(np.linalg.inv(self.R))
        self._log_norm = 0.5 * (np.linalg.slogdet(self.R)[1] + len(self.R) * math.log(2 * math.pi))

    def initial_state(self, num_particles, generator):
        z = torch.randn(num_particles, len(self.m0), generator=generator, dtype=torch.float64)
        return {"x": self._m0 + z @ self._L0.T}

    def propagate(self, state, t, generator):
        x = state["x"]
        z = torch.randn(x.shape, generator=generator, dtype=x.dtype)
        return {"x": x @ self._A.T + z @ self._Lq.T}

    def log_likelihood(self, state, observation, t):
        r = torch.as_tensor(observation, dtype=torch.float64) - state["x"] @ self._H.T
        return -0.5 * ((r @ self._Rinv) * r).sum(1) - self._log_norm

    def estimate(self, state, weights):
        x = state["x"]
        second = torch.einsum("p,pi,pj->ij", weights, x, x)
        return torch.cat([weights @ x, second.flatten()])


def simulate(model: LinearGaussian, T: int, rng: np.random.Generator) -> np.ndarray:
    x = rng.multivariate_normal(model.m0, model.P0)
    ys = []
    for _ in range(T):
        x = model.A @ x + rng.multivariate_normal(np.zeros(len(x)), model.Q)
        ys.append(model.H @ x + rng.multivariate_normal(np.zeros(len(model.R)), model.R))
    return np.array(ys)


def kalman_filter(model: LinearGaussian, ys: np.ndarray):
    """Filtered means (T, D), covariances (T, D, D) and log-evidence increments (T,)."""
    m, P = model.m0, model.P0
    means, covs, lls = [], [], []
    for y in ys:
        m, P = model.A @ m, model.A @ P @ model.A.T + model.Q
        S = model.H @ P @ model.H.T + model.R
        r = y - model.H @ m
        lls.append(
            -0.5 * (r @ np.linalg.solve(S, r) + np.linalg.slogdet(S)[1] + len(y) * np.log(2 * np.pi))
        )
        K = P @ model.H.T @ np.linalg.inv(S)
        m, P = m + K @ r, (np.eye(len(m)) - K @ model.H) @ P
        means.append(m)
        covs.append(P)
    return np.array(means), np.array(covs), np.array(lls)


def toy_model() -> LinearGaussian:
    # A stable 2-D model observed through its first coordinate only.
    return LinearGaussian(
        A=[[0.6, 0.2], [-0.1, 0.5]],
        Q=np.diag([0.1, 0.05]),
        H=[[1.0, 0.0]],
        R=[[0.5]],
        m0=[0.0, 1.0],
        P0=0.5 * np.eye(2),
    )


def kalman_z_scores(results: list[StepResult], model: LinearGaussian, ys: np.ndarray, P: int):
    """Errors of the filtered mean, variance and log-evidence in Monte Carlo standard errors.

    The importance-sampling standard errors at ESS ``n`` are ``sqrt(var / n)`` for a mean,
    ``var * sqrt(2 / n)`` for a Gaussian variance and ``sqrt((P / n - 1) / P)`` for the
    log-evidence increment (relative standard deviation of the weights' mean).
    """
    means, covs, lls = kalman_filter(model, ys)
    D = means.shape[1]
    est = np.stack([r.estimate.numpy() for r in results])
    ess = np.array([r.ess for r in results])[:, None]
    mean = est[:, :D]
    var = np.diagonal(est[:, D:].reshape(-1, D, D), axis1=1, axis2=2) - mean**2
    kvar = np.diagonal(covs, axis1=1, axis2=2)
    z_mean = (mean - means) / np.sqrt(kvar / ess)
    z_var = (var - kvar) / (kvar * np.sqrt(2 / ess))
    z_ll = (np.array([r.log_evidence for r in results]) - lls) / np.sqrt((P / ess[:, 0] - 1) / P)
    return z_mean, z_var, z_ll


# Tolerances, in importance-sampling standard errors (see kalman_z_scores). Past resampling
# inflates the true Monte Carlo error above that figure; over 30 seeds x 30 steps of this model
# with 20k particles the inflation was at most 1.6 (median 1.0-1.2) and the largest |z| 4.7.
# We allow twice that inflation and 5 standard errors per step, and an RMS over all steps of 2.5.
Z_MAX = 10.0
Z_RMS = 2.5


@pytest.mark.parametrize(
    ("resampler", "ess_threshold"),
    [
        ("multinomial", 1.0),
        ("systematic", 1.0),
        ("stratified", 1.0),
        ("residual", 1.0),
        ("multinomial", 0.5),
    ],
)
def test_matches_kalman_filter(resampler, ess_threshold):
    model, P, T = toy_model(), 20000, 30
    ys = simulate(model, T, np.random.default_rng(0))
    pf = ParticleFilter(
        model, P, resampler, ess_threshold, generator=torch.Generator().manual_seed(1)
    )
    results = pf.run(ys)
    assert [r.t for r in results] == list(range(T))
    z_mean, z_var, z_ll = kalman_z_scores(results, model, ys, P)
    for name, z in [("mean", z_mean), ("variance", z_var), ("log-evidence", z_ll)]:
        assert np.abs(z).max() < Z_MAX, f"{name}: max |z| = {np.abs(z).max():.2f}"
        assert np.sqrt(np.mean(z**2)) < Z_RMS, f"{name}: rms z = {np.sqrt(np.mean(z**2)):.2f}"
    _, _, lls = kalman_filter(model, ys)
    assert pf.log_evidence == pytest.approx(sum(r.log_evidence for r in results))
    assert abs(pf.log_evidence - lls.sum()) < 0.1
    if ess_threshold == 1.0:
        assert all(r.resampled for r in results)
    else:
        assert 0 < sum(r.resampled for r in results) < T


def test_kalman_check_detects_a_biased_filter():
    """The tolerance is tight enough to catch a filter that ignores the observations."""
    model, P, T = toy_model(), 20000, 30
    ys = simulate(model, T, np.random.default_rng(0))

    class Blind(LinearGaussian):
        def log_likelihood(self, state, observation, t):
            return torch.zeros(state["x"].shape[0], dtype=torch.float64)

    blind = Blind(model.A, model.Q, model.H, model.R, model.m0, model.P0)
    results = ParticleFilter(blind, P, generator=torch.Generator().manual_seed(1)).run(ys)
    z_mean, _, _ = kalman_z_scores(results, model, ys, P)
    assert np.abs(z_mean).max() > Z_MAX
