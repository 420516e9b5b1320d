"""The report of ``policy compare-forecasts``: over training seeds first, per seed second.

The training seed is the unit: each forecast source's learned policy has one collision
and one success rate per training seed (on the same evaluation episodes), summarised by
:func:`thor_sim.metrics.seeds.seed_summary` (mean and Student-t interval over seeds; from
5 seeds also the interquartile mean with a stratified bootstrap interval). Differences
between sources are Welch intervals over the seed rates (and, from 5 seeds, the
probability of improvement of the cell over its reference, Agarwal et al. 2021); a learned
policy against its planner prior (deterministic: one rate) is a one-sample interval of
the seed rates minus the planner's. The episode-level paired tests (bootstrap CI, exact
McNemar, Holm over the table's tests) stay, one table per training seed.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any, Final

import numpy as np

from agents.experiments.sweep.paired import compare
from thor_sim.metrics.aggregate import t_interval
from thor_sim.metrics.paired_stats import holm
from thor_sim.metrics.seed_power import MAX_SEEDS, seeds_needed_range
from thor_sim.metrics.seeds import (
    MIN_SEEDS_FOR_AGGREGATES,
    probability_of_improvement,
    probability_of_improvement_ci,
    seed_summary,
    welch_interval,
)

TABLE_METRICS: Final[tuple[str, ...]] = (
    "collision",
    "success",
    "min_distance_to_human",
    "intrusion_ratio_personal",
    "time_to_goal",
)
SEED_METRICS: Final[dict[str, bool]] = {"collision": False, "success": True}
"""Rates summarised over training seeds → whether higher is better."""

POWER_NOTE: Final[str] = (
    "Seeds for 80% power: training seeds per setting a two-sided t-test at 5% would need "
    "to detect the observed mean difference with 80% power, at the observed between-seed "
    "standard deviation (pooled over both settings; for a policy against its planner, of "
    "the seeds' differences) and, in brackets, at the two ends of that standard "
    "deviation's 95% chi-square interval (few seeds estimate it poorly). "
    f"> {MAX_SEEDS}: not within {MAX_SEEDS} seeds (a difference near zero); no spread: "
    "every seed gave the same value, which says nothing about the spread of more seeds."
)

Records = dict[int, dict[str, Any]]
"""One cell's records: episode index → record. ``config`` arguments below are a
:class:`agents.experiments.forecast_compare.CompareConfig` (which imports this module)."""


def _mean(records: Records, metric: str) -> float | None:
    values = [r["metrics"].get(metric) for r in records.values()]
    values = [float(v) for v in values if isinstance(v, int | float) and v == v]
    return sum(values) / len(values) if values else None


def seed_pairs(config: Any, labels: list[str]) -> list[tuple[str, str]]:
    """(cell, reference) pairs of one seed's table: every cell against ``ppo[first]``,
    each learned policy against its planner prior, later forecasts against the second."""
    first = f"ppo[{config.forecasts[0]}]"
    pairs = [(label, first) for label in labels if label != first]
    prior = config.train.reference
    if prior is not None:  # what learning adds to its prior, forecast by forecast
        pairs += [(f"ppo[{f}]", f"{prior}[{f}]") for f in config.forecasts]
    if len(config.forecasts) > 2:  # better forecasts than the second (cvm by default)
        second, later = config.forecasts[1], config.forecasts[2:]
        policies = ["ppo"] if prior is None else ["ppo", prior]
        pairs += [(f"{p}[{f}]", f"{p}[{second}]") for p in policies for f in later]
    return pairs


def seed_report(config: Any, records: Mapping[str, Records]) -> dict[str, Any]:
    """One training seed's table: per-cell means and the episode-level paired tests
    (Holm over every McNemar test of the table). ``records``: cell label → episode
    index → record."""
    comparisons = []
    for label, reference in seed_pairs(config, list(records)):
        for metric in ("collision", "success", "min_distance_to_human"):
            c = compare(
                records[label],
                records[reference],
                cell=(label, "", ""),
                reference=(reference, "", ""),
                metric=metric,
                n_episodes=config.eval_episodes,
                sweep_seed=config.eval_seed,
            )
            row = {f.name: getattr(c, f.name) for f in fields(c)}
            row.update(cell=label, reference=reference)
            comparisons.append(row)
    tested = [row for row in comparisons if row.get("p_value") is not None]
    for row, adjusted in zip(tested, holm([row["p_value"] for row in tested]), strict=True):
        row["p_holm"] = adjusted
    means = {label: {m: _mean(records[label], m) for m in TABLE_METRICS} for label in records}
    return {"means": means, "paired": comparisons}


def _difference(
    cell: list[float], reference: list[float], *, higher_is_better: bool, paired_with_constant: bool
) -> dict[str, Any]:
    """cell − reference over seeds: mean, 95 % interval, probability of improvement."""
    a, b = np.asarray(cell, dtype=float), np.asarray(reference, dtype=float)
    # a planner has one rate, the same on every seed: the seeds' rates minus it
    interval = t_interval(a - b[0]) if paired_with_constant else welch_interval(a, b)
    row: dict[str, Any] = {
        "mean_difference": float(a.mean() - b.mean()),
        "ci_low": None if interval is None else interval[0],
        "ci_high": None if interval is None else interval[1],
        "interval": "t (seeds − planner)" if paired_with_constant else "Welch t",
    }
    needed = (
        seeds_needed_range(a - b[0], None) if paired_with_constant else seeds_needed_range(a, b)
    )
    row["seeds_needed"] = None if needed is None else asdict(needed)
    if len(a) >= MIN_SEEDS_FOR_AGGREGATES:
        sign = 1.0 if higher_is_better else -1.0
        row["p_improvement"] = probability_of_improvement(sign * a, sign * b)
        row["p_improvement_low"], row["p_improvement_high"] = probability_of_improvement_ci(
            sign * a, sign * b
        )
    return row


def aggregate_report(config: Any, per_seed: Mapping[int, Mapping[str, Any]]) -> dict[str, Any]:
    """Per-seed rates, their summaries, and the differences over seeds (see the module)."""
    seeds = list(per_seed)
    labels = list(next(iter(per_seed.values()))["means"])
    learned = {label for label in labels if label.startswith("ppo[")}

    def rates(label: str, metric: str) -> list[float]:
        chosen = seeds if label in learned else seeds[:1]
        values = [per_seed[s]["means"][label][metric] for s in chosen]
        return [float("nan") if v is None else float(v) for v in values]

    policies = {}
    for label in labels:
        policies[label] = {"trained": label in learned}
        for metric in SEED_METRICS:
            values = rates(label, metric)
            if any(v != v for v in values):
                policies[label][metric] = None
                continue
            summary = asdict(seed_summary(values, bounds=(0.0, 1.0)))
            policies[label][metric] = {**summary, "values": list(summary["values"])}
    differences = []
    for cell, reference in seed_pairs(config, labels):
        if cell not in learned:
            continue  # planners and baselines do not vary with the training seed
        for metric, higher in SEED_METRICS.items():
            a, b = rates(cell, metric), rates(reference, metric)
            if any(v != v for v in a + b):
                continue
            row = _difference(
                a, b, higher_is_better=higher, paired_with_constant=reference not in learned
            )
            differences.append({"cell": cell, "reference": reference, "metric": metric, **row})
    return {"policies": policies, "differences": differences}


def build_report(
    config: Any,
    per_seed_records: Mapping[int, Mapping[str, Records]],
    training: dict[str, dict[str, Any]],
) -> dict[str, Any]:
    """The whole report: settings, the aggregate over seeds, one table per seed."""
    per_seed = {s: seed_report(config, records) for s, records in per_seed_records.items()}
    train = {k: (str(v) if isinstance(v, Path) else v) for k, v in asdict(config.train).items()}
    train.pop("seed")
    return {
        "forecasts": list(config.forecasts),
        "seeds": list(per_seed),
        "train_config": train,
        "eval_episodes": config.eval_episodes,
        "eval_seed": config.eval_seed,
        "eval_env": config.eval_env,
        "training": training,
        "aggregate": aggregate_report(config, per_seed),
        "per_seed": {str(s): table for s, table in per_seed.items()},
    }


def _interval(low: float | None, high: float | None) -> str:
    return "–" if low is None or high is None else f"[{low:.3f}, {high:.3f}]"


def _count(n: int | None) -> str:
    return f"> {MAX_SEEDS}" if n is None else str(n)


def _needed(needed: dict[str, Any] | None) -> str:
    """'n [fewest, most]': seeds per setting for 80 % power at the observed spread and at
    the ends of its 95 % interval (see :mod:`thor_sim.metrics.seed_power`)."""
    if needed is None:
        return "–"
    if needed["effect"] == 0.0:
        return "no difference"
    if needed["sd"] == 0.0:
        return "– (no spread between seeds)"
    return (
        f"{_count(needed['seeds'])} [{_count(needed['seeds_low'])}, {_count(needed['seeds_high'])}]"
    )


def _seeds_note(n: int) -> str:
    if n == 1:
        return (
            "One training seed: no interval over seeds, every figure below is one training "
            "draw (two draws of one setting can differ as much as two forecasts do)."
        )
    if n < MIN_SEEDS_FOR_AGGREGATES:
        return (
            f"{n} training seeds: the t intervals over seeds are wide (few degrees of "
            f"freedom); the interquartile mean and the probability of improvement need "
            f"{MIN_SEEDS_FOR_AGGREGATES} or more seeds."
        )
    return (
        f"{n} training seeds: IQM with a stratified bootstrap 95% interval, and the "
        "probability of improvement P(cell better than reference) over pairs of seeds."
    )


def aggregate_markdown(report: dict[str, Any]) -> list[str]:
    """The over-seeds tables of a report (markdown lines)."""
    seeds = report["seeds"]
    many = len(seeds) >= MIN_SEEDS_FOR_AGGREGATES
    head = ["policy [forecast]"]
    for m in SEED_METRICS:
        head += [f"{m} per seed", f"{m} mean [95% t]"] + (
            [f"{m} IQM [95% bootstrap]"] if many else []
        )
    lines = [_seeds_note(len(seeds)), "", "| " + " | ".join(head) + " |"]
    lines.append("| --- |" + " ---: |" * (len(head) - 1))
    for label, entry in report["aggregate"]["policies"].items():
        row = [label if entry["trained"] else f"{label} (scripted, no training)"]
        for m in SEED_METRICS:
            s = entry[m]
            if s is None:
                row += ["–", "–"] + (["–"] if many else [])
                continue
            per = ", ".join(f"{v:.3f}" for v in s["values"]) if entry["trained"] else "–"
            row += [per, f"{s['mean']:.3f} {_interval(s['t_low'], s['t_high'])}"]
            if many:
                iqm = "–" if s["iqm"] is None else f"{s['iqm']:.3f}"
                row.append(f"{iqm} {_interval(s['iqm_low'], s['iqm_high'])}")
        lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "| cell − reference (over seeds) | metric | mean diff | 95% CI | interval "
        "| seeds for 80% power [range] |" + (" P(improvement) [95% bootstrap] |" if many else ""),
        "| --- | --- | ---: | --- | --- | --- |" + (" --- |" if many else ""),
    ]
    for d in report["aggregate"]["differences"]:
        ci = "–" if d["ci_low"] is None else f"[{d['ci_low']:+.3f}, {d['ci_high']:+.3f}]"
        line = (
            f"| {d['cell']} − {d['reference']} | {d['metric']} | {d['mean_difference']:+.3f} "
            f"| {ci} | {d['interval']} | {_needed(d.get('seeds_needed'))} |"
        )
        if many:
            poi = _interval(d["p_improvement_low"], d["p_improvement_high"])
            line += f" {d['p_improvement']:.2f} {poi} |"
        lines.append(line)
    if report["aggregate"]["differences"]:
        lines += ["", POWER_NOTE]
    return lines


def seed_markdown(table: dict[str, Any]) -> list[str]:
    """One seed's means and paired comparisons (markdown lines)."""
    lines = [
        "| policy [forecast] | " + " | ".join(TABLE_METRICS) + " |",
        "| --- |" + " ---: |" * len(TABLE_METRICS),
    ]
    for label, means in table["means"].items():
        cells = ["–" if means[m] is None else f"{means[m]:.3f}" for m in TABLE_METRICS]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| cell − reference | metric | pairs | mean diff | 95% CI | McNemar p | Holm |",
        "| --- | --- | ---: | ---: | --- | ---: | ---: |",
    ]
    for row in table["paired"]:
        diff = row.get("mean_difference")
        ci = "–" if row.get("ci_low") is None else f"[{row['ci_low']:+.3f}, {row['ci_high']:+.3f}]"
        p, p_holm = row.get("p_value"), row.get("p_holm")
        lines.append(
            f"| {row['cell']} − {row['reference']} | {row['metric']} | {row['n_pairs']} | "
            f"{'–' if diff is None else f'{diff:+.3f}'} | {ci} | "
            f"{'–' if p is None else f'{p:.3g}'} | {'–' if p_holm is None else f'{p_holm:.3g}'} |"
        )
    return lines


def comparison_markdown(report: dict[str, Any]) -> str:
    """The whole report as markdown: settings, over seeds, then one table per seed (and
    the in-sample policies, when ``report["in_sample"]`` marks any)."""
    n, s0, seeds = report["eval_episodes"], report["eval_seed"], report["seeds"]
    lines = [
        f"Episodes: {n} (seed {s0} + i), env {report['eval_env']}; training: "
        f"{report['train_config']['timesteps']} steps per run, training seeds "
        f"{', '.join(str(s) for s in seeds)} (the same for every forecast source).",
        "",
        "## Over training seeds",
        "",
        *aggregate_markdown(report),
        "",
        "## Per training seed (episode-level paired tests)",
    ]
    for seed, table in report["per_seed"].items():
        lines += ["", f"### Training seed {seed}", "", *seed_markdown(table)]
    return "\n".join(lines) + "\n" + in_sample_markdown(report.get("in_sample", {}))


def in_sample_markdown(samples: dict[str, dict[str, str]]) -> str:
    """The *In-sample* section: the evaluated policies whose policy or predictor was
    trained on the evaluation recordings (empty when none is)."""
    from agents.experiments.sweep.provenance_check import IN_SAMPLE_LEGEND, IN_SAMPLE_MARK

    inside = {k: v for k, v in samples.items() if v["sample"] == "in-sample"}
    if not inside:
        return ""
    lines = [f"- {k} {IN_SAMPLE_MARK}: {v['in_sample_recordings']}" for k, v in inside.items()]
    return "\n## In-sample\n\n" + "\n".join([*lines, "", IN_SAMPLE_LEGEND + "."]) + "\n"
