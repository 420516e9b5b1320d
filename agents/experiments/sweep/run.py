"""Run (or resume) a sweep: preflight, lock, fingerprint check, episodes, records.

:func:`run_sweep` writes only ``episodes.jsonl`` and ``sweep.json``; the report
(:func:`agents.experiments.report.write_report`) is a separate step. :func:`check_sweep` is the
preflight alone (``thor-sim evaluate --check``).
"""

from __future__ import annotations

import contextlib
import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.experiments.sweep.backends import BACKENDS, stream
from agents.experiments.sweep.config import Key, SweepConfig, SweepError
from agents.experiments.sweep.identity import git_revision, versions
from agents.experiments.sweep.preflight import SweepIdentity, preflight
from agents.experiments.sweep.store import (
    EPISODES_FILE,
    OUTPUT_FILES,
    Appender,
    OutputLock,
    check_out_dir,
    check_records,
    make_out_dir,
    move_to_previous,
    record_key,
    repair_torn_tail,
    save_manifest,
)
from agents.experiments.sweep.summary import summarise_records, with_samples
from envs.in_sample import checked_by_caller
from thor_sim.interrupt import Interrupted, signals_raise
from thor_sim.progress import phase, reporting

logger = logging.getLogger(__name__)


SweepInterrupted = Interrupted
"""SIGINT or SIGTERM arrived while the sweep ran (preflight included); the workers are
already gone and every finished episode is on disk (:mod:`thor_sim.interrupt`: a
``BaseException``, so no episode handler records it as a failure)."""


@dataclass(frozen=True)
class Provenance:
    """Where a sweep's numbers come from (printed in report.md)."""

    fingerprint: str
    components: dict[str, str]
    git: str
    versions: dict[str, str]
    command: str


@dataclass(frozen=True)
class SweepResult:
    """What :func:`run_sweep` did.

    ``records`` are this sweep's records in sweep order (predictor, policy, episode);
    ``n_errors`` counts failed records among them (new or resumed).
    """

    sweep: SweepConfig
    out: Path
    n_tasks: int
    n_run: int
    n_skipped: int
    n_errors: int
    records: list[dict[str, Any]]
    summary: list[dict[str, Any]]
    identity: SweepIdentity
    provenance: Provenance
    files: dict[str, str] = field(default_factory=dict)
    moved_to: Path | None = None

    @property
    def failures(self) -> list[dict[str, Any]]:
        """The failed records, in sweep order."""
        return [r for r in self.records if r.get("status") != "ok"]

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view (the ``--json`` output of ``thor-sim evaluate``)."""
        return {
            "out": str(self.out),
            "n_tasks": self.n_tasks,
            "n_run": self.n_run,
            "n_skipped": self.n_skipped,
            "n_errors": self.n_errors,
            "fingerprint": self.provenance.fingerprint,
            "files": self.files,
            "failures": [
                {k: r.get(k) for k in ("predictor", "policy", "episode", "error")}
                for r in self.failures
            ],
            "summary": self.summary,
        }


def _validate_backend(backend: str, workers: int) -> None:
    if backend not in BACKENDS:
        raise SweepError(f"--backend must be one of {list(BACKENDS)}, got {backend!r}")
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise SweepError(f"--workers must be a positive integer, got {workers!r}")


def _provenance(identity: SweepIdentity, command: str | None) -> Provenance:
    return Provenance(
        fingerprint=identity.sweep_digest,
        components=dict(identity.shared),
        git=git_revision(),
        versions=versions(),
        command=command or "(library call)",
    )


def _skip(done: dict[Key, dict[str, Any]], retry_errors: bool) -> Callable[[Key], bool]:
    def skip(key: Key) -> bool:
        rec = done.get(key)
        return rec is not None and (not retry_errors or rec.get("status") == "ok")

    return skip


def run_sweep(
    sweep: SweepConfig,
    out: str | Path,
    *,
    backend: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
    retry_errors: bool = False,
    fresh: bool = False,
    progress: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
    command: str | None = None,
) -> SweepResult:
    """Preflight, then run (or resume) a sweep into ``out`` (episodes.jsonl, sweep.json).

    Args:
        sweep: the parsed sweep.
        out: output directory (created); locked exclusively while this runs.
        backend: ``local`` (in-process, or a spawn process pool when ``workers > 1``) or
            ``ray`` (``ray.init(address=...)`` with ``ray_address`` or ``RAY_ADDRESS``,
            else a local Ray with ``num_cpus=workers``).
        workers: parallel episodes.
        retry_errors: re-run keys whose record is an error.
        fresh: move the outputs already in ``out`` to ``out/previous/<time>/`` first
            (instead of refusing records of another configuration).
        progress: report the phases (preflight, episodes with errors and ETA) to the
            sink installed with :func:`thor_sim.progress.reporting` (the CLI's rich
            bars on stderr); False: report nothing even when one is installed.
        on_record: called with each new record (after it is on disk).
        command: the command line, for the provenance.

    Raises:
        SweepError: a bad sweep, ``out``, lock held or records of another configuration
            (nothing has run).
        SweepInterrupted: SIGINT/SIGTERM; the records so far are on disk.
    """
    _validate_backend(backend, workers)
    with signals_raise(), contextlib.ExitStack() as stack:  # before the preflight: plugin code
        stack.enter_context(checked_by_caller())  # the preflight warns per in-sample cell
        if not progress:
            stack.enter_context(reporting(None))
        return _run(
            sweep,
            Path(out),
            backend=backend,
            workers=workers,
            ray_address=ray_address,
            retry_errors=retry_errors,
            fresh=fresh,
            on_record=on_record,
            command=command,
        )


def _run(
    sweep: SweepConfig,
    out: Path,
    *,
    backend: str,
    workers: int,
    ray_address: str | None,
    retry_errors: bool,
    fresh: bool,
    on_record: Callable[[dict[str, Any]], None] | None,
    command: str | None,
) -> SweepResult:
    """:func:`run_sweep` once its signal handler is installed."""
    check_out_dir(out)
    with phase("preflight"):
        identity = preflight(sweep)
    make_out_dir(out)
    with OutputLock(out):
        moved = move_to_previous(out, OUTPUT_FILES) if fresh else None
        episodes_path = out / EPISODES_FILE
        repair_torn_tail(episodes_path)
        done = check_records(sweep, identity, out)
        provenance = _provenance(identity, command)
        save_manifest(
            out,
            identity,
            {"fingerprint": identity.sweep_digest, "sweep": sweep.source, "git": provenance.git},
        )
        skip = _skip(done, retry_errors)
        n_skipped = sum(1 for key in done if skip(key))
        n_todo = sweep.n_tasks - n_skipped
        if n_skipped:
            logger.info(
                "resuming: %d of %d episodes already in %s", n_skipped, sweep.n_tasks, episodes_path
            )
        n_run = n_errors = 0
        appender = Appender(episodes_path)
        try:
            with (
                phase("episodes", total=n_todo, errors=0) as episodes,
                contextlib.closing(
                    stream(
                        sweep.iter_tasks(skip), backend if n_todo else "local", workers, ray_address
                    )
                ) as produced,
            ):
                try:
                    for raw in produced:
                        raw["fingerprint"] = identity.fingerprint(record_key(raw))
                        record = appender.write(raw)
                        n_run += 1
                        done[record_key(record)] = record
                        if on_record is not None:
                            on_record(record)
                        n_errors += record.get("status") != "ok"
                        episodes.advance(errors=n_errors)
                except SweepInterrupted as exc:
                    exc.n_done = n_run
                    raise
        finally:
            appender.close()
    order = sweep.order
    records = sorted(done.values(), key=lambda r: order(record_key(r)) or (0, 0, 0))
    return SweepResult(
        sweep=sweep,
        out=out,
        n_tasks=sweep.n_tasks,
        n_run=n_run,
        n_skipped=n_skipped,
        n_errors=sum(1 for r in records if r.get("status") != "ok"),
        records=records,
        summary=with_samples(summarise_records(sweep, records), identity.samples),
        identity=identity,
        provenance=provenance,
        files={"episodes": str(episodes_path)},
        moved_to=moved,
    )


@dataclass(frozen=True)
class CheckResult:
    """What :func:`check_sweep` found: the sweep resolves; how much a run would do;
    ``samples``: each cell's in-sample marks by its label (``predictor/policy[/variant]``)."""

    n_tasks: int
    n_resumable: int
    n_to_run: int
    fingerprint: str
    samples: dict[str, dict[str, str]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """JSON-able view."""
        return {
            "n_tasks": self.n_tasks,
            "n_resumable": self.n_resumable,
            "n_to_run": self.n_to_run,
            "fingerprint": self.fingerprint,
            "samples": self.samples,
        }


def check_sweep(
    sweep: SweepConfig,
    out: str | Path | None = None,
    *,
    backend: str = "local",
    workers: int = 1,
    retry_errors: bool = False,
    fresh: bool = False,
) -> CheckResult:
    """The preflight of :func:`run_sweep` without running or writing anything: resolves
    the sweep and, when ``out`` holds records, checks their fingerprints."""
    _validate_backend(backend, workers)
    done: dict[Key, dict[str, Any]] = {}
    if out is not None:
        check_out_dir(Path(out))
    with signals_raise(), phase("preflight"), checked_by_caller():  # runs plugin code
        identity = preflight(sweep)
    if out is not None and not fresh and (Path(out) / EPISODES_FILE).is_file():
        done = check_records(sweep, identity, Path(out))
    skip = _skip(done, retry_errors)
    n_resumable = sum(1 for key in done if skip(key))
    return CheckResult(
        n_tasks=sweep.n_tasks,
        n_resumable=n_resumable,
        n_to_run=sweep.n_tasks - n_resumable,
        fingerprint=identity.sweep_digest,
        samples={
            "/".join(x for x in cell if x): s.columns() for cell, s in identity.samples.items()
        },
    )
