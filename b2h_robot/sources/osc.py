"""A small OSC 1.0 decoder (Open Sound Control 1.0 specification), written for the VMC receiver.

Only decoding, only what arrives over UDP: a packet is either a message (``/address``, a type tag
string ``,fff...`` and big-endian arguments, everything padded to 4 bytes) or a bundle
(``#bundle\\0``, an 8-byte time tag, then elements each prefixed by a big-endian int32 size, nested
bundles allowed).  Anything that cannot be parsed (a size or string running past the end, a packet or bundle
element whose size is not a multiple of 4, an unknown type tag, a string that is not UTF-8) raises :class:`OscError`
with the reason, so the caller can count and drop it; nothing here allocates more than the packet's own size.  Not
checked, as most OSC receivers do not: the values of padding bytes, and bytes after a message's last argument.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

__all__ = ["OscError", "OscMessage", "OscBundle", "decode_packet", "message_layout", "MAX_BUNDLE_DEPTH"]

MAX_BUNDLE_DEPTH = 8
_BUNDLE_TAG = b"#bundle\x00"
_I32 = struct.Struct(">i")
_U64 = struct.Struct(">Q")
#: Fixed-size numeric arguments by type tag (struct codes): float32, int32, float64, int64, timetag (uint64).
_NUMERIC_CODES = {"f": "f", "i": "i", "d": "d", "h": "q", "t": "Q"}
#: Decoding plans by type tag string (bounded: a sender inventing tag strings cannot grow it).
_PLANS: dict[str, tuple] = {}
_MAX_PLANS = 256


def _plan(tags: str) -> tuple:
    """The type tags as steps: a struct for each run of fixed-size numeric tags, else the tag itself."""
    plan = _PLANS.get(tags)
    if plan is not None:
        return plan
    steps: list = []
    run = ""
    for tag in tags:
        if tag in _NUMERIC_CODES:
            run += _NUMERIC_CODES[tag]
            continue
        if run:
            steps.append(struct.Struct(">" + run))
            run = ""
        steps.append(tag)
    if run:
        steps.append(struct.Struct(">" + run))
    plan = tuple(steps)
    if len(_PLANS) < _MAX_PLANS:
        _PLANS[tags] = plan
    return plan


class OscError(ValueError):
    """A datagram that is not valid OSC 1.0; ``reason`` is a short counter key."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@dataclass(frozen=True)
class OscMessage:
    address: str
    args: tuple  # decoded arguments (int, float, str, bytes, bool, None)
    typetags: str  # without the leading comma


@dataclass(frozen=True)
class OscBundle:
    timetag: int  # NTP 64-bit time tag (1 = "immediately")
    elements: tuple  # OscMessage | OscBundle


OscPacket = OscMessage | OscBundle


def _read_string(data: bytes, pos: int) -> tuple[str, int]:
    end = data.find(b"\x00", pos)
    if end < 0:
        raise OscError("malformed", "unterminated string")
    raw = data[pos:end]
    nxt = (end + 4) & ~3  # the terminator plus padding to a multiple of 4
    if nxt > len(data):
        raise OscError("malformed", "string padding runs past the end")
    try:
        return raw.decode("utf-8"), nxt
    except UnicodeDecodeError:
        raise OscError("malformed", "string is not UTF-8") from None


def _need(data: bytes, pos: int, n: int) -> None:
    if pos + n > len(data):
        raise OscError("malformed", "argument runs past the end")


def _decode_message(data: bytes) -> OscMessage:
    address, pos = _read_string(data, 0)
    if not address.startswith("/"):
        raise OscError("malformed", "address does not start with '/'")
    if pos >= len(data):
        return OscMessage(address, (), "")  # OSC 1.0 allows a missing type tag string (no arguments)
    tags, pos = _read_string(data, pos)
    if not tags.startswith(","):
        raise OscError("malformed", "type tag string does not start with ','")
    tags = tags[1:]
    args: list = []
    for tag in _plan(tags):
        if tag.__class__ is struct.Struct:  # a run of fixed-size numeric arguments, unpacked at once
            _need(data, pos, tag.size)
            args.extend(tag.unpack_from(data, pos))
            pos += tag.size
        elif tag == "s" or tag == "S":
            s, pos = _read_string(data, pos)
            args.append(s)
        elif tag == "b":
            _need(data, pos, 4)
            n = _I32.unpack_from(data, pos)[0]
            pos += 4
            if n < 0:
                raise OscError("malformed", "negative blob size")
            _need(data, pos, n)
            args.append(bytes(data[pos : pos + n]))
            pos += (n + 3) & ~3
        elif tag in "crm":
            _need(data, pos, 4)
            args.append(bytes(data[pos : pos + 4]))
            pos += 4
        elif tag == "T":
            args.append(True)
        elif tag == "F":
            args.append(False)
        elif tag in "NI":
            args.append(None)
        else:
            raise OscError("malformed", f"unsupported type tag {tag!r}")
    if pos > len(data):
        raise OscError("malformed", "argument padding runs past the end")
    return OscMessage(address, tuple(args), tags)


def _decode(data: bytes, depth: int, keep=None) -> OscPacket:
    if not data:
        raise OscError("malformed", "empty packet")
    if len(data) % 4:
        raise OscError("malformed", f"size {len(data)} is not a multiple of 4")
    if data[:1] == b"/":
        return _decode_message(data)
    if data[:8] == _BUNDLE_TAG:
        if depth >= MAX_BUNDLE_DEPTH:
            raise OscError("malformed", f"bundles nested deeper than {MAX_BUNDLE_DEPTH}")
        if len(data) < 16:
            raise OscError("malformed", "bundle shorter than its header")
        timetag = _U64.unpack_from(data, 8)[0]
        pos = 16
        size = len(data)
        elements = []
        unpack_i32 = _I32.unpack_from
        while pos < size:
            if pos + 4 > size:
                raise OscError("malformed", "argument runs past the end")
            n = unpack_i32(data, pos)[0]
            pos += 4
            if n <= 0 or n % 4 or pos + n > size:
                raise OscError("malformed", f"bad bundle element size {n}")
            raw = data[pos : pos + n]
            pos += n
            if keep is not None and data[pos - n] == 0x2F and not keep(raw):  # 0x2F: b"/", a message
                continue  # a message the caller does not want: framing checked, contents not decoded
            elements.append(_decode(raw, depth + 1, keep))
        return OscBundle(timetag, tuple(elements))
    raise OscError("malformed", "neither a message ('/') nor a bundle ('#bundle')")


def decode_packet(data: bytes, keep=None) -> OscPacket:
    """Decode one UDP datagram; raises :class:`OscError` (``reason == "malformed"``) if invalid.

    ``keep(raw_message_bytes) -> bool``, if given, is asked about every message inside a bundle
    before it is decoded; messages it declines are left out of the result (the bundle's framing is
    still checked), which lets a receiver skip the many messages it does not use cheaply.
    """
    return _decode(bytes(data), 0, keep)


_NUMERIC_SIZES = {"f": 4, "i": 4, "d": 8, "h": 8, "t": 8}


def message_layout(data: bytes, start: int, end: int) -> tuple[str, str, int, list[tuple[int, int]]] | None:
    """Where the numbers are in the message ``data[start:end]``: ``(address, type tags without the comma,
    offset of the first argument, [(start, end) of each run of fixed-size numeric arguments])``, offsets
    into ``data``; None if the message does not decode (or has no type tags)."""
    msg = data[start:end]
    try:
        decoded = _decode_message(msg)
        _, pos = _read_string(msg, 0)
        if pos >= len(msg):
            return None
        _, pos = _read_string(msg, pos)
    except OscError:
        return None
    first = pos
    runs: list[tuple[int, int]] = []
    for tag in decoded.typetags:
        n = _NUMERIC_SIZES.get(tag)
        if n is not None:
            if runs and runs[-1][1] == start + pos:
                runs[-1] = (runs[-1][0], start + pos + n)
            else:
                runs.append((start + pos, start + pos + n))
            pos += n
        elif tag == "s" or tag == "S":
            _, pos = _read_string(msg, pos)
        elif tag == "b":
            pos += 4 + ((_I32.unpack_from(msg, pos)[0] + 3) & ~3)
        elif tag in "crm":
            pos += 4
    return decoded.address, decoded.typetags, start + first, runs
