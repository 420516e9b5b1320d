"""The published THÖR-MAGNI Act statistics and the comparison of a tracklet set against them."""

from __future__ import annotations

from typing import Any, Final

from thor_sim.data.model import TrackletSet
from thor_sim.data.stats import compute_stats, predictability

PUBLISHED_SPEED_MEAN: Final[float] = 0.85
"""Mean 2D speed over all 2537 published tracklets [m/s]."""

PUBLISHED_TRACKLETS: Final[int] = 2537
"""Tracklets of the published statistics (all five scenarios)."""

PUBLISHED_ACTIONS: Final[dict[str, tuple[int, float]]] = {
    "Walk": (1990, 1.03),
    "DrawCard": (930, 0.36),
    "ObserveCardDraw": (398, 0.33),
    "WalkLO": (207, 0.83),
    "WalkBox": (185, 1.20),
    "HRI": (157, 0.32),
    "WalkBucket": (147, 1.26),
    "DeliverBox": (98, 0.70),
    "PickBox": (88, 0.61),
    "PickBucket": (73, 0.74),
    "DeliverBucket": (68, 0.78),
    "WalkStorageBin": (15, 0.80),
    "PickStorageBin": (14, 0.50),
    "DeliverStorageBin": (10, 0.38),
}
"""Published per-action (tracklets containing it, mean speed [m/s]) (DESIGN.md §3)."""

PUBLISHED_ACCELERATION_STD: Final[float] = 0.38
"""Std of the 2D acceleration over the published tracklets [m/s²]."""

REAL_CVM: Final[dict[str, tuple[float, float]]] = {
    "Scenario_1": (1.072, 2.439),
    "Scenario_2": (1.074, 2.473),
    "Scenario_3": (1.053, 2.420),
    "Scenario_4": (1.014, 2.278),
    "Scenario_5": (0.948, 2.105),
}
"""Constant-velocity ADE / FDE [m] on the real THÖR-MAGNI scenarios (LHMP challenge)."""

CVM_ADE_TARGET: Final[tuple[float, float]] = (0.95, 1.10)
"""Range [m] the built-in data's constant-velocity ADE is tuned into."""
CVM_FDE_TARGET: Final[tuple[float, float]] = (2.0, 2.5)
"""Range [m] the built-in data's constant-velocity FDE is tuned into."""

ACTION_TOLERANCE: Final[float] = 0.10
"""Allowed relative deviation of a per-action mean speed."""
GLOBAL_TOLERANCE: Final[float] = 0.15
"""Allowed relative deviation of the global mean speed."""

GLOBAL_ROW: Final[str] = "(all)"
"""``action`` of the global row of :func:`calibration_table`."""


def calibration_table(tracklets: TrackletSet) -> list[dict[str, Any]]:
    """Published vs generated mean speed: the global row first, then every action present.

    Each row: ``action``, ``published_speed`` and ``generated_speed`` [m/s], ``ratio``
    (generated / published), ``published_tracklets``, ``tracklets`` (generated tracklets
    containing the action), ``tolerance`` and ``within`` (|ratio - 1| ≤ tolerance).
    Speeds follow :func:`thor_sim.data.stats.compute_stats`.
    """
    stats = compute_stats(tracklets)

    def row(
        action: str, published: float, n_published: int, generated: float, n: int, tol: float
    ) -> dict[str, Any]:
        ratio = generated / published
        return {
            "action": action,
            "published_speed": published,
            "generated_speed": generated,
            "ratio": ratio,
            "published_tracklets": n_published,
            "tracklets": n,
            "tolerance": tol,
            "within": bool(abs(ratio - 1.0) <= tol),
        }

    rows = [
        row(
            GLOBAL_ROW,
            PUBLISHED_SPEED_MEAN,
            PUBLISHED_TRACKLETS,
            stats["speed_mean"],
            stats["n_tracklets"],
            GLOBAL_TOLERANCE,
        )
    ]
    for action, (n_published, speed) in PUBLISHED_ACTIONS.items():
        generated = stats["actions"].get(action)
        if generated is None:
            continue
        rows.append(
            row(
                action,
                speed,
                n_published,
                generated["speed_mean"],
                generated["n_tracklets"],
                ACTION_TOLERANCE,
            )
        )
    return rows


def predictability_report(tracklets: TrackletSet) -> dict[str, Any]:
    """:func:`~thor_sim.data.stats.predictability` of ``tracklets`` with the targets.

    Returns the predictability fields plus ``cvm_ade_target`` / ``cvm_fde_target`` (ranges
    [m]), ``within_cvm_target`` (both inside), ``published_acceleration_std`` [m/s²] and
    ``real_cvm`` (scenario → (ADE, FDE) [m] on the real data).
    """
    p = predictability(tracklets)
    lo_a, hi_a = CVM_ADE_TARGET
    lo_f, hi_f = CVM_FDE_TARGET
    return {
        **p.as_dict(),
        "cvm_ade_target": list(CVM_ADE_TARGET),
        "cvm_fde_target": list(CVM_FDE_TARGET),
        "within_cvm_target": bool(lo_a <= p.cvm_ade <= hi_a and lo_f <= p.cvm_fde <= hi_f),
        "published_acceleration_std": PUBLISHED_ACCELERATION_STD,
        "real_cvm": {k: list(v) for k, v in REAL_CVM.items()},
    }
