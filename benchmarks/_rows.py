"""``bench env``'s row envs for the benchmarks whose workers run in another checkout
(``bench_callgrind.py``, ``bench_env_paired.py``): built from the env's long-standing API
only, so an older tree answers too."""

from __future__ import annotations

from typing import Any


def row_env(row: str, recording: str) -> Any:
    """The env of row ``row`` on ``recording``: a predictor's name, or ``reactive`` (cvm
    with ``human_model: reactive``); episodes go on after a collision, for up to 120 s
    (as ``envs.benchmark.env_steps_per_s`` runs them)."""
    from envs.config import EnvConfig
    from envs.warehouse_nav import WarehouseNavEnv

    extra: dict[str, Any] = {"human_model": "reactive"} if row == "reactive" else {}
    config = EnvConfig.from_kwargs(
        predictor="cvm" if row == "reactive" else row,
        terminate_on_collision=False,
        time_limit=120.0,
        recording=recording,
        **extra,
    )
    return WarehouseNavEnv(config=config)
