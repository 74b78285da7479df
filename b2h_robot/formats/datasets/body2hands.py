"""Body2Hands release (``video_data/<speaker>/train/full_bodies2.npy`` + ``full_hands2.npy``), as before.

One take per speaker folder (its 64-frame windows one after another, read by
:mod:`b2h_robot.formats.body2hands`); the release has no split file, so speakers are held out.
A speaker folder whose ``.npy`` files are empty, truncated, of the wrong shape or of different window
counts is skipped and named (:attr:`Dataset.skipped`; ``skipped FILE: reason`` on stderr when the takes
are listed for reading, :func:`~b2h_robot.formats.body2hands.body2hands_dirs`), as the other readers skip
a bad take; only a folder with no usable take at all is refused.
"""

from __future__ import annotations

from pathlib import Path

from b2h_robot.formats.body2hands import body2hands_candidates, body2hands_takes, refuse_without_usable_take
from b2h_robot.formats.clip import Clip
from b2h_robot.formats.datasets import Dataset, DatasetInfo, Take

INFO = DatasetInfo(
    key="body2hands",
    title="Body2Hands release (Ng et al., CVPR 2021; 64-frame windows, 30 fps)",
    layout="Body2Hands video_data/<speaker>/train/{full_bodies2,full_hands2}.npy",
    licence="CC BY-NC 4.0 (Body2Hands data): non-commercial",
    non_commercial=True,
    url="https://github.com/facebookresearch/body2hands",
    nominal_fps=30.0,
)


def find_root(p: Path) -> Path | None:
    return p if body2hands_candidates(p) else None  # bad takes too: a release of bad takes is named as one


def _read(take: Take) -> Clip:
    from b2h_robot.formats.reader import read_motion

    return read_motion(take.path)


def scan(root: Path) -> Dataset:
    good, bad = body2hands_takes(root)
    refuse_without_usable_take(root, good, bad)  # the skipped ones are named when the takes are read
    takes = []
    for d in good:
        speaker = d.parent.name if d.name in ("train", "test", "val") else d.name
        takes.append(Take(path=d, name=str(d.relative_to(root)) if d != root else d.name, speaker=speaker,
                          session=speaker))
    return Dataset(info=INFO, root=root, takes=takes, split_source="held-out speakers (no split file)", reader=_read,
                   skipped=[(str(f), why) for f, why in bad])
