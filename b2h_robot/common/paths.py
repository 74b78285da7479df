"""Output paths checked before the work that fills them: a recording, a metrics file or a calibration that cannot
be written is refused when the node starts, not lost when it stops; output paths that name nothing (empty or
only blanks, which would write into the current folder) refused, naming the option; output folders that a failed run
leaves as it found them (the folders it made are removed again while they are empty); and input paths that name the same
data twice, read once."""

from __future__ import annotations

import argparse
import os
import stat
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TypeVar

__all__ = ["CreatedFolders", "check_named_path", "check_output_path", "drop_repeated_paths", "named_path_arg",
           "note_repeated_paths", "output_file", "output_folder", "refuse_overwriting_inputs",
           "same_file"]

P = TypeVar("P", str, Path)


def drop_repeated_paths(paths: Sequence[P]) -> tuple[list[P], list[str]]:
    """``paths`` without those whose data another one names already, by resolved path: the same file or folder as an
    earlier path, or a path inside another given folder; and what was dropped and why, in order (``a (given
    twice)``, ``./a (the same as a)``, ``a/b (inside a)``).  Read twice, one clip could land in training and
    validation."""
    resolved = [Path(p).resolve() for p in paths]
    folders: dict[Path, P] = {}
    for p, r in zip(paths, resolved, strict=True):
        if r.is_dir():
            folders.setdefault(r, p)
    first: dict[Path, P] = {}
    kept: list[P] = []
    dropped: list[str] = []
    for p, r in zip(paths, resolved, strict=True):
        same = first.get(r)
        if same is not None:
            dropped.append(f"{p} (given twice)" if str(p) == str(same) else f"{p} (the same as {same})")
            continue
        outer = next((folders[q] for q in reversed(r.parents) if q in folders), None)  # the outermost
        if outer is not None:
            dropped.append(f"{p} (inside {outer})")
            continue
        first[r] = p
        kept.append(p)
    return kept, dropped


def note_repeated_paths(dropped: Sequence[str], what: str, *, most: int = 5) -> None:
    """One note line on stderr naming the paths :func:`drop_repeated_paths` dropped from ``what`` (the option,
    ``--data``), the first ``most`` of them and a count of the rest; nothing when none was dropped."""
    if not dropped:
        return
    shown = ", ".join(dropped[:most]) + (f" and {len(dropped) - most} more" if len(dropped) > most else "")
    print(f"note: {what} names the same data more than once; read once, dropped: {shown}", file=sys.stderr,
          flush=True)


def unique_paths(paths: Sequence[P], what: str) -> list[P]:
    """``paths`` (one option's, named by ``what``: ``--data``) without those :func:`drop_repeated_paths` drops, with
    its note line.  Made before the data is read: dataset roots and ``--mmap`` read their paths without
    :func:`collect_clips <b2h_robot.evaluate.dataset.collect_clips>` (which drops the same repeats of the clip paths
    it reads)."""
    kept, dropped = drop_repeated_paths(paths)
    note_repeated_paths(dropped, what)
    return kept


def _unnamed_path_problem(text: str, kind: str, default: str | None = None) -> str | None:
    """Why the output path ``text`` names no ``kind`` (``file``, ``folder``): it is empty or only blanks, and would
    write into the current folder; None when it names one."""
    if text.strip():
        return None
    given = f" (default: {default})" if default else ""
    return f"{text!r}: no {kind} named (it would write into the current folder); give the output {kind}{given}"


def check_named_path(path: str | Path, what: str, kind: str = "file", default: str | None = None) -> None:
    """Refuse, with a ValueError naming the option ``what`` (``--out``), an output path that is empty or only
    blanks; ``kind`` (``file``, ``folder``) and ``default`` (the option's default, if it has one) complete the
    message.  (A :class:`Path` made from ``""`` is ``"."`` already: an option typed ``Path`` uses
    :func:`named_path_arg`.)"""
    problem = _unnamed_path_problem(str(path), kind, default)
    if problem is not None:
        raise ValueError(f"{what} {problem}")


def named_path_arg(kind: str = "file") -> Callable[[str], Path]:
    """The argparse ``type`` of an output option whose value is a :class:`Path`: the check of
    :func:`check_named_path` on the text as given (argparse names the option in its error, exit 2)."""

    def named_path(text: str) -> Path:
        problem = _unnamed_path_problem(text, kind)
        if problem is not None:
            raise argparse.ArgumentTypeError(problem)
        return Path(text)

    return named_path


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file: the same path through any spelling or symbolic link (existing or not), a
    hard link, or, for character devices (serial ports), the same device however its node is reached
    (``/dev/ttyUSB0`` and a ``/dev/serial/by-id/...`` link to it)."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        sa, sb = a.stat(), b.stat()
    except OSError:  # one of them is not there (or not reachable): only the paths could have matched
        return False
    if stat.S_ISCHR(sa.st_mode) and stat.S_ISCHR(sb.st_mode):
        return sa.st_rdev == sb.st_rdev
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def refuse_overwriting_inputs(outputs: Sequence[tuple[str, str | Path]],
                              inputs: Sequence[tuple[str, str | Path]] = ()) -> None:  # fmt: skip
    """A ValueError, naming both, when an output path is one of the command's inputs or another of its outputs (the
    same file through any spelling or link): a command never writes over what it reads, nor two of its outputs over
    each other.  ``outputs`` and ``inputs``: ``(what, path)`` pairs, ``what`` naming the option (``--metrics-out``,
    ``record:run.npz``, ``the input``)."""
    outs = [(w, Path(p)) for w, p in outputs]
    for k, (what, out) in enumerate(outs):
        for in_what, src in inputs:
            if same_file(out, src):
                raise ValueError(f"{what}: {out} is {in_what} ({src}); writing it would destroy what the command "
                                 "reads: give another output path")
        for other_what, other in outs[:k]:
            if same_file(out, other):
                raise ValueError(f"{what}: {out} is also {other_what}'s file; one of them would overwrite the other: "
                                 "give each output its own path")


def check_output_path(path: str | Path, what: str) -> Path:
    """``path`` as a :class:`Path` once it can be written: not a folder, its folder exists (created if need be)
    and a file can be made in it.  ``what`` names the option in the message (``record:out.npz``, ``--metrics-out``);
    an empty or blank path is refused (:func:`check_named_path`)."""
    check_named_path(path, what)
    p = Path(path)
    if p.is_dir():
        raise ValueError(f"{what}: {p} is a folder; expected a file path")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"{what}: cannot create the folder {p.parent} ({e.strerror or e})") from None
    if p.exists() and not os.access(p, os.W_OK):
        raise ValueError(f"{what}: {p} is not writable")
    probe = p.with_name(f".{p.name}.{os.getpid()}.probe")  # a file really made there (permissions, read-only or
    try:  # virtual file systems), then removed
        probe.open("xb").close()
        probe.unlink()
    except OSError as e:
        raise ValueError(f"{what}: cannot write in {p.parent} ({e.strerror or e})") from None
    return p


class CreatedFolders:
    """The folders this run made (the outermost of each path), so that a failed run can remove them when empty."""

    def __init__(self) -> None:
        self.tops: list[Path] = []

    @staticmethod
    def first_missing(folder: Path) -> Path | None:
        """The outermost folder of ``folder`` and its parents that does not exist (None: ``folder`` exists)."""
        missing = None
        for p in (folder, *folder.parents):
            if p.exists():
                break
            missing = p
        return missing

    def mkdir(self, folder: Path, option: str, shown: Path) -> None:
        top = self.first_missing(folder)
        existing = next((p for p in (folder, *folder.parents) if p.exists()), None)
        if existing is not None and not existing.is_dir():
            what = "is a file" if existing == folder else f"is inside {existing}, a file"
            raise ValueError(f"{option} {shown}: {what}, expected a folder")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ValueError(f"{option} {shown}: cannot create the folder ({e.strerror or e})") from None
        if top is not None:
            self.tops.append(top)

    def note(self, top: Path | None) -> None:
        if top is not None and top.is_dir():
            self.tops.append(top)

    def check_output_path(self, path: str | Path, what: str) -> Path:
        """:func:`check_output_path` (``path`` a file that can be written, its folder made if need be), the folders
        it made noted, even when it then refuses the path (a folder where no file can be written)."""
        top = self.first_missing(Path(path).parent)
        try:
            return check_output_path(path, what)
        finally:
            self.note(top)

    @contextmanager
    def removed_on_failure(self) -> Iterator[CreatedFolders]:
        """While the body runs: when it fails (an exception, Ctrl+C too), the folders noted so far and those noted
        in the body are removed again while they are empty (:meth:`remove_if_empty`), and the error goes on."""
        try:
            yield self
        except BaseException:
            self.remove_if_empty()
            raise

    def remove_if_empty(self) -> None:
        for top in reversed(self.tops):
            if not top.is_dir():
                continue
            for dirpath, _, filenames in os.walk(top, topdown=False):
                if not filenames:
                    try:
                        os.rmdir(dirpath)  # only when empty: a folder some file (or another run) put here stays
                    except OSError:
                        pass


@contextmanager
def output_folder(path: str | Path, what: str = "--out") -> Iterator[Path]:
    """The folder ``path``, created (with its missing parents) if need be; refused, naming ``what``, when it is a
    file, lies under a file or cannot be made.  When the body fails, the folders made here that are still empty
    (the body's own empty subfolders too) are removed again: a failed run leaves no empty folder behind.  An empty or
    blank path is refused (:func:`check_named_path`)."""
    check_named_path(path, what, "folder")
    p = Path(path)
    made = CreatedFolders()
    made.mkdir(p, what, p)
    with made.removed_on_failure():
        yield p


@contextmanager
def output_file(path: str | Path, what: str = "--out") -> Iterator[Path]:
    """The file path ``path`` once it can be written (:func:`check_output_path`: its folder made, with its missing
    parents, if need be; refused, naming ``what``, when it is a folder or cannot be written).  When the body fails
    (or the check itself, after making the folder), the folders made here that are still empty are removed again:
    a failed run leaves no empty folder behind, as with :func:`output_folder`."""
    made = CreatedFolders()
    with made.removed_on_failure():
        yield made.check_output_path(path, what)
