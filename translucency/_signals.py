"""SIGTERM (``kill PID``) as an exception, remembered: a library that runs Python callbacks (Dr.Jit's
custom differentiable operations, which every inverse-rendering step goes through) turns an
exception raised inside one into its own ``RuntimeError``, so the command line would print a
traceback instead of its one "terminated" line, and a run's record would say ``RuntimeError``.
The handler therefore also notes the signal, and the callers ask :func:`sigterm_received`."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Any, Iterator

__all__ = ["Terminated", "note_sigterm", "on_sigterm", "sigterm_received", "sigterm_raises"]

_received: list[int] = []


class Terminated(BaseException):
    """SIGTERM as an exception, so that a command ends through its ``finally`` blocks: its output
    locks are removed and what it wrote stays resumable."""


def note_sigterm(signum: int) -> None:
    """Remember that SIGTERM arrived (for a handler that raises an exception of its own)."""
    _received.append(signum)


def on_sigterm(signum: int, frame: Any) -> None:
    """The SIGTERM handler: note the signal, then raise :class:`Terminated`."""
    note_sigterm(signum)
    raise Terminated(signum)


def sigterm_received() -> bool:
    """Whether SIGTERM arrived since :func:`sigterm_raises` was entered (whatever became of its exception)."""
    return bool(_received)


@contextlib.contextmanager
def sigterm_raises() -> Iterator[None]:
    """Within the block SIGTERM raises :class:`Terminated` and is noted (main thread only: elsewhere
    a handler cannot be set, and the block runs as it is); the previous handler is restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _received.clear()
    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
