"""The env and the agents read one observation schema (envs.observation)."""

from __future__ import annotations

import math

import numpy as np

from agents.registry import structure_observation
from envs.observation import PER_PERSON_SHAPES, ObservationSchema, structured_observation


def test_space_is_the_schema_flattened(make_env) -> None:
    env = make_env(n_people=3, n_rays=12)
    entries = ObservationSchema(3, 12, env.config.ray_range).entries()
    assert set(env.observation_space.spaces) == set(entries)
    for name, (low, high, shape) in entries.items():
        box = env.observation_space[name]
        assert box.shape == (math.prod(shape),), name
        assert (box.low == np.float32(low)).all() and (box.high == np.float32(high)).all(), name
    assert entries["forecast_action_probs"][2] == (3, 12, 14)
    assert entries["ranges"][2] == (12,)


def test_agents_restore_the_schema_shapes(make_env) -> None:
    env = make_env(n_people=3, n_rays=12)
    obs, _ = env.reset(seed=0)
    entries = ObservationSchema(3, 12, env.config.ray_range).entries()
    structured, batched = structure_observation(obs)
    assert not batched
    assert {k: v.shape for k, v in structured.items()} == {
        name: (1, *shape) for name, (_, _, shape) in entries.items()
    }
    env_view = structured_observation(obs, 3, 12)
    for name, value in env_view.items():
        np.testing.assert_array_equal(structured[name][0], value)


def test_per_person_shapes_cover_every_person_entry() -> None:
    entries = ObservationSchema(6, 4, 1.0).entries()
    per_person = {n for n, (_, _, s) in entries.items() if s[0] == 6}
    assert per_person == set(PER_PERSON_SHAPES)
    for name in per_person:
        assert entries[name][2] == (6, *PER_PERSON_SHAPES[name])


def test_pose_is_the_world_frame_robot_pose(make_env) -> None:
    env = make_env(robot_start=(-3.0, -1.0, 3.5), goal=(4.0, 4.0))
    obs, info = env.reset(seed=0)
    assert obs["pose"].shape == (3,)
    np.testing.assert_allclose(obs["pose"], [-3.0, -1.0, 3.5 - 2 * math.pi], atol=1e-6)
    assert env.observation_space["pose"].high[0] == np.float32(1000.0)
    obs, *_, info = env.step(np.array([1.0, 0.0]))
    np.testing.assert_allclose(obs["pose"][:2], info["robot_pose"][:2], atol=1e-5)
