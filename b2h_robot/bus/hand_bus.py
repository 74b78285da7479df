"""A robot hand on one servo bus: calibration through the hand profile, safety, faults, reconnection.

:class:`HandBus` is protocol-independent; it drives a :class:`b2h_robot.bus.port.ServoPort`.  Per tick
(:meth:`HandBus.command`):

1. joint targets are clamped to the profile's limits (again: the last line of defence) and rate-limited
   by its velocity caps from the last command (which matters after start-up and reconnection, when the
   last command is the hand's measured pose: the hand eases to the stream instead of jumping);
2. the profile's calibration turns them into goal ticks, clamped to each actuator's tick range;
3. exactly one Sync Write of goal positions goes out for all servos on the bus;
4. every ``read_every`` ticks one block read (Fast Sync Read, Sync Read, or sequential reads on SCS)
   fetches position, current/load, temperature, voltage and error bits; timeouts and corrupt replies
   are retried within ``retries_per_tick``; a servo that keeps missing is marked silent, left out of
   reads and pinged again now and then, and the others keep moving;
5. hardware errors (Dynamixel alert -> hardware error status; Feetech protection bits) are logged and
   handled by the fault policy: ``hold`` (report, keep going), ``limp`` (torque off on the whole bus,
   no more goals), ``reboot`` (reboot instruction on Dynamixel, torque cycle on Feetech, settings
   restored, goal = present position, torque on; escalates to limp after ``max_reboots``);
6. if the port disappears, every later tick is counted as dropped (never silently) and the bus tries to
   reopen it every ``reconnect_interval_s``; on success it re-checks models, reconfigures and resumes.

Velocity caps are applied with the time at which each Sync Write goes out (the bus's own clock), never the
time stamp of the pose it carries: a 20 fps source feeding a 60 Hz node repeats a pose stamp on two ticks
out of three, and limiting by stamps would let the third tick catch up three ticks' worth in one packet.

Bring-up (:meth:`HandBus.open`), each check with its own message, all before any torque is enabled:

1. every servo is pinged and its model number checked against the profile (every mismatch named);
2. its firmware is checked where the profile gives ``firmware_version``;
3. each servo's state block is read a few times on its own: replies that keep failing their CRC or
   checksum while the rest of the bus answers cleanly mean two servos answer on one ID;
4. each servo's input voltage is checked against its own min/max voltage limit registers;
5. the profile's register settings are applied (return delay 0, operating mode, gains, goal current),
   EEPROM registers only when they differ (read first) and with torque off (Feetech: lock register
   opened and closed around them);
6. present positions are read and placed against the joint limits (:mod:`b2h_robot.bus.limits`).  All
   servos reading the same raw value gets its own message.  A servo outside its limits by more than the
   profile's ``open_tolerance_rad`` makes the bus refuse (:class:`OutOfLimitsError` names every such
   servo and how to fix it) unless ``out_of_limits="ramp"``; a servo outside by less, or with the ramp
   option, is eased into range by the servo itself: its speed register (Dynamixel profile velocity,
   Feetech goal speed) is set to a slow stated speed, its goal to the nearest pose inside the limits,
   torque on, and the bus waits until it is inside, holds it there and restores the speed register;
7. every other servo: goal = present position (a hold write), then torque on.

Reboots, reconnects and revived servos go through step 6 and 7 again (without blocking: a servo being
eased in gets its target until it is inside, one too far out stays torque-off with the same message),
and the rate limiter restarts from their measured positions, so nothing jumps when they come back.
"""

from __future__ import annotations

import collections
import logging
import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from b2h_robot.bus.bringup import (
    BringUp,
    BringUpError,
    FirmwareMismatchError,
    GarbledRepliesError,
    ModelMismatchError,
    OutOfLimitsError,
    VoltageError,
)
from b2h_robot.bus.family import family
from b2h_robot.bus.limits import coupling_groups, tick_ranges
from b2h_robot.bus.port import BusError, CommError, PortLost, ServoPort, make_port
from b2h_robot.bus.tables import DXL_ERR_ALERT, EEPROM, ServoModel, model_by_name

__all__ = ["BringUpError", "BusOptions", "FirmwareMismatchError", "GarbledRepliesError", "HandBus",
           "ModelMismatchError", "OutOfLimitsError", "VoltageError"]

# Under the node's logger, so the node's --log-level and --log-format apply to bus events too.
log = logging.getLogger("b2h_robot.node.bus")

FAULT_POLICIES = ("hold", "limp", "reboot")
OUT_OF_LIMITS_POLICIES = ("refuse", "ramp")


@dataclass
class BusOptions:
    """How a :class:`HandBus` behaves. URI query parameters of the sinks map onto these fields."""

    read_every: int = 3  # ticks between state reads (1 = every tick)
    retries: int = 3  # retries of single transactions at bring-up and recovery (pings, register reads/writes)
    retries_per_tick: int = 2  # extra block-read attempts allowed per tick
    fault_policy: str = "hold"
    max_reboots: int = 3  # per servo, then the bus goes limp
    silent_after: int = 2  # consecutive missed reads -> servo marked silent
    reprobe_interval_s: float = 0.5  # ping one silent servo this often
    reconnect_interval_s: float = 0.5
    latency_ms: float = 16.0  # USB adapter latency used in reply timeouts (the SDKs assume 16 ms)
    fast_sync_read: bool | None = None  # None: when every servo's firmware has it (Dynamixel)
    allow_missing: bool = False  # open even if some servos do not answer
    configure: bool = True  # write the profile's register settings at open
    rest_duration_s: float = 3.0  # longest time go_rest may take
    shutdown_reconnect_s: float = 1.0  # at close, how long a lost port is waited for (rest and torque off need it)
    rate_limit_margin: float = 1.0  # velocity caps x this, in (0, 1]: below 1 the bus is stricter than the caps
    max_step_dt_s: float = 0.05  # a gap between two Sync Writes longer than this licenses no bigger step
    out_of_limits: str = "refuse"  # a servo outside its limits by more than the tolerance: refuse | ramp
    ramp_speed_rad_s: float = 0.3  # joint speed (rad/s) at which servos outside their limits are eased in

    def __post_init__(self) -> None:
        if self.fault_policy not in FAULT_POLICIES:
            raise ValueError(f"fault_policy: expected one of {FAULT_POLICIES}, got {self.fault_policy!r}")
        if self.out_of_limits not in OUT_OF_LIMITS_POLICIES:
            raise ValueError(f"out_of_limits: expected one of {OUT_OF_LIMITS_POLICIES}, got {self.out_of_limits!r}")
        if not 0.0 < self.rate_limit_margin <= 1.0:
            raise ValueError(f"rate_limit_margin: must be in (0, 1], got {self.rate_limit_margin}")
        for name in ("ramp_speed_rad_s", "max_step_dt_s"):
            v = getattr(self, name)
            if not (v > 0 and np.isfinite(v)):
                raise ValueError(f"{name}: must be a positive number, got {v!r}")
        for name in ("latency_ms", "reconnect_interval_s", "reprobe_interval_s", "rest_duration_s",
                     "shutdown_reconnect_s"):  # fmt: skip
            v = getattr(self, name)
            if not (v >= 0 and np.isfinite(v)):  # a negative latency made every reply time out at once
                raise ValueError(f"{name}: must be a number >= 0, got {v!r}")
        if self.read_every < 1:
            raise ValueError(f"read_every: must be >= 1, got {self.read_every}")
        for name in ("retries", "retries_per_tick", "max_reboots", "silent_after"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name}: must be >= 0, got {getattr(self, name)}")


@dataclass
class MotorStatus:
    id: int
    model: str
    position_ticks: int | None = None
    goal_ticks: int | None = None
    current_ma: float | None = None  # Dynamixel and STS
    load_permille: int | None = None  # Feetech
    temperature_c: int | None = None
    voltage_v: float | None = None
    error_bits: int = 0  # Dynamixel hardware error status / Feetech protection bits
    errors: tuple[str, ...] = ()
    silent: bool = False
    misses: int = 0
    reboots: int = 0
    t_read_s: float | None = None
    outside_rad: float | None = None  # how far outside its limits when last engaged (0: inside)
    ramp_target_ticks: int | None = None  # being eased into range toward this goal
    held_off: str | None = None  # why its torque is kept off (too far outside its limits), None if engaged


@dataclass
class BusCounters:
    ticks: int = 0
    goals_sent: int = 0  # ticks whose Sync Write went out
    dropped: dict = field(default_factory=lambda: {"disconnected": 0, "limp": 0, "error": 0})
    reads: int = 0
    reads_incomplete: int = 0  # block reads where some servo still had no data after the retries
    read_retries: int = 0
    clamped_joint: int = 0  # ticks where a joint target was outside the profile's limits
    clamped_rate: int = 0  # ticks where the rate limiter bit
    clamped_ticks: int = 0
    nonfinite: int = 0  # ticks whose input had NaN/inf (the last command was held)
    faults: dict = field(default_factory=dict)  # error name -> occurrences
    reboots: int = 0
    limp_events: int = 0
    silent_events: int = 0
    revived: int = 0
    disconnects: int = 0
    reconnects: int = 0
    eeprom_writes: int = 0
    hold_writes: int = 0  # extra goal Sync Writes of "hold the present position" (open, recovery, revival)
    ramps: int = 0  # servos eased into range by their own speed limit
    held_off: int = 0  # times a servo was left torque-off because it read too far outside its limits


class HandBus(BringUp):
    """One hand profile on one serial bus (bring-up checks and engaging servos: :class:`BringUp`)."""

    def __init__(self, profile, port: str | None = None, *, baud: int | None = None,
                 options: BusOptions | None = None, port_obj: ServoPort | None = None,
                 clock=time.monotonic):  # fmt: skip
        """``clock``: seconds, read when each Sync Write goes out; the velocity caps are applied with it."""
        if profile.sim_only or not profile.actuators:
            raise ValueError(f"{profile.name}: a simulation-only profile has no servo bus")
        self.profile = profile
        self.options = options or BusOptions()
        self.clock = clock
        self.protocol = profile.bus.protocol
        self.family = family(self.protocol)
        self.path = port or profile.bus.port
        if not self.path:
            raise ValueError(f"{profile.name}: no serial port given and the profile has no bus.port")
        if baud is not None and baud <= 0:  # 0 would have fallen back to the profile's rate without a word
            raise ValueError(f"baud: must be a positive rate in bit/s, got {baud}")
        self.baud = int(baud or profile.bus.baud)
        self.models: list[ServoModel] = []
        for a in profile.actuators:
            m = model_by_name(a.model)
            if m.name not in self.family.models:
                raise ValueError(f"{profile.name}: actuator {a.id} is a {m.name} ({m.protocol}), "
                                 f"but bus.protocol is {self.protocol!r}")  # fmt: skip
            if a.model_number is not None and a.model_number != m.number:
                raise ValueError(f"{profile.name}: actuator {a.id}: model_number {a.model_number} does not match "
                                 f"{m.name} ({m.number})")  # fmt: skip
            self.models.append(m)
        families = {m.table.family for m in self.models}
        if len(families) != 1:
            raise ValueError(f"{profile.name}: one bus must hold one servo family, got {sorted(families)}")
        self.table = self.models[0].table
        self.ids = [a.id for a in profile.actuators]
        self.port = port_obj or make_port(self.protocol, self.path, self.baud, retries=self.options.retries,
                                          latency_ms=self.options.latency_ms)  # fmt: skip
        self.counters = BusCounters()
        self.motors = [MotorStatus(a.id, m.name) for a, m in zip(profile.actuators, self.models, strict=True)]
        self.connected = False
        self.limp = False
        self.limp_reason: str | None = None
        self._tick_lo, self._tick_hi = tick_ranges(profile)
        self._groups = coupling_groups(profile)
        self._group_of = {i: g for g in self._groups for i in g}
        self._act_joints = [[profile.joint_names.index(j) for j in a.coupling] for a in profile.actuators]
        # joint speed -> servo speed: |dq_j/dt| <= sum_i |C+_ji| * v_servo, so v_servo = v / max_j sum_i |C+_ji|
        self._servo_speed_factor = 1.0 / float(np.abs(np.linalg.pinv(profile._coupling)).sum(1).max())
        self._q_last: np.ndarray | None = None
        # when each joint's last goal went out (one float after a tick's Sync Write of every servo; per joint after
        # a hold write of some of them): the next step of a joint is limited by the time since ITS last goal
        self._t_last: float | np.ndarray | None = None
        self._t_reconnect = 0.0
        self._t_probe = 0.0
        self._probe_rr = 0
        self._write_times: list[float] = []
        self._block = self._block_layout()
        self._opened_once = False
        self._shutdown_waited = False  # the lost port was already waited for once while shutting down
        self._closed = False  # close() ran (and reported what it could not send): a second close() is a no-op
        self._ramp_deadline: dict[int, float] = {}
        self._t_ramp0: dict[int, float] = {}
        self._ramp_prev: dict[int, int] = {}  # the last reading of each servo being eased in
        #: a ``threading.Event`` the node sets to stop (Ctrl-C): the ease-in at open checks it every step
        self.stop_event: Any = None
        #: every goal Sync Write that went out: (clock time, "tick" | "hold", {servo id: goal ticks}), newest last
        self.goal_log: collections.deque = collections.deque(maxlen=20000)

    # ================================================================== geometry & safety
    def safe_targets(self, q_rad: np.ndarray, t_s: float) -> np.ndarray:
        """Clamp to the limits, hold on non-finite input, rate-limit from the last command sent.

        ``t_s`` is the time this command goes out (the bus's clock); the step from the last command is at
        most ``velocity_cap_rad_s * rate_limit_margin * min(t_s - t_last, max_step_dt_s)``.
        """
        p = self.profile
        q = np.array(q_rad, dtype=np.float64).reshape(-1)
        if q.shape != (p.n_joints,):
            raise ValueError(f"{p.name}: q_rad: expected {p.n_joints} joints, got shape {np.shape(q_rad)}")
        if not np.all(np.isfinite(q)):
            self.counters.nonfinite += 1
            q = np.where(np.isfinite(q), q, self._q_last if self._q_last is not None else p.rest_rad)
        qc = np.clip(q, p.lower_rad, p.upper_rad)
        if np.any(qc != q):
            self.counters.clamped_joint += 1
        if self._q_last is not None:
            dt = 0.0 if self._t_last is None else np.clip(t_s - np.asarray(self._t_last, dtype=np.float64), 0.0,
                                                          self.options.max_step_dt_s)  # fmt: skip
            step = p.velocity_cap_rad_s * self.options.rate_limit_margin * dt
            ql = np.clip(qc, self._q_last - step, self._q_last + step)
            if np.any(ql != qc):
                self.counters.clamped_rate += 1
            qc = np.clip(ql, p.lower_rad, p.upper_rad)
        return qc

    def _frozen_joints(self) -> np.ndarray:
        """Joints whose servos are being eased into range or held off: they keep their last command."""
        mask = np.zeros(self.profile.n_joints, dtype=bool)
        for i, st in enumerate(self.motors):
            if st.ramp_target_ticks is not None or st.held_off:
                for k in self._group_of[i]:
                    mask[self._act_joints[k]] = True
        return mask

    def goal_ticks(self, q_rad: np.ndarray) -> np.ndarray:
        ticks = self.profile.actuator_ticks(q_rad)
        clipped = np.clip(ticks, self._tick_lo, self._tick_hi)
        if np.any(clipped != ticks):
            self.counters.clamped_ticks += 1
        return clipped

    # ================================================================== lifecycle
    def open(self) -> None:
        """Open the port, check the hand (models, firmware, replies, voltage, positions), configure, engage.

        Raises :class:`BringUpError` (with the servos named) before any torque is on when the hand is not
        fit to be engaged, :class:`BusError` for other bus failures.
        """
        self.port.open()
        try:
            self._bring_up(first=not self._opened_once)
            if not self._opened_once:
                self._wait_ramps()
        except BusError as e:
            if not isinstance(e, ModelMismatchError):  # never write to a servo of unknown make
                try:
                    self.torque_off()  # servos being eased in when the wait failed
                except BusError:
                    pass
            self.port.close()
            raise
        self._opened_once = True
        self.connected = True
        self._closed = self._shutdown_waited = False

    def _bring_up(self, *, first: bool) -> None:
        present = self._ping_all(first)
        self._check_firmware(present)
        self._check_replies(present)
        self._check_voltage(present)
        for i in present:
            self._configure(i)
        if self.limp:  # a limp hand stays limp across reconnects until resume()
            self.torque_off()
        else:
            self._engage(present, refuse=first)


    def _settings(self, i: int) -> dict[str, int]:
        a, m = self.profile.actuators[i], self.models[i]
        settings: dict[str, int] = {"return_delay_time": 0}
        fam = self.family
        if fam.goal_current_register is not None and a.current_limit_ma is not None:
            settings[fam.goal_current_register] = fam.goal_current_raw(a.current_limit_ma)
        for name, value in a.registers.items():
            reg = m.table[name]  # KeyError names the family and the known registers
            if not reg.writable:
                raise BusError(f"{self.profile.name}: actuator {a.id}: register {reg.name} is read-only")
            settings[reg.name] = int(value)
        settings.pop("torque_enable", None)
        settings.pop("goal_position", None)
        return settings

    def _configure(self, i: int) -> None:
        if not self.options.configure:
            return
        sid, m = self.ids[i], self.models[i]
        settings = self._settings(i)
        eeprom = {n: v for n, v in settings.items() if m.table[n].area == EEPROM}
        ram = {n: v for n, v in settings.items() if m.table[n].area != EEPROM}
        diffs = {n: v for n, v in eeprom.items() if self.port.read(sid, m, n) != v}
        if diffs:
            self.port.write(sid, m, "torque_enable", 0)
            self.family.unlock_eeprom(self.port, sid, m)
            try:
                for n, v in diffs.items():
                    log.info("%s: servo %d: EEPROM %s -> %d", self.path, sid, n, v)
                    self.port.write(sid, m, n, v)
                    self.counters.eeprom_writes += 1
            finally:
                self.family.lock_eeprom(self.port, sid, m)
        for n, v in ram.items():
            self.port.write(sid, m, n, v)


    def _send_goals(self, goals: dict[int, int], kind: str, t_s: float | None = None) -> float:
        """One Sync Write of goal positions; a "hold" (not a tick's command) is counted in hold_writes.

        Returns the bus-clock time it went out (what the rate limiter must restart from).
        """
        t = self.clock() if t_s is None else t_s
        self.port.sync_write(self.table, "goal_position", goals)
        self.goal_log.append((t, kind, goals))
        if kind == "hold":
            self.counters.hold_writes += 1
        return t

    def _restart_limiter(self, joints: list[int], q: np.ndarray, t_s: float) -> None:
        """After a hold write of some servos: their joints' last command is ``q`` (joints), sent at ``t_s``.

        Every goal Sync Write that is not a tick's (hold at engage, end of an ease-in, revival) must come
        through here, or the next tick's step would be licensed by the time since an older write.
        """
        n = self.profile.n_joints
        if self._q_last is None:
            self._q_last = np.array(q, dtype=np.float64).copy()
            self._t_last = np.full(n, t_s)
            return
        self._q_last = self._q_last.copy()
        self._q_last[joints] = q[joints]
        t_last = np.broadcast_to(np.asarray(t_s if self._t_last is None else self._t_last, dtype=np.float64), (n,))
        t_last = t_last.copy()
        t_last[joints] = t_s
        self._t_last = t_last

    def reconnect_for(self, seconds: float | None = None) -> bool:
        """At shutdown: the port was lost; try to reopen it for at most ``seconds`` (default
        ``options.shutdown_reconnect_s``), once per shutdown.  Returns whether the bus is connected."""
        if self.connected or not self._opened_once or self._shutdown_waited:
            return self.connected
        self._shutdown_waited = True
        deadline = time.monotonic() + (self.options.shutdown_reconnect_s if seconds is None else seconds)
        while True:
            self._t_reconnect = -np.inf  # try now
            self._maybe_reconnect()
            if self.connected or time.monotonic() >= deadline:
                return self.connected
            time.sleep(min(0.1, max(0.0, deadline - time.monotonic())))

    def close(self) -> None:
        """Move to rest, torque off, close the port. Safe to call twice.

        Raises :class:`BusError` naming the port when torque off could not be sent (the port was lost and did
        not come back within ``options.shutdown_reconnect_s``, or the write failed): the servos may still be
        torque-on, holding their last goals, and the caller must not report a clean stop.
        """
        if self._closed:
            self.port.close()
            return
        self._closed = True
        self.reconnect_for()
        failure = None
        if self.connected and not self.limp:
            try:
                self.go_rest()
            except BusError as e:
                log.warning("%s: go_rest at close failed: %s", self.path, e)
        if self.connected:
            try:
                self.torque_off()
            except BusError as e:
                failure = f"torque off at close failed ({e})"
        elif self._opened_once:
            failure = ("the port is gone (unplugged?) and did not come back within "
                       f"{self.options.shutdown_reconnect_s:g} s: the rest pose and torque off could not be sent")
        self.port.close()
        self.connected = False
        if failure is not None:
            raise BusError(f"{self.path}: {failure}; the servos may still be torque-on, holding their last goals. "
                           "Switch the hand's power off")  # fmt: skip

    def torque_off(self) -> None:
        self.port.sync_write(self.table, "torque_enable", {sid: 0 for sid in self.ids})

    # ================================================================== per tick
    def command(self, q_rad: np.ndarray) -> bool:
        """One tick: one Sync Write of goals (and a state read every ``read_every`` ticks).

        The velocity caps are applied with the time this Sync Write goes out (``self.clock()``), whatever
        time the pose was stamped with.  Returns True when the goals went out; every tick that did not is
        counted in ``dropped``.
        """
        t0 = time.perf_counter()
        c = self.counters
        c.ticks += 1
        if not self.connected:
            self._maybe_reconnect()
            if not self.connected:
                c.dropped["disconnected"] += 1
                return False
        sent = False
        try:
            if not os.path.exists(self.path):
                raise PortLost(f"{self.path}: device path disappeared")
            t_send = self.clock()
            q = self.safe_targets(q_rad, t_send)
            frozen = self._frozen_joints()
            if frozen.any() and self._q_last is not None:
                q[frozen] = self._q_last[frozen]
            self._q_last, self._t_last = q, t_send
            if self.limp:
                c.dropped["limp"] += 1
            else:
                ticks = self.goal_ticks(q)
                for i, st in enumerate(self.motors):
                    if st.ramp_target_ticks is not None:
                        ticks[i] = st.ramp_target_ticks
                self._send_goals({sid: int(t) for sid, t in zip(self.ids, ticks, strict=True)}, "tick", t_send)
                for st, t in zip(self.motors, ticks, strict=True):
                    st.goal_ticks = int(t)
                c.goals_sent += 1
                sent = True
            if c.ticks % self.options.read_every == 0:
                self.poll()
        except PortLost as e:
            self._on_lost(e)
            if not sent:
                c.dropped["disconnected"] += 1
        except BusError as e:
            log.warning("%s: tick %d: %s", self.path, c.ticks, e)
            if not sent:
                c.dropped["error"] += 1
        self._write_times.append(time.perf_counter() - t0)
        if len(self._write_times) > 4096:
            del self._write_times[:2048]
        return sent

    # ------------------------------------------------------------------ reading state
    def _block_layout(self) -> dict[str, Any]:
        t = self.table
        regs = [t[n] for n in self.family.state_registers]
        start = min(r.address for r in regs)
        end = max(r.address + r.size for r in regs)
        return {"span": (start, end - start), "regs": regs}

    def _decode_block(self, i: int, data: bytes) -> dict[str, Any]:
        start = self._block["span"][0]
        v = {r.name: self.port.decode(r, data, r.address - start) for r in self._block["regs"]}
        return self.family.decode_state(v)

    def poll(self) -> list[MotorStatus]:
        """Read every answering servo's state (one block read + bounded retries); handle faults."""
        t_s = self.clock()
        c = self.counters
        c.reads += 1
        live = [i for i, st in enumerate(self.motors) if not st.silent]
        span = self._block["span"]
        replies = self.port.read_block([self.ids[i] for i in live], *span)
        budget = self.options.retries_per_tick
        missing = [i for i in live if replies[self.ids[i]].data is None]
        while missing and budget > 0:
            budget -= 1
            c.read_retries += 1
            again = self.port.read_block([self.ids[i] for i in missing], *span, fast=False)
            for i in missing:
                if again[self.ids[i]].data is not None:
                    replies[self.ids[i]] = again[self.ids[i]]
            missing = [i for i in missing if replies[self.ids[i]].data is None]
        if missing:
            c.reads_incomplete += 1
        for i in live:
            st = self.motors[i]
            r = replies[self.ids[i]]
            if r.data is None:
                st.misses += 1
                if st.misses >= max(1, self.options.silent_after) and not st.silent:
                    st.silent = True
                    c.silent_events += 1
                    log.warning("%s: servo %d stopped answering (%d reads missed); the others keep moving",
                                self.path, st.id, st.misses)  # fmt: skip
                continue
            st.misses = 0
            st.t_read_s = t_s
            for k, val in self._decode_block(i, r.data).items():
                setattr(st, k, val)
            bits = self._error_bits(i, r.error)
            self._on_error_bits(i, bits)
        self._check_ramps()
        self._check_held_off()
        self._reprobe()
        return self.motors

    def _error_bits(self, i: int, status_error: int) -> int:
        fam = self.family
        if fam.hardware_error_register is None:
            return fam.status_error_bits(status_error)
        if not fam.status_alert(status_error):
            return 0
        try:
            return self.port.read(self.ids[i], self.models[i], fam.hardware_error_register)
        except CommError:
            return self.motors[i].error_bits or DXL_ERR_ALERT  # alert seen, details unknown

    def _error_names(self, bits: int) -> tuple[str, ...]:
        names = self.family.error_names(bits)
        return names or ((f"0x{bits:02X}",) if bits else ())

    def _on_error_bits(self, i: int, bits: int) -> None:
        st = self.motors[i]
        new = bits & ~st.error_bits
        st.error_bits = bits
        st.errors = self._error_names(bits)
        if not bits:
            return
        if new:
            for n in self._error_names(new):
                self.counters.faults[n] = self.counters.faults.get(n, 0) + 1
            log.warning("%s: servo %d reports %s (policy: %s)", self.path, st.id, ", ".join(self._error_names(new)),
                        self.options.fault_policy)  # fmt: skip
        policy = self.options.fault_policy
        if policy == "limp":
            self.go_limp(f"servo {st.id}: {', '.join(st.errors)}")
        elif policy == "reboot" and not self.limp:
            if st.reboots >= self.options.max_reboots:
                self.go_limp(f"servo {st.id}: {', '.join(st.errors)} persists after {st.reboots} reboots")
            else:
                self.recover_servo(i)

    def recover_servo(self, i: int) -> bool:
        """Reboot (Dynamixel) or torque-cycle (Feetech) one servo, restore settings, hold, torque on."""
        st = self.motors[i]
        sid, m = self.ids[i], self.models[i]
        st.reboots += 1
        self.counters.reboots += 1
        log.warning("%s: servo %d: %s (attempt %d)", self.path, sid,
                    "rebooting" if self.port.supports_reboot else "torque cycle", st.reboots)  # fmt: skip
        try:
            if self.port.supports_reboot:
                self.port.reboot(sid)
                deadline = time.monotonic() + 0.5
                while self.port.ping(sid, retries=0) is None:
                    if time.monotonic() > deadline:
                        log.warning("%s: servo %d did not come back after reboot", self.path, sid)
                        return False
            else:
                self.port.write(sid, m, "torque_enable", 0)
            self._configure(i)
            self._engage([i], refuse=False)
        except CommError as e:
            log.warning("%s: servo %d: recovery failed: %s", self.path, sid, e)
            return False
        except BusError as e:  # torque on refused etc.
            log.warning("%s: servo %d: recovery incomplete: %s", self.path, sid, e)
            return False
        st.error_bits = 0
        st.errors = ()
        return True

    def go_limp(self, reason: str) -> None:
        """Torque off on the whole bus; no goals until :meth:`resume`."""
        if self.limp:
            return
        self.limp = True
        self.limp_reason = reason
        self.counters.limp_events += 1
        log.error("%s: going limp: %s", self.path, reason)
        try:
            self.torque_off()
        except BusError as e:
            log.error("%s: torque off failed: %s", self.path, e)

    def resume(self) -> None:
        """Leave the limp state: hold the present pose and torque on again."""
        if not self.limp:
            return
        self.limp = False
        self.limp_reason = None
        for st in self.motors:
            st.reboots = 0
        self._engage([i for i, st in enumerate(self.motors) if not st.silent], refuse=False)

    def _reprobe(self) -> None:
        silent = [i for i, st in enumerate(self.motors) if st.silent]
        now = time.monotonic()
        if not silent or now - self._t_probe < self.options.reprobe_interval_s:
            return
        self._t_probe = now
        i = silent[self._probe_rr % len(silent)]
        self._probe_rr += 1
        number = self.port.ping(self.ids[i], retries=0)  # one attempt: this runs inside a tick
        if number is None:
            return
        st = self.motors[i]
        if number != self.models[i].number:
            log.error("%s: servo %d came back as model %d, expected %d; leaving it out", self.path, st.id, number,
                      self.models[i].number)  # fmt: skip
            return
        log.warning("%s: servo %d answers again; restoring its settings", self.path, st.id)
        st.silent = False
        st.misses = 0
        self.counters.revived += 1
        try:
            self._configure(i)
            if not self.limp:
                self._engage([i], refuse=False)
        except BusError as e:
            log.warning("%s: servo %d: restore failed: %s", self.path, st.id, e)

    # ------------------------------------------------------------------ port loss
    def _on_lost(self, e: Exception) -> None:
        if self.connected:
            self.counters.disconnects += 1
            log.error("%s; will try to reconnect every %.1f s", e, self.options.reconnect_interval_s)
        self.connected = False
        self.port.close()
        self._t_reconnect = time.monotonic()

    def _maybe_reconnect(self) -> None:
        now = time.monotonic()
        if now - self._t_reconnect < self.options.reconnect_interval_s:
            return
        self._t_reconnect = now
        if not os.path.exists(self.path):
            return
        try:
            self.port.open()
            self._bring_up(first=False)
        except BringUpError as e:  # models, firmware, garbled replies, voltage: not fit to move
            log.error("%s: reconnected, but %s; going limp", self.path, e)
            self.connected = True
            self.go_limp(str(e))
            return
        except BusError as e:
            log.warning("%s: reconnect failed: %s", self.path, e)
            self.port.close()
            return
        self.connected = True
        self.counters.reconnects += 1
        log.warning("%s: reconnected; %d servos answering", self.path, sum(not s.silent for s in self.motors))

    # ================================================================== rest, state, metrics
    def go_rest(self, hz: float = 50.0) -> None:
        """Move to the profile's rest pose within the velocity caps (blocking, at most rest_duration_s)."""
        if self.limp or not self.connected:
            return
        p = self.profile
        q = self._q_last if self._q_last is not None else p.rest_rad
        dist = np.abs(p.rest_rad - q) / p.velocity_cap_rad_s
        duration = float(min(self.options.rest_duration_s, max(dist.max(), 0.0) + 0.05))
        n = max(1, int(duration * hz))
        t0 = time.monotonic()
        for k in range(1, n + int(0.5 * hz) + 1):  # then up to 0.5 s more for the rate limiter to arrive
            a = min(1.0, k / n)
            self.command((1 - a) * q + a * p.rest_rad)
            if k >= n and self._q_last is not None and np.allclose(self._q_last, p.rest_rad, atol=1e-9):
                break
            time.sleep(max(0.0, t0 + k / hz - time.monotonic()))

    def joint_positions_rad(self) -> np.ndarray | None:
        """The hand's measured pose from the last read (None before the first read)."""
        if any(st.position_ticks is None for st in self.motors):
            return None
        return self.profile.joints_from_ticks(np.array([st.position_ticks for st in self.motors]))

    def metrics(self) -> dict[str, Any]:
        c = self.counters
        pc = self.port.counters
        wt = np.array(self._write_times) * 1e3 if self._write_times else np.zeros(1)
        return {
            "port": self.path,
            "protocol": self.protocol,
            "baud": self.baud,
            "connected": self.connected,
            "limp": self.limp,
            "limp_reason": self.limp_reason,
            "ticks": c.ticks,
            "goals_sent": c.goals_sent,
            "ticks_dropped": dict(c.dropped),
            "reads": c.reads,
            "reads_incomplete": c.reads_incomplete,
            "read_retries": c.read_retries,
            "clamped": {"joint": c.clamped_joint, "rate": c.clamped_rate, "ticks": c.clamped_ticks,
                        "nonfinite": c.nonfinite},  # fmt: skip
            "faults": dict(c.faults),
            "reboots": c.reboots,
            "limp_events": c.limp_events,
            "silent_events": c.silent_events,
            "revived": c.revived,
            "disconnects": c.disconnects,
            "reconnects": c.reconnects,
            "eeprom_writes": c.eeprom_writes,
            "hold_writes": c.hold_writes,
            "ramps": c.ramps,
            "held_off": c.held_off,
            "held_off_ids": [st.id for st in self.motors if st.held_off],
            "silent_ids": [st.id for st in self.motors if st.silent],
            "wire": {"tx_packets": pc.tx_packets, "tx_bytes": pc.tx_bytes, "rx_bytes": pc.rx_bytes,
                     "timeouts": pc.timeouts, "corrupt": pc.corrupt, "sdk_retries": pc.retries,
                     "servo_errors": pc.servo_errors, "port_errors": pc.port_errors,
                     "instructions": dict(pc.by_instruction)},  # fmt: skip
            "tick_ms": {"p50": float(np.percentile(wt, 50)), "p99": float(np.percentile(wt, 99)),
                        "max": float(wt.max())},  # fmt: skip
            "motors": [
                {"id": st.id, "model": st.model, "position_ticks": st.position_ticks, "goal_ticks": st.goal_ticks,
                 "current_ma": st.current_ma, "load_permille": st.load_permille, "temperature_c": st.temperature_c,
                 "voltage_v": st.voltage_v, "errors": list(st.errors), "silent": st.silent, "reboots": st.reboots,
                 "outside_rad": st.outside_rad, "held_off": st.held_off}
                for st in self.motors
            ],  # fmt: skip
        }
