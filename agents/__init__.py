"""Robot policies for ``ThorSim/WarehouseNav-v1`` and the experiments that evaluate them.

The package is a set of rooms, each with one idea, imported in this order only (a room
imports nothing from a room after it; ``tests/test_architecture.py`` checks it):

- :mod:`agents.protocol`: the ``predict()`` contract every policy follows, robot limits.
- :mod:`agents.planners`: scripted planners (goal seeker, ``predictive-sampler``,
  ``predictive-mpc``).
- :mod:`agents.models`: the torch networks a loaded policy runs.
- :mod:`agents.policy_files`: policy files on disk ↔ policy objects, without unpickling.
- :mod:`agents.registry`: names, paths and plugins → policy objects.
- :mod:`agents.episodes`: a seeded episode set and one episode run.
- :mod:`agents.training`: training policies with stable-baselines3.
- :mod:`agents.experiments`: sweeps, paired comparisons and their reports.
"""
