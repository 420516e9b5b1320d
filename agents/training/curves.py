"""Training curves: per-episode return, success and collision of the training envs.

:class:`EpisodeCurves` is an SB3 callback that records every finished training episode
(env step count at its end, undiscounted return, success, collision) and, when
training ends, writes ``curves.csv`` and ``curves.png`` (rolling means over
``window`` episodes vs env steps; the fixed-set evaluation return when given).
"""

from __future__ import annotations

import csv
import logging
from pathlib import Path
from typing import Any, Final

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

logger = logging.getLogger(__name__)

CURVE_COLUMNS: Final[tuple[str, ...]] = ("timesteps", "episode_return", "success", "collision")


class EpisodeCurves(BaseCallback):
    """Collects finished training episodes; ``rows`` holds one tuple per episode."""

    def __init__(self, n_envs: int) -> None:
        super().__init__()
        self.rows: list[tuple[int, float, float, float]] = []
        self._returns = np.zeros(n_envs)

    def _on_step(self) -> bool:
        rewards = self.locals["rewards"]
        dones = self.locals["dones"]
        infos = self.locals["infos"]
        self._returns += rewards
        for i in np.flatnonzero(dones):
            info = infos[i]
            metrics = info.get("episode_metrics", {})
            self.rows.append(
                (
                    int(self.num_timesteps),
                    float(self._returns[i]),
                    float(bool(metrics.get("success", False))),
                    float(info.get("n_collisions", 0) > 0),
                )
            )
            self._returns[i] = 0.0
        return True


def rolling_curves(rows: list[tuple[int, float, float, float]], window: int) -> dict[str, Any]:
    """Rolling means over ``window`` episodes of each column (arrays of len(rows))."""
    data = np.asarray(rows, dtype=float).reshape(-1, 4)
    out: dict[str, Any] = {"timesteps": data[:, 0]}
    for j, name in enumerate(CURVE_COLUMNS[1:], start=1):
        c = np.cumsum(np.concatenate([[0.0], data[:, j]]))
        n = np.minimum(np.arange(1, len(data) + 1), window)
        out[name] = (c[1:] - c[np.arange(1, len(data) + 1) - n]) / n
    return out


def write_curves(
    rows: list[tuple[int, float, float, float]],
    out: Path,
    *,
    window: int = 100,
    evaluations: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[Path, Path | None]:
    """``out/curves.csv`` (per episode) and ``out/curves.png`` (rolling means; None
    when matplotlib is missing or no episode finished)."""
    csv_path = out / "curves.csv"
    with csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CURVE_COLUMNS)
        writer.writerows(rows)
    if not rows:
        return csv_path, None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ModuleNotFoundError:
        logger.warning("matplotlib is not installed: no curves.png")
        return csv_path, None
    curves = rolling_curves(rows, window)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    steps = curves["timesteps"]
    axes[0].plot(steps, curves["episode_return"], label=f"training (mean of {window} episodes)")
    if evaluations is not None and len(evaluations[0]):
        axes[0].plot(evaluations[0], evaluations[1], "o-", label="fixed evaluation set")
    axes[0].set_ylabel("episode return")
    axes[0].legend(fontsize=8)
    axes[1].plot(steps, curves["success"], color="tab:green")
    axes[1].set_ylabel("success rate")
    axes[2].plot(steps, curves["collision"], color="tab:red")
    axes[2].set_ylabel("collision rate")
    for ax in axes[1:]:
        ax.set_ylim(-0.02, 1.02)
    from matplotlib.ticker import EngFormatter, MaxNLocator

    for ax in axes:
        ax.set_xlabel("env steps")
        ax.xaxis.set_major_formatter(EngFormatter(sep=""))  # 100k, 1M: labels that fit
        ax.xaxis.set_major_locator(MaxNLocator(5, steps=[1, 2, 2.5, 5, 10]))
        ax.grid(alpha=0.3)
    fig.tight_layout()
    png = out / "curves.png"
    fig.savefig(png, dpi=90)
    plt.close(fig)
    return csv_path, png
