"""Training and evaluation data from public datasets in their official layouts (numpy only).

``b2h-robot train/eval/convert --data ROOT``: when ROOT holds a dataset layout that
:func:`b2h_robot.formats.datasets.detect_dataset` recognises, the takes are split here (the
dataset's official split where it has one, held-out speakers otherwise, a session never in two
parts), read one at a time, checked (finite, finger motion, at least one window long), resampled to
the training frame rate, and the bad ones reported and skipped with the file and the reason.  The
result is the same :class:`~b2h_robot.evaluate.dataset.Split` the clip path gives, with
``split.sources`` holding one record per dataset: its name, licence, the split actually used (every
take of every part), the skipped and resampled takes.  The trainer stores that record in the
checkpoint and the exported model's ``b2h.training_data``; :func:`write_split_file` writes it to the
run folder as ``split.json``.

Body2Hands keeps its own split (as before: :func:`~b2h_robot.evaluate.dataset.split_clips`); only
its record is added.  Data larger than RAM goes through ``--mmap``
(:meth:`b2h_robot.train.mmap_data.DatasetMmap.open`), which uses the same split and checks.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.evaluate.dataset import WINDOW_FRAMES, NamedClip, Split, resample_clip
from b2h_robot.formats.clip import Clip
from b2h_robot.formats.datasets import PARTS, Dataset, Take, check_finger_motion, detect_dataset

SPLIT_FILE = "split.json"


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def split_takes(
    ds: Dataset,
    *,
    test_speakers: Sequence[str] = (),
    val_speakers: Sequence[str] | None = None,
    val_fraction: float = 0.3,
    seed: int = 0,
) -> tuple[dict[str, list[Take]], str]:
    """Assign every take to ``train`` / ``val`` / ``test``; returns the parts and how they were made.

    With an official split the takes keep their part; ``test_speakers`` are then taken out of
    every part into ``test`` and the training takes of ``val_speakers`` move to ``val``.  Without
    one, ``test_speakers`` go to ``test``, ``val_speakers`` (or, when not given, ``val_fraction`` of
    the other speakers, drawn with ``seed``) to ``val``; a dataset with one speaker holds out whole
    sessions instead.  All takes of a session share a part.
    """
    known = set(ds.speakers())
    for what, names in (("test speakers", test_speakers), ("val speakers", val_speakers or ())):
        missing = sorted(set(names) - known)
        if missing:
            raise ValueError(f"{what} {missing} are not in {ds.root} ({ds.info.key}); its speakers: {sorted(known)}")
    test_set = set(test_speakers)
    by_session: dict[str, list[Take]] = {}
    for t in ds.takes:
        by_session.setdefault(t.session, []).append(t)

    def assign(part_of: Callable[[list[Take]], str]) -> dict[str, list[Take]]:
        """Whole sessions into parts (a session's takes move together: never two parts)."""
        parts: dict[str, list[Take]] = {p: [] for p in PARTS}
        for _, takes in sorted(by_session.items()):
            part = part_of(takes)
            parts[part] += takes
        order = {id(t): i for i, t in enumerate(ds.takes)}
        return {p: sorted(ts, key=lambda t: order[id(t)]) for p, ts in parts.items()}

    def speakers_of(takes: list[Take]) -> set[str]:
        return {t.speaker for t in takes}

    if ds.has_official_split:
        val_set = set(val_speakers or ())

        def official(takes: list[Take]) -> str:
            part = takes[0].part or "train"
            if speakers_of(takes) & test_set:
                return "test"
            if part == "train" and speakers_of(takes) & val_set:
                return "val"
            return part

        how = ds.split_source + (f"; sessions of {sorted(test_set)} held out into test" if test_set else "")
        how += f"; the training sessions of {sorted(val_set)} moved to val" if val_set else ""
        return assign(official), how
    rest = sorted(known - test_set)
    rng = np.random.default_rng(seed)
    if val_speakers:
        val_set = set(val_speakers)
        how = f"held-out speakers: val {sorted(val_set)} (given)"
    elif len(rest) >= 2 and val_fraction > 0:
        n = min(len(rest) - 1, max(1, int(round(val_fraction * len(rest)))))
        val_set = {rest[i] for i in rng.permutation(len(rest))[:n]}
        how = f"held-out speakers: val {sorted(val_set)} ({n} of {len(rest)}, seed {seed})"
    else:
        val_set = set()
        how = "no validation speakers"
    sessions_val: set[str] = set()
    if not val_set and val_fraction > 0:
        sessions = sorted(s for s, ts in by_session.items() if not speakers_of(ts) & test_set)
        if len(sessions) >= 2:
            n = min(len(sessions) - 1, max(1, int(round(val_fraction * len(sessions)))))
            sessions_val = {sessions[i] for i in rng.permutation(len(sessions))[:n]}
            how = f"held-out sessions: {n} of {len(sessions)} in val (seed {seed}; one speaker)"

    def held_out(takes: list[Take]) -> str:
        if speakers_of(takes) & test_set:
            return "test"
        if speakers_of(takes) & val_set or takes[0].session in sessions_val:
            return "val"
        return "train"

    if test_set:
        how += f"; test {sorted(test_set)}"
    return assign(held_out), f"{ds.split_source}; {how}"


@dataclass
class TakeResult:
    take: Take
    clip: Clip | None  # None when skipped
    reason: str | None = None  # why it was skipped
    resampled_from_fps: float | None = None


def load_take(ds: Dataset, take: Take, fps: float | None, window: int = WINDOW_FRAMES) -> TakeResult:
    """Read, check and resample one take (``fps=None``: keep its rate); a bad take comes back with
    ``clip=None`` and the reason."""
    try:
        clip = ds.read(take)
        check_finger_motion(clip, str(take.path))
        src_fps = float(clip.fps)
        if fps is not None:
            clip = resample_clip(clip, fps)
    except (ValueError, OSError) as e:
        reason = str(e)
        if str(take.path) not in reason:
            reason = f"{take.path}: {reason}"
        return TakeResult(take, None, reason)
    if clip.n_frames < window:
        return TakeResult(take, None, f"{take.path}: {clip.n_frames} frames at {clip.fps:g} fps, shorter than "
                                      f"one {window}-frame window")
    off = src_fps if ds.info.nominal_fps is not None and abs(src_fps - ds.info.nominal_fps) > 1e-3 else None
    return TakeResult(take, clip, None, off)


def dataset_record(ds: Dataset, parts: dict[str, list[Take]], how: str) -> dict[str, Any]:
    """The JSON record of a dataset and its split (before reading: skipped/resampled get filled in)."""
    rec: dict[str, Any] = dict(ds.info.to_dict())
    rec["root"] = str(ds.root)
    rec["split"] = how
    rec["parts"] = {p: {"speakers": sorted({t.speaker for t in ts}), "takes": [t.name for t in ts]}
                    for p, ts in parts.items()}
    rec["skipped"] = [{"file": f, "reason": r} for f, r in ds.skipped]
    rec["resampled"] = []
    rec["notes"] = list(ds.notes)
    return rec


def note_result(rec: dict[str, Any], part: str, take: Take, reason: str | None, resampled_from_fps: float | None,
                fps: float | None, nominal: float | None) -> None:
    """Update ``rec`` with one take's outcome (and print skips and off-rate takes); ``fps``: the rate the takes are
    resampled to (None: each take keeps its own rate, ``convert`` without ``--fps``)."""
    if reason is not None:
        rec["skipped"].append({"file": str(take.path), "reason": reason})
        rec["parts"][part]["takes"].remove(take.name)
        _log(f"skipped {reason}")
    elif resampled_from_fps is not None:
        to_fps = resampled_from_fps if fps is None else fps
        rec["resampled"].append({"file": str(take.path), "from_fps": resampled_from_fps, "to_fps": to_fps})
        done = f"resampled to {to_fps:g} fps" if abs(resampled_from_fps - to_fps) > 1e-6 else "used as it is"
        _log(f"note: {take.path}: {resampled_from_fps:g} fps, not the dataset's documented {nominal:g} fps; {done}")


def read_dataset_split(
    ds: Dataset,
    *,
    fps: float,
    test_speakers: Sequence[str] = (),
    val_speakers: Sequence[str] | None = None,
    val_fraction: float = 0.3,
    seed: int = 0,
    parts_wanted: Sequence[str] = PARTS,
    window: int = WINDOW_FRAMES,
    progress: Callable[[int, int], None] | None = None,
) -> Split:
    """The dataset split and read into memory: :class:`Split` with ``sources = [record]``."""
    parts, how = split_takes(ds, test_speakers=test_speakers, val_speakers=val_speakers,
                             val_fraction=val_fraction, seed=seed)
    rec = dataset_record(ds, parts, how)
    for f, r in ds.skipped:
        _log(f"skipped {f}: {r}")
    for n in ds.notes:
        _log(f"note: {n}")
    out: dict[str, list[NamedClip]] = {p: [] for p in PARTS}
    total = sum(len(parts[p]) for p in parts_wanted)
    done = 0
    for p in parts_wanted:
        kept_speakers = set()
        for t in parts[p]:
            res = load_take(ds, t, fps, window)
            note_result(rec, p, t, res.reason, res.resampled_from_fps, fps, ds.info.nominal_fps)
            if res.clip is not None:
                out[p].append(NamedClip(name=str(t.path), group=t.speaker, clip=res.clip))
                kept_speakers.add(t.speaker)
            done += 1
            if progress is not None:
                progress(done, total)
        rec["parts"][p]["speakers"] = sorted(kept_speakers)
    n_skip = len(rec["skipped"])
    if "train" in parts_wanted and not out["train"]:
        first = rec["skipped"][0]["reason"] if rec["skipped"] else "no takes in the train part"
        raise ValueError(f"{ds.root}: no usable training takes ({n_skip} skipped; first: {first})")
    return Split(train=out["train"], val=out["val"], test=out["test"], sources=[rec])


def body2hands_record(root: str | Path, split: Split, skipped: Sequence[tuple[str, str]] = ()) -> dict[str, Any]:
    """The record of a Body2Hands release split the way it always was (by ``split_clips``); ``skipped``: the
    takes left out as ``(file, reason)``."""
    from b2h_robot.formats.datasets.body2hands import INFO

    rec: dict[str, Any] = dict(INFO.to_dict())
    rec["root"] = str(root)
    rec["split"] = "Body2Hands speaker folders split by split_clips (val_fraction of the folders; --test-speakers)"
    rec["parts"] = {p: {"speakers": split.groups(p), "takes": [c.name for c in getattr(split, p)]} for p in PARTS}
    rec["skipped"] = [{"file": str(f), "reason": why} for f, why in skipped]
    rec["resampled"], rec["notes"] = [], []
    return rec


def detect_datasets(paths: Sequence[str | Path]) -> list[Dataset] | None:
    """The datasets at ``paths`` when every path is a dataset root; None when none is; an error when mixed."""
    found = [detect_dataset(p) for p in paths]
    if all(d is None for d in found):
        return None
    if any(d is None for d in found):
        odd = [str(p) for p, d in zip(paths, found, strict=True) if d is None]
        raise ValueError(f"--data mixes dataset folders with other paths ({odd}); give dataset roots or clips, "
                         "not both")
    return [d for d in found if d is not None]


def merge_splits(splits: Sequence[Split]) -> Split:
    out = Split(train=[], val=[], test=[], sources=[])
    for s in splits:
        out.train += s.train
        out.val += s.val
        out.test += s.test
        out.sources += s.sources
    return out


def split_from_datasets(
    datasets: Sequence[Dataset],
    *,
    fps: float,
    test_speakers: Sequence[str] = (),
    val_speakers: Sequence[str] | None = None,
    val_fraction: float = 0.3,
    seed: int = 0,
    parts_wanted: Sequence[str] = PARTS,
) -> Split:
    """Read and split every dataset (speakers named in ``test_speakers`` may belong to any of them)."""
    from b2h_robot.evaluate.dataset import collect_clips, split_clips

    splits = []
    b2h = [ds for ds in datasets if ds.info.key == "body2hands"]
    if b2h:  # all Body2Hands folders together, split as they always were
        clips = collect_clips([ds.root for ds in b2h])
        for c in clips:
            c.clip = resample_clip(c.clip, fps)
        groups = {c.group for c in clips}
        s = split_clips(clips, val_fraction=val_fraction, test_groups=[t for t in test_speakers if t in groups],
                        seed=seed)
        s.sources = [body2hands_record(", ".join(str(ds.root) for ds in b2h), s,
                                       [x for ds in b2h for x in ds.skipped])]
        splits.append(s)
    for ds in datasets:
        if ds.info.key == "body2hands":
            continue
        mine = [s for s in test_speakers if s in set(ds.speakers())]
        vmine = None if val_speakers is None else [s for s in val_speakers if s in set(ds.speakers())]
        splits.append(read_dataset_split(ds, fps=fps, test_speakers=mine, val_speakers=vmine,
                                         val_fraction=val_fraction, seed=seed, parts_wanted=parts_wanted))
    known = {sp for ds in datasets for sp in ds.speakers()}
    missing = sorted(set(test_speakers) - known)
    if missing:
        raise ValueError(f"--test-speakers {missing} are in none of the datasets; their speakers: {sorted(known)}")
    return merge_splits(splits)


def write_split_file(out_dir: str | Path, sources: Sequence[dict[str, Any]]) -> Path | None:
    """``OUT/split.json``: the datasets, their licences and the split actually used (None without datasets)."""
    if not sources:
        return None
    path = Path(out_dir) / SPLIT_FILE
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"datasets": list(sources)}, indent=1, sort_keys=True) + "\n")
    return path


def summary_line(split: Split) -> str:
    parts = []
    for rec in split.sources:
        counts = ", ".join(f"{p} {len(rec['parts'][p]['takes'])}" for p in PARTS)
        parts.append(f"{rec['dataset']} ({counts} takes; {len(rec['skipped'])} skipped; split: {rec['split']})")
    return "; ".join(parts)


def dataset_split_from_args(args: Any, parts_wanted: Sequence[str] = PARTS) -> Split | None:
    """The split of ``args.data`` when it names dataset roots (None otherwise), printed in one line.

    Reads ``data``, ``fps``, ``test_speakers``, ``val_fraction``, ``seed`` and, when present,
    ``val_speakers`` from an argparse namespace.
    """
    datasets = detect_datasets(args.data)
    if datasets is None:
        return None
    split = split_from_datasets(
        datasets,
        fps=args.fps,
        test_speakers=getattr(args, "test_speakers", None) or (),
        val_speakers=getattr(args, "val_speakers", None) or None,
        val_fraction=getattr(args, "val_fraction", 0.3),
        seed=getattr(args, "seed", 0),
        parts_wanted=parts_wanted,
    )
    _log(f"data: {summary_line(split)}")
    return split


def convert_dataset(ds: Dataset, out_dir: str | Path, *, fps: float | None = None, quiet: bool = False,
                    seed: int = 0, val_fraction: float = 0.3) -> dict[str, Any]:
    """Every take of ``ds`` as a clip file ``OUT/<part>/<speaker>/<take>.npz`` plus ``OUT/split.json``.

    The parts are those training would use (official split, or held-out speakers drawn with ``seed``);
    each clip's meta names its dataset, licence, speaker, session and part.  Returns the record.
    """
    import re

    from b2h_robot.formats.clip import save_clip
    from b2h_robot.progress import progress

    parts, how = split_takes(ds, val_fraction=val_fraction, seed=seed)
    rec = dataset_record(ds, parts, how)
    for f, r in ds.skipped:
        _log(f"skipped {f}: {r}")
    for n in ds.notes:
        _log(f"note: {n}")
    out = Path(out_dir)
    items = [(p, t) for p in PARTS for t in parts[p]]
    written = 0
    for p, t in progress(items, total=len(items), desc=f"convert {ds.info.key}", disable=quiet or len(items) < 2):
        res = load_take(ds, t, fps)
        note_result(rec, p, t, res.reason, res.resampled_from_fps, fps, ds.info.nominal_fps)
        if res.clip is None:
            continue
        res.clip.meta["split_part"] = p
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", t.name)
        save_clip(res.clip, out / p / re.sub(r"[^A-Za-z0-9_.-]+", "_", t.speaker) / f"{safe}.npz")
        written += 1
    rec["converted"] = written
    write_split_file(out, [rec])
    return rec
