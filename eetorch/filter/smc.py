"""The bootstrap particle filter (Sec. 2-3 of the paper), independent of the body model.

The filter talks to a :class:`StateSpaceModel` only. Particle state is a ``dict`` of tensors that
all lead with the particle dimension ``P``; extras carried along with the pose (velocities, the
previous state, an inverse-kinematics warm start) follow their particle through resampling.

One :meth:`ParticleFilter.step` for frame ``t`` is

1. propagate: ``state = model.propagate(state, t, generator)``;
2. weight: ``lw = lw_prev + model.log_likelihood(state, y_t, t)`` in the log domain, where
   ``lw_prev`` are the normalised log-weights left by the previous step (uniform after resampling);
3. estimate: ``model.estimate(state, w)`` with the normalised weights ``w`` before resampling
   (``estimator="mean"``), or with the one-hot weights of the heaviest particle (``"max"``);
4. resample: every frame when ``ess_threshold == 1`` (the paper), otherwise when
   ``ESS < ess_threshold * P``; all tensors of the state are indexed with the same ancestors.

Partitioned sampling (MacCormick & Isard 2000), ``partitioned=True``: for a model whose state
splits into partitions ``k = 0 .. K-1`` (``model.partitions``) with a likelihood that factors,
``p(y | x) = prod_k l_k(y | x)``, steps 1-2 become ``K`` stages: propagate partition ``k`` only
(``model.propagate(state, t, generator, part=k)``), weight by ``l_k``
(``model.log_likelihood(state, y, t, part=k)``) and, except after the last stage, resample. The
last stage's weights then go on to steps 3-4. With one partition this is the plain step. The
log-evidence increment is the sum of the stages' ``log mean`` weights. Resampling between stages
concentrates the particles where the already-propagated partitions fit, so each partition is
searched by all ``P`` particles instead of ``P^(1/K)`` per dimension.

Annealing layers (Deutscher, Blake & Reid 2000, the annealed particle filter), ``layers = M > 0``:
after each propagation (of the whole state or of one partition) the filter ``M`` times weights
the particles by the tempered likelihood ``l^beta``, resamples, and diffuses them with
``model.diffuse(state, t, generator, scale, part)`` at ``scale = shrink^m`` of the dynamics'
noise (``m = 1 .. M``); then the untempered weights follow as usual. It is a stochastic search
within the frame: more of the particles end near the likelihood's peak, at ``M + 1``
likelihood evaluations per frame. The weights are not corrected for it, so the particles are
no longer an exact sample of the filtering distribution (they are not in the paper's
end-effector space either, whose IK projection has no tractable density).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Mapping
from concurrent.futures import Future
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import torch
from torch import Tensor

from eetorch.filter.resampling import Resampler, get_resampler
from eetorch.filter.weights import DegenerateWeightsError, InvalidWeightsError, LogWeights

__all__ = ["ESTIMATORS", "ParticleFilter", "StateSpaceModel", "StepResult"]

State = dict[str, Tensor]


@runtime_checkable
class StateSpaceModel(Protocol):
    """What the particle filter needs from a model; every state tensor leads with ``P``."""

    def initial_state(self, num_particles: int, generator: torch.Generator) -> State:
        """Particles before the first observation, each tensor ``(P, ...)``."""
        ...

    def propagate(self, state: State, t: int, generator: torch.Generator) -> State:
        """Draw the particles of frame ``t`` from the predictive distribution, ``(P, ...)``."""
        ...

    def log_likelihood(self, state: State, observation: Any, t: int) -> Tensor:
        """Log-likelihood ``(P,)`` of ``observation`` (frame ``t``) for every particle."""
        ...

    def estimate(self, state: State, weights: Tensor) -> Tensor:
        """The state estimate from the particles and normalised weights ``(P,)``."""
        ...


@dataclass(frozen=True)
class StepResult:
    """Summary of one filter step.

    Attributes:
        t: frame index of the step.
        estimate: what ``model.estimate`` returned (before resampling).
        ess: effective sample size of the weights before resampling, in ``[1, P]``.
        log_evidence: log-evidence increment ``log p(y_t | y_{<t})`` estimated by the step.
        resampled: whether the particles were resampled after weighting.
        ancestors: indices ``(P,)`` (long) of the parent of each new particle, None if not
            resampled.
        max_log_likelihood: largest log-likelihood among the particles.
    """

    t: int
    estimate: Tensor
    ess: float
    log_evidence: float
    resampled: bool
    ancestors: Tensor | None
    max_log_likelihood: float


class _Observation:
    """An observation, or a :class:`~concurrent.futures.Future` of one, awaited at first use."""

    def __init__(self, observation: Any) -> None:
        self._obs = observation

    def value(self) -> Any:
        if isinstance(self._obs, Future):
            self._obs = self._obs.result()
        return self._obs


def _select(state: State, ancestors: Tensor) -> State:
    """Every state tensor indexed with the same ancestors ``(P,)`` along the particle axis."""
    return {k: v.index_select(0, ancestors.to(v.device)) for k, v in state.items()}


def _mean_weights(weights: LogWeights) -> Tensor:
    return weights.normalized


def _max_weights(weights: LogWeights) -> Tensor:
    w = torch.zeros_like(weights.lw)
    return w.index_fill_(0, torch.argmax(weights.lw).reshape(1), 1.0)


#: Estimators: each maps the weights to the ``(P,)`` weights handed to ``model.estimate``.
ESTIMATORS: dict[str, Callable[[LogWeights], Tensor]] = {"mean": _mean_weights, "max": _max_weights}

_MODEL_METHODS = ("initial_state", "propagate", "log_likelihood", "estimate")


class ParticleFilter:
    """Step-wise bootstrap particle filter over a :class:`StateSpaceModel`.

    Construction draws the initial particles (``model.initial_state``); each :meth:`step`
    consumes one observation. :meth:`iterate` yields one :class:`StepResult` per observation so
    callers can inspect :attr:`state` and :attr:`log_weights` between frames; :meth:`run` collects
    them. The filter never prints or writes files. If a step raises, the filter keeps the state
    it had before that step (the generator has moved on).

    Args:
        model: the state-space model.
        num_particles: number of particles ``P``.
        resampler: a name in :data:`~eetorch.filter.resampling.RESAMPLERS` or a function with
            the resampling signature ``fn(weights (P,), n, generator) -> (n,) long``.
        ess_threshold: fraction of ``P`` in ``[0, 1]``; resample when ``ESS < ess_threshold * P``,
            except that 1 resamples every frame (as in the paper) and 0 never.
        estimator: ``"mean"`` (weighted mean) or ``"max"`` (heaviest particle).
        generator: the random generator for propagation and resampling, on the particles'
            device.
        t0: frame index of the first observation.
        partitioned: partitioned sampling over ``model.partitions`` (see the module docstring).
        layers: annealing layers per propagation (0: none; see the module docstring).
        beta: likelihood exponent of the annealing layers.
        shrink: diffusion scale factor per annealing layer.

    Example:
        >>> pf = ParticleFilter(model, 500, generator=torch.Generator().manual_seed(0))
        >>> results = pf.run(observations)
        >>> results[0].estimate.shape
    """

    def __init__(
        self,
        model: StateSpaceModel,
        num_particles: int,
        resampler: str | Resampler = "multinomial",
        ess_threshold: float = 1.0,
        estimator: str = "mean",
        *,
        generator: torch.Generator,
        t0: int = 0,
        partitioned: bool = False,
        layers: int = 0,
        beta: float = 0.5,
        shrink: float = 0.5,
    ) -> None:
        missing = [m for m in _MODEL_METHODS if not callable(getattr(model, m, None))]
        if missing:
            raise TypeError(
                f"model {type(model).__name__} lacks the StateSpaceModel methods {missing}"
            )
        if int(num_particles) != num_particles or num_particles < 1:
            raise ValueError(f"num_particles must be a positive integer, got {num_particles!r}")
        if not 0.0 <= ess_threshold <= 1.0:
            raise ValueError(f"ess_threshold must be in [0, 1], got {ess_threshold!r}")
        if estimator not in ESTIMATORS:
            raise ValueError(
                f"unknown estimator {estimator!r}; valid names: {', '.join(sorted(ESTIMATORS))}"
            )
        if isinstance(resampler, str):
            resampler = get_resampler(resampler)
        elif not callable(resampler):
            raise TypeError(f"resampler must be a name or a function, got {type(resampler)}")
        if not isinstance(generator, torch.Generator):
            raise TypeError(f"generator must be a torch.Generator, got {type(generator).__name__}")
        self.model = model
        self.num_particles = int(num_particles)
        self.resampler: Resampler = resampler
        self.ess_threshold = float(ess_threshold)
        self.estimator = estimator
        self.generator = generator
        self.t0 = int(t0)
        self.num_stages = len(getattr(model, "partitions", ())) if partitioned else 1
        if partitioned and self.num_stages < 1:
            raise TypeError(f"partitioned sampling needs model.partitions; {type(model).__name__}")
        self.partitioned = bool(partitioned)
        if int(layers) != layers or layers < 0 or not 0 < beta <= 1 or not shrink > 0:
            raise ValueError(
                f"need layers >= 0, 0 < beta <= 1, shrink > 0; got {layers, beta, shrink}"
            )
        if layers and not callable(getattr(model, "diffuse", None)):
            raise TypeError(f"annealing layers need model.diffuse; {type(model).__name__} has none")
        self.layers, self.beta, self.shrink = int(layers), float(beta), float(shrink)
        self.reset()

    def reset(self) -> None:
        """Draw fresh initial particles with uniform weights and restart at frame ``t0``."""
        state = self._checked(
            self.model.initial_state(self.num_particles, self.generator), "initial_state"
        )
        floating = [v for v in state.values() if v.is_floating_point()]
        like = floating[0] if floating else next(iter(state.values()))
        dtype = like.dtype if like.is_floating_point() else torch.get_default_dtype()
        self._state = state
        self._lw = LogWeights.uniform(self.num_particles, dtype=dtype, device=like.device).lw
        self._uniform = True
        self._t = self.t0
        self._log_evidence = 0.0

    @property
    def resample_every_frame(self) -> bool:
        """Whether the filter resamples after every step (``ess_threshold == 1``)."""
        return self.ess_threshold >= 1.0

    @property
    def t(self) -> int:
        """Frame index of the next observation."""
        return self._t

    @property
    def state(self) -> State:
        """The current particles (a shallow copy of the dict; tensors ``(P, ...)``)."""
        return dict(self._state)

    @property
    def log_weights(self) -> LogWeights:
        """The current normalised log-weights ``(P,)`` (uniform right after resampling)."""
        return LogWeights(self._lw)

    @property
    def log_evidence(self) -> float:
        """Accumulated log-evidence ``log p(y_{t0:t-1})`` of the observations so far."""
        return self._log_evidence

    def _checked(self, state: Any, method: str) -> State:
        where = f"model.{method}()"
        if not isinstance(state, Mapping) or not state:
            raise TypeError(f"{where} must return a non-empty dict of tensors, got {state!r:.80}")
        P = self.num_particles
        for key, value in state.items():
            if not isinstance(value, Tensor):
                raise TypeError(f"{where} returned state[{key!r}] of type {type(value).__name__}")
            if value.ndim < 1 or value.shape[0] != P:
                raise ValueError(
                    f"{where} returned state[{key!r}] of shape {tuple(value.shape)}; "
                    f"expected leading particle dimension P = {P}"
                )
        return dict(state)

    def step(self, observation: Any) -> StepResult:
        """Propagate, weight, estimate and (maybe) resample for one observation.

        Args:
            observation: whatever ``model.log_likelihood`` accepts for frame :attr:`t`, or a
                :class:`concurrent.futures.Future` of it: it is awaited only once the particles
                have been propagated (the propagation does not read it), so that it can be
                computed meanwhile.

        Returns:
            The step's :class:`StepResult`.

        Raises:
            DegenerateWeightsError: every particle has log-weight ``-inf``.
            InvalidWeightsError: some log-likelihood is NaN or ``+inf``.
            ValueError: the model returned tensors of the wrong shape.
        """
        t, P = self._t, self.num_particles
        state, lw_prev, uniform = self.state, self._lw, self._uniform
        observation = _Observation(observation)
        log_evidence = 0.0
        for k in range(self.num_stages):
            part = {"part": k} if self.partitioned else {}
            state = self._checked(
                self.model.propagate(state, t, self.generator, **part), "propagate"
            )
            for m in range(1, self.layers + 1):  # annealing: tempered weights, resample, diffuse
                ll = self._loglik(state, observation, t, part)
                lw = self.beta * ll if uniform else lw_prev + self.beta * ll
                anc = self.resampler(LogWeights(lw).normalized, P, self.generator)
                state, uniform = _select(state, anc), True
                scale = self.shrink**m
                state = self._checked(
                    self.model.diffuse(state, t, self.generator, scale, **part), "diffuse"
                )
            loglik = self._loglik(state, observation, t, part)
            lw = loglik if uniform else lw_prev + loglik
            try:
                weights = LogWeights(lw)
            except DegenerateWeightsError as err:
                raise DegenerateWeightsError(f"frame {t}: {err}") from err
            except InvalidWeightsError as err:
                raise InvalidWeightsError(f"frame {t}: model.log_likelihood(): {err}") from err
            log_evidence = log_evidence + (weights.log_mean if uniform else weights.log_sum)
            if k < self.num_stages - 1:  # resample between the stages of partitioned sampling
                anc = self.resampler(weights.normalized, P, self.generator)
                state, uniform = _select(state, anc), True
        estimate = self.model.estimate(state, ESTIMATORS[self.estimator](weights))
        ess, log_evidence, max_ll = torch.stack(
            [weights.ess, log_evidence, loglik.max().to(weights.lw.dtype)]
        ).tolist()

        resample = self.resample_every_frame or ess < self.ess_threshold * P
        ancestors = None
        if resample:
            ancestors = self.resampler(weights.normalized, P, self.generator)
            if not isinstance(ancestors, Tensor) or ancestors.shape != (P,):
                raise ValueError(f"resampler must return indices of shape ({P},)")
            state = _select(state, ancestors)
            new_lw = torch.full_like(weights.lw, -math.log(P))
        else:
            new_lw = weights.log_normalized

        self._state, self._lw, self._uniform = state, new_lw, resample
        self._t += 1
        self._log_evidence += log_evidence
        return StepResult(
            t=t,
            estimate=estimate,
            ess=ess,
            log_evidence=log_evidence,
            resampled=resample,
            ancestors=ancestors,
            max_log_likelihood=max_ll,
        )

    def _loglik(self, state: State, observation: _Observation, t: int, part: dict) -> Tensor:
        P = self.num_particles
        loglik = self.model.log_likelihood(state, observation.value(), t, **part)
        if not isinstance(loglik, Tensor) or loglik.shape != (P,):
            shape = tuple(loglik.shape) if isinstance(loglik, Tensor) else type(loglik).__name__
            raise ValueError(f"model.log_likelihood() must return shape ({P},), got {shape}")
        return loglik

    def iterate(self, observations: Iterable[Any]) -> Iterator[StepResult]:
        """Yield one :class:`StepResult` per observation, stepping lazily."""
        for observation in observations:
            yield self.step(observation)

    def run(self, observations: Iterable[Any]) -> list[StepResult]:
        """Step through all ``observations`` and return their results."""
        return list(self.iterate(observations))
