"""Memory-mapped training windows from the Body2Hands release (all speakers, little RAM).

The release stores, per speaker, ``video_data/<speaker>/train/full_bodies2.npy`` ``(N, 64, 6J)`` and
``full_hands2.npy`` ``(N, 64, 252)`` (6D rotations; about 139K windows over eight speakers, some GB
as float32).  The clip path of ``b2h-robot train`` (``collect_clips`` -> ``make_windows``) reads all of
it into memory and keeps every standardised window there.  Here the arrays are opened with
``np.load(mmap_mode="r")`` and stay on disk: a batch is read, mapped to the canonical joints by the
formats engineer's reader (:func:`b2h_robot.formats.body2hands.arms_from_b2h` and
:func:`~b2h_robot.formats.body2hands.hands_from_b2h`: Adam finger joints -> our 2 x 16, the
rotation transpose), turned into 6D by :mod:`b2h_robot.evaluate.dataset` and standardised when it is
used.  The windows are exactly those of the clip path: one per release window (a Body2Hands window is
64 frames, so ``make_windows`` cuts it once), in the same order, split by speaker with the same
:func:`~b2h_robot.evaluate.dataset.split_clips` (one "clip" per speaker folder), and standardised with
the same statistics (computed here in float64 chunks in one pass over the training windows).

Use: ``b2h-robot train --mmap --data video_data/ --out runs/b2h`` (with ``--distributed`` under
torchrun too); in code :meth:`Body2HandsMmap.open` and :func:`mmap_trainer_class`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.evaluate.dataset import (
    NamedClip,
    Split,
    hands_to_6d,
    split_clips,
)
from b2h_robot.formats.body2hands import (
    Body2HandsScan,
    arms_from_b2h,
    body2hands_takes,
    hands_from_b2h,
    pair_problem,
)
from b2h_robot.formats.clip import ClipFormatError
from b2h_robot.formats.datasets import mmap_needs_a_root
from b2h_robot.skeleton import arm_input as arm_input_mod

__all__ = ["Body2HandsMmap", "DatasetMmap", "SpeakerArrays", "MmapWindows", "TakeWindows", "mmap_trainer_class",
           "open_mmap"]

B2H_FPS = 30.0
_CHUNK = 64  # windows per read when converting or computing statistics
CACHE_FORMAT = "b2h-mmap-cache-v1"


def open_mmap(path: Path) -> np.ndarray:
    """``np.load(path, mmap_mode="r")`` with errors that name the file."""
    if not path.is_file():
        raise ClipFormatError(f"{path}: file not found")
    try:
        arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise ClipFormatError(f"{path}: not a readable .npy array ({e})") from None
    if arr.ndim != 3:
        raise ClipFormatError(f"{path}: expected (N, T, C) windows, got shape {arr.shape}")
    return arr


@dataclass
class SpeakerArrays:
    """One Body2Hands data folder, memory-mapped."""

    folder: Path
    speaker: str
    bodies: np.ndarray  # (N, 64, 6J) memmap
    hands: np.ndarray  # (N, 64, 252) memmap
    arm_input: str = arm_input_mod.LEGACY  # the network's arm input representation (model.arm_input)
    cache_x: np.ndarray | None = None  # (N, 64, in_dim) network input memmap, when a cache was built
    cache_y: np.ndarray | None = None  # (N, 64, 192)

    @property
    def n_windows(self) -> int:
        return int(self.bodies.shape[0])

    @property
    def window_frames(self) -> int:
        return int(self.bodies.shape[1])

    # the few attributes split_clips / describe read from a clip
    @property
    def n_frames(self) -> int:
        return self.n_windows * self.window_frames

    @property
    def duration_s(self) -> float:
        return self.n_frames / B2H_FPS

    @property
    def meta(self) -> dict[str, Any]:
        return {"source": "body2hands", "speaker": self.speaker}

    def windows_6d(self, idx: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
        """Canonical 6D windows ``x (n, T, 36)``, ``y (n, T, 192)`` float32 of window indices ``idx``."""
        return self.side_6d(idx, "x"), self.side_6d(idx, "y")

    def side_6d(self, idx: np.ndarray | slice, side: str) -> np.ndarray:
        """One side of :meth:`windows_6d`: ``"x"`` (arms) or ``"y"`` (hands); from the cache when there is one."""
        cached = self.cache_x if side == "x" else self.cache_y
        if cached is not None:
            return np.asarray(cached[idx])
        return self.convert(idx, side)

    def convert(self, idx: np.ndarray | slice, side: str) -> np.ndarray:
        """:meth:`side_6d` from the release arrays themselves (the reader's mapping, no cache)."""
        where = str(self.folder)
        # the reader's own conversion (and its float32 cast), then the training path's 6D
        if side == "x":
            arms = arms_from_b2h(np.asarray(self.bodies[idx], dtype=np.float64), f"{where}/full_bodies2.npy")
            n, t = arms.shape[:2]
            flat = arms.astype(np.float32).reshape(n * t, *arms.shape[2:])
            return arm_input_mod.arms_to_input(flat, self.arm_input).reshape(n, t, -1)
        if side == "y":
            hands = hands_from_b2h(np.asarray(self.hands[idx], dtype=np.float64), f"{where}/full_hands2.npy")
            n, t = hands.shape[:2]
            return hands_to_6d(hands.astype(np.float32).reshape(n * t, *hands.shape[2:])).reshape(n, t, -1)
        raise ValueError(f"side: expected 'x' or 'y', got {side!r}")


class MmapWindows:
    """Lazy standardised windows ``(N, C, T)`` float32 over several speakers (``x`` or ``y`` side).

    Supports ``len``, ``shape`` and indexing by an integer array or a slice, which is all the
    trainer needs; every access reads only the windows it asks for.
    """

    def __init__(self, parts: Sequence[SpeakerArrays], side: str, mean: np.ndarray, std: np.ndarray) -> None:
        if side not in ("x", "y"):
            raise ValueError(f"side: expected 'x' or 'y', got {side!r}")
        self.parts = list(parts)
        self.side = side
        self.mean = np.asarray(mean, dtype=np.float32)
        self.std = np.asarray(std, dtype=np.float32)
        self.offsets = np.cumsum([0] + [p.n_windows for p in self.parts])
        t = self.parts[0].window_frames if self.parts else 64
        self.shape = (int(self.offsets[-1]), len(self.mean), t)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, idx: np.ndarray | slice | int) -> np.ndarray:
        if isinstance(idx, slice):
            idx = np.arange(len(self))[idx]
        scalar = np.ndim(idx) == 0
        idx = np.atleast_1d(np.asarray(idx, dtype=np.int64))
        if idx.size and (idx.min() < -len(self) or idx.max() >= len(self)):
            raise IndexError(f"window index out of range for {len(self)} windows")
        idx = np.where(idx < 0, idx + len(self), idx)
        out = np.empty((idx.size, self.shape[1], self.shape[2]), dtype=np.float32)
        part = np.searchsorted(self.offsets, idx, side="right") - 1
        for p in np.unique(part):
            sel = np.flatnonzero(part == p)
            local = idx[sel] - self.offsets[p]
            order = np.argsort(local, kind="stable")  # read in file order
            v = self.parts[p].side_6d(local[order], self.side)
            out[sel[order]] = ((v - self.mean) / self.std).transpose(0, 2, 1)
        return out[0] if scalar else out


@dataclass
class Body2HandsMmap:
    """The memory-mapped release: speakers, their split, and the training statistics."""

    speakers: list[SpeakerArrays]
    split: Split
    stats: dict[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def open(
        cls,
        paths: Sequence[str | Path],
        *,
        val_fraction: float = 0.3,
        test_groups: Sequence[str] = (),
        seed: int = 0,
        cache_dir: str | Path | None = None,
        build_cache: bool = True,
        arm_input: str = arm_input_mod.DEFAULT,
    ) -> Body2HandsMmap:
        """Open every Body2Hands folder under ``paths`` and split them as the clip path does.

        ``cache_dir``: keep the canonical 6D windows there (``<speaker>/x.npy``, ``y.npy``, memory-mapped
        too; 58 KB per window, about 8 GB for the whole release), converted once, chunk by
        chunk, with the same reader functions; later batches are plain reads.  Without a cache every
        batch is converted when it is read (about 1 s per 128 windows on one core).  With
        ``build_cache=False`` an existing, matching cache is used but none is written (the other
        ranks of a distributed run, while rank 0 builds it).
        """
        folders: list[Path] = []
        skipped: list[tuple[str, str]] = []
        for raw in paths:
            p = Path(raw)
            if not p.exists():
                raise FileNotFoundError(f"{p}: no such file or folder")
            root = p if p.is_dir() else p.parent
            found, bad = body2hands_takes(root)  # one scan of the takes' headers
            if not found and not bad:  # no Body2Hands layout at all: a folder of clips, or a clip
                raise ClipFormatError(mmap_needs_a_root(p))
            folders += Body2HandsScan(root, found, bad).listed()
            skipped += [(str(f), why) for f, why in bad] if found else []
        speakers = []
        for d in folders:
            speaker = d.parent.name if d.name in ("train", "test", "val") else d.name
            b, h = open_mmap(d / "full_bodies2.npy"), open_mmap(d / "full_hands2.npy")
            problem = pair_problem(b.shape, h.shape)
            if problem is not None:
                raise ClipFormatError(f"{d / problem[0]}: {problem[1]}")
            sa = SpeakerArrays(folder=d, speaker=speaker, bodies=b, hands=h, arm_input=arm_input_mod.check(arm_input))
            if cache_dir is not None:
                _attach_cache(sa, Path(cache_dir) / f"{len(speakers):02d}_{speaker}", build=build_cache)
            speakers.append(sa)
        named = [NamedClip(name=str(s.folder), group=s.speaker, clip=s) for s in speakers]  # type: ignore[arg-type]
        split = split_clips(named, val_fraction=val_fraction, test_groups=list(test_groups), seed=seed)
        from b2h_robot.train.data_sources import body2hands_record

        split.sources = [body2hands_record(", ".join(str(p) for p in paths), split, skipped)]
        corpus = cls(speakers=speakers, split=split)
        corpus.stats = corpus.compute_stats()
        return corpus

    def parts(self, which: str) -> list[SpeakerArrays]:
        return [c.clip for c in getattr(self.split, which)]  # type: ignore[misc]

    def compute_stats(self, min_std: float = 1e-3) -> dict[str, np.ndarray]:
        """Per-channel mean/std of the training windows, one chunked pass (float64 sums)."""
        sums: dict[str, np.ndarray] = {}
        n = 0
        for part in self.parts("train"):
            for s in range(0, part.n_windows, _CHUNK):
                x, y = part.windows_6d(slice(s, min(s + _CHUNK, part.n_windows)))
                for k, v in (("x", x), ("y", y)):
                    f = v.reshape(-1, v.shape[-1]).astype(np.float64)
                    sums[f"s{k}"] = sums.get(f"s{k}", 0.0) + f.sum(0)
                    sums[f"q{k}"] = sums.get(f"q{k}", 0.0) + (f * f).sum(0)
                n += x.shape[0] * x.shape[1]
        if n == 0:
            raise ValueError("the split left no training windows")
        out = {}
        for k in ("x", "y"):
            mean = sums[f"s{k}"] / n
            var = np.maximum(sums[f"q{k}"] / n - mean * mean, 0.0)
            out[f"mean_{k}"] = mean.astype(np.float32)
            out[f"std_{k}"] = np.maximum(np.sqrt(var), min_std).astype(np.float32)
        return out

    def windows(self, which: str) -> tuple[MmapWindows, MmapWindows] | tuple[None, None]:
        parts = self.parts(which)
        if not parts:
            return None, None
        s = self.stats
        return MmapWindows(parts, "x", s["mean_x"], s["std_x"]), MmapWindows(parts, "y", s["mean_y"], s["std_y"])

    def summary(self) -> str:
        def line(which: str) -> str:
            ps = self.parts(which)
            return f"{which} {sum(p.n_windows for p in ps)} windows ({', '.join(p.speaker for p in ps) or '-'})"

        return "body2hands (memory-mapped): " + "; ".join(line(w) for w in ("train", "val", "test"))


def _source_signature(sa: SpeakerArrays) -> dict[str, Any]:
    sig: dict[str, Any] = {"format": CACHE_FORMAT, "folder": str(sa.folder.resolve())}
    for name in ("full_bodies2.npy", "full_hands2.npy"):
        st = (sa.folder / name).stat()
        sig[name] = {"bytes": st.st_size, "mtime_ns": st.st_mtime_ns}
    sig["windows"] = sa.n_windows
    sig["arm_input"] = sa.arm_input
    return sig


def _attach_cache(sa: SpeakerArrays, d: Path, *, build: bool) -> None:
    """Use (building it first if allowed) the canonical-6D cache of one speaker in folder ``d``."""
    import json

    sig = _source_signature(sa)
    manifest = d / "manifest.json"
    ok = manifest.is_file() and json.loads(manifest.read_text()) == sig
    if not ok:
        if not build:
            return
        d.mkdir(parents=True, exist_ok=True)
        manifest.unlink(missing_ok=True)
        n, t = sa.n_windows, sa.window_frames
        c_in = arm_input_mod.input_dim(sa.arm_input)
        xs = np.lib.format.open_memmap(d / "x.npy", mode="w+", dtype=np.float32, shape=(n, t, c_in))
        ys = np.lib.format.open_memmap(d / "y.npy", mode="w+", dtype=np.float32, shape=(n, t, 192))
        for s in range(0, n, _CHUNK):
            chunk = slice(s, min(s + _CHUNK, n))
            xs[chunk] = sa.convert(chunk, "x")
            ys[chunk] = sa.convert(chunk, "y")
        xs.flush()
        ys.flush()
        del xs, ys
        manifest.write_text(json.dumps(sig))  # written last: a half-built cache is never used
    sa.cache_x = open_mmap(d / "x.npy")
    sa.cache_y = open_mmap(d / "y.npy")


# ------------------------------------------------------------------ datasets in their official layouts

TAKE_CACHE_FORMAT = "b2h-mmap-take-cache-v1"


@dataclass
class TakeWindows:
    """One dataset take's canonical 6D windows, converted once into ``x.npy`` / ``y.npy`` and memory-mapped.

    Has the interface of :class:`SpeakerArrays` that :class:`MmapWindows` and the statistics use.
    """

    folder: Path
    speaker: str
    x: np.ndarray  # (N, T, in_dim) float32 memmap: the network input of ``arm_input``
    y: np.ndarray  # (N, T, 192)
    fps: float
    take_frames: int
    dataset: str
    arm_input: str = arm_input_mod.DEFAULT

    @property
    def n_windows(self) -> int:
        return int(self.x.shape[0])

    @property
    def window_frames(self) -> int:
        return int(self.x.shape[1])

    @property
    def n_frames(self) -> int:
        return self.take_frames

    @property
    def duration_s(self) -> float:
        return self.take_frames / self.fps

    @property
    def meta(self) -> dict[str, Any]:
        return {"source": self.dataset, "speaker": self.speaker}

    def windows_6d(self, idx: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray]:
        return self.side_6d(idx, "x"), self.side_6d(idx, "y")

    def side_6d(self, idx: np.ndarray | slice, side: str) -> np.ndarray:
        if side not in ("x", "y"):
            raise ValueError(f"side: expected 'x' or 'y', got {side!r}")
        return np.asarray((self.x if side == "x" else self.y)[idx])


def _take_cache(
    ds: Any, take: Any, d: Path, *, fps: float, window: int, hop: int, build: bool, arm_input: str
) -> dict[str, Any]:
    """The cache outcome of one take (``{"status": "ok", ...}`` or ``{"status": "skipped", "reason": ...}``),
    converting it first when the cache in ``d`` is missing or stale and ``build`` is set."""
    import json

    from b2h_robot.evaluate.dataset import NamedClip, make_windows
    from b2h_robot.train.data_sources import load_take

    st = take.path.stat()
    sig = {"format": TAKE_CACHE_FORMAT, "file": str(take.path.resolve()), "bytes": st.st_size,
           "mtime_ns": st.st_mtime_ns, "fps": fps, "window": window, "hop": hop, "arm_input": arm_input}
    manifest = d / "manifest.json"
    if manifest.is_file():
        saved = json.loads(manifest.read_text())
        if saved.get("source") == sig:
            return saved["outcome"]
    if not build:
        return {"status": "missing"}
    d.mkdir(parents=True, exist_ok=True)
    manifest.unlink(missing_ok=True)
    res = load_take(ds, take, fps, window)
    if res.clip is None:
        outcome: dict[str, Any] = {"status": "skipped", "reason": res.reason}
    else:
        x, y, _ = make_windows([NamedClip(name=str(take.path), group=take.speaker, clip=res.clip)], window, hop,
                               arm_input)
        np.save(d / "x.npy", x.astype(np.float32))
        np.save(d / "y.npy", y.astype(np.float32))
        outcome = {"status": "ok", "frames": int(res.clip.n_frames), "windows": int(x.shape[0]),
                   "resampled_from_fps": res.resampled_from_fps}
    manifest.write_text(json.dumps({"source": sig, "outcome": outcome}))  # written last
    return outcome


@dataclass
class DatasetMmap(Body2HandsMmap):
    """Datasets in their official layouts (:mod:`b2h_robot.formats.datasets`), memory-mapped.

    Every take is read, checked and resampled once (:func:`b2h_robot.train.data_sources.load_take`),
    cut into the training windows and kept as canonical 6D in ``cache_dir``; training then reads
    only the batches it uses, so the dataset may be larger than RAM.  Split and skip rules are
    those of the in-memory path (:func:`~b2h_robot.train.data_sources.split_takes`).
    """

    fps: float = B2H_FPS

    @classmethod
    def open_datasets(
        cls,
        datasets: Sequence[Any],
        *,
        cache_dir: str | Path,
        fps: float = B2H_FPS,
        window: int = 64,
        hop: int = 32,
        test_speakers: Sequence[str] = (),
        val_speakers: Sequence[str] | None = None,
        val_fraction: float = 0.3,
        seed: int = 0,
        build_cache: bool = True,
        arm_input: str = arm_input_mod.DEFAULT,
    ) -> DatasetMmap:
        import hashlib
        import re

        from b2h_robot.train.data_sources import dataset_record, note_result, split_takes

        named: dict[str, list[NamedClip]] = {"train": [], "val": [], "test": []}
        records = []
        for ds in datasets:
            spk = set(ds.speakers())
            vs = None if val_speakers is None else [s for s in val_speakers if s in spk]
            parts, how = split_takes(ds, test_speakers=[s for s in test_speakers if s in spk], val_speakers=vs,
                                     val_fraction=val_fraction, seed=seed)
            rec = dataset_record(ds, parts, how)
            for part, takes in parts.items():
                kept = set()
                for take in takes:
                    tag = hashlib.sha1(take.name.encode()).hexdigest()[:8]  # names stay unique after cleaning
                    d = Path(cache_dir) / ds.info.key / f"{re.sub(r'[^A-Za-z0-9_.-]+', '_', take.name)}_{tag}"
                    out = _take_cache(ds, take, d, fps=fps, window=window, hop=hop, build=build_cache,
                                      arm_input=arm_input_mod.check(arm_input))
                    if out["status"] == "missing":
                        raise ClipFormatError(f"{d}: no cache for {take.path} (it is built by rank 0 first)")
                    skip = out["reason"] if out["status"] == "skipped" else None
                    note_result(rec, part, take, skip, out.get("resampled_from_fps"), fps, ds.info.nominal_fps)
                    if skip is not None:
                        continue
                    if out["windows"] == 0:
                        continue
                    tw = TakeWindows(folder=d, speaker=take.speaker, x=open_mmap(d / "x.npy"), y=open_mmap(d / "y.npy"),
                                     fps=fps, take_frames=out["frames"], dataset=ds.info.key, arm_input=arm_input)
                    named[part].append(NamedClip(name=str(take.path), group=take.speaker, clip=tw))  # type: ignore[arg-type]
                    kept.add(take.speaker)
                rec["parts"][part]["speakers"] = sorted(kept)
            records.append(rec)
        if not named["train"]:
            raise ValueError(f"{[str(d.root) for d in datasets]}: no usable training takes")
        split = Split(train=named["train"], val=named["val"], test=named["test"], sources=records)
        parts_all = [c.clip for p in ("train", "val", "test") for c in named[p]]
        corpus = cls(speakers=parts_all, split=split, fps=fps)  # type: ignore[arg-type]
        corpus.stats = corpus.compute_stats()
        return corpus

    def summary(self) -> str:
        def line(which: str) -> str:
            ps = self.parts(which)
            return f"{which} {sum(p.n_windows for p in ps)} windows from {len(ps)} takes"

        keys = ", ".join(r["dataset"] for r in self.split.sources)
        return f"{keys} (memory-mapped): " + "; ".join(line(w) for w in ("train", "val", "test"))


def mmap_trainer_class(base: type) -> type:
    """``base`` (:class:`~b2h_robot.train.trainer.Trainer` or a subclass) reading a :class:`Body2HandsMmap`.

    The returned class takes ``corpus=`` as an extra keyword argument; only the data preparation
    differs, the steps and loop are ``base``'s.
    """

    class MmapTrainer(base):  # type: ignore[valid-type, misc]
        def __init__(self, cfg, split, out_dir, *, corpus: Body2HandsMmap, **kw: Any) -> None:
            self._corpus = corpus
            super().__init__(cfg, split, out_dir, **kw)
            self.data_description["loading"] = "memory-mapped Body2Hands .npy (b2h_robot.train.mmap_data)"

        def _prepare_data(self, split: Split) -> None:
            c = self._corpus
            fps = getattr(c, "fps", B2H_FPS)
            if self.cfg.window != c.speakers[0].window_frames or abs(self.cfg.fps - fps) > 1e-6:
                raise ValueError(
                    f"--mmap reads the cached windows as they are ({c.speakers[0].window_frames} frames at "
                    f"{fps:g} fps); got window={self.cfg.window}, fps={self.cfg.fps}"
                )
            if c.speakers[0].arm_input != self.cfg.arm_input:
                raise ValueError(
                    f"the memory-mapped corpus converts arms to {c.speakers[0].arm_input!r} but the training "
                    f"config asks for {self.cfg.arm_input!r}"
                )
            if self.cfg.mirror or self.cfg.tempo:
                raise ValueError("--mmap reads the cached windows as they are: --mirror and --tempo need the "
                                 "in-memory loader (leave out --mmap)")
            self.stats = dict(c.stats)
            self.train_x, self.train_y = c.windows("train")
            self.val_x, self.val_y = c.windows("val")

    MmapTrainer.__name__ = MmapTrainer.__qualname__ = f"Mmap{base.__name__}"
    return MmapTrainer
