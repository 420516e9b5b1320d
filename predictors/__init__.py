"""Trajectory and action predictors behind one protocol (:mod:`predictors.protocol`).

Modules, dependencies pointing down:

* :mod:`~predictors.protocol` — ``ObservedBatch`` in, ``Forecast`` out, the ``Predictor``
  protocol; imports no implementation.
* :mod:`~predictors.baselines` — ``none``, ``oracle``, ``cvm``, ``cvm-mean``, ``cvm-gauss``.
* :mod:`~predictors.specs` — the transformer family's specs and sizes (no torch).
* :mod:`~predictors.transformer` — the torch network; :mod:`~predictors.inference` — its
  forward without torch, used for every forecast (compiled: :mod:`~predictors.fused_forward`,
  :mod:`~predictors.fused_kernels`); :mod:`~predictors.learned` — the trained model
  behind the protocol.
* :mod:`~predictors.training`, :mod:`~predictors.checkpoint`, :mod:`~predictors.defaults`
  (creates the default checkpoints), :mod:`~predictors.metrics`, :mod:`~predictors.cv`.
* :mod:`~predictors.registry` — names → predictors (:func:`get_predictor`); never trains.

Torch is imported only when a transformer is used.
"""

import thor_sim.kernel_cache  # noqa: F401 - before any kernel: numba's cache keyed on every kernel file
from predictors.protocol import Forecast, ObservedBatch, Predictor
from predictors.registry import available_predictors, get_predictor

__all__ = ["Forecast", "ObservedBatch", "Predictor", "available_predictors", "get_predictor"]
