"""Validated rows grouped into fixed-length tracklets (:class:`TrackletSet`).

Refuses duplicate rows, wrong lengths, missing positions, millimetres, backward or
irregular time, a tracklet changing agent, recording or class, and copied tracklets.
"""

from __future__ import annotations

from typing import Final

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.formats._columns import check_finite, check_metres, check_no_nan_positions
from thor_sim.data.formats._rows import TrackRows
from thor_sim.data.model import TIME_STEP, TRACKLET_LENGTH, TrackletSet, velocities_from_positions
from thor_sim.data.vocab import AGENT_CLASSES

TIME_RTOL: Final[float] = 1e-3
"""Relative tolerance on a tracklet's time steps being equal (and equal to 0.4 s)."""


def tracklets_from_rows(
    rows: TrackRows,
    *,
    length: int = TRACKLET_LENGTH,
    step: float | None = TIME_STEP,
    format_label: str = "the file",
) -> TrackletSet:
    """Group rows by ``tracklet_key`` (file order within each tracklet) and validate.

    Checks: no duplicate (tracklet, time) rows, exactly ``length`` rows per tracklet, no NaN
    positions, metres, strictly forward and regular time steps equal to ``step`` [s] (when
    given), one agent / recording / agent class per tracklet, and no tracklet repeating
    another's times and positions (a copy under a new id). Velocities follow
    ``velocities_from_positions``.
    """
    assert rows.tracklet_key is not None and rows.tracklet_id is not None
    file, key, time, lines = rows.source, rows.tracklet_key, rows.time, rows.line
    check_finite(time, file=file, lines=lines, column="Time")
    check_metres(rows.position, file=file, lines=lines)
    # Duplicate rows: same tracklet, same time.
    order = np.lexsort((time, key))
    same = (key[order][1:] == key[order][:-1]) & (time[order][1:] == time[order][:-1])
    if same.any():
        pairs = np.stack([order[:-1][same], order[1:][same]], axis=1)
        pairs.sort(axis=1)
        first, second = pairs[np.argmin(pairs[:, 1])]
        raise DataError(
            f"duplicate row: tracklet {rows.tracklet_id[second]} already has time "
            f"{fmt_num(time[second])} s at line {int(lines[first])}",
            file=file,
            line=int(lines[second]),
            column="Time",
        )
    counts = np.bincount(key)
    wrong = np.flatnonzero(counts != length)
    if len(wrong):
        k = int(wrong[0])
        first_row = int(np.flatnonzero(key == k)[0])
        raise DataError(
            f"tracklet {rows.tracklet_id[first_row]} has {counts[k]} rows, expected {length}",
            file=file,
            line=int(lines[first_row]),
            column="tracklet_id",
        )
    index = np.argsort(key, kind="stable").reshape(len(counts), length)  # (N, L) row numbers
    check_no_nan_positions(rows.position, file=file, lines=lines)
    times = time[index]
    steps = np.diff(times, axis=1)
    backward = steps <= 0
    if backward.any():
        n, k = np.argwhere(backward)[0]
        raise DataError(
            f"time goes backward in tracklet {rows.tracklet_id[index[n, 0]]}: "
            f"{fmt_num(times[n, k + 1])} s after {fmt_num(times[n, k])} s; expected "
            "increasing times",
            file=file,
            line=int(lines[index[n, k + 1]]),
            column="Time",
        )
    typical = np.median(steps, axis=1, keepdims=True)
    irregular = np.abs(steps - typical) > TIME_RTOL * typical
    if irregular.any():
        n, k = np.argwhere(irregular)[0]
        raise DataError(
            f"irregular time step {steps[n, k]:.6g} s in tracklet "
            f"{rows.tracklet_id[index[n, 0]]} (its other steps are {typical[n, 0]:.6g} s); "
            "expected a regular sampling period",
            file=file,
            line=int(lines[index[n, k + 1]]),
            column="Time",
        )
    if step is not None:
        off_rate = np.flatnonzero(np.abs(typical[:, 0] - step) > TIME_RTOL * step)
        if len(off_rate):
            n = off_rate[0]
            raise DataError(
                f"tracklet {rows.tracklet_id[index[n, 0]]} is sampled every "
                f"{typical[n, 0]:.6g} s; {format_label} holds tracklets sampled every "
                f"{fmt_num(step)} s (resample the data to {fmt_num(step)} s first)",
                file=file,
                line=int(lines[index[n, 1]]),
                column="Time",
            )
    for name, values in (
        ("ag_id", rows.ag_id),
        ("recording", rows.recording),
        ("agent class", rows.agent_class),
    ):
        per_step = values[index]
        changes = per_step != per_step[:, :1]
        if changes.any():
            n, k = np.argwhere(changes)[0]
            before, after = per_step[n, 0], per_step[n, k]
            if name == "agent class":
                before, after = AGENT_CLASSES[before], AGENT_CLASSES[after]
            raise DataError(
                f"tracklet {rows.tracklet_id[index[n, 0]]} changes {name} from "
                f"{str(before)!r} to {str(after)!r}; expected one value per tracklet",
                file=file,
                line=int(lines[index[n, k]]),
            )
    positions = rows.position[index]
    _check_copies(rows, index, times, positions)
    head = index[:, 0]
    return TrackletSet(
        positions=positions,
        velocities=velocities_from_positions(positions, times),
        times=times,
        actions=rows.action[index],
        agent_class=rows.agent_class[head],
        ag_id=np.array(rows.ag_id[head], dtype=object),
        recording=np.array(rows.recording[head], dtype=object),
        tracklet_id=rows.tracklet_id[head],
        scenario=np.array(rows.scenario[head], dtype=object),
    )


def _check_copies(
    rows: TrackRows, index: np.ndarray, times: np.ndarray, positions: np.ndarray
) -> None:
    """Refuse a tracklet (rows ``index`` (N, L)) repeating another's times and positions
    (N, L, 2) in the same recording or of the same agent (a copy under a new id; the same
    agent's copy lands in a new run of a format-B file, hence the second key)."""
    content = np.concatenate([times, positions.reshape(len(index), -1)], axis=1)
    head = index[:, 0]
    for label in (rows.recording, rows.ag_id):
        group = pd.factorize(label[head])[0].astype(np.float64)
        keyed = np.concatenate([group[:, None], content], axis=1)
        _, first_of, inverse = np.unique(keyed, axis=0, return_index=True, return_inverse=True)
        original = first_of[inverse.ravel()]
        copies = np.flatnonzero(original != np.arange(len(index)))
        if len(copies):
            n, m = copies[0], original[copies[0]]
            raise DataError(
                f"tracklet {rows.tracklet_id[head[n]]} repeats tracklet "
                f"{rows.tracklet_id[head[m]]} (line {int(rows.line[head[m]])}): same times and "
                "positions under another id; each tracklet must appear once",
                file=rows.source,
                line=int(rows.line[head[n]]),
                column="tracklet_id",
            )
