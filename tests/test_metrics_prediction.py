"""Closed-loop prediction metrics on a hand-built episode with hand-computed errors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from thor_sim.data.vocab import ACTION_INDEX, ACTIONS, AGENT_CLASS_INDEX, NO_ACTION
from thor_sim.metrics import METRICS, EpisodeLog, ForecastLog, compute_episode_metrics

NAN = math.nan
WALK, WALK_BOX, DRAW_CARD = ACTION_INDEX["Walk"], ACTION_INDEX["WalkBox"], ACTION_INDEX["DrawCard"]

# Five states (dt 0.4 s), two people.
# person 0 (Carrier-Box): at (t, 0), actions Walk, Walk, WalkBox, WalkBox, WalkBox.
# person 1 (Visitors-Alone): at (t, 5) for t = 0..2, then not visible;
#   actions none, DrawCard, none, none, none.
PEOPLE = np.full((5, 2, 2), NAN)
PEOPLE[:, 0, 0], PEOPLE[:, 0, 1] = np.arange(5.0), 0.0
PEOPLE[:3, 1, 0], PEOPLE[:3, 1, 1] = np.arange(3.0), 5.0
ACTIONS_TRUE = np.array(
    [[WALK, NO_ACTION], [WALK, DRAW_CARD], [WALK_BOX, NO_ACTION], [WALK_BOX, NO_ACTION]]
    + [[WALK_BOX, NO_ACTION]]
)
CLASSES = np.array([AGENT_CLASS_INDEX["Carrier-Box"], AGENT_CLASS_INDEX["Visitors-Alone"]])

# Six forecasts, horizon 2: (state, person, predicted positions, predicted actions).
#   f0 state 0 p0: errors 0, 1       → ADE 0.5, FDE 1; actions Walk✓ Walk✗(WalkBox)
#   f1 state 1 p0: errors 3, 4       → ADE 3.5, FDE 4; actions WalkBox✓ WalkBox✓
#   f2 state 2 p0: errors 0, 2       → ADE 1,   FDE 2; actions WalkBox✓ DrawCard✗(WalkBox)
#   f3 state 3 p0: target state 5 is outside the episode → not realised
#   f4 state 0 p1: errors 2, 0       → ADE 1,   FDE 0; actions DrawCard✓, (state 2 unlabelled)
#   f5 state 1 p1: person 1 not visible at state 3 → not realised
FORECAST_STEP = [0, 1, 2, 3, 0, 1]
FORECAST_PERSON = [0, 0, 0, 0, 1, 1]
FORECAST_POSITIONS = [
    [[1, 0], [2, 1]],
    [[2, 3], [3, 4]],
    [[3, 0], [4, 2]],
    [[9, 9], [9, 9]],
    [[1, 7], [2, 5]],
    [[9, 9], [9, 9]],
]
FORECAST_ACTIONS = [
    [WALK, WALK],
    [WALK_BOX, WALK_BOX],
    [WALK_BOX, DRAW_CARD],
    [DRAW_CARD, DRAW_CARD],
    [DRAW_CARD, WALK],
    [WALK, WALK],
]


def one_hot_probs(labels) -> np.ndarray:
    """(F, H, 14) probabilities putting 0.7 on ``labels`` and 0.3 / 13 elsewhere."""
    labels = np.asarray(labels)
    probs = np.full((*labels.shape, len(ACTIONS)), 0.3 / 13)
    np.put_along_axis(probs, labels[..., None], 0.7, axis=-1)
    return probs


def make_log(
    forecasts: ForecastLog | None, people_actions: np.ndarray = ACTIONS_TRUE
) -> EpisodeLog:
    return EpisodeLog(
        dt=0.4,
        times=0.4 * np.arange(5),
        robot_positions=np.zeros((5, 2)),
        robot_velocities=np.zeros((5, 2)),
        robot_radius=0.3,
        goal=np.array([20.0, 20.0]),
        goal_radius=0.5,
        people_positions=PEOPLE,
        people_velocities=np.where(np.isnan(PEOPLE), NAN, 0.0),
        people_radius=0.25,
        people_actions=people_actions,
        people_agent_class=CLASSES,
        collisions=(),
        success=False,
        timeout=True,
        forecasts=forecasts,
    )


def forecast_log(*, with_actions: bool = True, **overrides) -> ForecastLog:
    fields = {
        "step": FORECAST_STEP,
        "person": FORECAST_PERSON,
        "positions": np.array(FORECAST_POSITIONS, dtype=float),
        "action_probs": one_hot_probs(FORECAST_ACTIONS) if with_actions else None,
    }
    fields.update(overrides)
    return ForecastLog(**fields)


def metric(name: str, log: EpisodeLog):
    return METRICS[name](log)


def assert_breakdown(actual: dict, expected: dict) -> None:
    """Equal keys in order, equal counts, approximately equal errors."""
    assert list(actual) == list(expected)
    for name, values in expected.items():
        assert actual[name]["n"] == values["n"]
        assert actual[name] == pytest.approx(values), name


def test_displacement_errors() -> None:
    log = make_log(forecast_log())
    assert metric("n_forecasts_total", log) == 6
    assert metric("n_forecasts", log) == 4
    assert metric("ade", log) == pytest.approx((0.5 + 3.5 + 1.0 + 1.0) / 4)
    assert metric("fde", log) == pytest.approx((1.0 + 4.0 + 2.0 + 0.0) / 4)


def test_action_accuracy_and_weighted_f1() -> None:
    # Scored (true, predicted) pairs: (W,W) (WB,W) (WB,WB) (WB,WB) (WB,WB) (WB,DC) (DC,DC).
    # Walk:     TP 1, FP 1, FN 0 → F1 2/3, support 1
    # WalkBox:  TP 3, FP 0, FN 2 → F1 6/8, support 5
    # DrawCard: TP 1, FP 1, FN 0 → F1 2/3, support 1
    log = make_log(forecast_log())
    assert metric("action_acc", log) == pytest.approx(5 / 7)
    assert metric("action_f1", log) == pytest.approx((2 / 3 + 5 * 6 / 8 + 2 / 3) / 7)
    assert metric("action_f1", log) == pytest.approx(61 / 84)


def test_perfect_actions_and_argmax_ties() -> None:
    perfect = [[WALK, WALK_BOX], [WALK_BOX, WALK_BOX], [WALK_BOX, WALK_BOX]] + [[0, 0]] * 3
    perfect[4] = [DRAW_CARD, WALK]
    log = make_log(forecast_log(action_probs=one_hot_probs(perfect)))
    assert metric("action_acc", log) == 1.0
    assert metric("action_f1", log) == 1.0
    # Uniform probabilities: argmax takes the first index (Walk) everywhere → only the
    # single true Walk is right: acc 1/7; F1 = (1·(2·1/(1+7)))/7.
    log = make_log(forecast_log(action_probs=np.full((6, 2, len(ACTIONS)), 1 / 14)))
    assert metric("action_acc", log) == pytest.approx(1 / 7)
    assert metric("action_f1", log) == pytest.approx(0.25 / 7)


def test_breakdowns() -> None:
    log = make_log(forecast_log())
    assert_breakdown(
        metric("prediction_by_agent_class", log),
        {
            "Carrier-Box": {"ade": 5.0 / 3, "fde": 7.0 / 3, "n": 3},
            "Visitors-Alone": {"ade": 1.0, "fde": 0.0, "n": 1},
        },
    )
    # by the action at the forecasting state; f4 (state 0 of person 1) is unlabelled.
    assert_breakdown(
        metric("prediction_by_action", log),
        {"Walk": {"ade": 2.0, "fde": 2.5, "n": 2}, "WalkBox": {"ade": 1.0, "fde": 2.0, "n": 1}},
    )


def test_no_action_forecasts() -> None:
    log = make_log(forecast_log(with_actions=False))
    assert metric("action_acc", log) is None
    assert metric("action_f1", log) is None
    assert metric("ade", log) == pytest.approx(1.5)


def test_no_forecast_log() -> None:
    result = compute_episode_metrics(make_log(None))
    assert result["n_forecasts_total"] == 0
    assert result["n_forecasts"] == 0
    for name in ("ade", "fde", "action_acc", "action_f1"):
        assert result[name] is None
    assert result["prediction_by_agent_class"] == {}
    assert result["prediction_by_action"] == {}


def test_no_realised_forecast() -> None:
    fc = forecast_log(step=[3, 1], person=[0, 1], positions=np.zeros((2, 2, 2)), action_probs=None)
    log = make_log(fc)
    assert metric("n_forecasts_total", log) == 2
    assert metric("n_forecasts", log) == 0
    assert metric("ade", log) is None
    assert metric("fde", log) is None
    assert metric("prediction_by_agent_class", log) == {}


def test_no_labelled_target_state() -> None:
    log = make_log(forecast_log(), people_actions=np.full((5, 2), NO_ACTION))
    assert metric("n_forecasts", log) == 4
    assert metric("action_acc", log) is None
    assert metric("action_f1", log) is None
    assert metric("prediction_by_action", log) == {}


def test_twelve_step_horizon_constant_offset() -> None:
    # One person walking along x for 20 states; forecasts from every state, each offset by
    # (0.3, 0.4) → error 0.5 everywhere; only the 8 forecasts from states 0..7 are realised.
    n_steps, horizon = 20, 12
    people = np.zeros((n_steps, 1, 2))
    people[:, 0, 0] = 0.4 * np.arange(n_steps)
    steps = np.arange(n_steps)
    targets = np.minimum(steps[:, None] + np.arange(1, horizon + 1), n_steps - 1)
    predicted = people[targets, 0] + np.array([0.3, 0.4])
    log = EpisodeLog(
        dt=0.4,
        times=0.4 * steps,
        robot_positions=np.zeros((n_steps, 2)),
        robot_velocities=np.zeros((n_steps, 2)),
        robot_radius=0.3,
        goal=np.array([0.0, 10.0]),
        goal_radius=0.5,
        people_positions=people,
        people_velocities=np.zeros_like(people),
        people_radius=0.25,
        people_actions=np.full((n_steps, 1), WALK),
        people_agent_class=np.array([AGENT_CLASS_INDEX["Visitors-Group"]]),
        collisions=(),
        success=False,
        timeout=True,
        forecasts=ForecastLog(
            step=steps,
            person=np.zeros(n_steps, dtype=int),
            positions=predicted,
            action_probs=one_hot_probs(np.full((n_steps, horizon), WALK)),
        ),
    )
    result = compute_episode_metrics(log)
    assert result["n_forecasts"] == 8
    assert result["n_forecasts_total"] == 20
    assert result["ade"] == pytest.approx(0.5)
    assert result["fde"] == pytest.approx(0.5)
    assert result["action_acc"] == 1.0
    assert_breakdown(
        result["prediction_by_agent_class"], {"Visitors-Group": {"ade": 0.5, "fde": 0.5, "n": 8}}
    )
    assert_breakdown(result["prediction_by_action"], {"Walk": {"ade": 0.5, "fde": 0.5, "n": 8}})


def test_forecast_log_concatenate() -> None:
    full = forecast_log()
    parts = [
        forecast_log(
            step=full.step[i : i + 2],
            person=full.person[i : i + 2],
            positions=full.positions[i : i + 2],
            action_probs=full.action_probs[i : i + 2],
        )
        for i in (0, 2, 4)
    ]
    joined = ForecastLog.concatenate(parts)
    assert np.array_equal(joined.positions, full.positions)
    assert np.array_equal(joined.action_probs, full.action_probs)
    assert metric("ade", make_log(joined)) == pytest.approx(1.5)
    with pytest.raises(ValueError, match="at least one part"):
        ForecastLog.concatenate([])
    with pytest.raises(ValueError, match="with and without action_probs"):
        ForecastLog.concatenate([parts[0], forecast_log(with_actions=False)])
    with pytest.raises(ValueError, match="cannot join horizons"):
        ForecastLog.concatenate(
            [
                parts[0],
                forecast_log(
                    step=[0], person=[0], positions=np.zeros((1, 3, 2)), action_probs=None
                ),
            ]
        )


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"positions": np.zeros((6, 2))}, r"positions has shape \(6, 2\)"),
        ({"positions": np.zeros((6, 0, 2))}, "horizon H >= 1"),
        ({"positions": np.full((6, 2, 2), np.inf)}, "positions must be finite"),
        ({"step": [0, 1]}, r"step has shape \(2,\)"),
        ({"action_probs": np.zeros((6, 2, 10))}, r"action_probs has shape"),
        ({"action_probs": np.full((6, 2, 14), NAN)}, "action_probs must be finite"),
        ({"person": ["a"] * 6}, "person: cannot convert"),
    ],
)
def test_forecast_log_validation(overrides, message) -> None:
    with pytest.raises(ValueError, match=message):
        forecast_log(**overrides)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"step": [0, 1, 2, 3, 0, 5]}, r"ForecastLog.step must lie in 0..4"),
        ({"step": [-1, 1, 2, 3, 0, 1]}, r"ForecastLog.step must lie in 0..4"),
        ({"person": [0, 0, 0, 0, 1, 2]}, r"ForecastLog.person must lie in 0..1"),
    ],
)
def test_forecast_indices_checked_against_the_log(overrides, message) -> None:
    with pytest.raises(ValueError, match=message):
        make_log(forecast_log(**overrides))
