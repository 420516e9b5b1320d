"""Forecast slot i of the observation holds the forecast of the person in people slot i,
and nothing else: three walkers with distinct cvm forecasts and one person without a
forecast (too short a history) on a hand-built scene, every slot checked exactly.

All positions and displacements are multiples of 1/8 m, so the cvm forecasts (last
position + (k + 1) x last displacement) and their robot-frame offsets (heading 0: the
world offset) are exact in float32."""

from __future__ import annotations

import numpy as np

from envs.observation import structured_observation
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.data.model import Recording
from thor_sim.data.vocab import ACTION_INDEX, AGENT_CLASS_INDEX, NO_ACTION

N, G = 12, 5  # samples; the grid step the episode starts on (t = 2.0 s)
ROBOT = np.array([-3.0, 0.0])
# id: (position at step G [m], displacement per 0.4 s step [m]); rows in this order.
PEOPLE = {
    "far": ((0.5, 3.0), (-0.5, -0.25)),  # 4.61 m away: slot 3
    "near": ((-2.0, 1.5), (0.25, 0.0)),  # 1.80 m: slot 1
    "mid": ((-3.0, -2.5), (0.0, 0.125)),  # 2.50 m: slot 2
    "new": ((-3.0, 1.25), (0.0, 0.0)),  # 1.25 m: slot 0, first tracked at step G
}
SLOTS = ["new", "near", "mid", "far"]


def recording() -> Recording:
    steps = np.arange(N) - G
    pos = np.array([np.add(p, np.multiply.outer(steps, d)) for p, d in PEOPLE.values()])
    valid = np.ones((len(PEOPLE), N), dtype=bool)
    valid[3, :G] = False  # "new": one tracked step at G, below min_history = 2
    pos[~valid] = np.nan
    return Recording(
        name="slots",
        scenario="Scenario_test",
        source="<test>",
        times=np.round(0.4 * np.arange(N), 6),
        ag_ids=tuple(PEOPLE),
        agent_class=np.full(len(PEOPLE), AGENT_CLASS_INDEX["Visitors-Alone"]),
        positions=pos,
        valid=valid,
        actions=np.where(valid, ACTION_INDEX["Walk"], NO_ACTION),
    )


def cvm(name: str) -> np.ndarray:
    """(12, 2) the cvm forecast of ``name`` at step G, world frame [m]."""
    p, d = PEOPLE[name]
    return np.add(p, np.multiply.outer(np.arange(1.0, 13.0), d))


def _first_observation(env: WarehouseNavEnv) -> dict[str, np.ndarray]:
    """The structured observation of the episode starting at step G, robot at ROBOT."""
    flat, _ = env.reset(
        seed=0,
        options={
            "recording": "slots",
            "start_time": 0.4 * G,
            "robot_start": (*ROBOT, 0.0),
            "goal": (4.0, 4.0),
        },
    )
    return structured_observation(flat, env.config.n_people, env.config.n_rays)


def test_each_forecast_slot_holds_its_persons_forecast(room_layout) -> None:
    env = WarehouseNavEnv(
        scene_layout=room_layout(),
        scene_recordings=[recording()],
        predictor="cvm",
        time_limit=4.0,
    )
    obs = _first_observation(env)
    # People slots, nearest first (the premise of the slot check).
    expected_people = np.zeros((8, 2), dtype=np.float32)
    for i, name in enumerate(SLOTS):
        expected_people[i] = np.subtract(PEOPLE[name][0], ROBOT)
    np.testing.assert_array_equal(obs["people_position"], expected_people)
    np.testing.assert_array_equal(obs["people_mask"], [1, 1, 1, 1, 0, 0, 0, 0])
    # Forecast slots: slot i = the forecast of people slot i, robot frame; "new" has none.
    expected = np.zeros((8, 12, 2), dtype=np.float32)
    for i, name in enumerate(SLOTS):
        if name != "new":
            expected[i] = cvm(name) - ROBOT
    assert len({expected[i].tobytes() for i in (1, 2, 3)}) == 3  # distinct forecasts
    np.testing.assert_array_equal(obs["forecast"], expected)
    np.testing.assert_array_equal(obs["forecast_mask"], [0, 1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(obs["forecast_action_probs"], 0.0)
    # The reward reads the same forecasts in the world frame (rows with a forecast).
    world = env._observed.forecast_world
    assert world is not None and world.shape == (3, 12, 2)
    assert {tuple(f.ravel()) for f in world} == {
        tuple(cvm(name).ravel()) for name in ("far", "near", "mid")
    }


class ActionsOnly:
    """An action-only predictor (no trajectory: NaN positions, as the contract asks): the
    batch's person ``i`` is forecast to do action ``i + 1`` at every step, with certainty."""

    name = "actions-only"
    pred_len = 12
    predicts_trajectory = False
    predicts_actions = True
    needs_actions = False
    needs_agent_class = False
    needs_future = False

    def predict(self, batch):
        from predictors import Forecast

        n = len(batch.positions)
        probs = np.zeros((n, 12, 14))
        for i in range(n):
            probs[i, :, i + 1] = 1.0
        return Forecast(positions=np.full((n, 12, 2), np.nan), action_probs=probs)


def test_an_action_only_predictors_probabilities_reach_the_observation(room_layout) -> None:
    """Without a trajectory a predictor's action probabilities still fill its people's
    slots (they were dropped with the positions): forecast and forecast_mask stay 0."""
    env = WarehouseNavEnv(
        scene_layout=room_layout(),
        scene_recordings=[recording()],
        predictor=ActionsOnly(),
        time_limit=4.0,
    )
    obs = _first_observation(env)
    # The batch holds the people with a forecast in recording order: far, near, mid.
    batch_index = {"far": 0, "near": 1, "mid": 2}
    expected = np.zeros((8, 12, 14), dtype=np.float32)
    for i, name in enumerate(SLOTS):
        if name != "new":  # no forecast: too short a history
            expected[i, :, batch_index[name] + 1] = 1.0
    np.testing.assert_array_equal(obs["forecast_action_probs"], expected)
    np.testing.assert_array_equal(obs["forecast"], 0.0)
    np.testing.assert_array_equal(obs["forecast_mask"], 0.0)
