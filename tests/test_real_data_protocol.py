"""The own-data walkthrough of docs/own-data.md end to end on a small plain-track fixture:
train on runs 1-3, cross-validate by recording, evaluate in the loop on run 4 against
cvm, read the paired result; the checkpoint's recordings are the training runs only."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from typer.testing import CliRunner

from tests.walker_runs import walker_run_csv
from thor_sim.cli.main import app
from thor_sim.data.loaders import load_recordings
from thor_sim.data.provenance import recording_refs

runner = CliRunner()


def _write_runs(root: Path) -> None:
    """Four 60 s runs of four walkers pacing a 10 m x 6 m room: runs 1-3 in ``train/``,
    run 4 in ``eval/``."""
    for r in range(1, 5):
        folder = root / ("train" if r < 4 else "eval")
        folder.mkdir(parents=True, exist_ok=True)
        (folder / f"run_{r}.csv").write_text(walker_run_csv(r, actions=True), encoding="utf-8")


def test_train_on_runs_evaluate_on_a_held_out_run(tmp_path: Path) -> None:
    _write_runs(tmp_path)
    train_dir, eval_dir, ckpt = tmp_path / "train", tmp_path / "eval", tmp_path / "tf.pt"

    cv = runner.invoke(
        app,
        ["predictors", "cv", "--data", str(train_dir), "--split", "recordings"]
        + ["--folds", "3", "--models", "cvm", "--json"],
    )
    assert cv.exit_code == 0, cv.output
    assert sorted(json.loads(cv.stdout)["test_recordings"]) == [
        ["run_1.csv"],
        ["run_2.csv"],
        ["run_3.csv"],
    ]

    trained = runner.invoke(
        app,
        ["predictors", "train", "--model", "tf-agent-action", "--data", str(train_dir)]
        + ["--out", str(ckpt), "--epochs", "2", "--no-progress", "--json"],
    )
    assert trained.exit_code == 0, trained.output
    info = json.loads(runner.invoke(app, ["predictors", "info", str(ckpt), "--json"]).stdout)
    seen = {(r["name"], r["hash"]) for r in info["training_recordings"]}
    train_refs = {(r.name, r.hash) for r in recording_refs(load_recordings(train_dir))}
    eval_refs = {(r.name, r.hash) for r in recording_refs(load_recordings(eval_dir))}
    assert seen == train_refs and len(seen) == 3
    assert not {h for _, h in seen} & {h for _, h in eval_refs}  # run 4 is out of sample
    listed = runner.invoke(app, ["data", "recordings", str(train_dir), "--json"])
    assert {(r["name"], r["content_hash"]) for r in json.loads(listed.stdout)["recordings"]} == seen

    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"predictors: [cvm, {ckpt}]\n"
        "policies: [predictive-sampler]\n"
        "n_episodes: 4\n"
        "reference: cvm\n"
        "gif: false\n"
        "html: false\n"
        "env: {data: eval, time_limit: 12.0, min_route_length: 4.0}\n",
        encoding="utf-8",
    )
    out = tmp_path / "out"
    result = runner.invoke(app, ["evaluate", str(sweep), "--out", str(out), "--workers", "1"])
    assert result.exit_code == 0, result.output
    episodes = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines()]
    assert len(episodes) == 8 and {e["status"] for e in episodes} == {"ok"}
    assert [name for name, _ in eval_refs] == ["run_4.csv"]  # the only run replayed
    with open(out / "paired.csv", newline="", encoding="utf-8") as handle:
        rows = [r for r in csv.DictReader(handle) if r["metric"] == "collision"]
    assert len(rows) == 1
    (row,) = rows
    assert (row["predictor"], row["reference_predictor"]) == (str(ckpt), "cvm")
    assert int(row["n_pairs"]) == 4
    assert row["verdict"] in {"safer", "worse", "inconclusive", "no difference"}
