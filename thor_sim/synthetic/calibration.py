"""The published THÖR-MAGNI Act statistics and the comparison of a tracklet set against them."""

from __future__ import annotations

from typing import Any, Final

from thor_sim.data.model import TrackletSet
from thor_sim.data.stats import compute_stats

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

ACTION_TOLERANCE: Final[float] = 0.20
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
