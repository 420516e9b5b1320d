"""Parameter checks of ``predictive-mpc`` (:class:`agents.planners.mpc.planner.PredictiveMPC`)
and the names of its cost parameters."""

from __future__ import annotations

from typing import Any

from agents.protocol import check_non_negative, check_positive
from thor_sim import limits
from thor_sim.world.layout import Layout

WEIGHTS = (
    "w_goal",
    "w_static",
    "w_people",
    "w_collision",
    "w_turn",
    "w_reverse",
    "w_smooth",
)
COST_PARAMETERS = (
    *WEIGHTS,
    "static_margin",
    "static_contact",
    "people_margin",
    "people_inflation",
    "people_growth",
    "discount",
    "collision_discount",
)


def check_parameters(mpc: Any) -> None:
    """A ValueError naming the first parameter of ``mpc`` (a :class:`PredictiveMPC`) out of
    its range."""
    if not isinstance(mpc.layout, Layout):
        raise ValueError(
            "predictive-mpc needs the layout the robot drives in (get_policy(..., "
            f"env_config=...) or layout=Layout), got {type(mpc.layout).__name__}"
        )
    for name, low, high in (
        ("n_samples", 1, "MAX_PLANNER_SAMPLES"),
        ("iterations", 1, "MAX_PLANNER_ITERATIONS"),
        ("memory_steps", 0, None),
        ("seed", 0, None),
    ):
        v = getattr(mpc, name)
        if not isinstance(v, int) or isinstance(v, bool) or v < low:
            raise ValueError(f"PredictiveMPC.{name} must be an integer >= {low}, got {v!r}")
        if high is not None and v > getattr(limits, high):
            raise ValueError(
                f"PredictiveMPC.{name} must be at most {getattr(limits, high)} "
                f"(thor_sim.limits.{high}), got {v}"
            )
    check_positive(
        mpc,
        (
            "temperature",
            "static_margin",
            "people_margin",
            "discount",
            "collision_discount",
            "memory_gate",
        ),
    )
    check_non_negative(mpc, ("static_contact",))
    check_non_negative(
        mpc,
        (
            "noise_speed",
            "noise_turn",
            "noise_smoothing",
            *WEIGHTS,
            "people_inflation",
            "people_growth",
        ),
    )
    for name in ("noise_smoothing", "discount", "collision_discount"):
        if getattr(mpc, name) > 1:
            raise ValueError(f"PredictiveMPC.{name} must be <= 1, got {getattr(mpc, name)}")
