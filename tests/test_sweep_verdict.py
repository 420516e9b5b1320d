"""Plain verdicts per comparison (issue 33): the rule on hand-built comparisons with
exact expected sentences, and the verdicts of a fake-episode sweep in report.md,
paired.csv and on the console (which fits the terminal and never cuts a number)."""

from __future__ import annotations

import csv
import json
import re

import pytest
import yaml
from typer.testing import CliRunner

import agents.experiments.sweep.backends as backends_mod
from agents.experiments.sweep import parse_sweep
from agents.experiments.sweep.paired import Comparison, paired_comparisons
from agents.experiments.sweep.verdict import (
    LABELS,
    comparison_name,
    decide,
    interval,
    p_text,
    verdicts,
)
from thor_sim.cli.main import app

MPC = ("cvm", "predictive-mpc", "")
NONE = ("none", "predictive-mpc", "")


def comp(
    metric="collision",
    *,
    cell=MPC,
    reference=NONE,
    n=100,
    excluded=0,
    diff=0.0,
    low=0.0,
    high=0.0,
    n01=None,
    n10=None,
    p=None,
    holm=None,
) -> Comparison:
    """A comparison as paired_comparisons returns it, with hand-chosen figures."""
    return Comparison(
        cell=cell,
        reference=reference,
        metric=metric,
        n_pairs=n,
        n_excluded=excluded,
        mean_cell=None if n == 0 else 0.5,
        mean_reference=None if n == 0 else 0.5,
        mean_difference=None if n == 0 else diff,
        ci_low=None if n == 0 else low,
        ci_high=None if n == 0 else high,
        n01=n01,
        n10=n10,
        p_value=p,
        p_holm=holm,
    )


BESIDE = [
    comp("success", diff=0.05, low=-0.02, high=0.12, n01=12, n10=7, p=0.36, holm=1.0),
    comp("min_distance_to_human", diff=0.08, low=0.01, high=0.15),
    comp("ade", diff=-0.3, low=-0.4, high=-0.2),  # not reported beside the verdict
]


def test_safer_with_success_and_min_distance_beside():
    v = decide(comp(diff=-0.28, low=-0.39, high=-0.17, n01=2, n10=30, p=3e-7, holm=2e-4), BESIDE)
    assert v.label == "safer"
    assert v.text == (
        "cvm vs none, predictive-mpc: safer — collision −0.28 [−0.39, −0.17], Holm p = 2e-4 "
        "(success +0.05 [−0.02, +0.12]; min distance +0.08 [+0.01, +0.15] m)"
    )


def test_worse_and_the_interval_that_does_not_exclude_zero():
    v = decide(comp(diff=0.10, low=0.04, high=0.16, n01=14, n10=4, p=0.003, holm=0.012))
    assert v.text == (
        "cvm vs none, predictive-mpc: worse — collision +0.10 [+0.04, +0.16], Holm p = 0.012"
    )
    # McNemar (Holm) below 0.05 while the percentile bootstrap interval reaches 0: the label
    # stays (the rule's test decides) and the sentence says the two methods disagree.
    v = decide(comp(diff=0.05, low=0.0, high=0.10, n01=9, n10=1, p=0.02, holm=0.04))
    assert (v.label, v.detail) == (
        "worse",
        "collision +0.05 [0.00, +0.10], Holm p = 0.04; its bootstrap interval does not "
        "exclude 0 (the two methods disagree at the margin)",
    )
    v = decide(comp(diff=-0.05, low=-0.10, high=0.001, n01=1, n10=9, p=0.02, holm=0.04))
    assert v.label == "safer" and v.note.startswith("its bootstrap interval does not exclude 0")


def test_nominally_safer_and_worse_not_after_holm():
    v = decide(comp(diff=-0.10, low=-0.20, high=-0.01, n01=3, n10=13, p=0.0213, holm=0.0852))
    assert v.text == (
        "cvm vs none, predictive-mpc: nominally safer, not after Holm — collision "
        "−0.10 [−0.20, −0.01], p = 0.021, Holm p = 0.085"
    )
    v = decide(comp(diff=0.10, low=0.01, high=0.20, n01=13, n10=3, p=0.0498, holm=0.0996))
    assert v.text == (
        "cvm vs none, predictive-mpc: nominally worse, not after Holm — collision "
        "+0.10 [+0.01, +0.20], p = 0.0498, Holm p = 0.1"
    )  # 0.0498 keeps a third digit: "0.05" would read as not below 0.05


def test_inconclusive_names_the_pairs_needed():
    # p01 = 0.09, p10 = 0.16: (1.95996·0.5 + 0.84162·√(0.25 − 0.0049))² / 0.0049 = 398.1
    # → 399 (paired.csv's pairs_needed); exact McNemar 2·P(Bin(25, ½) ≤ 9) = 0.2295.
    c = comp(
        cell=("tf-agent-action", "predictive-mpc", ""),
        reference=MPC,
        diff=-0.07,
        low=-0.15,
        high=0.01,
        n01=9,
        n10=16,
        p=0.2295229434967041,
        holm=1.0,
    )
    assert c.pairs_needed == 399
    assert decide(c).text == (
        "tf-agent-action vs cvm, predictive-mpc: inconclusive — collision −0.07 [−0.15, +0.01], "
        "p = 0.23; about 399 paired episodes would be needed for p < 0.05 at 80 % power "
        "(unadjusted α, at the observed discordant rates; 100 here)"
    )


def test_no_discordant_pairs_balanced_pairs_and_too_few_pairs_cannot_be_estimated():
    none_discordant = comp(n01=0, n10=0, p=1.0, holm=1.0)
    assert none_discordant.pairs_needed is None
    assert decide(none_discordant).text == (
        "cvm vs none, predictive-mpc: inconclusive — collision 0.00 [0.00, 0.00], p = 1; no "
        "discordant pairs (in every pair both collided or neither did), so the pairs needed "
        "cannot be estimated"
    )
    balanced = comp(n=50, low=-0.08, high=0.08, n01=3, n10=3, p=1.0, holm=1.0)
    assert decide(balanced).detail == (
        "collision 0.00 [−0.08, +0.08], p = 1; the discordant pairs are balanced (3 and 3), "
        "so the pairs needed cannot be estimated"
    )
    # 4 of 4 pairs discordant one way: exact p = 0.125, the normal approximation says 4.
    few = comp(n=4, diff=1.0, low=1.0, high=1.0, n01=4, n10=0, p=0.125, holm=0.125)
    assert few.pairs_needed == 4
    assert decide(few).detail == (
        "collision +1.00 [+1.00, +1.00], p = 0.12; the pairs needed cannot be estimated: 4 "
        "discordant pairs are too few for the normal approximation behind it"
    )


def test_failed_episodes_no_pairs_and_refusals():
    v = decide(
        comp(n=95, excluded=5, diff=-0.2, low=-0.3, high=-0.1, n01=1, n10=20, p=2e-5, holm=1e-4)
    )
    assert v.detail == (
        "collision −0.20 [−0.30, −0.10], Holm p = 1e-4; 95 pairs, 5 left out (a failed episode)"
    )
    empty = decide(comp(n=0, excluded=10))
    assert empty.text == (
        "cvm vs none, predictive-mpc: no verdict — no pair of finished episodes (10 left out)"
    )
    assert {v.label, empty.label} <= set(LABELS)
    with pytest.raises(ValueError, match="decided by 'collision', got 'success'"):
        decide(BESIDE[0])
    with pytest.raises(ValueError, match="Holm adjustment"):
        decide(comp(diff=-0.1, low=-0.2, high=0.0, n01=1, n10=5, p=0.2))


def test_names_numbers_and_p_values():
    assert comparison_name(("cvm", "mpc", "reactive"), ("cvm", "mpc", "replay")) == (
        "reactive vs replay, cvm/mpc"
    )
    assert comparison_name(("cvm", "a", ""), ("none", "b", "")) == "cvm/a vs none/b"
    assert comparison_name(("cvm", "a", "fast"), ("none", "a", "replay")) == (
        "cvm/fast vs none/replay, a"
    )
    assert interval(-0.004, -0.011, 0.003) == "0.00 [−0.01, 0.00]"  # never "−0.00"
    assert interval(0.08, 0.01, 0.15, " m") == "+0.08 [+0.01, +0.15] m"
    got = [p_text("p", p) for p in (1.0, 0.14, 0.0498, 0.0501, 0.001, 9.54e-5, 2e-4, 0.0)]
    assert got == [
        "p = 1",
        "p = 0.14",
        "p = 0.0498",
        "p = 0.05",
        "p = 0.001",
        "p = 9.5e-5",
        "p = 2e-4",
        "p < 1e-300",
    ]


def test_verdicts_from_records_use_holm_over_the_sweep():
    """Hand-built records through paired_comparisons: 10 episodes; cvm never collides where
    none always does (n10 = 10, p = 2·½¹⁰); oracle collides with none (no discordant pair).
    Holm over 4 tests (collision and success of each): 4 · 0.001953 = 0.0078."""
    cfg = parse_sweep(
        {"predictors": ["none", "cvm", "oracle"], "policies": ["goal-seeker"], "n_episodes": 10}
    )
    records = []
    for i in range(10):
        for pred, hit in (("none", True), ("cvm", False), ("oracle", True)):
            records.append(
                {
                    "predictor": pred,
                    "policy": "goal-seeker",
                    "episode": i,
                    "status": "ok",
                    "metrics": {"collision": hit, "success": not hit},
                }
            )
    out = paired_comparisons(cfg, records, metrics=("collision", "success"))
    assert [c.p_holm for c in out] == pytest.approx([0.0078125, 0.0078125, 1.0, 1.0])
    assert [v.text for v in verdicts(out)] == [
        "cvm vs none, goal-seeker: safer — collision −1.00 [−1.00, −1.00], Holm p = 0.0078 "
        "(success +1.00 [+1.00, +1.00])",
        "oracle vs none, goal-seeker: inconclusive — collision 0.00 [0.00, 0.00], p = 1 "
        "(success 0.00 [0.00, 0.00]); no discordant pairs (in every pair both collided or "
        "neither did), so the pairs needed cannot be estimated",
    ]


# ----------------------------------------------------------- through a fake-episode sweep
N = 10
SAFER = (
    "cvm vs none, goal-seeker: safer — collision −1.00 [−1.00, −1.00], Holm p = 0.0078 "
    "(success +1.00 [+1.00, +1.00]; min distance +1.00 [+1.00, +1.00] m)"
)
INCONCLUSIVE = (
    "oracle vs none, goal-seeker: inconclusive — collision 0.00 [0.00, 0.00], p = 1 "
    "(success 0.00 [0.00, 0.00]; min distance 0.00 [0.00, 0.00] m); no discordant pairs (in "
    "every pair both collided or neither did), so the pairs needed cannot be estimated"
)


def fake_episode(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
    """``none`` and ``oracle``: a collision in every episode; ``cvm``: never."""
    hit = env_config.predictor != "cvm"
    return {"collision": hit, "success": not hit, "min_distance_to_human": 0.0 if hit else 1.0}


@pytest.fixture
def sweep_file(tmp_path, monkeypatch):
    monkeypatch.setattr(backends_mod, "run_episode", fake_episode)
    path = tmp_path / "sweep.yaml"
    path.write_text(
        yaml.safe_dump(
            {
                "predictors": ["none", "cvm", "oracle"],
                "policies": ["goal-seeker"],
                "n_episodes": N,
                "env": {"time_limit": 8.0},
                "gif": False,
            }
        )
    )
    return path


def _intervals_whole(text: str) -> None:
    """Every ``[`` opens a whole interval on its line: ``[low, high]`` of two complete
    numbers; no ellipsis anywhere."""
    assert "…" not in text
    number = r"[−+-]?\d+\.\d\d"
    for line in text.splitlines():
        opened = [m.start() for m in re.finditer(r"\[", line)]
        for start in opened:
            if re.match(r"\[(m|95% CI)\]", line[start:]):
                continue  # a unit, the title
            assert re.match(rf"\[{number}, {number}\]", line[start:]), f"cut: {line!r}"


def test_sweep_verdicts_in_report_csv_and_console(tmp_path, sweep_file):
    out = tmp_path / "out"
    run = CliRunner(env={"COLUMNS": "250"}).invoke(
        app, ["evaluate", str(sweep_file), "--out", str(out)]
    )
    assert run.exit_code == 0, run.output
    report = (out / "report.md").read_text(encoding="utf-8")
    assert (
        "- cvm vs none, goal-seeker: **safer** — collision −1.00 [−1.00, −1.00], Holm p = "
        "0.0078 (success +1.00 [+1.00, +1.00]; min distance +1.00 [+1.00, +1.00] m)"
    ) in report
    assert "- oracle vs none, goal-seeker: **inconclusive** — collision 0.00" in report
    assert "**nominally safer / worse, not after Holm**" in report  # the rule is stated
    with (out / "paired.csv").open(encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0])[-2:] == ["verdict", "verdict_text"]
    by_pair = {(r["predictor"], r["metric"]): (r["verdict"], r["verdict_text"]) for r in rows}
    assert by_pair[("cvm", "collision")] == ("safer", SAFER)
    assert by_pair[("cvm", "ade")] == ("safer", SAFER)  # every row of the pair
    assert by_pair[("oracle", "collision")] == ("inconclusive", INCONCLUSIVE)
    # The console at 250 columns: the wide table, both verdicts on one line each, the files.
    lines = run.stdout.splitlines()
    assert any(ln.startswith("│ none ") and "1.00 [0.72, 1.00]" in ln for ln in lines)
    assert f"  {SAFER}" in lines and f"  {INCONCLUSIVE}" in lines
    assert lines[-1] == f"open the report: {out / 'report.md'}"
    assert lines[-2].startswith(f"wrote {out}/: episodes.jsonl, summary.csv, paired.csv, ")
    _intervals_whole(run.stdout)
    again = CliRunner().invoke(app, ["evaluate", str(sweep_file), "--out", str(out), "--json"])
    found = json.loads(again.stdout)["verdicts"]
    assert [(v["predictor"], v["verdict"], v["verdict_text"]) for v in found] == [
        ("cvm", "safer", SAFER),
        ("oracle", "inconclusive", INCONCLUSIVE),
    ]


@pytest.mark.parametrize(("columns", "layout"), [(250, "wide"), (100, "compact"), (60, "list")])
def test_console_fits_the_terminal_and_never_cuts_a_number(tmp_path, sweep_file, columns, layout):
    """Before: rich squeezed no-wrap columns into the width with an ellipsis (``0.57 [0.39,
    0.…``, ``n`` as ``1…``), fixed at 160 columns off a terminal whatever COLUMNS said."""
    out = tmp_path / "out"
    run = CliRunner(env={"COLUMNS": str(columns)}).invoke(
        app, ["evaluate", str(sweep_file), "--out", str(out), "--no-report"]
    )
    assert run.exit_code == 0, run.output
    text = run.stdout
    _intervals_whole(text)
    lines = text.splitlines()
    assert [ln for ln in lines if len(ln) > columns and str(out) not in ln] == []
    table = text[: text.index("Verdicts")]
    intervals = re.findall(r"\d\.\d\d \[\d\.\d\d, \d\.\d\d\]", table)
    stacked = re.findall(r"\[\d\.\d\d, \d\.\d\d\]", table)
    if layout == "wide":  # 3 cells x 6 metrics, each "mean [low, high]" on one line
        assert len(intervals) == 3 * 3  # avoidable, personal intrusion and ADE undefined: "–"
        assert any("personal intr." in ln and "ADE [m]" in ln for ln in lines)
    elif layout == "compact":  # collision, success, min distance; interval under its mean
        assert intervals == [] and len(stacked) == 3 * 3
        assert "(avoidable, personal intr., ADE [m]: not shown at this width" in text
        assert any(ln.startswith("│ cvm / goal-seeker") and "│ 10 " in ln for ln in lines)
    else:  # one block of lines per cell
        assert "cvm / goal-seeker: 10 episodes, 0 failed" in lines
        assert "  collision rate  0.00 [0.00, 0.28]" in lines  # Wilson, 0 of 10
        assert "┃" not in text
    assert "min dist [m]" in text  # a label's [m] is not taken for rich markup
    verdicts_at = lines.index(next(ln for ln in lines if ln.startswith("Verdicts")))
    body = " ".join(ln.strip() for ln in lines[verdicts_at:] if ln.startswith("  "))
    assert SAFER in body and INCONCLUSIVE in body  # wrapped between words only
    assert " ".join(ln.strip() for ln in lines[-2:]).endswith(
        "no report.md (--no-report); the figures are in summary.csv and paired.csv"
    )


# ------------------------------------------------------------ layouts without a sweep
def _result(names, metrics=("collision", "success", "min_distance_to_human"), variant=None):
    """A finished sweep's summary as print_summary reads it (synthetic rows)."""
    from types import SimpleNamespace

    agg = {"mean": 0.57, "ci_low": 0.39, "ci_high": 0.74, "n": 100}
    rows = []
    for pred in names:
        row = {
            "predictor": pred,
            "policy": "predictive-mpc",
            "n_episodes": 100,
            "n_errors": 0,
            "metrics": {m: agg for m in metrics},
        }
        if variant:
            row["variant"] = variant
        rows.append(row)
    return SimpleNamespace(summary=rows, files={}, out="out")


@pytest.mark.parametrize(
    ("width", "layout"), [(250, "wide"), (190, "stacked"), (100, "compact"), (60, "list")]
)
def test_long_plugin_names_and_variants_never_cut_a_number(capsys, width, layout):
    from thor_sim.cli.sweep_console import choose_layout, print_summary

    names = ["cvm", "lab_predictor:DampedVelocityWithAVeryLongName"]
    result = _result(
        names, metrics=("collision", "success", "min_distance_to_human", "ade"), variant="reactive"
    )
    assert choose_layout(result, "t", width) == layout
    print_summary(result, title="t", width=width)
    text = capsys.readouterr().out
    _intervals_whole(text)
    assert max(len(line) for line in text.splitlines()) <= width
    whole = text.count("0.57 [0.39, 0.74]")
    stacked = text.count("[0.39, 0.74]")
    shown = 3 if layout == "compact" else 4  # compact: collision, success, min distance
    assert stacked == 2 * shown and whole == (2 * shown if layout in ("wide", "list") else 0)
    if layout == "compact":  # the long name wraps inside its column; numbers stay whole
        assert "lab_predictor:DampedVelocityWithAVeryLongName" not in text
        assert "reactive" in text


def test_verdict_lines_wrap_between_words_only():
    from thor_sim.cli.sweep_console import wrap_keeping_intervals

    lines = wrap_keeping_intervals(SAFER, 40)
    assert all(len(line) <= 40 or "[" in line for line in lines)
    assert "collision −1.00 [−1.00, −1.00]," in [ln.strip() for ln in lines]  # one word
    assert " ".join(line.strip() for line in lines) == SAFER
    assert any("Holm p = 0.0078" in line for line in lines)
