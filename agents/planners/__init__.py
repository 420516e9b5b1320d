"""Scripted planners: policies that compute the robot's command from the observation
(and the forecasts in it) without learned weights."""

import thor_sim.kernel_cache  # noqa: F401 - before any kernel: numba's cache keyed on every kernel file
