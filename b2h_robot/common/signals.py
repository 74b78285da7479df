"""Signals that stop a long command as Ctrl-C does.

``kill``, ``timeout``, a job scheduler or a closed terminal send SIGTERM or SIGHUP, whose default action kills the
process at once: a file being written is left half-written beside its temporary, a folder made for the output stays
behind.  Inside :func:`signals_interrupt` those signals raise ``KeyboardInterrupt`` instead, so the command's own
Ctrl-C handling (temporaries removed, recordings closed, exit 130) runs for them too.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["signals_interrupt"]


def _interrupt(_signum: int, _frame: object) -> None:
    raise KeyboardInterrupt


@contextmanager
def signals_interrupt(*signums: int) -> Iterator[None]:
    """While the body runs, each of ``signums`` (default: SIGTERM) raises ``KeyboardInterrupt`` in the main thread,
    as Ctrl-C does; the handlers before are put back afterwards (a command called in-process leaves its caller's
    handlers as they were).  Outside the main thread, where no handler can be installed, nothing is changed."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.signal(s, _interrupt) for s in (signums or (signal.SIGTERM,))}
    try:
        yield
    finally:
        for s, handler in before.items():
            signal.signal(s, handler)
