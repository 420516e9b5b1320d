"""report.html: what the page embeds (tables, verdicts, episode table, discordant pairs,
traces), which episodes are traced and the caps, ``html: false``, ``thor-sim report`` and
the page written without traces when the configuration changed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import agents.experiments.report_html as report_html_mod
import agents.experiments.sweep.preflight as preflight_mod
from agents.experiments.episode_trace import unpack
from agents.experiments.report_html_data import choose_traces, discordant_pairs
from agents.experiments.sweep import SweepError, parse_sweep
from agents.experiments.sweep.rundir import RunDir
from tests.report_sweeps import SMALL_SWEEP, page_data, run_small_sweep
from thor_sim.cli.main import app

CVM, NONE = ("cvm", "predictive-mpc", ""), ("none", "predictive-mpc", "")


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("html") / "out"
    run_small_sweep(out)
    return out


def test_the_page_is_self_contained_and_embeds_every_episode(small: Path) -> None:
    text = (small / "report.html").read_text(encoding="utf-8")
    assert "<script src" not in text and "<link" not in text  # nothing to fetch
    assert "Plotly" in text
    data = page_data(small / "report.html")
    assert [c["label"] for c in data["cells"]] == ["none/predictive-mpc", "cvm/predictive-mpc"]
    assert [r["cell"] for r in data["summary"]] == ["none/predictive-mpc", "cvm/predictive-mpc"]
    assert data["note"] is None
    records = [json.loads(line) for line in (small / "episodes.jsonl").read_text().splitlines()]
    assert sorted(data["traces"]) == ["0:0", "0:1", "1:0", "1:1"]
    for rec in records:
        cell = 0 if rec["predictor"] == "none" else 1
        trace = data["traces"][f"{cell}:{rec['episode']}"]
        assert trace["identical"] is True
        assert trace["n"] == rec["metrics"]["episode_steps"] + 1
        assert (
            len(trace["contacts"])
            == rec["metrics"]["n_collisions_human"] + rec["metrics"]["n_collisions_static"]
        )
    # Every trace names the one layout copy of the page.
    assert len(data["layouts"]) == 1
    assert {t["layout"] for t in data["traces"].values()} == set(data["layouts"])


def test_the_page_has_the_paired_verdicts_and_the_discordant_pair(small: Path) -> None:
    data = page_data(small / "report.html")
    rows = [r for r in data["paired"] if r["metric"] == "collision"]
    assert len(rows) == 1
    row = rows[0]
    assert (row["cell"], row["reference"], row["n01"], row["n10"]) == (
        "cvm/predictive-mpc",
        "none/predictive-mpc",
        0,
        1,
    )
    assert "verdict" in row and row["verdict_text"]
    assert data["discordant"] == [
        {"cell": "cvm/predictive-mpc", "reference": "none/predictive-mpc", "episodes": [[0, 0]]}
    ]


def test_the_episode_table_has_outcomes_and_metrics(small: Path) -> None:
    data = page_data(small / "report.html")
    table = data["episodes"]
    assert table["cell"] == [0, 0, 1, 1] and table["episode"] == [0, 1, 0, 1]
    assert table["seed"] == [6, 7, 6, 7]
    assert table["outcome"][0] == "collision" and table["collision"][0] == 1
    assert table["outcome"][2] != "collision" and table["collision"][2] == 0


def test_an_embedded_trace_decodes_to_the_re_run(small: Path) -> None:
    from agents.experiments.episode_trace import trace_task
    from agents.experiments.sweep.rundir import load_run, task_of

    data = page_data(small / "report.html")
    run = load_run(small)
    trace = trace_task(task_of(run, run.record(CVM, 1)))
    enc = data["traces"]["1:1"]
    np.testing.assert_array_equal(
        unpack(enc["robot_xy"], 100.0), np.round(trace.robot[:, :2] * 100) / 100
    )
    assert enc["plan_off"] == trace.plan_offsets.tolist()


def _record(cell, episode: int, collision: bool | None, status: str = "ok") -> dict:
    pred, pol, var = cell
    metrics = None if collision is None else {"collision": collision, "success": not collision}
    rec = {"predictor": pred, "policy": pol, "episode": episode, "status": status}
    if metrics is not None:
        rec["metrics"] = metrics
    return rec | ({"variant": var} if var else {})


def test_discordant_pairs_and_the_trace_choice_with_its_cap() -> None:
    a, b, c = ("p", "x", ""), ("q", "x", ""), ("r", "x", "")
    hits = {a: [1, 0, 0, 1, 0], b: [0, 0, 1, 1, 0], c: [1, 1, 1, 1, None]}
    records = [
        _record(cell, i, None if v is None else bool(v))
        for cell, vs in hits.items()
        for i, v in enumerate(vs)
    ]
    records[-1]["status"] = "error"
    run = RunDir(out=Path("x"), records=tuple(records), components={}, sweep_source="s")
    disc = discordant_pairs(run, [(b, a), (c, a)])
    assert disc == [
        {"cell": "q/x", "reference": "p/x", "episodes": [[0, 0], [2, 1]]},
        {"cell": "r/x", "reference": "p/x", "episodes": [[1, 1], [2, 1]]},  # 4: c failed
    ]
    cells = [a, b, c]
    # Round-robin over the comparisons, both sides of each pair, each episode once.
    assert choose_traces(run, cells, disc, cap=5) == [(b, 0), (a, 0), (c, 1), (a, 1), (b, 2)]
    full = choose_traces(run, cells, disc, cap=100)
    assert full[:7] == [(b, 0), (a, 0), (c, 1), (a, 1), (b, 2), (a, 2), (c, 2)]
    assert len(full) == len(set(full)) == 14  # 15 records, one failed
    assert (c, 4) not in full


def test_html_false_writes_no_page_and_a_bad_value_is_refused(tmp_path: Path) -> None:
    run_small_sweep(tmp_path / "out", html=False, n_episodes=1)
    assert (tmp_path / "out" / "report.md").is_file()
    assert not (tmp_path / "out" / "report.html").exists()
    with pytest.raises(SweepError, match="s.yaml: 'html' must be true or false, got 'yes'"):
        parse_sweep({**SMALL_SWEEP, "html": "yes"}, source="s.yaml")


def test_thor_sim_report_rewrites_the_page(small: Path) -> None:
    (small / "report.html").unlink()
    result = CliRunner().invoke(app, ["report", str(small), "--json"])
    assert result.exit_code == 0, result.output
    out = json.loads(result.stdout)
    assert out["traces"] == 4 and out["note"] is None
    assert out["bytes"] == (small / "report.html").stat().st_size


def test_changed_code_gives_a_page_without_traces_saying_why(small: Path, monkeypatch) -> None:
    monkeypatch.setattr(preflight_mod, "source_sha256", lambda: "0" * 64)
    result = CliRunner().invoke(app, ["report", str(small), "--json"])
    assert result.exit_code == 0, result.output
    note = json.loads(result.stdout)["note"]
    assert (
        note.startswith("No episode traces: ")
        and "configuration changed since the sweep ran: code (" in note
    )
    data = page_data(small / "report.html")
    assert data["traces"] == {} and data["note"] == note
    assert len(data["summary"]) == 2 and data["discordant"][0]["episodes"] == [[0, 0]]


def test_the_byte_cap_leaves_traces_out_and_says_so(small: Path, monkeypatch) -> None:
    monkeypatch.setattr(report_html_mod, "MAX_TRACE_BYTES", 20_000)
    written = report_html_mod.write_html_report(small)
    assert 0 < written.n_traces < 4
    assert written.note == (
        f"{4 - written.n_traces} chosen episodes were left out: the embedded traces are "
        "capped at 0.02 MB"
    )


def test_a_directory_that_is_no_run_is_a_one_line_error(tmp_path: Path) -> None:
    result = CliRunner().invoke(app, ["report", str(tmp_path)])
    assert result.exit_code == 2
    assert "no episodes.jsonl; expected the --out directory of a sweep" in result.output


def test_a_run_without_its_summary_is_refused_naming_the_file(small: Path, tmp_path) -> None:
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(small, copy)
    (copy / "summary.csv").unlink()
    result = CliRunner().invoke(app, ["report", str(copy)])
    assert result.exit_code == 2
    assert f"{copy}: no summary.csv; the sweep has not written its report yet" in (
        result.output.replace("\n", "")
    )


def test_a_re_run_that_differs_from_its_record_is_flagged(small: Path, tmp_path) -> None:
    import shutil

    copy = tmp_path / "run"
    shutil.copytree(small, copy)
    lines = (copy / "episodes.jsonl").read_text().splitlines()
    records = [json.loads(line) for line in lines]
    records[0]["metrics"]["min_distance_to_human"] = 99.0
    (copy / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    written = report_html_mod.write_html_report(copy)
    assert written.note == (
        "1 re-simulated episode(s) gave metrics different from their records (marked in the "
        "viewer; see the log)"
    )
    traces = page_data(copy / "report.html")["traces"]
    assert [k for k, t in traces.items() if not t["identical"]] == ["0:0"]


def test_plugin_code_failing_on_the_re_run_leaves_that_episode_out(
    small: Path, monkeypatch
) -> None:
    real = report_html_mod.trace_task

    def flaky(task):  # user code (a plugin's) that exits on one re-run
        if task.predictor == "cvm" and task.episode == 1:
            raise SystemExit(3)
        return real(task)

    monkeypatch.setattr(report_html_mod, "trace_task", flaky)
    written = report_html_mod.write_html_report(small)
    assert written.n_traces == 3
    assert written.note == "1 chosen episode(s) could not be re-simulated (see the log)"
    assert sorted(page_data(small / "report.html")["traces"]) == ["0:0", "0:1", "1:0"]


def test_a_bug_while_re_simulating_is_not_hidden(small: Path, monkeypatch) -> None:
    from agents.experiments.sweep.rundir import cell_label

    def buggy(task):
        return cell_label(None)  # a TypeError raised inside thor-sim's own code

    monkeypatch.setattr(report_html_mod, "trace_task", buggy)
    with pytest.raises(TypeError):
        report_html_mod.write_html_report(small)
