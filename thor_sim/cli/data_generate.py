"""`thor-sim data generate`: a synthetic THÖR-MAGNI-Act data set (format A + recordings)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors


def _print_summary(summary: dict[str, Any], calibration: list[dict[str, Any]] | None) -> None:
    from rich.console import Console

    console = Console()
    console.print(
        f"wrote [bold]{summary['out']}[/bold]: {summary['n_tracklets']} tracklets "
        f"({', '.join(f'{k} {v}' for k, v in summary['tracklets_per_scenario'].items())}) from "
        f"{summary['n_recordings']} runs, scenario {summary['scenario']}, seed {summary['seed']}, "
        f"in {summary['seconds']:.1f} s"
    )
    console.print(
        f"replay it with env.data {summary['out']} (its continuous recordings/*.npz, in layout "
        f"{summary['layout']!r}); {summary['out']}/merged_data.csv holds the tracklets for "
        "training predictors"
    )
    if calibration is None:
        return
    print_calibration(calibration)


def print_calibration(calibration: list[dict[str, Any]]) -> None:
    """The published-vs-generated speed table (rows of ``calibration_table``)."""
    from rich.console import Console
    from rich.table import Table

    console = Console()
    table = Table(title="calibration: mean 2D speed (m/s), published vs generated")
    for col in ("action", "published", "generated", "ratio", "tracklets (pub.)", "tracklets", "ok"):
        table.add_column(col, justify="left" if col == "action" else "right")
    for row in calibration:
        table.add_row(
            row["action"],
            f"{row['published_speed']:.2f}",
            f"{row['generated_speed']:.2f}",
            f"{row['ratio']:.2f}",
            str(row["published_tracklets"]),
            str(row["tracklets"]),
            "yes" if row["within"] else "NO",
        )
    console.print(table)


def print_predictability(report: dict[str, Any]) -> None:
    """The constant-velocity predictability figures (``predictability_report``)."""
    from rich.console import Console
    from rich.table import Table

    def f(value: float, digits: int = 2) -> str:
        return "-" if value != value else f"{value:.{digits}f}"

    lo_a, hi_a = report["cvm_ade_target"]
    lo_f, hi_f = report["cvm_fde_target"]
    real = report["real_cvm"]
    table = Table(title=f"predictability ({report['n_tracklets']} tracklets, 8 observed steps)")
    for col in ("figure", "value", "reference"):
        table.add_column(col, justify="left" if col == "figure" else "right")
    table.add_row(
        "CVM ADE [m]",
        f(report["cvm_ade"], 3),
        f"target {lo_a:.2f}-{hi_a:.2f}; real Sc.2/3 {real['Scenario_2'][0]:.2f}/"
        f"{real['Scenario_3'][0]:.2f}",
    )
    table.add_row(
        "CVM FDE [m]",
        f(report["cvm_fde"], 3),
        f"target {lo_f:.2f}-{hi_f:.2f}; real Sc.2/3 {real['Scenario_2'][1]:.2f}/"
        f"{real['Scenario_3'][1]:.2f}",
    )
    table.add_row("tracklets with CVM ADE > 2 m", f"{100 * report['cvm_large_share']:.1f} %", "")
    table.add_row(
        f"turn angle median / p90 [deg] ({report['n_turns']} tracklets)",
        f"{f(report['turn_median'], 1)} / {f(report['turn_p90'], 1)}",
        "",
    )
    stop = f"{report['stop_speed']:g} m/s"
    table.add_row(
        f"mean per-step heading change [deg] (steps ≥ {stop})",
        f(report["heading_change_mean"], 1),
        "",
    )
    table.add_row(f"stop steps (< {stop})", f"{100 * report['stop_share']:.1f} %", "")
    table.add_row(
        "acceleration std [m/s²]",
        f(report["acceleration_std"], 3),
        f"published {report['published_acceleration_std']:.2f}",
    )
    Console().print(table)


def generate(
    out: Annotated[Path, typer.Option("--out", help="Output directory (created).")],
    scenario: Annotated[
        str, typer.Option(help="Scenario preset: sc23 (paper's Scenario 2+3) or hri.")
    ] = "sc23",
    runs: Annotated[
        int | None, typer.Option(help="Recording runs (~4 min each); default per preset.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of the single random generator.")] = 0,
    calibration: Annotated[
        bool,
        typer.Option(
            "--calibration",
            help="Also compare speeds with the published table and report predictability.",
        ),
    ] = False,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Generate a synthetic warehouse data set: merged_data.csv, recordings/*.npz, manifest.json.

    As env.data the directory replays its continuous recordings in the shipped layout.
    Deterministic: the same --scenario/--runs/--seed give byte-identical files.
    """
    with user_errors(ValueError):
        from thor_sim.data.dataset import data_set_layout
        from thor_sim.synthetic.calibration import calibration_table, predictability_report
        from thor_sim.synthetic.generator import GeneratorConfig, generate_dataset, write_dataset

        config = GeneratorConfig(scenario=scenario, runs=runs, seed=seed)
        start = time.perf_counter()
        dataset = generate_dataset(config)
        write_dataset(dataset, out)
        seconds = time.perf_counter() - start
        manifest = dataset.manifest()
        summary = {
            "out": str(out),
            "scenario": scenario,
            "seed": seed,
            "n_recordings": len(dataset.recordings),
            "n_tracklets": manifest["n_tracklets"],
            "tracklets_per_scenario": manifest["tracklets_per_scenario"],
            "extraction": manifest["extraction"],
            "timeouts": manifest["timeouts"],
            "layout": data_set_layout(out),
            "seconds": seconds,
        }
        table = calibration_table(dataset.tracklets) if calibration else None
        report = predictability_report(dataset.tracklets) if calibration else None
        if json_output:
            if table is not None:
                summary["calibration"] = table
                summary["predictability"] = report
            print_json(summary)
        else:
            _print_summary(summary, table)
            if report is not None:
                print_predictability(report)
