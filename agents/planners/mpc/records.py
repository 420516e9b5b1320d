"""The arguments of the compiled decision (:func:`agents.planners.mpc.kernels.decide_flat`).

Numba reads named tuples and record arrays by field name, so the planner and the kernel
agree on names, not on positions in a flat vector:

- :data:`CONFIG` one record of the decision's scalars (time step, radii, command box,
  acceleration limits, MPPI temperature, robot model);
- :data:`STEP` one record per horizon step: the weight of every cost term and the radii
  that grow with the horizon (built by :meth:`agents.planners.mpc.cost.SequenceCost.steps`);
- :class:`Start`, :class:`Samples`, :class:`Frame`, :class:`People`: what changes from
  one decision to the next; the layout's fields are a :class:`thor_sim.world.fields.CellField`.

:class:`DecisionInputs` is what the planner gathers from one observation before it packs
these.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from thor_sim.world.fields import PlanningFields

CONFIG = np.dtype(
    [
        ("dt", np.float64),  # [s]
        ("goal_radius", np.float64),  # [m]
        ("inv_temperature", np.float64),  # 1 / λ of the MPPI weights
        ("static_short", np.float64),  # [m] clearance below which a step adds a shortfall
        ("static_contact", np.float64),  # [m] clearance below which a step is a contact
        ("lo_0", np.float64),  # command box: lower bounds of the two command axes
        ("lo_1", np.float64),
        ("hi_0", np.float64),  # upper bounds (holonomic: hi_0 is the speed cap)
        ("hi_1", np.float64),
        ("du_0", np.float64),  # largest change of each command axis in one step
        ("du_1", np.float64),
        ("holonomic", np.bool_),  # robot-frame velocity commands (else speed, turn rate)
    ]
)
"""The decision's scalars: a (1,) array of this dtype."""

STEP = np.dtype(
    [
        ("goal", np.float64),  # cost-to-go
        ("static_short", np.float64),  # static shortfall²
        ("static_contact", np.float64),  # static contact
        ("smooth_0", np.float64),  # (Δu_0)², (Δu_1)²
        ("smooth_1", np.float64),
        ("turn", np.float64),  # turn rate² (unicycle)
        ("reverse", np.float64),  # reverse speed (unicycle)
        ("people_near", np.float64),  # Σ_j people shortfall²
        ("people_contact", np.float64),  # people contact
        ("radius", np.float64),  # [m] robot + person radius, inflated with the horizon
        ("people_reach", np.float64),  # [m] centre distance below which a person adds
        ("people_far", np.float64),  # [m] a person farther than this cannot add any cost
    ]
)
"""Per-step weights and radii: a (T,) array of this dtype."""


class Start(NamedTuple):
    """Where a decision starts.

    Attributes:
        u0: (2,) the current command.
        guess: (T, 2) the previous plan shifted by one step (used when ``warm``).
        warm: whether ``guess`` holds a plan.
        guide: the constant command along the cost-to-go descent.
    """

    u0: np.ndarray
    guess: np.ndarray
    warm: bool
    guide: tuple[float, float]


class Samples(NamedTuple):
    """MPPI's sampling: ``noises`` (T, 2, iterations · n) smoothed noise, round i's samples
    in columns i·n .. (i+1)·n (only read); ``n`` samples per round, ``iterations`` rounds."""

    noises: np.ndarray
    n: int
    iterations: int


class Frame(NamedTuple):
    """Robot frame → the fields' cell coordinates: ``origin + rot · p`` (complex)."""

    rot: complex
    origin: complex


class People(NamedTuple):
    """The people's complex robot-frame positions [m] now (M,) and at the step ends (M, T)."""

    now: np.ndarray
    future: np.ndarray


def config_record(**values: float | bool) -> np.ndarray:
    """A (1,) :data:`CONFIG` array of the named values (every field, no other)."""
    if set(values) != set(CONFIG.names):
        raise ValueError(f"config_record needs exactly {list(CONFIG.names)}, got {sorted(values)}")
    out = np.zeros(1, dtype=CONFIG)
    for name, value in values.items():
        out[name] = value
    return out


def step_record(t_steps: int, **columns: np.ndarray) -> np.ndarray:
    """A (T,) :data:`STEP` array of the named (T,) columns (every field, no other)."""
    if set(columns) != set(STEP.names):
        raise ValueError(f"step_record needs exactly {list(STEP.names)}, got {sorted(columns)}")
    out = np.zeros(t_steps, dtype=STEP)
    for name, column in columns.items():
        out[name] = np.broadcast_to(np.asarray(column, dtype=np.float64), (t_steps,))
    return out


@dataclass(frozen=True, eq=False)
class DecisionInputs:
    """What one decision of :class:`PredictiveMPC` plans from.

    Attributes:
        fields: the layout's fields for the current goal.
        pose: the robot's world pose (x [m], y [m], heading [rad]).
        u0: (2,) the current command (speed [m/s], turn rate [rad/s]; holonomic:
            robot-frame velocity [m/s]).
        guess: (T, 2) the previous plan shifted by one step (None: no warm start).
        guide: the constant command along the cost-to-go descent.
        noises: (T, 2, iterations · n_samples) the rounds' smoothed sampling noise.
        now, future: (M,) and (M, T) complex robot-frame positions [m] of the people
            (present and remembered) now and at the end of each step.
    """

    fields: PlanningFields
    pose: tuple[float, float, float]
    u0: np.ndarray
    guess: np.ndarray | None
    guide: tuple[float, float]
    noises: np.ndarray
    now: np.ndarray
    future: np.ndarray
