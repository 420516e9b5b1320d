"""Trajectory and action predictors behind one protocol (:mod:`predictors.base`).

Untrained baselines (``cvm``, ``cvm-mean``, ``cvm-gauss``, ``oracle``, ``none``) and the
paper's transformer family (``tf``, ``tf-agent``, ``tf-action``, ``tf-agent-action``,
``act``, ``mtl-agent``, ``mtl-action``, ``mtl-agent-action``), resolved by
:func:`get_predictor`. Torch is imported only when a transformer is used.
"""

from predictors.base import (
    Forecast,
    ObservedBatch,
    Predictor,
    available_predictors,
    get_predictor,
)

__all__ = ["Forecast", "ObservedBatch", "Predictor", "available_predictors", "get_predictor"]
