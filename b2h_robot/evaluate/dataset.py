"""Motion data for training and evaluation (numpy only): clips from paths, speakers, splits, windows.

Paths may be clip files (``.npz``), other motion files the format readers know (BVH, SMPL-X ``.npz``
... through :func:`b2h_robot.formats.reader.read_motion` when it is installed), folders of them
(searched recursively), or a Body2Hands ``video_data/<speaker>/train/`` folder (read by
:mod:`b2h_robot.formats.body2hands`).  Every clip gets a *group* (its speaker when the clip's meta
names one, else the clip itself): splits are made by group, so windows of one clip never fall on
both sides.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from b2h_robot.common.paths import drop_repeated_paths, note_repeated_paths
from b2h_robot.formats.body2hands import body2hands_dirs
from b2h_robot.formats.clip import Clip, ClipFormatError, load_clip
from b2h_robot.skeleton import arm_input
from b2h_robot.skeleton.joints import N_ARM, N_HAND
from b2h_robot.skeleton.rotations import aa_slerp, aa_to_6d, sixd_to_aa

WINDOW_FRAMES = 64
HOP_FRAMES = 32
IN_DIM = N_ARM * 6
OUT_DIM = 2 * N_HAND * 6

_MOTION_SUFFIXES = (".npz", ".bvh", ".npy")


@dataclass
class NamedClip:
    name: str  # a readable id, unique within one collection (usually the path)
    group: str  # speaker (or the clip itself when no speaker is known)
    clip: Clip


def _read_file(path: Path) -> list[Clip]:
    try:
        from b2h_robot.formats.reader import read_motion
    except ImportError:
        read_motion = None
    if read_motion is not None:
        got = read_motion(path)
        return list(got) if isinstance(got, list | tuple) else [got]
    if path.suffix == ".npz":
        return [load_clip(path)]
    raise ClipFormatError(f"{path}: no reader for {path.suffix!r} files (only clip .npz files without formats.reader)")


def _read_body2hands(dirs: list[Path]) -> list[NamedClip]:
    """One clip per folder (its windows one after another, ``extra['window']`` = window index), group = speaker."""
    try:
        from b2h_robot.formats.reader import read_motion
    except ImportError as e:
        raise ClipFormatError(f"{dirs[0]}: a Body2Hands folder, but formats.reader is unavailable ({e})") from None
    out = []
    for d in dirs:
        speaker = d.parent.name if d.name in ("train", "test", "val") else d.name
        clip = read_motion(d)
        clip.meta.setdefault("speaker", speaker)
        out.append(NamedClip(name=str(d), group=speaker, clip=clip))
    return out


def _group_of(clip: Clip, name: str) -> str:
    for key in ("speaker", "style", "group"):
        v = clip.meta.get(key)
        if v not in (None, ""):
            return str(v)
    return name


def collect_clips(paths: Iterable[str | Path], *, require_hands: bool = True,
                  what: str = "the list of paths") -> list[NamedClip]:  # fmt: skip
    """Read every clip under ``paths`` (files or folders); errors name the file.

    A file (or Body2Hands folder) reached twice, through a path given twice, overlapping paths (a folder and a
    file or folder in it) or links to one file, is read once (:func:`~b2h_robot.common.paths.drop_repeated_paths`),
    and one note line on stderr names ``what`` (the option, ``--data``) and the ones dropped: the same clip twice
    could otherwise fall on both sides of a split."""
    paths = list(paths)
    given, dropped = drop_repeated_paths([Path(p) for p in paths])
    units: list[Path] = []  # the files and Body2Hands take folders under the paths, each read as one
    takes: set[Path] = set()
    for p in given:
        if not p.exists():
            raise FileNotFoundError(f"{p}: no such file or folder")
        if p.is_dir():
            b2h = body2hands_dirs(p)
            if b2h:
                units += b2h
                takes.update(b2h)
                continue
            files = sorted(f for f in p.rglob("*") if f.is_file() and f.suffix.lower() in _MOTION_SUFFIXES)
            if not files:
                raise ClipFormatError(f"{p}: folder holds no motion files ({', '.join(_MOTION_SUFFIXES)})")
        else:
            files = [p]
        units += [f for f in files if not f.name.endswith(".tmp.npz")]
    units, reached_twice = drop_repeated_paths(units)  # a file under two given folders through a link
    note_repeated_paths(dropped + reached_twice, what)
    out: list[NamedClip] = []
    for u in units:
        if u in takes:
            out += _read_body2hands([u])
            continue
        clips = _read_file(u)
        for i, c in enumerate(clips):
            name = str(u) if len(clips) == 1 else f"{u}#{i}"
            if require_hands and c.hands is None:
                raise ClipFormatError(f"{name}: clip has no 'hands' (needed for training and evaluation)")
            out.append(NamedClip(name=name, group=_group_of(c, name), clip=c))
    if not out:
        raise ClipFormatError(f"no clips found under {[str(p) for p in paths]}")
    return out


def resample_clip(clip: Clip, fps: float) -> Clip:
    """The clip at ``fps`` (slerp between neighbouring frames); returned unchanged when already there."""
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"cannot resample {clip.n_frames} frames at {clip.fps:g} fps to {fps!r} fps: expected a "
                         "positive, finite frame rate")
    if abs(clip.fps - fps) < 1e-6:
        return clip
    n = max(int(round(clip.duration_s * fps)), 1)
    src = np.clip(np.arange(n) * clip.fps / fps, 0, clip.n_frames - 1)
    i0 = np.floor(src).astype(int)
    i1 = np.minimum(i0 + 1, clip.n_frames - 1)
    a = (src - i0).astype(np.float64)

    def interp(x: np.ndarray) -> np.ndarray:
        t = a.reshape((-1,) + (1,) * (x.ndim - 2))
        return aa_slerp(x[i0], x[i1], t).astype(np.float32)

    hands = None if clip.hands is None else interp(clip.hands)
    return Clip(fps=fps, arms=interp(clip.arms), hands=hands, meta=dict(clip.meta, resampled_from_fps=clip.fps))


def arms_to_6d(arms_aa: np.ndarray) -> np.ndarray:
    """``(T, 6, 3)`` axis-angle -> ``(T, 36)`` float32 6D."""
    return aa_to_6d(arms_aa).reshape(arms_aa.shape[0], IN_DIM).astype(np.float32)


def hands_to_6d(hands_aa: np.ndarray) -> np.ndarray:
    """``(T, 2, 16, 3)`` axis-angle -> ``(T, 192)`` float32 6D (hand-major)."""
    return aa_to_6d(hands_aa).reshape(hands_aa.shape[0], OUT_DIM).astype(np.float32)


def hands_from_6d(y: np.ndarray) -> np.ndarray:
    """``(T, 192)`` 6D -> ``(T, 2, 16, 3)`` axis-angle."""
    return sixd_to_aa(np.asarray(y).reshape(-1, 2, N_HAND, 6)).astype(np.float32)


def window_starts(n_frames: int, window: int = WINDOW_FRAMES, hop: int = HOP_FRAMES) -> list[int]:
    """Start frames of the windows cut from a clip of ``n_frames`` (none if shorter than a window)."""
    if n_frames < window:
        return []
    return list(range(0, n_frames - window + 1, hop))


def make_windows(
    clips: Sequence[NamedClip],
    window: int = WINDOW_FRAMES,
    hop: int = HOP_FRAMES,
    representation: str = arm_input.DEFAULT,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Windows ``X (N, window, C)`` (the network input of ``representation``, :mod:`b2h_robot.skeleton.arm_input`),
    ``Y (N, window, 192)`` and each window's clip index ``(N,)``."""
    xs, ys, idx = [], [], []
    for ci, nc in enumerate(clips):
        c = nc.clip
        if c.hands is None:
            raise ClipFormatError(f"{nc.name}: clip has no 'hands'")
        if "window" in c.extra:  # pre-cut windows (Body2Hands): never cut across their boundaries
            w_idx = np.asarray(c.extra["window"])
            bounds = np.flatnonzero(np.diff(w_idx)) + 1
            seg_starts = np.concatenate([[0], bounds])
            seg_ends = np.concatenate([bounds, [len(w_idx)]])
            starts = [
                int(a + s) for a, b in zip(seg_starts, seg_ends, strict=True) for s in window_starts(b - a, window, hop)
            ]
        else:
            starts = window_starts(c.n_frames, window, hop)
        if not starts:
            continue
        x, y = arm_input.arms_to_input(c.arms, representation), hands_to_6d(c.hands)
        for s in starts:
            xs.append(x[s : s + window])
            ys.append(y[s : s + window])
            idx.append(ci)
    if not xs:
        raise ClipFormatError(f"no clip is at least {window} frames long; nothing to cut into windows")
    return np.stack(xs), np.stack(ys), np.asarray(idx)


@dataclass
class Split:
    train: list[NamedClip]
    val: list[NamedClip]
    test: list[NamedClip]
    #: where the data came from: one record per dataset (name, licence, split), see train/data_sources.py
    sources: list[dict] = field(default_factory=list)

    def groups(self, part: str) -> list[str]:
        return sorted({c.group for c in getattr(self, part)})


def split_clips(
    clips: Sequence[NamedClip],
    *,
    val_fraction: float = 0.3,
    test_groups: Sequence[str] = (),
    val_groups: Sequence[str] = (),
    seed: int = 0,
) -> Split:
    """Split by group: ``test_groups`` held out entirely; the rest split train/val.

    With ``val_groups`` (held-out validation speakers), validation is exactly those speakers' clips
    and training the rest, so that checkpoint selection tracks how the model does on people it has
    never seen.  Without, whole clips of every remaining speaker are shuffled into train/val (70/30
    of the frames by default), so each speaker style is seen in training while no window of a
    validation clip is ever trained on.  A clip never falls on both sides.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"--val-fraction {val_fraction}: expected a share from 0 to below 1")
    known = {c.group for c in clips}
    for what, groups in (("--test-speakers", test_groups), ("--val-speakers", val_groups)):
        missing = sorted(set(groups) - known)
        if missing:
            raise ValueError(f"{what} {missing} not found; the data has the speakers {sorted(known)}")
    both = sorted(set(test_groups) & set(val_groups))
    if both:
        raise ValueError(f"--test-speakers and --val-speakers both name {both}; a speaker is held out for testing or "
                         "for validation, not both")
    test = [c for c in clips if c.group in set(test_groups)]
    if val_groups:
        val = [c for c in clips if c.group in set(val_groups)]
        train = [c for c in clips if c.group not in set(test_groups) | set(val_groups)]
        if not train:
            raise ValueError(f"no speaker is left to train on: --test-speakers and --val-speakers name every speaker "
                             f"in the data ({sorted(known)}); leave at least one out of both")
        return Split(train=train, val=val, test=test)
    rest = [c for c in clips if c.group not in set(test_groups)]
    if not rest:
        raise ValueError(f"no speaker is left to train on: --test-speakers names every speaker in the data "
                         f"({sorted(known)}); leave at least one out")
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(rest))
    total = sum(rest[i].clip.n_frames for i in order)
    train, val, acc = [], [], 0
    for i in order:
        c = rest[i]
        if val_fraction > 0 and acc < val_fraction * total and len(rest) > 1:
            val.append(c)
            acc += c.clip.n_frames
        else:
            train.append(c)
    if not train:
        raise ValueError(f"the split left no training clips: --val-fraction {val_fraction:g} of {len(rest)} clips took "
                         "them all; give more data or a smaller --val-fraction")
    return Split(train=train, val=val, test=test)


def standardisation(x: np.ndarray, y: np.ndarray, min_std: float = 1e-3) -> dict[str, np.ndarray]:
    """Per-channel mean and std of training windows (``(N, T, C)``); std floored at ``min_std``."""
    fx, fy = x.reshape(-1, x.shape[-1]), y.reshape(-1, y.shape[-1])
    return {
        "mean_x": fx.mean(0).astype(np.float32),
        "std_x": np.maximum(fx.std(0), min_std).astype(np.float32),
        "mean_y": fy.mean(0).astype(np.float32),
        "std_y": np.maximum(fy.std(0), min_std).astype(np.float32),
    }


def describe(clips: Sequence[NamedClip]) -> dict:
    """A short JSON-able description of a collection (for model metadata and reports)."""
    frames = sum(c.clip.n_frames for c in clips)
    secs = sum(c.clip.duration_s for c in clips)
    sources = sorted({str(c.clip.meta.get("source", "unknown")) for c in clips})
    return {
        "clips": len(clips),
        "frames": int(frames),
        "hours": round(secs / 3600.0, 3),
        "groups": sorted({c.group for c in clips}),
        "sources": sources,
    }
