"""`thor-sim data generate`: a synthetic THÖR-MAGNI-Act data set (format A + recordings)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors


def _print_summary(summary: dict[str, Any], calibration: list[dict[str, Any]] | None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = Console()
    console.print(
        f"wrote [bold]{summary['out']}[/bold]: {summary['n_tracklets']} tracklets "
        f"({', '.join(f'{k} {v}' for k, v in summary['tracklets_per_scenario'].items())}) from "
        f"{summary['n_recordings']} runs, scenario {summary['scenario']}, seed {summary['seed']}, "
        f"in {summary['seconds']:.1f} s"
    )
    if calibration is None:
        return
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
        bool, typer.Option("--calibration", help="Also compare speeds with the published table.")
    ] = False,
    json_output: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Generate a synthetic warehouse data set: merged_data.csv, recordings/*.npz, manifest.json.

    Deterministic: the same --scenario/--runs/--seed give byte-identical files.
    """
    with user_errors(ValueError):
        from thor_sim.synthetic.calibration import calibration_table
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
            "seconds": seconds,
        }
        table = calibration_table(dataset.tracklets) if calibration else None
        if json_output:
            if table is not None:
                summary["calibration"] = table
            print_json(summary)
        else:
            _print_summary(summary, table)
