"""AMASS subsets with hand motion: SMPL+H (``*_poses.npz``) or SMPL-X (``*_stageii.npz``) per take.

Layout of the AMASS downloads (one archive per subset, unpacked side by side)::

    ROOT/<Subset>/<subject>/<take>_poses.npz      # SMPL+H G: poses (T, 156), mocap_framerate (e.g. 120)
    ROOT/<Subset>/<subject>/<take>_stageii.npz    # SMPL-X N: poses (T, 165), mocap_frame_rate
    ROOT/<Subset>/<subject>/shape.npz, *_stagei.npz   # body shape only: not takes, not read

``--data`` may name the folder holding the subsets or one subset.  The speaker is
``<Subset>/<subject>`` (the subject folder).  Most AMASS subsets were captured without finger markers
and carry a fixed hand pose: such takes are skipped ("no finger motion"), so pointing at the whole
of AMASS keeps only the takes with hands (GRAB and TCDHands, for example).  AMASS has no official split
for hand motion, so subjects are held out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from b2h_robot.formats.clip import Clip, ClipFormatError
from b2h_robot.formats.datasets import Dataset, DatasetInfo, Take

INFO = DatasetInfo(
    key="amass",
    title="AMASS (SMPL+H / SMPL-X parameters, per-subset frame rates)",
    layout="AMASS SMPL+H G (*_poses.npz) and SMPL-X N (*_stageii.npz), <Subset>/<subject>/<take>",
    licence="AMASS licence: non-commercial scientific research only (and each subset's own terms)",
    non_commercial=True,
    url="https://amass.is.tue.mpg.de/",
    nominal_fps=None,
)
_SUFFIXES = ("_poses", "_stageii")


def _is_take(f: Path) -> bool:
    return f.suffix == ".npz" and f.stem.endswith(_SUFFIXES)


#: a folder and its ``*.npz`` files, listed once
_Listed = tuple[Path, list[Path]]


def _npz_dirs(p: Path) -> list[_Listed]:
    """The folders in ``p``, each with its ``*.npz`` files (sorted)."""
    return [(d, sorted(d.glob("*.npz"))) for d in sorted(p.iterdir()) if d.is_dir()]


def _is_shape_file(f: Path) -> bool:
    """An AMASS body-shape file (``shape.npz``, ``*_stagei.npz``): part of the layout, not a take."""
    return f.suffix == ".npz" and (f.name == "shape.npz" or f.stem.endswith("_stagei"))


def _holds_takes(files: list[Path]) -> bool:
    return any(_is_take(f) for f in files)


def _holds_shape_files_only(files: list[Path]) -> bool:
    return any(_is_shape_file(f) for f in files) and not _holds_takes(files)


@dataclass(frozen=True)
class Listing:
    """What an AMASS root holds, listed once (by :func:`find_root`) and passed on to :func:`scan`: the subject folders
    with takes as ``(subset, folder, its .npz files)`` and those holding only body-shape files, at ``root`` as a
    subset or as a folder of subsets."""

    root: Path
    subjects: list[tuple[str, Path, list[Path]]]
    shape_only: list[_Listed]


def list_root(p: Path) -> Listing:
    """:class:`Listing` of ``p``: its folders, and their folders only where ``p`` is not one subset."""
    children = _npz_dirs(p)
    direct = [(p.name, d, fs) for d, fs in children if _holds_takes(fs)]
    direct_shapes = [(d, fs) for d, fs in children if _holds_shape_files_only(fs)]
    nested: list[tuple[str, Path, list[Path]]] = []
    if not direct or not direct_shapes:  # a folder of subsets: one level further down
        nested = [(s.name, d, fs) for s, _ in children for d, fs in _npz_dirs(s)]
    subjects = direct or [(s, d, fs) for s, d, fs in nested if _holds_takes(fs)]
    shapes = direct_shapes or [(d, fs) for _, d, fs in nested if _holds_shape_files_only(fs)]
    return Listing(root=p, subjects=subjects, shape_only=shapes)


def find_root(p: Path) -> Listing | None:
    """The :class:`Listing` of ``p`` when it holds AMASS subjects, those with only shape files included (refused by
    :func:`scan`); None otherwise."""
    try:
        listing = list_root(p)
    except OSError:
        return None
    return listing if listing.subjects or listing.shape_only else None


def _read(take: Take) -> Clip:
    from b2h_robot.formats.reader import read_motion

    return read_motion(take.path)


def scan(root: Path | Listing) -> Dataset:
    """The takes of an AMASS root: ``root`` listed already (:func:`find_root`), or a folder, listed here."""
    listing = root if isinstance(root, Listing) else list_root(Path(root))
    root = listing.root
    takes = []
    for subset, sdir, files in listing.subjects:
        speaker = f"{subset}/{sdir.name}"
        for f in files:
            if not _is_take(f):
                continue
            name = f"{subset}/{sdir.name}/{f.stem}"
            takes.append(Take(path=f, name=name, speaker=speaker, session=name, part=None, meta={"subset": subset}))
    if not takes:
        what = f"{root}: no AMASS takes (*_poses.npz / *_stageii.npz) under <Subset>/<subject>/"
        shapes = listing.shape_only
        if shapes:
            names = sorted({"shape.npz" if f.name == "shape.npz" else "*_stagei.npz"
                            for _, files in shapes for f in files if _is_shape_file(f)})
            example = next(f for f in shapes[0][1] if _is_shape_file(f))
            what += (f": only {' and '.join(names)} files, which hold body shapes, not motion "
                     f"({len(shapes)} subject folder(s), e.g. {example}); the takes are the subsets' motion files")
        raise ClipFormatError(what)
    return Dataset(info=INFO, root=root, takes=takes, split_source="held-out subjects (AMASS has no hand split)",
                   reader=_read)
