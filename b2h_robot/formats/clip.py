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

from b2h_robot.common.rates import FPS_RANGE as FPS_RANGE  # the one frame-rate rule, re-exported here
from b2h_robot.common.rates import fps_problem as fps_problem
from b2h_robot.formats.files import NPY_MAGIC, ZIP_MAGIC, ClipFormatError, head_bytes, what_it_is_instead
from b2h_robot.skeleton.joints import N_ARM, N_HAND

CLIP_FORMAT_VERSION = 1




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
    """``value`` read from a file as a frame rate in :data:`FPS_RANGE`; else ClipFormatError naming ``where`` (the
    file), ``field`` (``"key 'fps'"``, ``"key 'mocap_framerate'"``, ...) and the value (:func:`fps_problem`)."""
    if isinstance(value, np.ndarray) and value.size == 1:
        value = value.reshape(()).item()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    problem = fps_problem(value)
    if problem is not None:
        raise ClipFormatError(f"{where}: {field} {problem}")
    return float(value)


def save_clip(clip: Clip, path: str | Path) -> Path:
    """Write ``clip`` to ``path`` (``.npz`` added if missing; ``.NPZ``, any case, is kept as given); returns the
    path written."""
    clip.validate(str(path))
    path = Path(path)
    if path.suffix.lower() != ".npz":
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


NPZ_ARCHIVE = "an .npz archive (a zip of .npy arrays)"


def read_npz(path: Path, what: str = ".npz") -> dict[str, np.ndarray]:
    """All arrays of an ``.npz`` (no pickles); ClipFormatError naming the file if it is missing or not
    a readable ``what``.

    The file's first bytes are checked before numpy sees it: numpy takes anything that is neither a zip nor an
    ``.npy`` for a pickle and says so, inviting an unsafe load of what may be a text file."""
    path = Path(path)
    head = head_bytes(path)
    if not head.startswith(ZIP_MAGIC):
        raise ClipFormatError(what_it_is_instead(path, head, NPZ_ARCHIVE))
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
    head = head_bytes(path)
    if not head.startswith(NPY_MAGIC):
        raise ClipFormatError(what_it_is_instead(path, head, "an .npy array file"))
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
