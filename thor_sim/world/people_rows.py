"""Python-float views of the simulated people's tables, built on demand.

The compiled reactive step (:mod:`thor_sim.world.reactive_kernels`) writes only the
crowd's (P, T, 2) arrays and the physics reads them directly (Chipmunk vector views, see
:func:`thor_sim.world.space.vector_view`). What still reads ``[k][row] -> (x, y)``
Python floats (a person contact's position, the physics when no vector view can be made)
reads a :class:`SampleRows`: the recording index's own tuples wherever the simulated
table holds the logged value, fresh tuples of the simulated values elsewhere.

Units: positions [m], velocities [m/s].
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from typing import overload

import numpy as np


class SampleRows(Sequence[list[tuple[float, float]]]):
    """``rows[k][row] -> (x, y)``: sample ``k`` of a (P, T, 2) ``table`` as a list of P
    Python-float pairs, built at each access from the table as it is then.

    ``log`` (P, T, 2) is the logged table ``table`` started from and ``log_py`` its
    ``[k][row]`` tuples: entries equal to the log (NaN counts as equal to NaN) are the
    log's own tuple objects, so a view compares equal to a list the Python-float path
    built by writing the same entries into a copy of ``log_py``.
    """

    def __init__(
        self, table: np.ndarray, log: np.ndarray, log_py: list[list[tuple[float, float]]]
    ) -> None:
        self._table, self._log, self._log_py = table, log, log_py

    def __len__(self) -> int:
        return self._table.shape[1]

    @overload
    def __getitem__(self, k: int) -> list[tuple[float, float]]: ...

    @overload
    def __getitem__(self, k: slice) -> list[list[tuple[float, float]]]: ...

    def __getitem__(
        self, k: int | slice
    ) -> list[tuple[float, float]] | list[list[tuple[float, float]]]:
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        now, logged = self._table[:, k], self._log[:, k]  # (P, 2); IndexError past the end
        entries = list(self._log_py[k])
        differs = (now != logged) & ~(np.isnan(now) & np.isnan(logged))
        rows = np.flatnonzero(differs.any(axis=1))
        for row, xy in zip(rows.tolist(), now[rows].tolist(), strict=True):
            entries[row] = (xy[0], xy[1])
        return entries

    def __iter__(self) -> Iterator[list[tuple[float, float]]]:
        return (self[k] for k in range(len(self)))

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, (list, SampleRows)):
            return NotImplemented
        return len(self) == len(other) and all(a == b for a, b in zip(self, other, strict=True))

    __hash__ = None  # type: ignore[assignment]
