"""Synthetic warehouse: scenarios, determinism, physical plausibility, labels, calibration."""

from __future__ import annotations

import json
import os
import re
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from thor_sim.data import builtin
from thor_sim.data.model import TrackletSet
from thor_sim.data.stats import predictability
from thor_sim.data.vocab import (
    ACTION_INDEX,
    AGENT_CLASSES,
    CLASS_ACTIONS,
    NO_ACTION,
    PAPER_ACTIONS,
    PAPER_AGENT_CLASSES,
)
from thor_sim.synthetic.calibration import GLOBAL_ROW, calibration_table
from thor_sim.synthetic.generator import GeneratorConfig, generate_dataset, write_dataset
from thor_sim.synthetic.scenarios import PRESETS, preset
from thor_sim.synthetic.simulation import SimulationConfig, simulate_runs
from thor_sim.world.layout import default_layout

TINY = GeneratorConfig(scenario="sc23", runs=1, seed=5, duration=(30.0, 30.0))


@pytest.fixture(scope="module")
def dataset():
    """Three full-length sc23 runs (one Scenario_2, two Scenario_3)."""
    return generate_dataset(GeneratorConfig(scenario="sc23", runs=3, seed=1))


@pytest.fixture(scope="module")
def raw_runs():
    """Raw 20 Hz recordings of two short runs."""
    rng = np.random.default_rng(3)
    runs = preset("sc23").make_runs(2, rng, duration=(60.0, 60.0))
    recordings, _ = simulate_runs(runs, default_layout(), rng)
    return recordings


def test_sc23_runs_follow_the_paper_setting() -> None:
    runs = preset("sc23").make_runs(6, np.random.default_rng(0))
    assert [r.scenario for r in runs] == ["Scenario_2"] * 2 + ["Scenario_3"] * 4
    assert [r.robot for r in runs] == ["static"] * 2 + ["moving"] * 4
    assert runs[0].name == "THOR-Magni_SYN_SC2_R1.csv"
    assert runs[2].name == "THOR-Magni_SYN_SC3A_R1.csv"
    assert runs[3].name == "THOR-Magni_SYN_SC3B_R1.csv"
    for run in runs:
        assert 8 <= len(run.agents) <= 10
        assert {a.agent_class for a in run.agents} == set(PAPER_AGENT_CLASSES)
        assert sorted(int(a.ag_id.split("_")[1]) for a in run.agents) == list(
            range(1, len(run.agents) + 1)
        )
        assert 230.0 <= run.duration <= 250.0


def test_hri_preset_has_the_hri_classes() -> None:
    runs = preset("hri").make_runs(2, np.random.default_rng(0))
    classes = {a.agent_class for r in runs for a in r.agents}
    assert {"Carrier-Storage Bin HRI", "Visitors-Alone HRI"} <= classes
    assert [r.scenario for r in runs] == ["Scenario_4", "Scenario_5"]
    assert all(r.robot == "parked" for r in runs)


def test_config_errors() -> None:
    with pytest.raises(
        ValueError, match=re.escape("unknown scenario 'sc9'; expected one of ['hri', 'sc23']")
    ):
        GeneratorConfig(scenario="sc9")
    with pytest.raises(ValueError, match="runs must be >= 1"):
        GeneratorConfig(runs=0)
    with pytest.raises(ValueError, match="duration must be 0 < min <= max"):
        GeneratorConfig(duration=(10.0, 5.0))
    with pytest.raises(ValueError, match="SimulationConfig.rate must be > 0"):
        SimulationConfig(rate=0.0)
    assert GeneratorConfig().n_runs == PRESETS["sc23"].default_runs


def test_same_seed_is_bit_identical_and_seed_matters(tmp_path: Path) -> None:
    a, b = generate_dataset(TINY), generate_dataset(TINY)
    assert a.tracklets.equals(b.tracklets)
    for ra, rb in zip(a.recordings, b.recordings, strict=True):
        np.testing.assert_array_equal(ra.positions, rb.positions)
        np.testing.assert_array_equal(ra.actions, rb.actions)
        assert ra.ag_ids == rb.ag_ids
    write_dataset(a, tmp_path / "a")
    write_dataset(b, tmp_path / "b")
    files = sorted(
        p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file()
    )
    assert {str(f) for f in files} >= {"merged_data.csv", "manifest.json"}
    for rel in files:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    c = generate_dataset(replace(TINY, seed=6))
    assert not np.array_equal(a.recordings[0].positions, c.recordings[0].positions, equal_nan=True)


def test_recordings_round_trip_through_npz(tmp_path: Path) -> None:
    data = generate_dataset(TINY)
    paths = builtin.save_recordings(data.recordings, tmp_path / "rec")
    assert [p.name for p in paths] == ["THOR-Magni_SYN_SC3A_R1.npz"]
    (loaded,) = builtin.load_recordings_npz(tmp_path / "rec")
    (orig,) = data.recordings
    assert (loaded.name, loaded.scenario, loaded.ag_ids) == (orig.name, orig.scenario, orig.ag_ids)
    for field in ("times", "agent_class", "positions", "valid", "actions"):
        np.testing.assert_array_equal(getattr(loaded, field), getattr(orig, field))
    with pytest.raises(FileNotFoundError):
        builtin.load_recordings_npz(tmp_path / "missing")


def test_people_stay_out_of_obstacles_and_apart(raw_runs) -> None:
    layout = default_layout()
    radius = SimulationConfig().radius
    for rec in raw_runs:
        assert rec.dt == pytest.approx(0.05)
        # positions of every agent, including during tracking dropouts
        pos = rec.positions[rec.valid]
        assert layout.clearance(pos).min() >= radius - 0.01
        p = np.where(rec.valid[..., None], rec.positions, np.nan)
        dist = np.linalg.norm(p[:, None] - p[None], axis=-1)
        dist[np.arange(rec.n_agents), np.arange(rec.n_agents)] = np.inf
        assert np.nanmin(dist) >= 2 * radius - 0.01
        step = np.linalg.norm(np.diff(rec.positions, axis=1), axis=2) / rec.dt
        assert np.nanmax(step) <= SimulationConfig().max_speed + 1e-9


def test_processed_people_never_inside_obstacles(dataset) -> None:
    layout = default_layout()
    for rec in dataset.recordings:
        assert rec.dt == pytest.approx(0.4)
        assert not layout.inside_obstacle(rec.positions[rec.valid]).any()
        assert layout.clearance(rec.positions[rec.valid]).min() > 0.15


def test_every_step_carries_an_action_of_its_class(raw_runs, dataset) -> None:
    for rec in [*raw_runs, *dataset.recordings]:
        for k in range(rec.n_agents):
            cls = AGENT_CLASSES[rec.agent_class[k]]
            allowed = {ACTION_INDEX[a] for a in CLASS_ACTIONS[cls]}
            used = set(np.unique(rec.actions[k][rec.valid[k]]).tolist())
            assert NO_ACTION not in used
            assert used <= allowed, (rec.name, rec.ag_ids[k], cls, used - allowed)
    used_actions = {a for rec in dataset.recordings for a in np.unique(rec.actions).tolist()}
    assert used_actions == {ACTION_INDEX[a] for a in PAPER_ACTIONS}


def test_tracking_gaps_and_tracklet_yield(dataset) -> None:
    n_runs = len(dataset.recordings)
    assert 100 <= len(dataset.tracklets) / n_runs <= 180  # default 9 runs → ≈ 1227
    assert dataset.extraction.n_segments > dataset.extraction.n_tracks
    assert dataset.extraction.n_dropped_speed == 0
    manifest = dataset.manifest()
    assert manifest["n_tracklets"] == len(dataset.tracklets)
    assert set(manifest["tracklets_per_scenario"]) == {"Scenario_2", "Scenario_3"}


def test_calibration_within_tolerance(dataset) -> None:
    table = calibration_table(dataset.tracklets)
    assert table[0]["action"] == GLOBAL_ROW
    assert abs(table[0]["ratio"] - 1) <= 0.15, table[0]
    assert {row["action"] for row in table[1:]} == set(PAPER_ACTIONS)
    for row in table[1:]:
        # a 3-run set: a little wider than the ±10% the default set meets
        assert abs(row["ratio"] - 1) <= 0.15, row


def test_three_run_set_is_about_as_predictable_as_real_walking(dataset) -> None:
    """Constant velocity on the synthetic people errs about as much as on real ones (ADE
    0.95-1.07 m on the five real scenarios); the 9-run default set is tuned into
    0.95-1.10 m, a 3-run set scatters a little more."""
    p = predictability(dataset.tracklets)
    assert 0.90 <= p.cvm_ade <= 1.20, p
    assert 1.9 <= p.cvm_fde <= 2.7, p
    assert p.cvm_large_share < 0.16, p  # 19.6 % before smoothing; 6.8 % on real data
    assert p.turn_p90 < 60.0, p  # 76-85° before; 45° on real data
    assert 0.30 <= p.acceleration_std <= 0.45, p  # published 0.38 m/s²


def test_calibration_table_exact_on_a_hand_built_tracklet() -> None:
    length = 20
    times = np.arange(length) * 0.4
    positions = np.stack([times * 1.03, np.zeros(length)], axis=1)[None]  # 1.03 m/s
    actions = np.full((1, length), ACTION_INDEX["Walk"])
    tracklets = TrackletSet(
        positions=positions,
        velocities=np.zeros_like(positions),
        times=times[None],
        actions=actions,
        agent_class=np.array([0]),
        ag_id=np.array(["Helmet_1"], dtype=object),
        recording=np.array(["r"], dtype=object),
        tracklet_id=np.array([0]),
    )
    glob, walk = calibration_table(tracklets)
    assert walk["action"] == "Walk" and walk["tracklets"] == 1
    assert walk["generated_speed"] == pytest.approx(1.03)
    assert walk["ratio"] == pytest.approx(1.0) and walk["within"]
    assert glob["ratio"] == pytest.approx(1.03 / 0.85) and not glob["within"]


def test_cli_generate_json_and_errors(tmp_path: Path) -> None:
    from thor_sim.cli.main import app

    runner = CliRunner()
    out = tmp_path / "gen"
    result = runner.invoke(
        app,
        [
            "data",
            "generate",
            "--out",
            str(out),
            "--runs",
            "1",
            "--seed",
            "2",
            "--json",
            "--calibration",
        ],
    )
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["n_recordings"] == 1 and summary["n_tracklets"] > 50
    assert summary["calibration"][0]["action"] == GLOBAL_ROW
    assert summary["calibration"][1]["tolerance"] == 0.10
    report = summary["predictability"]
    assert report["n_tracklets"] == summary["n_tracklets"]
    assert report["cvm_ade_target"] == [0.95, 1.10] and report["cvm_ade"] > 0
    assert (out / "merged_data.csv").is_file() and (out / "recordings").is_dir()
    bad = runner.invoke(app, ["data", "generate", "--out", str(out), "--scenario", "nope"])
    assert bad.exit_code == 2
    assert "unknown scenario 'nope'" in bad.output


def _small_builtin(monkeypatch: pytest.MonkeyPatch) -> None:
    """A built-in set of 6 short runs (two per run tag: one per split)."""
    monkeypatch.setattr(builtin, "BUILTIN_RUNS", 6)

    def small(scenario: str = "sc23", seed: int = 0) -> GeneratorConfig:
        return GeneratorConfig(scenario=scenario, runs=6, seed=seed, duration=(20.0, 25.0))

    monkeypatch.setattr(builtin, "_generator_config", small)


def test_default_data_dir_caches(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(builtin.CACHE_ENV, str(tmp_path))
    _small_builtin(monkeypatch)
    # sets of four older generators: the two least recently used are beyond the three kept,
    # and only the one unused for longer than IN_USE_SECONDS is removed
    day = builtin.IN_USE_SECONDS
    for age, name in ((day + 30, "a"), (day - 60, "d"), (20, "b"), (10, "c")):
        old = tmp_path / f"sc23-seed0-{name * 16}"
        old.mkdir()
        os.utime(old, (time.time() - age, time.time() - age))
    first = builtin.default_data_dir().parent  # the set; its splits are eval/ and train/
    assert first.parent == tmp_path and first.name.startswith("sc23-seed0-")
    assert sorted(p.name for p in first.iterdir()) == ["eval", "train"]
    stamp = (first / "eval" / "merged_data.csv").stat().st_mtime_ns
    assert builtin.default_data_dir() == first / "eval"
    assert builtin.default_data_dir("train") == first / "train"
    assert (first / "eval" / "merged_data.csv").stat().st_mtime_ns == stamp
    assert builtin.KEEP_DATA_SETS == 3
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(  # no partial directories
        [first.name, *("sc23-seed0-" + n * 16 for n in "bcd")]
    )
    assert len(builtin.cache_key()) == 16
    assert builtin.cache_key(seed=1) != builtin.cache_key()


@pytest.mark.slow
def test_default_data_dir_regenerates_incomplete_sets(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv(builtin.CACHE_ENV, str(tmp_path))
    _small_builtin(monkeypatch)
    first = builtin.default_data_dir("train")
    (first / "manifest.json").unlink()
    assert builtin.default_data_dir("train") == first and (first / "manifest.json").is_file()


@pytest.mark.slow
def test_default_set_meets_the_calibration_and_predictability_targets() -> None:
    """The built-in set (9 runs, seed 0): every per-action speed within ±10 %, the global
    mean within ±15 %, constant-velocity ADE 0.95-1.10 m and FDE 2.0-2.5 m."""
    data = generate_dataset(GeneratorConfig())
    table = calibration_table(data.tracklets)
    assert all(row["within"] for row in table), [r for r in table if not r["within"]]
    assert all(row["tolerance"] == 0.10 for row in table[1:])
    p = predictability(data.tracklets)
    assert 0.95 <= p.cvm_ade <= 1.10 and 2.0 <= p.cvm_fde <= 2.5, p
