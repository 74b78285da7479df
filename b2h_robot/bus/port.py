"""Register-level access to one serial servo bus, over the vendors' SDKs (used unmodified).

:class:`DynamixelPort` (dynamixel-sdk 4.x, Protocol 2.0) and :class:`FeetechPort` (feetech-servo-sdk,
``scservo_sdk``, STS = protocol end 0, SCS = end 1) give the same small interface: ping, read and
write registers by name, one Sync Write, a block read of several servos (Fast Sync Read, Sync Read or
sequential reads, whichever the protocol and firmware allow), reboot where the protocol has it.

What this layer adds to the SDKs:

* **Endianness per bus.**  ``scservo_sdk`` keeps the word order in a module global that the last
  ``PacketHandler(end)`` call sets.  We never let it matter: register values are encoded and decoded
  here, per bus, from :mod:`b2h_robot.bus.tables`, and only byte-level SDK calls are used (the SDK's
  own ``ping`` decodes the model number with the global, so we build the ping ourselves).
* **Error bytes kept.**  The SDKs' group readers drop each servo's status error byte; the block read
  here keeps it (Dynamixel's alert bit, Feetech's protection bits) and keeps the data of every servo
  that did answer when one did not.
* **Stale input flushed** (``termios.tcflush``) before every transaction that expects a reply:
  feetech's ``clearPort()`` only flushes output.
* **Port loss detected.**  pyserial raises ``SerialException`` (an ``OSError``) when the adapter goes
  away; the SDK does not catch it and leaves its port marked busy.  Here it becomes :class:`PortLost`
  and the port object is reset.
* **Counters**: packets and bytes each way, timeouts, corrupt replies, retries.
* **Timeout** of ``2 * latency_ms + 2 ms`` plus wire time, as the SDKs compute it, with the USB
  adapter's latency configurable (the SDKs hard-code 16 ms; an FTDI adapter set to 1 ms is faster).
* **No spinning while a reply is on its way.**  The SDKs open the port with ``timeout=0`` and poll it in a loop
  until the reply is complete or the packet times out; here each read first sleeps in ``select()`` until a byte
  arrives or the time-out ends (at once when bytes are waiting), so waiting for a servo costs no CPU.
"""

from __future__ import annotations

import errno
import os
import select
import stat
import termios
from abc import ABC, abstractmethod
from dataclasses import dataclass, field

from b2h_robot.bus.family import FAMILIES, ServoFamily, family
from b2h_robot.bus.tables import (
    ControlTable,
    Register,
    ServoModel,
    decode_value,
    encode_value,
    from_bytes,
    to_bytes,
)


class BusError(RuntimeError):
    """A bus operation failed (after retries); the message names the port, servo and register."""


class PortLost(BusError):
    """The serial port is gone (adapter unplugged, device path removed)."""


class CommError(BusError):
    """No valid reply (timeout or corrupt) after the retries."""


class ServoError(BusError):
    """The servo answered with an error status (e.g. access error on an EEPROM write with torque on)."""

    def __init__(self, msg: str, error: int):
        super().__init__(msg)
        self.error = error


@dataclass
class PortCounters:
    tx_packets: int = 0
    tx_bytes: int = 0
    rx_bytes: int = 0
    timeouts: int = 0
    corrupt: int = 0
    retries: int = 0
    servo_errors: int = 0
    port_errors: int = 0
    by_instruction: dict = field(default_factory=dict)

    def count(self, name: str) -> None:
        self.by_instruction[name] = self.by_instruction.get(name, 0) + 1


@dataclass
class BlockReply:
    """One servo's answer to a block read: raw bytes (None if it did not answer) and its error byte."""

    data: bytes | None
    error: int = 0


def _sdk_missing(extra: str, module: str) -> ImportError:
    return ImportError(f"the {module!r} package is needed for this bus; "
                       f"install it with pip install 'b2h-robot[{extra}]'")


NOT_A_SERIAL_PORT = ("not a serial port (expected a tty such as /dev/ttyUSB0, /dev/ttyACM0 or the path "
                     "'b2h-robot hw emulate' prints)")


def _counting_port_class(base: type, latency_ms: float, counters: PortCounters) -> type:
    """A subclass of the SDK's PortHandler that counts bytes and uses our latency in its timeout."""

    class CountingPortHandler(base):  # type: ignore[misc, valid-type]
        def writePort(self, packet):  # noqa: N802 - SDK name
            n = super().writePort(packet)
            counters.tx_packets += 1
            counters.tx_bytes += n or 0
            return n

        def readPort(self, length):  # noqa: N802 - SDK name
            if length > 0:
                self._wait_for_input()
            data = super().readPort(length)
            counters.rx_bytes += len(data)
            return data

        def _wait_for_input(self) -> None:
            """Sleep until a byte arrives or the packet's time-out ends, instead of the SDK's spin: its reply loops
            call readPort on a port opened with ``timeout=0`` until the reply is complete, at 100 % of a core for
            the whole round trip (the adapter's latency, the servo's return delay, the wire time)."""
            fd = self._fd
            if fd is None:
                return
            remaining_s = (self.packet_timeout - (self.getCurrentTime() - self.packet_start_time)) / 1e3
            if remaining_s > 0:
                select.select([fd], [], [], remaining_s)

        @property
        def _fd(self) -> int | None:
            """The port's file descriptor for select() (None: spin as the SDK does)."""
            try:
                return self.ser.fileno()
            except (AttributeError, OSError, ValueError):
                return None

        def setPacketTimeout(self, packet_length):  # noqa: N802 - SDK name
            self.packet_start_time = self.getCurrentTime()
            self.packet_timeout = self.tx_time_per_byte * packet_length + 2.0 * latency_ms + 2.0

    return CountingPortHandler


class ServoPort(ABC):
    """One bus. Subclasses bind an SDK; everything is by register name and servo model."""

    family: ServoFamily  # the protocol's facts: word order, error bits, units (set by the subclass)
    supports_reboot = False
    #: Fast Sync Read for block reads (Dynamixel); None until the caller learnt it from the firmware versions
    fast_ok: bool | None = None

    def __init__(self, path: str, baud: int, *, retries: int = 2, latency_ms: float = 16.0):
        self.path = path
        self.baud = int(baud)
        self.retries = int(retries)
        self.latency_ms = float(latency_ms)
        self.counters = PortCounters()
        self._port = None
        self._ph = None

    @property
    def protocol(self) -> str:
        return self.family.protocol

    @property
    def big_endian(self) -> bool:
        return self.family.big_endian

    # ------------------------------------------------------------------ lifecycle
    @property
    def is_open(self) -> bool:
        return self._port is not None

    def open(self) -> None:
        if self._port is not None:
            return
        if not os.path.exists(self.path):
            raise PortLost(f"{self.path}: no such serial port")
        if not stat.S_ISCHR(os.stat(self.path).st_mode):  # a folder, a file, a pipe
            raise PortLost(f"{self.path}: {NOT_A_SERIAL_PORT}")
        port = self._make_port()
        try:
            if not port.setBaudRate(self.baud):
                raise BusError(f"{self.path}: the SDK refuses baud {self.baud}")
        except OSError as e:
            if getattr(e, "errno", None) == errno.ENOTTY or "Inappropriate ioctl" in str(e):  # /dev/null, a sound card
                raise PortLost(f"{self.path}: {NOT_A_SERIAL_PORT}: it takes no serial settings ({e})") from None
            raise PortLost(f"{self.path}: cannot open: {e}") from None
        self._port = port

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None and getattr(port, "ser", None) is not None:
            try:
                port.ser.close()
            except OSError:
                pass

    def _lost(self, e: Exception) -> PortLost:
        self.counters.port_errors += 1
        self.close()
        return PortLost(f"{self.path}: port lost: {e}")

    def flush_input(self) -> None:
        """Discard stale bytes waiting in the input buffer (late or duplicated replies)."""
        try:
            termios.tcflush(self._port.ser.fileno(), termios.TCIFLUSH)
        except (termios.error, OSError, AttributeError, ValueError) as e:
            raise self._lost(e) from None

    def _sdk(self, fn, *args):
        """Call the SDK; pyserial errors become PortLost (and the SDK's busy flag is reset)."""
        if self._port is None:
            raise PortLost(f"{self.path}: port is not open")
        try:
            return fn(*args)
        except OSError as e:
            raise self._lost(e) from None
        finally:
            if self._port is not None:
                self._port.is_using = False

    # ------------------------------------------------------------------ value encoding (per bus)
    def encode(self, reg: Register, value: int) -> list[int]:
        return list(to_bytes(encode_value(reg, value), reg.size, self.big_endian))

    def decode(self, reg: Register, data: bytes | list[int], offset: int = 0) -> int:
        return decode_value(reg, from_bytes(bytes(data[offset : offset + reg.size]), self.big_endian))

    # ------------------------------------------------------------------ shared by both SDKs
    # ``self.sdk`` (the SDK module) and ``self._ph`` (its PacketHandler), bound by the subclass, have the
    # same names in dynamixel_sdk and scservo_sdk for everything below.
    def _make_port(self):
        cls = _counting_port_class(self.sdk.PortHandler, self.latency_ms, self.counters)
        return cls(self.path)

    def _ok(self, result: int) -> bool:
        if result == self.sdk.COMM_SUCCESS:
            return True
        if result == self.sdk.COMM_RX_TIMEOUT:
            self.counters.timeouts += 1
        elif result == self.sdk.COMM_RX_CORRUPT:
            self.counters.corrupt += 1
        return False

    def _attempts(self, retries: int | None = None):
        for k in range((self.retries if retries is None else retries) + 1):
            if k:
                self.counters.retries += 1
            yield k

    def read_raw(self, servo_id: int, address: int, length: int, *, retries: int | None = None
                 ) -> tuple[bytes, int]:  # fmt: skip
        """(data, error byte); raises CommError after ``retries`` (default: the port's)."""
        self.counters.count("read")
        for _ in self._attempts(retries):
            self.flush_input()
            data, result, err = self._sdk(self._ph.readTxRx, self._port, servo_id, address, length)
            if self._ok(result) and (not self._read_needs_full_reply or len(data) == length):
                return bytes(data), int(err)
        raise CommError(f"{self.path}: servo {servo_id}: no valid reply to read {address}+{length}")

    def write_raw(self, servo_id: int, address: int, data: list[int]) -> int:
        """Write and wait for the status; returns the error byte; raises CommError."""
        self.counters.count("write")
        for _ in self._attempts():
            self.flush_input()
            result, err = self._sdk(self._ph.writeTxRx, self._port, servo_id, address, len(data), list(data))
            if self._ok(result):
                return int(err)
        raise CommError(f"{self.path}: servo {servo_id}: no valid reply to write at {address}")

    def sync_write_raw(self, address: int, length: int, values: dict[int, list[int]]) -> None:
        """One Sync Write instruction (no reply)."""
        self.counters.count("sync_write")
        group = self.sdk.GroupSyncWrite(self._port, self._ph, address, length)
        for sid, data in values.items():
            group.addParam(sid, list(data))
        result = self._sdk(group.txPacket)
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(f"{self.path}: sync write failed: {self._ph.getTxRxResult(result)}")

    def _sync_read_replies(self, out: dict[int, BlockReply], length: int, rx_args: tuple, *, sid_at: int,
                           error_at: int, data_at: int, min_packet: int = 0) -> dict[int, BlockReply]:  # fmt: skip
        """Take the status packets of a Sync Read already sent, until every servo in ``out`` answered or
        the bus times out; a packet's ID, error byte and data sit at the given offsets of its bytes."""
        missing = set(out)
        while missing:
            pkt, result = self._sdk(self._ph.rxPacket, self._port, *rx_args)
            if result == self.sdk.COMM_RX_TIMEOUT:
                self.counters.timeouts += 1
                break
            if result != self.sdk.COMM_SUCCESS:
                self.counters.corrupt += 1
                if self._port.isPacketTimeout():
                    break
                continue  # a corrupt packet; the others may still be in the buffer
            sid = pkt[sid_at]
            if sid in missing and len(pkt) >= min_packet:
                missing.discard(sid)
                out[sid] = BlockReply(bytes(pkt[data_at : data_at + length]), int(pkt[error_at]))
        return out

    # ------------------------------------------------------------------ interface
    #: A read whose data is shorter than asked counts as no reply (the SDK may pass a short packet on).
    _read_needs_full_reply = False

    @abstractmethod
    def ping(self, servo_id: int, *, retries: int | None = None) -> int | None:
        """Model number, or None when nothing answers (after ``retries``, default: the port's)."""

    @abstractmethod
    def read_block(self, ids: list[int], address: int, length: int, *, fast: bool | None = None
                   ) -> dict[int, BlockReply]:  # fmt: skip
        """The same block from several servos, one attempt (callers decide on retries)."""

    def reboot(self, servo_id: int) -> bool:
        raise BusError(f"{self.protocol}: the protocol has no reboot instruction")

    def firmware_has_fast_sync_read(self, firmware: int) -> bool:
        return self.family.has_fast_sync_read(firmware)

    # ------------------------------------------------------------------ by name
    def read(self, servo_id: int, model: ServoModel, name: str) -> int:
        reg = model.table[name]
        data, err = self.read_raw(servo_id, reg.address, reg.size)
        return self.decode(reg, data)

    def write(self, servo_id: int, model: ServoModel, name: str, value: int) -> None:
        reg = model.table[name]
        if not reg.writable:
            raise BusError(f"{self.path}: servo {servo_id}: register {reg.name} is read-only")
        err = self.write_raw(servo_id, reg.address, self.encode(reg, value))
        if self.write_rejected(err):
            self.counters.servo_errors += 1
            raise ServoError(f"{self.path}: servo {servo_id}: write {reg.name} = {value} rejected: "
                             f"{self.describe_error(err)}", err)  # fmt: skip

    def sync_write(self, table: ControlTable, name: str, values: dict[int, int]) -> None:
        reg = table[name]
        self.sync_write_raw(reg.address, reg.size, {i: self.encode(reg, v) for i, v in values.items()})

    def write_rejected(self, error: int) -> bool:
        return False

    def describe_error(self, error: int) -> str:
        return f"error byte 0x{error:02X}"


# ============================================================================ Dynamixel
class DynamixelPort(ServoPort):
    """Dynamixel Protocol 2.0 through ``dynamixel_sdk``."""

    family = FAMILIES["dynamixel"]
    supports_reboot = True

    def __init__(self, path: str, baud: int, **kw):
        super().__init__(path, baud, **kw)
        try:
            import dynamixel_sdk as sdk
        except ImportError:
            raise _sdk_missing("dynamixel", "dynamixel_sdk") from None
        self.sdk = sdk
        self._ph = sdk.PacketHandler(2.0)

    def ping(self, servo_id: int, *, retries: int | None = None) -> int | None:
        self.counters.count("ping")
        for _ in self._attempts(retries):
            self.flush_input()
            model, result, _err = self._sdk(self._ph.ping, self._port, servo_id)
            if self._ok(result):
                return int(model)
        return None

    def broadcast_ping(self) -> dict[int, tuple[int, int]]:
        """{id: (model number, firmware)} of everything on the bus at this baud."""
        self.counters.count("broadcast_ping")
        self.flush_input()
        found, _result = self._sdk(self._ph.broadcastPing, self._port)
        return {int(i): (int(v[0]), int(v[1])) for i, v in found.items()}

    def read_block(self, ids: list[int], address: int, length: int, *, fast: bool | None = None
                   ) -> dict[int, BlockReply]:  # fmt: skip
        if not ids:
            return {}
        use_fast = self.fast_ok if fast is None else fast
        self.flush_input()
        if use_fast:
            self.counters.count("fast_sync_read")
            return self._fast_block(ids, address, length)
        self.counters.count("sync_read")
        out = {i: BlockReply(None) for i in ids}
        result = self._sdk(self._ph.syncReadTx, self._port, address, length, list(ids), len(ids), False)
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(f"{self.path}: sync read not sent: {self._ph.getTxRxResult(result)}")
        # Protocol 2.0 status: FF FF FD 00 ID LEN_L LEN_H 0x55 ERR PARAMS.. CRC_L CRC_H
        return self._sync_read_replies(out, length, (False,), sid_at=4, error_at=8, data_at=9)

    def _fast_block(self, ids: list[int], address: int, length: int) -> dict[int, BlockReply]:
        out = {i: BlockReply(None) for i in ids}
        result = self._sdk(self._ph.syncReadTx, self._port, address, length, list(ids), len(ids), True)
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(f"{self.path}: fast sync read not sent: {self._ph.getTxRxResult(result)}")
        raw, result, _err = self._sdk(self._ph.fastSyncReadRx, self._port, self.sdk.BROADCAST_ID,
                                      (length + 4) * len(ids))  # fmt: skip
        if not self._ok(result):
            return out
        raw = bytes(raw)
        step = length + 4
        for k in range(len(ids)):
            block = raw[k * step : (k + 1) * step]
            if len(block) < step:
                break
            sid = block[1]
            if sid in out:
                out[sid] = BlockReply(block[2 : 2 + length], block[0])
        return out

    def reboot(self, servo_id: int) -> bool:
        self.counters.count("reboot")
        self.flush_input()
        result, _err = self._sdk(self._ph.reboot, self._port, servo_id)
        return self._ok(result)

    def write_rejected(self, error: int) -> bool:
        return bool(error & 0x7F)

    def describe_error(self, error: int) -> str:
        return self._ph.getRxPacketError(error) or f"error byte 0x{error:02X}"


# ============================================================================ Feetech
class FeetechPort(ServoPort):
    """Feetech STS (``series="sts"``, little-endian) or SCS (``series="scs"``, big-endian) via ``scservo_sdk``."""

    _read_needs_full_reply = True

    def __init__(self, path: str, baud: int, *, series: str, **kw):
        super().__init__(path, baud, **kw)
        if series not in ("sts", "scs"):
            raise ValueError(f"series: expected 'sts' or 'scs', got {series!r}")
        try:
            import scservo_sdk as sdk
        except ImportError:
            raise _sdk_missing("feetech", "scservo_sdk") from None
        self.sdk = sdk
        self.series = series
        self.family = family(f"feetech-{series}")
        # The SDK's handler is protocol-agnostic at byte level; PacketHandler(end) only flips the global
        # word order, which this class never relies on.
        self._ph = sdk.PacketHandler(1 if self.big_endian else 0)

    def ping(self, servo_id: int, *, retries: int | None = None) -> int | None:
        """Ping, then read the model number (address 3) and decode it with this bus's word order."""
        self.counters.count("ping")
        for _ in self._attempts(retries):
            self.flush_input()
            pkt = [0, 0, servo_id, 2, self.sdk.INST_PING, 0]
            _rx, result, _err = self._sdk(self._ph.txRxPacket, self._port, pkt)
            if not self._ok(result):
                continue
            self.flush_input()
            data, result, _err = self._sdk(self._ph.readTxRx, self._port, servo_id, 3, 2)
            if self._ok(result) and len(data) == 2:
                return from_bytes(data, self.big_endian)
        return None

    def read_block(self, ids: list[int], address: int, length: int, *, fast: bool | None = None
                   ) -> dict[int, BlockReply]:  # fmt: skip
        if not ids:
            return {}
        out = {i: BlockReply(None) for i in ids}
        if not self.family.has_sync_read:
            # The SCS series has no Sync Read: one Read per servo.
            for sid in ids:
                self.counters.count("read")
                self.flush_input()
                data, result, err = self._sdk(self._ph.readTxRx, self._port, sid, address, length)
                if self._ok(result) and len(data) == length:
                    out[sid] = BlockReply(bytes(data), int(err))
            return out
        self.counters.count("sync_read")
        self.flush_input()
        result = self._sdk(self._ph.syncReadTx, self._port, address, length, list(ids), len(ids))
        if result != self.sdk.COMM_SUCCESS:
            raise BusError(f"{self.path}: sync read not sent: {self._ph.getTxRxResult(result)}")
        # Feetech status: FF FF ID LEN ERR PARAMS.. CHECKSUM
        return self._sync_read_replies(out, length, (), sid_at=2, error_at=4, data_at=5, min_packet=6 + length)

    def describe_error(self, error: int) -> str:
        names = self.family.error_names(error)
        return ", ".join(names) if names else "no error"


def make_port(protocol: str, path: str, baud: int, **kw) -> ServoPort:
    """The port of ``protocol``'s family; a ValueError names the known protocols."""
    fam = family(protocol)
    if fam.series is None:
        return DynamixelPort(path, baud, **kw)
    return FeetechPort(path, baud, series=fam.series, **kw)
