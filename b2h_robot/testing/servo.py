"""One emulated servo: its control-table memory, its EEPROM rules, and a simple motor model.

The memory is the model's control table (:mod:`b2h_robot.bus.tables`) as raw bytes, in the word order
of the protocol (little-endian for Dynamixel and Feetech STS, big-endian for Feetech SCS).  Present
values (position, velocity, current/load, temperature, voltage, moving) are written into the memory
from the motor model whenever the servo is read.

Motor model (deliberately simple, but with the behaviours a driver has to handle):

* with torque on, the shaft moves toward the goal at a set speed (the profile velocity when set,
  else the model's no-load speed); an *obstacle* range can block it (a finger pressing on something);
* current = stiffness x remaining error + an external load, saturating at the goal current (current-based
  position mode) or the current limit;
* temperature rises with current squared and relaxes toward ambient; above the temperature limit the
  servo latches an overheating error, and a current held at saturation for ``overload_time_s``
  latches an overload error (when the shutdown / unloading-condition register enables that bit);
  a latched error turns torque off, as the real servos do;
* the supply voltage is per servo (:attr:`EmulatedServo.supply_v`, a half-connected hand can feed its
  servos differently) and read back as the present voltage; outside the servo's own min/max voltage
  limit registers it raises the input voltage error bit (0x01): an undervoltage always latches it (the
  driver cannot hold torque below its minimum voltage), an overvoltage when the shutdown /
  unloading-condition register enables that bit.

Dynamixel: EEPROM is writable only with torque off (else access error); a reboot clears latched errors
and resets RAM to defaults.  Feetech: EEPROM writes while ``lock`` = 1 take effect but are not kept over a
power cycle; writing torque enable = 1 clears a latched error whose cause has gone.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from b2h_robot.bus.family import family
from b2h_robot.bus.tables import (
    DXL_ERR_ACCESS,
    DXL_ERR_DATA_LENGTH,
    DXL_ERR_DATA_LIMIT,
    DXL_ERR_DATA_RANGE,
    DXL_HW_ELECTRICAL_SHOCK,
    DXL_HW_OVERHEATING,
    DXL_HW_OVERLOAD,
    EEPROM,
    FEE_ERR_OVERCURRENT,
    FEE_ERR_OVERHEAT,
    FEE_ERR_OVERLOAD,
    FEE_ERR_VOLTAGE,
    ServoModel,
    decode_value,
    encode_value,
    from_bytes,
    model_by_name,
    to_bytes,
)

#: Feetech error bits that map onto the Dynamixel hardware error names (for fault injection).
FAULT_BITS = {
    "dynamixel": {"overload": DXL_HW_OVERLOAD, "overheating": DXL_HW_OVERHEATING,
                  "electrical_shock": DXL_HW_ELECTRICAL_SHOCK, "input_voltage": 0x01, "motor_encoder": 0x08},
    "feetech": {"overload": FEE_ERR_OVERLOAD, "overheating": FEE_ERR_OVERHEAT, "electrical_shock": FEE_ERR_OVERCURRENT,
                "overcurrent": FEE_ERR_OVERCURRENT, "input_voltage": 0x01, "angle_sensor": 0x02},
}  # fmt: skip


#: Integration step of the motor model while the shaft moves or the current is at its limit, s; and the longest span
#: integrated at once while the servo only holds still (its temperature relaxes exactly; protection is checked at the
#: end of each span, so an over-temperature under a steady load is seen at most this late).
MOTION_STEP_S = 0.02
REST_SPAN_S = 5.0


@dataclass
class MotorPhysics:
    """Parameters of the emulated motor; defaults give plausible small-servo behaviour."""

    speed_ticks_s: float | None = None  # None: the model's no-load speed
    stiffness_ma_per_tick: float = 4.0
    friction_ma: float = 20.0  # current while moving freely
    ambient_c: float = 25.0
    heating_c_per_a2_s: float = 1.0
    cooling_tau_s: float = 30.0
    overload_time_s: float = 1.0  # current held at saturation this long -> overload error
    supply_v: float = 5.0


class EmulatedServo:
    """A servo on the virtual bus. Thread-safe: the bus thread and the test thread both touch it."""

    def __init__(
        self,
        servo_id: int,
        model: ServoModel | str,
        *,
        position_ticks: float | None = None,
        firmware: int | None = None,
        baud_code: int | None = None,
        physics: MotorPhysics | None = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.model = model_by_name(model) if isinstance(model, str) else model
        self.table = self.model.table
        self.servo_family = family(self.model.protocol)  # word order, units
        self.family = self.servo_family.vendor  # "dynamixel" | "feetech": the packet format and memory rules
        self.big_endian = self.servo_family.big_endian
        self.physics = physics or MotorPhysics()
        self.clock = clock
        self.lock = threading.RLock()
        self.flash = bytearray(self.table.size)  # persisted EEPROM image (power cycles restore it)
        for reg in self.table.registers:
            if reg.area == EEPROM:
                self._put(self.flash, reg.name, reg.default)
        self._put(self.flash, "model_number", self.model.number)
        self._put(self.flash, "id", servo_id)
        if firmware is not None:
            self._put(self.flash, self.servo_family.firmware_register, firmware)
        if baud_code is not None:
            self._put(self.flash, "baud_rate", baud_code)
        if self.family == "feetech" and self.model.ticks_per_turn == 1024:
            self._put(self.flash, "max_position_limit", 1023)
        self.mem = bytearray(self.table.size)
        self.pos_ticks = float(self.model.ticks_per_turn // 2 if position_ticks is None else position_ticks)
        self.vel_ticks_s = 0.0
        self.current_ma = 0.0
        self.temp_c = self.physics.ambient_c
        self.latched = 0  # latched error bits (Dynamixel hardware error status / Feetech error byte)
        self.injected = 0  # error bits held by fault injection until cleared
        self.external_load_ma = 0.0
        self.supply_v = self.physics.supply_v  # this servo's supply (a fault knob: brownouts, wrong supply)
        self.obstacle: tuple[float, float] | None = None  # raw-tick range the shaft cannot enter
        self.saturated_s = 0.0
        self.silent = False
        self.booting_until = 0.0
        self.rejected_writes = 0
        self.pending: tuple[int, bytes] | None = None  # reg write waiting for action
        self._t_last = self.clock()
        self._t0 = self._t_last
        self._boot()

    # ------------------------------------------------------------------ memory helpers
    def _put(self, buf: bytearray, name: str, value: int) -> None:
        reg = self.table[name]
        buf[reg.address : reg.address + reg.size] = to_bytes(encode_value(reg, value), reg.size, self.big_endian)

    def _get(self, buf: bytearray, name: str) -> int:
        reg = self.table[name]
        return decode_value(reg, from_bytes(buf[reg.address : reg.address + reg.size], self.big_endian))

    def get(self, name: str) -> int:
        """A register's value (signed, decoded), present values refreshed."""
        with self.lock:
            self.advance()
            return self._get(self.mem, name)

    def set(self, name: str, value: int) -> None:
        """Set a register directly, bypassing protocol checks (test set-up)."""
        with self.lock:
            self._put(self.mem, name, value)
            if self.table[name].area == EEPROM:
                self._put(self.flash, name, value)

    @property
    def id(self) -> int:
        return self._get(self.mem, "id")

    @property
    def torque_on(self) -> bool:
        return self._get(self.mem, "torque_enable") != 0

    def _boot(self) -> None:
        """Load EEPROM from flash and RAM defaults (power-on or reboot)."""
        mem = bytearray(self.flash)
        for reg in self.table.registers:
            if reg.area != EEPROM:
                mem[reg.address : reg.address + reg.size] = to_bytes(encode_value(reg, reg.default), reg.size,
                                                                     self.big_endian)  # fmt: skip
        self.mem = mem
        self.latched = self.injected  # a fault that is still injected comes straight back
        self._put(self.mem, "goal_position", int(round(self._from_raw(self.pos_ticks))))
        self.refresh()

    def reboot(self, boot_time_s: float = 0.0) -> None:
        with self.lock:
            self.advance()
            self._boot()
            self.booting_until = self.clock() + boot_time_s

    def power_cycle(self) -> None:
        """Power off and on: RAM and unsaved EEPROM writes are lost."""
        with self.lock:
            self.injected = 0
            self._boot()

    # ------------------------------------------------------------------ position frames
    def _offset(self) -> int:
        return self._get(self.mem, "homing_offset") if "homing_offset" in self.table else 0

    def _from_raw(self, raw: float) -> float:
        """Raw encoder ticks -> the position registers' frame."""
        # Dynamixel: present = actual + homing offset; Feetech STS: present = actual - offset.
        return raw + self._offset() if self.family == "dynamixel" else raw - self._offset()

    def _to_raw(self, value: float) -> float:
        return value - self._offset() if self.family == "dynamixel" else value + self._offset()

    # ------------------------------------------------------------------ dynamics
    def _speed(self) -> float:
        ph = self.physics
        top = ph.speed_ticks_s or self.model.no_load_speed_ticks_s
        if self.family == "dynamixel":
            pv = self._get(self.mem, "profile_velocity")
            if pv > 0:  # unit 0.229 rev/min
                return min(top, pv * 0.229 / 60.0 * self.model.ticks_per_turn)
        else:
            gv = abs(self._get(self.mem, "goal_velocity"))
            if gv > 0:  # unit: ticks per second (STS: 0.0146 rpm steps ~ 1 tick/s at 4096)
                return min(top, float(gv))
        return top

    def _current_cap(self) -> float:
        if self.family == "dynamixel":
            cap = float(self._get(self.mem, "current_limit"))
            if self._get(self.mem, "operating_mode") == 5:
                cap = min(cap, abs(float(self._get(self.mem, "goal_current"))))
            return cap
        lim = self._get(self.mem, "torque_limit") if "torque_limit" in self.table else 1000
        return self.model.max_current_ma * lim / 1000.0

    def advance(self, now: float | None = None, *, refresh: bool = True) -> None:
        """Integrate the motor model up to ``now`` and refresh the present registers: steps of at most
        :data:`MOTION_STEP_S` while the shaft moves or the current is at its limit; while the servo only holds still
        (torque off, or at its goal below the limit) the temperature, the one thing that changes, follows its
        exact first-order relaxation in spans of up to :data:`REST_SPAN_S`.  A servo left idle for minutes answers
        its next packet after a few dozen spans, not after 10 000 small steps, which made the first replies after
        an idle spell later than the host's time-out (``hw scan`` found none)."""
        with self.lock:
            now = self.clock() if now is None else now
            gap = max(0.0, min(now - self._t_last, 600.0))
            self._t_last = now
            while gap > 1e-9:
                resting_ma = self._resting_current_ma()
                dt = min(gap, MOTION_STEP_S if resting_ma is None else REST_SPAN_S)
                gap -= dt
                if resting_ma is None:
                    self._step(dt)
                else:
                    self._hold(dt, resting_ma)
            if refresh:
                self.refresh()

    def _resting_current_ma(self) -> float | None:
        """The current of a servo that holds still (None: it moves, or its current is at the limit, where the
        overload clock runs): 0 with torque off, the external load at its goal."""
        if self.saturated_s > 0.0:
            return None
        if not self.torque_on:
            return 0.0
        if abs(self._to_raw(self._get(self.mem, "goal_position")) - self.pos_ticks) > 1e-9:
            return None
        cap = self._current_cap()
        cur = max(-cap, min(cap, self.external_load_ma))
        return None if cap > 0 and abs(cur) >= 0.98 * cap else cur

    def _hold(self, dt: float, current_ma: float) -> None:
        """``dt`` seconds holding still at ``current_ma``: the temperature relaxes exactly toward its equilibrium."""
        ph = self.physics
        self.vel_ticks_s, self.current_ma, self.saturated_s = 0.0, current_ma, 0.0
        amps = current_ma / 1000.0
        t_eq = ph.ambient_c + ph.heating_c_per_a2_s * amps * amps * ph.cooling_tau_s
        self.temp_c = t_eq + (self.temp_c - t_eq) * math.exp(-dt / ph.cooling_tau_s)
        self._check_protection()

    def _step(self, dt: float) -> None:
        ph = self.physics
        if self.torque_on:
            goal = self._to_raw(self._get(self.mem, "goal_position"))
            err = goal - self.pos_ticks
            step = math.copysign(min(abs(err), self._speed() * dt), err)
            new = self.pos_ticks + step
            blocked = False
            if self.obstacle is not None:
                lo, hi = self.obstacle
                if self.pos_ticks <= lo and new > lo:
                    new, blocked = lo, True
                elif self.pos_ticks >= hi and new < hi:
                    new, blocked = hi, True
            self.vel_ticks_s = (new - self.pos_ticks) / dt
            self.pos_ticks = new
            rem = goal - self.pos_ticks
            cap = self._current_cap()
            if blocked:  # stalled against something: the position loop winds the current up
                cur = ph.stiffness_ma_per_tick * rem
            else:  # moving freely (or holding): friction plus the small residual error
                cur = math.copysign(ph.friction_ma, rem) * (abs(rem) > 0.5) + ph.stiffness_ma_per_tick * rem * (
                    abs(rem) < 20)
            cur += self.external_load_ma
            self.current_ma = max(-cap, min(cap, cur))
            if cap > 0 and abs(self.current_ma) >= 0.98 * cap:
                self.saturated_s += dt
            else:
                self.saturated_s = 0.0
        else:
            self.vel_ticks_s = 0.0
            self.current_ma = 0.0
            self.saturated_s = 0.0
        amps = self.current_ma / 1000.0
        heat = ph.heating_c_per_a2_s * amps * amps
        self.temp_c += (heat - (self.temp_c - ph.ambient_c) / ph.cooling_tau_s) * dt
        self._check_protection()

    def _check_protection(self) -> None:
        if self.family == "dynamixel":
            enabled = self._get(self.mem, "shutdown")
            limit = self._get(self.mem, "temperature_limit")
            over_bit, load_bit = DXL_HW_OVERHEATING, DXL_HW_OVERLOAD
        else:
            enabled = self._get(self.mem, "unloading_condition")
            limit = self._get(self.mem, "max_temperature_limit")
            over_bit, load_bit = FEE_ERR_OVERHEAT, FEE_ERR_OVERLOAD
        new = 0
        if self.temp_c > limit:
            new |= over_bit
        if self.saturated_s > self.physics.overload_time_s:
            new |= load_bit
        new &= enabled
        volts = round(self.supply_v * 10)
        if volts < self._get(self.mem, "min_voltage_limit") or (
                volts > self._get(self.mem, "max_voltage_limit") and enabled & FEE_ERR_VOLTAGE):  # fmt: skip
            new |= FEE_ERR_VOLTAGE  # 0x01: input voltage in both families
        if new & ~self.latched:
            self.latch(new)

    def latch(self, bits: int) -> None:
        """Latch error bits; torque goes off (the servo protects itself)."""
        with self.lock:
            self.latched |= bits
            self._put(self.mem, "torque_enable", 0)
            self.current_ma = 0.0
            self.saturated_s = 0.0

    def inject(self, bits: int) -> None:
        """Fault injection: hold these error bits (they survive reboots) until :meth:`clear_injected`."""
        with self.lock:
            self.injected |= bits
            self.latch(bits)

    def clear_injected(self) -> None:
        with self.lock:
            self.injected = 0

    def refresh(self) -> None:
        """Write present values into memory."""
        m = self.mem
        present = int(round(self._from_raw(self.pos_ticks)))
        if self.family == "dynamixel":
            self._put(m, "present_position", present)
            self._put(m, "present_velocity", int(round(self.vel_ticks_s * 60.0 / (0.229 * self.model.ticks_per_turn))))
            self._put(m, "present_current", int(round(self.current_ma)))
            self._put(m, "present_temperature", max(0, min(255, int(round(self.temp_c)))))
            self._put(m, "present_input_voltage", int(round(self.supply_v * 10)))
            self._put(m, "hardware_error_status", self.latched & 0xFF)
            self._put(m, "moving", int(abs(self.vel_ticks_s) > 1.0))
            self._put(m, "realtime_tick", int((self.clock() - self._t0) * 1000) % 32768)
        else:
            lim = 30719 if self.model.ticks_per_turn == 4096 else 32767
            self._put(m, "present_position", max(-lim, min(lim, present)))
            self._put(m, "present_velocity", max(-32767, min(32767, int(round(self.vel_ticks_s)))))
            load = int(round(1000.0 * self.current_ma / self.model.max_current_ma))
            self._put(m, "present_load", max(-1023, min(1023, load)))
            if "present_current" in self.table:
                raw_current = int(round(self.current_ma / self.servo_family.current_ma_per_unit))
                self._put(m, "present_current", max(-32767, min(32767, raw_current)))
            self._put(m, "present_temperature", max(0, min(255, int(round(self.temp_c)))))
            self._put(m, "present_voltage", max(0, min(255, int(round(self.supply_v * 10)))))
            self._put(m, "status", self.latched & 0xFF)
            self._put(m, "moving", int(abs(self.vel_ticks_s) > 1.0))

    # ------------------------------------------------------------------ protocol-facing access
    def error_bits(self) -> int:
        """Feetech: the status packet's error byte. Dynamixel: the hardware error status."""
        return self.latched & 0xFF

    def read_bytes(self, address: int, length: int) -> bytes | None:
        with self.lock:
            if address < 0 or length < 0 or address + length > self.table.size:
                return None
            self.advance()
            return bytes(self.mem[address : address + length])

    def check_write(self, address: int, data: bytes) -> int:
        """0 if ``data`` may be written at ``address``, else the protocol error number / code."""
        regs = self.table.covering(address, len(data))
        end = address + len(data)
        if not regs or address + len(data) > self.table.size:
            return DXL_ERR_ACCESS if self.family == "dynamixel" else -1
        for reg in regs:
            if not reg.writable:
                return DXL_ERR_ACCESS if self.family == "dynamixel" else -1
            if reg.address < address or reg.address + reg.size > end:
                return DXL_ERR_DATA_LENGTH if self.family == "dynamixel" else -1
        if self.family == "dynamixel" and self.torque_on and any(r.area == EEPROM for r in regs):
            return DXL_ERR_ACCESS
        for reg in regs:
            raw = from_bytes(data[reg.address - address : reg.address - address + reg.size], self.big_endian)
            val = decode_value(reg, raw)
            if (reg.lo is not None and val < reg.lo) or (reg.hi is not None and val > reg.hi):
                return DXL_ERR_DATA_RANGE if self.family == "dynamixel" else -1
            position_mode = self.family == "dynamixel" and self._get(self.mem, "operating_mode") == 3
            if position_mode and reg.name == "goal_position":
                if not self._get(self.mem, "min_position_limit") <= val <= self._get(self.mem, "max_position_limit"):
                    return DXL_ERR_DATA_LIMIT
        return 0

    def write_bytes(self, address: int, data: bytes) -> int:
        """Write with the protocol's checks; returns 0 or the error (and counts rejected writes)."""
        with self.lock:
            self.advance(refresh=False)  # integrate up to now under the old goal; present values refresh on read
            err = self.check_write(address, data)
            if err:
                self.rejected_writes += 1
                return err
            regs = self.table.covering(address, len(data))
            for reg in regs:
                chunk = data[reg.address - address : reg.address - address + reg.size]
                if reg.name == "torque_enable":
                    self._write_torque(from_bytes(chunk, self.big_endian))
                    continue
                self.mem[reg.address : reg.address + reg.size] = chunk
                lock = self.servo_family.lock_register
                if reg.area == EEPROM and (lock is None or self._get(self.mem, lock) == 0):
                    self.flash[reg.address : reg.address + reg.size] = chunk
            return 0

    def _write_torque(self, value: int) -> None:
        if value:
            if self.latched:
                if self.family == "dynamixel":
                    return  # only a reboot clears a Dynamixel hardware error; torque stays off
                if self.injected:
                    return  # the cause is still there
                self.latched = 0  # Feetech: re-enabling torque clears a protection whose cause is gone
                self.saturated_s = 0.0
        # With torque on the servo drives to whatever the goal register holds (drivers write goal =
        # present position first); the emulator does the same.
        self._put(self.mem, "torque_enable", 1 if value else 0)
