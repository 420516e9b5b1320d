"""The ``## People`` section of report.md: how much the robot disturbed the people, and,
in sweeps with a ``replay`` and a ``reactive`` variant (``human_model``), the paired
collisions of each predictor × policy under both (how many replay collisions were the
logged people walking into a robot they could not see)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Final

from agents.experiments.sweep.config import SweepConfig
from agents.experiments.sweep.paired import mcnemar_exact

HUMAN_METRICS: Final[tuple[tuple[str, str], ...]] = (
    ("human_deviation", "deviation [m]"),
    ("max_human_deviation", "max deviation [m]"),
    ("n_people_disturbed", "people disturbed (> 0.3 m)"),
    ("human_slowdown", "slowdown [m/s]"),
)
"""(metric, label) of the people table."""


def _fmt(agg: Mapping[str, Any] | None) -> str:
    if not agg or agg.get("mean") is None:
        return "–"
    if agg.get("ci_low") is None:
        return f"{agg['mean']:.3f}"
    return f"{agg['mean']:.3f} [{agg['ci_low']:.3f}, {agg['ci_high']:.3f}]"


def human_model_of(sweep: SweepConfig, variant: str) -> str:
    """The ``human_model`` of a variant's cells (their resolved env config's)."""
    return sweep.env_for(variant).human_model


def people_table(summary: Sequence[Mapping[str, Any]]) -> str:
    """Markdown table of the human metrics per cell (mean [95% CI])."""
    with_variant = any("variant" in row for row in summary)
    header = ["predictor", "policy"] + (["variant"] if with_variant else [])
    header += [label for _, label in HUMAN_METRICS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in summary:
        cells = [row["predictor"], row["policy"]] + ([row["variant"]] if with_variant else [])
        cells += [_fmt(row["metrics"].get(name)) for name, _ in HUMAN_METRICS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def replay_vs_reactive(
    sweep: SweepConfig, records: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """Per predictor × policy and pair of variants (one ``replay``, one ``reactive``): the
    episodes finished under both, collisions under each, discordant pairs and the exact
    McNemar p-value, and how many replay collisions were person-into-robot contacts."""
    models = {v: human_model_of(sweep, v) for v in sweep.variant_names}
    replays = [v for v, m in models.items() if m == "replay"]
    reactives = [v for v, m in models.items() if m == "reactive"]
    by_key: dict[tuple[str, str, str, int], Mapping[str, Any]] = {}
    for r in records:
        if r.get("status") == "ok":
            key = (r["predictor"], r["policy"], r.get("variant", ""), int(r["episode"]))
            by_key[key] = r.get("metrics", {})
    rows = []
    for pred in sweep.predictors:
        for pol in sweep.policies:
            for a in replays:
                for b in reactives:
                    n = n_a = n_b = n01 = n10 = fault = 0
                    for ep in range(sweep.n_episodes):
                        ma = by_key.get((pred, pol.label, a, ep))
                        mb = by_key.get((pred, pol.label, b, ep))
                        if ma is None or mb is None:
                            continue
                        ca, cb = bool(ma.get("collision")), bool(mb.get("collision"))
                        n += 1
                        n_a += ca
                        n_b += cb
                        n01 += cb and not ca
                        n10 += ca and not cb
                        fault += ca and (ma.get("n_collisions_person_into_robot") or 0) > 0
                    rows.append(
                        {
                            "predictor": pred,
                            "policy": pol.label,
                            "replay": a,
                            "reactive": b,
                            "n_pairs": n,
                            "collisions_replay": n_a,
                            "collisions_reactive": n_b,
                            "n01": n01,
                            "n10": n10,
                            "p_value": mcnemar_exact(n01, n10),
                            "person_into_robot_replay": fault,
                        }
                    )
    return rows


def people_lines(
    sweep: SweepConfig, summary: Sequence[Mapping[str, Any]], records: Sequence[Mapping[str, Any]]
) -> list[str]:
    """The ``## People`` section (empty when no cell simulated reactive people)."""
    if not any(human_model_of(sweep, v) == "reactive" for v in sweep.variant_names):
        return []
    lines = [
        "## People",
        "",
        "Under `human_model: reactive` people make room for the robot (social force); the "
        "deviation is the distance between a person's simulated and logged positions (mean "
        "over people and steps; exactly 0 under replay), a person is disturbed when it "
        "exceeds 0.3 m, and the slowdown is the mean drop of a deviating person's speed "
        "below their logged speed. Under reactive, ADE/FDE are scored against the simulated "
        "future; the oracle still forecasts the logged one.",
        "",
        people_table(summary),
        "",
    ]
    pairs = replay_vs_reactive(sweep, records)
    if pairs:
        lines += [
            "Collisions of the same episodes with replayed and with reactive people (n01: "
            "only under reactive, n10: only under replay; exact McNemar p). A replay "
            "collision that disappears under reactive was the logged person walking into "
            "a robot they could not see; `person→robot` counts the replay collisions "
            "attributed to the person.",
            "",
            "| predictor | policy | pairs | collisions replay | collisions reactive | n01 / n10 "
            "| McNemar p | person→robot (replay) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for r in pairs:
            lines.append(
                f"| {r['predictor']} | {r['policy']} | {r['n_pairs']} | "
                f"{r['collisions_replay']} | {r['collisions_reactive']} | "
                f"{r['n01']} / {r['n10']} | {r['p_value']:.3g} | "
                f"{r['person_into_robot_replay']} |"
            )
        lines.append("")
    return lines
