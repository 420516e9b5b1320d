"""File-format adapters, one module per format.

- :mod:`~thor_sim.data.formats.act` — format A, THÖR-MAGNI Act processed tracklets
  (also written by :func:`write_act`);
- :mod:`~thor_sim.data.formats.lhmp` — format B, LHMP-challenge tracklets;
- :mod:`~thor_sim.data.formats.runs` — format C, per-run tracks + ``QTM_frames_actions.csv``.
- :mod:`~thor_sim.data.formats.tracks` — format D, plain continuous tracks (``time, id, x, y``,
  optional ``action``, ``class``).

Each adapter exposes ``NAME``, ``LABEL``, ``REQUIRED_COLUMNS``, ``matches(header)``,
``read_rows(path)`` and ``read_recordings(path)`` (C, D) or ``read_file(path)`` (A, B).
Use :mod:`thor_sim.data.loaders` rather than the adapters directly.

Shared by the adapters: ``_csv`` (reading the CSV table), ``_columns`` (per-column checks),
``_rows`` (the validated per-row arrays), ``_tracklets`` (rows to tracklets) and
``_recordings`` (rows to recordings on a time grid).
"""

from __future__ import annotations

from thor_sim.data.formats.act import write_act

__all__ = ["write_act"]
