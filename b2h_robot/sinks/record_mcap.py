"""``record:PATH.mcap[?hands=...]``: every node frame as ROS 2 messages in an MCAP file (Foxglove, ros2 bag).

Topics, frames and message types: :mod:`b2h_robot.formats.ros2_bag`.  The file is written by ``mcap``'s ``Writer``
(profile ``ros2``, ``ros2msg`` schemas, ``cdr`` channels, zstd-compressed chunks); the messages are CDR-encoded by
:mod:`b2h_robot.formats.ros2_cdr` (the same bytes as ``mcap-ros2-support``'s encoder, whose per-field Python
calls cost about 1 ms a tick for the ``/tf`` tree).  Stamps
and log times are the wall clock when the node opened the sink plus the frame's node time ``t_s``, so a
recording plays at the speed it was made.  The robot hands recorded are those the node retargets for any
sink, plus the ``hands=`` list (as the ``.npz`` recorder does).  The file is created at the first frame (a run
refused as it opens leaves a recording already at the path as it was) and finished (summary, index) on
:meth:`close`, also on SIGINT / SIGTERM through the node's shutdown.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from b2h_robot.common.paths import CreatedFolders
from b2h_robot.formats import ros2_bag as bag
from b2h_robot.formats import ros2_cdr as cdr
from b2h_robot.sinks.base import NodeFrame, Sink
from b2h_robot.sinks.record import NOTHING_RECORDED

METRICS_EVERY_S = 1.0
_LEVEL = {"ok": 0, "warmup": 1, "resuming": 1, "stalled": 2}  # DiagnosticStatus OK / WARN / ERROR


def available() -> bool:
    """Whether the mcap library the recorder writes with (extra ``mcap``) is installed."""
    try:
        import mcap.writer  # noqa: F401
    except ImportError:
        return False
    return True


def _flatten(d: dict[str, Any], prefix: str = "") -> list[dict[str, str]]:
    out = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out += _flatten(v, key + ".")
        else:
            out.append({"key": key, "value": str(v)})
    return out


#: Messages are written in zstd-compressed chunks of this many bytes (uncompressed): what a crash (the node killed,
#: the power cut) can lose is the chunk not yet written, about 0.2 s of a 60 Hz recording with two robot hands;
#: the chunks before it stay readable (``formats.ros2_bag.read_mcap_motion(..., partial=True)`` reads up to the
#: cut).  The writer's
#: default, 1 MiB, would put seconds at risk.
CHUNK_BYTES = 64 * 1024


class McapRecordSink(Sink):
    def __init__(self, path: str | Path, *, hands: tuple[str, ...] = (), fps: float = 60.0) -> None:
        self.path = Path(path)
        if self.path.suffix.lower() != ".mcap":
            raise ValueError(f"record: {str(self.path)!r}: an MCAP recording needs a path ending in .mcap")
        self.hands = tuple(hands)
        self.hand = self.hands[0] if len(self.hands) == 1 else None
        self.name = f"record:{self.path}"
        self.fps = float(fps)
        self._writer = None
        self._file = None
        self._schemas: dict[str, int] = {}  # datatype -> schema id
        self._channels: dict[str, int] = {}  # topic -> channel id
        self._t0_ns = 0
        self._node_metrics: Callable[[], dict[str, Any]] | None = None
        self._next_metrics_t_s = 0.0
        self._last_t_ns = 0
        self._n = {"frames": 0, "messages": 0}
        self._hands_seen: set[str] = set()
        self._opened = False
        self._made = CreatedFolders()  # the folders open() made for the path: removed again if nothing is recorded
        self._closed = False

    def set_rate(self, rate_hz: float) -> None:
        self.fps = float(rate_hz)

    def bind_node_metrics(self, fn: Callable[[], dict[str, Any]]) -> None:
        """The node hands over its ``metrics_dict`` so they go into the recording once a second and at the end."""
        self._node_metrics = fn

    def output_paths(self) -> list[tuple[str, Path]]:
        """The files this sink writes, ``(what, path)``: checked against the run's inputs and other outputs."""
        return [(self.name, self.path)]

    def open(self) -> None:
        """Checks the libraries and the path now; the file is created at the first frame, so that a run refused as
        it opens (a port taken, a bus unplugged) leaves a recording already at the path as it was."""
        if self._opened:
            return
        try:
            import mcap.writer  # noqa: F401
        except ImportError as e:
            raise ImportError(f"record:{self.path}: MCAP recordings need the mcap libraries: {bag.EXTRA_HINT}") from e
        self._made.check_output_path(self.path, self.name)
        self._t0_ns = time.time_ns()
        self._opened = True

    def _start(self) -> None:
        from mcap.well_known import SchemaEncoding
        from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, Writer

        self._file = self.path.open("wb")
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library=f"{LIBRARY_IDENTIFIER}; b2h-robot record sink")
        for dt in (bag.TF_MESSAGE, bag.JOINT_STATE, bag.DIAGNOSTIC_ARRAY):
            self._schemas[dt] = self._writer.register_schema(dt, SchemaEncoding.ROS2, bag.msgdef(dt).encode())
        self._writer.add_metadata(bag.METADATA_NAME, {"fps": f"{self.fps:g}", "writer": "b2h-robot record sink"})

    def _put(self, topic: str, datatype: str, data: bytes, t_ns: int, seq: int) -> None:
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channels[topic] = self._writer.register_channel(topic, bag.MESSAGE_ENCODING,
                                                                            self._schemas[datatype])  # fmt: skip
        self._writer.add_message(channel, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)
        self._n["messages"] += 1

    def write(self, frame: NodeFrame) -> None:
        if self._closed:
            raise RuntimeError(f"{self.name}: write() after close()")
        if self._writer is None:
            self.open()
            self._start()
        t_ns = self._t0_ns + int(round(frame.t_s * 1e9))
        t_ns = max(t_ns, self._last_t_ns)
        self._last_t_ns = t_ns
        seq = int(frame.seq)
        q = bag.frame_quaternions(frame.arms_aa, frame.hands_aa)
        self._put(bag.TOPIC_TF, bag.TF_MESSAGE, bag.TF_ENCODER.encode(q, t_ns), t_ns, seq)
        for hand, cmd in frame.robot.items():
            self._hands_seen.add(hand)
            # the header stamp is the command's own time, the node tick the safety stage capped its step at (as
            # the ROS 2 sink stamps it): position steps over stamp steps stay within the hand's velocity caps; the
            # log time is the frame's, as every topic's, so that a reader pairs it with the frame's /tf
            cmd_ns = self._t0_ns + int(round(float(cmd.t_s) * 1e9))
            js = cdr.joint_state(cmd_ns, cmd.joint_names, cmd.q_rad)
            self._put(bag.joint_state_topic(hand), bag.JOINT_STATE, js, t_ns, seq)
        status = [
            {
                "level": _LEVEL.get(frame.status, 1),
                "name": "b2h_robot: node",
                "message": frame.status,
                "hardware_id": "",
                "values": [{"key": "seq", "value": str(seq)}, {"key": "t_s", "value": f"{frame.t_s:.6f}"}],
            }
        ]
        if self._node_metrics is not None and frame.t_s >= self._next_metrics_t_s:
            self._next_metrics_t_s = frame.t_s + METRICS_EVERY_S
            status.append(self._metrics_status())
        self._put(bag.TOPIC_METRICS, bag.DIAGNOSTIC_ARRAY, cdr.diagnostic_array(t_ns, status), t_ns, seq)
        self._n["frames"] += 1

    def _metrics_status(self) -> dict[str, Any]:
        m = dict(self._node_metrics())
        m.pop("sinks", None)  # every sink's own figures stay in --metrics-out
        return {"level": 0, "name": "b2h_robot: metrics", "message": "", "hardware_id": "", "values": _flatten(m)}

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._writer is None:
            self._made.remove_if_empty()
            return
        try:  # the last metrics message is extra: if it fails, the recording is still finished (its summary and
            if self._node_metrics is not None and self._n["frames"]:  # index written), then the error is raised
                msg = cdr.diagnostic_array(self._last_t_ns, [self._metrics_status()])
                self._put(bag.TOPIC_METRICS, bag.DIAGNOSTIC_ARRAY, msg, self._last_t_ns, self._n["frames"])
        finally:
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {**self._n, "robot_hands": sorted(self._hands_seen)}
        if self._writer is not None:
            out["path"] = str(self.path)
        elif self._closed:
            out["not_written"] = NOTHING_RECORDED
        return out
