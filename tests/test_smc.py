"""Tests of eetorch.filter.smc: the filter against an exact Kalman filter, and its contract."""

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
            -0.5
            * (r @ np.linalg.solve(S, r) + np.linalg.slogdet(S)[1] + len(y) * np.log(2 * np.pi))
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
# inflates the true Monte Carlo error above that figure: over 30 seeds x 30 steps of this model
# with 20k particles, the across-seed standard deviation of the error was at most 1.6 (median
# 1.0-1.2) importance-sampling standard errors. Z_MAX = 5 x 1.6 true standard errors per step
# (largest |z| seen over the 30 seeds and 5 configurations below: 5.0); Z_RMS bounds the RMS over
# all steps of one run (largest seen 1.45, median 1.05), which catches small systematic bias.
Z_MAX = 8.0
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
    ess = np.array([r.ess for r in results])
    se_total = np.sqrt(np.sum((P / ess - 1) / P))
    assert abs(pf.log_evidence - lls.sum()) < Z_MAX * se_total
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


# ---------------------------------------------------------------------------------------------
# Contract tests on a small random-walk model that records what the filter handed it.


class RandomWalk:
    """x_t = x_{t-1} + N(0, 1) in 2-D, y_t observed with noise ``obs_sd``.

    Carries extras through the state: ``id`` (P,) long (the original particle), ``born`` (P, 2)
    (x at t=0, never changed) and ``flag`` (P, 3) bool. Records the last propagated state and
    log-likelihood.
    """

    def __init__(self, obs_sd=1.0, dtype=torch.float64, loglik_fn=None):
        self.obs_sd, self.dtype, self.loglik_fn = obs_sd, dtype, loglik_fn
        self.propagated, self.loglik, self.estimate_calls = None, None, []

    def initial_state(self, num_particles, generator):
        x = torch.randn(num_particles, 2, generator=generator, dtype=self.dtype)
        return {
            "x": x,
            "id": torch.arange(num_particles),
            "born": x.clone(),
            "flag": torch.rand(num_particles, 3, generator=generator) > 0.5,
        }

    def propagate(self, state, t, generator):
        x = state["x"]
        new = dict(state, x=x + torch.randn(x.shape, generator=generator, dtype=x.dtype))
        self.propagated = {k: v.clone() for k, v in new.items()}
        return new

    def log_likelihood(self, state, observation, t):
        if self.loglik_fn is not None:
            ll = self.loglik_fn(state, observation, t)
        else:
            y = torch.as_tensor(observation, dtype=self.dtype)
            ll = -0.5 * ((state["x"] - y) ** 2).sum(1) / self.obs_sd**2
        self.loglik = ll.clone()
        return ll

    def estimate(self, state, weights):
        self.estimate_calls.append(weights.clone())
        return weights @ state["x"]


def walk_observations(T, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(T, 2)), axis=0)


def test_model_satisfies_protocol():
    assert isinstance(RandomWalk(), StateSpaceModel)
    assert isinstance(toy_model(), StateSpaceModel)


def test_resampling_carries_every_state_key():
    model, P = RandomWalk(obs_sd=0.5), 300
    pf = ParticleFilter(model, P, generator=torch.Generator().manual_seed(0))
    born0 = pf.state["born"].clone()
    flag0 = pf.state["flag"].clone()
    for y in walk_observations(5):
        before = pf.state
        r = pf.step(y)
        a = r.ancestors
        assert r.resampled and a.dtype == torch.long and a.shape == (P,)
        # Every key of the new state is the propagated state indexed by the same ancestors.
        for key, value in pf.state.items():
            assert torch.equal(value, model.propagated[key][a]), key
        # Genealogy: the ids are the previous ids of the ancestors, and the extras never
        # changed, so they still match the particle they were born with.
        assert torch.equal(pf.state["id"], before["id"][a])
        assert torch.equal(pf.state["born"], born0[pf.state["id"]])
        assert torch.equal(pf.state["flag"], flag0[pf.state["id"]])
    # Resampling with informative observations must have duplicated some particles.
    assert pf.state["id"].unique().numel() < P


def test_estimate_uses_weights_before_resampling():
    model, P = RandomWalk(obs_sd=0.5), 200
    pf = ParticleFilter(model, P, generator=torch.Generator().manual_seed(0))
    r = pf.step(walk_observations(1)[0])
    w = torch.softmax(model.loglik, 0)
    torch.testing.assert_close(model.estimate_calls[-1], w)
    torch.testing.assert_close(r.estimate, w @ model.propagated["x"])
    assert r.ess == pytest.approx(1.0 / float((w**2).sum()))
    assert r.max_log_likelihood == float(model.loglik.max())
    logmeanexp = float(torch.logsumexp(model.loglik, 0)) - math.log(P)
    assert r.log_evidence == pytest.approx(logmeanexp)


def test_max_estimator_returns_heaviest_particle():
    model, P = RandomWalk(obs_sd=0.7), 500
    pf = ParticleFilter(model, P, estimator="max", generator=torch.Generator().manual_seed(3))
    for y in walk_observations(4):
        r = pf.step(y)
        best = int(torch.argmax(model.loglik))
        assert torch.equal(r.estimate, model.propagated["x"][best])
        w = model.estimate_calls[-1]
        assert float(w.sum()) == 1.0 and int((w != 0).sum()) == 1 and int(w.argmax()) == best


def test_max_estimator_without_resampling_uses_accumulated_weights():
    model, P = RandomWalk(obs_sd=3.0), 400
    pf = ParticleFilter(
        model, P, ess_threshold=0.0, estimator="max", generator=torch.Generator().manual_seed(4)
    )
    for y in walk_observations(4):
        prev = pf.log_weights.lw
        r = pf.step(y)
        best = int(torch.argmax(prev + model.loglik))
        assert not r.resampled
        assert torch.equal(r.estimate, model.propagated["x"][best])


def test_near_zero_likelihood_gives_finite_weights():
    # Every particle's log-likelihood is around -1e6 (likelihood underflows to 0 in linear scale).
    def loglik(state, y, t):
        return -1e6 - ((state["x"] - torch.as_tensor(y, dtype=state["x"].dtype)) ** 2).sum(1)

    for dtype in (torch.float32, torch.float64):
        model = RandomWalk(dtype=dtype, loglik_fn=loglik)
        for threshold in (1.0, 0.5):
            pf = ParticleFilter(model, 256, "systematic", threshold, generator=_gen(5))
            for r in pf.run(walk_observations(6)):
                assert torch.isfinite(r.estimate).all()
                assert 1.0 <= r.ess <= 256 * (1 + 1e-5)
                assert math.isfinite(r.log_evidence) and r.log_evidence < -9e5
                assert r.max_log_likelihood < -1e6 + 1e-3
            w = pf.log_weights.normalized
            assert torch.isfinite(w).all() and float(w.sum()) == pytest.approx(1.0)
            # The -1e6 offset cancels in the normalised weights, as in float64 without it.
            shifted = torch.softmax((model.loglik + 1e6).double(), 0)
            torch.testing.assert_close(
                model.estimate_calls[-1].double(), shifted, rtol=1e-3, atol=1e-6
            )


def _gen(seed):
    return torch.Generator().manual_seed(seed)


def test_all_minus_inf_raises_and_keeps_state():
    def loglik(state, y, t):
        if t == 2:
            return torch.full((state["x"].shape[0],), float("-inf"), dtype=state["x"].dtype)
        return -(state["x"] ** 2).sum(1)

    model = RandomWalk(loglik_fn=loglik)
    pf = ParticleFilter(model, 64, generator=_gen(0))
    pf.step(None)
    pf.step(None)
    before, lw_before = pf.state, pf.log_weights.lw
    with pytest.raises(DegenerateWeightsError, match="frame 2"):
        pf.step(None)
    assert pf.t == 2
    assert all(torch.equal(v, before[k]) for k, v in pf.state.items())
    assert torch.equal(pf.log_weights.lw, lw_before)


def test_some_minus_inf_is_fine():
    def loglik(state, y, t):
        ll = -(state["x"] ** 2).sum(1)
        return torch.where(state["x"][:, 0] > 0, ll, torch.full_like(ll, float("-inf")))

    pf = ParticleFilter(RandomWalk(loglik_fn=loglik), 128, generator=_gen(0))
    r = pf.step(None)
    assert (pf.state["x"][:, 0] > 0).all() and torch.isfinite(r.estimate).all()


@pytest.mark.parametrize("bad", [float("nan"), float("inf")])
def test_nan_or_inf_likelihood_raises(bad):
    def loglik(state, y, t):
        ll = -(state["x"] ** 2).sum(1)
        ll[:3] = bad
        return ll

    pf = ParticleFilter(RandomWalk(loglik_fn=loglik), 32, generator=_gen(0))
    with pytest.raises(InvalidWeightsError, match="3"):
        pf.step(None)


def test_same_seed_same_results_different_seed_different():
    obs = walk_observations(5)

    def run(seed, **kw):
        return ParticleFilter(RandomWalk(), 100, generator=_gen(seed), **kw).run(obs)

    for kw in ({}, {"resampler": "residual", "ess_threshold": 0.6}):
        a, b, c = run(7, **kw), run(7, **kw), run(8, **kw)
        for ra, rb in zip(a, b):
            assert torch.equal(ra.estimate, rb.estimate)
            assert ra.ess == rb.ess and ra.log_evidence == rb.log_evidence
            assert ra.resampled == rb.resampled
            assert (ra.ancestors is None) == (rb.ancestors is None)
            if ra.ancestors is not None:
                assert torch.equal(ra.ancestors, rb.ancestors)
        assert not all(torch.equal(ra.estimate, rc.estimate) for ra, rc in zip(a, c))


def test_an_observation_given_as_a_future_is_awaited_after_the_propagation():
    """A Future of the observation gives the same steps as the observation itself, and is
    awaited only once the particles have been propagated (so it can be computed meanwhile)."""
    from concurrent.futures import Future

    class Strict(Future):
        def result(self, timeout=None):
            assert self.done(), "the observation was awaited before the propagation"
            return super().result(timeout)

    obs = walk_observations(4)
    plain = ParticleFilter(RandomWalk(), 50, generator=_gen(3)).run(obs)
    model = RandomWalk()
    pf = ParticleFilter(model, 50, generator=_gen(3))
    orig = model.propagate
    for y, ref in zip(obs, plain):
        fut = Strict()

        def propagate(state, t, generator, _fut=fut, _y=y):
            out = orig(state, t, generator)
            _fut.set_result(_y)  # the observation arrives once the particles have moved
            return out

        model.propagate = propagate
        res = pf.step(fut)
        assert torch.equal(res.estimate, ref.estimate) and res.ess == ref.ess


def test_reset_restarts():
    obs = walk_observations(3)
    pf = ParticleFilter(RandomWalk(), 50, generator=_gen(1), t0=10)
    first = pf.run(obs)
    assert [r.t for r in first] == [10, 11, 12] and pf.t == 13
    pf.reset()
    assert pf.t == 10 and pf.log_evidence == 0.0
    assert torch.equal(pf.log_weights.lw, torch.full((50,), -math.log(50), dtype=torch.float64))


def test_ess_threshold_skips_resampling_and_accumulates_weights():
    model, P, threshold = RandomWalk(obs_sd=2.0), 500, 0.5
    pf = ParticleFilter(model, P, ess_threshold=threshold, generator=_gen(2))
    flags = []
    for y in walk_observations(12):
        prev_lw, prev_state = pf.log_weights.lw, pf.state
        r = pf.step(y)
        flags.append(r.resampled)
        expected = torch.log_softmax(prev_lw + model.loglik, 0)
        assert r.ess == pytest.approx(1.0 / float((expected.exp() ** 2).sum()))
        assert r.resampled == (r.ess < threshold * P)
        # The estimate used the accumulated weights, before resampling.
        torch.testing.assert_close(model.estimate_calls[-1], expected.exp())
        # Evidence increment: log sum_i W_{t-1,i} g_t,i with the previous normalised weights.
        assert r.log_evidence == pytest.approx(float(torch.logsumexp(prev_lw + model.loglik, 0)))
        if r.resampled:
            assert torch.equal(pf.log_weights.lw, torch.full_like(prev_lw, -math.log(P)))
        else:
            assert r.ancestors is None
            torch.testing.assert_close(pf.log_weights.lw, expected)
            # Particles were moved but not reindexed: extras are where they were.
            assert torch.equal(pf.state["id"], prev_state["id"])
            assert torch.equal(pf.state["x"], model.propagated["x"])
    assert any(flags) and not all(flags)


def test_threshold_one_resamples_even_at_full_ess():
    # A constant likelihood gives ESS == P exactly; threshold 1 must still resample.
    def flat(state, y, t):
        return torch.zeros(state["x"].shape[0], dtype=state["x"].dtype)

    pf = ParticleFilter(RandomWalk(loglik_fn=flat), 64, generator=_gen(0))
    assert pf.resample_every_frame
    results = pf.run(range(3))
    assert all(r.resampled and r.ess == pytest.approx(64) for r in results)
    never = ParticleFilter(RandomWalk(), 64, ess_threshold=0.0, generator=_gen(0))
    assert not any(r.resampled for r in never.run(walk_observations(5)))


def test_iterate_allows_inspection_between_frames():
    pf = ParticleFilter(RandomWalk(), 40, generator=_gen(0))
    seen = []
    for r in pf.iterate(walk_observations(3)):
        seen.append((r.t, pf.t, pf.state["x"].shape))
    assert seen == [(0, 1, (40, 2)), (1, 2, (40, 2)), (2, 3, (40, 2))]


def test_custom_resampler_callable():
    calls = []

    def first_particle(weights, n, generator):
        calls.append(weights.shape)
        return torch.zeros(n, dtype=torch.long)

    pf = ParticleFilter(RandomWalk(), 30, first_particle, generator=_gen(0))
    pf.step(walk_observations(1)[0])
    assert calls == [(30,)] and (pf.state["id"] == pf.state["id"][0]).all()


class _Broken(RandomWalk):
    def __init__(self, where):
        super().__init__()
        self.where = where

    def initial_state(self, num_particles, generator):
        s = super().initial_state(num_particles, generator)
        if self.where == "initial":
            s["ik_warm_start"] = torch.zeros(num_particles + 1, 7)
        return s

    def propagate(self, state, t, generator):
        s = super().propagate(state, t, generator)
        if self.where == "propagate":
            s["velocity"] = torch.zeros(2)
        if self.where == "not_tensor":
            s["velocity"] = [0.0] * len(s["x"])
        return s

    def log_likelihood(self, state, observation, t):
        ll = super().log_likelihood(state, observation, t)
        return ll[:, None] if self.where == "loglik" else ll


@pytest.mark.parametrize(
    ("where", "error", "match"),
    [
        ("initial", ValueError, r"initial_state.*'ik_warm_start'.*\(11, 7\)"),
        ("propagate", ValueError, r"propagate.*'velocity'.*\(2,\)"),
        ("not_tensor", TypeError, r"'velocity'.*list"),
        ("loglik", ValueError, r"log_likelihood.*\(10,\).*\(10, 1\)"),
    ],
)
def test_shape_errors_name_the_culprit(where, error, match):
    with pytest.raises(error, match=match):
        pf = ParticleFilter(_Broken(where), 10, generator=_gen(0))
        pf.step(np.zeros(2))


def test_constructor_validation():
    with pytest.raises(ValueError, match="systematic"):
        ParticleFilter(RandomWalk(), 10, "sytematic", generator=_gen(0))
    with pytest.raises(ValueError, match="mean"):
        ParticleFilter(RandomWalk(), 10, estimator="median", generator=_gen(0))
    with pytest.raises(ValueError, match="ess_threshold"):
        ParticleFilter(RandomWalk(), 10, ess_threshold=1.5, generator=_gen(0))
    with pytest.raises(ValueError, match="num_particles"):
        ParticleFilter(RandomWalk(), 0, generator=_gen(0))
    with pytest.raises(TypeError, match="generator"):
        ParticleFilter(RandomWalk(), 10, generator=0)
    with pytest.raises(TypeError, match="propagate"):
        ParticleFilter(object(), 10, generator=_gen(0))


def test_state_property_is_a_copy():
    pf = ParticleFilter(RandomWalk(), 10, generator=_gen(0))
    s = pf.state
    s["x"] = torch.zeros(3)
    del s["id"]
    assert pf.state["x"].shape == (10, 2) and "id" in pf.state


# ---------------------------------------------------------------------------------------------
# Partitioned sampling.


class Partitioned(LinearGaussian):
    """A linear-Gaussian model with independent coordinates, one partition per coordinate.

    ``A``, ``Q``, ``H`` and ``R`` are diagonal, so the likelihood factors over the coordinates.
    ``parts`` lists the coordinates of each partition.
    """

    def __init__(self, parts, **kw):
        super().__init__(**kw)
        self.parts = parts
        self.partitions = tuple(f"p{k}" for k in range(len(parts)))

    def _mask(self, part):
        m = torch.zeros(len(self.m0), dtype=torch.bool)
        m[list(self.parts[part])] = True
        return m

    def propagate(self, state, t, generator, part=None):
        new = super().propagate(state, t, generator)
        if part is None:
            return new
        return {"x": torch.where(self._mask(part), new["x"], state["x"])}

    def log_likelihood(self, state, observation, t, part=None):
        r = torch.as_tensor(observation, dtype=torch.float64) - state["x"] @ self._H.T
        rinv = torch.diagonal(self._Rinv)
        terms = -0.5 * (r * r * rinv - torch.log(rinv / (2 * math.pi)))
        if part is not None:
            terms = terms * self._mask(part)
        return terms.sum(1)


def _independent(parts):
    return Partitioned(
        parts,
        A=np.diag([0.7, 0.5, 0.9]),
        Q=np.diag([0.1, 0.3, 0.05]),
        H=np.eye(3),
        R=np.diag([0.5, 0.2, 1.0]),
        m0=[0.0, 1.0, -1.0],
        P0=0.5 * np.eye(3),
    )


def test_partitioned_with_one_partition_is_the_joint_filter():
    model = _independent([(0, 1, 2)])
    ys = simulate(model, 10, np.random.default_rng(3))

    def run(partitioned):
        pf = ParticleFilter(
            model, 500, generator=torch.Generator().manual_seed(4), partitioned=partitioned
        )
        return pf.run(ys)

    joint, part = run(False), run(True)
    for a, b in zip(joint, part):
        torch.testing.assert_close(a.estimate, b.estimate, rtol=0, atol=0)
        assert a.ess == b.ess and a.log_evidence == pytest.approx(b.log_evidence, abs=1e-12)


def test_partitioned_matches_kalman_filter():
    """Three partitions of a factorised model: filtered means and variances are the Kalman
    filter's (the coordinates are resampled at different stages, so the tolerance uses P / 3
    as the effective sample size)."""
    model, P, T = _independent([(0,), (1,), (2,)]), 20000, 20
    ys = simulate(model, T, np.random.default_rng(5))
    pf = ParticleFilter(model, P, generator=torch.Generator().manual_seed(6), partitioned=True)
    assert pf.num_stages == 3
    results = pf.run(ys)
    means, covs, lls = kalman_filter(model, ys)
    est = np.stack([r.estimate.numpy() for r in results])
    kvar = np.diagonal(covs, axis1=1, axis2=2)
    z = (est[:, :3] - means) / np.sqrt(kvar / (P / 3))
    assert np.abs(z).max() < Z_MAX and np.sqrt(np.mean(z**2)) < Z_RMS
    var = np.diagonal(est[:, 3:].reshape(-1, 3, 3), axis1=1, axis2=2) - est[:, :3] ** 2
    assert np.abs(var / kvar - 1).max() < 0.15
    # the evidence of a factorised model is the product of the stages' evidences
    ess = np.array([r.ess for r in results])
    assert abs(pf.log_evidence - lls.sum()) < Z_MAX * np.sqrt(np.sum((3 * P / ess - 1) / P))


def test_partitioned_needs_partitions():
    with pytest.raises(TypeError, match="partitions"):
        ParticleFilter(toy_model(), 10, generator=torch.Generator(), partitioned=True)


# ---------------------------------------------------------------------------------------------
# Annealing layers.


class Diffusing(RandomWalk):
    """The random walk with a diffusion move (``scale`` x the dynamics' unit noise)."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.scales = []

    def diffuse(self, state, t, generator, scale):
        self.scales.append(scale)
        x = state["x"]
        return dict(state, x=x + scale * torch.randn(x.shape, generator=generator, dtype=x.dtype))


def test_annealing_layers_concentrate_particles_on_the_peak():
    """A sharp likelihood (obs sd 0.05 against unit dynamics noise): two annealing layers leave
    more particles near the observation, so the final weights are less degenerate, and the
    diffusion scales follow shrink^m."""
    ys = walk_observations(8)

    def run(layers):
        model = Diffusing(obs_sd=0.05)
        pf = ParticleFilter(
            model, 400, generator=torch.Generator().manual_seed(11), layers=layers, shrink=0.4
        )
        return model, pf.run(ys)

    plain_model, plain = run(0)
    model, annealed = run(2)
    assert model.scales == [0.4, 0.4**2] * len(ys)
    assert not plain_model.scales
    ess = lambda rs: np.mean([r.ess for r in rs])  # noqa: E731
    assert ess(annealed) > 10 * ess(plain)  # measured: 58-63 against 1.6-2.0 (seeds 11-13)
    # and the estimates stay on the observations
    err = np.abs(np.stack([r.estimate.numpy() for r in annealed]) - np.asarray(ys)).max()
    assert err < 0.05  # measured 0.008-0.016; without annealing 0.15-0.37


def test_annealing_needs_diffuse_and_valid_settings():
    with pytest.raises(TypeError, match="diffuse"):
        ParticleFilter(RandomWalk(), 10, generator=torch.Generator(), layers=1)
    with pytest.raises(ValueError, match="beta"):
        ParticleFilter(Diffusing(), 10, generator=torch.Generator(), layers=1, beta=0.0)
