"""Validated rows snapped onto a time grid as one :class:`Recording` per recording name."""

from __future__ import annotations

import numpy as np
import pandas as pd

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.formats._rows import TrackRows, first_appearance_codes
from thor_sim.data.formats._tracklets import tracklets_from_rows
from thor_sim.data.model import TIME_STEP, Recording, TrackletSet
from thor_sim.data.vocab import AGENT_CLASSES, NO_ACTION


def snap_to_grid(
    time: np.ndarray, *, start: float, step: float, file: str, lines: np.ndarray
) -> np.ndarray:
    """Grid index (n,) int64 of each time on ``start + step * k``; off by > step/4 is an error."""
    k = np.rint((time - start) / step).astype(np.int64)
    off = np.abs(time - (start + k * step))
    bad = np.flatnonzero(off > step / 4)
    if len(bad):
        i = bad[0]
        raise DataError(
            f"time {fmt_num(time[i])} s is {off[i]:.4g} s off the {fmt_num(step)} s grid "
            f"starting at {fmt_num(start)} s (tolerance {fmt_num(step / 4)} s)",
            file=file,
            line=int(lines[i]),
            column="Time",
        )
    return k


def inferred_step(time: np.ndarray, *, file: str) -> float:
    """Median positive difference of the sorted distinct times [s]."""
    distinct = np.unique(time)
    if len(distinct) < 2:
        raise DataError(
            "cannot infer the sampling period from a single time stamp; need two or more",
            file=file,
        )
    return float(np.median(np.diff(distinct)))


def recordings_from_rows(rows: TrackRows, *, step: float | None) -> list[Recording]:
    """One :class:`Recording` per recording name (order of first appearance).

    Each recording's rows are snapped onto the grid ``t0 + step * k`` (``t0`` its first
    time; ``step`` inferred per recording when None); grid steps without a row are invalid
    (NaN positions, ``NO_ACTION``). Raises on two rows of one agent at one grid step and on
    an agent whose class changes within a recording.
    """
    file = rows.source
    rec_codes = first_appearance_codes(rows.recording)
    order = np.argsort(rec_codes, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(rec_codes))])
    recordings = []
    for r in range(len(bounds) - 1):
        sel = order[bounds[r] : bounds[r + 1]]
        time, lines = rows.time[sel], rows.line[sel]
        start = float(time.min())
        rec_step = inferred_step(time, file=file) if step is None else step
        k = snap_to_grid(time, start=start, step=rec_step, file=file, lines=lines)
        n_steps = int(k.max()) + 1
        agent_codes, agent_names = pd.factorize(rows.ag_id[sel])
        flat = agent_codes * n_steps + k
        by_slot = np.argsort(flat, kind="stable")
        repeated = np.flatnonzero(flat[by_slot][1:] == flat[by_slot][:-1])
        if len(repeated):
            first, second = by_slot[repeated[0]], by_slot[repeated[0] + 1]
            raise DataError(
                f"duplicate row: agent {str(agent_names[agent_codes[second]])!r} already has "
                f"a sample at time {fmt_num(time[first])} s (line {int(lines[first])}) in "
                f"recording {str(rows.recording[sel[0]])!r}",
                file=file,
                line=int(lines[second]),
                column="Time",
            )
        classes = rows.agent_class[sel]
        first_of_agent = np.unique(agent_codes, return_index=True)[1]
        agent_class = classes[first_of_agent]
        changed = np.flatnonzero(classes != agent_class[agent_codes])
        if len(changed):
            i = changed[0]
            raise DataError(
                f"agent {str(agent_names[agent_codes[i]])!r} changes class from "
                f"{AGENT_CLASSES[agent_class[agent_codes[i]]]!r} to "
                f"{AGENT_CLASSES[classes[i]]!r} within recording "
                f"{str(rows.recording[sel[0]])!r}",
                file=file,
                line=int(lines[i]),
            )
        n_agents = len(agent_names)
        positions = np.full((n_agents, n_steps, 2), np.nan)
        positions[agent_codes, k] = rows.position[sel]
        actions = np.full((n_agents, n_steps), NO_ACTION, dtype=np.int64)
        actions[agent_codes, k] = rows.action[sel]
        recordings.append(
            Recording(
                name=str(rows.recording[sel[0]]),
                scenario=str(rows.scenario[sel[0]]),
                source=file,
                times=np.round(start + rec_step * np.arange(n_steps), 6),
                ag_ids=tuple(str(a) for a in agent_names),
                agent_class=agent_class.astype(np.int64),
                positions=positions,
                valid=np.isfinite(positions).all(axis=2),
                actions=actions,
            )
        )
    return recordings


def tracklets_and_recordings(
    rows: TrackRows, *, format_label: str
) -> tuple[TrackletSet, list[Recording]]:
    """Validated tracklets of a tracklet file's rows (formats A and B) and the recordings
    rebuilt from them on the 0.4 s grid.

    Both views are always built, so a file is accepted or refused the same way whichever
    one is asked for (``data stats`` reads tracklets, the environment replays recordings).
    """
    tracklets = tracklets_from_rows(rows, format_label=format_label)
    return tracklets, recordings_from_rows(rows, step=TIME_STEP)
