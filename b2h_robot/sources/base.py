"""The one interface every source implements: timestamped canonical arm frames, never blocking.

A source is polled by the node loop once per tick; ``poll()`` returns whatever arrived since the
last call (possibly nothing) and must never block.  Every source counts what it received, accepted
and rejected (by reason), so a bad sender is visible in the node's metrics instead of in its output.
"""

from __future__ import annotations

import math
import time
from abc import ABC, abstractmethod
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

#: The largest joint angle or axis-angle component a source accepts, radians (about 160 turns).  Beyond it a
#: value is a sender's bug, not a pose, and rotations of it lose their precision (rejected as ``out_of_range``).
MAX_ABS_ANGLE_RAD = 1000.0
#: The largest sender time a source accepts, in seconds either side of the sender clock's origin (about 317 years: a
#: Unix time in seconds fits, with float64 steps of 2 us); beyond it the node's clock mapping loses the ticks (1e308
#: took a recording's times to -39351 s).  UDP's ``t`` and VMC's ``/VMC/Ext/T`` beyond it are ``bad_t`` /
#: ``bad_time``.
MAX_ABS_T_S = 1e10


def angle_reject_reason(x: object) -> str | None:
    """Why a received angle (radians) is refused: ``"non_finite"`` (NaN, inf, an integer too large for a float),
    ``"out_of_range"`` (beyond :data:`MAX_ABS_ANGLE_RAD`); None for a usable one.  The caller checks the type."""
    try:
        f = float(x)  # type: ignore[arg-type]
    except OverflowError:
        return "non_finite"
    if not math.isfinite(f):
        return "non_finite"
    return "out_of_range" if abs(f) > MAX_ABS_ANGLE_RAD else None


@dataclass(frozen=True)
class ArmFrame:
    """One pose of the six canonical arm joints (ARM_JOINTS order), axis-angle, radians."""

    t_s: float  # the sample's timestamp in seconds (sender clock if it sends one, else arrival)
    arms_aa: np.ndarray  # (6, 3) float64
    t_arrival_s: float = field(default_factory=time.monotonic)  # time.monotonic() at arrival


@dataclass
class SourceCounters:
    received: int = 0
    accepted: int = 0
    rejected: Counter = field(default_factory=Counter)  # reason -> count: input refused (the node's ``dropped``)
    ignored: Counter = field(default_factory=Counter)  # reason -> count: parts of accepted input left unused

    def reject(self, reason: str) -> None:
        self.rejected[reason] += 1

    def ignore(self, reason: str) -> None:
        """Count a part of an accepted frame that was not used (a joint name the arm profile does not know): not a
        refused frame, so not in ``rejected`` or the node's ``dropped``."""
        self.ignored[reason] += 1

    def as_dict(self) -> dict[str, Any]:
        return {"received": self.received, "accepted": self.accepted, "rejected": dict(self.rejected),
                "ignored": dict(self.ignored)}  # fmt: skip


class Source(ABC):
    name: str = "source"

    def __init__(self) -> None:
        self.counters = SourceCounters()

    def open(self) -> None:  # noqa: B027 - optional hook
        """Bind sockets, open files. Called once before the first poll."""

    @abstractmethod
    def poll(self) -> list[ArmFrame]:
        """Frames that arrived since the last call, oldest first. Never blocks."""

    def fileno(self) -> int | None:
        """A descriptor that turns readable when input arrives (the loop can wake on it), or None."""
        return None

    @property
    def paced(self) -> bool:
        """False for a source on virtual time (a replay at ``speed=0``: the loop runs as fast as it can)."""
        return True

    def request_calibration(self) -> bool:
        """Capture a calibration from the next frame (VMC: the T-pose); False when the source has none."""
        return False

    def input_paths(self) -> list[tuple[str, Path]]:
        """The files this source reads, ``(what, path)``: a run refuses outputs over them (``b2h-robot run``)."""
        return []

    def output_paths(self) -> list[tuple[str, Path]]:
        """The files this source writes, ``(what, path)``: checked against the run's inputs and other outputs."""
        return []

    @property
    def finished(self) -> bool:
        """True when a finite source (a replay without loop) has delivered everything."""
        return False

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release sockets and files. Safe to call twice."""
