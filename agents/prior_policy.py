"""Deprecated location of :mod:`agents.models.prior_policy`, kept importable so that policy
files pickled by earlier versions load with ``--trust-pickle``. Import from
:mod:`agents.models.prior_policy`."""

from agents.models.prior_policy import GoalPriorPolicy, ReferencePriorPolicy

__all__ = ["GoalPriorPolicy", "ReferencePriorPolicy"]
