"""Plain verdicts of the paired comparisons: one per cell against its reference.

The rule (the deciding metric is ``collision``; success and minimum distance are reported
beside it, they do not change the verdict):

- **safer** / **worse**: the Holm-adjusted exact McNemar p-value of collision is below
  :data:`ALPHA`; the direction is the sign of the mean paired difference (cell −
  reference; fewer collisions is safer). The bootstrap interval then normally excludes 0
  in the same direction; when it does not (the two methods disagree at the margin) the
  verdict keeps its label and says so;
- **nominally safer / worse, not after Holm**: only the unadjusted McNemar p is below
  :data:`ALPHA`;
- **inconclusive**: otherwise, with the unadjusted p and the paired episodes a McNemar
  test would need for p < :data:`ALPHA` (unadjusted) at :data:`POWER` power if the
  discordant rates stayed as observed (``pairs_needed`` of ``paired.csv``,
  :func:`agents.experiments.sweep.paired.mcnemar_pairs_needed`). That number cannot be estimated with
  no discordant pair, with balanced discordant pairs (no difference to detect) or when the
  normal approximation behind it gives no more pairs than the sweep already has (too few
  discordant pairs for it); the verdict says which;
- **no verdict**: no pair of finished episodes.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from agents.experiments.sweep.config import Cell
from agents.experiments.sweep.paired import PAIR_COLUMNS, Comparison
from thor_sim.metrics.registry import METRIC_INFO

ALPHA: Final[float] = 0.05
"""Significance level of the verdicts (Holm-adjusted and unadjusted)."""
POWER: Final[float] = 0.8
"""Power behind the pairs-needed figure (as ``pairs_needed`` in paired.csv)."""
DECIDING_METRIC: Final[str] = "collision"
BESIDE: Final[tuple[tuple[str, str, str], ...]] = tuple(
    (name, METRIC_INFO[name].label, f" {METRIC_INFO[name].unit}" if METRIC_INFO[name].unit else "")
    for name in ("success", "min_distance_to_human")
)
"""(metric, label, unit) reported beside the verdict (label and unit from the registry)."""
SAFER, WORSE = "safer", "worse"
NOMINALLY_SAFER: Final[str] = "nominally safer, not after Holm"
NOMINALLY_WORSE: Final[str] = "nominally worse, not after Holm"
INCONCLUSIVE, NO_VERDICT = "inconclusive", "no verdict"
LABELS: Final[tuple[str, ...]] = (
    SAFER,
    WORSE,
    NOMINALLY_SAFER,
    NOMINALLY_WORSE,
    INCONCLUSIVE,
    NO_VERDICT,
)
"""Every verdict label (the ``verdict`` column of paired.csv)."""


def signed(value: float, digits: int = 2) -> str:
    """``+0.05`` / ``−0.28`` (Unicode minus); ``0.00`` when it rounds to zero."""
    text = f"{abs(value):.{digits}f}"
    if float(text) == 0.0:
        return text
    return ("−" if value < 0 else "+") + text


def interval(mean: float, low: float, high: float, unit: str = "") -> str:
    """``−0.28 [−0.39, −0.17]`` (then ``unit``)."""
    return f"{signed(mean)} [{signed(low)}, {signed(high)}]{unit}"


def p_text(name: str, p: float) -> str:
    """``p = 0.14``, ``Holm p = 2e-4``, ``p = 9.5e-5``: two significant digits (more when
    rounding would move the value across :data:`ALPHA`), powers of ten below 0.001."""
    if p <= 0.0:
        return f"{name} < 1e-300"  # the exact p-value underflowed
    if p < 0.001:
        mantissa, exponent = f"{p:.1e}".split("e")
        return f"{name} = {mantissa.removesuffix('.0')}e{int(exponent)}"
    for digits in range(2, 8):
        text = f"{p:.{digits}g}"
        if (float(text) < ALPHA) == (p < ALPHA):
            break
    return f"{name} = {text}"


def comparison_name(cell: Cell, reference: Cell) -> str:
    """``cvm vs none, predictive-mpc``: the parts that differ, then the shared ones."""
    differ = [k for k in range(3) if cell[k] != reference[k]]
    same = [cell[k] for k in range(3) if cell[k] == reference[k] and cell[k]]
    name = (
        "/".join(cell[k] for k in differ if cell[k])
        + " vs "
        + "/".join(reference[k] for k in differ if reference[k])
    )
    return f"{name}, {'/'.join(same)}" if same else name


@dataclass(frozen=True)
class Verdict:
    """The verdict of one cell against its reference.

    ``label`` is one of :data:`LABELS`; ``reason`` the collision figures behind it;
    ``beside`` success and minimum distance (empty when neither has pairs); ``note`` what
    else the reader needs (the pairs needed, a failed episode's pairs left out, an interval
    that disagrees with the test; may be empty).
    """

    cell: Cell
    reference: Cell
    label: str
    reason: str
    beside: str = ""
    note: str = ""

    @property
    def name(self) -> str:
        return comparison_name(self.cell, self.reference)

    @property
    def detail(self) -> str:
        """``<reason> (<beside>); <note>``: everything after the label."""
        beside = f" ({self.beside})" if self.beside else ""
        note = f"; {self.note}" if self.note else ""
        return f"{self.reason}{beside}{note}"

    @property
    def text(self) -> str:
        """``<name>: <label> — <detail>``: one line for the console and CSV."""
        return f"{self.name}: {self.label} — {self.detail}"


def _inconclusive_clause(c: Comparison) -> str:
    assert c.n01 is not None and c.n10 is not None
    if c.n01 + c.n10 == 0:
        return (
            "no discordant pairs (in every pair both collided or neither did), so the pairs "
            "needed cannot be estimated"
        )
    if c.n01 == c.n10:
        return (
            f"the discordant pairs are balanced ({c.n01} and {c.n10}), so the pairs needed "
            "cannot be estimated"
        )
    needed = c.pairs_needed
    assert needed is not None
    if needed <= c.n_pairs:
        return (
            f"the pairs needed cannot be estimated: {c.n01 + c.n10} discordant pairs are too "
            "few for the normal approximation behind it"
        )
    return (
        f"about {needed} paired episodes would be needed for p < {ALPHA:g} at "
        f"{POWER * 100:.0f} % power (unadjusted α, at the observed discordant rates; "
        f"{c.n_pairs} here)"
    )


def decide(collision: Comparison, beside: Sequence[Comparison] = ()) -> Verdict:
    """The verdict of a collision comparison (:func:`agents.experiments.sweep.paired.compare` with
    its ``p_holm`` set, as :func:`~agents.experiments.sweep.paired.paired_comparisons` returns it);
    ``beside``: the same pair's comparisons of the :data:`BESIDE` metrics, if any."""
    c = collision
    if c.metric != DECIDING_METRIC:
        raise ValueError(f"a verdict is decided by {DECIDING_METRIC!r}, got {c.metric!r}")
    extra = {"cell": c.cell, "reference": c.reference, "beside": _beside(c, beside)}
    if c.n_pairs == 0 or c.mean_difference is None:
        return Verdict(
            label=NO_VERDICT,
            reason=f"no pair of finished episodes ({c.n_excluded} left out)",
            **extra,
        )
    if c.p_value is None or c.p_holm is None:
        raise ValueError("a verdict needs the McNemar p-value and its Holm adjustment")
    assert c.ci_low is not None and c.ci_high is not None
    diff = interval(c.mean_difference, c.ci_low, c.ci_high)
    better = c.mean_difference < 0
    notes = []
    if c.p_holm < ALPHA:
        label = SAFER if better else WORSE
        reason = f"collision {diff}, {p_text('Holm p', c.p_holm)}"
        if (c.ci_high >= 0) if better else (c.ci_low <= 0):
            notes.append(
                "its bootstrap interval does not exclude 0 (the two methods disagree at the margin)"
            )
    elif c.p_value < ALPHA:
        label = NOMINALLY_SAFER if better else NOMINALLY_WORSE
        reason = f"collision {diff}, {p_text('p', c.p_value)}, {p_text('Holm p', c.p_holm)}"
    else:
        label = INCONCLUSIVE
        reason = f"collision {diff}, {p_text('p', c.p_value)}"
        notes.append(_inconclusive_clause(c))
    if c.n_excluded:
        notes.append(f"{c.n_pairs} pairs, {c.n_excluded} left out (a failed episode)")
    return Verdict(label=label, reason=reason, note="; ".join(notes), **extra)


def _beside(c: Comparison, others: Sequence[Comparison]) -> str:
    found = {o.metric: o for o in others if (o.cell, o.reference) == (c.cell, c.reference)}
    parts = []
    for metric, label, unit in BESIDE:
        o = found.get(metric)
        if o is None or o.mean_difference is None:
            continue
        assert o.ci_low is not None and o.ci_high is not None
        parts.append(f"{label} {interval(o.mean_difference, o.ci_low, o.ci_high, unit)}")
    return "; ".join(parts)


def verdicts(comparisons: Sequence[Comparison]) -> list[Verdict]:
    """One verdict per cell × reference pair with a collision comparison, in the order of
    ``comparisons``."""
    by_pair: dict[tuple[Cell, Cell], list[Comparison]] = {}
    for c in comparisons:
        by_pair.setdefault((c.cell, c.reference), []).append(c)
    return [
        decide(c, by_pair[(c.cell, c.reference)])
        for c in comparisons
        if c.metric == DECIDING_METRIC
    ]


def verdict_columns(found: Sequence[Verdict]) -> dict[tuple[Cell, Cell], tuple[str, str]]:
    """(cell, reference) → (label, sentence): the ``verdicts`` argument of
    :func:`agents.experiments.sweep.paired.write_paired_csv`."""
    return {(v.cell, v.reference): (v.label, v.text) for v in found}


def read_verdicts(path: Path) -> list[dict[str, str]]:
    """The verdicts of a written ``paired.csv``, one per cell × reference pair in file
    order: the cell and reference columns, ``verdict`` (the label) and ``verdict_text``."""
    keys = PAIR_COLUMNS
    out: dict[tuple[str, ...], dict[str, str]] = {}
    with Path(path).open(newline="", encoding="utf-8") as fh:
        for row in csv.DictReader(fh):
            if row.get("verdict"):
                pair = tuple(row[k] for k in keys)
                named = {k: row[k] for k in keys}
                out.setdefault(
                    pair, {**named, "verdict": row["verdict"], "verdict_text": row["verdict_text"]}
                )
    return list(out.values())
