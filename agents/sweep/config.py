"""The sweep file: schema, validation and the (lazy) episode task list.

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

Every (predictor, policy label, episode) key is one :class:`EpisodeTask`, a pure function
of the key and the sweep. Tasks are generated lazily (:meth:`SweepConfig.iter_tasks`), so a
sweep of millions of episodes costs no memory before it runs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import yaml

SWEEP_KEYS: Final[frozenset[str]] = frozenset(
    {"predictors", "policies", "n_episodes", "seed", "env", "gif"}
)
"""Top-level keys of a sweep file."""

Key = tuple[str, str, int]
"""(predictor, policy label, episode index)."""


class SweepError(ValueError):
    """A user error in a sweep (bad file, name, parameter, data, lock or --out).

    Raised before any episode runs; the CLI prints the message and exits with code 2.
    """


@dataclass(frozen=True)
class PolicyEntry:
    """One policy of a sweep: ``spec`` (name or path), its ``label`` and parameters."""

    spec: str
    label: str
    params: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if not self.spec or not self.label:
            raise SweepError(f"policy entries need a non-empty name and label, got {self!r}")


@dataclass(frozen=True)
class GifSpec:
    """Which episode becomes ``episode.gif``."""

    predictor: str
    policy: str
    episode: int = 0


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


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
            raise SweepError(f"{src}: 'predictors' must list at least one predictor")
        if not self.policies:
            raise SweepError(f"{src}: 'policies' must list at least one policy")
        for what, labels in (
            ("predictor", list(self.predictors)),
            ("policy label", [p.label for p in self.policies]),
        ):
            dupes = sorted({x for x in labels if labels.count(x) > 1})
            if dupes:
                raise SweepError(f"{src}: duplicate {what}(s) {dupes}")
        if not _is_int(self.n_episodes) or self.n_episodes < 1:
            raise SweepError(
                f"{src}: 'n_episodes' must be a positive integer, got {self.n_episodes!r}"
            )
        if not _is_int(self.seed) or self.seed < 0:
            raise SweepError(f"{src}: 'seed' must be an integer >= 0, got {self.seed!r}")
        if "predictor" in dict(self.env):
            raise SweepError(
                f"{src}: 'env' must not set 'predictor'; list predictors under 'predictors'"
            )
        if self.gif is not None:
            g = self.gif
            if g.predictor not in self.predictors:
                raise SweepError(f"{src}: gif.predictor {g.predictor!r} is not in 'predictors'")
            if g.policy not in [p.label for p in self.policies]:
                raise SweepError(f"{src}: gif.policy {g.policy!r} is not a policy label")
            if not _is_int(g.episode) or not 0 <= g.episode < self.n_episodes:
                raise SweepError(
                    f"{src}: gif.episode must be an integer in [0, {self.n_episodes}), "
                    f"got {g.episode!r}"
                )

    @property
    def env_overrides(self) -> dict[str, Any]:
        """EnvConfig keyword overrides shared by every episode."""
        return dict(self.env)

    @property
    def n_tasks(self) -> int:
        """Number of (predictor, policy, episode) tasks."""
        return len(self.predictors) * len(self.policies) * self.n_episodes

    def policy(self, label: str) -> PolicyEntry:
        """The policy entry called ``label``."""
        return next(p for p in self.policies if p.label == label)

    def with_n_episodes(self, n_episodes: int) -> SweepConfig:
        """The same sweep with ``n_episodes`` episodes per cell (``--n-episodes``)."""
        return dataclasses.replace(self, n_episodes=n_episodes)

    def task(self, predictor: str, policy: PolicyEntry, episode: int) -> EpisodeTask:
        """The task of one key."""
        return EpisodeTask(
            predictor=predictor,
            policy=policy.label,
            policy_spec=policy.spec,
            policy_params=policy.params,
            episode=episode,
            seed=self.seed + episode,
            env=self.env,
        )

    def iter_tasks(self, skip: Callable[[Key], bool] | None = None) -> Iterator[EpisodeTask]:
        """Every task in sweep order (predictor, policy, episode), generated lazily;
        keys for which ``skip(key)`` is true are left out."""
        for pred in self.predictors:
            for pol in self.policies:
                for i in range(self.n_episodes):
                    if skip is None or not skip((pred, pol.label, i)):
                        yield self.task(pred, pol, i)

    def tasks(self) -> list[EpisodeTask]:
        """Every task, in sweep order, as a list (small sweeps and tests)."""
        return list(self.iter_tasks())

    def order(self, key: Key) -> tuple[int, int, int] | None:
        """Sort key of ``key`` in sweep order, or None when the key is not in the sweep."""
        pred, label, episode = key
        if pred not in self.predictors or not 0 <= episode < self.n_episodes:
            return None
        labels = [p.label for p in self.policies]
        if label not in labels:
            return None
        return (self.predictors.index(pred), labels.index(label), episode)


def _freeze(mapping: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    def conv(v: Any) -> Any:
        return tuple(conv(x) for x in v) if isinstance(v, list | tuple) else v

    return tuple(sorted((str(k), conv(v)) for k, v in mapping.items()))


def parse_sweep(data: Any, source: str = "<sweep>") -> SweepConfig:
    """Validate a sweep mapping (the parsed YAML) into a :class:`SweepConfig`.

    Only the structure is checked here; names, parameters, data and the env are resolved
    by :func:`agents.sweep.preflight.preflight`.
    """
    if not isinstance(data, Mapping):
        raise SweepError(f"{source}: a sweep file must be a mapping, got {type(data).__name__}")
    unknown = set(data) - SWEEP_KEYS
    if unknown:
        raise SweepError(f"{source}: unknown key(s) {sorted(unknown)}; valid: {sorted(SWEEP_KEYS)}")
    for key in ("predictors", "policies", "n_episodes"):
        if key not in data:
            raise SweepError(f"{source}: missing required key {key!r}")
    predictors = data["predictors"]
    if not isinstance(predictors, list) or not all(isinstance(p, str) and p for p in predictors):
        raise SweepError(f"{source}: 'predictors' must be a list of predictor names/paths")
    raw_policies = data["policies"]
    if not isinstance(raw_policies, list):
        raise SweepError(f"{source}: 'policies' must be a list")
    policies = []
    for i, entry in enumerate(raw_policies):
        if isinstance(entry, str):
            policies.append(PolicyEntry(spec=entry, label=entry))
            continue
        if not isinstance(entry, Mapping) or "name" not in entry:
            raise SweepError(f"{source}: policies[{i}] must be a name or a mapping with 'name'")
        bad = set(entry) - {"name", "label", "params"}
        if bad:
            raise SweepError(f"{source}: policies[{i}] has unknown key(s) {sorted(bad)}")
        params = entry.get("params") or {}
        if not isinstance(params, Mapping):
            raise SweepError(f"{source}: policies[{i}].params must be a mapping")
        for what in ("name", "label"):
            if what in entry and not isinstance(entry[what], str):
                raise SweepError(
                    f"{source}: policies[{i}].{what} must be a string, got {entry[what]!r}"
                )
        name = entry["name"]
        policies.append(
            PolicyEntry(spec=name, label=entry.get("label", name), params=_freeze(params))
        )
    env = data.get("env") or {}
    if not isinstance(env, Mapping):
        raise SweepError(f"{source}: 'env' must be a mapping of EnvConfig fields")
    labels = [p.label for p in policies]
    first_pred = predictors[0] if predictors else ""
    first_pol = labels[0] if labels else ""
    gif_raw = data.get("gif", True)
    gif: GifSpec | None
    if gif_raw is False or gif_raw is None:
        gif = None
    elif gif_raw is True:
        gif = GifSpec(predictor=first_pred, policy=first_pol)
    elif isinstance(gif_raw, Mapping):
        bad = set(gif_raw) - {"predictor", "policy", "episode"}
        if bad:
            raise SweepError(f"{source}: gif has unknown key(s) {sorted(bad)}")
        gif = GifSpec(
            predictor=gif_raw.get("predictor", first_pred),
            policy=gif_raw.get("policy", first_pol),
            episode=gif_raw.get("episode", 0),
        )
    else:
        raise SweepError(f"{source}: 'gif' must be true, false or a mapping")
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
        raise FileNotFoundError(f"sweep file {path} does not exist or is not a file")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise SweepError(
            f"{path}: not a UTF-8 text file ({exc.reason} at byte {exc.start})"
        ) from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise SweepError(f"{path}: invalid YAML ({exc})") from None
    return parse_sweep(data, source=str(path))


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of a sweep; :func:`agents.sweep.backends.run_task` is a pure function
    of it."""

    predictor: str
    policy: str
    policy_spec: str
    policy_params: tuple[tuple[str, Any], ...]
    episode: int
    seed: int
    env: tuple[tuple[str, Any], ...]

    @property
    def key(self) -> Key:
        """(predictor, policy label, episode index)."""
        return (self.predictor, self.policy, self.episode)
