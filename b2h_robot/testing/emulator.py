"""What the Dynamixel and Feetech bus emulators share: the servos, fault injection, statistics.

A bus emulator receives the bytes a host wrote to the pseudo-terminal (:meth:`BusEmulator.feed`) and
returns the replies the servos on the bus would send, each with the delay before it goes out.  It
keeps exact statistics of what crossed the wire (instructions by name, bytes each way), which is how
tests check "one Sync Write per tick" and the benchmark counts bytes.

Bring-up faults, besides the reply faults of :class:`Faults`:

* a second servo on one ID (:meth:`BusEmulator.add_twin`): both act on every instruction for that ID
  and answer at the same moment; their status packets collide on the half-duplex line, modelled as
  the wired-AND of the two byte streams (identical replies, e.g. two pings of the same model, come
  through intact; replies that differ, e.g. different positions, fail their CRC / checksum);
* a servo's supply (:meth:`BusEmulator.set_supply`), and a power loss in three steps:
  :meth:`BusEmulator.brownout` (voltage sags, the input voltage error latches, torque goes off),
  :meth:`BusEmulator.power_off` (silence) and :meth:`BusEmulator.power_on` (it boots again, torque off
  and RAM at defaults, possibly at another position: the finger fell or was moved meanwhile).

A fault at an exact point of a conversation: :attr:`BusEmulator.on_instruction`, called with each
instruction's name, ID and parameter bytes after it is received and before the servos act on it (on the
emulator's thread), may set a reply fault (``faults.drop_next = 1``: the servo acts, its reply is lost),
silence a servo or unplug the :class:`~b2h_robot.testing.VirtualBus`.  It adds and changes no bytes itself.
"""

from __future__ import annotations

import random
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field

from b2h_robot.testing.servo import FAULT_BITS, EmulatedServo


@dataclass
class Faults:
    """Fault injection knobs; change them at any time (the bus thread reads them per packet)."""

    corrupt_prob: float = 0.0  # probability that a reply gets a flipped byte (bad CRC / checksum)
    drop_prob: float = 0.0  # probability that a reply is not sent
    latency_s: float = 0.0  # extra delay before every reply
    corrupt_next: int = 0  # corrupt exactly the next N replies (deterministic tests)
    drop_next: int = 0  # drop exactly the next N replies
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("corrupt_prob", "drop_prob"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:  # NaN fails too
                raise ValueError(f"{name}: must be a probability in [0, 1], got {v}")
        if not self.latency_s >= 0.0:
            raise ValueError(f"latency_s: must be >= 0, got {self.latency_s}")
        self.rng = random.Random(self.seed)


@dataclass
class EmulatorStats:
    instructions: Counter = field(default_factory=Counter)  # instruction name -> packets received
    sync_write_addresses: Counter = field(default_factory=Counter)  # start address -> sync writes
    bytes_in: int = 0  # bytes the host sent
    bytes_out: int = 0  # bytes the servos sent
    packets_in: int = 0
    bad_packets_in: int = 0  # bad CRC/checksum or malformed
    replies: int = 0
    replies_dropped: int = 0
    replies_corrupted: int = 0
    collisions: int = 0  # replies of two servos on one ID that collided on the wire
    log: list = field(default_factory=list)  # (t_s, instruction name, id, params bytes), see log_limit

    def count(self, name: str) -> int:
        return self.instructions[name]


Reply = tuple[float, bytes]  # (delay before sending, bytes)


class BusEmulator:
    """Base class: a set of emulated servos on one bus."""

    protocol = "?"
    fault_family = "?"

    #: packets kept in ``stats.log`` (older ones are dropped in halves); raise it for long runs
    log_limit = 4000

    def __init__(self, servos: list[EmulatedServo], faults: Faults | None = None):
        ids = [s.id for s in servos]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate servo IDs on one emulated bus: {ids} (use add_twin for that fault)")
        self.servos = list(servos)
        self.faults = faults or Faults()
        self.stats = EmulatorStats()
        self.lock = threading.RLock()
        self._buf = bytearray()
        self._t_last_byte = 0.0
        self._last_emit: tuple[int, int, EmulatedServo] | None = None  # (id(replies), index, servo)
        #: called as ``on_instruction(name, servo_id, params)`` before the servos act on an instruction (a test's
        #: fault at an exact point: see the module docstring); None: nothing
        self.on_instruction: Callable[[str, int, bytes], None] | None = None

    # ------------------------------------------------------------------ user API
    def on_id(self, servo_id: int) -> list[EmulatedServo]:
        """Every servo answering on ``servo_id`` (two with :meth:`add_twin`)."""
        return [s for s in self.servos if s.id == servo_id]

    def servo(self, servo_id: int) -> EmulatedServo:
        for s in self.servos:
            if s.id == servo_id:
                return s
        raise KeyError(f"no emulated servo with ID {servo_id}; IDs: {[s.id for s in self.servos]}")

    def silence(self, servo_id: int, silent: bool = True) -> None:
        """Make a servo stop answering (as if its cable came off), or answer again."""
        self.servo(servo_id).silent = silent

    def inject_error(self, servo_id: int, kind: str) -> None:
        """Latch a hardware error on one servo: ``overload``, ``overheating``, ``electrical_shock``, ...

        The error stays injected (a reboot brings it straight back) until :meth:`clear_error`.
        """
        bits = FAULT_BITS[self.fault_family]
        if kind not in bits:
            raise ValueError(f"unknown fault kind {kind!r}; expected one of {sorted(bits)}")
        self.servo(servo_id).inject(bits[kind])

    def add_twin(self, servo_id: int, *, position_ticks: float | None = None) -> EmulatedServo:
        """Put a second servo of the same model on ``servo_id`` (a servo from a spare bag, never re-IDed)."""
        first = self.servo(servo_id)
        twin = EmulatedServo(servo_id, first.model, position_ticks=position_ticks, physics=first.physics,
                             clock=first.clock)  # fmt: skip
        with first.lock:
            twin.flash[:] = first.flash
            twin._boot()
        with self.lock:
            self.servos.append(twin)
        return twin

    def set_supply(self, servo_id: int, volts: float) -> None:
        """The supply voltage one servo sees (every servo on that ID)."""
        for s in self.servos:
            if s.id == servo_id:
                with s.lock:
                    s.advance()
                    s.supply_v = float(volts)

    def brownout(self, servo_id: int, volts: float = 3.0) -> None:
        """Power loss, step 1: the supply sags below the servo's minimum; its input voltage error latches."""
        self.set_supply(servo_id, volts)
        for s in self.servos:
            if s.id == servo_id:
                s.advance()

    def power_off(self, servo_id: int) -> None:
        """Power loss, step 2: the servo is off and silent (its torque is gone)."""
        for s in self.servos:
            if s.id == servo_id:
                with s.lock:
                    s.advance()
                    s._put(s.mem, "torque_enable", 0)
                    s.silent = True

    def power_on(self, servo_id: int, *, position_ticks: float | None = None, volts: float | None = None) -> None:
        """Power loss, step 3: power is back; the servo boots (torque off, RAM defaults), maybe elsewhere."""
        for s in self.servos:
            if s.id == servo_id:
                with s.lock:
                    if position_ticks is not None:
                        s.pos_ticks = float(position_ticks)
                    s.supply_v = s.physics.supply_v if volts is None else float(volts)
                    s.power_cycle()
                    s._t_last = s.clock()
                    s.silent = False

    def clear_error(self, servo_id: int) -> None:
        """The cause of an injected error has gone (the latched bits stay until reboot / torque on)."""
        self.servo(servo_id).clear_injected()

    def sync_write_values(self, address: int) -> list[dict[int, int]]:
        """Every Sync Write to ``address`` in the log, decoded with the servos' register: [{id: value}]."""
        from b2h_robot.bus.tables import decode_value, from_bytes

        reg = self.servos[0].table.at(address)
        if reg is None:
            raise KeyError(f"no register at address {address}")
        big = self.servos[0].big_endian
        out = []
        for _t, name, _pid, params in self.stats.log:
            if name != "sync_write":
                continue
            if self.protocol == "dynamixel":
                addr, n, rest = params[0] | (params[1] << 8), params[2] | (params[3] << 8), params[4:]
            else:
                addr, n, rest = params[0], params[1], params[2:]
            if addr != address or n != reg.size:
                continue
            out.append({rest[k]: decode_value(reg, from_bytes(rest[k + 1 : k + 1 + n], big))
                        for k in range(0, len(rest) - n, 1 + n)})  # fmt: skip
        return out

    def reset_line(self) -> None:
        """Forget a partially received packet (the line went dead: unplug, replug)."""
        with self.lock:
            self._buf.clear()

    def reset_stats(self) -> None:
        with self.lock:
            self.stats = EmulatorStats()

    # ------------------------------------------------------------------ byte stream
    def feed(self, data: bytes, line_baud: int | None = None) -> list[Reply]:
        """Bytes from the host -> replies. ``line_baud``: the port's baud (servos at another baud stay quiet)."""
        with self.lock:
            now = time.monotonic()
            if self._buf and now - self._t_last_byte > 1.0:
                # A partial packet left over for a long time (a host that died mid-packet): drop it, as the
                # servos' receivers time out.  The threshold is long because under CPU load this thread may
                # run late, and the bytes of one packet must never be split into "stale" and "new".
                self._buf.clear()
            self._t_last_byte = now
            self.stats.bytes_in += len(data)
            self._buf.extend(data)
            self._last_emit = None
            replies: list[Reply] = []
            self._parse(replies, line_baud)
            return replies

    def _parse(self, replies: list[Reply], line_baud: int | None) -> None:
        raise NotImplementedError

    def _log(self, name: str, pid: int, params: bytes) -> None:
        st = self.stats
        st.instructions[name] += 1
        st.packets_in += 1
        st.log.append((time.monotonic(), name, pid, bytes(params)))
        if len(st.log) > self.log_limit:
            del st.log[: self.log_limit // 2]
        if self.on_instruction is not None:
            self.on_instruction(name, pid, bytes(params))

    def _listening(self, servo: EmulatedServo, line_baud: int | None) -> bool:
        if servo.silent or servo.booting_until > time.monotonic():
            return False
        return line_baud is None or self.baud_of(servo) == line_baud

    def baud_of(self, servo: EmulatedServo) -> int:
        raise NotImplementedError

    def _emit(self, replies: list[Reply], servo: EmulatedServo | None, packet: bytes, corrupt_at: int = -1) -> None:
        """Queue one reply, subject to drop / corruption faults and the servo's return delay."""
        f = self.faults
        st = self.stats
        if f.drop_next > 0 or (f.drop_prob > 0 and f.rng.random() < f.drop_prob):
            f.drop_next = max(0, f.drop_next - 1)
            st.replies_dropped += 1
            return
        if f.corrupt_next > 0 or (f.corrupt_prob > 0 and f.rng.random() < f.corrupt_prob):
            f.corrupt_next = max(0, f.corrupt_next - 1)
            b = bytearray(packet)
            b[corrupt_at] ^= 0x5A
            packet = bytes(b)
            st.replies_corrupted += 1
        last = self._last_emit
        if (servo is not None and last is not None and last[0] == id(replies) and last[1] == len(replies) - 1
                and last[2] is not servo and last[2].id == servo.id):  # fmt: skip
            # a second servo on this ID answers at the same moment: the two replies collide on the line
            delay, prev = replies[-1]
            tail = prev[len(packet) :] or packet[len(prev) :]
            merged = bytes(a & b for a, b in zip(prev, packet, strict=False)) + tail
            replies[-1] = (delay, merged)
            st.collisions += 1
            st.bytes_out += max(0, len(packet) - len(prev))
            return
        delay = f.latency_s if not replies else 0.0
        if servo is not None:
            delay += self.return_delay_s(servo)
        st.replies += 1
        st.bytes_out += len(packet)
        replies.append((delay, packet))
        self._last_emit = (id(replies), len(replies) - 1, servo) if servo is not None else None

    def return_delay_s(self, servo: EmulatedServo) -> float:
        return 2e-6 * servo._get(servo.mem, "return_delay_time")
