"""Does a better forecast in the observation give a safer learned policy? (CrowdNav++'s question)

:func:`compare_forecasts` trains the same recipe (:class:`agents.training.train.TrainConfig`, same
seed) once per forecast source in the observation, evaluates each policy with its own
forecast source on the same seeded episodes (episode i resets with ``eval_seed + i``,
seeds never used to start a training or model-selection episode), optionally evaluates
scripted baselines on the same episodes, and compares every policy with the reference
(the first forecast, default ``none``) pair by pair with
:func:`agents.experiments.sweep.paired.compare` (paired bootstrap CI of the mean difference, exact
McNemar test for binary metrics). With three or more forecasts, each later one is also
compared with the second (``cvm`` by default: does a *better* forecast than constant
velocity help?), for the learned policies and for their prior planner. Writes into
``out``::

    <forecast>/               the training run (model.zip, policy.json, curves.png, ...)
    episodes.jsonl            one line per evaluated episode (cell, seed, metrics)
    comparison.json           per-cell means and the paired comparisons
    comparison.md             the same as a table

Finished training runs (``<forecast>/model.zip`` with the same config) are reused.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, fields, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Final

from agents.episodes import json_line, run_episode
from agents.experiments.sweep.paired import compare
from agents.training.train import TrainConfig, train_policy
from thor_sim.metrics.paired_stats import holm
from thor_sim.progress import phase

logger = logging.getLogger(__name__)

FORECASTS: Final[tuple[str, ...]] = ("none", "cvm", "tf-agent-action", "oracle")
TABLE_METRICS: Final[tuple[str, ...]] = (
    "collision",
    "success",
    "min_distance_to_human",
    "intrusion_ratio_personal",
    "time_to_goal",
)
EVAL_ENV: Final[dict[str, Any]] = {"time_limit": 30.0, "terminate_on_collision": True}
"""The evaluation env (the demo sweep's): EnvConfig overrides besides the predictor."""


@dataclass(frozen=True)
class CompareConfig:
    """One forecast comparison.

    Attributes:
        out: output directory.
        forecasts: predictors put in the observation (the first is the reference; with
            three or more, the later ones are also compared with the second).
        train: the recipe (its ``out`` and ``predictor`` are set per forecast).
        eval_episodes, eval_seed: episode i of the evaluation resets with eval_seed + i.
        eval_env: EnvConfig overrides of the evaluation env (besides the predictor).
        baselines: scripted policies evaluated on the same episodes with ``baseline_predictor``.
        workers: parallel evaluation processes.
    """

    out: Path
    forecasts: tuple[str, ...] = FORECASTS
    train: TrainConfig = field(default_factory=lambda: TrainConfig(out=Path(".")))
    eval_episodes: int = 100
    eval_seed: int = 20_000
    eval_env: dict[str, Any] = field(default_factory=lambda: dict(EVAL_ENV))
    baselines: tuple[str, ...] = ("goal-seeker", "predictive-sampler")
    baseline_predictor: str = "cvm"
    workers: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "forecasts", tuple(self.forecasts))
        object.__setattr__(self, "baselines", tuple(self.baselines))
        if not self.forecasts or len(set(self.forecasts)) != len(self.forecasts):
            raise ValueError(f"forecasts must be distinct names, got {list(self.forecasts)}")
        for name in ("eval_episodes", "workers"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if "predictor" in self.eval_env:
            raise ValueError("eval_env must not set the predictor (it is the compared axis)")


def _episode(task: tuple[str, dict[str, Any], str, int]) -> tuple[str, int, dict[str, Any]]:
    label, env, policy, seed = task
    return label, seed, run_episode(env, policy, seed)


def _finished(run: Path, config: TrainConfig) -> bool:
    meta = run / "policy.json"
    if not (run / "model.zip").is_file() or not meta.is_file():
        return False
    recorded = json.loads(meta.read_text()).get("train_config", {})
    wanted = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
    return json.loads(json.dumps(recorded)) == json.loads(json.dumps(wanted))


def compare_forecasts(
    config: CompareConfig, *, on_event: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Train per forecast, evaluate on the same episodes, compare pairwise; see the module."""
    say = on_event or logger.info
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    cells: dict[str, tuple[str, str]] = {}  # label -> (policy spec, predictor)
    training: dict[str, dict[str, Any]] = {}
    for forecast in config.forecasts:
        run = out / forecast
        train = replace(config.train, out=run, predictor=forecast)
        if _finished(run, train):
            say(f"{forecast}: reusing {run}")
        else:
            say(f"{forecast}: training {train.timesteps} steps (seed {train.seed})")
            result = train_policy(train)
            training[forecast] = {
                "wall_time_s": result.wall_time,
                "steps_per_s": result.steps_per_s,
            }
        cells[f"ppo[{forecast}]"] = (str(run), forecast)
    prior = config.train.reference
    if prior is not None:  # the planner the residual policies start from, per forecast
        for forecast in config.forecasts:
            cells[f"{prior}[{forecast}]"] = (prior, forecast)
    for name in config.baselines:
        cells.setdefault(f"{name}[{config.baseline_predictor}]", (name, config.baseline_predictor))
    seeds = [config.eval_seed + i for i in range(config.eval_episodes)]
    tasks = [
        (label, {**config.eval_env, "predictor": predictor}, policy, seed)
        for label, (policy, predictor) in cells.items()
        for seed in seeds
    ]
    say(f"evaluating {len(cells)} policies on {len(seeds)} episodes ({len(tasks)} episodes)")
    records: dict[str, dict[int, dict[str, Any]]] = {label: {} for label in cells}
    with (out / "episodes.jsonl").open("w") as f:
        if config.workers == 1:
            results = map(_episode, tasks)
            pool = None
        else:
            pool = ProcessPoolExecutor(config.workers, mp_context=get_context("forkserver"))
            results = pool.map(_episode, tasks, chunksize=4)
        try:
            with phase("episodes", total=len(tasks)) as episodes:
                for label, seed, metrics in results:
                    i = seed - config.eval_seed
                    records[label][i] = {"status": "ok", "metrics": metrics}
                    f.write(json_line({"cell": label, "seed": seed, "metrics": metrics}) + "\n")
                    episodes.advance()
        finally:
            if pool is not None:
                pool.shutdown()
    report = _report(config, cells, records, training)
    (out / "comparison.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    (out / "comparison.md").write_text(comparison_markdown(report))
    return report


def _mean(records: dict[int, dict[str, Any]], metric: str) -> float | None:
    values = [r["metrics"].get(metric) for r in records.values()]
    values = [float(v) for v in values if isinstance(v, int | float) and v == v]
    return sum(values) / len(values) if values else None


def _report(
    config: CompareConfig,
    cells: dict[str, tuple[str, str]],
    records: dict[str, dict[int, dict[str, Any]]],
    training: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    first = f"ppo[{config.forecasts[0]}]"
    pairs = [(label, first) for label in cells if label != first]
    prior = config.train.reference
    if prior is not None:  # what learning adds to its prior, forecast by forecast
        pairs += [(f"ppo[{f}]", f"{prior}[{f}]") for f in config.forecasts]
    if len(config.forecasts) > 2:  # better forecasts than the second (cvm by default)
        second, later = config.forecasts[1], config.forecasts[2:]
        policies = ["ppo"] if prior is None else ["ppo", prior]
        pairs += [(f"{p}[{f}]", f"{p}[{second}]") for p in policies for f in later]
    comparisons = []
    for label, reference in pairs:
        for metric in ("collision", "success", "min_distance_to_human"):
            c = compare(
                records[label],
                records[reference],
                cell=(label, "", ""),
                reference=(reference, "", ""),
                metric=metric,
                n_episodes=config.eval_episodes,
                sweep_seed=config.eval_seed,
            )
            row = {f.name: getattr(c, f.name) for f in fields(c)}
            row.update(cell=label, reference=reference)
            comparisons.append(row)
    tested = [row for row in comparisons if row.get("p_value") is not None]
    for row, adjusted in zip(tested, holm([row["p_value"] for row in tested]), strict=True):
        row["p_holm"] = adjusted  # Holm over every McNemar test of the report
    return {
        "forecasts": list(config.forecasts),
        "train_config": {
            k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config.train).items()
        },
        "eval_episodes": config.eval_episodes,
        "eval_seed": config.eval_seed,
        "eval_env": config.eval_env,
        "training": training,
        "means": {label: {m: _mean(records[label], m) for m in TABLE_METRICS} for label in cells},
        "paired": comparisons,
    }


def comparison_markdown(report: dict[str, Any]) -> str:
    """The means and paired comparisons of a :func:`compare_forecasts` report."""
    n, s0 = report["eval_episodes"], report["eval_seed"]
    lines = [
        f"Episodes: {n} (seed {s0} + i), env {report['eval_env']}; training: "
        f"{report['train_config']['timesteps']} steps, seed {report['train_config']['seed']}.",
        "",
        "| policy [forecast] | " + " | ".join(TABLE_METRICS) + " |",
        "| --- |" + " ---: |" * len(TABLE_METRICS),
    ]
    for label, means in report["means"].items():
        cells = ["–" if means[m] is None else f"{means[m]:.3f}" for m in TABLE_METRICS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| cell − reference | metric | pairs | mean diff | 95% CI | McNemar p | Holm |",
        "| --- | --- | ---: | ---: | --- | ---: | ---: |",
    ]
    for row in report["paired"]:
        diff = row.get("mean_difference")
        ci = "–" if row.get("ci_low") is None else f"[{row['ci_low']:+.3f}, {row['ci_high']:+.3f}]"
        p, p_holm = row.get("p_value"), row.get("p_holm")
        lines.append(
            f"| {row['cell']} − {row['reference']} | {row['metric']} | {row['n_pairs']} | "
            f"{'–' if diff is None else f'{diff:+.3f}'} | {ci} | "
            f"{'–' if p is None else f'{p:.3g}'} | {'–' if p_holm is None else f'{p_holm:.3g}'} |"
        )
    return "\n".join(lines) + "\n"


def parse_forecasts(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"none,cvm"`` → ("none", "cvm")."""
    items = text.split(",") if isinstance(text, str) else list(text)
    return tuple(s.strip() for s in items if s.strip())
