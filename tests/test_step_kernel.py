"""The env step's compiled tail (observation, range readings and the reward's distance terms
in one call, :meth:`RobotObservation.observe_step`) gives exactly what the separate calls
give: on random scenes (forecasts partly NaN, action probabilities) and on whole episodes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest
from conftest import build_box_room

from envs.config import EnvConfig
from envs.observation import N_ACTIONS, N_CLASSES, ObservationSchema, RobotObservation
from envs.reward import discomfort, predicted_collision
from envs.warehouse_nav import WarehouseNavEnv
from predictors import Forecast
from thor_sim.world.geometry import RayCaster
from thor_sim.world.index import people_array
from thor_sim.world.static_map import static_map

K, R, H = 4, 8, 12
HORIZON = 0.4 * np.arange(1, H + 1)
REACH = 0.57


@dataclass(frozen=True)
class _Flags:
    """The one field of the grid tables the builder reads: ``interpolated`` per step."""

    interpolated: tuple[np.ndarray, ...]


def _scene(rng: np.random.Generator, probs: bool, nan_share: float) -> tuple:
    n = int(rng.integers(0, 9))
    people = [
        (
            int(r),
            *map(float, rng.uniform(1, 9, 2)),
            *map(float, rng.uniform(-2, 2, 2)),
            int(rng.integers(N_CLASSES)),
            int(rng.integers(-1, N_ACTIONS)),
        )
        for r in rng.permutation(30)[:n]
    ]
    rows = np.array([p[0] for p in people[: int(rng.integers(0, n + 1))]], dtype=np.int64)
    # Forecasts near the robot, so that some of them meet its rollout.
    positions = rng.uniform(3, 7, (len(rows), H, 2))
    positions[rng.random(len(rows)) < nan_share, 5] = np.nan
    action_probs = rng.dirichlet(np.ones(N_ACTIONS), (len(rows), H)) if probs else None
    robot = (rng.uniform(3, 7, 2), float(rng.uniform(-7, 7)), rng.uniform(-1, 1, 2), 0.3)
    flags = rng.random(30) < 0.2
    return people_array(people), flags, robot, Forecast(positions, action_probs), rows


@pytest.mark.parametrize("seed", range(30))
def test_one_compiled_call_equals_the_separate_calls(seed: int) -> None:
    rng = np.random.default_rng(seed)
    layout = build_box_room()
    builder = RobotObservation(ObservationSchema(K, R, 5.0))
    walls = static_map(layout)
    rays = RayCaster(walls.edge_starts, walls.ray_terms, builder.ray_angles, 5.0)
    people, flags, robot, forecast, rows = _scene(rng, bool(seed % 2), (0.0, 0.4, 1.0)[seed % 3])
    goal = rng.uniform(-60, 60, 2)
    use = forecast if seed % 5 else None

    obs, observed = builder.observe_step(
        people, flags, robot, goal, use, rows, rays, REACH, HORIZON
    )

    ranges = rays.cast(robot[0], robot[1])
    tables = _Flags((flags,))  # the flags of grid step 0
    ref_obs, ref = builder.observe(tables, None, 0, robot, goal, use, rows, ranges, people)
    assert obs.keys() == ref_obs.keys()
    for name in obs:
        assert obs[name].dtype == np.float32 and obs[name].tobytes() == ref_obs[name].tobytes()
    assert observed.people_d2.tobytes() == ref.people_d2.tobytes()
    if ref.finite is None:
        assert observed.finite is None and observed.forecast_world is None
    else:
        assert np.array_equal(observed.finite, ref.finite)
        assert (observed.forecast_world is None) == (ref.forecast_world is None)
    assert ref.discomfort is None and ref.predicted_collision is None
    assert observed.discomfort == discomfort(ref.people_d2, REACH)
    expected = predicted_collision(ref.forecast_world, robot[0], robot[2], HORIZON, REACH)
    assert observed.predicted_collision == expected


def test_the_scenes_reach_both_predicted_collision_values() -> None:
    """The comparison above is not vacuous: its scenes give both 0 and 1, and partly
    finite forecasts."""
    values, partial = set(), 0
    for seed in range(30):
        _, _, robot, forecast, rows = _scene(np.random.default_rng(seed), False, 0.4)
        finite = np.isfinite(forecast.positions).all(axis=(1, 2))
        partial += bool(0 < finite.sum() < len(finite))
        world = forecast.positions[finite] if finite.any() else None
        values.add(predicted_collision(world, robot[0], robot[2], HORIZON, REACH))
    assert values == {0.0, 1.0} and partial > 0


def test_a_caster_of_other_rays_is_refused() -> None:
    builder = RobotObservation(ObservationSchema(K, R, 5.0))
    walls = static_map(build_box_room())
    rays = RayCaster(walls.edge_starts, walls.ray_terms, np.zeros(R + 1), 5.0)
    robot = (np.array([5.0, 5.0]), 0.0, np.zeros(2), 0.0)
    with pytest.raises(ValueError, match=r"expected 8 ray angles, got \(9,\)"):
        builder.observe_step(
            np.zeros((0, 7)),
            np.zeros(0, bool),
            robot,
            np.zeros(2),
            None,
            np.zeros(0, np.int64),
            rays,
            REACH,
            HORIZON,
        )


def _episodes(
    plain: bool, predictor: str, seeds: range, n_steps: int = 150
) -> tuple[list, list[dict[str, float]]]:
    """Every step's observation bytes, reward, reward terms (repr: bit for bit), contact
    count and distances, each episode's report, and every step's reward terms, with random
    mostly-forward actions; ``plain``: the separate calls (the reference)."""
    env = WarehouseNavEnv(config=EnvConfig(predictor=predictor, terminate_on_collision=False))
    env._plain_step = plain
    out: list = []
    terms: list[dict[str, float]] = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        obs, _ = env.reset(seed=seed)
        out.append(b"".join(v.tobytes() for v in obs.values()))
        for _ in range(n_steps):
            action = rng.uniform(-1.0, 1.0, 2).astype(np.float32)
            action[0] = abs(action[0])
            obs, reward, terminated, truncated, info = env.step(action)
            terms.append(info["rewards"]["terms"])
            out.append(
                (
                    b"".join(v.tobytes() for v in obs.values()),
                    reward,
                    repr(info["rewards"]),
                    info["n_collisions"],
                    env.state.observed.people_d2.tobytes(),
                )
            )
            if terminated or truncated:
                out.append(repr(info["episode_metrics"]))
                break
    return out, terms


@pytest.mark.parametrize("predictor", ["cvm", "oracle", "none"])
def test_whole_episodes_equal_the_separate_calls(predictor: str) -> None:
    fused, terms = _episodes(False, predictor, range(2))
    assert fused == _episodes(True, predictor, range(2))[0]
    assert any(t["discomfort"] > 0 for t in terms)
    if predictor != "none":
        assert {t["predicted_collision"] for t in terms} == {0.0, 1.0}
    assert not math.isnan(sum(t["progress"] for t in terms))
