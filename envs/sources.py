"""Data sources for the environment: layouts and recordings, loaded once per process."""

from __future__ import annotations

import fnmatch
import functools
import logging
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from thor_sim.data.errors import DataError, fmt_num
from thor_sim.data.model import OBSERVATION_LENGTH, TIME_STEP, Recording
from thor_sim.data.vocab import NO_ACTION
from thor_sim.world.layout import DEFAULT_LAYOUT_NAME, Layout, default_layout
from thor_sim.world.layout_io import load_layout
from thor_sim.world.occupancy import AUTO_LAYOUT, auto_layout, warn_obstacle_overlap

if TYPE_CHECKING:
    from envs.config import EnvConfig

logger = logging.getLogger(__name__)

OUTSIDE_MARGIN: Final[float] = 1.0
"""Logged positions may lie this far outside the layout's walls [m] (tracking noise,
people in doorways); farther out, the data does not belong to the layout."""


def get_layout(
    path: str | None,
    data: str | None = None,
    scene_recordings: Sequence[Recording] | None = None,
) -> Layout:
    """The layout the env replays ``data`` in.

    ``path`` is a layout file, a map YAML (ROS ``map_server`` or THÖR-MAGNI, see
    :mod:`thor_sim.world.occupancy`) or ``"auto"`` (a walled box around the recordings).
    A bare name (``thor_magni``) is a shipped layout. Without a layout, the built-in data
    (``data`` None) uses the shipped THÖR-MAGNI lab layout, a data set directory (``data
    generate --out D``, its ``recordings/``) the layout of its manifest, and other external
    data ``auto``, with a logged warning saying so. For file data, a
    warning counts the logged samples that fall inside the layout's obstacles.
    ``scene_recordings`` (recordings built in code) take the place of ``data`` for ``auto``.
    Both built-in splits (``builtin:train``, ``builtin:eval``) are the built-in data here.
    """
    if scene_recordings is not None:
        if path == AUTO_LAYOUT:
            return auto_layout(scene_recordings)
        return _file_layout(path, None)
    if path == AUTO_LAYOUT:  # a box around the data's own recordings (a split's, too)
        return _file_layout(path, data)
    return _file_layout(path, _external(data))


MIN_STEPS: Final[int] = OBSERVATION_LENGTH + 1
"""Fewest grid samples a replayed recording needs (the first episode step is the 8th)."""


def _external(data: str | None) -> str | None:
    """``data``, or None when it names the built-in data (a split's name; None itself):
    every built-in split replays in the shipped layout."""
    from thor_sim.data.builtin import builtin_split

    return None if builtin_split(data, default="eval") is not None else data


def _data_set_layout(data: str | None) -> str | None:
    """The layout named by the manifest of the data set ``data`` (None without one)."""
    if data is None:
        return None
    from thor_sim.data.dataset import data_set_layout

    return data_set_layout(data)


def layout_file(path: str | None, data: str | None) -> Path | None:
    """The layout file :func:`get_layout` reads for ``env.layout`` ``path`` and ``env.data``
    ``data`` (a shipped name resolved to its file; the data set's manifest layout when
    ``path`` is None), or None for ``auto``."""
    from thor_sim.world.layout import layout_path
    from thor_sim.world.layout_io import resolve_layout_path

    data = _external(data)
    if path is None:
        path = _data_set_layout(data) if data is not None else None
        if path is None:
            return None if data is not None else layout_path()
    return None if path == AUTO_LAYOUT else resolve_layout_path(path)


@functools.lru_cache(maxsize=8)
def _file_layout(path: str | None, data: str | None) -> Layout:
    if path is None and data is None:
        return default_layout()
    if path is None and _data_set_layout(data) is not None:
        named = _data_set_layout(data)
        logger.info("%s: replaying in the data set's layout %r (its manifest)", data, named)
        layout = default_layout() if named == DEFAULT_LAYOUT_NAME else load_layout(str(named))
        warn_obstacle_overlap(get_recordings(data), layout)
        return layout
    if path is None:
        layout = auto_layout(get_recordings(data))
        x0, y0, x1, y1 = layout.bounds
        logger.warning(
            "%s: no layout given for external data: using layout 'auto', a walled box "
            "x %s..%s m, y %s..%s m around the logged positions with no obstacles; pass "
            "env.layout (a layout or map YAML) to replay the people in their room",
            data,
            fmt_num(x0),
            fmt_num(x1),
            fmt_num(y0),
            fmt_num(y1),
        )
        return layout
    if path == AUTO_LAYOUT:
        return auto_layout(get_recordings(data))
    layout = load_layout(path)
    if data is not None:
        warn_obstacle_overlap(get_recordings(data), layout)
    return layout


def layout_source(path: str | None, data: str | None) -> str:
    """What :func:`get_layout` uses: ``"default"`` (the shipped layout), ``"auto"`` or
    ``"file"`` (a layout file or shipped name, or the data set's manifest layout)."""
    data = _external(data)
    if path is None:
        if data is None:
            return "default"
        return "file" if _data_set_layout(data) is not None else AUTO_LAYOUT
    return AUTO_LAYOUT if path == AUTO_LAYOUT else "file"


def has_action_labels(recordings: Sequence[Recording]) -> bool:
    """True when any logged step of ``recordings`` carries an action label."""
    return any(bool(np.any(rec.actions != NO_ACTION)) for rec in recordings)


def check_action_labels(
    predictor_name: str, needs_actions: bool, recordings: Sequence[Recording], data: str | None
) -> None:
    """Refuse an action-conditioned predictor on data without any action label.

    Raises:
        DataError: naming the predictor and the data.
    """
    if not needs_actions or has_action_labels(recordings):
        return
    where = "the recordings given" if data is None else f"data {data}"
    raise DataError(
        f"predictor {predictor_name!r} observes action labels, but {where} has no action "
        "labels (format B / LHMP files carry none, their actions are unknown); use a "
        "predictor that does not need actions (e.g. cvm, tf, tf-agent, mtl-agent)"
    )


@functools.lru_cache(maxsize=8)
def get_recordings(path: str | None) -> tuple[Recording, ...]:
    """Recordings on the 0.4 s grid from ``path``: a split of the built-in synthetic
    warehouse by name (``builtin:train``, ``builtin:eval``; None = ``builtin:eval``) or a path.

    Recordings at a higher rate (e.g. 100 Hz format C runs) are resampled with the
    published pipeline. Raises :class:`DataError` when none are found or for an unknown
    ``builtin:`` name.
    """
    from thor_sim.data.builtin import builtin_split, default_recordings

    split = builtin_split(path, default="eval")
    if split is not None:
        recordings = list(default_recordings(split))
    else:
        from thor_sim.data.loaders import load_recordings
        from thor_sim.data.processing import resample_recording

        recordings = []
        for rec in load_recordings(Path(path)):
            if rec.dt < TIME_STEP * 0.99:
                rec = resample_recording(rec)
            recordings.append(rec)
    if not recordings:
        raise DataError("no recordings found", file=str(path))
    for rec in recordings:
        if rec.n_steps < MIN_STEPS:
            raise DataError(
                f"recording {rec.name!r} has {rec.n_steps} samples on the "
                f"{fmt_num(TIME_STEP)} s grid ({fmt_num(round(rec.duration, 3))} s); the "
                f"environment needs at least {MIN_STEPS} (a {OBSERVATION_LENGTH}-step "
                "history and one step to act)",
                file=rec.source,
            )
        if abs(rec.dt - TIME_STEP) > 1e-6:
            raise DataError(
                f"recording {rec.name!r} has step {rec.dt:.4f} s; the environment needs "
                f"{fmt_num(TIME_STEP)} s",
                file=rec.source,
            )
    return tuple(recordings)


def check_inside_layout(
    recordings: Sequence[Recording],
    layout: Layout,
    *,
    margin: float = OUTSIDE_MARGIN,
    refuse: bool = True,
) -> None:
    """Refuse recordings with logged positions more than ``margin`` [m] outside the layout.

    People replayed outside the walls would never meet the robot, so the episode's numbers
    would describe an empty room. The message counts the offending samples, agents and
    recordings and names the first one (recording, agent, time, position). With
    ``refuse=False`` (programmatic scenes built in code) it is logged as a warning instead.
    """
    xmin, ymin, xmax, ymax = layout.bounds
    n_samples, agents, names = 0, 0, []
    first: tuple[Recording, int, int] | None = None
    for rec in recordings:
        pos = rec.positions
        with np.errstate(invalid="ignore"):
            outside = rec.valid & (
                (pos[..., 0] < xmin - margin)
                | (pos[..., 0] > xmax + margin)
                | (pos[..., 1] < ymin - margin)
                | (pos[..., 1] > ymax + margin)
            )
        if not outside.any():
            continue
        n_samples += int(outside.sum())
        agents += int(outside.any(axis=1).sum())
        names.append(rec.name)
        if first is None:
            agent, step = np.argwhere(outside)[0]
            first = (rec, int(agent), int(step))
    if first is None:
        return
    rec, agent, step = first
    x, y = rec.positions[agent, step]
    error = DataError(
        f"{n_samples} logged positions of {agents} agents in {len(names)} recordings lie more "
        f"than {fmt_num(margin)} m outside layout {layout.name!r} (x {fmt_num(xmin)}.."
        f"{fmt_num(xmax)} m, y {fmt_num(ymin)}..{fmt_num(ymax)} m); first: recording "
        f"{rec.name!r}, agent {rec.ag_ids[agent]!r} at t = {fmt_num(rec.times[step])} s, "
        f"({fmt_num(round(float(x), 3))}, {fmt_num(round(float(y), 3))}) m. The data does not "
        "belong to this layout: pass the layout it was recorded in",
        file=rec.source,
    )
    if refuse:
        raise error
    logger.warning("%s", error)


def _available(recordings: Sequence[Recording]) -> str:
    """The recordings' names for an error message (the first 20, then a count)."""
    names = [r.name for r in recordings]
    shown = names[:20] + (["..."] if len(names) > 20 else [])
    return f"available: {shown}" + (f" ({len(names)} in all)" if len(names) > 20 else "")


def find_recording(recordings: Sequence[Recording], name: str, key: str = "recording") -> Recording:
    """The recording called ``name``; the error names ``key`` and lists the available names."""
    for rec in recordings:
        if rec.name == name:
            return rec
    hint = " (a list is written [a, b])" if "," in name else ""
    raise DataError(f"{key}: unknown recording {name!r}{hint}; {_available(recordings)}")


def select_recordings(
    recordings: Sequence[Recording],
    selection: str | Sequence[str] | None,
    key: str = "recording",
) -> tuple[Recording, ...]:
    """The recordings a ``recording`` selection names, in ``recordings``' order.

    ``selection``: None (all of them), a name, a glob pattern (an entry with one of
    :data:`envs.selection.RECORDING_WILDCARDS`, matched case-sensitively; a name equal to it
    matches too) or a list of names and patterns (their union). A name not present or a
    pattern matching nothing is a :class:`DataError` naming ``key`` (``recording[i]`` in a
    list), the entry and the available recordings.
    """
    from envs.selection import RECORDING_WILDCARDS, strict_recording

    selection = strict_recording(selection, key)
    if selection is None:
        return tuple(recordings)
    entries = (selection,) if isinstance(selection, str) else selection
    chosen: set[int] = set()
    for i, entry in enumerate(entries):
        where = key if isinstance(selection, str) else f"{key}[{i}]"
        if not any(ch in entry for ch in RECORDING_WILDCARDS):
            chosen.add(id(find_recording(recordings, entry, where)))
            continue
        hits = [r for r in recordings if r.name == entry or fnmatch.fnmatchcase(r.name, entry)]
        if not hits:
            raise DataError(
                f"{where}: pattern {entry!r} matches no recording; {_available(recordings)}"
            )
        chosen.update(id(r) for r in hits)
    return tuple(r for r in recordings if id(r) in chosen)


_SNAPPED: set[tuple[str, str, float]] = set()


def report_snapped_start(rec: Recording, start_time: float, index: int) -> None:
    """Warn (once per recording and value) when a pinned ``start_time`` [s] is not one of
    the recording's samples and the episode starts at the nearest one, ``rec.times[index]``."""
    snapped = float(rec.times[index])
    key = (rec.source, rec.name, float(start_time))
    if abs(snapped - float(start_time)) <= GRID_TOLERANCE or key in _SNAPPED:
        return
    _SNAPPED.add(key)
    logger.warning(
        "start_time %s s is not a sample of recording %r (every %s s from %s s): the "
        "episode starts at the nearest sample, %s s",
        fmt_num(float(start_time)),
        rec.name,
        fmt_num(round(rec.dt, 6)),
        fmt_num(float(rec.times[0])),
        fmt_num(snapped),
    )


_EMPTY: set[tuple[str, str, int]] = set()


def report_empty_window(rec: Recording, start_index: int, max_steps: int) -> None:
    """Warn (once per recording and start) when nobody is tracked during an episode's window
    (samples ``start_index .. start_index + max_steps``): its safety figures describe an
    empty room; its record shows it as ``min_distance_to_human: null``."""
    stop = min(rec.n_steps, start_index + max_steps + 1)
    key = (rec.source, rec.name, start_index)
    if bool(rec.valid[:, start_index:stop].any()) or key in _EMPTY:
        return
    _EMPTY.add(key)
    logger.warning(
        "episode on recording %r from t = %s s: nobody is tracked in its %s s; it has no "
        "person to meet (its record shows min_distance_to_human null)",
        rec.name,
        fmt_num(float(rec.times[start_index])),
        fmt_num(round(float(rec.times[stop - 1] - rec.times[start_index]), 3)),
    )


GRID_TOLERANCE: Final[float] = 1e-4
"""Largest difference [s] between a recording step and ``dt`` that counts as equal."""


def check_time_grid(rec: Recording, dt: float) -> None:
    """Refuse a recording whose time grid is not regular with step ``dt`` [s].

    The env advances the recording one sample per policy step while the physics advances
    ``dt``: with any other step the observed people drift away from their physical bodies.
    """
    steps = np.diff(rec.times)
    if not len(steps):
        return
    if abs(rec.dt - dt) > GRID_TOLERANCE:
        raise ValueError(
            f"dt = {dt:g} s does not match the step of recording {rec.name!r} "
            f"({rec.dt:g} s); set dt to {rec.dt:g} (the env does not resample the data)"
        )
    worst = float(np.max(np.abs(steps - dt)))
    if worst > GRID_TOLERANCE:
        i = int(np.argmax(np.abs(steps - dt)))
        raise ValueError(
            f"recording {rec.name!r} is not on a regular {dt:g} s grid: the step from "
            f"t = {rec.times[i]:g} s to {rec.times[i + 1]:g} s is {steps[i]:g} s"
        )


def resolve_scene(
    config: EnvConfig,
    scene_layout: Layout | None = None,
    scene_recordings: Sequence[Recording] | None = None,
) -> tuple[tuple[Recording, ...], Layout]:
    """The recordings and layout of an env: ``config.data`` / ``config.layout``, or the
    programmatic scene (tests, notebooks) given instead of the files; each recording
    checked on the ``config.dt`` grid and inside the layout, a pinned
    ``config.recording`` selection looked up (:func:`select_recordings`)."""
    recordings = (
        tuple(scene_recordings) if scene_recordings is not None else get_recordings(config.data)
    )
    layout = (
        scene_layout
        if scene_layout is not None
        else get_layout(
            config.layout, config.data, recordings if scene_recordings is not None else None
        )
    )
    for rec in recordings:
        check_time_grid(rec, config.dt)
    check_inside_layout(recordings, layout, refuse=scene_recordings is None)
    select_recordings(recordings, config.recording)
    return recordings, layout
