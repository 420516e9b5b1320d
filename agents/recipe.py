"""Deprecated location of :mod:`agents.training.recipe`'s learning-rate schedule, kept
importable so that policy files pickled by earlier versions load with ``--trust-pickle``.
Import from :mod:`agents.training.recipe`."""

from agents.training.recipe import LinearSchedule

__all__ = ["LinearSchedule"]
