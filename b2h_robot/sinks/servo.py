"""The servo-bus sink shared by ``dynamixel:`` and ``feetech:`` URIs (see those modules).

URI: ``SCHEME:PORT?hand=PROFILE[&baud=N][&read_every=N][&policy=hold|limp|reboot][&latency_ms=X]
[&retries_per_tick=N][&reconnect_s=X][&fast=0|1][&allow_missing=0|1][&configure=0|1][&out_of_limits=refuse|ramp]
[&ramp_speed=RAD_S]``

The sink consumes ``NodeFrame.robot[PROFILE]`` (already through the node's safety stage) and hands it to
a :class:`~b2h_robot.bus.hand_bus.HandBus`, which clamps again, rate-limits with the time the Sync Write
goes out (not the frame's pose time stamp), converts through the profile's calibration and sends one
Sync Write per frame.  A frame without a command for this hand re-sends
the last command (counted as ``frames_without_command``), so the servos always get exactly one goal
packet per tick.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from b2h_robot.bus.hand_bus import BusOptions, HandBus
from b2h_robot.bus.port import BusError
from b2h_robot.common.uri import UriError, parse_uri
from b2h_robot.sinks.base import NodeFrame, Sink

URI_PARAMS: dict[str, tuple[type, Any]] = {
    "hand": (str, None),
    "baud": (int, None),
    "read_every": (int, 3),
    "policy": (str, "hold"),
    "latency_ms": (float, 16.0),
    "retries_per_tick": (int, 2),
    "reconnect_s": (float, 0.5),
    "fast": (str, "auto"),
    "allow_missing": (bool, False),
    "configure": (bool, True),
    "out_of_limits": (str, "refuse"),
    "ramp_speed": (float, 0.3),
}


class ServoBusSink(Sink):
    """A robot hand on a servo bus, as a node sink."""

    def __init__(self, profile, port: str, *, baud: int | None = None, options: BusOptions | None = None,
                 scheme: str = "servo", clock=None):  # fmt: skip
        """``clock``: the bus's send-time clock (default ``time.monotonic``; see :class:`HandBus`)."""
        self.profile = profile
        self.hand = profile.name
        self.name = f"{scheme}:{profile.name}"
        kw = {} if clock is None else {"clock": clock}
        self.bus = HandBus(profile, port, baud=baud, options=options, **kw)
        self.frames = 0
        self.frames_without_command = 0
        self._last_q: np.ndarray | None = None
        self._opened = False
        self._closed = False

    def bind_stop_event(self, event) -> None:
        """The node's stop request (a ``threading.Event``; Ctrl-C / SIGTERM set it): servos being eased into
        range at :meth:`open` stop there (torque off) as soon as it is set, instead of the stop waiting out the
        ease-in."""
        self.bus.stop_event = event

    def open(self) -> None:
        self.bus.open()
        self._opened = True

    def write(self, frame: NodeFrame) -> None:
        if not self._opened:
            self.open()
        self.frames += 1
        cmd = frame.robot.get(self.hand)
        if cmd is None:
            self.frames_without_command += 1
            if self._last_q is None:
                q = self.profile.rest_rad
            else:
                q = self._last_q
        else:
            if tuple(cmd.joint_names) != tuple(self.profile.joint_names):
                raise ValueError(f"{self.name}: command joints {cmd.joint_names} do not match the profile's "
                                 f"{self.profile.joint_names}")  # fmt: skip
            q = cmd.q_rad
        self._last_q = np.asarray(q, dtype=np.float64)
        self.bus.command(self._last_q)  # limited by the time it goes out: frame.t_s is the pose's time stamp

    def go_rest(self) -> None:
        """To the rest pose within the caps.  With the port lost, it is waited for a moment
        (``BusOptions.shutdown_reconnect_s``); if it does not come back, :class:`BusError` names the port: the
        rest pose could not be sent (and :meth:`close` then reports that torque off could not be either)."""
        if not self._opened or self._closed:
            return
        if not self.bus.connected and not self.bus.reconnect_for():
            raise BusError(f"{self.bus.path}: the port is gone (unplugged?): the rest pose could not be sent")
        self.bus.go_rest()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._opened:
            self.bus.close()

    def metrics(self) -> dict[str, Any]:
        m = self.bus.metrics()
        m["frames"] = self.frames
        m["frames_without_command"] = self.frames_without_command
        return m


def sink_from_uri(uri: str, scheme: str, protocols: tuple[str, ...]) -> ServoBusSink:
    from b2h_robot.profiles import load_hand_profile

    parsed = parse_uri(uri, scheme, URI_PARAMS)
    p = parsed.params
    port = parsed.rest
    if not port:
        raise UriError(f"{uri}: no serial port; expected {scheme}:PORT?hand=PROFILE")
    if not p["hand"]:
        raise UriError(f"{uri}: parameter 'hand' is required (a hand profile name such as leap_right)")
    if p["baud"] is not None and p["baud"] <= 0:  # 0 is a hang-up on a real tty, not a rate
        raise UriError(f"{uri}: parameter 'baud' must be a positive rate in bit/s, got {p['baud']}")
    profile = load_hand_profile(p["hand"])
    if profile.bus.protocol not in protocols:
        raise UriError(f"{uri}: hand {profile.name!r} uses bus protocol {profile.bus.protocol!r}; "
                       f"the {scheme!r} sink drives {list(protocols)}")  # fmt: skip
    if p["baud"] is not None:  # a rate the servos cannot be set to: refused now (exit 2), not by the SDK at open
        from b2h_robot.bus.family import family

        rates = sorted(family(profile.bus.protocol).baud_codes.values())
        if p["baud"] not in rates:
            raise UriError(f"{uri}: parameter 'baud' {p['baud']} is not a rate {profile.bus.protocol} servos run at; "
                           f"choose from {rates}")  # fmt: skip
    fast = {"auto": None, "1": True, "true": True, "0": False, "false": False}.get(str(p["fast"]).lower(), "bad")
    if fast == "bad":
        raise UriError(f"{uri}: parameter 'fast' must be auto, 0 or 1, got {p['fast']!r}")
    try:
        options = BusOptions(read_every=p["read_every"], fault_policy=p["policy"], latency_ms=p["latency_ms"],
                             retries_per_tick=p["retries_per_tick"], reconnect_interval_s=p["reconnect_s"],
                             fast_sync_read=fast, allow_missing=p["allow_missing"],
                             configure=p["configure"], out_of_limits=p["out_of_limits"],
                             ramp_speed_rad_s=p["ramp_speed"])  # fmt: skip
    except ValueError as e:
        raise UriError(f"{uri}: {e}") from None
    return ServoBusSink(profile, port, baud=p["baud"], options=options, scheme=scheme)
