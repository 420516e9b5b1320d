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
    variants: {replay: {}, fast: {max_speed: 1.5}}   # optional: named env overrides
    reference: none/goal-seeker            # optional: the paired-comparison reference
    html: true                             # report.html beside report.md (default true)

``variants`` (optional) adds a third axis: every predictor × policy runs once per named
set of EnvConfig overrides (applied on top of ``env``; not ``predictor``, ``data`` or
``layout``). ``reference`` names the cell every other cell is compared with pair by pair
(``predictor``, ``predictor/policy`` or ``predictor/policy/variant``, or a mapping with
any of those keys; parts left out mean "the same as the compared cell"), or is a list of
such references (each cell is compared with each: ``[none, {variant: replay}]`` compares
every cell with the ``none`` predictor of its policy and variant, and with its own
predictor and policy under ``replay``). Default: the ``none`` predictor (the first
predictor when ``none`` is not in the sweep) with the same policy and variant.

The ``env`` mapping becomes one :class:`~envs.config.EnvConfig` here (``SweepConfig.env``),
each variant's config is that one with its overrides (``dataclasses.replace``), and every
task carries the config of its cell with its predictor: nothing after :func:`parse_sweep`
reads the raw mapping again.

Every (predictor, policy label, episode[, variant]) key is one :class:`EpisodeTask`, a pure function
of the key and the sweep. Tasks are generated lazily (:meth:`SweepConfig.iter_tasks`), so a
sweep of millions of episodes costs no memory before it runs.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

from agents.experiments.sweep.cells import (
    Cell,
    EpisodeTask,
    GifSpec,
    Key,
    PolicyEntry,
    ReferenceSpec,
    SweepError,
    _parse_flag,
    _parse_reference,
)
from envs.config import EnvConfig
from thor_sim.config_paths import resolve_beside
from thor_sim.errors import is_user_error
from thor_sim.yaml_io import YamlError, read_yaml

SWEEP_KEYS: Final[frozenset[str]] = frozenset(
    {"predictors", "policies", "n_episodes", "seed", "env", "gif", "variants", "reference"}
    | {"html", "allow_in_sample"}
)
"""Top-level keys of a sweep file."""

VARIANT_FORBIDDEN: Final[frozenset[str]] = frozenset({"predictor", "data", "layout"})
"""EnvConfig fields a variant may not override (the predictor is an axis; data and layout
are shared by every cell)."""
_NAME_RE: Final[re.Pattern[str]] = re.compile(r"[A-Za-z0-9_.+-]+")
NO_PREDICTOR: Final[str] = "none"
"""The predictor of :attr:`SweepConfig.env` and the variants' configs: a placeholder (the
predictor is an axis: each task's config names its own)."""


def env_config(overrides: Mapping[str, Any], where: str) -> EnvConfig:
    """The :class:`EnvConfig` of a sweep's ``env`` overrides (its predictor
    :data:`NO_PREDICTOR`); a bad key or value is a :class:`SweepError` naming ``where``."""
    try:
        keys = {str(k): v for k, v in overrides.items()}  # YAML keys may be numbers
        return EnvConfig.from_kwargs(**{**keys, "predictor": NO_PREDICTOR})
    except (ValueError, TypeError, LookupError) as exc:
        if not is_user_error(exc, lookup_and_type=True):
            raise
        raise SweepError(f"{where}: {exc}") from None


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


@dataclass(frozen=True)
class SweepConfig:
    """A parsed sweep file (see the module docstring).

    Attributes:
        env: the env config every cell shares (its predictor is a placeholder,
            :data:`NO_PREDICTOR`: each task's config names the task's predictor).
        variants: (name, overrides as written) per variant; the variant's config is
            :meth:`env_for` (``env`` with the overrides, checked when the sweep is made).
        allow_in_sample: in-sample cells accepted: no warning (still marked in-sample).
    """

    predictors: tuple[str, ...]
    policies: tuple[PolicyEntry, ...]
    n_episodes: int
    seed: int = 0
    env: EnvConfig = field(default_factory=lambda: EnvConfig(predictor=NO_PREDICTOR))
    gif: GifSpec | None = None
    variants: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = ()
    reference: tuple[ReferenceSpec, ...] = ()
    html: bool = True
    allow_in_sample: bool = False
    source: str = field(default="<sweep>", compare=False)
    _variant_envs: dict[str, EnvConfig] = field(
        init=False, default_factory=dict, repr=False, compare=False
    )
    _cell_envs: dict[tuple[str, str], EnvConfig] = field(
        init=False, default_factory=dict, repr=False, compare=False
    )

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
        if not isinstance(self.env, EnvConfig):
            raise TypeError(f"SweepConfig.env must be an EnvConfig, got {type(self.env).__name__}")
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

        names = [name for name, _ in self.variants]
        dupes = sorted({x for x in names if names.count(x) > 1})
        if dupes:
            raise SweepError(f"{src}: duplicate variant(s) {dupes}")
        for name, overrides in self.variants:
            if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
                raise SweepError(
                    f"{src}: variant name {name!r} must be a non-empty string of letters, "
                    "digits and _ . + -"
                )
            bad = sorted(set(dict(overrides)) & VARIANT_FORBIDDEN)
            if bad:
                raise SweepError(
                    f"{src}: variants.{name} must not set {bad} (the predictor is an axis; "
                    "data and layout are shared by every cell: run separate sweeps)"
                )
        for r in self.reference:
            if r.predictor is not None and r.predictor not in self.predictors:
                raise SweepError(
                    f"{src}: reference predictor {r.predictor!r} is not in 'predictors'"
                )
            if r.policy is not None and r.policy not in [p.label for p in self.policies]:
                raise SweepError(f"{src}: reference policy {r.policy!r} is not a policy label")
            if r.variant is not None and r.variant not in names:
                raise SweepError(
                    f"{src}: reference variant {r.variant!r} is not in 'variants' "
                    f"({sorted(names) or 'none defined'})"
                )
        for name, overrides in self.variants:
            self._variant_envs[name] = self._with_overrides(overrides, f"{src}: variants.{name}")

    def _with_overrides(self, overrides: tuple[tuple[str, Any], ...], where: str) -> EnvConfig:
        """``env`` with a variant's ``overrides`` (a :class:`SweepError` naming ``where``)."""
        try:
            return self.env.with_overrides(**dict(overrides))
        except (ValueError, TypeError, LookupError) as exc:
            if not is_user_error(exc, lookup_and_type=True):
                raise
            raise SweepError(f"{where}: {exc}") from None

    @property
    def variant_names(self) -> tuple[str, ...]:
        """The variant names, or ``("",)`` for a sweep without ``variants``."""
        return tuple(name for name, _ in self.variants) or ("",)

    def env_for(self, variant: str) -> EnvConfig:
        """The env config of one variant's cells (``env`` with the variant's overrides;
        ``env`` itself for ``""``); its predictor is :data:`NO_PREDICTOR`."""
        return self._variant_envs[variant] if variant else self.env

    def cell_env(self, predictor: str, variant: str = "") -> EnvConfig:
        """The env config of a cell's episodes: its variant's with ``predictor`` (made once
        per cell)."""
        key = (predictor, variant)
        if key not in self._cell_envs:
            self._cell_envs[key] = dataclasses.replace(self.env_for(variant), predictor=predictor)
        return self._cell_envs[key]

    def cells(self) -> list[Cell]:
        """Every (predictor, policy label, variant) cell in sweep order."""
        return [
            (pred, pol.label, var)
            for pred in self.predictors
            for pol in self.policies
            for var in self.variant_names
        ]

    def _reference_cells(self, cell: Cell) -> list[Cell]:
        """One reference cell of ``cell`` per ``reference`` (the default: the ``none``
        predictor, else the first, with the same policy and variant)."""
        if not self.reference:
            base = "none" if "none" in self.predictors else self.predictors[0]
            return [(base, cell[1], cell[2])]
        return [r.of(cell) for r in self.reference]

    def references_of(self, cell: Cell) -> list[Cell]:
        """The cells that ``cell`` is compared with pair by pair, one per ``reference``
        (see the module docstring), without ``cell`` itself and without repeats."""
        return [r for r in dict.fromkeys(self._reference_cells(cell)) if r != cell]

    def comparison_pairs(self) -> list[tuple[Cell, Cell]]:
        """Every (cell, reference) pair compared, in sweep order, each unordered pair once:
        when two cells are each other's reference (``reference: [none, cvm]`` makes
        ``none`` the reference of ``cvm`` and ``cvm`` that of ``none``), the pair whose
        reference comes from the earlier ``reference`` entry is kept (cvm vs none), its
        mirror dropped; sweep order breaks a tie."""
        cells = self.cells()
        best: dict[frozenset[Cell], tuple[tuple[int, int], tuple[Cell, Cell]]] = {}
        for order, cell in enumerate(cells):
            for k, ref in enumerate(self._reference_cells(cell)):
                if ref == cell:
                    continue
                key, rank = frozenset((cell, ref)), (k, order)
                if key not in best or rank < best[key][0]:
                    best[key] = (rank, (cell, ref))
        kept = {pair for _, pair in best.values()}
        return [(c, r) for c in cells for r in self.references_of(c) if (c, r) in kept]

    def reference_of(self, cell: Cell) -> Cell:
        """The cell of the first ``reference`` (or the default) for ``cell``."""
        return self._reference_cells(cell)[0]

    @property
    def n_tasks(self) -> int:
        """Number of (predictor, policy, episode) tasks."""
        return len(self.predictors) * len(self.policies) * len(self.variant_names) * self.n_episodes

    def policy(self, label: str) -> PolicyEntry:
        """The policy entry called ``label``."""
        return next(p for p in self.policies if p.label == label)

    def with_n_episodes(self, n_episodes: int) -> SweepConfig:
        """The same sweep with ``n_episodes`` episodes per cell (``--n-episodes``)."""
        return dataclasses.replace(self, n_episodes=n_episodes)

    def task(
        self, predictor: str, policy: PolicyEntry, episode: int, variant: str = ""
    ) -> EpisodeTask:
        """The task of one key."""
        return EpisodeTask(
            predictor=predictor,
            policy=policy.label,
            policy_spec=policy.spec,
            policy_params=policy.params,
            episode=episode,
            seed=self.seed + episode,
            env=self.cell_env(predictor, variant),
            variant=variant,
        )

    def iter_tasks(self, skip: Callable[[Key], bool] | None = None) -> Iterator[EpisodeTask]:
        """Every task in sweep order (predictor, policy, variant, episode), generated
        lazily; keys for which ``skip(key)`` is true are left out."""
        for pred in self.predictors:
            for pol in self.policies:
                for var in self.variant_names:
                    for i in range(self.n_episodes):
                        key: Key = (pred, pol.label, i, var) if var else (pred, pol.label, i)
                        if skip is None or not skip(key):
                            yield self.task(pred, pol, i, var)

    def tasks(self) -> list[EpisodeTask]:
        """Every task, in sweep order, as a list (small sweeps and tests)."""
        return list(self.iter_tasks())

    def order(self, key: Key) -> tuple[int, int, int, int] | None:
        """Sort key of ``key`` in sweep order, or None when the key is not in the sweep."""
        pred, label, episode = key[:3]
        variant = key[3] if len(key) > 3 else ""
        if pred not in self.predictors or not 0 <= int(episode) < self.n_episodes:
            return None
        labels = [p.label for p in self.policies]
        if label not in labels or variant not in self.variant_names:
            return None
        return (
            self.predictors.index(pred),
            labels.index(label),
            self.variant_names.index(variant),
            int(episode),
        )


def _freeze(mapping: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
    def conv(v: Any) -> Any:
        return tuple(conv(x) for x in v) if isinstance(v, list | tuple) else v

    return tuple(sorted((str(k), conv(v)) for k, v in mapping.items()))


def parse_sweep(data: Any, source: str = "<sweep>") -> SweepConfig:
    """Validate a sweep mapping (the parsed YAML) into a :class:`SweepConfig`.

    Only the structure is checked here; names, parameters, data and the env are resolved
    by :func:`agents.experiments.sweep.preflight.preflight`.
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
    if "predictor" in env:
        raise SweepError(
            f"{source}: 'env' must not set 'predictor'; list predictors under 'predictors'"
        )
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
    variants_raw = data.get("variants") or {}
    if not isinstance(variants_raw, Mapping):
        raise SweepError(
            f"{source}: 'variants' must be a mapping of name → EnvConfig overrides, "
            f"got {type(variants_raw).__name__}"
        )
    variants = []
    for name, overrides in variants_raw.items():
        overrides = overrides if overrides is not None else {}
        if not isinstance(overrides, Mapping):
            raise SweepError(
                f"{source}: variants.{name} must be a mapping of EnvConfig overrides, "
                f"got {type(overrides).__name__}"
            )
        variants.append((name, _freeze(overrides)))
    html = _parse_flag(data, "html", True, source)
    reference = _parse_reference(
        data.get("reference"), predictors, labels, list(variants_raw), source
    )
    return SweepConfig(
        predictors=tuple(predictors),
        policies=tuple(policies),
        n_episodes=data["n_episodes"],
        seed=data.get("seed", 0),
        env=env_config(env, f"{source}: env"),
        gif=gif,
        variants=tuple(variants),
        reference=reference,
        html=html,
        allow_in_sample=_parse_flag(data, "allow_in_sample", False, source),
        source=source,
    )


def load_sweep(path: str | Path) -> SweepConfig:
    """Read and validate a sweep YAML file (duplicate keys refused, errors on one line).

    ``env.data`` and ``env.layout`` are relative to the sweep file
    (:func:`thor_sim.config_paths.resolve_beside`).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"sweep file {path} does not exist or is not a file")
    try:
        data = read_yaml(path)
    except YamlError as exc:
        what = "" if exc.not_text else "invalid YAML: "
        raise SweepError(f"{path}: {what}{exc.reason}") from None
    if isinstance(data, Mapping) and isinstance(data.get("env"), Mapping):
        env = dict(data["env"])
        for key in ("data", "layout"):
            if isinstance(env.get(key), str):
                env[key] = resolve_beside(env[key], path, f"env.{key}")
        data = {**data, "env": env}
    return parse_sweep(data, source=str(path))
