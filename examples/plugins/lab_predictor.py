"""A custom predictor (and a custom metric) for thor-sim, loaded as a plugin.

Use it by naming ``lab_predictor:DampedVelocity`` wherever a predictor is accepted, from
this directory (or with it on ``PYTHONPATH``)::

    thor-sim evaluate sweep.yaml --workers 2
    gymnasium.make("ThorSim/WarehouseNav-v1", predictor="lab_predictor:DampedVelocity")

The module also registers the metric ``final_goal_distance``: importing the plugin (which
every sweep worker does) adds it to every episode report, ``summary.csv`` and
``report.md``.

``DampedVelocity`` is a plugin because it is defined in your own file (not an installed
package) and has ``predict``. Naming a module imports it, so its top-level code (here the
metric registration) runs; only a plugin is then called.
"""

from __future__ import annotations

import numpy as np

from predictors.protocol import Forecast, ObservedBatch
from thor_sim.metrics import EpisodeLog, register_metric


class DampedVelocity:
    """Constant velocity whose speed decays by ``damping`` per 0.4 s step: people slow
    down rather than walk on forever (a toy; it shows the protocol).

    The Predictor protocol (``predictors.protocol.Predictor``): the attributes below and
    ``predict(batch) -> Forecast`` for a whole batch in one call.
    """

    name = "damped-velocity"
    pred_len = 12  # the env's forecast horizon: 12 x 0.4 s
    predicts_trajectory = True
    predicts_actions = False
    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def __init__(self, damping: float = 0.9) -> None:
        if not 0.0 < damping <= 1.0:
            raise ValueError(f"damping must be in (0, 1], got {damping}")
        self.damping = float(damping)

    def predict(self, batch: ObservedBatch) -> Forecast:
        """(B, 12, 2) future positions [m] from the last observed position and velocity."""
        last = batch.positions[:, -1]  # (B, 2) [m]
        velocity = batch.velocities[:, -1]  # (B, 2) [m/s]
        steps = np.cumsum(self.damping ** np.arange(1, self.pred_len + 1)) * batch.dt  # (T,) [s]
        return Forecast(positions=last[:, None, :] + steps[None, :, None] * velocity[:, None, :])


@register_metric("final_goal_distance")
def final_goal_distance(log: EpisodeLog) -> float:
    """Distance from the robot's last position to the goal [m] (0 when reached)."""
    return float(np.hypot(*(log.robot_positions[-1] - log.goal)))
