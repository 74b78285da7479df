"""What a file is, from its first bytes: an ``.npz`` or ``.npy``, a pickle, UTF-8, UTF-16 or binary text.

The readers of :mod:`b2h_robot.formats` call these before handing a file to numpy or a text parser, so that a file
that is not what its name says is named for what it is (never numpy's advice to unpickle it) and small text files
(joint maps, split CSVs) are read as UTF-8 with a message naming the file when they are not.
"""

from __future__ import annotations

from pathlib import Path

ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first local header, or an empty zip's end record
NPY_MAGIC = b"\x93NUMPY"


class ClipFormatError(ValueError):
    """A clip (or another motion file) is malformed; the message names the file and the key/line.

    (Defined here, beside the checks of what a file is, and importable from :mod:`b2h_robot.formats.clip`.)"""


def what_it_is_instead(path: Path, head: bytes, archive: str) -> str:
    """Why the file starting with ``head`` is not ``archive`` (``"an .npy array file"``), in words: what it is
    instead (text, UTF-16, a pickle, ...), never numpy's advice to unpickle it."""
    if not head:
        return f"{path}: an empty file, not {archive}"
    if head.startswith(NPY_MAGIC):
        return f"{path}: a single .npy array, not {archive}"
    if head.startswith(ZIP_MAGIC):
        return f"{path}: a zip archive (an .npz?), not {archive}"
    if head[:1] == b"\x80":  # the opcode every pickle of protocol 2 or later starts with
        return f"{path}: a Python pickle, not {archive}; pickles are never loaded"
    kind = not_utf8_text(head)
    if kind is None:
        try:
            head.decode("utf-8")
            kind = "a text file"
        except UnicodeDecodeError as e:
            kind = "a binary file" if e.start < len(head) - 4 else "a text file"  # (a character cut by the 512 bytes)
    return f"{path}: not {archive}; it is {kind}"


def head_bytes(path: Path, n: int = 512) -> bytes:
    try:
        with open(path, "rb") as f:
            return f.read(n)
    except FileNotFoundError:
        raise ClipFormatError(f"{path}: file not found") from None
    except IsADirectoryError:
        raise ClipFormatError(f"{path}: a folder, not a file") from None
    except OSError as e:
        raise ClipFormatError(f"{path}: cannot read ({e})") from None


_BOMS = (
    (b"\xff\xfe\x00\x00", "UTF-32"), (b"\x00\x00\xfe\xff", "UTF-32"), (b"\xff\xfe", "UTF-16"), (b"\xfe\xff", "UTF-16"),
)  # fmt: skip


def not_utf8_text(raw: bytes) -> str | None:
    """What ``raw`` is when it is plainly not ASCII / UTF-8 text (a UTF-16 or UTF-32 file, a binary file), in
    words (``"a UTF-16 text file (byte-order mark FF FE)"``); None when it may be text (bytes that do not decode are
    left to the caller: a BVH's comments may be Latin-1)."""
    for bom, enc in _BOMS:
        if raw.startswith(bom):
            return f"a {enc} text file (byte-order mark {bom.hex(' ').upper()})"
    nul = raw.find(b"\x00")
    if nul < 0:
        return None
    head = raw[:4096]
    even, odd = head[0::2].count(0) / max(1, len(head[0::2])), head[1::2].count(0) / max(1, len(head[1::2]))
    if len(head) >= 8 and max(even, odd) >= 0.7 and min(even, odd) <= 0.1:  # ASCII text as UTF-16 LE or BE
        return "a UTF-16 text file (every other byte NUL, no byte-order mark)"
    return f"a binary file (a NUL byte at offset {nul})"


def read_text_file(path: str | Path, what: str, *, expected: str = "UTF-8 text", lenient: bool = False) -> str:
    """The text of a small UTF-8 file (a UTF-8 byte-order mark allowed), ``what`` (``"a joint map"``) in messages;
    ClipFormatError naming the file when it is missing, unreadable, UTF-16 or binary (``expected`` says what it
    should be), or not UTF-8.  ``lenient``: bytes that do not decode become U+FFFD instead (a BVH's comments may be
    Latin-1)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ClipFormatError(f"{path}: file not found") from None
    except OSError as e:
        raise ClipFormatError(f"{path}: cannot read ({e})") from None
    not_text = not_utf8_text(raw)
    if not_text:
        raise ClipFormatError(f"{path}: {not_text}, not {what} ({expected}; save it as UTF-8)")
    if lenient:
        return raw.decode("utf-8-sig", errors="replace")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ClipFormatError(
            f"{path}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start}), so not {what}; save it as UTF-8"
        ) from None
