"""The one frame-rate rule: the rates a motion file, an ``--fps`` option and a model's ``b2h.fps`` may have.

Motion capture rarely exceeds 480 fps and nothing below one frame a second is motion: a rate outside
:data:`FPS_RANGE` is a broken header or key (a BVH ``Frame Time`` of 1e-300 s, an ``fps`` of 1e300, a model's NaN),
refused naming the file, the field and the value in the words of :func:`fps_problem`.
"""

from __future__ import annotations

from typing import Any

__all__ = ["FPS_RANGE", "fps_problem"]

#: The frame rates a motion file or a model may have (fps, inclusive).
FPS_RANGE = (1.0, 1000.0)


def fps_problem(value: Any) -> str | None:
    """What is wrong with ``value`` as a frame rate, in the words of the rule (``must be a plausible frame rate, 1 to
    1000 fps, got 0``), to follow the name of the file's field or of the option; None for a number in
    :data:`FPS_RANGE`.  Every frame-rate check (files, ``--fps`` options, model metadata) words its refusal with it."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"must be a number, got {value!r}"
    lo, hi = FPS_RANGE
    if lo <= value <= hi:  # NaN fails both
        return None
    shown = f"{value:g}" if isinstance(value, float) else str(value)  # an int too large for a float is shown as is
    return f"must be a plausible frame rate, {lo:g} to {hi:g} fps, got {shown}"
