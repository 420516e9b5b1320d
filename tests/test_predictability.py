"""predictability(): constant-velocity error and motion features on hand-built tracklets.

Three 20-step tracklets at dt = 0.4 s (observation 8 steps, prediction 12):

- straight: +x at 1 m/s throughout (CVM exact);
- still: standing at the origin (every step a stop, no heading);
- corner: +x at 1 m/s up to step 7 (the last observed), then +y at 1 m/s. CVM keeps going
  +x, so the error after j future steps is 0.4·√2·j m; the turn angle is 90°.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from thor_sim.data import DataError, TrackletSet
from thor_sim.data.stats import predictability
from thor_sim.data.vocab import ACTION_INDEX
from thor_sim.synthetic.calibration import predictability_report

ACT = Path(__file__).parent / "fixtures" / "act_tiny.csv"


def _set(tracks: list[np.ndarray]) -> TrackletSet:
    n, length = len(tracks), len(tracks[0])
    positions = np.stack(tracks)
    return TrackletSet(
        positions=positions,
        velocities=np.zeros_like(positions),
        times=np.tile(np.arange(length) * 0.4, (n, 1)),
        actions=np.full((n, length), ACTION_INDEX["Walk"]),
        agent_class=np.zeros(n, dtype=np.int64),
        ag_id=np.array([f"Helmet_{i + 1}" for i in range(n)], dtype=object),
        recording=np.array(["r"] * n, dtype=object),
        tracklet_id=np.arange(n),
    )


def _hand_built() -> TrackletSet:
    k = np.arange(20, dtype=np.float64)
    straight = np.stack([0.4 * k, np.zeros(20)], axis=1)
    still = np.zeros((20, 2))
    corner = np.stack([0.4 * np.minimum(k, 7), 0.4 * np.maximum(k - 7, 0)], axis=1)
    return _set([straight, still, corner])


def test_hand_built_set_gives_exact_figures() -> None:
    p = predictability(_hand_built())
    step = 0.4 * math.sqrt(2.0)
    assert p.n_tracklets == 3
    assert p.cvm_ade == pytest.approx(step * 6.5 / 3)  # mean of 1..12 steps, one of three
    assert p.cvm_fde == pytest.approx(step * 12 / 3)
    assert p.cvm_large_share == pytest.approx(1 / 3)  # the corner: ADE 3.68 m > 2 m
    assert p.n_turns == 2  # the still tracklet has no heading
    assert p.turn_median == pytest.approx(45.0)  # of [0°, 90°]
    assert p.turn_p90 == pytest.approx(81.0)  # linear interpolation
    assert p.heading_change_mean == pytest.approx(90.0 / 36)  # one 90° pair in 2 x 18
    assert p.stop_share == pytest.approx(19 / 57)
    assert p.acceleration_std == pytest.approx(0.0, abs=1e-12)  # constant speeds


def test_predictability_of_the_act_fixture() -> None:
    from thor_sim.data.loaders import load_tracklets

    p = predictability(load_tracklets(ACT))
    # tracklet 2 stands until step 9 and then walks +y at 0.5 m/s: errors 0, 0, 0.2 .. 2.0
    assert p.cvm_ade == pytest.approx(11 / 24)
    assert p.cvm_fde == pytest.approx(1.0)
    assert p.n_turns == 1 and p.turn_median == pytest.approx(0.0)
    assert p.stop_share == pytest.approx(9 / 38)


def test_empty_set_and_bad_observation_length() -> None:
    empty = predictability(TrackletSet.empty())
    assert empty.n_tracklets == 0 and math.isnan(empty.cvm_ade) and empty.n_turns == 0
    with pytest.raises(DataError, match=r"obs_len must be in \[2, 19\] for 20-step tracklets"):
        predictability(_hand_built(), obs_len=20)
    with pytest.raises(DataError, match="obs_len must be in"):
        predictability(_hand_built(), obs_len=1)


def test_report_marks_the_targets() -> None:
    report = predictability_report(_hand_built())
    assert report["cvm_ade_target"] == [0.95, 1.10] and report["cvm_fde_target"] == [2.0, 2.5]
    assert report["cvm_ade"] == pytest.approx(0.4 * math.sqrt(2.0) * 6.5 / 3)  # 1.226 m
    assert report["within_cvm_target"] is False  # ADE above 1.10 m
    assert report["published_acceleration_std"] == 0.38
    assert report["real_cvm"]["Scenario_5"] == [0.948, 2.105]


def test_cli_stats_predictability_json() -> None:
    from thor_sim.cli.main import app

    result = CliRunner().invoke(app, ["data", "stats", str(ACT), "--predictability", "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["predictability"]["cvm_ade"] == pytest.approx(11 / 24)
    assert out["predictability"]["cvm_fde"] == pytest.approx(1.0)
    walk = next(r for r in out["calibration"] if r["action"] == "Walk")
    assert walk["generated_speed"] == pytest.approx(14 / 19)
    assert walk["ratio"] == pytest.approx(14 / 19 / 1.03)
    plain = CliRunner().invoke(app, ["data", "stats", str(ACT), "--predictability"])
    assert plain.exit_code == 0, plain.output
    assert "CVM ADE" in plain.output and "stop steps" in plain.output
