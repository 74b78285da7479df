"""Recordings as MCAP files of ROS 2 messages (profile ``ros2``, message encoding ``cdr``, schemas ``ros2msg``).

Foxglove opens these files directly and ``ros2 bag info / play`` reads them (rosbag2's MCAP storage plugin);
they are written by the recorder (``record:PATH.mcap``, :mod:`b2h_robot.sinks.record_mcap`: the ``mcap`` library,
extra ``mcap``, with the messages CDR-encoded by :mod:`.ros2_cdr`) and read back here (``replay:PATH.mcap``, with
``mcap-ros2-support``'s decoder).

Topics (one message per node tick unless said otherwise; every message of a tick has the same log time, and every
header stamp is it but a ``joint_states`` one, which is the node tick the safety stage capped that command at, as
the ROS 2 sink stamps it):

=====================================  ==============================  ===============================================
topic                                  type                            content
=====================================  ==============================  ===============================================
``/tf``                                ``tf2_msgs/msg/TFMessage``      the input arms and the predicted human hands as a
                                                                       tree of frames (below), shown by Foxglove's 3D
                                                                       panel as a skeleton
``/b2h/<hand profile>/joint_states``   ``sensor_msgs/msg/JointState``  the robot hand's commanded joints after the
                                                                       safety stage: the profile's joint names, rad
                                                                       (as the ROS 2 sink publishes them)
``/b2h/metrics``                       ``diagnostic_msgs/msg/          the node's status per tick and its metrics
                                       DiagnosticArray``               (latency quantiles, counters) once a second
=====================================  ==============================  ===============================================

The frame tree: ``world`` (Z up, as ROS) -> ``spine3`` (the canonical body frame, +Y up, facing +Z, turned
upright and put at a standing adult's chest height) -> ``left_collar`` -> ``left_shoulder`` -> ``left_elbow``
-> ``left_wrist`` -> ``left_index1`` -> ``left_index2`` -> ``left_index3`` -> ``left_index_tip`` (every finger,
both sides, and ``neck`` -> ``head``).  Each transform is a joint's rest offset from its parent (translation,
m) and its local rotation (the canonical axis-angle as a quaternion), so the recording holds the node's input
arms and predicted hands exactly.  The file's metadata record ``b2h`` holds ``fps`` (the node's tick rate).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.formats.clip import Clip, ClipFormatError, check_fps
from b2h_robot.formats.ros2_cdr import TfEncoder, split_stamp
from b2h_robot.skeleton.body import BODY_POINTS, arm_fk
from b2h_robot.skeleton.hand import HAND_PARENTS, hand_fk, rest_joint_positions
from b2h_robot.skeleton.joints import ARM_JOINTS, FINGERS, FINGERTIP_KEYPOINTS, HAND_JOINTS, HANDS
from b2h_robot.skeleton.rotations import aa_to_quat, quat_to_aa

EXTRA_HINT = "pip install 'b2h-robot[mcap]'"
TOPIC_TF = "/tf"
TOPIC_METRICS = "/b2h/metrics"
WORLD_FRAME = "world"
ROOT_FRAME = "spine3"
ROOT_HEIGHT_M = 1.25
METADATA_NAME = "b2h"
MESSAGE_ENCODING = "cdr"  # MCAP's well-known name for ROS 2 messages in CDR


def joint_state_topic(hand: str) -> str:
    return f"/b2h/{hand}/joint_states"


# ------------------------------------------------------------------------------------------ message definitions
_SEP = "=" * 80
_DEFS = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "sensor_msgs/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
    ),
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Transform": "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n",
    "geometry_msgs/TransformStamped": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"
    ),
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/DiagnosticStatus": (
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\ndiagnostic_msgs/KeyValue[] values\n"
    ),
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\ndiagnostic_msgs/DiagnosticStatus[] status\n",
}
_DEPS = {
    "sensor_msgs/JointState": ("std_msgs/Header", "builtin_interfaces/Time"),
    "tf2_msgs/TFMessage": (
        "geometry_msgs/TransformStamped", "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Transform",
        "geometry_msgs/Vector3", "geometry_msgs/Quaternion",
    ),
    "diagnostic_msgs/DiagnosticArray": (
        "std_msgs/Header", "builtin_interfaces/Time", "diagnostic_msgs/DiagnosticStatus", "diagnostic_msgs/KeyValue",
    ),
}  # fmt: skip
JOINT_STATE = "sensor_msgs/msg/JointState"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
DIAGNOSTIC_ARRAY = "diagnostic_msgs/msg/DiagnosticArray"


def msgdef(datatype: str) -> str:
    """The ``ros2msg`` schema text of ``pkg/msg/Type``: its definition, then each dependency after a separator."""
    short = datatype.replace("/msg/", "/")
    parts = [_DEFS[short]] + [f"{_SEP}\nMSG: {d}\n{_DEFS[d]}" for d in _DEPS[short]]
    return "\n".join(parts)


# ------------------------------------------------------------------------------------------ the frame tree
@dataclass(frozen=True)
class FrameTree:
    """Parent and rest translation of every frame; ``rot_index[k]`` says where frame k's rotation comes from."""

    parents: tuple[str, ...]
    children: tuple[str, ...]
    translations_m: np.ndarray  # (n, 3)
    # rotation source per frame: ("arm", i), ("hand", side, j) or ("none",)
    sources: tuple[tuple, ...]


def _build_tree() -> FrameTree:
    rest, _ = arm_fk(np.zeros((len(ARM_JOINTS), 3)))
    pos = {n: rest[i] for i, n in enumerate(BODY_POINTS)}
    parents, children, trans, src = [], [], [], []

    def add(parent: str, child: str, t, s: tuple) -> None:
        parents.append(parent)
        children.append(child)
        trans.append(np.asarray(t, dtype=np.float64))
        src.append(s)

    add(WORLD_FRAME, ROOT_FRAME, (0.0, 0.0, ROOT_HEIGHT_M), ("root",))
    add(ROOT_FRAME, "neck", pos["neck"] - pos["spine3"], ("none",))
    add("neck", "head", pos["head"] - pos["neck"], ("none",))
    for side_i, side in enumerate(HANDS):
        chain = [ROOT_FRAME] + [f"{side}_{j}" for j in ("collar", "shoulder", "elbow", "wrist")]
        for k in range(4):
            src_k = ("arm", ARM_JOINTS.index(chain[k + 1])) if k < 3 else ("hand", side_i, 0)
            add(chain[k], chain[k + 1], pos[chain[k + 1]] - pos[chain[k]], src_k)
        hrest = rest_joint_positions(side_i)
        kp_rest, _ = hand_fk(np.zeros((len(HAND_JOINTS), 3)), side_i)
        for j in range(1, len(HAND_JOINTS)):
            p = int(HAND_PARENTS[j])
            parent = f"{side}_{HAND_JOINTS[p]}"
            add(parent, f"{side}_{HAND_JOINTS[j]}", hrest[j] - hrest[p], ("hand", side_i, j))
        for f, kp in zip(FINGERS, FINGERTIP_KEYPOINTS, strict=True):
            last = HAND_JOINTS.index(f"{f}3")
            add(f"{side}_{f}3", f"{side}_{f}_tip", kp_rest[kp] - hrest[last], ("none",))
    return FrameTree(tuple(parents), tuple(children), np.stack(trans), tuple(src))


FRAME_TREE = _build_tree()
# canonical (+Y up, facing +Z) -> the world frame (+Z up, as ROS and Foxglove draw it; the body faces -Y, its
# left is +X, as in the MuJoCo scenes): R_x(+90 deg)
_ROOT_QUAT = np.array([np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)])


def _frame_rotation_index(tree: FrameTree) -> np.ndarray:
    """Per frame of ``tree``, its row in :func:`frame_quaternions`' stack: the 6 arm joints, the 2 x 16 hand
    joints, the identity (``none``) and the world-to-body turn (``root``)."""
    n_arm, n_hand = len(ARM_JOINTS), len(HAND_JOINTS)
    row = {"none": n_arm + 2 * n_hand, "root": n_arm + 2 * n_hand + 1}
    idx = []
    for s in tree.sources:
        if s[0] == "arm":
            idx.append(s[1])
        elif s[0] == "hand":
            idx.append(n_arm + n_hand * s[1] + s[2])
        else:
            idx.append(row[s[0]])
    return np.asarray(idx)


_ROTATION_INDEX = _frame_rotation_index(FRAME_TREE)
_FIXED_ROTATIONS = np.stack([np.array([0.0, 0.0, 0.0, 1.0]), _ROOT_QUAT])


def frame_quaternions(arms_aa: np.ndarray, hands_aa: np.ndarray) -> np.ndarray:
    """(n_frames_in_tree, 4) quaternions (x, y, z, w) of every frame of :data:`FRAME_TREE` for one pose."""
    arms_q = aa_to_quat(np.asarray(arms_aa, dtype=np.float64))
    hands_q = aa_to_quat(np.asarray(hands_aa, dtype=np.float64))
    stack = np.concatenate([arms_q.reshape(-1, 4), hands_q.reshape(-1, 4), _FIXED_ROTATIONS])
    return stack[_ROTATION_INDEX]


#: the ``/tf`` message of :data:`FRAME_TREE` from a template (the recorder writes it; the reader takes the
#: quaternions back out of messages with exactly that layout)
TF_ENCODER = TfEncoder(FRAME_TREE.parents, FRAME_TREE.children, FRAME_TREE.translations_m)
N_POSE_FRAMES = len(ARM_JOINTS) + 2 * len(HAND_JOINTS)
#: the frame of :data:`FRAME_TREE` of each pose joint, in :func:`frame_quaternions`' stack order: the 6 arm joints,
#: then the 2 x 16 hand joints (the inverse of ``_ROTATION_INDEX`` on those rows)
_POSE_ROWS = np.array([int(np.flatnonzero(_ROTATION_INDEX == r)[0]) for r in range(N_POSE_FRAMES)])
_CHILD_INDEX = {c: k for k, c in enumerate(FRAME_TREE.children)}


def tf_message(arms_aa: np.ndarray, hands_aa: np.ndarray, t_ns: int) -> dict[str, Any]:
    """A ``tf2_msgs/TFMessage`` (as a dict for the CDR encoder) of the whole tree for one pose."""
    q = frame_quaternions(arms_aa, hands_aa)
    sec, nanosec = split_stamp(t_ns)
    st = {"sec": sec, "nanosec": nanosec}
    tr = FRAME_TREE.translations_m
    return {
        "transforms": [
            {
                "header": {"stamp": st, "frame_id": parent},
                "child_frame_id": child,
                "transform": {
                    "translation": {"x": float(tr[k, 0]), "y": float(tr[k, 1]), "z": float(tr[k, 2])},
                    "rotation": {"x": float(q[k, 0]), "y": float(q[k, 1]), "z": float(q[k, 2]), "w": float(q[k, 3])},
                },
            }
            for k, (parent, child) in enumerate(zip(FRAME_TREE.parents, FRAME_TREE.children, strict=True))
        ]
    }


def pose_rotations(transforms: list[tuple[str, np.ndarray]]) -> tuple[np.ndarray, int]:
    """(child frame, quaternion (x, y, z, w)) pairs -> the quaternions of :data:`FRAME_TREE`'s pose frames
    (``(N_POSE_FRAMES, 4)``: the arm joints, then both hands'; identity where missing) and how many were found."""
    q = np.zeros((len(FRAME_TREE.children), 4))
    q[:, 3] = 1.0
    seen = np.zeros(len(FRAME_TREE.children), dtype=bool)
    for child, quat in transforms:
        k = _CHILD_INDEX.get(child)
        if k is not None:
            q[k] = quat
            seen[k] = True
    return q[_POSE_ROWS], int(seen[_POSE_ROWS].sum())


def poses_from_rotations(rotations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose-frame quaternions ``(T, N_POSE_FRAMES, 4)`` (:func:`pose_rotations`' order) -> (arms_aa (T, 6, 3),
    hands_aa (T, 2, 16, 3)), in one conversion."""
    aa = quat_to_aa(np.asarray(rotations, dtype=np.float64))
    n_arm = len(ARM_JOINTS)
    return aa[:, :n_arm], aa[:, n_arm:].reshape(len(aa), 2, len(HAND_JOINTS), 3)


# ------------------------------------------------------------------------------------------ reading
def _mcap_reader():
    try:
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory
    except ImportError as e:
        raise ImportError(f"reading .mcap recordings needs the mcap libraries: {EXTRA_HINT}") from e
    return make_reader, DecoderFactory


def read_mcap_motion(path: str | Path, *, partial: bool = False) -> Clip:
    """The input arms and predicted hands of a recording (its ``/tf`` messages) as a clip at the recorded rate.

    ``extra["t_s"]`` holds each pose's stamp relative to the first (s) and every recorded hand's commands are
    in ``extra["robot_<hand>"]`` (rad) with their joint names in ``meta``, as in a ``.npz`` recording.  A recording
    cut off (the node killed, the disk full) has no summary at its end and a half-written last record, and one
    damaged inside stops at the damage: such a file is refused (ClipFormatError naming the file and how many poses
    precede the damage) unless ``partial``, which reads it from its start up to the damage, ``meta["truncated"]``
    saying so (callers warn with :func:`truncation_warning`).
    """
    path = Path(path)
    make_reader, DecoderFactory = _mcap_reader()
    _check_mcap_magic(path)
    try:
        with path.open("rb") as f:
            reader = make_reader(f)
            fps = None
            for rec in reader.iter_metadata():
                if rec.name == METADATA_NAME and "fps" in rec.metadata:
                    fps = _metadata_fps(path, rec.metadata["fps"])
            return _motion_clip(path, reader.iter_messages(), fps, DecoderFactory())
    except ClipFormatError:
        raise
    except OSError as e:
        if not path.is_file():
            raise ClipFormatError(f"{path}: file not found" if not path.exists() else f"{path}: not a file") from None
        first_error = f"{type(e).__name__}: {e}"
    except Exception as e:  # the mcap reader's errors: truncated file, bad magic, bad CRC, bad CDR
        first_error = f"{type(e).__name__}: {e}"
    found: dict[str, Any] = {}
    try:
        with path.open("rb") as f:
            clip = _motion_clip(path, _records_up_to_a_cut(f, found, path), None, DecoderFactory(), found)
    except Exception:  # noqa: BLE001 - not even its start is a b2h-robot recording: the first reader's words
        clip = None
    if clip is None and found.get("cut") and found.get("fps") is not None:  # our recording, damaged before a pose
        raise ClipFormatError(
            f"{path}: a truncated or damaged MCAP recording: no whole pose before the damage ({found['cut']})"
        )
    if clip is None or "truncated" not in clip.meta:
        raise ClipFormatError(f"{path}: not a readable MCAP recording ({first_error})") from None
    if not partial:
        n, span = clip.n_frames, float(clip.extra["t_s"][-1])
        raise ClipFormatError(
            f"{path}: a truncated or damaged MCAP recording: only its first {n} poses ({span:.2f} s) are readable, "
            f"then a damaged record ({found.get('cut')}); the rest is lost. 'b2h-robot convert --partial' converts "
            f"those {n} poses; replay: and show read them with a warning"
        )
    return clip


def truncation_warning(path: str | Path, clip: Clip) -> str | None:
    """The warning line for a clip :func:`read_mcap_motion` read ``partial`` from the damaged ``.mcap`` at ``path``
    (None for any other clip, a clip converted from such a file included: its ``meta`` keeps the note)."""
    note = clip.meta.get("truncated")
    if not note or Path(path).suffix.lower() != ".mcap":
        return None
    return f"warning: {path}: a truncated or damaged MCAP recording, {clip.n_frames} poses recovered: {note}"


#: the first bytes of every MCAP file (the specification's magic: 0x89, "MCAP", the major version "0", CR, LF)
MCAP_MAGIC = b"\x89MCAP0\r\n"


def _check_mcap_magic(path: Path) -> None:
    """ClipFormatError, in words, for a file that is not MCAP at all (empty, or another kind of file named
    ``.mcap``), before the mcap reader's own errors (``EndOfFile``, ``unpack requires a buffer``)."""
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
    except OSError:
        return  # a missing file or a folder: the reader's path below names it
    if not head:
        raise ClipFormatError(f"{path}: an empty file, not an MCAP recording")
    if head != MCAP_MAGIC[: len(head)]:
        raise ClipFormatError(f"{path}: not an MCAP file (it starts with {head!r}, an MCAP file with "
                              f"{MCAP_MAGIC!r})")  # fmt: skip
    if len(head) < len(MCAP_MAGIC):
        raise ClipFormatError(f"{path}: a truncated MCAP file ({len(head)} bytes, not even its magic)")


def _metadata_fps(path: Path, value: Any) -> float:
    try:
        fps: Any = float(value)
    except (TypeError, ValueError):
        fps = value  # check_fps names it
    return check_fps(fps, str(path), f"metadata record {METADATA_NAME!r} key 'fps'")


def _records_up_to_a_cut(f: Any, found: dict[str, Any], path: Path) -> Any:
    """Messages ``(schema, channel, message)`` of an MCAP stream read record by record from its start, until its
    end or the first damaged record (``found["cut"]`` then says what stopped it); ``found["fps"]``: the recorded
    rate from its metadata record."""
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, Any] = {}
    channels: dict[int, Any] = {}
    records = iter(StreamReader(f).records)
    while True:
        try:
            rec = next(records)
        except StopIteration:
            return
        except Exception as e:  # noqa: BLE001 - the cut: a record that ends early or was half written
            found["cut"] = type(e).__name__ + (f": {e}" if str(e) else "")
            return
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
        elif isinstance(rec, Metadata) and rec.name == METADATA_NAME and "fps" in rec.metadata:
            found["fps"] = _metadata_fps(path, rec.metadata["fps"])
        elif isinstance(rec, Message) and rec.channel_id in channels:
            ch = channels[rec.channel_id]
            yield schemas.get(ch.schema_id), ch, rec


def _motion_clip(path: Path, messages: Any, fps: float | None, factory: Any, found: dict[str, Any] | None = None
                 ) -> Clip:  # fmt: skip
    """The clip of MCAP ``messages`` ``(schema, channel, message)``, decoded with ``factory``'s decoders where
    needed: a ``/tf`` message laid out as the recorder writes it gives its quaternions directly
    (:meth:`~b2h_robot.formats.ros2_cdr.TfEncoder.rotations_of`), any other is decoded field by field; topics the
    clip does not hold are not decoded.  ``found``: what :func:`_records_up_to_a_cut` learnt (rate, cut)."""
    t_ns, rotations = [], []
    robot: dict[str, list[tuple[int, np.ndarray]]] = {}
    names: dict[str, list[str]] = {}
    decoders: dict[int, Any] = {}

    topics: set[str] = set()

    def decoded(schema: Any, channel: Any, message: Any, datatype: str) -> Any:
        dec = decoders.get(channel.id)
        if dec is None:
            name = getattr(schema, "name", None)
            same = isinstance(name, str) and name.replace("/msg/", "/") == datatype.replace("/msg/", "/")
            if channel.message_encoding != MESSAGE_ENCODING or not same:  # another tool's topic of that name
                what = f"{name} messages" if name else "messages without a schema"
                raise ClipFormatError(
                    f"{path}: topic {channel.topic} holds {what} encoded {channel.message_encoding!r}; a b2h-robot "
                    f"recording has {datatype} there, encoded {MESSAGE_ENCODING!r} (ROS 2): not a b2h-robot recording"
                )
            dec = decoders[channel.id] = factory.decoder_for(channel.message_encoding, schema)
        return dec(message.data)

    for schema, channel, message in messages:
        topics.add(channel.topic)
        if channel.topic == TOPIC_TF:
            q = TF_ENCODER.rotations_of(message.data) if channel.message_encoding == MESSAGE_ENCODING else None
            if q is not None:
                q, n_found = q[_POSE_ROWS], N_POSE_FRAMES
            else:
                msg = decoded(schema, channel, message, TF_MESSAGE)
                pairs = [
                    (tr.child_frame_id, np.array([tr.transform.rotation.x, tr.transform.rotation.y,
                                                  tr.transform.rotation.z, tr.transform.rotation.w]))
                    for tr in msg.transforms
                ]  # fmt: skip
                q, n_found = pose_rotations(pairs)
            if n_found != N_POSE_FRAMES:
                raise ClipFormatError(
                    f"{path}: a /tf message at log time {message.log_time} ns holds {n_found} of the "
                    f"{N_POSE_FRAMES} arm and hand frames; not a b2h-robot recording"
                )
            t_ns.append(message.log_time)
            rotations.append(q)
        elif channel.topic.startswith("/b2h/") and channel.topic.endswith("/joint_states"):
            msg = decoded(schema, channel, message, JOINT_STATE)
            hand = channel.topic[len("/b2h/") : -len("/joint_states")]
            names.setdefault(hand, list(msg.name))
            robot.setdefault(hand, []).append((message.log_time, np.array(msg.position, dtype=np.float64)))
    cut = None
    if found is not None:
        fps = found.get("fps", fps)
        cut = found.get("cut")
    if not t_ns:
        held = f"its topics: {', '.join(sorted(topics))}" if topics else "it holds no messages"
        raise ClipFormatError(f"{path}: no {TOPIC_TF} messages (input arms) in this MCAP file ({held}); "
                              f"not a b2h-robot recording")  # fmt: skip
    order = np.argsort(np.array(t_ns), kind="stable")
    t = (np.array(t_ns)[order] - min(t_ns)) / 1e9
    if fps is None:
        dt = np.diff(t)
        fps = 1.0 / float(np.median(dt)) if len(dt) and np.median(dt) > 0 else 30.0
        fps = check_fps(fps, str(path), f"the frame rate of the {TOPIC_TF} stamps (no {METADATA_NAME!r} metadata)")
    extra: dict[str, np.ndarray] = {"t_s": t}
    meta: dict[str, Any] = {"source": f"{path.name} (MCAP recording)", "units": {"t_s": "s", "robot_*": "rad"},
                            "original_skeleton": f"canonical (the {TOPIC_TF} frame tree of b2h-robot's recorder)"}
    if cut is not None:
        meta["truncated"] = (f"the file ends in a damaged record after {len(t_ns)} poses ({float(t[-1]):.2f} s; "
                             f"{cut}); read up to it")
    by_time = {tn: i for i, tn in enumerate(np.array(t_ns)[order])}
    for hand, rows in robot.items():
        q = np.full((len(t), len(names[hand])), np.nan)
        for tn, pos in rows:
            i = by_time.get(tn)
            if i is not None and pos.shape == (q.shape[1],):
                q[i] = pos
        extra[f"robot_{hand}"] = q
        meta[f"robot_{hand}"] = names[hand]
    arms, hands = poses_from_rotations(np.stack(rotations)[order])
    return Clip(
        fps=fps,
        arms=arms.astype(np.float32),
        hands=hands.astype(np.float32),
        meta=meta,
        extra=extra,
    )
