"""Deprecated location of :mod:`agents.models.extractor`, kept importable so that policy
files pickled by earlier versions load with ``--trust-pickle``. Import from
:mod:`agents.models.extractor`."""

from agents.models.extractor import PeopleSetExtractor

__all__ = ["PeopleSetExtractor"]
