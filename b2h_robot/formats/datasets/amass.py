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


def _subject_dirs(p: Path) -> list[tuple[str, Path]]:
    """(subset, subject folder) pairs at ``p`` as a subset or as a folder of subsets."""
    direct = sorted(d for d in p.iterdir() if d.is_dir() and any(_is_take(f) for f in d.glob("*.npz")))
    if direct:
        return [(p.name, d) for d in direct]
    out = []
    for s in sorted(d for d in p.iterdir() if d.is_dir()):
        out += [(s.name, d) for d in sorted(s.iterdir()) if d.is_dir() and any(_is_take(f) for f in d.glob("*.npz"))]
    return out


def _is_shape_file(f: Path) -> bool:
    """An AMASS body-shape file (``shape.npz``, ``*_stagei.npz``): part of the layout, not a take."""
    return f.suffix == ".npz" and (f.name == "shape.npz" or f.stem.endswith("_stagei"))


def _holds_shape_files_only(d: Path) -> bool:
    files = list(d.glob("*.npz"))
    return any(_is_shape_file(f) for f in files) and not any(_is_take(f) for f in files)


def _shape_only_dirs(p: Path) -> list[Path]:
    """Subject folders at ``p`` (as a subset or a folder of subsets) holding AMASS shape files and no take."""
    direct = sorted(d for d in p.iterdir() if d.is_dir() and _holds_shape_files_only(d))
    if direct:
        return direct
    return [d for s in sorted(d for d in p.iterdir() if d.is_dir()) for d in sorted(s.iterdir())
            if d.is_dir() and _holds_shape_files_only(d)]


def find_root(p: Path) -> Path | None:
    """``p`` when it holds AMASS subjects, those with only shape files included (refused by :func:`scan`)."""
    try:
        return p if _subject_dirs(p) or _shape_only_dirs(p) else None
    except OSError:
        return None


def _read(take: Take) -> Clip:
    from b2h_robot.formats.reader import read_motion

    return read_motion(take.path)


def scan(root: Path) -> Dataset:
    takes = []
    for subset, sdir in _subject_dirs(root):
        speaker = f"{subset}/{sdir.name}"
        for f in sorted(sdir.glob("*.npz")):
            if not _is_take(f):
                continue
            name = f"{subset}/{sdir.name}/{f.stem}"
            takes.append(Take(path=f, name=name, speaker=speaker, session=name, part=None, meta={"subset": subset}))
    if not takes:
        what = f"{root}: no AMASS takes (*_poses.npz / *_stageii.npz) under <Subset>/<subject>/"
        shapes = _shape_only_dirs(root)
        if shapes:
            names = sorted({"shape.npz" if f.name == "shape.npz" else "*_stagei.npz"
                            for d in shapes for f in d.glob("*.npz") if _is_shape_file(f)})
            example = next(f for f in sorted(shapes[0].glob("*.npz")) if _is_shape_file(f))
            what += (f": only {' and '.join(names)} files, which hold body shapes, not motion "
                     f"({len(shapes)} subject folder(s), e.g. {example}); the takes are the subsets' motion files")
        raise ClipFormatError(what)
    return Dataset(info=INFO, root=root, takes=takes, split_source="held-out subjects (AMASS has no hand split)",
                   reader=_read)
