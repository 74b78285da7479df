"""``replay:PATH[?speed=1.0&loop=0]``: a recorded arm motion played back as a source.

Any file the project reads (a clip ``.npz``, BVH, SMPL-X ``.npz``) is loaded once at open.  With
``speed > 0`` the frames are released in real time (``speed`` = playback rate factor), stamped with
their clip time divided by ``speed``; with ``speed=0`` the replay is *unpaced*: every poll returns
the next chunk of frames at once, stamped with clip time, and the node runs on that virtual clock
(batch work, the demo, the lookahead evaluation).  ``loop=1`` repeats the clip forever with
continuous timestamps.  A truncated ``.mcap`` recording (the node killed) plays up to the cut, with a warning.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from b2h_robot.common.uri import UriError, parse_uri
from b2h_robot.formats.clip import Clip
from b2h_robot.sources.base import ArmFrame, Source

__all__ = ["ReplaySource", "from_uri", "read_arm_motion"]

UNPACED_CHUNK_FRAMES = 256


def read_arm_motion(path: str | Path) -> Clip:
    """Read any motion file the project supports (through the formats package) as a :class:`Clip`.

    A recording cut off by a crash (a truncated ``.mcap``) plays up to the cut, with a warning on stderr that
    says how many poses were recovered; every other damaged file is an error naming it."""
    from b2h_robot.formats.reader import read_motion
    from b2h_robot.formats.ros2_bag import truncation_warning

    clip = read_motion(path, partial=True)
    warning = truncation_warning(path, clip)
    if warning:
        print(warning, file=sys.stderr)
    return clip


class ReplaySource(Source):
    name = "replay"

    def __init__(
        self, clip: Clip, *, speed: float = 1.0, loop: bool = False, name: str = "replay", path: Path | None = None
    ) -> None:
        """``path``: the file the clip was read from (None for a clip made in memory)."""
        super().__init__()
        if not np.isfinite(speed) or speed < 0:
            raise ValueError(f"speed must be >= 0 (0 = unpaced), got {speed}")
        if clip.n_frames == 0:
            raise ValueError(f"{name}: the clip has no frames")
        self.clip = clip
        self.speed = float(speed)
        self.loop = bool(loop)
        self.name = name
        self.path = path
        self._arms = np.asarray(clip.arms, dtype=np.float64)
        self._n = clip.n_frames
        self._next = 0  # index of the next frame to release (counts across loops)
        self._t0: float | None = None

    @property
    def paced(self) -> bool:
        return self.speed > 0

    def input_paths(self) -> list[tuple[str, Path]]:
        return [] if self.path is None else [(f"the replay source's file ({self.name})", self.path)]

    def open(self) -> None:
        self._t0 = time.monotonic()

    def _clip_time(self, i: int) -> float:
        return i / self.clip.fps

    def poll(self) -> list[ArmFrame]:
        if self._t0 is None:
            self.open()
        if self.finished:
            return []
        if self.paced:
            now = time.monotonic()
            elapsed_clip_s = (now - self._t0) * self.speed
            stop = int(np.floor(elapsed_clip_s * self.clip.fps)) + 1
        else:
            now = None
            stop = self._next + UNPACED_CHUNK_FRAMES
        if not self.loop:
            stop = min(stop, self._n)
        out = []
        for i in range(self._next, stop):
            t = self._clip_time(i)
            if self.paced:
                t_s, arrival = t / self.speed, now
            else:
                t_s = arrival = t
            out.append(ArmFrame(t_s=t_s, arms_aa=self._arms[i % self._n], t_arrival_s=arrival))
        n = max(0, stop - self._next)
        self._next = max(self._next, stop)
        self.counters.received += n
        self.counters.accepted += n
        return out

    @property
    def finished(self) -> bool:
        return not self.loop and self._next >= self._n


def from_uri(uri: str) -> ReplaySource:
    """``replay:PATH?speed=1.0&loop=0``."""
    p = parse_uri(uri, "replay", {"speed": (float, 1.0), "loop": (bool, False)})
    if not p.rest:
        raise UriError(f"{uri}: replay needs a file path, e.g. replay:clip.npz")
    if p.params["speed"] < 0:
        raise UriError(f"{uri}: parameter 'speed' must be >= 0 (0 = unpaced), got {p.params['speed']}")
    path = Path(p.rest).expanduser()
    if not path.exists():
        cwd = Path.cwd()
        where = "" if path.is_absolute() else f" (a relative path is read from the folder the node runs in, {cwd})"
        raise UriError(f"{uri}: no such file {p.rest}{where}")
    clip = read_arm_motion(path)
    return ReplaySource(clip, speed=p.params["speed"], loop=p.params["loop"], name=f"replay:{p.rest}", path=path)
