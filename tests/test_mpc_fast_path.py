"""predictive-mpc's one-call decision (agents/planners/mpc/observed_decision.py) against its
step-by-step reference (PredictiveMPC.act_reference), and the process-wide sampling noise
(agents/planners/mpc/noise.py) against a generator restarted at the seed: bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from agents.episodes import make_env
from agents.planners.mpc import noise as noise_module
from agents.planners.mpc.noise import NoiseStream
from agents.registry import get_policy

T = 12


def _state_bytes(mpc) -> list[bytes]:
    """Everything a decision leaves in the episode state, as bytes."""
    st = mpc._state
    return [
        mpc.planned_path.tobytes(),  # made when read after the compiled decision
        st.plan.tobytes(),
        st.guess.tobytes(),
        np.ascontiguousarray(st.memory.tracks).tobytes(),
        st.memory.ages.tobytes(),
        repr((st.warm_started, st.steps, st.draws, st.goal)).encode(),
    ]


@pytest.mark.parametrize(
    ("model", "memory_steps"), [("unicycle", 5), ("holonomic", 5), ("unicycle", 0)]
)
def test_compiled_decisions_equal_the_reference_over_whole_episodes(model, memory_steps):
    """Built-in warehouse episodes with cvm forecasts (people vanish in tracking dropouts:
    the memory keeps ghosts), driven by the compiled planner's noisy actions; the
    reference planner decides every observation too."""
    env = make_env({"predictor": "cvm", "robot_model": model})
    fast = get_policy("predictive-mpc", env_config=env.config, memory_steps=memory_steps)
    plain = get_policy("predictive-mpc", env_config=env.config, memory_steps=memory_steps)
    object.__setattr__(plain, "_plain", True)
    rng = np.random.default_rng(0)
    decisions, ghosts, warm = 0, 0, 0
    for episode in range(4):
        obs, _ = env.reset(seed=episode)
        start = np.ones(1, dtype=bool)
        while True:
            got, _ = fast.predict(obs, episode_start=start)
            want, _ = plain.predict(obs, episode_start=start)
            start = np.zeros(1, dtype=bool)
            assert got.dtype == want.dtype == np.float32
            assert got.tobytes() == want.tobytes(), decisions
            assert _state_bytes(fast) == _state_bytes(plain), decisions
            decisions += 1
            present = int((np.asarray(obs["people_mask"]) > 0.5).sum())
            ghosts += len(fast._state.memory.tracks) > present
            warm += fast.warm_started
            action = np.clip(got + rng.normal(0.0, 0.3, 2), -1, 1).astype(np.float32)
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
    assert decisions > 60 and warm == decisions - 4
    if memory_steps:
        assert ghosts > 0  # the memory's ghost path was exercised
    else:
        assert len(fast._state.memory.tracks) == 0


def _fresh(seed: int, draws: int, smoother: np.ndarray, count: int) -> list[np.ndarray]:
    """The smoothed noise of decisions 0 .. count-1 from a generator restarted at ``seed``
    (what each decision drew before the stream)."""
    rng = np.random.default_rng(seed)
    return [
        (smoother @ rng.standard_normal((draws, T, 2)).reshape(-1, 2 * T).T).reshape(T, 2, -1)
        for _ in range(count)
    ]


def test_noise_stream_equals_a_restarted_generator_past_its_cache(monkeypatch):
    monkeypatch.setattr(noise_module, "CACHED_DRAWS", 3)
    smoother = np.random.default_rng(7).normal(size=(2 * T, 2 * T))
    stream = NoiseStream(5, 4, smoother)
    want = _fresh(5, 4, smoother, 8)
    first: dict = {}
    got = [stream.noise(k, first) for k in range(5)]  # through the cache and past it
    second: dict = {}  # a second episode: all 8 (the cached 3, then its own generator)
    again = [stream.noise(k, second) for k in range(8)]
    got += [stream.noise(k, first) for k in range(5, 8)]
    for k in range(8):
        assert got[k].tobytes() == want[k].tobytes(), k
        assert again[k].tobytes() == want[k].tobytes(), k
    assert not got[0].flags.writeable  # the cached noise is shared: read-only
    assert len(stream._cached) == 3


@pytest.mark.parametrize("kept", [2, 0])
def test_noise_stream_keeps_at_most_its_bytes(monkeypatch, kept):
    """Many samples per round: only as many decisions as fit in CACHE_BYTES are kept (none
    when one does not fit), the rest drawn per episode; the same noise either way."""
    smoother = np.random.default_rng(8).normal(size=(2 * T, 2 * T))
    monkeypatch.setattr(noise_module, "CACHE_BYTES", kept * 6 * T * 2 * 8 + 7)
    stream = NoiseStream(2, 6, smoother)
    assert stream.limit == kept
    want = _fresh(2, 6, smoother, 5)
    for _ in range(2):  # two episodes
        episode: dict = {}
        for k in range(5):
            assert stream.noise(k, episode).tobytes() == want[k].tobytes(), k
    assert len(stream._cached) == kept


def test_planner_noise_restarts_at_every_episode():
    env = make_env({"predictor": "cvm"})
    mpc = get_policy("predictive-mpc", env_config=env.config, n_samples=5, iterations=2, seed=3)
    want = _fresh(3, 10, mpc._noise, 4)
    for _ in range(2):
        mpc.reset()
        for k in range(4):
            assert mpc._next_noise().tobytes() == want[k].tobytes(), k
