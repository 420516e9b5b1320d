"""`thor-sim policy info`: what a trained policy holds, including its training recordings."""

from __future__ import annotations

from pathlib import Path

import typer

from thor_sim.cli.common import print_json, user_errors


def info_cmd(
    policy: str = typer.Argument(..., help="Trained-policy DIR, its model.zip or policy.json."),
    json_out: bool = typer.Option(False, "--json", help="Print one JSON object."),
) -> None:
    """What a trained policy holds: algo, predictor, observation keys and the recordings its
    training env drew from (names + content hashes; "unknown" for policies saved before)."""
    with user_errors(ValueError):
        from agents.policy_files.files import METADATA_FILE, policy_files
        from agents.policy_files.metadata import read_metadata
        from thor_sim.data.provenance import describe_refs

        path = Path(policy)
        meta_path = path if path.name == METADATA_FILE else policy_files(path)[1]
        if not meta_path.is_file():
            raise ValueError(f"{meta_path}: missing; `policy info` reads a policy's policy.json")
        meta = read_metadata(meta_path)
        refs = meta.training_recordings
        report = {
            "policy": policy,
            "algo": meta.algo,
            "predictor": meta.env_config.get("predictor"),
            "observation_keys": list(meta.observation_keys),
            "env_config": meta.env_config,
            "training_recordings": None if refs is None else [r.to_dict() for r in refs],
            "provenance": describe_refs(refs),
        }
    if json_out:
        print_json(report)
        return
    typer.echo(
        f"{policy}: {meta.algo}, predictor {report['predictor']}, "
        f"{len(meta.observation_keys)} observation keys"
    )
    typer.echo(report["provenance"])
    for ref in refs or ():
        typer.echo(f"  {ref.hash}  {ref.name}")
