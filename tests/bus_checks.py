"""What crossed the virtual bus, read from the emulator's packet log or the bus's goal log (shared by the bring-up
and safety tests), and the frames they feed a servo sink."""

from __future__ import annotations

import numpy as np

from b2h_robot.sinks.base import NodeFrame, RobotCommand

#: Torque-enable register per protocol (Dynamixel X series 64; Feetech STS/SCS 40).
TORQUE_ADDR = {"dynamixel": 64, "feetech-sts": 40, "feetech-scs": 40}


def torque_on_writes(emu, protocol: str) -> int:
    """Writes of torque enable = 1 that crossed the wire (unicast writes and sync writes)."""
    addr = TORQUE_ADDR[protocol]
    n = 0
    for _t, name, _pid, params in emu.stats.log:
        if name == "write":
            a, data = (params[0] | params[1] << 8, params[2:]) if protocol == "dynamixel" else (params[0], params[1:])
            n += a == addr and data[:1] == b"\x01"
    return n


def frame(profile, q, t_s: float = 0.0, seq: int = 0) -> NodeFrame:
    """A node frame carrying the joint command ``q`` (rad) for ``profile``'s hand."""
    cmd = RobotCommand(profile.name, profile.joint_names, np.asarray(q, dtype=np.float64), t_s)
    return NodeFrame(seq=seq, t_s=t_s, arms_aa=np.zeros((6, 3)), hands_aa=np.zeros((2, 16, 3)),
                     robot={profile.name: cmd})  # fmt: skip


def cap_violations(profile, goal_log, *, tick_slack: float, max_dt_s: float | None = None) -> list:
    """Every tick's goal packet (``HandBus.goal_log``: the bus's send times) that moves a servo faster than the caps
    allow since that servo's previous goal (a tick or a hold, which sets its goal to where it is and so starts a new
    stretch): per actuator ``|C| @ cap`` in ticks/s, times the time between the two packets (at most ``max_dt_s``,
    the bus's own ``max_step_dt_s``, when given), plus ``tick_slack`` ticks of rounding.  Entries:
    ``(servo id, "previous kind->tick", previous goal, goal, ms between)``."""
    tpr = np.array([a.ticks_per_turn for a in profile.actuators]) / (2 * np.pi)
    cap = np.abs(profile._coupling) @ np.asarray(profile.velocity_cap_rad_s) * tpr
    ids = [a.id for a in profile.actuators]
    last: dict[int, tuple[float, int, str]] = {}
    bad = []
    for t, kind, g in goal_log:
        for j, sid in enumerate(ids):
            if sid not in g:
                continue
            if kind == "tick" and sid in last:
                t0, v0, k0 = last[sid]
                dt = t - t0 if max_dt_s is None else min(t - t0, max_dt_s)
                if abs(g[sid] - v0) > cap[j] * dt + tick_slack:
                    bad.append((sid, f"{k0}->{kind}", v0, g[sid], round((t - t0) * 1e3, 1)))
            last[sid] = (t, g[sid], kind)
    return bad
