"""The sampling noise of ``predictive-mpc``, drawn once per process and reused by every episode.

The planner's sampling generator restarts at its ``seed`` at every episode start and each
decision draws the same amount from it (``iterations · n_samples`` sequences of T steps ×
2 axes of standard normals, smoothed by one (2T, 2T) matrix), so decision k of every
episode plans with the same noise. :class:`NoiseStream` keeps the smoothed noise of the
first :data:`CACHED_DRAWS` decisions of an episode (at most :data:`CACHE_BYTES`; shared by every planner of the process
with the same seed, sample counts and smoothing: :func:`noise_stream`); a decision past
them draws from the episode's own generator, started where the stream's ends. The noise
is what the fresh generator would give, bit for bit.

Shapes: white noise (iterations · n, T, 2); smoothed noise (T, 2, iterations · n),
read-only.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Final

import numpy as np

CACHED_DRAWS: Final[int] = 256
"""Decisions per episode whose noise a stream keeps (12 KB each with the defaults)."""
CACHE_BYTES: Final[int] = 16 * 2**20
"""At most this much noise kept per stream: fewer decisions for many samples per round."""

_STREAMS: OrderedDict[tuple[Any, ...], NoiseStream] = OrderedDict()
_MAX_STREAMS: Final[int] = 8


class NoiseStream:
    """The smoothed noise of decisions 0, 1, … of an episode of one planner configuration.

    Args:
        seed: the planner's sampling seed.
        draws: sequences drawn per decision (``iterations · n_samples``).
        smoother: (2T, 2T) the smoothing and noise scales on (step, axis) rows.
    """

    def __init__(self, seed: int, draws: int, smoother: np.ndarray) -> None:
        self.seed = seed
        self.shape = (draws, smoother.shape[0] // 2, 2)
        self.smoother = smoother
        self._rng = np.random.default_rng(seed)
        self._cached: list[np.ndarray] = []
        per_draw = 8 * int(np.prod(self.shape))  # bytes of one decision's smoothed noise
        self.limit = min(CACHED_DRAWS, CACHE_BYTES // per_draw)
        """Decisions whose noise is kept."""
        # the generator after the kept decisions (set when they are all drawn)
        self._end_state: dict[str, Any] | None = None
        if self.limit == 0:
            self._end_state = self._rng.bit_generator.state

    def smooth(self, white: np.ndarray) -> np.ndarray:
        """(T, 2, draws) the smoothed noise of white noise (draws, T, 2)."""
        t_steps = self.shape[1]
        return (self.smoother @ white.reshape(-1, 2 * t_steps).T).reshape(t_steps, 2, -1)

    def noise(self, k: int, episode: dict[str, Any]) -> np.ndarray:
        """(T, 2, draws) read-only: the noise of decision ``k`` of an episode that has made
        decisions 0 .. k-1 through this method; ``episode`` holds that episode's generator
        past the cached decisions (an empty dict at the episode start)."""
        if k < len(self._cached):
            return self._cached[k]
        if k < self.limit:
            if k != len(self._cached):
                raise ValueError(f"noise of decision {k} asked before decision {len(self._cached)}")
            out = self.smooth(self._rng.standard_normal(self.shape))
            out.flags.writeable = False
            self._cached.append(out)
            if len(self._cached) == self.limit:
                self._end_state = self._rng.bit_generator.state
            return out
        rng = episode.get("rng")
        if rng is None:
            rng = episode["rng"] = np.random.default_rng(self.seed)
            rng.bit_generator.state = self._end_state
        return self.smooth(rng.standard_normal(self.shape))


def noise_stream(seed: int, draws: int, smoother: np.ndarray) -> NoiseStream:
    """The process's stream of this seed, draw count and smoothing (the few most recent
    configurations are kept)."""
    key = (seed, draws, smoother.shape, smoother.tobytes())
    stream = _STREAMS.get(key)
    if stream is None:
        stream = _STREAMS[key] = NoiseStream(seed, draws, smoother.copy())
        while len(_STREAMS) > _MAX_STREAMS:
            _STREAMS.popitem(last=False)
    else:
        _STREAMS.move_to_end(key)
    return stream
