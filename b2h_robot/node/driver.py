"""What the node loop needs of a driver: the :class:`Driver` interface.

A driver produces one pose per tick.  The two in :mod:`b2h_robot.node.loop` are ``StreamDriver`` (a
live or replayed source through streaming inference) and ``PlannedDriver`` (a known trajectory with
full-context hands); a new one implements this interface and :class:`~b2h_robot.node.loop.Node` runs it.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

if TYPE_CHECKING:
    from pathlib import Path

    from b2h_robot.node.metrics import NodeMetrics
    from b2h_robot.node.stream import StreamOutput

__all__ = ["Driver"]


@runtime_checkable
class Driver(Protocol):
    """One pose per tick, for the node loop.

    Paced drivers run on the wall clock (``poll`` then ``tick``, woken by ``fileno``); unpaced ones run on
    virtual time (``first_time``, then ``advance_to`` each tick's time until ``exhausted``).
    """

    kind: str  # "stream" | "planned", in logs and metrics
    name: str | None  # what feeds it (the source's name), in logs

    @property
    def paced(self) -> bool:
        """True: real time; False: virtual time, as fast as the CPU allows."""
        ...

    @property
    def metrics(self) -> NodeMetrics | None:
        """The metrics the driver already fills (streaming inference's), or None: the node makes its own."""
        ...

    def open(self) -> None: ...

    def close(self) -> None: ...

    def fileno(self) -> int | None:
        """A descriptor that turns readable when input arrives, or None."""
        ...

    def poll(self) -> int:
        """Paced: take the input that arrived; returns how many frames were accepted."""
        ...

    def first_time(self) -> float | None:
        """Unpaced: the time of the first input (None: there is none)."""
        ...

    def file_paths(self) -> tuple[list[tuple[str, Path]], list[tuple[str, Path]]]:
        """The files it reads and writes, ``(what, path)`` pairs (its source's: a replayed clip, an arm profile, a
        calibration to write), checked by ``b2h-robot run`` against the run's other outputs before it starts."""
        ...

    def advance_to(self, t: float) -> int:
        """Unpaced: take the input up to time ``t``; returns how many frames were accepted."""
        ...

    @property
    def exhausted(self) -> bool:
        """No more input will come."""
        ...

    @property
    def last_arrival_s(self) -> float | None:
        """Node-clock arrival time of the newest input, or None (no input, or no input stream)."""
        ...

    @property
    def last_input_s(self) -> float | None:
        """Time of the newest input sample held, which the poses may still reach; None when nothing is held."""
        ...

    def tick(self, now: float) -> StreamOutput:
        """The pose at node time ``now``."""
        ...

    def after_tick(self) -> None:
        """Work after the frame went out (start an inference that is due)."""
        ...

    def request_calibration(self) -> bool:
        """Ask the input for a calibration from its next frame; False when it has none."""
        ...

    def counters(self) -> dict[str, Any]:
        """Received / accepted / rejected counts of the input."""
        ...

    def ood_summary(self) -> dict[str, Any]:
        """The out-of-distribution prior's state (status, unfamiliarity), or {} where the driver has none."""
        ...
