"""The process's own interruption (SIGINT, SIGTERM), told apart from code that exits.

While :func:`signals_raise` is active (a sweep installs it before its preflight), the
handler of SIGINT and SIGTERM records the signal in a process-wide flag and raises
:class:`Interrupted`, a ``BaseException``: ``except Exception`` (an episode's error
handler, plugin code) does not catch it. Plugin code may still catch it, or raise
``KeyboardInterrupt`` or ``SystemExit`` itself; a boundary around plugin code therefore
asks the flag, not the exception type: :func:`raise_if_interrupted` turns whatever came
out into the interruption when a signal arrived, and otherwise the exception is the
plugin's doing (a user error or a failed episode, never an exit of thor-sim).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from types import FrameType
from typing import Final

SIGNALS: Final[tuple[signal.Signals, ...]] = (signal.SIGINT, signal.SIGTERM)

_received: list[int] = []
"""The signal number that arrived while :func:`signals_raise` was active (at most one)."""
_active: list[bool] = []


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived; ``signum`` is the signal, ``n_done`` what finished
    (episodes, for a sweep). Exit code ``128 + signum`` (130, 143)."""

    def __init__(self, signum: int, n_done: int = 0) -> None:
        self.signum = signum
        self.n_done = n_done
        super().__init__(f"interrupted by {signal.Signals(signum).name}")

    def __reduce__(self) -> tuple[type[Interrupted], tuple[int, int]]:
        return (type(self), (self.signum, self.n_done))


def received() -> int | None:
    """The signal that interrupted this process (None when none did)."""
    return _received[0] if _received else None


def raise_if_interrupted() -> None:
    """Raise :class:`Interrupted` when a signal arrived (whatever exception is being
    handled: plugin code may have caught or replaced the interruption)."""
    if _received:
        raise Interrupted(_received[0])


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """While active (main thread only; re-entrant), the first SIGINT or SIGTERM sets the
    flag and raises :class:`Interrupted`; repeats during the cleanup are ignored. The
    previous handlers are restored and the flag cleared on exit."""
    if threading.current_thread() is not threading.main_thread() or _active:
        yield
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if not _received:
            _received.append(signum)
            raise Interrupted(signum)

    _received.clear()
    old = {s: signal.signal(s, handler) for s in SIGNALS}
    _active.append(True)
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        _active.clear()
        _received.clear()
