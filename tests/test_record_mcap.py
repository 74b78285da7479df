"""record:PATH.mcap: ROS 2 messages in MCAP, read back by an independent reader (rosbags) and by replay:PATH.mcap."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="the [mcap] extra (mcap, mcap-ros2-support) is not installed")
rosbags_hl = pytest.importorskip("rosbags.highlevel", reason="rosbags (dev extra) is not installed")

from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.formats.clip import ClipFormatError, load_clip  # noqa: E402
from b2h_robot.formats.reader import read_motion  # noqa: E402
from b2h_robot.formats.ros2_bag import FRAME_TREE, joint_state_topic  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.sinks.record_mcap import McapRecordSink  # noqa: E402
from b2h_robot.sinks.registry import make_sink  # noqa: E402
from b2h_robot.skeleton.joints import ARM_JOINTS, HAND_JOINTS, HANDS  # noqa: E402
from b2h_robot.skeleton.rotations import quat_to_aa  # noqa: E402


def _record(tmp_path: Path, clip: str) -> tuple[Path, Path]:
    """The node on a replayed clip with both recorders side by side (the .npz one is the reference)."""
    mcap, npz = tmp_path / "rec.mcap", tmp_path / "rec.npz"
    hands = "hands=leap_right,gripper_sts3215"
    rc = main(["run", "--source", f"replay:{clip}?speed=0", "--sink", f"record:{mcap}?{hands}",
               "--sink", f"record:{npz}?{hands}", "--rate", "30", "--log-level", "error"])  # fmt: skip
    assert rc == 0
    return mcap, npz


def _quat(r):
    return np.array([r.x, r.y, r.z, r.w])


def test_rosbags_reads_every_topic_with_the_recorded_values(tmp_path, gesture_clip):
    mcap, npz = _record(tmp_path, gesture_clip)
    ref = load_clip(npz)
    n = ref.n_frames
    leap = load_hand_profile("leap_right")
    with rosbags_hl.AnyReader([mcap]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert conns["/tf"].msgtype == "tf2_msgs/msg/TFMessage"
        assert conns[joint_state_topic("leap_right")].msgtype == "sensor_msgs/msg/JointState"
        assert conns[joint_state_topic("gripper_sts3215")].msgtype == "sensor_msgs/msg/JointState"
        assert conns["/b2h/metrics"].msgtype == "diagnostic_msgs/msg/DiagnosticArray"
        assert conns["/tf"].msgcount == n and conns[joint_state_topic("leap_right")].msgcount == n
        tf, js, diag = [], [], []
        for conn, t_ns, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/tf":
                tf.append((t_ns, msg))
            elif conn.topic == joint_state_topic("leap_right"):
                js.append((t_ns, msg))
            elif conn.topic == "/b2h/metrics":
                diag.append(msg)
    # JointState: the profile's names, the commanded radians (as the ROS 2 sink publishes them); the log time is the
    # frame's (the pose's, the lookahead behind), the stamp the tick the safety stage capped the command at
    stamps = []
    for k, (_, msg) in enumerate(js):
        assert tuple(msg.name) == leap.joint_names
        np.testing.assert_allclose(msg.position, ref.extra["robot_leap_right"][k], atol=1e-12)
        stamps.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
    dt = np.diff([t for t, _ in js]) / 1e9
    np.testing.assert_allclose(dt, 1 / 30, atol=1e-6)
    dt_stamp = np.diff(stamps) / 1e9
    np.testing.assert_allclose(dt_stamp, 1 / 30, atol=1e-6)
    steps = np.abs(np.diff(ref.extra["robot_leap_right"], axis=0))
    assert np.all(steps <= leap.velocity_cap_rad_s * dt_stamp[:, None] * (1 + 1e-6))  # within the caps by the stamps
    # TF: the frame tree (parents, children), the input arms and predicted hands as local rotations
    idx = {c: k for k, c in enumerate(FRAME_TREE.children)}
    for k, (_, msg) in enumerate(tf):
        tr = {t.child_frame_id: t for t in msg.transforms}
        assert len(tr) == len(FRAME_TREE.children)
        assert tr["left_elbow"].header.frame_id == "left_shoulder" and tr["spine3"].header.frame_id == "world"
        assert tr["right_index2"].header.frame_id == "right_index1"
        arms = np.stack([quat_to_aa(_quat(tr[j].transform.rotation)) for j in ARM_JOINTS])
        np.testing.assert_allclose(arms, ref.arms[k], atol=1e-5)
        hands = np.stack([[quat_to_aa(_quat(tr[f"{s}_{j}"].transform.rotation)) for j in HAND_JOINTS] for s in HANDS])
        np.testing.assert_allclose(hands, ref.hands[k], atol=1e-5)
        off = tr["left_elbow"].transform.translation
        np.testing.assert_allclose([off.x, off.y, off.z], FRAME_TREE.translations_m[idx["left_elbow"]])
    # the node's status per tick and its metrics (counters, latency) once a second and at the end
    assert [d.status[0].message for d in diag[:n]] == [ref.meta["status_names"][i] for i in ref.extra["status"]]
    metrics = [s for d in diag for s in d.status if s.name == "b2h_robot: metrics"]
    assert len(metrics) >= 4
    final = {kv.key: kv.value for kv in metrics[-1].values}
    assert int(final["frames_out"]) == n and "latency.tick.p50_ms" in final


def test_file_is_ros2_profile_cdr_with_ros2msg_schemas(tmp_path, gesture_clip):
    from mcap.reader import make_reader

    mcap, _ = _record(tmp_path, gesture_clip)
    with mcap.open("rb") as f:
        r = make_reader(f)
        assert r.get_header().profile == "ros2"
        summary = r.get_summary()
        assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
        assert {s.encoding for s in summary.schemas.values()} == {"ros2msg"}
        assert {s.name for s in summary.schemas.values()} == {
            "tf2_msgs/msg/TFMessage", "sensor_msgs/msg/JointState", "diagnostic_msgs/msg/DiagnosticArray"}  # fmt: skip
        meta = {m.name: m.metadata for m in r.iter_metadata()}
        assert meta["b2h"]["fps"] == "30"


def test_replay_reads_the_recording_back(tmp_path, gesture_clip):
    mcap, npz = _record(tmp_path, gesture_clip)
    ref, back = load_clip(npz), read_motion(mcap)
    assert back.fps == 30 and back.n_frames == ref.n_frames
    np.testing.assert_allclose(back.arms, ref.arms, atol=1e-5)
    np.testing.assert_allclose(back.hands, ref.hands, atol=1e-5)
    np.testing.assert_allclose(back.extra["robot_leap_right"], ref.extra["robot_leap_right"], atol=1e-12)
    # and the node runs on it: replay:PATH.mcap as a source
    out = tmp_path / "again.npz"
    assert main(["run", "--source", f"replay:{mcap}?speed=0", "--sink", f"record:{out}", "--rate", "30",
                 "--log-level", "error"]) == 0  # fmt: skip
    again = load_clip(out)
    assert abs(again.n_frames - ref.n_frames) <= 2
    # every pose the node emits is one of the recorded input poses (the node delays them by its lookahead)
    d = np.abs(again.arms[:, None] - ref.arms[None]).max(axis=(2, 3)).min(axis=1)
    assert d.max() < 1e-4


def test_convert_names_the_recording_skeleton_and_refuses_an_output_that_is_not_a_clip(tmp_path, gesture_clip, capsys):
    mcap, _ = _record(tmp_path, gesture_clip)
    capsys.readouterr()
    assert main(["convert", str(mcap), "--out", str(tmp_path / "take")]) == 0
    out = capsys.readouterr().out
    assert "take.npz" in out and "from skeleton canonical (the /tf frame tree of b2h-robot's recorder)" in out
    for wrong in ("take.bvh", "take.mcap"):  # was written as take.bvh.npz without a word
        assert main(["convert", str(mcap), "--out", str(tmp_path / wrong)]) == 2
        err = capsys.readouterr().err
        assert f"--out {tmp_path / wrong}: convert writes canonical clips (.npz), not {Path(wrong).suffix} files" in err
        assert not list(tmp_path.glob(f"{wrong}*"))


def test_uri_and_errors(tmp_path):
    s = make_sink(f"record:{tmp_path / 'x.mcap'}?hands=leap_left")
    assert isinstance(s, McapRecordSink) and s.hand == "leap_left"
    with pytest.raises(ValueError, match=r"\.mcap"):
        McapRecordSink(tmp_path / "x.bag")
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    with pytest.raises(ClipFormatError, match="bad.mcap"):
        read_motion(bad)
    empty = tmp_path / "empty.mcap"
    s = McapRecordSink(empty)
    s.open()
    s.close()
    assert not empty.exists() and "no file written" in s.metrics()["not_written"]  # no frame, no file
    from mcap.writer import Writer

    with empty.open("wb") as f:  # a valid MCAP file without a /tf message
        w = Writer(f)
        w.start(profile="ros2")
        w.finish()
    with pytest.raises(ClipFormatError, match="no /tf messages"):
        read_motion(empty)


def test_a_recording_cut_off_by_a_crash_is_an_error_unless_partial(tmp_path, gesture_clip, capsys):
    """A node killed mid-run leaves an MCAP without its summary (and a half-written last record): reading it is an
    error naming the file and how many poses precede the cut, as a truncated BVH is; ``partial`` (convert --partial,
    replay:, show) reads the poses before the cut, at the recorded rate, with meta["truncated"] and a warning."""
    mcap, npz = _record(tmp_path, gesture_clip)
    ref = load_clip(npz)
    data = mcap.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) * 2 // 3])  # the summary and a third of the messages gone, mid-record
    with pytest.raises(ClipFormatError, match=r"cut\.mcap: a truncated or damaged MCAP recording: only its first "
                       r"\d+ poses .* the rest is lost") as e:
        read_motion(cut)
    assert "--partial" in str(e.value)
    back = read_motion(cut, partial=True)
    assert "truncated" in back.meta and "read up to it" in back.meta["truncated"]
    assert back.fps == 30 and 0.4 * ref.n_frames < back.n_frames < 0.8 * ref.n_frames
    assert f"only its first {back.n_frames} poses" in str(e.value)
    np.testing.assert_allclose(back.arms, ref.arms[: back.n_frames], atol=1e-5)
    capsys.readouterr()
    # convert: an error (exit 1, nothing written) naming the file; --partial converts the poses before the cut
    out = tmp_path / "cut.npz"
    assert main(["convert", str(cut), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"b2h-robot convert: {cut}: a truncated or damaged MCAP recording" in err and "Traceback" not in err
    assert not out.exists()
    assert main(["convert", str(cut), "--out", str(out), "--partial"]) == 0
    err = capsys.readouterr().err
    assert f"warning: {cut}: a truncated or damaged MCAP recording, {back.n_frames} poses recovered" in err
    assert load_clip(out).n_frames == back.n_frames
    # replay: plays the poses before the cut, with the same warning
    rec = tmp_path / "again.npz"
    assert main(["run", "--source", f"replay:{cut}?speed=0", "--sink", f"record:{rec}", "--rate", "30",
                 "--log-level", "error"]) == 0  # fmt: skip
    assert f"warning: {cut}: a truncated or damaged MCAP recording, {back.n_frames} poses recovered" in (
        capsys.readouterr().err
    )
    # cut before its first whole pose: an error saying so, for partial reads too
    head = tmp_path / "head.mcap"
    head.write_bytes(data[:2000])
    for partial in (False, True):
        with pytest.raises(ClipFormatError, match=r"head\.mcap: a truncated or damaged MCAP recording: no whole pose"):
            read_motion(head, partial=partial)
    # a file that is damaged from its start is still refused, naming the file
    (tmp_path / "junk.mcap").write_bytes(data[:20] + b"\xff" * 200)
    with pytest.raises(ClipFormatError, match="junk.mcap: not a readable MCAP recording"):
        read_motion(tmp_path / "junk.mcap")


def _tf_mcap(path: Path, meta_fps: str | None, dt_s: float, n: int = 5) -> Path:
    """A small MCAP of /tf poses (zero pose) ``dt_s`` apart, with a ``b2h`` metadata ``fps`` unless None."""
    from mcap_ros2.writer import Writer

    from b2h_robot.formats import ros2_bag as bag

    with path.open("wb") as f:
        w = Writer(f)
        schema = w.register_msgdef(bag.TF_MESSAGE, bag.msgdef(bag.TF_MESSAGE))
        if meta_fps is not None:
            w.add_metadata(bag.METADATA_NAME, {"fps": meta_fps})
        for i in range(n):
            t_ns = 1_000_000_000 + int(round(i * dt_s * 1e9))
            msg = bag.tf_message(np.zeros((6, 3)), np.zeros((2, 16, 3)), t_ns)
            w.write_message(bag.TOPIC_TF, schema, msg, log_time=t_ns, publish_time=t_ns, sequence=i)
        w.finish()
    return path


def test_a_tf_tree_written_another_way_is_read_field_by_field_to_the_same_poses(tmp_path):
    """The reader takes the quaternions straight out of /tf messages laid out as the recorder writes them; a message
    of another writer (the transforms in another order, an extra frame) is decoded field by field, to the same
    poses."""
    from mcap_ros2.writer import Writer

    from b2h_robot.formats import ros2_bag as bag

    rng = np.random.default_rng(4)
    poses = [(rng.normal(0, 0.4, (6, 3)), rng.normal(0, 0.4, (2, 16, 3))) for _ in range(6)]
    paths = {}
    for kind in ("recorder", "other"):
        paths[kind] = tmp_path / f"{kind}.mcap"
        with paths[kind].open("wb") as f:
            w = Writer(f)
            schema = w.register_msgdef(bag.TF_MESSAGE, bag.msgdef(bag.TF_MESSAGE))
            w.add_metadata(bag.METADATA_NAME, {"fps": "30"})
            for i, (arms, hands) in enumerate(poses):
                t_ns = 1_000_000_000 + i * 33_333_333
                msg = bag.tf_message(arms, hands, t_ns)
                if kind == "other":
                    extra = {**msg["transforms"][0], "child_frame_id": "camera"}
                    msg = {"transforms": [extra, *msg["transforms"][::-1]]}
                w.write_message(bag.TOPIC_TF, schema, msg, log_time=t_ns, publish_time=t_ns, sequence=i)
            w.finish()
    fast, slow = read_motion(paths["recorder"]), read_motion(paths["other"])
    np.testing.assert_array_equal(fast.arms, slow.arms)
    np.testing.assert_array_equal(fast.hands, slow.hands)
    want = np.stack([a for a, _ in poses])
    np.testing.assert_allclose(fast.arms, want, atol=1e-5)


def test_a_recording_rate_that_is_not_a_plausible_number_names_file_and_field(tmp_path, capsys):
    assert read_motion(_tf_mcap(tmp_path / "ok.mcap", "60", 1 / 60)).fps == 60
    assert read_motion(_tf_mcap(tmp_path / "stamps.mcap", None, 1 / 25)).fps == pytest.approx(25)
    with pytest.raises(ClipFormatError, match=r"thirty\.mcap: metadata record 'b2h' key 'fps' must be a number, "
                       r"got 'thirty'"):  # fmt: skip
        read_motion(_tf_mcap(tmp_path / "thirty.mcap", "thirty", 1 / 30))
    with pytest.raises(ClipFormatError, match=r"huge\.mcap: metadata record 'b2h' key 'fps' must be a plausible "
                       r"frame rate, 1 to 1000 fps, got 1e\+300"):  # fmt: skip
        read_motion(_tf_mcap(tmp_path / "huge.mcap", "1e300", 1 / 30))
    with pytest.raises(ClipFormatError, match=r"dense\.mcap: the frame rate of the /tf stamps \(no 'b2h' metadata\) "
                       r"must be a plausible frame rate, 1 to 1000 fps, got 1e\+06"):  # fmt: skip
        read_motion(_tf_mcap(tmp_path / "dense.mcap", None, 1e-6))
    assert main(["convert", str(tmp_path / "thirty.mcap"), "--out", str(tmp_path / "o.npz")]) == 1
    err = capsys.readouterr().err
    assert "thirty.mcap: metadata record 'b2h' key 'fps' must be a number" in err and "Traceback" not in err


def test_a_file_that_is_not_mcap_is_named_in_words(tmp_path):
    """An empty file, another kind of file named .mcap and a cut-off magic get a sentence (they got the mcap
    reader's own 'EndOfFile: ' and 'unpack requires a buffer of 8 bytes')."""
    cases = {b"": "an empty file, not an MCAP recording", b"hello\n": "not an MCAP file (it starts with b'hello\\n'",
             b"\x89MCA": "a truncated MCAP file (4 bytes, not even its magic)"}
    for k, (data, words) in enumerate(cases.items()):
        f = tmp_path / f"f{k}.mcap"
        f.write_bytes(data)
        with pytest.raises(ClipFormatError) as e:
            read_motion(f)
        assert str(e.value).startswith(f"{f}: ") and words in str(e.value), str(e.value)


def test_a_file_of_another_tool_names_its_topics_and_encodings(tmp_path, capsys):
    """MCAP files written by other tools with the mcap library: JSON topics only, a JSON ``/tf``, a JSON topic named
    like a recorder's joint states.  Each is refused naming what it holds; the JSON ones used to say 'not a readable
    MCAP recording (TypeError: 'NoneType' object is not callable)' (no CDR decoder for them)."""
    import json

    from mcap.well_known import SchemaEncoding
    from mcap.writer import Writer

    def write(name: str, topics: list[str]) -> Path:
        path = tmp_path / name
        with path.open("wb") as f:
            w = Writer(f)
            w.start(profile="", library="another tool")
            sid = w.register_schema("pkg/Thing", SchemaEncoding.JSONSchema, b'{"type": "object"}')
            for topic in topics:
                ch = w.register_channel(topic, "json", sid)
                for k in range(3):
                    w.add_message(ch, log_time=k * 10**8, publish_time=k * 10**8,
                                  data=json.dumps({"k": k, "transforms": []}).encode())  # fmt: skip
            w.finish()
        return path

    cases = {
        write("camera.mcap", ["/imu", "/camera"]): "no /tf messages (input arms) in this MCAP file (its topics: "
                                                   "/camera, /imu); not a b2h-robot recording",
        write("tf.mcap", ["/tf"]): "topic /tf holds pkg/Thing messages encoded 'json'; a b2h-robot recording has "
                                   "tf2_msgs/msg/TFMessage there, encoded 'cdr' (ROS 2)",
        write("js.mcap", ["/b2h/leap/joint_states"]): "topic /b2h/leap/joint_states holds pkg/Thing messages encoded "
                                                      "'json'; a b2h-robot recording has sensor_msgs/msg/JointState",
    }
    for path, words in cases.items():
        with pytest.raises(ClipFormatError) as e:
            read_motion(path)
        assert str(e.value).startswith(f"{path}: ") and words in str(e.value), str(e.value)
        assert main(["convert", str(path), "--out", str(tmp_path / "o.npz")]) == 1
        err = capsys.readouterr().err
        assert words in err and "Traceback" not in err and "NoneType" not in err
        assert not (tmp_path / "o.npz").exists()


def test_a_failing_last_metrics_message_still_finishes_the_recording(tmp_path):
    """Review: if the node's metrics could not be turned into the closing diagnostics message, ``finish()`` was never
    called and the file was left without its summary (unreadable without ``--partial``).  Now the recording is
    finished and the error still raised (the node reports the sink's close as failed)."""
    from b2h_robot.sinks.base import NodeFrame

    sink = McapRecordSink(tmp_path / "m.mcap", fps=30.0)
    broken = {"now": False}

    def metrics() -> dict:
        if broken["now"]:
            raise RuntimeError("metrics gone")
        return {"frames_out": 1}

    sink.bind_node_metrics(metrics)
    sink.open()
    for k in range(20):
        sink.write(NodeFrame(seq=k, t_s=k / 30.0, arms_aa=np.zeros((6, 3)), hands_aa=np.zeros((2, 16, 3)), robot={}))
    broken["now"] = True
    with pytest.raises(RuntimeError, match="metrics gone"):
        sink.close()
    clip = read_motion(tmp_path / "m.mcap")  # whole: no --partial needed
    assert clip.n_frames == 20


def test_joint_state_stamps_are_the_command_times_not_the_pose_times(tmp_path):
    """QA (ROS 2 pass): the recorder stamped each hand command with its frame's pose time, which follows the
    source's clock (a 50 Hz sender: 0.9, 0.905, 0.91 s), while the safety stage caps the step per node tick (60 Hz):
    by those stamps the commands moved up to 1.76 times the caps.  The stamp is now the command's own time."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from b2h_robot.retarget.command import RobotCommand
    from b2h_robot.sinks.base import NodeFrame

    leap = load_hand_profile("leap_right")
    sink = McapRecordSink(tmp_path / "s.mcap", hands=("leap_right",), fps=60.0)
    sink.open()
    for k in range(10):
        cmd = RobotCommand("leap_right", leap.joint_names, leap.rest_rad.copy(), 1.0 + k / 60)
        sink.write(NodeFrame(seq=k, t_s=0.9 + 0.005 * k, arms_aa=np.zeros((6, 3)), hands_aa=np.zeros((2, 16, 3)),
                             robot={"leap_right": cmd}))  # fmt: skip
    sink.close()
    with open(tmp_path / "s.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = [joint_state_topic("leap_right")]
        msgs = [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=topics)]
    stamps = np.array([d.header.stamp.sec * 10**9 + d.header.stamp.nanosec for _, d in msgs], dtype=np.int64)
    np.testing.assert_allclose(np.diff(stamps) / 1e9, 1 / 60, atol=2e-9)
    np.testing.assert_allclose(np.diff([t for t, _ in msgs]) / 1e9, 0.005, atol=2e-9)  # log times: the frames'
    assert read_motion(tmp_path / "s.mcap").extra["robot_leap_right"].shape == (10, leap.n_joints)  # still paired
