"""Typed containers for THÖR-MAGNI data: :class:`Recording` and :class:`TrackletSet`.

Units: positions [m], velocities [m/s], times [s]. Actions and agent classes are integer
indices into :data:`thor_sim.data.vocab.ACTIONS` / ``AGENT_CLASSES``; ``NO_ACTION`` (-1)
marks a step without a label.
"""

from __future__ import annotations

import functools
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from thor_sim.data.errors import DataError
from thor_sim.data.vocab import ACTIONS, AGENT_CLASSES, NO_ACTION

TRACKLET_LENGTH: Final[int] = 20
"""Steps per tracklet (8 s at 0.4 s)."""
OBSERVATION_LENGTH: Final[int] = 8
"""Observed steps (3.2 s)."""
PREDICTION_LENGTH: Final[int] = 12
"""Predicted steps (4.8 s)."""
TIME_STEP: Final[float] = 0.4
"""Processed sampling period [s]."""
MAX_SPEED: Final[float] = 2.5
"""Tracklets with any 2D speed above this [m/s] are dropped."""
_PIECE: Final[re.Pattern[str]] = re.compile(r"~\d+$")
"""Suffix of the pieces ``<run>~1``, ``<run>~2`` of a run split where nobody is tracked."""


def run_of(recording: str) -> str:
    """The run a recording belongs to: its name without a ``~k`` piece suffix (the pieces
    of one run split at a long untracked span are one run)."""
    return _PIECE.sub("", recording)


@dataclass(frozen=True, eq=False)
class Recording:
    """One recorded run on a common time grid.

    Attributes:
        name: recording run name (format A ``file_name``, e.g. ``THOR-Magni_120522_SC3A_R1.csv``).
        scenario: scenario name (format A ``dataset_name``, e.g. ``Scenario_3``).
        source: file the recording was read from.
        times: (T,) sample times [s], strictly increasing.
        ag_ids: (P,) agent ids, e.g. ``Helmet_3``.
        agent_class: (P,) int, index into ``AGENT_CLASSES``.
        positions: (P, T, 2) [m]; NaN where the agent is not tracked.
        valid: (P, T) bool tracking validity.
        actions: (P, T) int, index into ``ACTIONS`` or ``NO_ACTION``.
    """

    name: str
    scenario: str
    source: str
    times: np.ndarray
    ag_ids: tuple[str, ...]
    agent_class: np.ndarray
    positions: np.ndarray
    valid: np.ndarray
    actions: np.ndarray

    def __post_init__(self) -> None:
        n_agents, n_steps = len(self.ag_ids), len(self.times)
        expected = {
            "times": (n_steps,),
            "agent_class": (n_agents,),
            "positions": (n_agents, n_steps, 2),
            "valid": (n_agents, n_steps),
            "actions": (n_agents, n_steps),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise DataError(
                    f"Recording.{name} has shape {getattr(self, name).shape}, expected {shape}",
                    file=self.source,
                )
        if n_steps > 1 and not np.all(np.diff(self.times) > 0):
            raise DataError("Recording.times must be strictly increasing", file=self.source)
        for name in ("times", "agent_class", "positions", "valid", "actions"):
            getattr(self, name).setflags(write=False)

    @property
    def n_agents(self) -> int:
        return len(self.ag_ids)

    @property
    def n_steps(self) -> int:
        return len(self.times)

    @functools.cached_property
    def dt(self) -> float:
        """Median sampling period [s]."""
        return float(np.median(np.diff(self.times))) if self.n_steps > 1 else 0.0

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return float(self.times[-1] - self.times[0]) if self.n_steps else 0.0

    def agent_index(self, ag_id: str) -> int:
        """Row of ``ag_id`` in the per-agent arrays."""
        try:
            return self.ag_ids.index(ag_id)
        except ValueError:
            raise KeyError(f"agent {ag_id!r} not in recording {self.name!r}") from None


def _ro(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class TrackletSet:
    """N fixed-length tracklets as numpy arrays.

    Attributes:
        positions: (N, L, 2) float64 [m].
        velocities: (N, L, 2) float64 [m/s]; position difference over the time delta,
            0 at the first step.
        times: (N, L) float64 [s].
        actions: (N, L) int64, index into ``ACTIONS`` or ``NO_ACTION``.
        agent_class: (N,) int64, index into ``AGENT_CLASSES``.
        ag_id: (N,) str agent id.
        recording: (N,) str recording run name.
        tracklet_id: (N,) int64 tracklet id (unique within the set as loaded).
        scenario: (N,) str scenario name.
    """

    positions: np.ndarray
    velocities: np.ndarray
    times: np.ndarray
    actions: np.ndarray
    agent_class: np.ndarray
    ag_id: np.ndarray
    recording: np.ndarray
    tracklet_id: np.ndarray
    scenario: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        n = len(self.positions)
        if self.scenario is None:
            object.__setattr__(self, "scenario", np.full(n, "", dtype=object))
        if self.positions.ndim != 3 or self.positions.shape[2] != 2:
            raise DataError(f"positions must be (N, L, 2), got {self.positions.shape}")
        length = self.positions.shape[1]
        expected = {
            "velocities": (n, length, 2),
            "times": (n, length),
            "actions": (n, length),
            "agent_class": (n,),
            "ag_id": (n,),
            "recording": (n,),
            "tracklet_id": (n,),
            "scenario": (n,),
        }
        for name, shape in expected.items():
            if getattr(self, name).shape != shape:
                raise DataError(
                    f"TrackletSet.{name} has shape {getattr(self, name).shape}, expected {shape}"
                )
        if n and (self.actions.min() < NO_ACTION or self.actions.max() >= len(ACTIONS)):
            raise DataError("TrackletSet.actions holds an index outside ACTIONS")
        if n and (self.agent_class.min() < 0 or self.agent_class.max() >= len(AGENT_CLASSES)):
            raise DataError("TrackletSet.agent_class holds an index outside AGENT_CLASSES")
        for name in expected:
            getattr(self, name).setflags(write=False)
        self.positions.setflags(write=False)

    # ------------------------------------------------------------------ basics
    def __len__(self) -> int:
        return len(self.positions)

    @property
    def length(self) -> int:
        """Steps per tracklet L."""
        return self.positions.shape[1]

    @property
    def has_actions(self) -> bool:
        """True when every step of every tracklet carries an action label."""
        return bool(len(self)) and bool(np.all(self.actions != NO_ACTION))

    @property
    def any_actions(self) -> bool:
        """True when at least one step carries an action label."""
        return bool(np.any(self.actions != NO_ACTION))

    def __getitem__(self, index: slice | np.ndarray | Sequence[int] | int) -> TrackletSet:
        """Select tracklets (an int keeps the leading axis: a set of one)."""
        if isinstance(index, int | np.integer):
            index = slice(int(index), int(index) + 1) if index != -1 else slice(-1, None)
        return TrackletSet(**{name: _ro(np.array(getattr(self, name)[index])) for name in _FIELDS})

    def steps(self, start: int, stop: int) -> TrackletSet:
        """The same tracklets restricted to steps ``start:stop`` (a read-only view)."""
        sl = np.s_[:, start:stop]
        return TrackletSet(
            positions=self.positions[sl],
            velocities=self.velocities[sl],
            times=self.times[sl],
            actions=self.actions[sl],
            agent_class=self.agent_class,
            ag_id=self.ag_id,
            recording=self.recording,
            tracklet_id=self.tracklet_id,
            scenario=self.scenario,
        )

    def observed(self, obs_len: int = OBSERVATION_LENGTH) -> TrackletSet:
        """The first ``obs_len`` steps of each tracklet."""
        return self.steps(0, obs_len)

    def future(self, obs_len: int = OBSERVATION_LENGTH) -> TrackletSet:
        """The steps after the first ``obs_len``."""
        return self.steps(obs_len, self.length)

    @staticmethod
    def concatenate(sets: Sequence[TrackletSet]) -> TrackletSet:
        """Join sets of equal tracklet length along N."""
        if not sets:
            return TrackletSet.empty()
        lengths = {s.length for s in sets if len(s)}
        if len(lengths) > 1:
            raise DataError(f"cannot concatenate tracklets of different lengths {sorted(lengths)}")
        return TrackletSet(
            **{name: np.concatenate([getattr(s, name) for s in sets]) for name in _FIELDS}
        )

    @staticmethod
    def empty(length: int = TRACKLET_LENGTH) -> TrackletSet:
        """A set of zero tracklets."""
        return TrackletSet(
            positions=np.zeros((0, length, 2)),
            velocities=np.zeros((0, length, 2)),
            times=np.zeros((0, length)),
            actions=np.zeros((0, length), dtype=np.int64),
            agent_class=np.zeros(0, dtype=np.int64),
            ag_id=np.zeros(0, dtype=object),
            recording=np.zeros(0, dtype=object),
            tracklet_id=np.zeros(0, dtype=np.int64),
            scenario=np.zeros(0, dtype=object),
        )

    def equals(self, other: TrackletSet) -> bool:
        """Exact equality of every array (NaN == NaN)."""
        return all(
            np.array_equal(getattr(self, n), getattr(other, n), equal_nan=n in _FLOAT_FIELDS)
            for n in _FIELDS
        )

    # ------------------------------------------------------------------ splits
    def kfold(
        self, n_folds: int = 5, *, seed: int = 42, group_by_recording: bool = False
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Deterministic k-fold split: a list of (train_indices, test_indices).

        With ``group_by_recording`` every recording run (the pieces ``<run>~k`` of a run
        split at a long untracked span together, :func:`run_of`) falls into exactly one
        test fold, so no run is on both sides; with as many folds as runs this is
        leave-one-recording-out. Raises :class:`DataError` when there are fewer tracklets
        (or runs) than folds.
        """
        runs = np.array([run_of(str(r)) for r in self.recording], dtype=object)
        return kfold_indices(
            len(self), n_folds, seed=seed, groups=runs if group_by_recording else None
        )


_FIELDS: Final[tuple[str, ...]] = (
    "positions",
    "velocities",
    "times",
    "actions",
    "agent_class",
    "ag_id",
    "recording",
    "tracklet_id",
    "scenario",
)
_FLOAT_FIELDS: Final[frozenset[str]] = frozenset({"positions", "velocities", "times"})


def kfold_indices(
    n: int, n_folds: int, *, seed: int = 42, groups: np.ndarray | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Shuffled k-fold index split of ``n`` items, optionally keeping groups together.

    Returns a list of ``n_folds`` pairs (train, test) of sorted int64 index arrays.
    """
    if n_folds < 2:
        raise DataError(f"need at least 2 folds, got {n_folds}")
    rng = np.random.default_rng(seed)
    if groups is None:
        if n < n_folds:
            raise DataError(f"{n} tracklets are too few for {n_folds} folds")
        order = rng.permutation(n)
        fold_of = np.empty(n, dtype=np.int64)
        fold_of[order] = np.arange(n) % n_folds
    else:
        names, inverse = np.unique(np.asarray(groups, dtype=str), return_inverse=True)
        if len(names) < n_folds:
            shown = ", ".join(repr(str(name)) for name in names[:10])
            more = f" and {len(names) - 10} more" if len(names) > 10 else ""
            raise DataError(
                f"{n_folds} folds grouped by recording need at least {n_folds} recordings; "
                f"the data has {len(names)} ({shown}{more}): use at most {len(names)} folds "
                f"({len(names)} folds = leave-one-recording-out)"
            )
        # Greedy balancing: largest groups first, each to the currently smallest fold.
        sizes = np.bincount(inverse)
        group_order = rng.permutation(len(names))
        group_order = group_order[np.argsort(-sizes[group_order], kind="stable")]
        load = np.zeros(n_folds, dtype=np.int64)
        group_fold = np.empty(len(names), dtype=np.int64)
        for g in group_order:
            k = int(np.argmin(load))
            group_fold[g] = k
            load[k] += sizes[g]
        fold_of = group_fold[inverse]
    all_idx = np.arange(n, dtype=np.int64)
    return [(all_idx[fold_of != k], all_idx[fold_of == k]) for k in range(n_folds)]


def velocities_from_positions(positions: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Velocities (..., L, 2) [m/s] as position differences over time deltas; 0 at step 0."""
    vel = np.zeros_like(positions, dtype=np.float64)
    dt = np.diff(times, axis=-1)[..., None]
    vel[..., 1:, :] = np.diff(positions, axis=-2) / dt
    return vel
