"""The one interface every sink implements, and the frame the node hands to sinks.

The node loop produces one :class:`NodeFrame` per tick.  Robot-hand sinks (MuJoCo, Dynamixel,
Feetech, ROS 2) declare the hand profile they drive through :attr:`Sink.hand`; the node runs that
profile's retargeting and safety stage once per tick and puts the result in
``NodeFrame.robot[profile_name]``, so a sink only ever sees commands that already passed the safety
stage.  Sinks must not block the loop for long: a tick's budget at 60 Hz is 16.7 ms for everything.
A sink that limits velocity again (the servo-bus sink does) must do it with the time its command goes
out, not ``NodeFrame.t_s``: that is the emitted pose's time stamp, which advances at the source's rate.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.retarget.command import RobotCommand


@dataclass(frozen=True)
class NodeFrame:
    """Everything the node knows at one output tick."""

    seq: int  # tick counter, from 0
    t_s: float  # node clock (monotonic seconds since the node started) of the emitted pose
    arms_aa: np.ndarray  # (6, 3) canonical arm axis-angles at t_s
    hands_aa: np.ndarray  # (2, 16, 3) predicted human hands at t_s (left, right)
    robot: dict[str, RobotCommand] = field(default_factory=dict)
    status: str = "ok"  # "ok", "warmup", "stalled" (easing to rest), "resuming"
    t_in_s: float | None = None  # arrival time of the newest input frame that fed this tick
    unfamiliarity: float = 0.0  # out-of-distribution easing toward rest applied to hands_aa (0..1)


class Sink(ABC):
    """A consumer of node frames: a recorder, a simulated hand, a servo bus, a ROS 2 topic."""

    #: hand profile name this sink drives, or None for sinks that take the human pose only
    hand: str | None = None
    #: every hand profile a multi-hand sink drives (the two-hand MuJoCo scene); empty: just ``hand``
    hands: tuple[str, ...] = ()
    #: short name used in logs and metrics, e.g. "mujoco:leap_right"
    name: str = "sink"

    def set_rate(self, rate_hz: float) -> None:  # noqa: B027 - optional hook
        """The node's tick rate, told once before :meth:`open` (a simulator steps ``1 / rate_hz`` per frame)."""

    def open(self) -> None:  # noqa: B027 - optional hook
        """Acquire resources (ports, files, simulators). Called once before the first frame."""

    @abstractmethod
    def write(self, frame: NodeFrame) -> None:
        """Consume one frame. Must return quickly; raise only for unrecoverable errors."""

    def go_rest(self) -> None:  # noqa: B027 - optional hook
        """Move the hardware to its rest pose (called on shutdown and on faults)."""

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release resources (torque off, close files). Must be safe to call twice."""

    def output_paths(self) -> list[tuple[str, Path]]:
        """The files this sink writes, ``(what, path)``: a run refuses them over its inputs and each other."""
        return []

    def metrics(self) -> dict[str, Any]:
        """Counters and figures for ``--metrics-out``."""
        return {}
