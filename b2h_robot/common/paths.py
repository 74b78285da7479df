"""Output paths checked before the work that fills them: a recording, a metrics file or a calibration that cannot
be written is refused when the node starts, not lost when it stops."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["check_output_path"]


def check_output_path(path: str | Path, what: str) -> Path:
    """``path`` as a :class:`Path` once it can be written: not a folder, its folder exists (created if need be)
    and a file can be made in it.  ``what`` names the option in the message (``record:out.npz``, ``--metrics-out``)."""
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
