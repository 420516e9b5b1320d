"""Paired comparisons of sweep cells, by-action results and the variants axis (exact values on
hand-built record sets; the statistics themselves: test_paired_stats.py)."""

from __future__ import annotations

import warnings

import pytest

from agents.experiments.sweep import SweepError, parse_sweep
from agents.experiments.sweep.by_action import by_action, cell_by_label
from agents.experiments.sweep.paired import compare, paired_comparisons
from agents.experiments.sweep.preflight import SweepIdentity
from agents.experiments.sweep.summary import summarise_records
from envs.config import EnvConfig

BASE = {"predictors": ["none", "oracle"], "policies": ["goal-seeker"], "n_episodes": 6}


def rec(pred, episode, status="ok", variant=None, policy="goal-seeker", **metrics):
    r = {"predictor": pred, "policy": policy, "episode": episode, "status": status}
    if variant:
        r["variant"] = variant
    if status == "ok":
        r["metrics"] = metrics
    return r


def test_six_paired_episodes_known_outcomes():
    # reference collides in 0, 1, 2, 3; cell in 0 and 4 -> n01 = 1 (ep 4), n10 = 3 (1, 2, 3)
    ref_col = [True, True, True, True, False, False]
    cell_col = [True, False, False, False, True, False]
    ref_records = {i: rec("none", i, collision=c, time_to_goal=None) for i, c in enumerate(ref_col)}
    cell_records = {i: rec("oracle", i, collision=c) for i, c in enumerate(cell_col)}
    c = compare(
        cell_records,
        ref_records,
        cell=("oracle", "g", ""),
        reference=("none", "g", ""),
        metric="collision",
        n_episodes=6,
        sweep_seed=0,
    )
    assert (c.n_pairs, c.n_excluded, c.n01, c.n10) == (6, 0, 1, 3)
    assert c.mean_difference == pytest.approx(-2 / 6)
    assert c.mean_cell == pytest.approx(2 / 6) and c.mean_reference == pytest.approx(4 / 6)
    assert c.p_value == pytest.approx(0.625)
    # (1.95996·√(2/3) + 0.84162·√(2/3 − 1/9))² / (1/9) = 44.66 → 45 pairs
    assert c.pairs_needed == 45 and c.row()["pairs_needed"] == 45
    assert -1.0 <= c.ci_low <= c.mean_difference <= c.ci_high <= 0.5
    again = compare(
        cell_records,
        ref_records,
        cell=("oracle", "g", ""),
        reference=("none", "g", ""),
        metric="collision",
        n_episodes=6,
        sweep_seed=0,
    )
    assert (again.ci_low, again.ci_high) == (c.ci_low, c.ci_high)  # seeded


def test_identical_cells_give_zero_and_p_one_without_warnings():
    records = {
        i: rec("none", i, collision=bool(i % 2), min_distance_to_human=0.1 * i) for i in range(6)
    }
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for metric in ("collision", "min_distance_to_human"):
            c = compare(
                records,
                records,
                cell=("a", "g", ""),
                reference=("b", "g", ""),
                metric=metric,
                n_episodes=6,
                sweep_seed=0,
            )
            assert (c.mean_difference, c.ci_low, c.ci_high) == (0.0, 0.0, 0.0)
            if metric == "collision":
                assert (c.n01, c.n10, c.p_value) == (0, 0, 1.0)
                assert c.pairs_needed is None and c.row()["pairs_needed"] == ""
            else:
                assert c.p_value is None and c.pairs_needed is None


def test_excluded_pairs_and_undefined_metrics():
    ref = {
        0: rec("none", 0, time_to_goal=10.0),
        1: rec("none", 1, time_to_goal=None),
        2: rec("none", 2, status="error"),
        3: rec("none", 3, time_to_goal=12.0),
    }
    cell = {
        0: rec("oracle", 0, time_to_goal=8.0),
        1: rec("oracle", 1, time_to_goal=7.0),
        2: rec("oracle", 2, time_to_goal=7.0),
        3: rec("oracle", 3, time_to_goal=11.0),
    }
    c = compare(
        cell,
        ref,
        cell=("oracle", "g", ""),
        reference=("none", "g", ""),
        metric="time_to_goal",
        n_episodes=5,
        sweep_seed=1,
    )
    assert (c.n_pairs, c.n_excluded) == (2, 3)  # episode 4 missing on both sides
    assert c.mean_difference == pytest.approx(-1.5)
    assert (c.ci_low, c.ci_high) == (-2.0, -1.0)  # 2 pairs: resample means in {-2, -1.5, -1}
    empty = compare(
        {},
        {},
        cell=("oracle", "g", ""),
        reference=("none", "g", ""),
        metric="collision",
        n_episodes=3,
        sweep_seed=1,
    )
    assert (empty.n_pairs, empty.mean_difference, empty.p_value) == (0, None, None)
    assert empty.row()["mean_difference"] == ""


def test_paired_comparisons_default_and_named_reference_with_holm():
    cfg = parse_sweep({**BASE, "predictors": ["none", "cvm", "oracle"]})
    records = []
    for i in range(6):
        records.append(rec("none", i, collision=i < 4))
        records.append(rec("cvm", i, collision=i < 3))
        records.append(rec("oracle", i, collision=False))
    out = paired_comparisons(cfg, records, metrics=("collision",))
    assert [(c.cell[0], c.reference[0]) for c in out] == [("cvm", "none"), ("oracle", "none")]
    assert [(c.n01, c.n10) for c in out] == [(0, 1), (0, 4)]
    assert [c.p_value for c in out] == pytest.approx([1.0, 0.125])
    assert [c.p_holm for c in out] == pytest.approx([1.0, 0.25])
    cfg = parse_sweep({**BASE, "predictors": ["none", "cvm", "oracle"], "reference": "oracle"})
    out = paired_comparisons(cfg, records, metrics=("collision",))
    assert [(c.cell[0], c.n01, c.n10) for c in out] == [("none", 4, 0), ("cvm", 3, 0)]


def test_reference_parsing_and_errors():
    cfg = parse_sweep({**BASE, "reference": "oracle/goal-seeker"})
    assert cfg.reference_of(("none", "goal-seeker", "")) == ("oracle", "goal-seeker", "")
    cfg = parse_sweep(
        {
            **BASE,
            "variants": {"replay": {}, "fast": {"max_speed": 1.5}},
            "reference": "none/goal-seeker/replay",
        }
    )
    assert cfg.reference_of(("oracle", "goal-seeker", "fast")) == ("none", "goal-seeker", "replay")
    cfg = parse_sweep({**BASE, "reference": {"predictor": "oracle"}})
    assert cfg.reference_of(("none", "goal-seeker", "")) == ("oracle", "goal-seeker", "")
    for bad, msg in [
        ("cvm", "names no cell"),
        ({"predictor": "none", "police": "x"}, "a reference mapping takes"),
        ({}, "a reference mapping takes"),
        ([], "empty list"),
        (["oracle", {"predictor": "oracle"}], "the same reference twice"),
        (["oracle", "cvm"], "names no cell"),
        (3, "'reference' must be"),
        ({"predictor": "none", "variant": "x"}, "reference variant 'x' is not in 'variants'"),
    ]:
        with pytest.raises(SweepError, match=msg):
            parse_sweep({**BASE, "reference": bad})


def test_list_of_references_and_variant_only_reference():
    """``reference: [none, {variant: replay}]``: every cell against the none predictor of
    its policy and variant, and against its own predictor and policy under replay."""
    cfg = parse_sweep(
        {
            **BASE,
            "predictors": ["none", "cvm"],
            "variants": {"replay": {}, "reactive": {"human_model": "reactive"}},
            "reference": ["none", {"variant": "replay"}],
        }
    )
    assert cfg.references_of(("cvm", "goal-seeker", "reactive")) == [
        ("none", "goal-seeker", "reactive"),
        ("cvm", "goal-seeker", "replay"),
    ]
    assert cfg.references_of(("none", "goal-seeker", "replay")) == []  # never itself
    assert cfg.references_of(("none", "goal-seeker", "reactive")) == [
        ("none", "goal-seeker", "replay")
    ]
    records = []
    for var, hits in (("replay", (4, 3)), ("reactive", (2, 1))):
        for i in range(6):
            records.append(rec("none", i, variant=var, collision=i < hits[0]))
            records.append(rec("cvm", i, variant=var, collision=i < hits[1]))
    out = paired_comparisons(cfg, records, metrics=("collision",))
    got = [(c.cell, c.reference[::2], c.n01, c.n10) for c in out]
    assert got == [  # sweep order: predictor, policy, variant
        (("none", "goal-seeker", "reactive"), ("none", "replay"), 0, 2),
        (("cvm", "goal-seeker", "replay"), ("none", "replay"), 0, 1),
        (("cvm", "goal-seeker", "reactive"), ("none", "reactive"), 0, 1),
        (("cvm", "goal-seeker", "reactive"), ("cvm", "replay"), 0, 2),
    ]
    assert [c.p_value for c in out] == pytest.approx([0.5, 1.0, 1.0, 0.5])
    assert [c.p_holm for c in out] == pytest.approx([1.0, 1.0, 1.0, 1.0])


def test_variants_axis_tasks_and_validation():
    cfg = parse_sweep(
        {
            **BASE,
            "n_episodes": 2,
            "env": {"time_limit": 8.0},
            "variants": {"replay": {}, "fast": {"max_speed": 1.5}},
        }
    )
    tasks = cfg.tasks()
    assert cfg.n_tasks == len(tasks) == 8
    assert [t.key for t in tasks[:4]] == [
        ("none", "goal-seeker", 0, "replay"),
        ("none", "goal-seeker", 1, "replay"),
        ("none", "goal-seeker", 0, "fast"),
        ("none", "goal-seeker", 1, "fast"),
    ]
    assert tasks[2].env == EnvConfig(time_limit=8.0, max_speed=1.5, predictor="none")
    assert tasks[0].env == EnvConfig(time_limit=8.0, predictor="none")
    assert cfg.order(("none", "goal-seeker", 1, "fast")) == (0, 0, 1, 1)
    assert cfg.order(("none", "goal-seeker", 1)) is None  # not a cell of this sweep
    plain = parse_sweep(BASE)
    assert plain.tasks()[0].key == ("none", "goal-seeker", 0)
    assert plain.order(("none", "goal-seeker", 1, "fast")) is None
    for bad, msg in [
        ({"x": {"predictor": "cvm"}}, r"variants.x must not set \['predictor'\]"),
        ({"x": {"layout": "l.yaml"}}, "data and layout are shared"),
        ({"a/b": {}}, "variant name 'a/b'"),
        ({"x": [1]}, "variants.x must be a mapping"),
        ([1], "'variants' must be a mapping"),
    ]:
        with pytest.raises(SweepError, match=msg):
            parse_sweep({**BASE, "variants": bad})


def test_variant_fingerprints():
    shared = {"code": "c", "env": "e0", "data": "d", "layout": "l"}
    ident = SweepIdentity(shared, {"none": "p"}, {"goal-seeker": "q"}, {}, 5)
    plain = ident.fingerprint(("none", "goal-seeker", 2))
    assert plain["env"] == "e0" and plain["seed"] == 7
    withv = SweepIdentity(shared, {"none": "p"}, {"goal-seeker": "q"}, {}, 5, {"fast": "e1"})
    assert withv.fingerprint(("none", "goal-seeker", 2)) == plain
    fast = withv.fingerprint(("none", "goal-seeker", 2, "fast"))
    assert fast["env"] == "e1" and fast["id"] != plain["id"]
    assert ident.sweep_digest != withv.sweep_digest
    no_variants = SweepIdentity(shared, {"none": "p"}, {"goal-seeker": "q"}, {}, 5, {})
    assert no_variants.sweep_digest == ident.sweep_digest


def test_variant_summary_rows_and_paired_across_variants():
    cfg = parse_sweep(
        {
            **BASE,
            "predictors": ["none"],
            "n_episodes": 2,
            "variants": {"replay": {}, "fast": {"max_speed": 1.5}},
            "reference": "none/goal-seeker/replay",
        }
    )
    records = [
        rec("none", i, variant=v, collision=(v == "fast"))
        for v in ("replay", "fast")
        for i in range(2)
    ]
    rows = summarise_records(cfg, records)
    assert [(r["variant"], r["metrics"]["collision"]["mean"]) for r in rows] == [
        ("replay", 0.0),
        ("fast", 1.0),
    ]
    (c,) = paired_comparisons(cfg, records, metrics=("collision",))
    assert (c.cell, c.reference, c.n01, c.n10) == (
        ("none", "goal-seeker", "fast"),
        ("none", "goal-seeker", "replay"),
        2,
        0,
    )
    assert "variant" not in summarise_records(parse_sweep(BASE), [])[0]


def test_by_action_is_weighted_by_forecasts():
    eps = [
        {
            "prediction_by_action": {"Walk": {"ade": 1.0, "fde": 2.0, "n": 1}},
            "min_distance_by_action": {"Walk": 0.5},
            "collisions_by_action": {"Walk": 1},
            "near_misses_by_action": {},
            "prediction_by_agent_class": {},
            "min_distance_by_agent_class": {"Carrier-Box": 0.5},
        },
        {
            "prediction_by_action": {
                "Walk": {"ade": 0.2, "fde": 0.5, "n": 3},
                "WalkBox": {"ade": 0.4, "fde": 0.8, "n": 2},
            },
            "min_distance_by_action": {"Walk": 0.1, "WalkBox": 0.3},
            "collisions_by_action": {},
            "near_misses_by_action": {"Walk": 2, "unlabelled": 1},
        },
    ]
    rows = {(r["group"], r["label"]): r for r in cell_by_label(eps)}
    walk = rows[("action", "Walk")]
    assert walk["n_forecasts"] == 4
    assert walk["ade"] == pytest.approx((1.0 * 1 + 0.2 * 3) / 4)  # 0.4, not (1.0+0.2)/2
    assert walk["fde"] == pytest.approx((2.0 + 1.5) / 4)
    assert (walk["n_collisions"], walk["n_near_misses"], walk["n_episodes"]) == (1, 2, 2)
    assert walk["min_distance"] == 0.1 and walk["mean_min_distance"] == pytest.approx(0.3)
    assert rows[("action", "unlabelled")]["n_near_misses"] == 1
    assert rows[("action", "WalkBox")]["ade"] == pytest.approx(0.4)
    klass = rows[("agent_class", "Carrier-Box")]
    assert (klass["n_forecasts"], klass["ade"], klass["n_collisions"]) == (0, None, None)
    cfg = parse_sweep({**BASE, "predictors": ["none"]})
    full = by_action(cfg, [rec("none", 0, **eps[0]), rec("none", 1, status="error")])
    assert {r["label"] for r in full} == {"Walk", "Carrier-Box"}


def test_report_writes_paired_by_action_and_n_columns(tmp_path, monkeypatch):
    import csv

    import agents.experiments.sweep.backends as backends_mod
    from agents.experiments.report import write_report
    from agents.experiments.sweep import run_sweep

    def fake(env_config, policy_spec, seed, episode_options=None, *, policy_params=None):
        success = seed % 3 != 0
        return {
            "collision": env_config.predictor == "none" and seed % 2 == 0,
            "success": success,
            "time_to_goal": 5.0 if success else None,
            "prediction_by_action": {"Walk": {"ade": 0.5, "fde": 1.0, "n": 2}},
        }

    monkeypatch.setattr(backends_mod, "run_episode", fake)
    cfg = parse_sweep({**BASE, "env": {"time_limit": 8.0}, "gif": False})
    result = run_sweep(cfg, tmp_path, progress=False)
    write_report(result, full=False)
    with (tmp_path / "summary.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert "variant" not in rows[0]
    assert rows[0]["time_to_goal_n"] == "4" and rows[0]["collision_n"] == "6"  # seeds 0..5
    with (tmp_path / "paired.csv").open() as fh:
        paired = {r["metric"]: r for r in csv.DictReader(fh)}
    col = paired["collision"]
    assert (col["predictor"], col["reference_predictor"], col["n01"], col["n10"]) == (
        "oracle",
        "none",
        "0",
        "3",
    )
    assert float(col["p_value"]) == pytest.approx(0.25) and col["variant"] == ""
    assert paired["time_to_goal"]["n_pairs"] == "4" and paired["time_to_goal"]["n_excluded"] == "2"
    with (tmp_path / "by_action.csv").open() as fh:
        walk = [r for r in csv.DictReader(fh) if r["label"] == "Walk"]
    assert [(r["predictor"], r["n_forecasts"]) for r in walk] == [("none", "12"), ("oracle", "12")]
