"""How much the robot disturbed the people: deviation from the log and slowdown.

Under ``human_model: reactive`` the log holds the simulated positions and, in
``people_logged_positions``, the logged ones; under ``replay`` (no logged positions) the
people are the log and every metric here is exactly 0 (``human_slowdown``: None, nobody
deviated). Samples are the recorded states (policy step ``dt``) at which a person is
visible.
"""

from __future__ import annotations

import math
from typing import Any, Final

import numpy as np

from thor_sim.data.vocab import ACTIONS, NO_ACTION
from thor_sim.metrics.episode import EpisodeLog, per_log_cache
from thor_sim.metrics.registry import register_metric

DISTURBED_DISTANCE: Final[float] = 0.3
"""A person whose simulated position strays more than this [m] from their log is disturbed."""


@per_log_cache
def deviations(log: EpisodeLog) -> np.ndarray:
    """(T, P) distance [m] between each person's simulated and logged positions, NaN where
    not visible (all 0 where visible when the people followed the log)."""
    visible = np.isfinite(log.people_positions[..., 0])
    if log.people_logged_positions is None:
        return np.where(visible, 0.0, np.nan)
    diff = log.people_positions - log.people_logged_positions
    return np.hypot(diff[..., 0], diff[..., 1])


@register_metric(
    "n_people_present", kind="continuous", label="people present", bounds=(0.0, math.inf)
)
def n_people_present(log: EpisodeLog) -> int:
    """People visible at one or more recorded states of the episode (0: nobody was there,
    so the safety metrics say nothing about people; see ``empty_episode``)."""
    return int(np.isfinite(log.people_positions[..., 0]).any(axis=0).sum())


@register_metric("empty_episode", kind="binary", label="empty episode", bounds=(0.0, 1.0))
def empty_episode(log: EpisodeLog) -> bool:
    """True when nobody was visible at any recorded state: a collision-free, successful
    empty episode is no evidence about a predictor or policy around people. Sweeps report
    how many episodes of each cell were empty."""
    return n_people_present(log) == 0


@register_metric(
    "human_deviation", kind="continuous", unit="m", label="human deviation", bounds=(0.0, math.inf)
)
def human_deviation(log: EpisodeLog) -> float:
    """Mean over the visible (person, state) samples of ‖simulated − logged‖ [m]; 0 without
    samples and under ``replay``."""
    if log.people_logged_positions is None:  # the log itself: every deviation is 0.0
        return 0.0
    d = deviations(log)
    return float(np.nanmean(d)) if np.isfinite(d).any() else 0.0


@register_metric(
    "max_human_deviation",
    kind="continuous",
    unit="m",
    label="max human deviation",
    bounds=(0.0, math.inf),
)
def max_human_deviation(log: EpisodeLog) -> float:
    """Largest ‖simulated − logged‖ of any person at any state [m] (0 without samples)."""
    if log.people_logged_positions is None:  # the log itself: every deviation is 0.0
        return 0.0
    d = deviations(log)
    return float(np.nanmax(d)) if np.isfinite(d).any() else 0.0


@register_metric(
    "n_people_disturbed", kind="continuous", label="people disturbed", bounds=(0.0, math.inf)
)
def n_people_disturbed(log: EpisodeLog) -> int:
    """People whose deviation exceeded :data:`DISTURBED_DISTANCE` at some state."""
    if log.people_logged_positions is None:  # the log itself: every deviation is 0.0
        return 0
    d = np.nan_to_num(deviations(log), nan=0.0)
    return int(np.sum(d.max(axis=0, initial=0.0) > DISTURBED_DISTANCE))


@register_metric(
    "human_slowdown", kind="continuous", unit="m/s", label="human slowdown", bounds=(0.0, math.inf)
)
def human_slowdown(log: EpisodeLog) -> float | None:
    """Mean drop [m/s] of a deviating person's speed below their logged speed.

    Per step between consecutive states where a person is visible at both and deviates
    (simulated ≠ logged) at either: ``max(0, logged speed − simulated speed)``, speeds
    from the position change over ``dt``; the mean over those steps. None when nobody
    deviated (always under ``replay``).
    """
    if log.people_logged_positions is None or log.n_steps < 2:
        return None
    d = deviations(log)
    deviating = (d[1:] > 0.0) | (d[:-1] > 0.0)  # NaN compares False
    both = np.isfinite(d[1:]) & np.isfinite(d[:-1])
    use = deviating & both
    if not use.any():
        return None
    sim = np.diff(log.people_positions, axis=0)
    logged = np.diff(log.people_logged_positions, axis=0)
    drop = (np.hypot(logged[..., 0], logged[..., 1]) - np.hypot(sim[..., 0], sim[..., 1])) / log.dt
    return float(np.maximum(drop[use], 0.0).mean())


@register_metric(
    "human_deviation_by_action", kind="breakdown", unit="m", label="human deviation by action"
)
def human_deviation_by_action(log: EpisodeLog) -> dict[str, Any]:
    """Per action label of the person at the sample: ``{"n": samples, "deviation": mean
    deviation [m], "disturbed": people disturbed whose largest deviation happened under
    that label}``; ``unlabelled`` for samples without an action. Labels never seen are left
    out."""
    names = [*ACTIONS, "unlabelled"]
    if log.people_logged_positions is None:  # the log itself: every deviation is 0.0
        visible = np.isfinite(log.people_positions[..., 0])
        actions = log.people_actions[visible]
        counts = np.bincount(np.where(actions == NO_ACTION, len(ACTIONS), actions))
        return {
            names[code]: {"n": int(counts[code]), "deviation": 0.0, "disturbed": 0}
            for code in np.flatnonzero(counts).tolist()
        }
    d = deviations(log)
    visible = np.isfinite(d)
    actions = np.where(visible, log.people_actions, NO_ACTION - 1)
    codes = np.where(actions == NO_ACTION, len(ACTIONS), actions)
    out: dict[str, Any] = {}
    filled = np.nan_to_num(d, nan=-1.0)
    worst = np.argmax(filled, axis=0)  # (P,) state of each person's largest deviation
    disturbed = filled.max(axis=0, initial=-1.0) > DISTURBED_DISTANCE
    worst_code = codes[worst, np.arange(log.n_people)] if log.n_people else np.zeros(0, int)
    for code in np.unique(codes[visible]).tolist():
        sel = visible & (codes == code)
        out[names[code]] = {
            "n": int(sel.sum()),
            "deviation": float(d[sel].mean()),
            "disturbed": int(np.sum(disturbed & (worst_code == code))),
        }
    return out
