"""Predictors × policies evaluation sweeps over a fixed, seeded episode set.

A sweep file (YAML)::

    predictors: [none, cvm, oracle]        # registry names or checkpoint paths
    policies:                              # names, trained-policy paths, or mappings
      - goal-seeker
      - {name: predictive-sampler, label: sampler-wide, params: {people_margin: 0.8}}
      - runs/ppo                           # DIR holding model.zip (relative to the cwd)
    n_episodes: 50
    seed: 0                                # episode i resets with seed + i
    env: {time_limit: 30.0}                # EnvConfig overrides (not `predictor`)
    gif: {predictor: cvm, policy: predictive-sampler, episode: 0}   # or false

Every (predictor, policy, episode) key is one task, a pure function of the key. Each
finished task is appended to ``DIR/episodes.jsonl`` at once (flush + fsync); re-running
skips keys already there (``retry_errors`` re-runs the failed ones). A crashing episode
is recorded with its error and traceback and the sweep goes on. The summary
(``summary.csv``, ``report.md``, plots) is computed from the records sorted by key, so
it does not depend on the backend or the number of workers.
"""

from __future__ import annotations

import csv
import json
import logging
import os
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

from agents.evaluation import json_line, run_episode

logger = logging.getLogger(__name__)

EPISODES_FILE: Final[str] = "episodes.jsonl"
SUMMARY_FILE: Final[str] = "summary.csv"
REPORT_FILE: Final[str] = "report.md"
SAFETY_PLOT: Final[str] = "safety.png"
ERROR_PLOT: Final[str] = "forecast_error_vs_collision.png"
GIF_FILE: Final[str] = "episode.gif"
BACKENDS: Final[tuple[str, ...]] = ("local", "ray")

MAIN_METRICS: Final[tuple[tuple[str, str], ...]] = (
    ("collision", "collision rate"),
    ("min_distance_to_human", "min distance [m]"),
    ("intrusion_ratio_intimate", "intimate intrusion"),
    ("intrusion_ratio_personal", "personal intrusion"),
    ("success", "success rate"),
    ("time_to_goal", "time to goal [s]"),
    ("ade", "ADE [m]"),
    ("fde", "FDE [m]"),
    ("action_f1", "action F1"),
)
"""(metric, label) shown in report.md."""

_SWEEP_KEYS: Final[frozenset[str]] = frozenset(
    {"predictors", "policies", "n_episodes", "seed", "env", "gif"}
)


# --------------------------------------------------------------------------- config
@dataclass(frozen=True)
class PolicyEntry:
    """One policy of a sweep: ``spec`` (name or path), its ``label`` and parameters."""

    spec: str
    label: str
    params: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not self.spec or not self.label:
            raise ValueError(f"policy entries need a non-empty name and label, got {self!r}")


@dataclass(frozen=True)
class GifSpec:
    """Which episode becomes ``episode.gif``."""

    predictor: str
    policy: str
    episode: int = 0


@dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep file (see the module docstring)."""

    predictors: tuple[str, ...]
    policies: tuple[PolicyEntry, ...]
    n_episodes: int
    seed: int = 0
    env: tuple[tuple[str, Any], ...] = ()
    gif: GifSpec | None = None
    source: str = field(default="<sweep>", compare=False)

    def __post_init__(self) -> None:
        src = self.source
        if not self.predictors:
            raise ValueError(f"{src}: 'predictors' must list at least one predictor")
        if not self.policies:
            raise ValueError(f"{src}: 'policies' must list at least one policy")
        for what, labels in (
            ("predictor", list(self.predictors)),
            ("policy label", [p.label for p in self.policies]),
        ):
            dupes = sorted({x for x in labels if labels.count(x) > 1})
            if dupes:
                raise ValueError(f"{src}: duplicate {what}(s) {dupes}")
        if (
            not isinstance(self.n_episodes, int)
            or isinstance(self.n_episodes, bool)
            or self.n_episodes < 1
        ):
            raise ValueError(
                f"{src}: 'n_episodes' must be a positive integer, got {self.n_episodes!r}"
            )
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f"{src}: 'seed' must be an integer >= 0, got {self.seed!r}")
        if "predictor" in dict(self.env):
            raise ValueError(
                f"{src}: 'env' must not set 'predictor'; list predictors under 'predictors'"
            )
        if self.gif is not None:
            g = self.gif
            if g.predictor not in self.predictors:
                raise ValueError(f"{src}: gif.predictor {g.predictor!r} is not in 'predictors'")
            if g.policy not in [p.label for p in self.policies]:
                raise ValueError(f"{src}: gif.policy {g.policy!r} is not a policy label")
            if not 0 <= g.episode < self.n_episodes:
                raise ValueError(
                    f"{src}: gif.episode must be in [0, {self.n_episodes}), got {g.episode}"
                )

    @property
    def env_overrides(self) -> dict[str, Any]:
        """EnvConfig keyword overrides shared by every episode."""
        return dict(self.env)

    def tasks(self) -> list[EpisodeTask]:
        """Every (predictor, policy, episode) task, in sweep order."""
        return [
            EpisodeTask(
                predictor=pred,
                policy=pol.label,
                policy_spec=pol.spec,
                policy_params=pol.params,
                episode=i,
                seed=self.seed + i,
                env=self.env,
            )
            for pred in self.predictors
            for pol in self.policies
            for i in range(self.n_episodes)
        ]


def _freeze(mapping: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    def conv(v: Any) -> Any:
        return tuple(conv(x) for x in v) if isinstance(v, list | tuple) else v

    return tuple(sorted((str(k), conv(v)) for k, v in mapping.items()))


def parse_sweep(data: Any, source: str = "<sweep>") -> SweepConfig:
    """Validate a sweep mapping (the parsed YAML) into a :class:`SweepConfig`."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: a sweep file must be a mapping, got {type(data).__name__}")
    unknown = set(data) - _SWEEP_KEYS
    if unknown:
        raise ValueError(
            f"{source}: unknown key(s) {sorted(unknown)}; valid: {sorted(_SWEEP_KEYS)}"
        )
    for key in ("predictors", "policies", "n_episodes"):
        if key not in data:
            raise ValueError(f"{source}: missing required key {key!r}")
    predictors = data["predictors"]
    if not isinstance(predictors, list) or not all(isinstance(p, str) and p for p in predictors):
        raise ValueError(f"{source}: 'predictors' must be a list of predictor names/paths")
    raw_policies = data["policies"]
    if not isinstance(raw_policies, list):
        raise ValueError(f"{source}: 'policies' must be a list")
    policies = []
    for i, entry in enumerate(raw_policies):
        if isinstance(entry, str):
            policies.append(PolicyEntry(spec=entry, label=entry))
            continue
        if not isinstance(entry, Mapping) or "name" not in entry:
            raise ValueError(f"{source}: policies[{i}] must be a name or a mapping with 'name'")
        bad = set(entry) - {"name", "label", "params"}
        if bad:
            raise ValueError(f"{source}: policies[{i}] has unknown key(s) {sorted(bad)}")
        params = entry.get("params") or {}
        if not isinstance(params, Mapping):
            raise ValueError(f"{source}: policies[{i}].params must be a mapping")
        name = str(entry["name"])
        policies.append(
            PolicyEntry(spec=name, label=str(entry.get("label", name)), params=_freeze(params))
        )
    env = data.get("env") or {}
    if not isinstance(env, Mapping):
        raise ValueError(f"{source}: 'env' must be a mapping of EnvConfig fields")
    from envs.config import EnvConfig

    EnvConfig.from_kwargs(**dict(env))  # validate early, with the field names
    labels = [p.label for p in policies]
    gif_raw = data.get("gif", True)
    gif: GifSpec | None
    if gif_raw is False or gif_raw is None:
        gif = None
    elif gif_raw is True:
        gif = GifSpec(
            predictor=predictors[0] if predictors else "", policy=labels[0] if labels else ""
        )
    elif isinstance(gif_raw, Mapping):
        bad = set(gif_raw) - {"predictor", "policy", "episode"}
        if bad:
            raise ValueError(f"{source}: gif has unknown key(s) {sorted(bad)}")
        gif = GifSpec(
            predictor=str(gif_raw.get("predictor", predictors[0] if predictors else "")),
            policy=str(gif_raw.get("policy", labels[0] if labels else "")),
            episode=int(gif_raw.get("episode", 0)),
        )
    else:
        raise ValueError(f"{source}: 'gif' must be true, false or a mapping")
    return SweepConfig(
        predictors=tuple(predictors),
        policies=tuple(policies),
        n_episodes=data["n_episodes"],
        seed=data.get("seed", 0),
        env=_freeze(env),
        gif=gif,
        source=source,
    )


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and validate a sweep YAML file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file {path} does not exist")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: invalid YAML ({exc})") from None
    return parse_sweep(data, source=str(path))


# --------------------------------------------------------------------------- tasks
@dataclass(frozen=True)
class EpisodeTask:
    """One episode of a sweep; :func:`run_task` is a pure function of it."""

    predictor: str
    policy: str
    policy_spec: str
    policy_params: tuple[tuple[str, Any], ...]
    episode: int
    seed: int
    env: tuple[tuple[str, Any], ...]

    @property
    def key(self) -> tuple[str, str, int]:
        """(predictor, policy label, episode index)."""
        return (self.predictor, self.policy, self.episode)


def run_task(task: EpisodeTask) -> dict[str, Any]:
    """Run one task; never raises: failures give ``status="error"`` with the traceback."""
    record: dict[str, Any] = {
        "predictor": task.predictor,
        "policy": task.policy,
        "episode": task.episode,
        "seed": task.seed,
    }
    env_config = {**dict(task.env), "predictor": task.predictor}
    try:
        metrics = run_episode(
            env_config, task.policy_spec, task.seed, policy_params=dict(task.policy_params)
        )
    except Exception as exc:  # noqa: BLE001 - a crashing episode is recorded, the sweep goes on
        logger.warning("episode %s failed: %s: %s", task.key, type(exc).__name__, exc)
        record.update(
            status="error", error=f"{type(exc).__name__}: {exc}", traceback=traceback.format_exc()
        )
        return record
    record.update(status="ok", metrics=metrics)
    return record


def read_records(path: Path) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Records of ``episodes.jsonl`` by key (the last line of a key wins); a truncated
    last line (an interrupted write) is ignored."""
    records: dict[tuple[str, str, int], dict[str, Any]] = {}
    if not path.is_file():
        return records
    lines = path.read_text().splitlines()
    for i, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
            key = (rec["predictor"], rec["policy"], int(rec["episode"]))
        except (json.JSONDecodeError, KeyError, TypeError, ValueError):
            if i == len(lines) - 1:
                logger.warning("%s: ignoring a truncated last line", path)
                continue
            raise ValueError(f"{path}: line {i + 1} is not an episode record") from None
        records[key] = rec
    return records


class _Appender:
    """Appends records to episodes.jsonl, durably (flush + fsync after each)."""

    def __init__(self, path: Path) -> None:
        if path.is_file() and path.stat().st_size:
            with path.open("rb") as fh:
                fh.seek(-1, os.SEEK_END)
                needs_newline = fh.read(1) != b"\n"
        else:
            needs_newline = False
        self._fh = path.open("a", encoding="utf-8")
        if needs_newline:  # a previous run died mid-line
            self._fh.write("\n")

    def write(self, record: Mapping[str, Any]) -> dict[str, Any]:
        """Append one record; returns it as read back from disk (JSON round trip)."""
        line = json_line(record)
        self._fh.write(line + "\n")
        self._fh.flush()
        os.fsync(self._fh.fileno())
        return json.loads(line)

    def close(self) -> None:
        self._fh.close()


# --------------------------------------------------------------------------- backends
def _run_local(tasks: list[EpisodeTask], workers: int) -> Iterator[dict[str, Any]]:
    if workers == 1:
        for task in tasks:
            yield run_task(task)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(run_task, task) for task in tasks]
        for future in as_completed(futures):
            yield future.result()


def _run_ray(
    tasks: list[EpisodeTask], workers: int, address: str | None
) -> Iterator[dict[str, Any]]:
    import ray

    address = address or os.environ.get("RAY_ADDRESS") or None
    started = False
    if not ray.is_initialized():
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_task)
        pending = [remote.remote(task) for task in tasks]
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                yield ray.get(ref)
    finally:
        if started:
            ray.shutdown()


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did and wrote."""

    out: Path
    n_tasks: int
    n_run: int
    n_skipped: int
    n_errors: int
    summary: list[dict[str, Any]]
    files: dict[str, str]

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view (the ``--json`` output of ``thor-sim evaluate``)."""
        return {
            "out": str(self.out),
            "n_tasks": self.n_tasks,
            "n_run": self.n_run,
            "n_skipped": self.n_skipped,
            "n_errors": self.n_errors,
            "files": self.files,
            "summary": self.summary,
        }


def run_sweep(
    sweep: SweepConfig,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    report: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> SweepResult:
    """Run (or resume) a sweep into ``out``; write summary.csv, report.md, plots and GIF.

    Args:
        sweep: the parsed sweep.
        out: output directory (created).
        backend: ``local`` (in-process, or a spawn process pool when ``workers > 1``) or
            ``ray`` (``ray.init(address=...)`` with ``ray_address`` or ``RAY_ADDRESS``,
            else a local Ray with ``num_cpus=workers``).
        workers: parallel episodes.
        retry_errors: re-run keys whose record is an error.
        progress: show a progress bar with ETA on stderr.
        report: write report.md, plots and the GIF (summary.csv is always written).
        on_record: called with each new record (after it is on disk).
    """
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    episodes_path = out / EPISODES_FILE
    done = read_records(episodes_path)
    tasks = sweep.tasks()
    todo = [
        t
        for t in tasks
        if t.key not in done or (retry_errors and done[t.key].get("status") != "ok")
    ]
    n_skipped = len(tasks) - len(todo)
    if n_skipped:
        logger.info(
            "resuming: %d of %d episodes already in %s", n_skipped, len(tasks), episodes_path
        )
    stream: Iterable[dict[str, Any]]
    if backend == "ray" and todo:
        stream = _run_ray(todo, workers, ray_address)
    else:
        stream = _run_local(todo, workers)
    appender = _Appender(episodes_path)
    try:
        with _progress(len(todo), progress) as advance:
            for produced in stream:
                record = appender.write(produced)
                done[(record["predictor"], record["policy"], int(record["episode"]))] = record
                if on_record is not None:
                    on_record(record)
                advance(record)
    finally:
        appender.close()
    records = [done[t.key] for t in tasks if t.key in done]  # sorted by key (sweep order)
    summary = summarise_records(sweep, records)
    files = {"episodes": str(episodes_path), "summary": str(out / SUMMARY_FILE)}
    write_summary_csv(summary, out / SUMMARY_FILE)
    if report:
        from agents.report import write_report

        files.update(write_report(sweep, summary, records, out))
    n_errors = sum(1 for r in records if r.get("status") != "ok")
    return SweepResult(
        out=out,
        n_tasks=len(tasks),
        n_run=len(todo),
        n_skipped=n_skipped,
        n_errors=n_errors,
        summary=summary,
        files=files,
    )


class _progress:
    """Context manager yielding ``advance(record)``; a rich progress bar with ETA."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = total
        self.enabled = enabled and total > 0
        self._progress: Any = None

    def __enter__(self) -> Callable[[dict[str, Any]], None]:
        if not self.enabled:
            return lambda record: None
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self._progress = Progress(
            TextColumn("[bold]episodes"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("errors {task.fields[errors]}"),
            TimeElapsedColumn(),
            TextColumn("ETA"),
            TimeRemainingColumn(),
            console=Console(stderr=True),
        )
        self._progress.start()
        task = self._progress.add_task("sweep", total=self.total, errors=0)
        errors = 0

        def advance(record: dict[str, Any]) -> None:
            nonlocal errors
            errors += record.get("status") != "ok"
            self._progress.update(task, advance=1, errors=errors)

        return advance

    def __exit__(self, *exc: Any) -> None:
        if self._progress is not None:
            self._progress.stop()


# --------------------------------------------------------------------------- summary
def summarise_records(sweep: SweepConfig, records: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per predictor × policy (sweep order) from records sorted by key.

    Each row: ``predictor``, ``policy``, ``n_episodes`` (finished without error),
    ``n_errors``, and ``metrics``: ``thor_sim.metrics.aggregate`` of the scalar episode
    metrics (name → {mean, ci_low, ci_high, n}).
    """
    from thor_sim.metrics import aggregate

    rows = []
    for pred in sweep.predictors:
        for pol in sweep.policies:
            group = [r for r in records if r["predictor"] == pred and r["policy"] == pol.label]
            ok = [r["metrics"] for r in group if r.get("status") == "ok"]
            rows.append(
                {
                    "predictor": pred,
                    "policy": pol.label,
                    "n_episodes": len(ok),
                    "n_errors": len(group) - len(ok),
                    "metrics": aggregate(ok) if ok else {},
                }
            )
    return rows


def metric_names(summary: list[dict[str, Any]]) -> list[str]:
    """Union of the aggregated metric names, first-seen order."""
    names: dict[str, None] = {}
    for row in summary:
        names.update(dict.fromkeys(row["metrics"]))
    return list(names)


def write_summary_csv(summary: list[dict[str, Any]], path: Path) -> None:
    """``summary.csv``: predictor, policy, n_episodes, n_errors, ``<m>_mean``,
    ``<m>_ci_low``, ``<m>_ci_high`` per scalar metric (empty when undefined)."""
    names = metric_names(summary)
    header = ["predictor", "policy", "n_episodes", "n_errors"]
    for name in names:
        header += [f"{name}_mean", f"{name}_ci_low", f"{name}_ci_high"]
    with path.open("w", newline="", encoding="utf-8") as fh:
        writer = csv.writer(fh)
        writer.writerow(header)
        for row in summary:
            line: list[Any] = [row["predictor"], row["policy"], row["n_episodes"], row["n_errors"]]
            for name in names:
                agg = row["metrics"].get(name, {})
                line += [_cell(agg.get(k)) for k in ("mean", "ci_low", "ci_high")]
            writer.writerow(line)


def _cell(value: Any) -> str:
    return "" if value is None else repr(float(value))
