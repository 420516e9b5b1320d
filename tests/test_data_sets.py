"""A data set directory (``data generate --out D``, the built-in set's cache directory)
replays its continuous recordings in the room of its manifest; shipped layouts by name;
``.npz`` recordings as data; tracklet-only data stitched or replayed with a loud warning;
``data recordings`` shows people at once and the tracked share."""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import envs.sources
from envs.config import EnvConfig
from envs.sources import get_layout, get_recordings, layout_file, layout_source
from envs.warehouse_nav import WarehouseNavEnv
from thor_sim.cli.main import app
from thor_sim.data.builtin import default_data_dir, default_recordings
from thor_sim.data.loaders import load_recordings
from thor_sim.world.layout import default_layout, layout_path
from thor_sim.world.layout_io import load_layout

runner = CliRunner()
ENV = {"time_limit": 8.0, "n_people": 3, "n_rays": 8, "min_route_length": 4.0}
HEADER = "Time,x,y,ag_id,agent_type,action,file_name,dataset_name,tracklet_id"


def same_layout(a, b) -> bool:
    """Equal name, walls, obstacles (vertices), stations and areas."""

    def key(layout) -> str:
        return repr(
            (
                layout.name,
                layout.bounds,
                [(o.name, np.asarray(o.polygon).tolist()) for o in layout.obstacles],
                [(s.name, s.kind, s.position.tolist()) for s in layout.stations],
                layout.areas,
            )
        )

    return key(a) == key(b)


def episodes_digest(data: str | None, n_episodes: int = 4) -> tuple[str, list[dict]]:
    """SHA-256 of every observation, reward and robot pose of ``n_episodes`` seeded episodes
    (sampled recording, start, route; constant-velocity forecasts), and their metrics."""
    h = hashlib.sha256()
    env = WarehouseNavEnv(**ENV, data=data, predictor="cvm")
    metrics = []
    for seed in range(n_episodes):
        obs, info = env.reset(seed=seed)
        h.update(info["recording"].encode())
        done = False
        while not done:
            for key in sorted(obs):
                h.update(np.ascontiguousarray(obs[key]).tobytes())
            obs, reward, terminated, truncated, info = env.step(np.array([0.8, 0.2], np.float32))
            h.update(np.float64(reward).tobytes())
            h.update(np.asarray(info["robot_pose"], dtype=np.float64).tobytes())
            done = terminated or truncated
        metrics.append(info["episode_metrics"])
    env.close()
    return h.hexdigest(), metrics


@pytest.fixture(scope="module")
def builtin_dir() -> Path:
    return default_data_dir()


@pytest.mark.parametrize("split", ["eval", "train"])
def test_builtin_data_by_path_gives_bit_identical_episodes(split: str, tmp_path) -> None:
    """Each built-in split's own directory, a copy of it (what ``data generate --out D``
    writes), its ``recordings/`` and its name (``builtin:<split>``; no data = ``eval``) give
    the same episodes, bit for bit (before: the directory replayed merged_data.csv's
    tracklets in an empty ``auto`` box)."""
    split_dir = default_data_dir(split)
    reference, ref_metrics = episodes_digest(f"builtin:{split}")
    copy = tmp_path / "generated"
    shutil.copytree(split_dir, copy)
    others = [split_dir, copy, copy / "recordings", *([None] if split == "eval" else [])]
    for data in others:
        data = None if data is None else str(data)
        digest, metrics = episodes_digest(data)
        assert digest == reference, data
        assert json.dumps(metrics, sort_keys=True) == json.dumps(ref_metrics, sort_keys=True)


def test_data_set_directory_replays_its_recordings_in_its_room(builtin_dir: Path) -> None:
    recordings = get_recordings(str(builtin_dir))
    expected = default_recordings()
    assert [r.name for r in recordings] == [r.name for r in expected]
    for got, want in zip(recordings, expected, strict=True):
        np.testing.assert_array_equal(got.positions, want.positions)
        np.testing.assert_array_equal(got.valid, want.valid)
        np.testing.assert_array_equal(got.actions, want.actions)
    assert layout_source(None, str(builtin_dir)) == "file"
    assert layout_file(None, str(builtin_dir)) == layout_path()
    assert same_layout(get_layout(None, str(builtin_dir)), default_layout())
    # an explicit layout still wins
    assert get_layout("auto", str(builtin_dir)).name == "auto"


def test_one_npz_recording_as_data(builtin_dir: Path) -> None:
    first = sorted((builtin_dir / "recordings").glob("*.npz"))[0]
    (rec,) = load_recordings(first)
    assert rec.name == first.stem + ".csv"
    assert same_layout(get_layout(None, str(first)), default_layout())  # its data set's manifest


def test_shipped_layout_by_name() -> None:
    """``env.layout: thor_magni`` is the shipped layout (before: 'layout file not found')."""
    assert same_layout(load_layout("thor_magni"), default_layout())
    env = WarehouseNavEnv(**ENV, layout="thor_magni", predictor="none")
    assert same_layout(env.layout, default_layout())
    env.close()
    assert EnvConfig(layout="thor_magni").layout == "thor_magni"
    with pytest.raises(
        FileNotFoundError, match=r"neither a file nor a shipped layout .*thor_magni"
    ):
        load_layout("thor_magnii")


def _act_rows(agent: str, start: float, tracklet: int, x0: float = 0.0) -> list[str]:
    return [
        f"{start + 0.4 * k:.1f},{x0 + 0.4 * k:.1f},{tracklet:.1f},{agent},Visitors-Alone,Walk,"
        f"run.csv,Scenario_2,{tracklet}"
        for k in range(20)
    ]


def _act_file(path: Path, gap_windows: bool) -> Path:
    """Helmet_1: windows at 0 s and 8 s (contiguous); Helmet_2: at 0 s and, with
    ``gap_windows``, 12 s (10 untracked samples between them), else 8 s."""
    second = 12.0 if gap_windows else 8.0
    rows = [
        *_act_rows("Helmet_1", 0.0, 1),
        *_act_rows("Helmet_1", 8.0, 2, x0=8.0),
        *_act_rows("Helmet_2", 0.0, 3),
        *_act_rows("Helmet_2", second, 4, x0=second),
    ]
    path.write_text("\n".join([HEADER, *rows]) + "\n")
    return path


def test_contiguous_tracklets_are_stitched_without_a_warning(tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        (rec,) = load_recordings(_act_file(tmp_path / "a.csv", gap_windows=False))
    assert rec.ag_ids == ("Helmet_1", "Helmet_2")
    assert rec.valid.all() and rec.n_steps == 40
    np.testing.assert_array_equal(rec.positions[0, :, 0], np.round(0.4 * np.arange(40), 1))
    assert "holds tracklets" not in caplog.text


def test_tracklets_with_holes_replay_with_a_loud_warning(tmp_path, caplog) -> None:
    """Helmet_2 spans 50 samples (0..19.6 s) with 10 untracked: 10 of 90 spanned
    person-samples missing, 11.1 % (before: replayed as fragments without a word)."""
    path = _act_file(tmp_path / "a.csv", gap_windows=True)
    with caplog.at_level(logging.WARNING):
        (rec,) = load_recordings(path)
    np.testing.assert_array_equal(rec.valid[1], (np.arange(50) < 20) | (np.arange(50) >= 30))
    warning = [r.getMessage() for r in caplog.records if "holds tracklets" in r.getMessage()]
    assert warning == [
        f"{path}: format A (THÖR-MAGNI Act tracklets) holds tracklets (8 s windows), not "
        "continuous tracks: 11.1 % of the person-time between each agent's first and last "
        "sample is missing (more is lost after the last window), so people vanish and "
        "reappear in the replay; pass the continuous recordings instead (a data set "
        "directory or its recordings/*.npz, or format C per-run files)"
    ]


def test_recordings_command_shows_people_at_once_and_tracked_share(tmp_path) -> None:
    path = _act_file(tmp_path / "a.csv", gap_windows=True)
    result = runner.invoke(app, ["data", "recordings", str(path), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    (row,) = summary["recordings"]
    # 50 samples: 2 people at 30 of them (Helmet_1 0..15.6 s, Helmet_2 0..7.6, 12..19.6 s)
    assert (row["people_at_once_max"], row["people_at_once_mean"]) == (2, 1.6)
    assert row["tracked_share"] == round(80 / 90, 4)
    assert summary["total"] == {
        "people_at_once_mean": 1.6,
        "people_at_once_max": 2,
        "tracked_share": round(80 / 90, 4),
    }
    table = runner.invoke(app, ["data", "recordings", str(path)])
    assert "people at once: 1.60 on average, at most 2; tracked share 88.9 %" in table.output


def test_recordings_command_on_a_data_set_uses_its_layout(builtin_dir: Path) -> None:
    result = runner.invoke(app, ["data", "recordings", str(builtin_dir), "--json"])
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary["layout"]["name"] == "thor_magni"
    assert summary["layout"]["source"] == "manifest"
    assert len(summary["recordings"]) == len(default_recordings())
    assert summary["total"]["tracked_share"] > 0.8  # continuous tracks, not 8 s windows
    named = runner.invoke(app, ["data", "recordings", str(builtin_dir), "--layout", "auto"])
    assert named.exit_code == 0 and "layout 'auto'" in " ".join(named.output.split())


def test_manifest_layout_key_names_a_file(tmp_path, builtin_dir: Path) -> None:
    copy = tmp_path / "set"
    shutil.copytree(builtin_dir, copy)
    shutil.copy(layout_path(), copy / "room.yaml")
    manifest = json.loads((copy / "manifest.json").read_text())
    (copy / "manifest.json").write_text(json.dumps({**manifest, "layout": "room.yaml"}))
    envs.sources._file_layout.cache_clear()
    assert layout_file(None, str(copy)) == (copy / "room.yaml").resolve()
    assert same_layout(get_layout(None, str(copy)), default_layout())


def test_a_generated_directory_replays_its_recordings(tmp_path) -> None:
    """``data generate --out D`` then ``env.data: D``: the recordings of D/recordings in the
    shipped layout (before: merged_data.csv's windows in an empty ``auto`` box)."""
    from thor_sim.data.archive import load_recordings_npz

    out = tmp_path / "gen"
    result = runner.invoke(
        app, ["data", "generate", "--out", str(out), "--runs", "1", "--seed", "2", "--json"]
    )
    assert result.exit_code == 0, result.output
    assert json.loads(result.stdout)["layout"] == "thor_magni"
    (rec,) = get_recordings(str(out))
    (stored,) = load_recordings_npz(out / "recordings")
    assert rec.name == stored.name
    np.testing.assert_array_equal(rec.positions, stored.positions)
    assert same_layout(get_layout(None, str(out)), default_layout())


def test_tracklets_of_npz_recordings_are_the_data_sets_tracklets(builtin_dir: Path) -> None:
    """``data stats D/recordings`` cuts the same tracklets D's merged_data.csv holds (before:
    'no CSV track files in this directory')."""
    from thor_sim.data.loaders import load

    from_npz, from_csv = load(builtin_dir / "recordings"), load(builtin_dir)
    assert (from_npz.format, from_csv.format) == ("npz", "act")
    assert len(from_npz.tracklets) == len(from_csv.tracklets)
    np.testing.assert_array_equal(from_npz.tracklets.positions, from_csv.tracklets.positions)
    np.testing.assert_array_equal(from_npz.tracklets.actions, from_csv.tracklets.actions)


def test_data_render_of_a_data_set_uses_its_layout(builtin_dir: Path, tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        result = runner.invoke(
            app, ["data", "render", str(builtin_dir), "--out", str(tmp_path / "r.png")]
        )
    assert result.exit_code == 0, result.output
    assert "using layout 'auto'" not in caplog.text
