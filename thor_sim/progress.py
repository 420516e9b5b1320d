"""Progress of long phases: a reporting API for library code and a rich renderer.

Library code never prints. It opens named *phases* on the current sink, which the caller
installs with :func:`reporting` (the CLI installs a :class:`RichProgress` on stderr;
without one, a phase shows nothing and costs a few attribute look-ups)::

    from thor_sim.progress import phase

    with phase("html", total=len(episodes)) as html:  # a bar "html 0/12"
        for episode in episodes:
            ...
            html.advance()

    step = phase("plots", total=3)  # or without a block: finish it with done()
    ...; step.advance()
    step.done()

A phase without ``total`` shows a pulsing bar and its elapsed time. Keyword fields are
shown beside the bar (``errors 0``, ``return 12.30``; None ones are left out); the field
``eta`` (seconds, or None when unknown) replaces rich's speed-based estimate, and
``eta_floor`` true marks it as a lower bound (shown as ``>0:01:23``); the field
``total`` changes the phase's total (work that turned out smaller, e.g. an episode that
ended early). Starting a phase whose name is already shown replaces that line.
Reporting never touches a random generator or the order of work.

Python callers get the bars with::

    from thor_sim.progress import RichProgress, reporting

    with reporting(RichProgress()):
        result = run_sweep(sweep, "runs/x")
        write_report(result)
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from contextvars import ContextVar
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class ProgressSink(Protocol):
    """Receives phase events (all in the calling thread, in order)."""

    def start(self, name: str, total: float | None, fields: Mapping[str, Any]) -> None:
        """Phase ``name`` began; ``total`` units of work (None: unknown)."""

    def update(self, name: str, completed: float, fields: Mapping[str, Any]) -> None:
        """``completed`` units of phase ``name`` are done; ``fields`` changed."""

    def finish(self, name: str) -> None:
        """Phase ``name`` ended."""


_SINK: ContextVar[ProgressSink | None] = ContextVar("thor_sim_progress_sink", default=None)


@contextlib.contextmanager
def reporting(sink: ProgressSink | None) -> Iterator[ProgressSink | None]:
    """Send the phases opened inside the block to ``sink`` (None: show nothing). A sink
    with a ``close()`` method (like :class:`RichProgress`) is closed at the end."""
    token = _SINK.set(sink)
    try:
        yield sink
    finally:
        _SINK.reset(token)
        close = getattr(sink, "close", None)
        if close is not None:
            close()


def current_sink() -> ProgressSink | None:
    """The sink :func:`phase` reports to (None: nothing is shown)."""
    return _SINK.get()


class Phase:
    """One running phase (see the module); ``completed`` counts units done."""

    def __init__(
        self, name: str, total: float | None = None, *, sink: ProgressSink | None, **fields: Any
    ) -> None:
        self.name = name
        self.total = total
        self.completed: float = 0
        self._sink = sink
        self._open = True
        if sink is not None:
            sink.start(name, total, fields)

    def advance(self, n: float = 1, **fields: Any) -> None:
        """``n`` more units are done (and ``fields`` changed)."""
        self.update(completed=self.completed + n, **fields)

    def update(self, *, completed: float | None = None, **fields: Any) -> None:
        """Set the units done and/or fields (``total=n``: the phase's total is now n)."""
        if completed is not None:
            self.completed = completed
        if self._sink is not None and self._open:
            self._sink.update(self.name, self.completed, fields)

    def done(self) -> None:
        """End the phase (again: nothing)."""
        if self._open and self._sink is not None:
            self._sink.finish(self.name)
        self._open = False

    def fail(self) -> None:
        """End the phase by an error: a sink with a ``fail(name)`` method is told so (a
        failed phase is never drawn as a full bar); other sinks see :meth:`done`."""
        if self._open and self._sink is not None:
            getattr(self._sink, "fail", self._sink.finish)(self.name)
        self._open = False

    def __enter__(self) -> Phase:
        return self

    def __exit__(self, exc_type: Any, *exc: Any) -> None:
        if exc_type is None:
            self.done()
        else:
            self.fail()


def phase(name: str, total: float | None = None, **fields: Any) -> Phase:
    """Start phase ``name`` on the current sink (see the module)."""
    return Phase(name, total, sink=_SINK.get(), **fields)


def format_seconds(seconds: float, *, up: bool = True) -> str:
    """``h:mm:ss`` of a duration (negative as 0), rounded up to the second (an ETA) or
    down (``up`` false: an elapsed time)."""
    s = max(0, int(-(-seconds // 1)) if up else int(seconds // 1))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"


def format_fields(fields: Mapping[str, Any]) -> str:
    """``name value`` pairs of the known fields (not ``eta``/``eta_floor``/``total``, not None);
    ``_`` in a name shown as a space, floats with two decimals."""
    parts = []
    for key, value in fields.items():
        if key in ("eta", "eta_floor", "total") or value is None:
            continue
        text = f"{value:.2f}" if isinstance(value, float) else str(value)
        parts.append(f"{key.replace('_', ' ')} {text}")
    return "  ".join(parts)


class RichProgress:
    """A :class:`ProgressSink` drawing one rich bar per phase on ``console`` (default:
    stderr). On a terminal the bars update live; elsewhere (a log file, a captured
    stream) each phase prints one line when it starts and its final line when it ends."""

    def __init__(self, console: Any = None) -> None:
        from rich.console import Console
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            ProgressColumn,
            TextColumn,
        )
        from rich.text import Text

        class EtaColumn(ProgressColumn):
            """The phase's ``eta`` field, else rich's speed-based estimate."""

            def render(self, task: Any) -> Text:
                if task.stop_time is not None:
                    return Text("")
                if "eta" in task.fields:  # shown until the phase ends, even at 100 %
                    eta = task.fields["eta"]
                    if eta is None:
                        return Text("ETA ?")
                    floor = ">" if task.fields.get("eta_floor") else ""
                    return Text(f"ETA {floor}{format_seconds(eta)}")
                if task.finished or task.total is None or task.time_remaining is None:
                    return Text("")
                return Text(f"ETA {format_seconds(task.time_remaining)}")

        class ElapsedColumn(ProgressColumn):
            """Seconds from the phase's start to now or to its end (not to 100 %)."""

            def render(self, task: Any) -> Text:
                return Text(format_seconds(task.elapsed or 0.0, up=False), style="progress.elapsed")

        class CountColumn(MofNCompleteColumn):
            def render(self, task: Any) -> Text:
                return super().render(task) if task.fields["_counted"] else Text("")

        self.console = console if console is not None else Console(stderr=True)
        self._live = self.console.is_terminal
        self._progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            CountColumn(),
            ElapsedColumn(),
            EtaColumn(),
            TextColumn("{task.fields[_text]}"),
            console=self.console,
            auto_refresh=self._live,
        )
        self._tasks: dict[str, Any] = {}
        self._fields: dict[str, dict[str, Any]] = {}
        self._started = False

    def start(self, name: str, total: float | None, fields: Mapping[str, Any]) -> None:
        """Add (or replace) the bar of phase ``name``."""
        if name in self._tasks:
            self._progress.remove_task(self._tasks.pop(name))
        if self._live and not self._started:
            self._progress.start()
            self._started = True
        self._fields[name] = dict(fields)
        self._tasks[name] = self._progress.add_task(
            name, total=total, _text=format_fields(fields), _counted=total is not None, **fields
        )
        if not self._live:
            what = f" ({total:g} to do)" if total is not None else ""
            self.console.print(f"{name}{what} ...", highlight=False)

    def update(self, name: str, completed: float, fields: Mapping[str, Any]) -> None:
        """Move the bar of phase ``name``."""
        if name not in self._tasks:
            return
        shown = self._fields[name]
        shown.update(fields)
        if "total" in fields:  # rich's own total (a keyword of Progress.update)
            self._progress.update(self._tasks[name], _counted=fields["total"] is not None)
        self._progress.update(
            self._tasks[name], completed=completed, _text=format_fields(shown), **fields
        )

    def finish(self, name: str) -> None:
        """Stop the clock of phase ``name``; its line stays."""
        task_id = self._tasks.get(name)
        if task_id is None:
            return
        task = self._progress.tasks[[t.id for t in self._progress.tasks].index(task_id)]
        if task.total is None:  # a full bar: the phase ended
            self._progress.update(task_id, total=1, completed=1)
        self._progress.stop_task(task_id)
        if not self._live:
            self.console.print(self._progress.make_tasks_table([task]))

    def fail(self, name: str) -> None:
        """Phase ``name`` ended by an error: its bar is removed (the error says the rest);
        off a terminal nothing more is printed."""
        task_id = self._tasks.pop(name, None)
        if task_id is not None:
            self._progress.remove_task(task_id)
            self._fields.pop(name, None)

    def close(self) -> None:
        """Stop the live display (the lines stay on a terminal)."""
        if self._started:
            self._progress.stop()
            self._started = False
