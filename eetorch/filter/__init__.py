"""Generic bootstrap particle filter: log-weights, resampling, dynamics and the filter loop."""

from eetorch.filter.dynamics import first_order_predict, predictive_mean, second_order_predict
from eetorch.filter.resampling import (
    RESAMPLERS,
    Resampler,
    get_resampler,
    multinomial,
    residual,
    stratified,
    systematic,
)
from eetorch.filter.smc import ESTIMATORS, ParticleFilter, StateSpaceModel, StepResult
from eetorch.filter.weights import DegenerateWeightsError, InvalidWeightsError, LogWeights

__all__ = [
    "DegenerateWeightsError",
    "ESTIMATORS",
    "InvalidWeightsError",
    "LogWeights",
    "ParticleFilter",
    "RESAMPLERS",
    "Resampler",
    "StateSpaceModel",
    "StepResult",
    "first_order_predict",
    "get_resampler",
    "multinomial",
    "predictive_mean",
    "residual",
    "second_order_predict",
    "stratified",
    "systematic",
]
