"""The observation's clip as a select gives what the branches gave: NaN kept, the bounds
exact."""

from __future__ import annotations

import numpy as np

from envs.observation import ObservationSchema, RobotObservation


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
