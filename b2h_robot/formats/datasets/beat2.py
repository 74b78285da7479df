"""BEAT2 (BEATX): SMPL-X ``.npz`` per take, speaker in the file name, the official split in a CSV.

Layout of the Hugging Face release ``H-Liu1997/BEAT2`` (one folder per language)::

    beat_english_v2.0.0/
        smplxflame_30/2_scott_0_1_1.npz      # <speaker id>_<name>_<session>_<start>_<end>.npz, 30 fps
        train_test_split.csv                 # header "id,type"; type train / val / test / additional
        wave16k/ textgrid/ ...               # not read

A take's ``poses`` (T, 165) are SMPL-X axis-angles read by :mod:`b2h_robot.formats.smplx`
(``mocap_frame_rate`` gives the rate).  Takes of type ``additional`` are left out, as the authors'
own training code does unless asked.  Pointing at the release's top folder (holding several
``beat_*_v2.0.0`` folders) is refused with the list, so one language is chosen on purpose.
"""

from __future__ import annotations

import re
from pathlib import Path

from b2h_robot.formats.clip import Clip, ClipFormatError
from b2h_robot.formats.datasets import Dataset, DatasetInfo, Take, read_csv_rows

INFO = DatasetInfo(
    key="beat2",
    title="BEAT2 / BEATX (SMPL-X, 30 fps)",
    layout="BEAT2 v2.0.0 (Hugging Face H-Liu1997/BEAT2: beat_<language>_v2.0.0/smplxflame_30/*.npz + "
    "train_test_split.csv)",
    licence="CC BY-NC 4.0 (BEAT data terms, non-commercial research; the Hugging Face card is tagged apache-2.0: "
    "check both before any other use)",
    non_commercial=True,
    url="https://huggingface.co/datasets/H-Liu1997/BEAT2",
    nominal_fps=30.0,
)
MOTION_DIR = "smplxflame_30"
SPLIT_FILE = "train_test_split.csv"
_NAME = re.compile(r"^(\d+)_([A-Za-z]+)_\d+_\d+_\d+$")
_TYPES = {"train": "train", "val": "val", "test": "test"}


def find_root(p: Path) -> Path | None:
    if (p / MOTION_DIR).is_dir():
        return p
    langs = sorted(d for d in p.glob("beat_*_v2*") if (d / MOTION_DIR).is_dir())
    if len(langs) == 1:
        return langs[0]
    if len(langs) > 1:
        raise ClipFormatError(
            f"{p}: holds several BEAT2 languages ({', '.join(d.name for d in langs)}); pass one of them as --data"
        )
    return None


def _read(take: Take) -> Clip:
    from b2h_robot.formats.reader import read_motion

    return read_motion(take.path)


def scan(root: Path) -> Dataset:
    notes: list[str] = []
    skipped: list[tuple[str, str]] = []
    files = sorted((root / MOTION_DIR).glob("*.npz"))
    if not files:
        raise ClipFormatError(f"{root / MOTION_DIR}: no .npz takes")
    split_path = root / SPLIT_FILE
    parts: dict[str, str] | None = None
    if split_path.is_file():
        rows = read_csv_rows(split_path)
        if not rows or [c.lower() for c in rows[0][:2]] != ["id", "type"]:
            raise ClipFormatError(f"{split_path}: expected the header 'id,type', got {rows[0] if rows else 'nothing'}")
        parts = {}
        for i, row in enumerate(rows[1:], 2):
            if len(row) < 2:
                raise ClipFormatError(f"{split_path}:{i}: expected 'id,type', got {row}")
            parts[row[0]] = row[1].lower()
        source = f"official: {split_path}"
    else:
        source = "held-out speakers (no official split file)"
        notes.append(
            f"{split_path}: not found; this BEAT2 folder has no official train/val/test split, "
            "so held-out speakers are used instead"
        )
    takes = []
    unlisted = []
    additional = []
    for f in files:
        m = _NAME.match(f.stem)
        if m is None:
            skipped.append((str(f), "file name is not <speaker id>_<name>_<session>_<start>_<end>.npz"))
            continue
        part = None
        if parts is not None:
            kind = parts.get(f.stem)
            if kind is None:
                unlisted.append(f.name)
                continue
            if kind not in _TYPES:
                if kind == "additional":
                    additional.append(f.name)
                else:
                    skipped.append((str(f), f"{split_path}: unknown type {kind!r} (expected train, val, test)"))
                continue
            part = _TYPES[kind]
        speaker = m.group(2).lower()
        takes.append(Take(path=f, name=f.stem, speaker=speaker, session=f.stem, part=part,
                          meta={"speaker_id": int(m.group(1))}))
    if unlisted:
        notes.append(f"{split_path}: {len(unlisted)} take(s) in {MOTION_DIR}/ are not listed and are left out, "
                     f"e.g. {unlisted[0]}")
    if parts is not None:
        present = {f.stem for f in files}
        missing = sorted(k for k, v in parts.items() if v in _TYPES and k not in present)
        if missing:
            notes.append(f"{split_path}: {len(missing)} listed take(s) have no file in {MOTION_DIR}/, "
                         f"e.g. {missing[0]}.npz")
    if parts is not None and not any(t.part == "train" for t in takes):
        why = _no_train_takes(split_path, len(files), takes, additional, unlisted, skipped)
        if not takes:
            raise ClipFormatError(why)
        notes.append(why)
    return Dataset(info=INFO, root=root, takes=takes, split_source=source, reader=_read, notes=notes, skipped=skipped)


def _no_train_takes(split_path: Path, n_files: int, takes: list[Take], additional: list[str], unlisted: list[str],
                    skipped: list[tuple[str, str]]) -> str:
    """Why the official split of a BEAT2 folder leaves no training take, counting the takes by what they are."""
    adds = "of type 'additional', which are not used for training or test (only train, val and test are)"
    if additional and len(additional) == n_files:
        return f"{split_path}: all {n_files} takes in {MOTION_DIR}/ are {adds}, so no take is left to train on"
    counts = [f"{sum(t.part == p for t in takes)} {p}" for p in ("val", "test") if any(t.part == p for t in takes)]
    if additional:
        counts.append(f"{len(additional)} {adds}")
    if unlisted:
        counts.append(f"{len(unlisted)} not listed")
    if skipped:
        counts.append(f"{len(skipped)} skipped (e.g. {skipped[0][0]}: {skipped[0][1]})")
    return f"{split_path}: no take of type 'train' among the {n_files} takes in {MOTION_DIR}/: {'; '.join(counts)}"
