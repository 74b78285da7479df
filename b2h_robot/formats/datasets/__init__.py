"""Public co-speech datasets with finger motion, read in the layout their official archives unpack to.

Each layout module (:mod:`.beat2`, :mod:`.zeggs`, :mod:`.genea`, :mod:`.amass`, :mod:`.body2hands`)
knows its dataset's folder nesting, file names, speaker metadata, official split (where there is
one), nominal frame rate and licence.  :func:`detect_dataset` finds the layout at a folder and
returns a :class:`Dataset`: the list of :class:`Take` objects (file, speaker, session, official
part) and a reader that turns one take into a canonical :class:`~b2h_robot.formats.clip.Clip`.
Nothing is read until a take is asked for, so a scan of a large dataset is cheap.

Splitting, resampling and skipping bad takes happen in :mod:`b2h_robot.train.data_sources`; the
supported layout versions are listed in docs/training.md.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.formats.clip import Clip, ClipFormatError
from b2h_robot.formats.files import read_text_file

PARTS = ("train", "val", "test")


@dataclass(frozen=True)
class DatasetInfo:
    """What a layout reader knows about its dataset."""

    key: str  # "beat2", "zeggs", "genea2023", ...
    title: str
    layout: str  # the layout version this reader supports
    licence: str
    non_commercial: bool
    url: str
    nominal_fps: float | None  # the documented frame rate of the takes (None: per take)

    def to_dict(self) -> dict[str, Any]:
        return {
            "dataset": self.key,
            "title": self.title,
            "layout": self.layout,
            "licence": self.licence,
            "non_commercial": self.non_commercial,
            "url": self.url,
        }


@dataclass(frozen=True)
class Take:
    """One recording of one person: the unit that is read, skipped or assigned to a split part."""

    path: Path
    name: str  # unique within the dataset
    speaker: str  # from the dataset's own metadata
    session: str  # takes of one session always land in the same part
    part: str | None = None  # the official part ("train" / "val" / "test"), None without one
    meta: dict[str, Any] = field(default_factory=dict)  # style, role, ... (copied into the clip meta)


@dataclass
class Dataset:
    info: DatasetInfo
    root: Path
    takes: list[Take]
    split_source: str  # where the parts come from, e.g. "official: ROOT/train_test_split.csv"
    reader: Callable[[Take], Clip]
    notes: list[str] = field(default_factory=list)  # problems found while scanning, each naming a file
    skipped: list[tuple[str, str]] = field(default_factory=list)  # (file, reason) found while scanning

    @property
    def has_official_split(self) -> bool:
        return any(t.part is not None for t in self.takes)

    def read(self, take: Take) -> Clip:
        """The take as a canonical clip with ``speaker``, ``dataset``, ``licence`` and the take's meta."""
        clip = self.reader(take)
        clip.meta.update(
            {
                "speaker": take.speaker,
                "session": take.session,
                "take": take.name,
                "dataset": self.info.key,
                "licence": self.info.licence,
                **take.meta,
            }
        )
        return clip

    def speakers(self) -> list[str]:
        return sorted({t.speaker for t in self.takes})


def check_finger_motion(clip: Clip, where: str) -> None:
    """Raise when a take has no hands or its finger joints never move (a flat or fixed hand pose)."""
    if clip.hands is None:
        raise ClipFormatError(f"{where}: the skeleton has no finger joints")
    fingers = np.asarray(clip.hands[:, :, 1:], dtype=np.float64)
    if fingers.shape[0] < 2 or float(np.max(np.std(fingers, axis=0))) < 1e-5:
        raise ClipFormatError(f"{where}: no finger motion (the finger rotations are constant over the take)")


def read_csv_rows(path: Path) -> list[list[str]]:
    """Rows of a small CSV file, stripped, blank lines dropped; errors name the file."""
    text = read_text_file(path, "a CSV file")
    try:
        rows = csv.reader(io.StringIO(text, newline=""))
        return [[c.strip() for c in row] for row in rows if any(c.strip() for c in row)]
    except csv.Error as e:
        raise ClipFormatError(f"{path}: not a readable CSV file ({e})") from None


def _dataset_records(training_data: dict[str, Any]) -> list[dict[str, Any]]:
    """The dataset records of a model's training data, those of a fine-tuning source included."""
    recs = list(training_data.get("datasets") or [])
    src = (training_data.get("init_from") or {}).get("source_data") or {}
    if src:
        recs += _dataset_records(src)
    return recs


def licence_lines(training_data: dict[str, Any]) -> list[str]:
    """One line per dataset a model was trained on: its name and licence (for ``info``, ``eval``, export)."""
    recs = _dataset_records(training_data)
    if recs:
        seen: dict[str, str] = {}
        for r in recs:
            seen.setdefault(str(r.get("dataset", "?")), str(r.get("licence", "not recorded")))
        return [f"{k}: {v}" for k, v in seen.items()]
    sources = sorted({s for part in ("train", "val") for s in (training_data.get(part) or {}).get("sources", [])})
    what = ", ".join(sources) if sources else "not recorded"
    return [f"training data {what}: no dataset licence recorded (clips given as files)"]


def non_commercial_notice(training_data: dict[str, Any]) -> str | None:
    """The one-line notice for a model trained on non-commercial data, or None."""
    recs = [r for r in _dataset_records(training_data) if r.get("non_commercial")]
    if not recs:
        return None
    names = ", ".join(sorted({f"{r['dataset']} ({r['licence'].split(' (')[0]})" for r in recs}))
    return f"licence: this model was trained on non-commercial data ({names}); it may be used for non-commercial " \
           "purposes only"


def _layouts() -> list[Any]:
    from b2h_robot.formats.datasets import amass, beat2, body2hands, genea, zeggs

    return [body2hands, beat2, genea, zeggs, amass]


def layout_names() -> list[str]:
    return [m.INFO.key if hasattr(m, "INFO") else m.__name__ for m in _layouts()]


def detect_dataset(path: str | Path) -> Dataset | None:
    """The dataset whose official layout is at ``path`` (scanned), or None when none matches.  A layout's ``find_root``
    gives what its ``scan`` reads (the root folder, or for AMASS the root's listing), so a root is listed once."""
    p = Path(path)
    if not p.is_dir():
        return None
    for layout in _layouts():
        found = layout.find_root(p)
        if found is not None:
            return layout.scan(found)
    return None


def mmap_needs_a_root(path: str | Path) -> str:
    """Why ``train --mmap`` cannot read ``path`` (a clip file or a folder of clips, no dataset root), in one line.

    ``--mmap`` reads dataset roots only (:func:`detect_dataset`); plain clips go through the in-memory loader.
    """
    from b2h_robot.formats.reader import SUPPORTED_SUFFIXES

    p = Path(path)
    kinds = ("BEAT2, ZeroEGGS, GENEA, AMASS or a Body2Hands video_data/ folder, see docs/training.md")
    if p.is_dir():
        try:
            n = sum(1 for f in p.rglob("*") if f.suffix.lower() in SUPPORTED_SUFFIXES and f.is_file())
        except OSError:
            n = 0
        what = (f"a folder of {n} clip file(s) ({', '.join(SUPPORTED_SUFFIXES)}), not a dataset root" if n
                else "a folder in none of these layouts (and holds no clip files)")
    else:
        what = "a clip file, not a dataset root"
    return f"{p}: --mmap needs a dataset root ({kinds}); this is {what}: train on it without --mmap"


__all__ = [
    "PARTS",
    "Dataset",
    "DatasetInfo",
    "Take",
    "check_finger_motion",
    "detect_dataset",
    "layout_names",
    "licence_lines",
    "mmap_needs_a_root",
    "non_commercial_notice",
    "read_csv_rows",
]
