"""Reading ``.pt``/``.pth`` files safely: ``torch.load(..., weights_only=True)`` with one-line errors.

``weights_only`` loading never runs code from the file (only tensors and plain containers are rebuilt), so it is the
only way a checkpoint is read here.  What torch raises for a file that is not a checkpoint varies by the file and
the torch version (a multi-paragraph ``UnpicklingError`` that advises ``weights_only=False``, i.e. running the
file's code; ``RuntimeError: [enforce fail at inline_container.cc...]`` for another zip archive; a bare ``KeyError``
or ``IndexError`` for a text file; a bare ``OSError: [Errno 22] Invalid argument`` for some truncated archives) and
names no file: :func:`load_weights_only` turns every such failure into a ValueError
``FILE: not a PyTorch checkpoint (REASON)``.
"""

from __future__ import annotations

import re
import warnings
import zipfile
from pathlib import Path
from typing import Any

__all__ = ["load_weights_only", "not_a_checkpoint_reason"]

_ZIP_MAGIC = b"PK\x03\x04"
_PICKLE_PROTO = 0x80  # the first byte of a pickle of protocol 2 or later (torch's legacy format too)


def not_a_checkpoint_reason(path: Path, exc: BaseException) -> str:
    """A short reason why ``torch.load`` failed with ``exc`` on ``path``, from what the file starts with."""
    with open(path, "rb") as f:
        head = f.read(64)
    if not head:
        return "the file is empty"
    refused = re.search(r"Unsupported (?:global: GLOBAL|class) ([\w.]+)", str(exc))  # (torch 2.4+ | older)
    if refused:  # a real torch.save file, of objects that only unrestricted (code-running) unpickling rebuilds
        return (f"it refers to {refused.group(1)}; the safe loading used here, weights_only=True, reads only tensors "
                "and plain containers and never runs code from the file")
    if head.startswith(_ZIP_MAGIC):
        try:
            with zipfile.ZipFile(path) as z:
                names = z.namelist()
        except (zipfile.BadZipFile, OSError):
            return "a damaged or truncated zip archive"
        if not any(n.endswith("/data.pkl") for n in names):
            shown = ", ".join(names[:3]) + (", ..." if len(names) > 3 else "")
            return f"a zip archive of {shown or 'nothing'} without torch.save's data.pkl, e.g. an .npz"
        return f"a damaged torch.save archive: {_torch_reason(exc)}"
    if head[0] == _PICKLE_PROTO:
        if _truncated(exc):  # torch's legacy (pre-zip) format, cut short
            return f"a damaged or truncated file: {_torch_reason(exc)}"
        return "a pickle, but not one torch.save wrote with tensors and plain containers only"
    if all(32 <= b < 127 or b in b"\t\n\r" for b in head):
        first = head.decode().strip().splitlines()
        return f"a text file, starting {first[0][:40]!r}" if first else "a text file"
    return f"neither a zip archive nor a pickle: it starts with {head[:4]!r}"


def _truncated(exc: BaseException) -> bool:
    """Whether torch's error says the file ended before its data did."""
    text = str(exc).lower()
    return isinstance(exc, EOFError) or any(w in text for w in ("unexpected eof", "truncated", "ran out of input"))


def _torch_reason(exc: BaseException) -> str:
    """The line of torch's message that says what is wrong (not its advice to load with ``weights_only=False``)."""
    text = str(exc)
    if "WeightsUnpickler error:" in text:
        text = text.split("WeightsUnpickler error:", 1)[1]
    lines = [ln.strip() for ln in text.strip().splitlines() if ln.strip()]
    return (lines[0] if lines else type(exc).__name__)[:120]


def load_weights_only(path: str | Path) -> Any:
    """``torch.load(path, map_location="cpu", weights_only=True)``; a missing file is a FileNotFoundError naming it,
    one that is not a PyTorch checkpoint a ValueError ``PATH: not a PyTorch checkpoint (REASON)``."""
    import torch

    path = Path(path)
    if not path.is_file():
        if path.is_dir():
            raise IsADirectoryError(f"checkpoint {path}: is a folder, expected a .pt file")
        raise FileNotFoundError(f"checkpoint {path} not found")
    try:
        with warnings.catch_warnings():
            # torch warns about a pickle protocol it did not write before it fails on the pickle: the error says it
            warnings.filterwarnings("ignore", message="Detected pickle protocol", category=UserWarning)
            return torch.load(path, map_location="cpu", weights_only=True)
    except MemoryError:
        raise
    except OSError as exc:
        # torch's zip reader raises a bare OSError ("[Errno 22] Invalid argument", naming no file) on some truncated
        # archives; an error in reading the file itself (permissions, I/O) is raised again as it is
        try:
            with open(path, "rb") as f:
                f.read(1)
        except OSError:
            raise  # (the file's own error, which names it)
        why = str(exc).strip() or type(exc).__name__
        raise ValueError(f"{path}: not a PyTorch checkpoint (a damaged or truncated file: torch's reader failed with "
                         f"{why!r}; the file has {path.stat().st_size} bytes)") from exc
    except Exception as exc:  # what torch raises depends on the bytes (UnpicklingError, RuntimeError, KeyError, ...)
        raise ValueError(f"{path}: not a PyTorch checkpoint ({not_a_checkpoint_reason(path, exc)})") from exc
