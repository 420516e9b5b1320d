"""``ThorSim/WarehouseNav-v1`` as a Gymnasium ``VectorEnv`` over the batched core.

:class:`WarehouseNavVectorEnv` holds ``num_envs`` WarehouseNavEnvs sharing one predictor
and steps them with :class:`envs.vector.BatchedCore` (one predictor call per step for all
envs). Each env's observation, reward, flags and info are exactly those of the env stepped
alone (``SyncVectorEnv`` over the same envs gives the same arrays). All three of
Gymnasium's autoreset modes (:class:`gymnasium.vector.AutoresetMode`):

- ``NEXT_STEP`` (Gymnasium's default): the step after an episode ended resets that env
  (its action is ignored; reward 0, flags false).
- ``SAME_STEP`` (what stable-baselines3 expects): the ending step resets the env at once;
  ``infos["final_obs"]`` / ``infos["final_info"]`` hold the last observation and info.
- ``DISABLED`` (sweeps): an ended env is reset only by ``reset(options={"reset_mask": m})``;
  stepping it before raises.

``max_episode_steps`` truncates every episode after that many steps, with
``info["episode_metrics"]`` as the env's own time limit gives it. Infos are Gymnasium's
batched dicts (``infos[key][i]``, mask ``infos["_" + key]``), except that
``infos["episode_metrics"][i]`` is env i's whole metrics dict; :func:`info_row` gives back
one env's info.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from itertools import chain
from operator import itemgetter
from typing import Any, Final

import numpy as np
from gymnasium.spaces import Box
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space, iterate

from envs.config import EnvConfig
from envs.vector import BatchedCore
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Predictor, get_predictor

METRICS_KEY = "episode_metrics"


def _autoreset_mode(value: AutoresetMode | str) -> AutoresetMode:
    try:
        return AutoresetMode(value)
    except ValueError:
        names = [m.value for m in AutoresetMode]
        raise ValueError(f"autoreset_mode must be one of {names}, got {value!r}") from None


class WarehouseNavVectorEnv(VectorEnv):
    """``num_envs`` WarehouseNavEnvs stepped as one batch (one predictor call per step).

    Args:
        num_envs: number of envs (>= 1).
        config: an :class:`EnvConfig` (or keyword config, as ``gym.make`` passes it); a
            predictor named by a string is built once and shared by every env.
        autoreset_mode: a :class:`gymnasium.vector.AutoresetMode` or its value.
        max_episode_steps: truncate episodes after this many steps (None: the env's own
            ``time_limit`` only).
        render_mode: passed to every env.
        scene_layout, scene_recordings: a programmatic scene (as ``WarehouseNavEnv``).
    """

    def __init__(
        self,
        num_envs: int,
        config: EnvConfig | None = None,
        *,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
        scene_layout: Any = None,
        scene_recordings: Any = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(num_envs, int) or isinstance(num_envs, bool) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if max_episode_steps is not None and (
            not isinstance(max_episode_steps, int)
            or isinstance(max_episode_steps, bool)
            or max_episode_steps < 1
        ):
            raise ValueError(
                f"max_episode_steps must be a positive integer or None, got {max_episode_steps!r}"
            )
        if config is None:
            config = EnvConfig.from_kwargs(**kwargs)
        elif kwargs:
            raise ValueError("pass either config= or keyword config, not both")
        if not isinstance(config.predictor, Predictor):
            config = dataclasses.replace(config, predictor=get_predictor(config.predictor))
        scene = {"scene_layout": scene_layout, "scene_recordings": scene_recordings}
        self.envs = [
            WarehouseNavEnv(config, render_mode=render_mode, **scene) for _ in range(num_envs)
        ]
        self.core = BatchedCore(self.envs)
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.autoreset_mode = _autoreset_mode(autoreset_mode)
        self.max_episode_steps = max_episode_steps
        self.metadata = {**self.envs[0].metadata, "autoreset_mode": self.autoreset_mode}
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs: list[Any] = [None] * num_envs
        self._keys = tuple(self.single_observation_space.spaces)
        self._layout = _flat_layout(self.single_observation_space, num_envs)
        self._ended = np.zeros(num_envs, dtype=np.bool_)
        self._steps = np.zeros(num_envs, dtype=np.int64)

    # ------------------------------------------------------------------ gym API
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[Any, dict[str, Any]]:
        """Reset every env (or those of ``options["reset_mask"]`` (num_envs,) bool).

        ``seed``: None, an int (env i gets ``seed + i``) or one seed per env.
        """
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int | np.integer) and not isinstance(seed, bool):
            seeds = [int(seed) + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)  # type: ignore[arg-type]
            if len(seeds) != self.num_envs:
                raise ValueError(
                    f"reset: {len(seeds)} seeds for num_envs={self.num_envs}; "
                    "give one seed per env, an int or None"
                )
        options = dict(options or {})
        mask = options.pop("reset_mask", None)
        if mask is None:
            mask = np.ones(self.num_envs, dtype=np.bool_)
        elif not (
            isinstance(mask, np.ndarray)
            and mask.dtype == np.bool_
            and mask.shape == (self.num_envs,)
            and mask.any()
        ):
            raise ValueError(
                f"reset: options['reset_mask'] must be a bool array of shape ({self.num_envs},) "
                f"with at least one True, got {mask!r}"
            )
        rows: list[dict[str, Any] | None] = [None] * self.num_envs
        for i in np.flatnonzero(mask):
            self._obs[i], rows[i] = self.envs[i].reset(seed=seeds[i], options=options or None)
            self._ended[i], self._steps[i] = False, 0
        return self._batched(), stack_infos(rows)

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One step of every env (one predictor call for all envs that step)."""
        rows = list(iterate(self.action_space, actions))
        if len(rows) != self.num_envs:
            raise ValueError(f"step: {len(rows)} actions for num_envs={self.num_envs}")
        n = self.num_envs
        rewards, terminated, truncated = [0.0] * n, [False] * n, [False] * n
        infos: list[dict[str, Any] | None] = [None] * n
        resetting: set[int] = set()
        if self.autoreset_mode is AutoresetMode.NEXT_STEP and self._ended.any():
            resetting = set(np.flatnonzero(self._ended).tolist())
        stepping = {i: rows[i] for i in range(n) if i not in resetting}
        results = self.core.step_slots(stepping, isolate=False)
        same_step, limit = self.autoreset_mode is AutoresetMode.SAME_STEP, self.max_episode_steps
        for i in range(n):
            if i in resetting:
                self._obs[i], infos[i] = self.envs[i].reset()
                self._ended[i], self._steps[i] = False, 0
                continue
            obs, reward, term, trunc, info = results[i]  # type: ignore[misc]
            steps = self._steps[i] = self._steps[i] + 1
            if limit is not None and steps >= limit and not (term or trunc):
                trunc = True
                info = {**info, METRICS_KEY: self.envs[i].end_episode(timeout=True)}
            rewards[i], terminated[i], truncated[i] = reward, term, trunc
            self._obs[i] = obs
            ended = self._ended[i] = term or trunc
            if ended and same_step:
                final = {"final_obs": obs, "final_info": info}
                self._obs[i], info = self.envs[i].reset()
                info = {**final, **info}
                self._ended[i], self._steps[i] = False, 0
            infos[i] = info
        return (
            self._batched(),
            np.array(rewards, dtype=np.float64),
            np.array(terminated, dtype=np.bool_),
            np.array(truncated, dtype=np.bool_),
            stack_infos(infos),
        )

    def render(self) -> tuple[Any, ...] | None:
        """Every env's frame (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            return None
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()

    @property
    def n_predictor_calls(self) -> int:
        """Batched predictor calls made by :meth:`step`."""
        return self.core.n_predictor_calls

    def _batched(self) -> dict[str, np.ndarray]:
        """The envs' observations as one batch (fresh arrays each call): every entry
        (num_envs, n) C-contiguous, the values of ``np.stack`` over the envs."""
        obs = self._obs
        if self._layout is not None:
            # Every entry of every env in one copy, entry by entry (entry-major): each
            # entry's (num_envs, n) block is then a contiguous slice of it.
            flat = np.concatenate([o[k] for k in self._keys for o in obs])
            size, blocks = self._layout
            if flat.shape == (size,) and flat.dtype == np.float32:
                return {k: flat[a:b].reshape(shape) for k, a, b, shape in blocks}
        return {k: np.stack([o[k] for o in obs]) for k in self._keys}


def _flat_layout(
    space: Any, num_envs: int
) -> tuple[int, tuple[tuple[str, int, int, tuple[int, int]], ...]] | None:
    """Where each entry of a batch of ``num_envs`` observations of ``space`` lies in one
    flat float32 buffer, entry after entry: (total size, (key, start, end, (num_envs, n))
    per entry); None unless every entry is a 1-D float32 Box."""
    blocks, start = [], 0
    for key, box in space.spaces.items():
        if not (isinstance(box, Box) and len(box.shape) == 1 and box.dtype == np.float32):
            return None
        end = start + num_envs * box.shape[0]
        blocks.append((key, start, end, (num_envs, box.shape[0])))
        start = end
    return start, tuple(blocks)


def _column(values: list[Any], present: np.ndarray, key: str) -> Any:
    """One info key over the envs: Gymnasium's layout (numbers and arrays stacked, nested
    dicts recursed, anything else in an object array); ``episode_metrics`` whole."""
    every = bool(present.all())
    first = values[0] if every else next(v for v, p in zip(values, present, strict=True) if p)
    if isinstance(first, dict) and key != METRICS_KEY:
        return stack_infos(
            values if every else [v if p else None for v, p in zip(values, present, strict=True)]
        )
    kind = type(first)
    if kind in (int, float, bool) or isinstance(first, np.number):
        if every and all(type(v) is kind for v in values):
            return np.array(values, dtype=kind)
        column = np.zeros(len(values), dtype=kind)
    elif isinstance(first, np.ndarray):
        column = np.zeros((len(values), *first.shape), dtype=first.dtype)
    else:
        column = np.full(len(values), fill_value=None, dtype=object)
    for i in np.flatnonzero(present):
        column[i] = values[i]
    return column


def stack_infos(rows: Sequence[dict[str, Any] | None]) -> dict[str, Any]:
    """The envs' infos (None: no info) as one vector info: ``infos[key]`` over envs,
    ``infos["_" + key]`` (bool) the envs that have it; ``episode_metrics`` an object array
    of whole dicts (merged per metric, a metric None in one env and a number in another
    would come back as NaN)."""
    if rows and None not in rows:
        every = _stack_every(rows)  # type: ignore[arg-type]
        if every is not None:
            return every
    return _stack_general(rows)


def _stack_general(rows: Sequence[dict[str, Any] | None]) -> dict[str, Any]:
    """:func:`stack_infos` key by key, each with its mask of the envs that have it (the
    reference of :func:`_stack_every`)."""
    out: dict[str, Any] = {}
    keys = dict.fromkeys(k for row in rows if row for k in row)
    for key in keys:
        present = np.array([row is not None and key in row for row in rows], dtype=np.bool_)
        values = [row.get(key) if row is not None else None for row in rows]
        out[key] = _column(values, present, key)
        out[f"_{key}"] = present
    return out


def _stack_every(rows: Sequence[dict[str, Any]]) -> dict[str, Any] | None:
    """:func:`stack_infos` of infos that all have the keys of the first (None when one
    has other keys): the values of every key taken in one pass, each mask a row of one
    all-True array, numbers of one Python type in one ``np.array`` call."""
    keys = tuple(rows[0])
    if not keys:
        return None
    if len(keys) == 1:
        (key,) = keys
        if not all(len(row) == 1 and key in row for row in rows):
            return None
        columns: list[Any] = [[row[key] for row in rows]]
    else:
        if set(map(len, rows)) != {len(keys)}:
            return None
        get = itemgetter(*keys)
        try:
            table = [get(row) for row in rows]
        except KeyError:
            return None
        columns = list(zip(*table, strict=True))
    out: dict[str, Any] = {}
    n = len(rows)
    masks = np.ones((len(keys), n), dtype=np.bool_)
    if type(columns[0][0]) in _NUMBERS:
        kinds = set(map(type, chain.from_iterable(columns)))
        if len(kinds) == 1:  # one Python number type throughout: e.g. the reward terms
            table = np.array(columns, dtype=kinds.pop())
            for key, column, mask in zip(keys, table, masks, strict=True):
                out[key], out[f"_{key}"] = column, mask
            return out
    for key, values, mask in zip(keys, columns, masks, strict=True):
        kind = type(values[0])
        if kind in _NUMBERS and set(map(type, values)) == {kind}:
            out[key] = np.array(values, dtype=kind)
        elif kind is dict and key != METRICS_KEY:
            out[key] = stack_infos(values)
        elif kind is tuple or kind is str:
            column = np.empty(n, dtype=object)  # = np.full(n, None, dtype=object), filled
            for i, value in enumerate(values):
                column[i] = value
            out[key] = column
        else:
            out[key] = _column(list(values), mask, key)
        out[f"_{key}"] = mask
    return out


_NUMBERS: Final[frozenset[type]] = frozenset({float, int, bool})
"""The Python number types stacked by one ``np.array`` call of that dtype."""


def info_row(infos: dict[str, Any], index: int) -> dict[str, Any]:
    """Env ``index``'s info out of a vector env's batched ``infos`` (Gymnasium's layout:
    ``infos[key]`` an array over envs, ``infos["_" + key]`` the envs that have the key;
    nested dicts likewise); numpy scalars as Python numbers."""
    row: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_") or not infos.get(f"_{key}", np.zeros(index + 1, bool))[index]:
            continue
        item = info_row(value, index) if isinstance(value, dict) else value[index]
        row[key] = item.item() if isinstance(item, np.generic) else item
    return row


def make_vector_env(num_envs: int = 1, **kwargs: Any) -> WarehouseNavVectorEnv:
    """The ``vector_entry_point`` of ``ThorSim/WarehouseNav-v1`` (``gym.make_vec``): keyword
    config plus :class:`WarehouseNavVectorEnv`'s own arguments."""
    return WarehouseNavVectorEnv(num_envs, **kwargs)
