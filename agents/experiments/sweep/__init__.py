"""Predictors × policies evaluation sweeps over a fixed, seeded episode set.

Modules, in dependency order:

- :mod:`agents.experiments.sweep.config`: the sweep file schema and the lazy task list;
- :mod:`agents.experiments.sweep.identity`: fingerprint digests and provenance;
- :mod:`agents.experiments.sweep.preflight`: resolve every name, parameter, data file and the env
  before any episode runs;
- :mod:`agents.experiments.sweep.store`: the output directory (lock, durable records, fingerprint
  checks, ``--fresh``);
- :mod:`agents.experiments.sweep.backends`: in-process, process pool and Ray execution;
- :mod:`agents.experiments.sweep.summary`: per-cell aggregates and ``summary.csv``;
- :mod:`agents.experiments.sweep.run`: :func:`run_sweep` and :func:`check_sweep`.

The report (report.md, plots, GIF) is written by :mod:`agents.experiments.report` from a
:class:`SweepResult`. Each finished episode is appended to ``OUT/episodes.jsonl`` at once
with its fingerprint; a rerun reuses only records whose fingerprint matches, and refuses
an ``OUT`` holding records of another configuration.
"""

from agents.experiments.sweep.config import (
    EpisodeTask,
    GifSpec,
    PolicyEntry,
    SweepConfig,
    SweepError,
    load_sweep,
    parse_sweep,
)
from agents.experiments.sweep.run import (
    CheckResult,
    SweepInterrupted,
    SweepResult,
    check_sweep,
    run_sweep,
)
from agents.experiments.sweep.store import read_records

__all__ = [
    "CheckResult",
    "EpisodeTask",
    "GifSpec",
    "PolicyEntry",
    "SweepConfig",
    "SweepError",
    "SweepInterrupted",
    "SweepResult",
    "check_sweep",
    "load_sweep",
    "parse_sweep",
    "read_records",
    "run_sweep",
]
