"""The building blocks of a sweep: episode keys and cells, policy entries, the
paired-comparison reference (and its parsing), the GIF choice and :class:`EpisodeTask`.

Re-exported by :mod:`agents.experiments.sweep.config`, which parses a sweep file into them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from envs.config import EnvConfig
from thor_sim.errors import UserError

Key = tuple[str, str, int] | tuple[str, str, int, str]
"""(predictor, policy label, episode index), plus the variant name in sweeps with
``variants``."""
Cell = tuple[str, str, str]
"""(predictor, policy label, variant name); the variant is ``""`` without ``variants``."""


class SweepError(UserError):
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
class ReferenceSpec:
    """A paired-comparison reference: a predictor, a policy label and a variant, each
    None for "the compared cell's own" (``ReferenceSpec(variant="replay")`` compares every
    cell with the replay variant of its own predictor and policy)."""

    predictor: str | None = None
    policy: str | None = None
    variant: str | None = None

    def of(self, cell: tuple[str, str, str]) -> tuple[str, str, str]:
        """The reference cell of ``cell`` (predictor, policy label, variant)."""
        pred, label, variant = cell
        return (
            self.predictor if self.predictor is not None else pred,
            self.policy if self.policy is not None else label,
            self.variant if self.variant is not None else variant,
        )


@dataclass(frozen=True)
class GifSpec:
    """Which episode becomes ``episode.gif``."""

    predictor: str
    policy: str
    episode: int = 0


@dataclass(frozen=True)
class EpisodeTask:
    """One episode of a sweep; :func:`agents.experiments.sweep.backends.run_task` is a pure function
    of it (frozen and picklable: it travels to pool and Ray workers as it is).

    Attributes:
        predictor: the predictor spec (the config's ``predictor``).
        policy, policy_spec, policy_params: the policy's label, name or path, parameters.
        episode, seed: the episode index and its reset seed.
        env: the episode's env config (its cell's, with ``predictor``).
        variant: the variant name (``""`` without ``variants``).
    """

    predictor: str
    policy: str
    policy_spec: str
    policy_params: tuple[tuple[str, Any], ...]
    episode: int
    seed: int
    env: EnvConfig
    variant: str = ""

    @property
    def key(self) -> Key:
        """(predictor, policy label, episode index[, variant])."""
        if self.variant:
            return (self.predictor, self.policy, self.episode, self.variant)
        return (self.predictor, self.policy, self.episode)


def _parse_reference(
    raw: Any, predictors: list[str], labels: list[str], variants: list[str], source: str
) -> tuple[ReferenceSpec, ...]:
    """``reference``: one reference or a list of them (every cell is compared with each);
    a reference is a string (matched against the sweep's names, which may contain ``/``)
    or a mapping with any of ``predictor``, ``policy``, ``variant`` (keys left out: the
    compared cell's own). Absent: ``()`` (the default reference)."""
    if raw is None:
        return ()
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise SweepError(f"{source}: 'reference' is an empty list; leave it out for the default")
    out = tuple(_parse_one_reference(item, predictors, labels, variants, source) for item in items)
    if len(set(out)) != len(out):
        raise SweepError(f"{source}: 'reference' lists the same reference twice")
    return out


def _parse_one_reference(
    raw: Any, predictors: list[str], labels: list[str], variants: list[str], source: str
) -> ReferenceSpec:
    if isinstance(raw, Mapping):
        bad = set(raw) - {"predictor", "policy", "variant"}
        if bad or not raw:
            raise SweepError(
                f"{source}: a reference mapping takes 'predictor', 'policy' and/or 'variant'; "
                f"got keys {sorted(raw)}"
            )
        for k, v in raw.items():
            if not isinstance(v, str):
                raise SweepError(f"{source}: reference.{k} must be a string, got {v!r}")
        return ReferenceSpec(raw.get("predictor"), raw.get("policy"), raw.get("variant"))
    if not isinstance(raw, str) or not raw:
        raise SweepError(
            f"{source}: 'reference' must be 'predictor[/policy[/variant]]', a mapping or a "
            f"list of those, got {raw!r}"
        )
    matches: set[ReferenceSpec] = set()
    for pred in predictors:
        if raw == pred:
            matches.add(ReferenceSpec(pred))
        for label in labels:
            if raw == f"{pred}/{label}":
                matches.add(ReferenceSpec(pred, label))
            for var in variants:
                if raw == f"{pred}/{label}/{var}":
                    matches.add(ReferenceSpec(pred, label, var))
    if not matches:
        raise SweepError(
            f"{source}: reference {raw!r} names no cell; expected 'predictor', "
            f"'predictor/policy' or 'predictor/policy/variant' with predictors {predictors}, "
            f"policy labels {labels}" + (f", variants {variants}" if variants else "")
        )
    if len(matches) > 1:
        raise SweepError(
            f"{source}: reference {raw!r} is ambiguous ({sorted(map(str, matches))}); "
            "use the mapping form {predictor: ..., policy: ..., variant: ...}"
        )
    return matches.pop()


def _parse_flag(data: Mapping[str, Any], key: str, default: bool, source: str) -> bool:
    """A true/false key of a sweep file (``html``, ``allow_in_sample``)."""
    value = data.get(key, default)
    if not isinstance(value, bool):
        raise SweepError(f"{source}: {key!r} must be true or false, got {value!r}")
    return value
