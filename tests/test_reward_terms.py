"""Every reward term by value: the compiled term functions on hand-built inputs, and the env
on a tiny hand-built scene (known robot pose, people at known distances, cvm forecasts).

Default geometry: robot radius 0.3 m + person radius 0.27 m, so ``reach`` = 0.57 m; the
personal distance is 1.2 m of *surface* distance (centre distance - reach)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.config import REWARD_TERMS, RewardWeights
from envs.reward import discomfort, predicted_collision, reward_terms, weigh
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX

REACH = 0.3 + 0.27
H = 0.4 * np.arange(1, 13)  # (12,) forecast horizon times [s]


# ---------------------------------------------------------------------- discomfort


def test_discomfort_uses_surface_distance() -> None:
    # Centre distances 1.0, 1.5, 2.0 m → surface 0.43, 0.93, 1.43 m → 0.77, 0.27, 0.
    assert discomfort([1.0], REACH) == pytest.approx(0.77, abs=1e-12)
    assert discomfort([1.5**2], REACH) == pytest.approx(0.27, abs=1e-12)
    assert discomfort([2.0**2], REACH) == 0.0
    assert discomfort([1.0, 1.5**2, 2.0**2], REACH) == pytest.approx(1.04, abs=1e-12)
    # Just outside the personal space by surface distance (centre 1.78 m) → nothing,
    # though the centre is well inside 1.2 m + reach.
    assert discomfort([1.78**2], REACH) == 0.0
    # Overlapping discs (centre 0.37 m, surface -0.2 m): 1.2 + 0.2.
    assert discomfort([0.37**2], REACH) == pytest.approx(1.4, abs=1e-12)
    assert discomfort([], REACH) == 0.0
    assert discomfort(np.zeros(0), 0.0) == 0.0
    # With zero radii, surface = centre distance.
    assert discomfort([0.25], 0.0) == pytest.approx(0.7, abs=1e-12)


# ---------------------------------------------------------------------- predicted collision


def crossing(step: int, x: float, offset: float = 0.5) -> np.ndarray:
    """(1, 12, 2) forecast of a person walking +y at 3 m/s (1.2 m per step) along ``x``,
    ``offset`` m left of the line y = 0 at horizon step ``step`` (0-based)."""
    y = offset + (np.arange(12) - step) * 1.2
    return np.stack([np.full(12, x), y], axis=1)[None]


def test_predicted_collision_matches_each_horizon_step_with_the_robots_step() -> None:
    pos, vel = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    # Robot at (0.4 (k + 1), 0) at horizon step k: at step 4 it is at (2.0, 0), 0.5 m from
    # the forecast (2.0, 0.5) → 1; at steps 3 and 5 it is 0.81 m and 1.74 m away.
    f = crossing(step=4, x=2.0)
    assert predicted_collision(f, pos, vel, H, REACH) == 1.0
    # The same crossing one step earlier or later misses the robot (closest 0.64 m, 0.7 m).
    assert predicted_collision(crossing(step=3, x=2.0), pos, vel, H, REACH) == 0.0
    assert predicted_collision(crossing(step=5, x=2.0), pos, vel, H, REACH) == 0.0
    # A forecast crossing the robot's step-1 position (0.4, 0) only at step 10 is a miss:
    # the robot is at (4.4, 0) then.
    late = crossing(step=10, x=0.4, offset=0.0)
    assert predicted_collision(late, pos, vel, H, REACH) == 0.0
    # …and the robot's step-10 position (4.4, 0) is a hit.
    assert predicted_collision(crossing(step=10, x=4.4), pos, vel, H, REACH) == 1.0
    # A stationary robot meets only forecasts at its own position.
    still = np.zeros(2)
    assert predicted_collision(crossing(step=7, x=0.0), still, still, H, REACH) == 1.0
    assert predicted_collision(crossing(step=7, x=2.0), still, still, H, REACH) == 0.0


def test_predicted_collision_any_person_and_threshold() -> None:
    pos, vel = np.array([1.0, 2.0]), np.array([0.0, -1.0])
    # Robot at (1, 2 - 0.4 (k + 1)); person 1 is at the robot's step-6 position + 0.5 m in x.
    far = np.full((12, 2), 50.0)
    near = np.stack([np.full(12, 50.0), np.full(12, 50.0)], axis=1)
    near[6] = [1.5, 2.0 - 0.4 * 7]
    f = np.stack([far, near])
    assert predicted_collision(f, pos, vel, H, REACH) == 1.0
    assert predicted_collision(f, pos, vel, H, 0.5) == 0.0  # strictly inside the reach
    assert predicted_collision(f[:1], pos, vel, H, REACH) == 0.0
    assert predicted_collision(None, pos, vel, H, REACH) == 0.0
    assert predicted_collision(np.zeros((0, 12, 2)), pos, vel, H, REACH) == 0.0


# ---------------------------------------------------------------------- terms and weights


def test_reward_terms_values_and_weighting() -> None:
    terms = reward_terms(
        progress=0.24,
        reached=True,
        n_new_contacts=2,
        people_d2=np.array([1.0, 1.5**2]),
        forecast_world=crossing(step=4, x=2.0),
        position=np.array([0.0, 0.0]),
        velocity=np.array([1.0, 0.0]),
        horizon_times=H,
        reach=REACH,
    )
    assert list(terms) == list(REWARD_TERMS)
    expected = {
        "progress": 0.24,
        "goal": 1.0,
        "collision": 2.0,
        "discomfort": 1.04,
        "predicted_collision": 1.0,
    }
    assert terms == pytest.approx(expected, abs=1e-12)
    reward, weighted = weigh(terms, RewardWeights())
    assert weighted == pytest.approx(
        {
            "progress": 0.24,
            "goal": 10.0,
            "collision": -20.0,
            "discomfort": -0.208,
            "predicted_collision": -0.1,
        },
        abs=1e-12,
    )
    assert reward == pytest.approx(0.24 + 10.0 - 20.0 - 0.208 - 0.1, abs=1e-12)
    custom = RewardWeights(progress=2.0, goal=0.0, collision=-1.0, discomfort=-1.0)
    reward, weighted = weigh(terms, custom)
    assert weighted["progress"] == pytest.approx(0.48, abs=1e-12)
    assert reward == pytest.approx(0.48 + 0.0 - 2.0 - 1.04 - 0.1, abs=1e-12)
    none = reward_terms(
        progress=-0.1,
        reached=False,
        n_new_contacts=0,
        people_d2=np.zeros(0),
        forecast_world=None,
        position=np.zeros(2),
        velocity=np.zeros(2),
        horizon_times=H,
        reach=REACH,
    )
    assert none == {
        "progress": -0.1,
        "goal": 0.0,
        "collision": 0.0,
        "discomfort": 0.0,
        "predicted_collision": 0.0,
    }


# ---------------------------------------------------------------------- the env's terms

N = 12  # 4.4 s: every walker stays inside the room


def scene(people: dict[str, tuple[tuple[float, float], tuple[float, float]]]) -> Recording:
    """People by id: ``(position at t = 0 [m], velocity [m/s])``, tracked throughout."""
    times = np.round(0.4 * np.arange(N), 6)
    pos = np.array(
        [[np.add(p, np.multiply(v, t)) for t in times] for p, v in people.values()], dtype=float
    )
    return Recording(
        name="terms",
        scenario="Scenario_test",
        source="<test>",
        times=times,
        ag_ids=tuple(people),
        agent_class=np.full(len(people), AGENT_CLASS_INDEX["Visitors-Alone"]),
        positions=pos,
        valid=np.ones((len(people), N), dtype=bool),
        actions=np.full((len(people), N), ACTION_INDEX["Walk"]),
    )


def first_step(room, people, goal=(4.0, 0.0), action=(1.0, 0.0), **config):
    """Reset at t = 0.8 s with the robot at (-3, 0) heading +x, take one step; returns the
    env and the step's (reward, terminated, info)."""
    env = WarehouseNavEnv(
        scene_layout=room,
        scene_recordings=[scene(people)],
        **{"predictor": "cvm", "time_limit": 20.0, **config},
    )
    env.reset(
        seed=0,
        options={
            "recording": "terms",
            "start_time": 0.8,
            "robot_start": (-3.0, 0.0, 0.0),
            "goal": goal,
        },
    )
    _, reward, terminated, _, info = env.step(np.array(action))
    return env, reward, terminated, info


def test_env_terms_on_a_hand_built_step(room_layout) -> None:
    """One step at full command from rest: speed 1.5 m/s² x 0.4 s = 0.6 m/s, so the robot
    ends at (-2.76, 0) moving at (0.6, 0) m/s, and its constant-velocity rollout is at
    x_k = -2.76 + 0.24 (k + 1) at horizon step k (0.4 (k + 1) s ahead). A person stands at
    (-2.76, 1.0) (centre 1.0 m, surface 0.43 m → discomfort 0.77); a walker going +y at
    1.5 m/s along x = x_5 + 0.2 passes (x_5 + 0.2, 0.5) at horizon step 5, 0.54 m from the
    rollout then: a predicted collision. It is 0.67 m from the rollout's step-4 position
    at its own step 5 and 0.69 m from its step-3 one at its step 4, and never near the
    robot's step-1 position."""
    k = 5
    xk = -2.76 + 0.6 * 0.4 * (k + 1)  # = -1.32
    t_obs = 1.2  # the step ends at 0.8 + 0.4 s
    walker_y0 = 0.5 - 1.5 * (t_obs + 0.4 * (k + 1))  # -4.9: y = 0.5 at horizon step 5
    env, reward, terminated, info = first_step(
        room_layout(),
        {
            "standing": ((-2.76, 1.0), (0.0, 0.0)),
            "walker": ((xk + 0.2, walker_y0), (0.0, 1.5)),
        },
    )
    assert not terminated
    assert env.robot.position == pytest.approx([-2.76, 0.0], abs=1e-9)
    assert env.robot.velocity == pytest.approx([0.6, 0.0], abs=1e-9)
    terms, weighted = info["rewards"]["terms"], info["rewards"]["weighted"]
    # The walker is at (-1.12, -3.1), 3.5 m away: no discomfort from it.
    expected = {
        "progress": 0.24,  # goal 7 m → 6.76 m
        "goal": 0.0,
        "collision": 0.0,
        "discomfort": 0.77,
        "predicted_collision": 1.0,
    }
    assert terms == pytest.approx(expected, abs=1e-9)
    assert weighted == pytest.approx(
        {n: getattr(RewardWeights(), n) * v for n, v in expected.items()}, abs=1e-9
    )
    assert reward == pytest.approx(0.24 - 0.2 * 0.77 - 0.1, abs=1e-9)
    assert reward == sum(weighted.values())


def test_env_predicted_collision_off_the_rollout_is_zero(room_layout) -> None:
    """The walker crosses the robot's step-1 position (-2.52, 0) at horizon step 5 (the
    robot is at -1.32 then, 1.2 m further): no predicted collision."""
    k = 5
    walker_y0 = -0.4 * (k + 1) - 1.2
    _, _, _, info = first_step(room_layout(), {"walker": ((-2.52, walker_y0), (0.0, 1.0))})
    assert info["rewards"]["terms"]["predicted_collision"] == 0.0
    assert info["rewards"]["terms"]["discomfort"] == 0.0


def test_env_goal_term(room_layout) -> None:
    # Goal 0.4 m ahead with radius 0.4: after 0.24 m the centre is 0.16 m from it.
    env, reward, terminated, info = first_step(
        room_layout(), {"far": ((4.0, 4.0), (0.0, 0.0))}, goal=(-2.6, 0.0)
    )
    assert terminated and info["episode_metrics"]["success"] is True
    terms = info["rewards"]["terms"]
    assert terms == pytest.approx(
        {
            "progress": 0.24,
            "goal": 1.0,
            "collision": 0.0,
            "discomfort": 0.0,
            "predicted_collision": 0.0,
        },
        abs=1e-9,
    )
    assert reward == pytest.approx(0.24 + 10.0, abs=1e-9)


def test_env_collision_term_counts_new_contacts(room_layout) -> None:
    """Two people standing at (-2.3, ±0.3), 0.76 m from the robot's start and 0.55 m
    from where one step takes it: two contacts begin in the step."""
    people = {"left": ((-2.3, 0.3), (0.0, 0.0)), "right": ((-2.3, -0.3), (0.0, 0.0))}
    env, reward, terminated, info = first_step(room_layout(), people)
    terms = info["rewards"]["terms"]
    assert terminated and info["n_collisions"] == 2
    assert terms["collision"] == 2.0 and terms["goal"] == 0.0
    assert info["rewards"]["weighted"]["collision"] == -20.0
    # Without termination, the contacts that go on are not counted again.
    env, _, terminated, info = first_step(room_layout(), people, terminate_on_collision=False)
    assert not terminated and info["rewards"]["terms"]["collision"] == 2.0
    _, _, _, _, info = env.step(np.zeros(2))
    assert info["rewards"]["terms"]["collision"] == 0.0 and info["n_collisions"] == 2


def test_env_progress_away_from_the_goal_is_negative(room_layout) -> None:
    # Goal 1.5 m behind the robot: one step forward makes it 1.74 m.
    _, reward, terminated, info = first_step(
        room_layout(), {"far": ((4.0, 4.0), (0.0, 0.0))}, goal=(-4.5, 0.0)
    )
    assert not terminated
    assert info["rewards"]["terms"]["progress"] == pytest.approx(-0.24, abs=1e-9)
    assert info["goal_distance"] == pytest.approx(1.74, abs=1e-9)
    assert reward == pytest.approx(-0.24, abs=1e-9)
