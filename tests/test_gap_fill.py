"""Short tracking gaps are filled (``gap_fill``): the person has a body and an observation
in every step of the gap, flagged as interpolated, unobserved for the predictors, without
an action label and without ground truth for the prediction metrics.

Hand-built scene (0.4 s grid, 20 samples): ``gap4`` untracked at steps 6..9 (4 missing
steps = 1.6 s) between (-1.75, 2) at step 5 and (-0.5, 3) at step 10, so its filled
positions are (-1.75 + 0.25 i, 2 + 0.2 i) for i = 1..4; ``gap5`` untracked at 6..10 (5
steps = 2.0 s); ``edges`` tracked at 3..15 only (leading and trailing untracked steps).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from agents.episodes import EpisodeSet, evaluate_policy_on_set, summarise
from agents.policy_files.spaces import observation_dict_space
from agents.policy_files.trained import TrainedPolicy, load_trained_policy, trained_env_overrides
from agents.registry import get_policy
from envs.config import EnvConfig
from envs.forecast_inputs import forecast_inputs
from envs.observation import structured_observation
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.metrics import EpisodeLog, ForecastLog
from thor_sim.metrics.prediction import forecast_scores
from thor_sim.world.gap_fill import fill_gaps, gap_filled_index, gaps, interpolation_errors
from thor_sim.world.index import recording_index

N = 20
GAP4 = [6, 7, 8, 9]
FILLED = np.array([[-1.5, 2.2], [-1.25, 2.4], [-1.0, 2.6], [-0.75, 2.8]])  # steps 6..9
START = 3  # the episode's first grid step
ROBOT = (-4.5, 0.0, 0.0)
GOAL = (4.0, -4.0)


def recording() -> Recording:
    k = np.arange(N)
    pos = np.zeros((3, N, 2))
    pos[0, :, 0] = -3.0 + 0.25 * k
    pos[0, :, 1] = np.where(k <= 5, 2.0, 3.0)
    pos[1, :, 0] = -3.0 + 0.25 * k
    pos[1, :, 1] = -3.0
    pos[2] = (3.5, 4.0)
    valid = np.ones((3, N), dtype=bool)
    valid[0, 6:10] = False
    valid[1, 6:11] = False
    valid[2, :3] = valid[2, 16:] = False
    pos[~valid] = np.nan
    return Recording(
        name="gaps",
        scenario="Scenario_test",
        source="<test>",
        times=np.round(0.4 * k, 6),
        ag_ids=("gap4", "gap5", "edges"),
        agent_class=np.full(3, AGENT_CLASS_INDEX["Visitors-Alone"]),
        positions=pos,
        valid=valid,
        actions=np.where(valid, ACTION_INDEX["Walk"], NO_ACTION),
    )


def test_gaps_are_the_untracked_runs_between_tracked_samples() -> None:
    assert gaps(recording().valid) == [(0, 5, 10), (1, 5, 11)]  # edges: none


def test_a_4_step_gap_is_filled_on_the_line_and_flagged() -> None:
    rec = recording()
    filled = fill_gaps(rec, 1.6)
    np.testing.assert_allclose(filled.recording.positions[0, GAP4], FILLED, rtol=0, atol=1e-12)
    expected = np.zeros((3, N), dtype=bool)
    expected[0, GAP4] = True
    np.testing.assert_array_equal(filled.interpolated, expected)
    np.testing.assert_array_equal(filled.recording.valid, rec.valid | expected)
    assert np.all(filled.recording.actions[0, GAP4] == NO_ACTION)
    # Everything else as recorded (bit for bit, NaN where untracked).
    keep = ~expected
    np.testing.assert_array_equal(filled.recording.positions[keep], rec.positions[keep])
    np.testing.assert_array_equal(filled.recording.actions[keep], rec.actions[keep])


@pytest.mark.parametrize(
    ("gap_fill", "filled_rows"),
    [(1.6, [0]), (1.59, []), (2.0, [0, 1]), (0.0, [])],
)
def test_the_bound_counts_missing_steps_times_dt(gap_fill: float, filled_rows: list[int]) -> None:
    """4 missing steps span 1.6 s: filled at exactly 1.6, not at 1.59; 5 need 2.0."""
    interpolated = fill_gaps(recording(), gap_fill).interpolated
    assert sorted({int(r) for r in np.flatnonzero(interpolated.any(axis=1))}) == filled_rows
    assert not interpolated[2].any()  # leading and trailing untracked steps: never


def test_negative_or_nan_gap_fill_is_refused() -> None:
    for bad in (-0.4, float("nan")):
        with pytest.raises(ValueError, match="gap_fill must be a finite number"):
            fill_gaps(recording(), bad)
    with pytest.raises(ValueError, match="gap_fill must be a finite number >= 0"):
        WarehouseNavEnv(gap_fill=-1.0)


def test_zero_or_nothing_to_fill_is_the_recordings_own_index() -> None:
    rec = recording()
    assert gap_filled_index(rec, 0.0) is recording_index(rec)
    assert gap_filled_index(rec, 1.2) is recording_index(rec)  # no gap that short
    filled = gap_filled_index(rec, 1.6)
    assert filled is gap_filled_index(rec, 1.6)  # built once
    assert filled is not recording_index(rec) and filled.interpolated[0, GAP4].all()


def make_env(
    room_layout, gap_fill: float, human_model: str = "replay", **config
) -> WarehouseNavEnv:
    return WarehouseNavEnv(
        scene_layout=room_layout(),
        scene_recordings=[recording()],
        **{"predictor": "cvm", "time_limit": 5.2, **config},
        gap_fill=gap_fill,
        human_model=human_model,
    )


def reset(env: WarehouseNavEnv) -> dict[str, np.ndarray]:
    flat, _ = env.reset(
        seed=0,
        options={
            "recording": "gaps",
            "start_time": 0.4 * START,
            "robot_start": ROBOT,
            "goal": GOAL,
        },
    )
    return flat


@pytest.mark.parametrize("human_model", ["replay", "reactive"])
def test_a_person_with_a_4_step_gap_has_a_body_and_an_observation_in_every_step(
    room_layout, human_model: str
) -> None:
    env = make_env(room_layout, 1.6, human_model)
    flat = reset(env)
    world = env.state.world
    still = np.zeros(2, dtype=np.float32)
    for g in range(START, START + 13):
        obs = structured_observation(flat, env.config.n_people, env.config.n_rays)
        body = world._bodies[0]
        in_gap = g in GAP4
        assert body in world.space.bodies  # the body is there, gap or not (steps 3..15)
        if in_gap:
            np.testing.assert_allclose(body.position, FILLED[g - 6], rtol=0, atol=1e-9)
        # Exactly one flagged slot in the gap, none elsewhere; it is gap4, observed.
        flags = obs["people_interpolated"]
        assert flags.sum() == (1.0 if in_gap else 0.0)
        # gap4 always (filled), gap5 outside its 5-step gap, edges on its tracked steps.
        expected_present = 1 + (g not in range(6, 11)) + (g in range(3, 16))
        assert obs["people_mask"].sum() == expected_present
        if in_gap:
            slot = int(np.flatnonzero(flags)[0])
            world_xy = obs["people_position"][slot] + np.array(ROBOT[:2], dtype=np.float32)
            np.testing.assert_allclose(world_xy, FILLED[g - 6], atol=1e-5)
            assert not obs["people_action"][slot].any()  # no action label
        flat, _, terminated, truncated, _ = env.step(still)
        assert not terminated
    env.close()


def test_filled_steps_are_unobserved_in_the_predictors_mask(room_layout) -> None:
    env = make_env(room_layout, 1.6)
    reset(env)
    people = env.state.world.people
    expected = {
        8: [True] * 5 + [False] * 3,  # window steps 1..8: 6, 7, 8 filled
        11: [True, True, False, False, False, False, True, True],  # window 4..11
        14: [False, False, False] + [True] * 5,  # window 7..14: 7..9 filled
    }
    for g, mask in expected.items():
        batch, rows = forecast_inputs(people, g, 2, False)
        assert batch is not None and 0 in rows.tolist()
        i = rows.tolist().index(0)
        assert batch.observed[i].tolist() == mask
        # The window holds the filled positions and the last tracked action there.
        assert np.all(batch.actions[i] == ACTION_INDEX["Walk"])
    env.close()


def test_filled_positions_are_not_ground_truth_for_the_prediction_metrics() -> None:
    """One person, 14 states; a forecast at state 0 (targets 1..12) is scored when nothing
    is filled and not realised when one target state is filled."""
    n = 14
    positions = np.zeros((n, 1, 2))
    positions[:, 0, 0] = np.arange(n) * 0.5
    actions = np.full((n, 1), ACTION_INDEX["Walk"])
    forecast = ForecastLog(
        step=np.array([0, 1]),
        person=np.array([0, 0]),
        positions=np.stack([positions[1:13, 0] + [0.0, 0.25], positions[2:14, 0]]),
    )
    base = dict(
        dt=0.4,
        times=np.arange(n) * 0.4,
        robot_positions=np.zeros((n, 2)),
        robot_velocities=np.zeros((n, 2)),
        robot_radius=0.3,
        goal=np.zeros(2),
        goal_radius=0.4,
        people_positions=positions,
        people_velocities=np.zeros((n, 1, 2)),
        people_radius=0.27,
        people_actions=actions,
        people_agent_class=np.array([0]),
        collisions=(),
        success=False,
        timeout=True,
        forecasts=forecast,
    )
    plain = forecast_scores(EpisodeLog(**base))
    assert plain.realised.tolist() == [True, True]
    np.testing.assert_allclose(plain.ade, [0.25, 0.0])
    interpolated = np.zeros((n, 1), dtype=bool)
    interpolated[13, 0] = True  # only the second forecast's last target
    filled = forecast_scores(EpisodeLog(**base, people_interpolated=interpolated))
    assert filled.realised.tolist() == [True, False]


def test_the_env_log_marks_filled_steps_and_action_metrics_skip_them(room_layout) -> None:
    env = make_env(room_layout, 1.6)
    reset(env)
    for _ in range(12):
        env.step(np.zeros(2, dtype=np.float32))
    log = env.episode_log(success=False, timeout=True)
    expected = np.zeros((13, 3), dtype=bool)
    expected[[g - START for g in GAP4], 0] = True
    np.testing.assert_array_equal(log.people_interpolated, expected)
    np.testing.assert_allclose(log.people_positions[3:7, 0], FILLED, atol=1e-12)
    assert np.all(log.people_actions[3:7, 0] == NO_ACTION)
    env.close()
    # Nothing filled: no mask in the log.
    env = make_env(room_layout, 0.0)
    reset(env)
    env.step(np.zeros(2, dtype=np.float32))
    assert env.episode_log(success=False, timeout=True).people_interpolated is None
    env.close()


OLD_ENTRIES = (
    "forecast",
    "forecast_action_probs",
    "forecast_mask",
    "people_action",
    "people_class",
    "people_mask",
    "people_position",
    "people_velocity",
    "pose",
    "ranges",
    "robot",
)


def episode_digest(room_layout, gap_fill: float) -> str:
    """SHA-256 of the observations (entries before gap filling existed), rewards, robot
    poses and episode metrics of a forward-driving episode on the scene."""
    env = make_env(room_layout, gap_fill)
    h = hashlib.sha256()
    flat = reset(env)
    for t in range(13):
        for key in OLD_ENTRIES:
            h.update(np.asarray(flat[key]).tobytes())
        action = np.array([0.6, 0.4 * np.sin(t)], dtype=np.float32)
        flat, reward, terminated, truncated, info = env.step(action)
        h.update(np.float64(reward).tobytes())
        h.update(np.asarray(info["robot_pose"], dtype=np.float64).tobytes())
        if terminated or truncated:
            metrics = info["episode_metrics"]
            h.update(repr(sorted((k, repr(v)) for k, v in metrics.items())).encode())
            break
    env.close()
    return h.hexdigest()


# Pinned on the code before gap filling existed (the same scene and actions).
BEFORE_GAP_FILL = "e34e3fd9191bd963a34f6b5fdf006d67a2c8a3bf21a7ca9889009193b4fdd85a"


def test_gap_fill_zero_reproduces_the_replay_without_filling(room_layout) -> None:
    assert episode_digest(room_layout, 0.0) == BEFORE_GAP_FILL
    assert episode_digest(room_layout, 1.6) != BEFORE_GAP_FILL


FORMER = Path(__file__).parent / "fixtures" / "former_policy"


def test_a_policy_file_without_the_entry_loads_and_evaluates() -> None:
    """``tests/fixtures/former_policy`` (policy.json, trained before the entry existed)
    drives the env that has it (filling on by default) and reads its own entries only."""
    overrides = {**trained_env_overrides(str(FORMER / "model.zip")), "predictor": "cvm"}
    config = EnvConfig.from_kwargs(**overrides)
    assert config.gap_fill > 0 and "people_interpolated" in observation_dict_space(config).spaces
    policy = load_trained_policy(str(FORMER / "model.zip"), env_config=config)
    assert "people_interpolated" not in policy.keys
    results = evaluate_policy_on_set(overrides, policy, EpisodeSet(1, 7))
    assert summarise(results)["collision"]["n"] == 1


def test_a_former_shipped_policy_without_the_entry_loads_and_acts() -> None:
    former = str(Path(__file__).parent / "fixtures" / "former_ppo_cvm")  # shipped before
    policy = load_trained_policy(former)
    assert "people_interpolated" not in policy.keys
    env = WarehouseNavEnv(**trained_env_overrides(former))
    obs, _ = env.reset(seed=2)
    assert "people_interpolated" in obs
    for _ in range(3):
        action, _ = policy.predict(obs, deterministic=True)
        assert np.all(np.isfinite(action))
        obs, *_ = env.step(action)
    env.close()


@pytest.mark.parametrize("flat", [False, True], ids=["dict", "flat"])
def test_a_plain_sb3_zip_trained_without_the_entry_loads_and_acts(
    room_layout, flat: bool, tmp_path: Path
) -> None:
    """A plain SB3 zip (no policy.json) of an env observation without the entry (Dict, or
    flattened): the safe loader gives it its own entries."""
    sb3 = pytest.importorskip("stable_baselines3")
    small = {"n_people": 2, "n_rays": 8, "predictor": "none", "time_limit": 2.0}
    env = gym.wrappers.FilterObservation(make_env(room_layout, 1.6, **small), OLD_ENTRIES)
    train_env = gym.wrappers.FlattenObservation(env) if flat else env
    policy_name = "MlpPolicy" if flat else "MultiInputPolicy"
    model = sb3.PPO(
        policy_name, train_env, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu"
    )
    model.learn(16)
    model.save(tmp_path / "model.zip")
    current = make_env(room_layout, 1.6, **small)
    policy = get_policy(tmp_path, env_config=current.config)
    assert isinstance(policy, TrainedPolicy) and policy.dict_observation is (not flat)
    assert "people_interpolated" not in policy.keys
    obs = reset(current)
    theirs, _ = model.predict(
        train_env.observation(env.observation(obs)) if flat else env.observation(obs),
        deterministic=True,
    )
    ours, _ = policy.predict(obs, deterministic=True)
    np.testing.assert_array_equal(ours, theirs)
    current.close()


def test_interpolation_errors_of_removed_spans() -> None:
    """A corner: (0, 0), (1, 1), (2, 0); removing the middle sample and interpolating
    gives (1, 0), 1 m off; a straight walk interpolates exactly."""
    rec = recording()
    corner = Recording(
        name="corner",
        scenario="Scenario_test",
        source="<test>",
        times=np.array([0.0, 0.4, 0.8]),
        ag_ids=("a", "b"),
        agent_class=np.zeros(2, dtype=np.int64),
        positions=np.array([[[0.0, 0.0], [1.0, 1.0], [2.0, 0.0]], [[0, 0], [0.5, 0], [1, 0]]]),
        valid=np.ones((2, 3), dtype=bool),
        actions=np.zeros((2, 3), dtype=np.int64),
    )
    np.testing.assert_allclose(interpolation_errors(corner, 1), [1.0, 0.0], atol=1e-12)
    assert interpolation_errors(corner, 2).size == 0  # no span of 2 with both ends inside
    # 4-step spans one sample apart (a stretch of s samples holds 1 + (s - 6) // 5):
    # gap4 0..5 and 10..19, gap5 0..5 and 11..19 one each, edges 3..15 two; all straight.
    errors = interpolation_errors(rec, 4)
    assert errors.size == 6 * 4
    np.testing.assert_allclose(errors, 0.0, atol=1e-12)
