"""The env step's fused calls give exactly what their separate forms give: the forecast
contract's check and the plausibility count in one pass (values, counts and errors), and
the observation's clip as a select (NaN kept, bounds exact)."""

from __future__ import annotations

import numpy as np
import pytest

from envs.observation import ObservationSchema, RobotObservation
from predictors import Forecast
from predictors.contract import ForecastContract, ForecastContractError, Plausibility

H = 12
ROOM = (0.0, 0.0, 10.0, 8.0)


def _separate(contract: ForecastContract, forecast, n: int, plaus: Plausibility, observed):
    """``check`` then ``count`` as the env did them one after the other."""
    checked = contract.check(forecast, n)
    if not contract.predicts_trajectory or n == 0:
        return checked, 0
    history = checked.positions[:, :1] if observed is None else observed
    return checked, plaus.count(checked.positions, history)


def _outcome(fn):
    try:
        checked, k = fn()
    except ForecastContractError as exc:
        return ("error", str(exc))
    probs = None if checked.action_probs is None else checked.action_probs.tobytes()
    return (checked.positions.dtype, checked.positions.tobytes(), probs, k)


@pytest.mark.parametrize("seed", range(60))
def test_check_counting_equals_check_then_count(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 6))
    trajectory = seed % 5 != 0
    actions = seed % 3 == 0
    contract = ForecastContract("p", trajectory, actions)
    plaus = Plausibility(ROOM, 0.4)
    # Steps of up to 12 m per 0.4 s step: some forecasts implausibly fast, some outside.
    positions = rng.uniform(-30, 40, (n, H, 2)) if seed % 2 else rng.uniform(2, 6, (n, H, 2))
    if not trajectory:
        positions[:] = np.nan
    if n and seed % 7 == 0:
        positions[rng.integers(n), 4, 1] = np.nan  # a broken trajectory forecast
    if n and seed % 11 == 0 and not trajectory:
        positions[0] = 1.0  # a finite forecast of a predictor without trajectories
    if seed % 4 == 1:
        positions = positions.astype(np.float32)
    probs = None
    if actions:
        probs = rng.dirichlet(np.ones(14), (n, H))
        if n and seed % 6 == 0:
            probs[0, 3] *= 2.0  # a row summing to 2
    observed = None if seed % 3 == 1 else rng.uniform(2, 6, (n, 8, 2))
    forecast = Forecast(positions=positions, action_probs=probs)
    fused = _outcome(lambda: contract.check_counting(forecast, n, plaus, observed))
    assert fused == _outcome(lambda: _separate(contract, forecast, n, plaus, observed))


def test_check_counting_counts_by_hand() -> None:
    """Three forecasts from (5, 4): one still, one stepping 9 m (> 20 m/s · 0.4 s), one 25 m
    outside the room; the count is 2, as Plausibility.count gives."""
    positions = np.full((3, H, 2), 5.0)
    positions[:, :, 1] = 4.0
    positions[1, 3:, 0] = 14.0  # a 9 m jump at step 4
    positions[2, 6:, 1] = -25.0  # 25 m below the room
    observed = np.tile(np.array([5.0, 4.0]), (3, 8, 1))
    contract = ForecastContract("p", True, False)
    plaus = Plausibility(ROOM, 0.4)
    checked, k = contract.check_counting(Forecast(positions), 3, plaus, observed)
    assert k == 2 == plaus.count(positions, observed)
    assert checked.positions is positions


def test_check_counting_refuses_as_check() -> None:
    contract = ForecastContract("p", True, False)
    plaus = Plausibility(ROOM, 0.4)
    bad = np.zeros((2, H, 2))
    bad[1, 0, 0] = np.inf
    with pytest.raises(ForecastContractError, match="positions of person 1 of 2 are not finite"):
        contract.check_counting(Forecast(bad), 2, plaus, None)
    with pytest.raises(ForecastContractError, match="must have shape"):
        contract.check_counting(Forecast(np.zeros((2, 5, 2))), 2, plaus, None)


def test_clip_as_a_select_keeps_nan_and_the_bounds() -> None:
    """Far goals and fast people are clipped to their boxes exactly; a NaN entry stays NaN
    (the select compares False both ways, as the branches did)."""
    builder = RobotObservation(ObservationSchema(2, 4, 5.0))
    people = np.array([[0, 1e6, -1e6, 99.0, -99.0, 0, -1]], dtype=np.float64)
    robot = (np.array([0.0, 0.0]), 0.0, np.array([np.nan, 0.0]), 0.0)
    ranges = np.array([1.0, 7.0, -1.0, np.nan])
    obs, _ = builder.observe(None, None, 0, robot, np.array([1e9, -1e9]), None, [], ranges, people)
    assert obs["robot"].tolist()[:2] == [50.0, -50.0]
    assert np.isnan(obs["robot"][2:4]).all()  # NaN velocity: NaN in both frame axes
    assert obs["people_position"].tolist()[:2] == [50.0, -50.0]
    assert obs["people_velocity"].tolist()[:2] == [10.0, -10.0]
    assert obs["ranges"][:3].tolist() == [1.0, 5.0, 0.0] and np.isnan(obs["ranges"][3])
