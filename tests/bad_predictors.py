"""Wrong predictors for the forecast-contract tests: each breaks one rule (or is slow).

:data:`BAD` maps a case name to a factory; :data:`PLUGIN_SOURCE` is the same set as a
plugin module a subprocess can import (``bad_plugin:make_<case>``).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from predictors.protocol import Forecast, ObservedBatch

H, A = 12, 14


class Wrong:
    """cvm-like predictor whose output is transformed by ``make(batch, cvm_positions)``."""

    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def __init__(
        self,
        make: Callable[[ObservedBatch, np.ndarray], Any],
        *,
        name: str = "wrong",
        pred_len: int = H,
        predicts_trajectory: bool = True,
        predicts_actions: bool = False,
        horizon: int = H,
    ) -> None:
        self.make = make
        self.name = name
        self.pred_len = pred_len
        self.predicts_trajectory = predicts_trajectory
        self.predicts_actions = predicts_actions
        self.horizon = horizon

    def predict(self, batch: ObservedBatch) -> Any:
        last = batch.positions[:, -1]
        step = last - batch.positions[:, -2]
        k = np.arange(1, self.horizon + 1, dtype=np.float64)
        return self.make(batch, last[:, None] + k[None, :, None] * step[:, None])


def _probs(b: int, value: float = 1.0 / A, horizon: int = H) -> np.ndarray:
    return np.full((b, horizon, A), value)


def _raise(batch: ObservedBatch, pos: np.ndarray) -> Any:
    raise RuntimeError("model exploded")


def _slow(batch: ObservedBatch, pos: np.ndarray) -> Forecast:
    time.sleep(0.08)
    return Forecast(positions=pos)


def _fast_nan(batch: ObservedBatch, pos: np.ndarray) -> Forecast:
    speed = np.hypot(*batch.velocities[:, -1].T)
    out = pos.copy()
    out[speed > np.median(speed)] = np.nan  # the hard people get no forecast
    return Forecast(positions=out)


def _horizon(h: int, **kw: Any) -> Callable[[], Wrong]:
    return lambda: Wrong(lambda b, p: Forecast(positions=p), horizon=h, **kw)


def _probs_horizon(h: int) -> Callable[[], Wrong]:
    return lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b), horizon=h)),
        horizon=h,
        predicts_actions=True,
    )


BAD: dict[str, Callable[[], Any]] = {
    # horizons: the env strides its observation slots by them without the contract
    "horizon_8": _horizon(8),
    "horizon_20": _horizon(20),
    "horizon_100": _horizon(100),
    "horizon_5000": _horizon(5000),
    "horizon_20_with_probs": _probs_horizon(20),
    "declared_8": _horizon(8, pred_len=8),
    "declared_20": _horizon(20, pred_len=20),
    # dtypes
    "float16": lambda: Wrong(lambda b, p: Forecast(positions=p.astype(np.float16))),
    "int_positions": lambda: Wrong(lambda b, p: Forecast(positions=p.astype(np.int64))),
    "float16_probs": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b)).astype(np.float16)),
        predicts_actions=True,
    ),
    # non-finite / absurd positions
    "all_nan": lambda: Wrong(lambda b, p: Forecast(positions=np.full_like(p, np.nan))),
    "all_inf": lambda: Wrong(lambda b, p: Forecast(positions=np.full_like(p, np.inf))),
    "one_nan": lambda: Wrong(
        lambda b, p: Forecast(positions=np.where(np.arange(H)[None, :, None] == 5, np.nan, p))
    ),
    "nan_for_fast_people": lambda: Wrong(_fast_nan),
    "finite_without_trajectory": lambda: Wrong(
        lambda b, p: Forecast(positions=p), predicts_trajectory=False
    ),
    # action probabilities
    "negative_probs": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b), -5.0)),
        predicts_actions=True,
    ),
    "probs_sum_2": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b), 2.0 / A)),
        predicts_actions=True,
    ),
    "nan_probs": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b), np.nan)),
        predicts_actions=True,
    ),
    "actions_without_probs": lambda: Wrong(
        lambda b, p: Forecast(positions=p), predicts_actions=True
    ),
    "probs_without_actions": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b)))
    ),
    # wrong types and sizes
    "returns_none": lambda: Wrong(lambda b, p: None),
    "bare_ndarray": lambda: Wrong(lambda b, p: p),
    "returns_list": lambda: Wrong(lambda b, p: p.tolist()),
    "list_positions": lambda: Wrong(lambda b, p: Forecast(positions=p.tolist())),
    "tuple_forecast": lambda: Wrong(lambda b, p: (p, None)),
    "one_person_short": lambda: Wrong(lambda b, p: Forecast(positions=p[:-1])),
    "one_person_extra": lambda: Wrong(lambda b, p: Forecast(positions=np.concatenate([p, p[:1]]))),
    "probs_one_short": lambda: Wrong(
        lambda b, p: Forecast(positions=p, action_probs=_probs(len(b))[:-1]),
        predicts_actions=True,
    ),
    "three_coordinates": lambda: Wrong(
        lambda b, p: Forecast(positions=np.concatenate([p, p[..., :1]], axis=2))
    ),
    "raises": lambda: Wrong(_raise),
}
"""Each breaks the contract: refused with a one-line ForecastContractError."""

IMPLAUSIBLE: dict[str, Callable[[], Any]] = {
    "huge_1e200": lambda: Wrong(lambda b, p: Forecast(positions=np.full_like(p, 1e200))),
    "times_1000": lambda: Wrong(lambda b, p: Forecast(positions=p * 1000.0)),
}
"""Finite but absurd: counted and warned about, never refused."""

SLOW: dict[str, Callable[[], Any]] = {"slow": lambda: Wrong(_slow)}
"""Within the contract but slow: a preflight warning."""


PLUGIN_SOURCE = """
import numpy as np
from predictors.protocol import Forecast


class _Base:
    name = "plugin-bad"
    pred_len = 12
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = False
    needs_agent_class = False
    needs_future = False
    horizon = 12

    def positions(self, batch):
        last = batch.positions[:, -1]
        step = last - batch.positions[:, -2]
        k = np.arange(1, self.horizon + 1, dtype=np.float64)
        return last[:, None] + k[None, :, None] * step[:, None]


class Horizon8(_Base):
    horizon = 8

    def predict(self, batch):
        return Forecast(positions=self.positions(batch))


class Horizon100(Horizon8):
    horizon = 100


class Horizon5000(Horizon8):
    horizon = 5000


class Horizon20Probs(_Base):
    horizon = 20
    predicts_actions = True

    def predict(self, batch):
        probs = np.full((len(batch), 20, 14), 1.0 / 14)
        return Forecast(positions=self.positions(batch), action_probs=probs)


class Declared8(Horizon8):
    pred_len = 8


class NoReturn(_Base):
    def predict(self, batch):
        Forecast(positions=self.positions(batch))


class BareArray(_Base):
    def predict(self, batch):
        return self.positions(batch)


class Float16(_Base):
    def predict(self, batch):
        return Forecast(positions=self.positions(batch).astype(np.float16))


class Times1000(_Base):
    def predict(self, batch):
        return Forecast(positions=self.positions(batch) * 1000.0)


class Raises(_Base):
    def predict(self, batch):
        raise RuntimeError("model exploded")


class NaNInWorkers(_Base):
    def predict(self, batch):
        import multiprocessing

        out = self.positions(batch)
        if multiprocessing.parent_process() is not None:  # only in a training shard
            out[:] = np.nan
        return Forecast(positions=out)


class FastNaN(_Base):
    calls = 0

    def predict(self, batch):
        out = self.positions(batch)
        type(self).calls += 1
        if type(self).calls > 8:  # passes the probe (up to 6 calls) and the first steps
            out[0] = np.nan
        return Forecast(positions=out)
"""
"""A plugin module (write it as ``bad_plugin.py``) with the crash-prone cases."""
