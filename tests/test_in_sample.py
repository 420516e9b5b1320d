"""In-sample evaluation: a predictor or policy evaluated on recordings it was trained on
is warned about at preflight and marked in summary.csv, paired.csv, the JSON output, the
console table, report.md and report.html; the env warns once; compared by content hash."""

from __future__ import annotations

import csv
import json
import logging
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from agents.experiments.report import write_report
from agents.experiments.sweep import parse_sweep, run_sweep
from agents.experiments.sweep.config import SweepError
from agents.experiments.sweep.provenance_check import (
    CellSample,
    cell_samples,
    pair_columns,
    policy_training,
    policy_training_recordings,
    warn_in_sample,
)
from agents.policy_files.files import PolicyFileError
from envs.in_sample import NOT_TRAINED, predictor_sample
from tests.walker_runs import walker_run_csv
from thor_sim.cli.main import app
from thor_sim.data.errors import DataError
from thor_sim.data.provenance import (
    IN_SAMPLE,
    NOT_APPLICABLE,
    OUT_OF_SAMPLE,
    UNKNOWN,
    RecordingRef,
    SampleCheck,
    check_sample,
    combine_samples,
)

runner = CliRunner()
A, B, C = (RecordingRef(n, h * 16) for n, h in (("a", "1"), ("b", "2"), ("c", "3")))


# ------------------------------------------------------------------ the pure set logic
def test_check_sample_compares_content_hashes_not_names() -> None:
    assert check_sample([C], [A, B]) == SampleCheck(OUT_OF_SAMPLE)
    assert check_sample([A, B, C], [B, A]) == SampleCheck(IN_SAMPLE, ("a", "b"))
    assert check_sample([A], None) == SampleCheck(UNKNOWN)
    copy = RecordingRef("copy_of_a", A.hash)  # renamed copy: same content
    check = check_sample([copy, C], [A])
    assert check == SampleCheck(IN_SAMPLE, ("copy_of_a",), (("copy_of_a", "a"),))
    assert check.describe() == "in-sample (copy_of_a (trained as a))"
    same_name = RecordingRef("a", "f" * 16)  # same name, other content: not in-sample
    assert check_sample([same_name], [A]).status == OUT_OF_SAMPLE
    many = [RecordingRef(f"r{i}", f"{i:016x}") for i in range(8)]
    assert check_sample(many, many).names(limit=3) == "r0, r1, r2, … (5 more)"


def test_combine_samples_in_sample_wins_then_unknown_then_out() -> None:
    na, out, unk = SampleCheck(NOT_APPLICABLE), SampleCheck(OUT_OF_SAMPLE), SampleCheck(UNKNOWN)
    ins = SampleCheck(IN_SAMPLE, ("b",))
    assert combine_samples(na, na).status == NOT_APPLICABLE
    assert combine_samples(na, out).status == OUT_OF_SAMPLE
    assert combine_samples(out, unk).status == UNKNOWN
    assert combine_samples(unk, ins, SampleCheck(IN_SAMPLE, ("a", "b"))) == SampleCheck(
        IN_SAMPLE, ("b", "a")
    )
    assert combine_samples() == SampleCheck(NOT_APPLICABLE)
    assert pair_columns(CellSample(predictor=ins), CellSample()) == {
        "sample": IN_SAMPLE,
        "in_sample_recordings": "b",
    }
    assert pair_columns(CellSample(), CellSample(policy=unk)) == {
        "sample": UNKNOWN,
        "in_sample_recordings": "",
    }


def test_policy_json_training_recordings(tmp_path: Path) -> None:
    former = Path(__file__).parent / "fixtures" / "former_policy" / "policy.json"
    meta = json.loads(former.read_text())
    assert "training_recordings" not in meta
    old = tmp_path / "old" / "policy.json"
    old.parent.mkdir()
    old.write_text(json.dumps(meta))
    assert policy_training_recordings(old) is None  # trained before: unknown
    assert policy_training(None) is NOT_TRAINED  # scripted: n/a
    new = tmp_path / "new" / "policy.json"
    new.parent.mkdir()
    new.write_text(json.dumps({**meta, "training_recordings": [A.to_dict()]}))
    assert policy_training(new) == (A,)
    bad = tmp_path / "bad" / "policy.json"
    bad.parent.mkdir()
    bad.write_text(json.dumps({**meta, "training_recordings": [{"name": "a"}]}))
    with pytest.raises(PolicyFileError, match=r"bad.policy\.json.*'training_recordings' entry 0"):
        policy_training(bad)
    bad.write_text("{not json")
    with pytest.raises(PolicyFileError, match=r"bad.policy\.json"):
        policy_training(bad)


class _Recording:
    def __init__(self, name: str) -> None:
        self.name = name


def test_cell_samples_per_side_and_the_warning_lines(monkeypatch, caplog) -> None:
    import agents.experiments.sweep.provenance_check as mod

    refs = {"a": A, "b": B, "c": C}
    monkeypatch.setattr(mod, "evaluation_refs", lambda recs: tuple(refs[r.name] for r in recs))

    class Learned:
        training_recordings = (A, B)

    class Old:
        training_recordings = None

    recs = {"": [_Recording("a"), _Recording("c")], "held": [_Recording("c")]}
    cells = [(p, q, v) for p in ("cvm", "tf", "old") for q in ("seeker", "ppo") for v in recs]
    samples = cell_samples(
        cells,
        recs,
        {"cvm": object(), "tf": Learned(), "old": Old()},
        {"seeker": NOT_TRAINED, "ppo": (C,)},
    )
    assert {c: s.columns()["sample"] for c, s in samples.items()} == {
        ("cvm", "seeker", ""): NOT_APPLICABLE,
        ("cvm", "seeker", "held"): NOT_APPLICABLE,
        ("cvm", "ppo", ""): IN_SAMPLE,  # the policy was trained on c
        ("cvm", "ppo", "held"): IN_SAMPLE,
        ("tf", "seeker", ""): IN_SAMPLE,  # the predictor on a
        ("tf", "seeker", "held"): OUT_OF_SAMPLE,
        ("tf", "ppo", ""): IN_SAMPLE,
        ("tf", "ppo", "held"): IN_SAMPLE,
        ("old", "seeker", ""): UNKNOWN,
        ("old", "seeker", "held"): UNKNOWN,
        ("old", "ppo", ""): IN_SAMPLE,
        ("old", "ppo", "held"): IN_SAMPLE,
    }
    assert samples[("tf", "ppo", "")].columns() == {
        "sample": IN_SAMPLE,
        "predictor_sample": IN_SAMPLE,
        "policy_sample": IN_SAMPLE,
        "in_sample_recordings": "a;c",
    }
    with caplog.at_level(logging.WARNING):
        lines = warn_in_sample(samples, allowed=False, source="s.yaml")
    assert len(lines) == 7
    assert lines[0] == (
        "s.yaml: cell cvm/ppo is in-sample: policy 'ppo' trained on evaluation recording(s) "
        "c (marked in-sample; `allow_in_sample: true` accepts it)"
    )
    assert "cell tf/ppo is in-sample: predictor 'tf' and policy 'ppo' trained on" in lines[3]
    notes = [r.getMessage() for r in caplog.records if "unknown" in r.getMessage()]
    assert notes == [  # once per model, not once per cell
        "s.yaml: predictor 'old': training recordings unknown (saved before thor-sim "
        "recorded them): its cells cannot be marked in- or out-of-sample"
    ]
    caplog.clear()
    with caplog.at_level(logging.WARNING):
        assert warn_in_sample(samples, allowed=True, source="s.yaml") == []
    assert all("is in-sample" not in r.getMessage() for r in caplog.records)


def test_allow_in_sample_must_be_a_boolean() -> None:
    base = {"predictors": ["cvm"], "policies": ["goal-seeker"], "n_episodes": 1}
    assert parse_sweep(base).allow_in_sample is False
    assert parse_sweep({**base, "allow_in_sample": True}).allow_in_sample is True
    with pytest.raises(SweepError, match=r"'allow_in_sample' must be true or false, got 'yes'"):
        parse_sweep({**base, "allow_in_sample": "yes"})


# ------------------------------------------------------------------ sweeps on a fixture
def _run_csv(r: int) -> str:
    """One 60 s run of four walkers pacing a 10 m x 6 m room (plain tracks)."""
    return walker_run_csv(r)


@pytest.fixture(scope="module")
def fixture(tmp_path_factory) -> dict[str, Path]:
    """``train/`` runs 1-2, ``all/`` runs 1-3, ``copy/`` run 1 renamed + run 3; ``tf.pt``
    trained on ``train/`` (1 epoch), ``old.pt`` the same without its recordings."""
    from predictors.checkpoint import load_predictor, save_predictor

    root = tmp_path_factory.mktemp("in_sample")
    for folder, runs in (("train", (1, 2)), ("all", (1, 2, 3))):
        (root / folder).mkdir()
        for r in runs:
            (root / folder / f"run_{r}.csv").write_text(_run_csv(r), encoding="utf-8")
    (root / "copy").mkdir()
    shutil.copy(root / "all" / "run_1.csv", root / "copy" / "renamed.csv")
    shutil.copy(root / "all" / "run_3.csv", root / "copy" / "run_3.csv")
    trained = runner.invoke(
        app,
        ["predictors", "train", "--model", "tf", "--data", str(root / "train")]
        + ["--out", str(root / "tf.pt"), "--epochs", "1", "--no-progress", "--json"],
    )
    assert trained.exit_code == 0, trained.output
    old = load_predictor(root / "tf.pt")
    old.training_recordings = None
    save_predictor(old, root / "old.pt")
    return {"root": root, "tf": root / "tf.pt", "old": root / "old.pt"}


def _sweep(fx: dict[str, Path], data: str, extra=None, preds=("cvm", "tf"), env=None):
    """A 2-episode goal-seeker sweep over ``preds`` (names or fixture keys) on ``data``."""
    doc = {
        "predictors": [str(fx.get(p, p)) for p in preds],
        "policies": ["goal-seeker"],
        "n_episodes": 2,
        "gif": False,
        "html": False,
        "env": {"data": str(fx["root"] / data), "time_limit": 6.0, "min_route_length": 4.0}
        | (env or {}),
        **(extra or {}),
    }
    return parse_sweep(doc, source="in_sample.yaml")


def _run(sweep, out: Path) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
    result = run_sweep(sweep, out, progress=False)
    write_report(result, full=False)
    with (out / "summary.csv").open(newline="") as fh:
        summary = list(csv.DictReader(fh))
    with (out / "paired.csv").open(newline="") as fh:
        paired = list(csv.DictReader(fh))
    return summary, paired


MARKS = ("predictor", "sample", "predictor_sample", "policy_sample", "in_sample_recordings")


def _marks(rows: list[dict[str, str]], fx: dict[str, Path]) -> list[tuple[str, ...]]:
    names = {str(fx["tf"]): "tf", str(fx["old"]): "old"}
    return [(names.get(r["predictor"], r["predictor"]), *(r[k] for k in MARKS[1:])) for r in rows]


def test_a_sweep_over_training_runs_warns_and_marks_in_sample(fixture, tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        summary, paired = _run(_sweep(fixture, "all"), tmp_path / "out")
    assert _marks(summary, fixture) == [
        ("cvm", "n/a", "n/a", "n/a", ""),
        ("tf", "in-sample", "in-sample", "n/a", "run_1.csv;run_2.csv"),
    ]
    assert {(r["predictor"], r["sample"], r["in_sample_recordings"]) for r in paired} == {
        (str(fixture["tf"]), "in-sample", "run_1.csv;run_2.csv")  # tf vs cvm: in-sample
    }
    warned = [r.getMessage() for r in caplog.records if "is in-sample" in r.getMessage()]
    assert warned == [
        f"in_sample.yaml: cell {fixture['tf']}/goal-seeker is in-sample: predictor "
        f"'{fixture['tf']}' trained on evaluation recording(s) run_1.csv, run_2.csv (marked "
        "in-sample; `allow_in_sample: true` accepts it)"
    ]


def test_a_held_out_run_is_out_of_sample(fixture, tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        sweep = _sweep(fixture, "all", env={"recording": "run_3.csv"})
        summary, paired = _run(sweep, tmp_path / "out")
    assert _marks(summary, fixture) == [
        ("cvm", "n/a", "n/a", "n/a", ""),
        ("tf", "out-of-sample", "out-of-sample", "n/a", ""),
    ]
    assert [(r["sample"], r["in_sample_recordings"]) for r in paired] == [
        ("out-of-sample", "")
    ] * len(paired)
    assert not [r for r in caplog.records if "is in-sample" in r.getMessage()]


def test_allow_in_sample_keeps_the_mark_without_the_warning(fixture, tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        summary, paired = _run(_sweep(fixture, "all", {"allow_in_sample": True}), tmp_path / "out")
    assert _marks(summary, fixture)[1] == (
        "tf",
        "in-sample",
        "in-sample",
        "n/a",
        "run_1.csv;run_2.csv",
    )
    assert {r["sample"] for r in paired} == {"in-sample"}
    assert not [r for r in caplog.records if "is in-sample" in r.getMessage()]


def test_old_checkpoint_unknown_cvm_not_applicable(fixture, tmp_path, caplog) -> None:
    with caplog.at_level(logging.WARNING):
        summary, paired = _run(_sweep(fixture, "all", preds=("cvm", "old")), tmp_path / "out")
    assert _marks(summary, fixture) == [
        ("cvm", "n/a", "n/a", "n/a", ""),
        ("old", "unknown", "unknown", "n/a", ""),  # a note, not the in-sample mark
    ]
    assert {r["sample"] for r in paired} == {"unknown"}
    notes = [
        r.getMessage() for r in caplog.records if "training recordings unknown" in r.getMessage()
    ]
    assert len(notes) == 1 and str(fixture["old"]) in notes[0]
    assert not [r for r in caplog.records if "is in-sample" in r.getMessage()]


def test_a_renamed_copy_of_a_training_run_is_in_sample(fixture, tmp_path) -> None:
    summary, _ = _run(_sweep(fixture, "copy"), tmp_path / "out")
    assert _marks(summary, fixture)[1] == ("tf", "in-sample", "in-sample", "n/a", "renamed.csv")


def test_the_env_warns_once_and_hashes_once(fixture, caplog, monkeypatch) -> None:
    import envs.in_sample as mod
    from envs.config import EnvConfig
    from envs.warehouse_nav import WarehouseNavEnv

    monkeypatch.setattr(mod, "_warned", set())  # earlier tests' envs may have warned
    hashed = []
    real = mod.recording_hash
    monkeypatch.setattr(mod, "recording_hash", lambda rec: hashed.append(rec.name) or real(rec))

    cfg = EnvConfig(predictor=str(fixture["tf"]), data=str(fixture["root"] / "all"))
    with caplog.at_level(logging.WARNING, logger="envs.in_sample"):
        envs = [WarehouseNavEnv(cfg) for _ in range(3)]
        for env in envs:
            env.reset(seed=0)
    warned = [r.getMessage() for r in caplog.records if "in-sample for it" in r.getMessage()]
    assert warned == [
        f"predictor '{envs[0].predictor.name}' was trained on 2 of the env's recordings "
        "(run_1.csv, run_2.csv): what is measured on them is in-sample for it"
    ]
    assert sorted(set(hashed)) == sorted(hashed)  # each at most once: 3 envs, 3 resets
    assert set(hashed) <= {"run_1.csv", "run_2.csv", "run_3.csv"}
    with mod.checked_by_caller(), caplog.at_level(logging.WARNING, logger="envs.in_sample"):
        monkeypatch.setattr(mod, "_warned", set())
        caplog.clear()
        WarehouseNavEnv(cfg)
    assert caplog.records == []  # a sweep's envs: its preflight warned per cell
    held = EnvConfig(
        predictor=str(fixture["tf"]), data=str(fixture["root"] / "all"), recording="run_3.csv"
    )
    env = WarehouseNavEnv(held)
    assert predictor_sample(env.predictor, env.sampler.candidates).status == OUT_OF_SAMPLE


def test_the_marks_in_the_console_report_md_json_and_html(fixture, tmp_path, capsys) -> None:
    from agents.experiments.report_html import write_html_report
    from thor_sim.cli.sweep_console import print_summary

    out = tmp_path / "out"
    result = run_sweep(_sweep(fixture, "all", {"html": True}), out, progress=False)
    write_report(result)
    tf = str(fixture["tf"])
    assert [(r["predictor"], r["sample"]) for r in result.as_dict()["summary"]] == [
        ("cvm", "n/a"),
        (tf, "in-sample"),
    ]
    report = (out / "report.md").read_text()
    assert f"| {tf} | goal-seeker [in-sample] | 2 |" in report
    assert "| cvm | goal-seeker | 2 |" in report
    assert f"| {tf}/goal-seeker [in-sample] | cvm/goal-seeker | collision | 2 |" in report
    assert "[in-sample]: the cell's predictor or policy was trained on recordings" in report
    print_summary(result, title="t", width=250)  # the wide table
    shown = capsys.readouterr().out
    assert "goal-seeker [in-sample]" in shown and shown.count("[in-sample]") == 2  # + legend
    assert "[in-sample]: the cell's predictor or policy was trained on" in shown
    print_summary(result, title="t", width=60)  # the list layout
    shown = " ".join(capsys.readouterr().out.split())
    assert f"{tf} / goal-seeker [in-sample]: 2 episodes" in shown
    assert "cvm / goal-seeker: 2 episodes" in shown
    page = write_html_report(out, traces=False)
    text = Path(page.path).read_text()
    assert '"sample":"in-sample","in_sample_recordings":"run_1.csv;run_2.csv"' in text
    assert 'id="in-sample-legend"' in text
    from tests.report_sweeps import browser_page, chromium_path

    if chromium_path() is None:  # the page's script: Debian's chromium (.ci/run installs it)
        return
    with browser_page() as (browser, errors):
        browser.goto(Path(page.path).resolve().as_uri())
        browser.wait_for_selector("#summary tr")
        rows = [browser.locator("#summary tr").nth(i).inner_text() for i in (1, 2)]
        assert rows[0].startswith("cvm/goal-seeker\t")
        assert rows[1].startswith(f"{tf}/goal-seeker [in-sample]\t")
        assert browser.locator("#in-sample-legend").is_visible()
        assert browser.locator("#summary tr.in-sample").count() == 1
        assert browser.locator("#paired tr.in-sample").count() >= 1
        assert errors == []


def test_policy_eval_marks_and_warns(fixture) -> None:
    data = str(fixture["root"] / "all")
    args = ["policy", "eval", "--policy", "goal-seeker", "--predictor", str(fixture["tf"])]
    args += ["--episodes", "1", "--env", f"data={data}", "--env", "time_limit=4.0"]
    args += ["--env", "min_route_length=4.0"]
    result = runner.invoke(app, [*args, "--json"])
    assert result.exit_code == 0, result.output
    report = json.loads(result.stdout)
    assert {k: report[k] for k in MARKS[1:]} == {
        "sample": "in-sample",
        "predictor_sample": "in-sample",
        "policy_sample": "n/a",
        "in_sample_recordings": "run_1.csv;run_2.csv",
    }
    held = runner.invoke(app, [*args, "--env", "recording=run_3.csv", "--json"])
    assert held.exit_code == 0, held.output
    assert json.loads(held.stdout)["sample"] == "out-of-sample"


def test_compare_forecasts_marks_a_policy_trained_on_the_evaluation_runs(fixture, tmp_path):
    from agents.experiments.forecast_compare import CompareConfig, _in_sample
    from agents.experiments.forecast_compare_report import in_sample_markdown
    from thor_sim.data.loaders import load_recordings
    from thor_sim.data.provenance import recording_refs

    run = tmp_path / "ppo" / "seed-0"
    run.mkdir(parents=True)
    refs = recording_refs(load_recordings(fixture["root"] / "all"))
    former = Path(__file__).parent / "fixtures" / "former_policy" / "policy.json"
    meta = json.loads(former.read_text())
    (run / "policy.json").write_text(
        json.dumps({**meta, "training_recordings": [refs[2].to_dict()]})
    )
    (run / "model.zip").write_bytes(b"")
    data = str(fixture["root"] / "all")
    config = CompareConfig(out=tmp_path, forecasts=("cvm",), seeds=(0,), eval_env={"data": data})
    cells = [("ppo[cvm]", 0, str(run), "cvm"), ("goal-seeker[cvm]", None, "goal-seeker", "cvm")]
    samples = _in_sample(config, cells)
    assert samples == {
        "ppo[cvm]": {
            "sample": "in-sample",
            "predictor_sample": "n/a",
            "policy_sample": "in-sample",
            "in_sample_recordings": "run_3.csv",
        },
        "goal-seeker[cvm]": {
            "sample": "n/a",
            "predictor_sample": "n/a",
            "policy_sample": "n/a",
            "in_sample_recordings": "",
        },
    }
    assert in_sample_markdown(samples).startswith(
        "\n## In-sample\n\n- ppo[cvm] [in-sample]: run_3.csv\n"
    )


def test_the_key_leaves_the_fingerprint_alone(fixture) -> None:
    from agents.experiments.sweep import check_sweep

    plain = check_sweep(_sweep(fixture, "all")).fingerprint
    assert check_sweep(_sweep(fixture, "all", {"allow_in_sample": True})).fingerprint == plain
    assert check_sweep(_sweep(fixture, "all", {"allow_in_sample": False})).fingerprint == plain


def test_evaluate_check_json_lists_the_marks(fixture, tmp_path) -> None:
    sweep = tmp_path / "sweep.yaml"
    sweep.write_text(
        f"predictors: [cvm, {fixture['tf']}]\npolicies: [goal-seeker]\nn_episodes: 1\n"
        f"gif: false\nenv: {{data: {fixture['root'] / 'all'}, min_route_length: 4.0}}\n"
    )
    result = runner.invoke(
        app, ["evaluate", str(sweep), "--out", str(tmp_path / "o")] + ["--check", "--json"]
    )
    assert result.exit_code == 0, result.output
    samples = json.loads(result.stdout)["samples"]
    assert samples[f"{fixture['tf']}/goal-seeker"]["sample"] == "in-sample"
    assert samples["cvm/goal-seeker"]["sample"] == "n/a"


def test_a_plugin_attribute_of_another_type_is_refused() -> None:
    class Odd:
        name = "odd"
        training_recordings = [{"name": "a", "hash": "1" * 16}]  # not RecordingRefs

    from envs.in_sample import training_refs

    with pytest.raises(DataError, match=r"predictor 'odd': 'training_recordings' must be None"):
        training_refs(Odd())
