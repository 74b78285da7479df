"""Plain CDR (XCDR1, little endian) for the ROS 2 messages of the MCAP recordings (:mod:`.ros2_bag`).

The rules: a 4-byte encapsulation header ``00 01 00 00`` (CDR_LE, options 0); alignment is relative to the first
byte after it; a primitive aligns to its own size; a string is a uint32 length (its UTF-8 bytes and the NUL) then
the bytes and the NUL; a sequence is a uint32 count then its elements; a struct is its fields in order.

:class:`CdrWriter` writes any message field by field.  :class:`TfEncoder` writes the recorder's ``/tf`` message
(the whole frame tree, 51 transforms, every tick) from a template: the frame names never change, so every number
sits at the same byte offset in every message, and a tick fills the stamps and the quaternions in with two numpy
assignments instead of some 750 field writes (``b2h-robot run --profile``'s ``sink record:...mcap`` row).  The
bytes are those of ``mcap-ros2-support``'s encoder for the same message, tested byte for byte.  Reading back,
:meth:`TfEncoder.rotations_of` takes the quaternions out of such a message the same way (any other message is
decoded field by field by the reader).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

ENCAPSULATION_CDR_LE = b"\x00\x01\x00\x00"
_I32, _U32, _F64 = struct.Struct("<i"), struct.Struct("<I"), struct.Struct("<d")


class CdrWriter:
    """A CDR body written field by field; :meth:`bytes` is the message with its encapsulation header."""

    def __init__(self) -> None:
        self.body = bytearray()

    def align(self, n: int) -> None:
        pad = -len(self.body) % n
        if pad:
            self.body += bytes(pad)

    def u8(self, v: int) -> None:
        self.body.append(v & 0xFF)

    def i32(self, v: int) -> None:
        self.align(4)
        self.body += _I32.pack(v)

    def u32(self, v: int) -> None:
        self.align(4)
        self.body += _U32.pack(v)

    def f64(self, v: float) -> None:
        self.align(8)
        self.body += _F64.pack(v)

    def string(self, s: str) -> None:
        raw = s.encode("utf-8") + b"\x00"
        self.u32(len(raw))
        self.body += raw

    def strings(self, items: Sequence[str]) -> None:
        self.u32(len(items))
        for s in items:
            self.string(s)

    def f64s(self, values: Any) -> None:
        """A ``float64[]``: the count, then (aligned to 8 when there are any) the values."""
        a = np.asarray(values, dtype="<f8").ravel()
        self.u32(a.size)
        if a.size:
            self.align(8)
            self.body += a.tobytes()

    def header(self, sec: int, nanosec: int, frame_id: str) -> None:
        """A ``std_msgs/Header``: ``builtin_interfaces/Time stamp`` (int32 sec, uint32 nanosec), ``frame_id``."""
        self.i32(sec)
        self.u32(nanosec)
        self.string(frame_id)

    def bytes(self) -> bytes:
        return ENCAPSULATION_CDR_LE + bytes(self.body)


def split_stamp(t_ns: int) -> tuple[int, int]:
    """Nanoseconds since the epoch as a ROS time: (sec, nanosec)."""
    return int(t_ns // 1_000_000_000), int(t_ns % 1_000_000_000)


def joint_state(t_ns: int, names: Sequence[str], position: Any, frame_id: str = "") -> bytes:
    """``sensor_msgs/JointState`` with positions only (empty velocity and effort)."""
    w = CdrWriter()
    w.header(*split_stamp(t_ns), frame_id)
    w.strings(names)
    w.f64s(position)
    w.f64s(())
    w.f64s(())
    return w.bytes()


def diagnostic_array(t_ns: int, statuses: Sequence[dict[str, Any]], frame_id: str = "") -> bytes:
    """``diagnostic_msgs/DiagnosticArray``; each status a dict ``level`` (0-3), ``name``, ``message``,
    ``hardware_id`` and ``values`` (a list of ``{"key": str, "value": str}``)."""
    w = CdrWriter()
    w.header(*split_stamp(t_ns), frame_id)
    w.u32(len(statuses))
    for s in statuses:
        w.u8(int(s["level"]))
        w.string(s["name"])
        w.string(s["message"])
        w.string(s["hardware_id"])
        values = s["values"]
        w.u32(len(values))
        for kv in values:
            w.string(kv["key"])
            w.string(kv["value"])
    return w.bytes()


class TfEncoder:
    """``tf2_msgs/TFMessage`` of a fixed frame tree: ``parents[k] -> children[k]``, every transform stamped with
    the message's one instant, its translation fixed (``translations_m (n, 3)``), its rotation given per
    message."""

    def __init__(self, parents: Sequence[str], children: Sequence[str], translations_m: np.ndarray) -> None:
        tr = np.asarray(translations_m, dtype=np.float64)
        n = len(children)
        if len(parents) != n or tr.shape != (n, 3):
            raise ValueError(f"TfEncoder: {len(parents)} parents, {n} children and translations of shape "
                             f"{tr.shape}; expected one parent and one (3,) translation per child")  # fmt: skip
        w = CdrWriter()
        w.u32(n)
        stamp_at, quat_at = [], []
        for k in range(n):
            w.align(4)
            stamp_at.append(len(w.body))
            w.header(0, 0, parents[k])
            w.string(children[k])
            for v in tr[k]:
                w.f64(float(v))
            quat_at.append(len(w.body))
            for _ in range(4):
                w.f64(0.0)
        self.n = n
        self._template = np.frombuffer(w.bytes(), dtype=np.uint8).copy()
        head = len(ENCAPSULATION_CDR_LE)
        # byte positions of every stamp (8 bytes: sec, nanosec) and every quaternion (32 bytes: x, y, z, w)
        self._stamp_bytes = (np.asarray(stamp_at)[:, None] + head + np.arange(8)).ravel()
        self._quat_bytes = (np.asarray(quat_at)[:, None] + head + np.arange(32)).ravel()
        # every other byte (counts, names, translations, padding) is the same in every message of this tree
        fixed = np.ones(len(self._template), dtype=bool)
        fixed[self._stamp_bytes] = False
        fixed[self._quat_bytes] = False
        self._fixed_bytes = np.flatnonzero(fixed)
        self._fixed_values = self._template[self._fixed_bytes]

    def encode(self, quats_xyzw: np.ndarray, t_ns: int) -> bytes:
        """The message for rotations ``(n, 4)`` (x, y, z, w) at ``t_ns`` (nanoseconds since the epoch)."""
        q = np.ascontiguousarray(quats_xyzw, dtype="<f8")
        if q.shape != (self.n, 4):
            raise ValueError(f"TfEncoder.encode: expected rotations of shape ({self.n}, 4), got {q.shape}")
        sec, nanosec = split_stamp(t_ns)
        buf = self._template.copy()
        buf[self._stamp_bytes] = np.frombuffer((_I32.pack(sec) + _U32.pack(nanosec)) * self.n, dtype=np.uint8)
        buf[self._quat_bytes] = q.view(np.uint8).ravel()
        return buf.tobytes()

    def rotations_of(self, data: bytes) -> np.ndarray | None:
        """The rotations ``(n, 4)`` (x, y, z, w) of a message of this tree (what :meth:`encode` wrote, any stamp);
        None for any other message (other frames, names, translations or padding): decode that one field by
        field."""
        if len(data) != len(self._template):
            return None
        buf = np.frombuffer(data, dtype=np.uint8)
        if not np.array_equal(buf[self._fixed_bytes], self._fixed_values):
            return None
        return buf[self._quat_bytes].view("<f8").reshape(self.n, 4).astype(np.float64)
