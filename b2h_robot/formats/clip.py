"""The clip file (``.npz``), the exchange format of every b2h-robot tool (docs/conventions.md).

Keys: ``fps`` (float), ``arms`` float32 (T, 6, 3) axis-angle, optional ``hands`` float32
(T, 2, 16, 3) axis-angle, ``meta`` (JSON string: source, original skeleton, licence note, ...).
Extra arrays (for example a recording's ``t_s`` timestamps or ``robot_<hand>`` joint angles) are
kept in :attr:`Clip.extra` and round-trip unchanged.
"""

from __future__ import annotations

import json
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.skeleton.joints import N_ARM, N_HAND

CLIP_FORMAT_VERSION = 1

#: The frame rates a motion file may have (fps, inclusive).  Motion capture rarely exceeds 480 fps and nothing
#: below one frame a second is motion: a rate outside this range is a broken header or key (a BVH ``Frame Time``
#: of 1e-300 s, an ``fps`` of 1e300), refused naming the file, the field and the value.
FPS_RANGE = (1.0, 1000.0)

_ZIP_MAGIC = (b"PK\x03\x04", b"PK\x05\x06")  # a zip's first local header, or an empty zip's end record
_NPY_MAGIC = b"\x93NUMPY"


class ClipFormatError(ValueError):
    """A clip (or another motion file) is malformed; the message names the file and the key/line."""


@dataclass
class Clip:
    fps: float
    arms: np.ndarray  # (T, 6, 3) float32 axis-angle
    hands: np.ndarray | None = None  # (T, 2, 16, 3) float32 axis-angle
    meta: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.validate("<clip>")

    @property
    def n_frames(self) -> int:
        return int(self.arms.shape[0])

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.fps

    def validate(self, where: str) -> None:
        self.fps = check_fps(self.fps, where, "key 'fps'")
        arms = np.asarray(self.arms)
        if arms.ndim != 3 or arms.shape[1:] != (N_ARM, 3):
            raise ClipFormatError(f"{where}: key 'arms' must have shape (T, {N_ARM}, 3), got {arms.shape}")
        self.arms = _finite_float32(arms, "arms", where)
        if self.hands is not None:
            hands = np.asarray(self.hands)
            if hands.ndim != 4 or hands.shape[1:] != (2, N_HAND, 3):
                raise ClipFormatError(
                    f"{where}: key 'hands' must have shape (T, 2, {N_HAND}, 3), got {hands.shape}"
                )
            if hands.shape[0] != arms.shape[0]:
                raise ClipFormatError(
                    f"{where}: key 'hands' has {hands.shape[0]} frames but 'arms' has {arms.shape[0]}"
                )
            self.hands = _finite_float32(hands, "hands", where)
        if not isinstance(self.meta, dict):
            raise ClipFormatError(f"{where}: key 'meta' must be a JSON object, got {type(self.meta).__name__}")

    def slice(self, start: int, stop: int) -> Clip:
        return Clip(
            fps=self.fps,
            arms=self.arms[start:stop],
            hands=None if self.hands is None else self.hands[start:stop],
            meta=dict(self.meta),
            extra={k: v[start:stop] if v.ndim and v.shape[0] == self.n_frames else v for k, v in self.extra.items()},
        )


_RESERVED = {"fps", "arms", "hands", "meta"}


def check_fps(value: Any, where: str, field: str = "key 'fps'") -> float:
    """``value`` as a frame rate in :data:`FPS_RANGE`; else ClipFormatError naming ``where`` (the file), ``field``
    (``"key 'fps'"``, ``"Frame Time"``, ...) and the value."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ClipFormatError(f"{where}: {field} must be a number, got {value!r}")
    fps = float(value)
    lo, hi = FPS_RANGE
    if not np.isfinite(fps) or fps <= 0:
        raise ClipFormatError(f"{where}: {field} must be a positive, finite frame rate, got {fps:g}")
    if not lo <= fps <= hi:
        raise ClipFormatError(f"{where}: {field} must be a plausible frame rate, {lo:g} to {hi:g} fps, got {fps:g}")
    return fps


def save_clip(clip: Clip, path: str | Path) -> Path:
    """Write ``clip`` to ``path`` (``.npz`` added if missing); returns the path written."""
    clip.validate(str(path))
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = dict(clip.meta)
    meta.setdefault("format_version", CLIP_FORMAT_VERSION)
    arrays: dict[str, Any] = {
        "fps": np.float64(clip.fps),
        "arms": clip.arms.astype(np.float32),
        "meta": np.array(json.dumps(meta, sort_keys=True)),
    }
    if clip.hands is not None:
        arrays["hands"] = clip.hands.astype(np.float32)
    for k, v in clip.extra.items():
        if k in _RESERVED:
            raise ClipFormatError(f"{path}: extra key {k!r} clashes with a reserved clip key")
        arrays[k] = np.asarray(v)
    tmp = path.with_name(path.name + ".tmp.npz")
    try:
        np.savez_compressed(tmp, **arrays)
        tmp.replace(path)
    except BaseException:
        tmp.unlink(missing_ok=True)  # no half-written file left beside the path
        raise
    return path


def _finite_float32(a: np.ndarray, key: str, where: str) -> np.ndarray:
    """``a`` as float32, refused unless it holds real numbers that stay finite in float32 (a float64 1e200 would
    become inf in the cast, after a check of the float64 values)."""
    if a.dtype == bool or not (np.issubdtype(a.dtype, np.integer) or np.issubdtype(a.dtype, np.floating)):
        raise ClipFormatError(f"{where}: key '{key}' must hold numbers, got dtype {a.dtype}")
    with np.errstate(over="ignore", invalid="ignore"):
        f = a.astype(np.float32, copy=False)
    if not np.all(np.isfinite(f)):
        raise ClipFormatError(f"{where}: key '{key}' holds non-finite values (NaN, inf, or beyond float32's range)")
    return f


def _not_a(path: Path, head: bytes, archive: str) -> str:
    """Why the file starting with ``head`` is not ``archive`` (``"an .npy array file"``), in words: what it is
    instead (text, UTF-16, a pickle, ...), never numpy's advice to unpickle it."""
    if not head:
        return f"{path}: an empty file, not {archive}"
    if head.startswith(_NPY_MAGIC):
        return f"{path}: a single .npy array, not {archive}"
    if head.startswith(_ZIP_MAGIC):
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


def _head(path: Path, n: int = 512) -> bytes:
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


def read_text_file(path: str | Path, what: str) -> str:
    """The text of a small UTF-8 file (a UTF-8 byte-order mark allowed), ``what`` (``"a joint map"``) in messages;
    ClipFormatError naming the file when it is missing, unreadable, UTF-16, binary or not UTF-8."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ClipFormatError(f"{path}: file not found") from None
    except OSError as e:
        raise ClipFormatError(f"{path}: cannot read ({e})") from None
    not_text = not_utf8_text(raw)
    if not_text:
        raise ClipFormatError(f"{path}: {not_text}, not {what} (UTF-8 text; save it as UTF-8)")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ClipFormatError(
            f"{path}: not UTF-8 text (byte 0x{raw[e.start]:02x} at offset {e.start}), so not {what}; save it as UTF-8"
        ) from None


NPZ_ARCHIVE = "an .npz archive (a zip of .npy arrays)"


def read_npz(path: Path, what: str = ".npz") -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` (no pickles); ClipFormatError naming the file if it is missing or not
    a readable ``what``.

    The file's first bytes are checked before numpy sees it: numpy takes anything that is neither a zip nor an
    ``.npy`` for a pickle and says so, inviting an unsafe load of what may be a text file."""
    path = Path(path)
    head = _head(path)
    if not head.startswith(_ZIP_MAGIC):
        raise ClipFormatError(_not_a(path, head, NPZ_ARCHIVE))
    try:
        with np.load(path, allow_pickle=False) as z:
            out = {}
            for k in z.files:
                try:
                    out[k] = z[k]
                except ValueError as e:
                    if "pickle" in str(e):  # an object array; never loaded
                        why = "it holds Python objects, which are not loaded"
                        raise ClipFormatError(f"{path}: key {k!r}: not a readable {what} ({why})") from None
                    raise
            return out
    except ClipFormatError:
        raise
    except FileNotFoundError:
        raise ClipFormatError(f"{path}: file not found") from None
    except (zipfile.BadZipFile, OSError, ValueError, EOFError) as e:
        raise ClipFormatError(f"{path}: not a readable {what} ({type(e).__name__}: {e})") from None


def load_npy(path: Path, what: str = ".npy array", *, mmap_mode: str | None = None) -> np.ndarray:
    """One ``.npy`` array (no pickles); ClipFormatError naming the file if it is missing or not an ``.npy``."""
    path = Path(path)
    head = _head(path)
    if not head.startswith(_NPY_MAGIC):
        raise ClipFormatError(_not_a(path, head, "an .npy array file"))
    try:
        return np.load(path, mmap_mode=mmap_mode, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        if "pickle" in str(e):
            raise ClipFormatError(f"{path}: not a readable {what} (it holds Python objects, which are not loaded)"
                                  ) from None
        raise ClipFormatError(f"{path}: not a readable {what} ({type(e).__name__}: {e})") from None


def load_clip(path: str | Path) -> Clip:
    """Read and validate a clip file; errors name the file and the offending key."""
    path = Path(path)
    return clip_from_arrays(read_npz(path, ".npz clip"), path)


def clip_from_arrays(data: dict[str, np.ndarray], path: str | Path) -> Clip:
    """The clip of the arrays of a clip ``.npz`` (:func:`read_npz`); errors name ``path`` and the key."""
    for key in ("fps", "arms"):
        if key not in data:
            raise ClipFormatError(f"{path}: missing key {key!r} (found {sorted(data)})")
    meta: dict[str, Any] = {}
    if "meta" in data:
        try:
            meta = json.loads(str(data["meta"]))
        except json.JSONDecodeError as e:
            raise ClipFormatError(f"{path}: key 'meta' is not valid JSON ({e})") from None
        if not isinstance(meta, dict):
            raise ClipFormatError(f"{path}: key 'meta' must be a JSON object")
    fps_arr = np.asarray(data["fps"])
    if fps_arr.size != 1:
        raise ClipFormatError(f"{path}: key 'fps' must be a scalar, got shape {fps_arr.shape}")
    extra = {k: v for k, v in data.items() if k not in _RESERVED}
    clip = Clip.__new__(Clip)
    clip.fps = check_fps(fps_arr, str(path), "key 'fps'")
    clip.arms = data["arms"]
    clip.hands = data.get("hands")
    clip.meta = meta
    clip.extra = extra
    clip.validate(str(path))
    return clip
