"""Compatibility names: the protocol and the registry, from their own modules.

Import from :mod:`predictors.protocol` and :mod:`predictors.registry` instead.
"""

from predictors.protocol import N_GLOBAL_ACTIONS, Forecast, ObservedBatch, Predictor
from predictors.registry import BUILTIN_PREDICTORS, available_predictors, get_predictor

__all__ = [
    "BUILTIN_PREDICTORS",
    "N_GLOBAL_ACTIONS",
    "Forecast",
    "ObservedBatch",
    "Predictor",
    "available_predictors",
    "get_predictor",
]
