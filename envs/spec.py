"""Scripted episodes: a YAML/JSON spec pins one episode so it replays bit-for-bit.

Spec fields (YAML or JSON mapping):

- ``data``: recordings path, or a built-in split (``builtin:eval``, ``builtin:train``); null
  means ``builtin:eval``.
- ``layout``: layout file, or null for the shipped THÖR-MAGNI lab layout.
- ``recording``: recording name (required); a pattern or list (as ``EnvConfig.recording``)
  must select exactly one recording.
- ``start_time``: episode start on the recording clock [s] (required, on the 0.4 s grid).
- ``time_limit``: episode time limit [s] (required; the :class:`EnvConfig` field, checked
  there, so it is refused inside ``env:``). ``duration`` is its old name, still read:
  giving both with different values is an error.
- ``robot_start``: [x, y, heading] [m, m, rad] (required).
- ``goal``: [x, y] [m] (required).
- ``predictor``: predictor registry name or checkpoint path (default ``cvm``).
- exactly one of ``policy`` (``{name: ..., params: {...}}`` or a name) and ``actions``
  (a list of [a0, a1] normalised actions, one per 0.4 s step). Out-of-range action values
  are clipped to [-1, 1] by the environment; NaN/inf are an error. With ``actions`` the
  episode also ends (truncated) when the list runs out.
- ``seed``: integer seed (default 0).
- ``env``: further :class:`envs.config.EnvConfig` keys (e.g. ``robot_model``, ``reward``).

:func:`parse_spec` turns the env fields (``data`` … ``goal``, ``predictor`` and ``env``) into
one :class:`EnvConfig`, :attr:`EpisodeSpec.config`: every range is checked there, once.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from envs.config import (
    EnvConfig,
    is_number,
    strict_float,
    strict_int,
    strict_str,
)
from envs.rollout import action_list_actor, policy_actor, rollout
from thor_sim.config_paths import resolve_beside
from thor_sim.plugins import check_file_params
from thor_sim.yaml_io import YamlError, parse_json, parse_yaml, read_text

REQUIRED = ("recording", "start_time", "time_limit", "robot_start", "goal")
"""Required fields (all :class:`EnvConfig` fields: the episode's config pins them)."""
ALIASES = {"duration": "time_limit"}
"""Old field name → its name now (both given must agree)."""
KNOWN = (*REQUIRED, "data", "layout", "predictor", "policy", "actions", "seed", "env")
_ACCEPTED = (*KNOWN, *ALIASES)


logger = logging.getLogger(__name__)


class SpecError(ValueError):
    """A bad episode spec; the message names the file and the field."""


@dataclass(frozen=True)
class EpisodeSpec:
    """One scripted episode (see the module docstring for the fields).

    Attributes:
        config: the env config the spec pins (recording, start time, robot start, goal,
            time limit, predictor, data, layout and the ``env`` keys).
        policy, policy_params: the policy's name and parameters (None with ``actions``).
        actions: normalised actions, one per step (None with ``policy``).
        seed: the reset seed.
        source: the spec file, for messages.
    """

    config: EnvConfig
    policy: str | None = None
    policy_params: dict[str, Any] = field(default_factory=dict)
    actions: tuple[tuple[float, float], ...] | None = None
    seed: int = 0
    source: str = "<spec>"

    def __post_init__(self) -> None:
        if (self.policy is None) == (self.actions is None):
            raise SpecError(f"{self.source}: give exactly one of 'policy' and 'actions'")
        unpinned = [k for k in REQUIRED if getattr(self.config, k) is None]
        if unpinned:
            raise SpecError(f"{self.source}: the episode's config must pin {unpinned}")

    @property
    def time_limit(self) -> float:
        """The episode's time limit [s] (its config's)."""
        return self.config.time_limit

    def env_config(self) -> EnvConfig:
        """The environment configuration this spec pins (:attr:`config`)."""
        return self.config


def parse_spec(raw: Any, source: str = "<spec>") -> EpisodeSpec:
    """Validate a parsed YAML/JSON mapping into an :class:`EpisodeSpec`.

    Types are strict, as in :class:`EnvConfig`: numbers must be numbers (``"98"`` is
    refused), ``seed`` an integer >= 0, ``robot_start``/``goal`` lists of 3/2 numbers,
    names strings.
    """
    if not isinstance(raw, dict):
        raise SpecError(f"{source}: an episode spec must be a mapping, got {type(raw).__name__}")
    unknown = set(raw) - set(_ACCEPTED)
    if unknown:
        raise SpecError(f"{source}: unknown field(s) {sorted(unknown)}; known: {list(KNOWN)}")
    missing = [
        k for k in REQUIRED if k not in raw and not any(raw_k in raw for raw_k in _aliases_of(k))
    ]
    if missing:
        raise SpecError(f"{source}: missing required field(s) {missing}")
    try:
        return _parse_fields(raw, source)
    except SpecError:
        raise
    except ValueError as exc:
        raise SpecError(f"{source}: {exc}") from None


def _aliases_of(name: str) -> list[str]:
    return [old for old, new in ALIASES.items() if new == name]


def _time_limit(raw: dict[str, Any], source: str) -> float:
    """``time_limit`` [s], or its old name ``duration``; both must agree when both are given
    (the value is checked by :class:`EnvConfig`)."""
    given = {
        k: strict_float(raw[k], k) for k in ("time_limit", *_aliases_of("time_limit")) if k in raw
    }
    values = {repr(v): v for v in given.values()}  # by repr: NaN agrees with NaN
    if len(values) > 1:
        raise SpecError(
            f"{source}: duration ({given['duration']} s) and time_limit "
            f"({given['time_limit']} s) disagree; duration is the old name of time_limit: "
            "give time_limit only"
        )
    if "time_limit" not in given:
        logger.warning("%s: 'duration' is the old name of 'time_limit'; rename it", source)
    return next(iter(values.values()))


def _optional_str(raw: dict[str, Any], key: str) -> str | None:
    value = raw.get(key)
    return None if value is None else strict_str(value, key)


def _parse_fields(raw: dict[str, Any], source: str) -> EpisodeSpec:
    policy, params = raw.get("policy"), {}
    if isinstance(policy, dict):
        if "name" not in policy:
            raise SpecError(f"{source}: policy: needs a 'name'")
        unknown = set(policy) - {"name", "params"}
        if unknown:
            raise SpecError(
                f"{source}: policy: unknown key(s) {sorted(unknown)}; known: name, params"
            )
        raw_params = policy.get("params") or {}
        if not isinstance(raw_params, dict):
            raise SpecError(
                f"{source}: policy.params: expected a mapping, got {raw_params!r} "
                f"({type(raw_params).__name__})"
            )
        params = dict(raw_params)
        try:
            check_file_params(params)
        except ValueError as exc:
            raise SpecError(f"{source}: policy.{exc}") from None
        policy = strict_str(policy["name"], "policy.name")
    elif policy is not None:
        policy = strict_str(policy, "policy")
    actions = raw.get("actions")
    if actions is not None:
        if not isinstance(actions, list) or not actions:
            raise SpecError(f"{source}: actions must be a non-empty list of [a0, a1] pairs")
        parsed = []
        for i, a in enumerate(actions):
            if not isinstance(a, list | tuple) or len(a) != 2 or not all(is_number(v) for v in a):
                raise SpecError(f"{source}: actions[{i}] must be two numbers, got {a!r}")
            pair = (float(a[0]), float(a[1]))
            if not all(math.isfinite(v) for v in pair):
                raise SpecError(f"{source}: actions[{i}] must be finite, got {list(pair)}")
            parsed.append(pair)
        actions = tuple(parsed)
    time_limit = _time_limit(raw, source)
    seed = strict_int(raw.get("seed", 0), "seed")
    if seed < 0:
        raise SpecError(f"{source}: seed must be an integer >= 0, got {seed}")
    env = raw.get("env") or {}
    if not isinstance(env, dict):
        raise SpecError(f"{source}: env must be a mapping of EnvConfig keys")
    not_names = [k for k in env if not isinstance(k, str)]
    if not_names:
        raise SpecError(f"{source}: env: keys must be EnvConfig field names, got {not_names}")
    overlap = sorted(set(env) & set(_ACCEPTED))
    if overlap:
        raise SpecError(
            f"{source}: env: keys {overlap} belong at the top level of the spec (one place "
            "per setting: the top-level value would override them)"
        )
    config = EnvConfig.from_kwargs(
        **env,
        data=_optional_str(raw, "data"),
        layout=_optional_str(raw, "layout"),
        recording=raw["recording"],
        start_time=strict_float(raw["start_time"], "start_time"),
        robot_start=raw["robot_start"],
        goal=raw["goal"],
        time_limit=time_limit,
        predictor=strict_str(raw.get("predictor", "cvm"), "predictor"),
    )
    return EpisodeSpec(
        config=config,
        policy=policy,
        policy_params=params,
        actions=actions,
        seed=seed,
        source=source,
    )


def load_spec(path: str | Path) -> EpisodeSpec:
    """Read an episode spec file (``.yaml``/``.yml``/``.json``; duplicate keys refused).

    ``data`` and ``layout`` are relative to the spec file
    (:func:`thor_sim.config_paths.resolve_beside`).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"episode spec {path} not found")
    try:
        text = read_text(path)
        raw = parse_json(text, str(path)) if path.suffix == ".json" else parse_yaml(text, str(path))
    except YamlError as exc:
        what = "" if exc.not_text else f"not valid {'JSON' if path.suffix == '.json' else 'YAML'}: "
        raise SpecError(f"{path}: {what}{exc.reason}") from None
    if isinstance(raw, dict):
        for key in ("data", "layout"):
            if isinstance(raw.get(key), str):
                raw[key] = resolve_beside(raw[key], path, key)
    return parse_spec(raw, source=str(path))


@dataclass(frozen=True)
class EpisodeResult:
    """Outcome of one scripted episode.

    Attributes:
        metrics: ``info["episode_metrics"]``.
        total_reward: undiscounted return.
        n_steps: policy steps taken.
        frames: rendered RGB frames (H, W, 3) uint8 when rendering was asked for.
    """

    metrics: dict[str, Any]
    total_reward: float
    n_steps: int
    frames: tuple[np.ndarray, ...] = ()


def run_spec(
    spec: EpisodeSpec,
    *,
    policy: Any = None,
    render: bool = False,
) -> EpisodeResult:
    """Run one scripted episode.

    Args:
        spec: the episode.
        policy: an object with SB3's ``predict(obs, state, episode_start, deterministic)``
            when the spec names a policy (the command line resolves the name); ignored
            for an ``actions`` spec.
        render: collect ``rgb_array`` frames.
    """
    from envs.episode_checks import check_window
    from envs.sources import select_recordings
    from envs.warehouse_nav import WarehouseNavEnv
    from thor_sim.data.errors import DataError

    if spec.policy is not None and policy is None:
        raise SpecError(f"{spec.source}: policy {spec.policy!r} was not resolved")
    try:
        env = WarehouseNavEnv(config=spec.config, render_mode="rgb_array" if render else None)
        selected = select_recordings(env.recordings, spec.config.recording)
        if len(selected) != 1:
            names = [r.name for r in selected]
            raise ValueError(
                f"recording: an episode spec pins one recording; "
                f"{spec.config.recording!r} selects {len(names)}: {names[:20]}"
            )
        rec = selected[0]
        t0 = float(spec.config.start_time)  # type: ignore[arg-type] # pinned
        start = int(round((t0 - rec.times[0]) / rec.dt))
        if 0 <= start < rec.n_steps and abs(rec.times[start] - t0) <= rec.dt / 4:
            check_window(rec, start, env.config, refuse=True)  # the whole episode must fit
        obs, _ = env.reset(seed=spec.seed)
    except (KeyError, DataError, ValueError) as exc:
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else exc
        raise SpecError(f"{spec.source}: {msg}") from None
    frames: list[np.ndarray] = []
    if spec.actions is not None:
        act, n_max = action_list_actor(spec.actions), len(spec.actions)
    else:
        # rendered frames show the plan of a policy that exposes one
        act = policy_actor(policy, show_plan_on=env if render else None)
        n_max = env.config.max_steps
    env.render_labels = {"policy": spec.policy or "scripted actions", "seed": str(spec.seed)}
    try:
        result = rollout(
            env,
            act,
            max_steps=n_max,
            on_frame=frames.append if render else None,
            reset_obs=obs,
        )
        metrics = result.metrics
        if metrics is None:  # the action list ran out first
            metrics = env.episode_metrics(success=False, timeout=True)
    finally:
        env.close()
    total, steps = result.total_reward, result.n_steps
    return EpisodeResult(metrics=metrics, total_reward=total, n_steps=steps, frames=tuple(frames))
