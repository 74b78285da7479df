"""``record:PATH[?hands=leap_right,amazinghand_left]``: record every node frame to a clip file.

``hands=`` takes profile names or profile file paths (``hands=/path/my_hand.toml``); either is recorded under the
profile's ``hand.name`` (``robot_my_hand``), and two different profiles with one name are refused.

A path ending in ``.mcap`` writes ROS 2 messages for Foxglove and ``ros2 bag`` instead
(:mod:`b2h_robot.sinks.record_mcap`); everything below is about the ``.npz`` clip.

The clip (``.npz``, see formats/clip.py) holds ``fps`` (the node's tick rate), ``arms`` (the input
arms at each emitted pose), ``hands`` (the predicted human hands), and extra arrays ``t_s`` (pose
time, node clock), ``t_in_s`` (arrival of the newest input, NaN when none), ``seq``, ``status``
(codes, names in ``meta["status_names"]``), ``unfamiliarity`` (the out-of-distribution easing
weight of each tick, 0..1) and, for every robot hand that reaches the recorder, ``robot_<hand>``
(T, n_joints) commanded joint angles in radians with the joint names in ``meta["robot_<hand>"]``.
A hand is recorded if a sink drives it, or if ``hands=`` names it (the recorder then asks the node
to retarget it).  The file is written atomically on :meth:`close` (also
on SIGINT/SIGTERM, through the node's shutdown); a run in which no frame reached the recorder (refused as it
opened: a port taken, a bus unplugged) writes none, so it never replaces an earlier recording with an empty one.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.common.paths import CreatedFolders
from b2h_robot.common.uri import UriError, parse_uri
from b2h_robot.formats.clip import Clip, save_clip
from b2h_robot.sinks.base import NodeFrame, Sink

__all__ = ["RecordSink", "from_uri", "STATUS_NAMES"]

STATUS_NAMES = ("ok", "warmup", "stalled", "resuming")
#: the recorders' metrics note when no frame reached them: no file is written, one already there is kept
NOTHING_RECORDED = "no frame reached the recorder: no file written (a file already at the path is kept)"


class RecordSink(Sink):
    def __init__(self, path: str | Path, *, hands: tuple[str, ...] = (), fps: float = 60.0) -> None:
        self.path = Path(path)
        self.hands = tuple(hands)
        self.hand = self.hands[0] if len(self.hands) == 1 else None
        self.name = f"record:{self.path}"
        self.fps = float(fps)
        self._arms: list[np.ndarray] = []
        self._hands: list[np.ndarray] = []
        self._t: list[float] = []
        self._t_in: list[float] = []
        self._seq: list[int] = []
        self._status: list[int] = []
        self._unfamiliarity: list[float] = []
        self._robot: dict[str, list[np.ndarray]] = {}
        self._robot_names: dict[str, tuple[str, ...]] = {}
        self._written: Path | None = None
        self._made = CreatedFolders()  # the folders open() made for the path: removed again if nothing is recorded
        self._closed = False

    def set_rate(self, rate_hz: float) -> None:
        """The node's tick rate, stored as the clip's ``fps``."""
        self.fps = float(rate_hz)

    def output_paths(self) -> list[tuple[str, Path]]:
        """The files this sink writes, ``(what, path)``: checked against the run's inputs and other outputs."""
        return [(self.name, self.path)]

    def open(self) -> None:
        self._made.check_output_path(self.path, self.name)  # refused now, not when the session's frames are saved

    def write(self, frame: NodeFrame) -> None:
        n = len(self._t)
        self._arms.append(np.asarray(frame.arms_aa, dtype=np.float32))
        self._hands.append(np.asarray(frame.hands_aa, dtype=np.float32))
        self._t.append(frame.t_s)
        self._t_in.append(np.nan if frame.t_in_s is None else frame.t_in_s)
        self._seq.append(frame.seq)
        self._status.append(STATUS_NAMES.index(frame.status) if frame.status in STATUS_NAMES else -1)
        self._unfamiliarity.append(float(frame.unfamiliarity))
        for hand, cmd in frame.robot.items():
            rows = self._robot.get(hand)
            if rows is None:
                rows = self._robot[hand] = [np.full(len(cmd.q_rad), np.nan)] * n  # hand appeared late
                self._robot_names[hand] = tuple(cmd.joint_names)
            rows.append(np.asarray(cmd.q_rad, dtype=np.float64))
        for hand, rows in self._robot.items():
            if len(rows) < n + 1:  # hand missing from this frame
                rows.append(np.full(len(self._robot_names[hand]), np.nan))

    @property
    def n_frames(self) -> int:
        return len(self._t)

    def to_clip(self) -> Clip:
        n = len(self._t)
        meta: dict[str, Any] = {
            "source": "b2h-robot run (record sink)",
            "status_names": list(STATUS_NAMES),
            "units": {"t_s": "s", "t_in_s": "s (monotonic)", "robot_*": "rad"},
        }
        extra: dict[str, np.ndarray] = {
            "t_s": np.asarray(self._t, dtype=np.float64),
            "t_in_s": np.asarray(self._t_in, dtype=np.float64),
            "seq": np.asarray(self._seq, dtype=np.int64),
            "status": np.asarray(self._status, dtype=np.int8),
            "unfamiliarity": np.asarray(self._unfamiliarity, dtype=np.float32),
        }
        for hand, rows in self._robot.items():
            extra[f"robot_{hand}"] = np.stack(rows) if rows else np.zeros((0, len(self._robot_names[hand])))
            meta[f"robot_{hand}"] = list(self._robot_names[hand])
        arms = np.stack(self._arms) if n else np.zeros((0, 6, 3), np.float32)
        hands = np.stack(self._hands) if n else np.zeros((0, 2, 16, 3), np.float32)
        return Clip(fps=self.fps, arms=arms, hands=hands, meta=meta, extra=extra)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if not self._t:  # a run refused as it opened (a port taken, a bus unplugged) must not replace a recording
            self._made.remove_if_empty()
            return
        self._written = save_clip(self.to_clip(), self.path)

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {"frames": len(self._t), "robot_hands": sorted(self._robot)}
        if self._written is not None:
            out["path"] = str(self._written)
        elif self._closed:
            out["not_written"] = NOTHING_RECORDED
        return out


def from_uri(uri: str) -> Sink:
    """``record:PATH?hands=NAME,NAME`` (``PATH.mcap``: an MCAP file of ROS 2 messages)."""
    p = parse_uri(uri, "record", {"hands": (str, ""), "hand": (str, "")})
    if not p.rest:
        raise UriError(f"{uri}: record needs a file path, e.g. record:out.npz")
    for key in ("hands", "hand"):
        raw = p.params[key]
        if raw and not any(h.strip() for h in raw.split(",")):  # 'hands=,,' names no hand: a slip, not "none"
            raise UriError(f"{uri}: parameter {key!r} names no hand, got {raw!r}; leave it out or give a profile name")
    names = [h.strip() for h in (p.params["hands"] + "," + p.params["hand"]).split(",") if h.strip()]
    profiles: dict = {}
    if names:
        from b2h_robot.profiles import load_hand_profile
        from b2h_robot.retarget.pipeline import check_one_profile_per_name

        loaded = [(h, load_hand_profile(h)) for h in names]  # a clear error now for an unknown profile
        try:  # a name or a file path; recorded under the profile's name (robot_<name>), as the node sends it
            profiles = check_one_profile_per_name(loaded)
        except ValueError as e:
            raise UriError(f"{uri}: {e}") from None
    hands = tuple(profiles)
    if Path(p.rest).suffix.lower() not in (".npz", ".mcap"):
        raise UriError(f"{uri}: a record path ends in .npz (a clip) or .mcap (ROS 2 messages), got {p.rest!r}")
    if Path(p.rest).suffix.lower() == ".mcap":
        from b2h_robot.sinks.record_mcap import McapRecordSink

        sink: Sink = McapRecordSink(p.rest, hands=hands)
    else:
        sink = RecordSink(p.rest, hands=hands)
    sink.hand_profiles = profiles  # type: ignore[attr-defined]  # the files given by path: the node retargets these
    return sink
