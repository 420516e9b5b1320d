"""Does a better forecast in the observation give a safer learned policy? (CrowdNav++'s question)

:func:`compare_forecasts` trains the same recipe (:class:`agents.training.train.TrainConfig`)
once per forecast source in the observation and training seed (the same seeds for every
source: the training seed is the unit, Agarwal et al. 2021), evaluates each policy with
its own forecast source on the same seeded episodes (episode i resets with
``eval_seed + i``, seeds never used to start a training or model-selection episode),
optionally evaluates scripted baselines on the same episodes, and reports
(:mod:`agents.experiments.forecast_compare_report`) the per-seed rates with intervals over
seeds, then per seed every policy against the reference (the first forecast, default
``none``) pair by pair with :func:`agents.experiments.sweep.paired.compare` (paired
bootstrap CI of the mean difference, exact McNemar test for binary metrics). With three
or more forecasts, each later one is also compared with the second (``cvm`` by default:
does a *better* forecast than constant velocity help?), for the learned policies and for
their prior planner. Writes into ``out``::

    <forecast>/seed-<s>/      the training run of seed s (model.zip, policy.json, curves.png, ...)
    curves.png                every run's training curves: each seed thin, the mean thick
    episodes.jsonl            one line per evaluated episode (cell, train_seed, seed, metrics)
    comparison.json           over-seeds summaries and the per-seed paired comparisons
    comparison.md             the same as tables

Finished training runs (``model.zip`` and a ``policy.json`` with the same config) are
reused, per (source, seed); a single-seed directory of an earlier version
(``<forecast>/model.zip``) is that seed's run. A run of another configuration refuses.
The training jobs run here or on Ray (:mod:`agents.experiments.training_jobs`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Final

from agents.episodes import json_line, run_episode
from agents.experiments.forecast_compare_report import (  # noqa: F401 - re-exported
    TABLE_METRICS,
    build_report,
    comparison_markdown,
)
from agents.experiments.training_jobs import SEED_DIR, check_backend, run_jobs
from agents.training.train import TrainConfig
from thor_sim.progress import phase

logger = logging.getLogger(__name__)

FORECASTS: Final[tuple[str, ...]] = ("none", "cvm", "tf-agent-action", "oracle")
DEFAULT_TRAIN_SEEDS: Final[int] = 3
"""Training seeds per forecast source of ``compare-forecasts`` (roughly triples one run)."""
EVAL_ENV: Final[dict[str, Any]] = {"time_limit": 30.0, "terminate_on_collision": True}
"""The evaluation env (the demo sweep's): EnvConfig overrides besides the predictor."""


@dataclass(frozen=True)
class CompareConfig:
    """One forecast comparison.

    Attributes:
        out: output directory.
        forecasts: predictors put in the observation (the first is the reference; with
            three or more, the later ones are also compared with the second).
        train: the recipe (its ``out``, ``predictor`` and ``seed`` are set per run).
        seeds: training seeds, the same for every forecast (default: ``train.seed`` and
            the next :data:`DEFAULT_TRAIN_SEEDS` − 1).
        eval_episodes, eval_seed: episode i of the evaluation resets with eval_seed + i.
        eval_env: EnvConfig overrides of the evaluation env (besides the predictor).
        baselines: scripted policies evaluated on the same episodes with ``baseline_predictor``.
        workers: parallel evaluation processes.
        backend, ray_address, ray_cpus: where the training jobs run
            (:func:`agents.experiments.training_jobs.run_jobs`); not part of the results.
    """

    out: Path
    forecasts: tuple[str, ...] = FORECASTS
    train: TrainConfig = field(default_factory=lambda: TrainConfig(out=Path(".")))
    seeds: tuple[int, ...] | None = None
    eval_episodes: int = 100
    eval_seed: int = 20_000
    eval_env: dict[str, Any] = field(default_factory=lambda: dict(EVAL_ENV))
    baselines: tuple[str, ...] = ("goal-seeker", "predictive-sampler")
    baseline_predictor: str = "cvm"
    workers: int = 2
    backend: str = "local"
    ray_address: str | None = None
    ray_cpus: int | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "forecasts", tuple(self.forecasts))
        object.__setattr__(self, "baselines", tuple(self.baselines))
        if self.seeds is None:
            seeds = tuple(self.train.seed + i for i in range(DEFAULT_TRAIN_SEEDS))
            object.__setattr__(self, "seeds", seeds)
        object.__setattr__(self, "seeds", tuple(self.seeds))
        if not self.forecasts or len(set(self.forecasts)) != len(self.forecasts):
            raise ValueError(f"forecasts must be distinct names, got {list(self.forecasts)}")
        bad = [s for s in self.seeds if not isinstance(s, int) or isinstance(s, bool) or s < 0]
        if not self.seeds or bad or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds must be distinct integers >= 0, got {list(self.seeds)}")
        for name in ("eval_episodes", "workers"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be a positive integer, got {v!r}")
        if "predictor" in self.eval_env:
            raise ValueError("eval_env must not set the predictor (it is the compared axis)")
        check_backend(self.backend, self.ray_address)

    def run_config(self, forecast: str, seed: int) -> TrainConfig:
        """The training run of ``forecast`` and ``seed`` (in ``out/<forecast>/seed-<s>``)."""
        run = self.out / forecast / SEED_DIR.format(seed=seed)
        return replace(self.train, out=run, predictor=forecast, seed=seed)


def _episode(
    task: tuple[str, int | None, dict[str, Any], str, int],
) -> tuple[str, int | None, int, dict[str, Any]]:
    from envs.in_sample import checked_by_caller

    label, train_seed, env, policy, seed = task
    with checked_by_caller():  # compare_forecasts warned per policy (_in_sample)
        return label, train_seed, seed, run_episode(env, policy, seed)


def _plain(config: TrainConfig) -> dict[str, Any]:
    """A config as its ``policy.json`` records it, without ``out`` (where it lies)."""
    wanted = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config).items()}
    wanted.pop("out")
    return json.loads(json.dumps(wanted))


def _recorded(run: Path) -> dict[str, Any] | None:
    """The training config of a finished run in ``run`` (None: no finished run there)."""
    meta = run / "policy.json"
    if not (run / "model.zip").is_file() or not meta.is_file():
        return None
    try:
        recorded = json.loads(meta.read_text()).get("train_config")
    except (json.JSONDecodeError, AttributeError):
        raise ValueError(f"{meta}: not a policy.json of a training run") from None
    if not isinstance(recorded, dict):
        raise ValueError(f"{meta}: no train_config (not written by this comparison)")
    recorded = dict(recorded)
    recorded.pop("out", None)
    return recorded


def _refuse(run: Path, recorded: dict[str, Any], wanted: dict[str, Any]) -> None:
    keys = sorted(k for k in set(recorded) | set(wanted) if recorded.get(k) != wanted.get(k))
    raise ValueError(
        f"{run} holds a training run of another configuration (differs in {', '.join(keys)}): "
        "use another --out, or delete that directory to retrain it"
    )


def plan_runs(config: CompareConfig) -> tuple[dict[tuple[str, int], Path], list[TrainConfig]]:
    """Every (forecast, seed)'s run directory, and the configs still to train.

    A finished run with the same config is reused; ``<forecast>/model.zip`` of a
    single-seed directory is the run of its recorded seed when that seed is one of
    ``config.seeds`` and the rest of its config matches. Refuses (ValueError naming the
    directory and the keys) a finished run of another configuration.
    """
    runs: dict[tuple[str, int], Path] = {}
    todo: list[TrainConfig] = []
    for forecast in config.forecasts:
        legacy = config.out / forecast
        old = _recorded(legacy)
        if old is not None:
            wanted = _plain(config.run_config(forecast, old.get("seed", config.seeds[0])))
            if old != wanted:
                _refuse(legacy, old, wanted)
            if old["seed"] not in config.seeds:
                raise ValueError(
                    f"{legacy} holds the run of training seed {old['seed']}, not one of "
                    f"{list(config.seeds)}: pass --seed {old['seed']} to extend it, or use "
                    "another --out"
                )
        for seed in config.seeds:
            run = config.run_config(forecast, seed)
            if old is not None and old["seed"] == seed:
                runs[forecast, seed] = legacy
                continue
            runs[forecast, seed] = run.out
            recorded = _recorded(run.out)
            if recorded is None:
                todo.append(run)
            elif recorded != _plain(run):
                _refuse(run.out, recorded, _plain(run))
    return runs, todo


def compare_forecasts(
    config: CompareConfig, *, on_event: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """Train per forecast and seed, evaluate on the same episodes, report; see the module."""
    say = on_event or logger.info
    out = config.out
    out.mkdir(parents=True, exist_ok=True)
    runs, todo = plan_runs(config)
    for (forecast, seed), run in runs.items():
        if all(job.out != run for job in todo):
            say(f"{forecast} seed {seed}: reusing {run}")
    where = "here" if config.backend == "local" else "as Ray tasks"
    if todo:
        say(f"training {len(todo)} runs of {config.train.timesteps} steps {where}")
    training: dict[str, dict[str, Any]] = {}
    for result in run_jobs(
        todo, backend=config.backend, ray_address=config.ray_address, ray_cpus=config.ray_cpus
    ):
        job = todo[result.index]
        say(f"{job.predictor} seed {job.seed}: trained in {result.wall_time:.0f} s")
        training.setdefault(job.predictor, {})[str(job.seed)] = {
            "wall_time_s": result.wall_time,
            "steps_per_s": result.steps_per_s,
        }
    _write_curves(config, runs)
    shared: dict[str, tuple[str, str]] = {}  # label -> (policy spec, predictor)
    prior = config.train.reference
    if prior is not None:  # the planner the residual policies start from, per forecast
        for forecast in config.forecasts:
            shared[f"{prior}[{forecast}]"] = (prior, forecast)
    for name in config.baselines:
        shared.setdefault(f"{name}[{config.baseline_predictor}]", (name, config.baseline_predictor))
    cells: list[tuple[str, int | None, str, str]] = [
        (f"ppo[{f}]", s, str(runs[f, s]), f) for s in config.seeds for f in config.forecasts
    ]
    cells += [(label, None, policy, predictor) for label, (policy, predictor) in shared.items()]
    samples = _in_sample(config, cells)
    episodes = [config.eval_seed + i for i in range(config.eval_episodes)]
    tasks = [
        (label, train_seed, {**config.eval_env, "predictor": predictor}, policy, seed)
        for label, train_seed, policy, predictor in cells
        for seed in episodes
    ]
    say(f"evaluating {len(cells)} policies on {len(episodes)} episodes ({len(tasks)} episodes)")
    records: dict[tuple[str, int | None], dict[int, dict[str, Any]]] = {
        (label, train_seed): {} for label, train_seed, _, _ in cells
    }
    with (out / "episodes.jsonl").open("w") as f:
        if config.workers == 1:
            results = map(_episode, tasks)
            pool = None
        else:
            pool = ProcessPoolExecutor(config.workers, mp_context=get_context("forkserver"))
            results = pool.map(_episode, tasks, chunksize=4)
        try:
            with phase("episodes", total=len(tasks)) as bar:
                for label, train_seed, seed, metrics in results:
                    i = seed - config.eval_seed
                    records[label, train_seed][i] = {"status": "ok", "metrics": metrics}
                    line = {"cell": label, "seed": seed, "metrics": metrics}
                    if train_seed is not None:
                        line["train_seed"] = train_seed
                    f.write(json_line(line) + "\n")
                    bar.advance()
        finally:
            if pool is not None:
                pool.shutdown()
    per_seed = {
        s: {
            **{f"ppo[{f}]": records[f"ppo[{f}]", s] for f in config.forecasts},
            **{label: records[label, None] for label in shared},
        }
        for s in config.seeds
    }
    report = build_report(config, per_seed, training)
    report["in_sample"] = samples
    (out / "comparison.json").write_text(json.dumps(report, indent=2, sort_keys=True) + "\n")
    (out / "comparison.md").write_text(comparison_markdown(report))
    return report


def _in_sample(
    config: CompareConfig, cells: Sequence[tuple[str, int | None, str, str]]
) -> dict[str, dict[str, str]]:
    """Per evaluated policy label: its in-sample marks on the evaluation env (over its
    training seeds: in-sample when any seed's run is), warned once per label."""
    from agents.episodes import _cached_predictor
    from agents.experiments.sweep.provenance_check import (
        CellSample,
        evaluation_sample,
        warn_evaluation,
    )
    from envs.config import EnvConfig
    from thor_sim.data.provenance import combine_samples

    by_label: dict[str, list[CellSample]] = {}
    predictors = {label: predictor for label, _, _, predictor in cells}
    for label, _, policy, predictor in cells:
        env = EnvConfig.from_kwargs(**{**config.eval_env, "predictor": predictor})
        by_label.setdefault(label, []).append(
            evaluation_sample(env, _cached_predictor(predictor), policy)
        )
    out = {}
    for label, found in by_label.items():
        sample = CellSample(
            predictor=combine_samples(*(s.predictor for s in found)),
            policy=combine_samples(*(s.policy for s in found)),
        )
        warn_evaluation(sample, policy=label, predictor=predictors[label], where=str(config.out))
        out[label] = sample.columns()
    return out


def _write_curves(config: CompareConfig, runs: dict[tuple[str, int], Path]) -> None:
    """``out/curves.png``: each run's training curves, per forecast source."""
    from agents.training.seed_curves import write_seed_curves

    by_source: dict[str, dict[int, Path]] = {}
    for (forecast, seed), run in runs.items():
        by_source.setdefault(forecast, {})[seed] = run / "curves.csv"
    write_seed_curves(by_source, config.out / "curves.png")


def parse_forecasts(text: str | Sequence[str]) -> tuple[str, ...]:
    """``"none,cvm"`` → ("none", "cvm")."""
    items = text.split(",") if isinstance(text, str) else list(text)
    return tuple(s.strip() for s in items if s.strip())
