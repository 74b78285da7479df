"""Signals that stop a long command as Ctrl-C does.

``kill``, ``timeout``, a job scheduler or a closed terminal send SIGTERM or SIGHUP, whose default action kills the
process at once: a file being written is left half-written beside its temporary, a folder made for the output stays
behind.  Inside :func:`signals_interrupt` those signals raise ``KeyboardInterrupt`` instead, so the command's own
Ctrl-C handling (temporaries removed, recordings closed, exit 130) runs for them too.  Once a command has finished,
:func:`ignore_signals_while_exiting` keeps a late one from changing the exit status.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

__all__ = ["ignore_signals_while_exiting", "signals_interrupt"]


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


def ignore_signals_while_exiting() -> None:
    """Once the command has finished (a node stopped cleanly, its recordings written), a Ctrl-C or SIGTERM must not
    turn the exit status into 130 / 143: while the interpreter shuts down (tens of milliseconds with MuJoCo and
    onnxruntime loaded) Python has put the default action back on the signals it handled, so a second Ctrl-C shortly
    after the first killed the process after its clean stop.  Ignored signals stay ignored through that shutdown."""
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_IGN)
