"""`thor-sim predictors` commands: list, train, info, eval, cv, defaults, check."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from thor_sim.cli.common import print_json, user_errors

if TYPE_CHECKING:
    from thor_sim.data.model import TrackletSet
    from thor_sim.data.provenance import RecordingRef

app = typer.Typer(no_args_is_help=True)

DataOption = Annotated[
    Path | None,
    typer.Option(
        "--data",
        help="Tracklet file or directory, or builtin:train / builtin:eval (default: "
        "builtin:train for train, cv and defaults; builtin:eval for eval).",
    ),
]
JsonOption = Annotated[bool, typer.Option("--json", help="Print one JSON object.")]


class CVSplit(StrEnum):
    """Values of ``predictors cv --split``."""

    tracklets = "tracklets"
    recordings = "recordings"


def _split(data: Path | None, default: str) -> str | None:
    """The built-in split ``--data`` names (``default`` without ``--data``), None for a path."""
    try:
        from thor_sim.data.builtin import builtin_split
    except ModuleNotFoundError:
        from thor_sim.data.errors import DataError

        if data is None:
            raise DataError("the built-in data is not available; pass --data PATH") from None
        return None
    return builtin_split(data, default=default, key="--data")


def _load(data: Path | None, default: str) -> TrackletSet:
    """Tracklets of ``--data``, or of the built-in split ``default`` (``train`` | ``eval``)."""
    split = _split(data, default)
    if split is None:
        from thor_sim.data.loaders import load_tracklets

        return load_tracklets(data)  # type: ignore[arg-type]
    from thor_sim.data.builtin import default_tracklets

    return default_tracklets(split)


def _load_with_refs(
    data: Path | None, default: str
) -> tuple[TrackletSet, tuple[RecordingRef, ...]]:
    """Tracklets of ``--data`` (or of the built-in split ``default``) and the recordings
    they come from (names + content hashes)."""
    from thor_sim.data.provenance import recording_refs

    split = _split(data, default)
    if split is None:
        from thor_sim.data.loaders import load

        result = load(data)  # type: ignore[arg-type]
        return result.tracklets, recording_refs(result.recordings)
    from thor_sim.data.builtin import default_recordings, default_tracklets

    return default_tracklets(split), recording_refs(default_recordings(split))


def _fmt(value: Any) -> str:
    return "-" if value is None or value != value else f"{value:.3f}"


@app.command(name="list")
def list_models(json_out: JsonOption = False) -> None:
    """Every predictor with its parameter count (5 agent classes, 10 actions)."""
    with user_errors(ValueError):
        from predictors.registry import BUILTIN_PREDICTORS
        from predictors.specs import MODEL_SPECS, PAPER_PARAMS
        from predictors.transformer import parameter_count

        models: dict[str, dict[str, Any]] = {}
        for name, factory in BUILTIN_PREDICTORS.items():
            p = factory()
            models[name] = {
                "params": 0,
                "trainable": False,
                "predicts_trajectory": p.predicts_trajectory,
                "predicts_actions": p.predicts_actions,
                "needs_actions": p.needs_actions,
                "needs_agent_class": p.needs_agent_class,
                "needs_future": p.needs_future,
            }
        for name, spec in MODEL_SPECS.items():
            models[name] = {
                "params": parameter_count(name),
                "paper_params": PAPER_PARAMS[name],
                "trainable": True,
                "predicts_trajectory": spec.predicts_trajectory,
                "predicts_actions": spec.predicts_actions,
                "needs_actions": spec.uses_actions,
                "needs_agent_class": spec.uses_agent_class,
                "needs_future": False,
            }
        if json_out:
            print_json({"models": models})
            return
        for name, m in models.items():
            paper = f" (paper {m['paper_params'] / 1000:.1f}K)" if "paper_params" in m else ""
            outputs = (
                "+".join(k for k in ("trajectory", "actions") if m[f"predicts_{k}"]) or "nothing"
            )
            typer.echo(f"{name:<18} {m['params']:>6} params{paper:<18} predicts {outputs}")


@app.command()
def train(
    model: Annotated[str, typer.Option("--model", help="Model name, e.g. tf-agent-action.")],
    out: Annotated[Path, typer.Option("--out", help="Checkpoint file to write (.pt).")],
    data: DataOption = None,
    epochs: Annotated[int, typer.Option(help="Maximum epochs.")] = 250,
    patience: Annotated[int, typer.Option(help="Early-stopping patience [epochs].")] = 20,
    seed: Annotated[int, typer.Option(help="Random seed.")] = 42,
    log: Annotated[
        Path | None, typer.Option("--log", help="Per-epoch log (.csv or .json).")
    ] = None,
    progress: Annotated[bool, typer.Option(help="Progress bar on stderr.")] = True,
    json_out: JsonOption = False,
) -> None:
    """Train one transformer model and write its checkpoint (which records the names and
    content hashes of the recordings it was trained on; `predictors info` shows them)."""
    with user_errors(ValueError):
        from predictors.checkpoint import save_predictor
        from predictors.training import TrainConfig, train_predictor

        ts, refs = _load_with_refs(data, "train")
        config = TrainConfig(epochs=epochs, patience=patience, seed=seed, progress=progress)
        result = train_predictor(model, ts, config, log_path=log, training_recordings=refs)
        save_predictor(result.predictor, out)
        summary = {
            "model": model,
            "out": str(out),
            "params": result.predictor.n_params,
            "n_tracklets": len(ts),
            "training_recordings": [ref.to_dict() for ref in refs],
            **result.metrics(),
        }
        if json_out:
            print_json(summary)
        else:
            typer.echo(
                f"{model}: {summary['epochs_run']} epochs, best val loss "
                f"{summary['best_val_loss']:.4f} (epoch {summary['best_epoch']}), "
                f"{summary['train_seconds']:.1f} s → {out}"
            )


@app.command()
def info(
    checkpoint: Annotated[
        Path,
        typer.Argument(help="Predictor checkpoint (.pt), or a trained model's name (its default)."),
    ],
    json_out: JsonOption = False,
) -> None:
    """What a checkpoint holds: model, vocabulary, training metrics and the recordings it
    was trained on (names + content hashes; "unknown" for checkpoints saved before)."""
    with user_errors(ValueError):
        from predictors.checkpoint import describe_checkpoint
        from predictors.registry import default_checkpoint_path
        from predictors.specs import MODEL_SPECS

        if not checkpoint.exists() and str(checkpoint) in MODEL_SPECS:
            checkpoint = default_checkpoint_path(str(checkpoint))

        report = describe_checkpoint(checkpoint)
        if json_out:
            print_json(report)
            return
        vocab = report["vocabulary"]
        typer.echo(
            f"{checkpoint}: model {report['model']}, {len(vocab['actions'])} actions, "
            f"{len(vocab['agent_classes'])} agent classes, {report['obs_len']} observed + "
            f"{report['pred_len']} predicted steps of {report['dt']:g} s"
        )
        typer.echo(report["provenance"])
        for ref in report["training_recordings"] or []:
            typer.echo(f"  {ref['hash']}  {ref['name']}")


@app.command(name="eval")
def eval_predictor(
    predictor: Annotated[
        str, typer.Option("--predictor", help="Registry name or checkpoint path.")
    ],
    data: DataOption = None,
    json_out: JsonOption = False,
) -> None:
    """ADE/FDE (and action ACC/F1) of a predictor on tracklets."""
    with user_errors(ValueError):
        from predictors.metrics import evaluate
        from predictors.registry import get_predictor

        model = get_predictor(predictor)  # refuse a bad name or checkpoint before loading data
        result = evaluate(model, _load(data, "eval"))
        if json_out:
            print_json(result)
            return
        head = ", ".join(
            f"{k.upper()} {_fmt(result[k])}" for k in ("ade", "fde", "acc", "f1") if k in result
        )
        typer.echo(f"{result['predictor']} on {result['n']} tracklets: {head or 'no metrics'}")
        for name, row in result["per_class"].items():
            cells = ", ".join(
                f"{k} {_fmt(row[k])}" for k in ("ade", "fde", "acc", "f1") if k in row
            )
            typer.echo(f"  {name:<26} n {row['n']:>5}  {cells}")


@app.command()
def cv(
    data: DataOption = None,
    models: Annotated[
        str | None, typer.Option(help="Comma-separated models (default: the paper's 8).")
    ] = None,
    folds: Annotated[int, typer.Option(help="Number of folds.")] = 5,
    seed: Annotated[int, typer.Option(help="Split and training seed.")] = 42,
    epochs: Annotated[int, typer.Option(help="Maximum epochs per fold.")] = 250,
    patience: Annotated[int, typer.Option(help="Early-stopping patience [epochs].")] = 20,
    jobs: Annotated[int, typer.Option(help="Worker processes (folds in parallel).")] = 1,
    split: Annotated[
        CVSplit | None,
        typer.Option(
            "--split",
            help="What a fold holds: random tracklets (default), or whole recording runs "
            "(never a run in train and test; folds = recordings is leave-one-recording-out).",
        ),
    ] = None,
    group_by_recording: Annotated[
        bool, typer.Option(help="The older spelling of --split recordings.", hidden=True)
    ] = False,
    json_out: JsonOption = False,
) -> None:
    """K-fold cross-validation, shaped like the paper's Tables I and II."""
    with user_errors(ValueError):
        from predictors.cv import PAPER_MODELS, CVConfig, cross_validate, format_table
        from predictors.training import TrainConfig
        from thor_sim.data.errors import DataError

        if group_by_recording and split is CVSplit.tracklets:
            raise DataError("--group-by-recording contradicts --split tracklets; pass one")
        chosen = CVSplit.recordings if group_by_recording else (split or CVSplit.tracklets)
        names = [m.strip() for m in models.split(",") if m.strip()] if models else PAPER_MODELS
        ts = _load(data, "train")
        config = CVConfig(
            folds=folds,
            seed=seed,
            jobs=jobs,
            split=chosen.value,
            train=TrainConfig(epochs=epochs, patience=patience, seed=seed),
        )
        result = cross_validate(ts, names, config)
        if json_out:
            print_json(result)
        else:
            typer.echo(format_table(result))


@app.command()
def defaults(
    models: Annotated[
        str | None, typer.Option(help="Comma-separated models (default: the paper's 8).")
    ] = None,
    ship: Annotated[
        bool, typer.Option(help="Also copy them into predictors/checkpoints/ (shipped files).")
    ] = False,
    json_out: JsonOption = False,
) -> None:
    """Make sure the default checkpoints exist (trained on builtin:train; train missing ones)."""
    with user_errors(ValueError):
        import shutil
        import time

        from predictors.cv import PAPER_MODELS
        from predictors.defaults import default_checkpoint
        from predictors.registry import SHIPPED_DIR

        names = [m.strip() for m in models.split(",") if m.strip()] if models else PAPER_MODELS
        out: dict[str, dict[str, Any]] = {}
        for name in names:
            tick = time.perf_counter()
            path = default_checkpoint(name)
            if ship and path.parent != SHIPPED_DIR:
                SHIPPED_DIR.mkdir(exist_ok=True)
                path = Path(shutil.copyfile(path, SHIPPED_DIR / path.name))
            out[name] = {"path": str(path), "seconds": time.perf_counter() - tick}
            if not json_out:
                typer.echo(f"{name:<18} {path} ({out[name]['seconds']:.1f} s)")
        if json_out:
            print_json({"checkpoints": out})


@app.command()
def check(
    spec: Annotated[
        str, typer.Argument(help="Predictor: registry name, checkpoint path or module:Class.")
    ],
    data: Annotated[
        Path | None,
        typer.Option(
            "--data", help="Recordings to probe with, or builtin:train (default: builtin:eval)."
        ),
    ] = None,
    json_out: JsonOption = False,
) -> None:
    """Run the forecast contract on a probe batch (for plugin authors): the busiest step of
    the data, exactly as the env asks; a broken rule is an error naming the predictor."""
    with user_errors(ValueError):
        from envs.config import EnvConfig
        from envs.forecast_probe import SLOW_CALL_SECONDS, probe_predictor
        from predictors.contract import MAX_PLAUSIBLE_SPEED, ROOM_MARGIN
        from predictors.registry import get_predictor

        predictor = get_predictor(spec)
        config = EnvConfig.from_kwargs(predictor="none", data=None if data is None else str(data))
        probe = probe_predictor(predictor, config)
        report = {"spec": spec, "ok": True, **probe.to_dict()}
        if json_out:
            print_json(report)
            return
        typer.echo(
            f"{spec} ({probe.name}): forecast contract ok on {probe.n_people} people "
            f"(recording {probe.recording!r}, step {probe.step}); "
            f"{probe.seconds * 1e3:.3g} ms per call; "
            f"{probe.n_implausible} implausible forecasts"
        )
        if probe.slow:
            typer.echo(
                f"warning: slower than {SLOW_CALL_SECONDS * 1e3:g} ms per call: the "
                "predictor will dominate an evaluation's time",
                err=True,
            )
        if probe.n_implausible:
            typer.echo(
                f"warning: {probe.n_implausible} of {probe.n_people} forecasts imply a step "
                f"faster than {MAX_PLAUSIBLE_SPEED:g} m/s or leave the room by more than "
                f"{ROOM_MARGIN:g} m (used as given, counted per episode in "
                "n_forecasts_implausible)",
                err=True,
            )
