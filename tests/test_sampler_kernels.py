"""The compiled predictive-sampler (agents.planners.sampler.kernels) scores bit for bit like its
direct numpy formulation, on hand-built scenes and on observations of real episodes."""

from __future__ import annotations

import numpy as np
import pytest
from policy_files import TINY_ENV

from agents.planners.sampler.kernels import obstacle_points_compiled
from agents.planners.sampler.planner import PredictiveSampler, obstacle_points
from agents.protocol import RobotLimits, structure_observation
from agents.registry import get_policy
from envs.warehouse_nav import WarehouseNavEnv


def _scene(k: int = 3, people: int = 2, rays: int = 8, wall: float | None = 1.2) -> dict:
    """One structured observation: goal ahead-left, moving robot, ``people`` of ``k``
    slots present with forecasts, a wall at ``wall`` m on the rays facing +y."""
    t = np.arange(1, 13)[:, None] * 0.4
    forecast = np.zeros((k, 12, 2))
    for j in range(people):
        start, vel = np.array([2.0 + j, -1.0 + j]), np.array([-0.5, 0.3 * j])
        forecast[j] = start + t * vel
    ranges = np.full(rays, 5.0)
    if wall is not None:
        ranges[1 : rays // 2] = wall
    return {
        "robot": np.array([4.0, 1.5, 0.6, 0.0, 0.2]),
        "people_position": forecast[:, 0] - 0.2,
        "people_mask": (np.arange(k) < people).astype(float),
        "forecast": forecast,
        "forecast_mask": (np.arange(k) < people - 1).astype(float),  # last one: held
        "ranges": ranges,
    }


@pytest.mark.parametrize(
    "scene",
    [_scene(), _scene(people=0), _scene(wall=None), _scene(people=3, wall=0.2)],
    ids=["people-and-wall", "no-people", "no-wall", "wall-contact"],
)
def test_compiled_scores_equal_the_numpy_formulation(scene):
    sampler = PredictiveSampler(n_random=7, seed=2)
    actions = sampler.candidates()
    np.testing.assert_array_equal(
        sampler.scores(actions, scene), sampler.scores_numpy(actions, scene)
    )


def test_compiled_scores_on_episode_observations():
    env = WarehouseNavEnv(**TINY_ENV, predictor="cvm")
    sampler = get_policy("predictive-sampler", env_config=env.config)
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(120):
        st, _ = structure_observation(obs)
        one = {k: v[0] for k, v in st.items()}
        actions = sampler.candidates()
        np.testing.assert_array_equal(
            sampler.scores(actions, one), sampler.scores_numpy(actions, one)
        )
        checked += 1
        obs, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        if terminated or truncated:
            obs, _ = env.reset()
    assert checked == 120


def test_compiled_obstacle_points_equal_numpy():
    rng = np.random.default_rng(1)
    for ranges in (rng.uniform(0.3, 5.0, 16), np.full(16, 5.0), np.array([1.0, 1.1, 5.0, 0.4])):
        np.testing.assert_array_equal(
            obstacle_points_compiled(ranges, 5.0, 3, 1.5), obstacle_points(ranges, 5.0)
        )


def test_hand_computed_people_contact_weight():
    """A person standing 1 m ahead of a robot driving at it: contact at the first step
    whose clearance is negative, weighted by κ^t₀."""
    from agents.planners.sampler.kernels import people_terms

    paths = np.zeros((1, 4, 2))
    paths[0, :, 0] = [0.2, 0.4, 0.6, 0.8]  # robot centre along +x
    future = np.zeros((1, 4, 2))
    future[0, :, 0] = 1.0  # person centre at x = 1 m
    gamma, kappa = 0.9 ** np.arange(4), 0.8 ** np.arange(4)
    cost, hit = people_terms(paths, future, 0.5, 0.6, gamma, kappa)
    # clearances 0.3, 0.1, -0.1, -0.3: first contact at t0 = 2 → κ² = 0.64
    assert hit[0] == 0.8**2
    # proximity γ^t · max(0, 0.6 − clearance) / 0.6 is largest at t = 3: 0.729 · 0.9 / 0.6
    assert cost[0] == pytest.approx(0.9**3 * 0.9 / 0.6, abs=1e-15)


def _per_observation(sampler, observation):
    """The reference path: :meth:`act` (scores + argmax) on each observation."""
    from agents.protocol import ScriptedPolicy

    return ScriptedPolicy.predict(sampler, observation)[0]


def test_grid_decisions_equal_the_per_observation_argmax():
    sampler = PredictiveSampler()
    scenes = [_scene(), _scene(people=0), _scene(wall=None), _scene(people=3, wall=0.2)]
    for scene in scenes:
        got, _ = sampler.predict(scene)
        assert got.dtype == np.float32 and got.shape == (2,)
        np.testing.assert_array_equal(got, _per_observation(sampler, scene))
    batch = {k: np.stack([s[k] for s in scenes]) for k in scenes[0]}
    np.testing.assert_array_equal(sampler.predict(batch)[0], _per_observation(sampler, batch))
    # the hand-built wall-contact scene: not every scene picks the same command
    assert len({tuple(sampler.predict(s)[0]) for s in scenes}) > 1


def test_grid_decisions_on_episode_observations():
    env = WarehouseNavEnv(**TINY_ENV, predictor="cvm")
    sampler = get_policy("predictive-sampler", env_config=env.config)
    obs, _ = env.reset(seed=9)
    rng = np.random.default_rng(3)
    seen = []
    for i in range(150):
        action, _ = sampler.predict(obs)
        np.testing.assert_array_equal(action, _per_observation(sampler, obs))
        seen.append(obs)
        obs, _, terminated, truncated, _ = env.step(action if i % 2 else rng.uniform(-1, 1, 2))
        if terminated or truncated:
            obs, _ = env.reset()
    batch = {k: np.stack([o[k] for o in seen]) for k in seen[0]}
    got = sampler.predict(batch)[0]
    assert got.shape == (150, 2)
    np.testing.assert_array_equal(got, _per_observation(sampler, batch))


def test_random_candidates_and_holonomic_go_through_act():
    """Samplers the compiled grid path does not cover decide as before (act per row)."""
    scene = _scene()
    for sampler in (
        PredictiveSampler(n_random=5, seed=1),
        PredictiveSampler(limits=RobotLimits(robot_model="holonomic")),
    ):
        twin = PredictiveSampler(limits=sampler.limits, n_random=sampler.n_random, seed=1)
        np.testing.assert_array_equal(sampler.predict(scene)[0], _per_observation(twin, scene))


def test_decision_inputs_name_what_is_wrong():
    from agents.planners.sampler.planner import decision_inputs

    scene = _scene()
    with pytest.raises(ValueError, match=r"lacks the entries \['forecast'\]"):
        decision_inputs({k: v for k, v in scene.items() if k != "forecast"})
    with pytest.raises(ValueError, match=r"observation\['forecast'\] has shape"):
        decision_inputs({**scene, "forecast": scene["forecast"][:, :5]})
