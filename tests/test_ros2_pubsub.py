"""ROS 2 over real DDS on loopback: our sink and source against a separate process that uses its
own message definitions (tests/ros2_peer.py), the ros_discovery_info entry, QoS matching rules.

All traffic stays on 127.0.0.1: the module sets CYCLONEDDS_URI to a loopback-only configuration
(multicast off, unicast discovery of 127.0.0.1) before any participant exists, and the peers
inherit it.  A domain id derived from the process id keeps concurrent runs apart.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("cyclonedds", reason="ROS 2 tests need the ros2 extra: pip install 'b2h-robot[ros2]'")

from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.retarget.command import RobotCommand  # noqa: E402
from b2h_robot.ros2.dds_config import loopback_config_xml  # noqa: E402
from b2h_robot.ros2.node import open_participant_count  # noqa: E402
from b2h_robot.sinks.base import NodeFrame  # noqa: E402
from b2h_robot.sinks.ros2 import HUMAN_JOINT_NAMES  # noqa: E402
from b2h_robot.sinks.ros2 import from_uri as sink_from_uri  # noqa: E402

PEER = Path(__file__).resolve().parent / "ros2_peer.py"


@pytest.fixture(scope="module")
def domain():
    assert open_participant_count() == 0, "a DDS participant was created before the loopback config was set"
    saved = {k: os.environ.get(k) for k in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID", "ROS_DISTRO")}
    os.environ["CYCLONEDDS_URI"] = loopback_config_xml()
    os.environ.pop("ROS_DISTRO", None)
    dom = 120 + os.getpid() % 100
    os.environ["ROS_DOMAIN_ID"] = str(dom)
    yield dom
    for k, v in saved.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v
    assert open_participant_count() == 0, "a test left a DDS participant open"


class Peer:
    """A tests/ros2_peer.py process; stdout is JSON lines."""

    def __init__(self, *args: str, env: dict[str, str] | None = None) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, str(PEER), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, **(env or {})},
        )
        line = self.proc.stdout.readline().strip()
        if line != "READY":
            self.proc.kill()
            _, err = self.proc.communicate()
            raise AssertionError(f"peer {args} did not start: {line!r} {err}")

    def results(self, timeout_s: float = 15.0) -> list[dict]:
        try:
            out, err = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, err = self.proc.communicate()
            raise AssertionError(f"peer timed out; stderr: {err}") from None
        assert self.proc.returncode == 0, err
        lines = [ln for ln in out.splitlines() if ln.strip()]
        assert lines and lines[-1] == "EXIT", out + err
        return [json.loads(ln) for ln in lines[:-1]]


def _frame(seq: int, t_s: float, cmd: RobotCommand | None, rng: np.random.Generator) -> NodeFrame:
    return NodeFrame(
        seq=seq, t_s=t_s, arms_aa=np.zeros((6, 3)), hands_aa=rng.normal(0, 0.3, (2, 16, 3)),
        robot={} if cmd is None else {cmd.hand: cmd},
    )


def test_sink_publishes_joint_state_to_independent_process(domain):
    profile = load_hand_profile("leap_right")
    sink = sink_from_uri(f"ros2:/hand_cmd?hand=leap_right&domain={domain}&frame_id=leap_right_palm&human=human_hands")
    sink.open()
    try:
        hand_peer = Peer("sub", "rt/hand_cmd", "3", "10")
        human_peer = Peer("sub", "rt/human_hands", "1", "10")
        assert sink.publisher.wait_for_match(1, 10.0) and sink.human_publisher.wait_for_match(1, 10.0)
        rng = np.random.default_rng(0)
        sent = []
        for k in range(3):
            q = rng.uniform(profile.lower_rad, profile.upper_rad)
            cmd = RobotCommand(hand="leap_right", joint_names=profile.joint_names, q_rad=q, t_s=10.0 + k / 30)
            frame = _frame(k, 10.0 + k / 30, cmd, rng)
            sink.write(frame)
            sent.append(frame)
        sink.write(_frame(3, 10.1, None, rng))  # no command for this hand: nothing goes out on hand_cmd
        got = hand_peer.results()
        human = human_peer.results()
        m = sink.metrics()
    finally:
        sink.close()
    assert len(got) == 3
    for frame, msg in zip(sent, got, strict=True):
        assert msg["name"] == list(profile.joint_names)
        assert msg["position"] == frame.robot["leap_right"].q_rad.tolist()  # exact float64 round trip
        assert msg["frame_id"] == "leap_right_palm"
        assert msg["sec"] + msg["nanosec"] * 1e-9 == pytest.approx(frame.t_s, abs=1e-9)
    assert human[0]["name"] == list(HUMAN_JOINT_NAMES)
    assert human[0]["position"] == sent[0].hands_aa.reshape(-1).tolist()
    assert m["published"] == 3 and m["frames_without_command"] == 1 and m["human_published"] == 4
    assert m["dds_topic"] == "rt/hand_cmd"


@pytest.mark.parametrize("distro,gid_bytes", [("jazzy", 16), ("humble", 24)])
def test_node_announced_on_ros_discovery_info(domain, distro, gid_bytes):
    sink = sink_from_uri(f"ros2:/hand_cmd?hand=leap_left&domain={domain}&node=hand_node&ns=/robot3&distro={distro}")
    peer = Peer("graph", str(gid_bytes), "10", "hand_node")
    sink.open()
    try:
        entries = peer.results()
        writer_gid = sink.publisher.writer.guid.bytes.hex() + "00" * (gid_bytes - 16)
        participant_gid = sink.publisher.writer.get_participant().guid.bytes.hex() + "00" * (gid_bytes - 16)
    finally:
        sink.close()
    last = entries[-1]
    assert last["gid"] == participant_gid
    (node,) = [n for n in last["nodes"] if n["name"] == "hand_node"]
    assert node["namespace"] == "/robot3"
    assert writer_gid in node["writers"] and node["readers"] == []


def test_sensor_qos_is_best_effort_like_ros2(domain):
    """ROS 2 rule: a best-effort (sensor) publisher does not match a reliable subscription."""
    sink = sink_from_uri(f"ros2:/hand_sensor?hand=leap_right&domain={domain}&qos=sensor&discovery=0")
    sink.open()
    try:
        reliable_peer = Peer("sub", "rt/hand_sensor", "1", "1.5")
        best_effort_peer = Peer("sub", "rt/hand_sensor", "1", "10", "best_effort")
        assert sink.publisher.wait_for_match(1, 10.0)
        time.sleep(0.5)  # the reliable reader has had time to be discovered too
        assert sink.publisher.matched_count() == 1
        profile = sink.profile
        cmd = RobotCommand("leap_right", profile.joint_names, profile.rest_rad.copy(), 1.0)
        rng = np.random.default_rng(1)
        deadline = time.monotonic() + 10
        while best_effort_peer.proc.poll() is None and time.monotonic() < deadline:
            sink.write(_frame(0, 1.0, cmd, rng))  # best effort: repeat until it lands
            time.sleep(0.02)
        assert len(best_effort_peer.results()) == 1
        assert reliable_peer.results() == []
    finally:
        sink.close()


def test_in_process_publish_and_take(domain):
    from b2h_robot.ros2.msgs import JointState, joint_state
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES

    with Ros2Node("a_node", domain_id=domain, discovery=False) as a, Ros2Node("b_node", domain_id=domain) as b:
        pub = a.create_publisher("chatter_js", JointState, PROFILES["default"])
        sub = b.create_subscription("/chatter_js", JointState, PROFILES["default"])
        assert a.participant is b.participant  # one participant per process and domain, as ROS 2
        assert pub.wait_for_match(1, 5.0) and sub.wait_for_match(1, 5.0)
        assert sub.take() == []  # never blocks
        for k in range(4):
            assert pub.publish(joint_state(["j"], [k * 0.5], k))
        assert sub.wait_for_data(2.0)
        deadline = time.monotonic() + 2.0
        got = []
        while len(got) < 4 and time.monotonic() < deadline:
            got += sub.take()
        assert [m.position[0] for m in got] == [0.0, 0.5, 1.0, 1.5]
        assert open_participant_count() == 1


def test_source_maps_independent_publisher_through_arm_profile(domain):
    from b2h_robot.sources.arm_profile import load_arm_profile
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    arm = load_arm_profile("nao")
    full = {"LShoulderPitch": 0.3, "LShoulderRoll": 0.4, "LElbowYaw": -0.9, "LElbowRoll": -0.7,
            "RShoulderPitch": 0.2, "RShoulderRoll": -0.5, "RElbowYaw": 1.0, "RElbowRoll": 0.6}
    spec = [
        {"sec": 100, "nanosec": 250_000_000, "frame_id": "", "name": list(full) + ["HeadYaw"],
         "position": list(full.values()) + [0.1]},
        {"sec": 100, "nanosec": 300_000_000, "frame_id": "", "name": ["LShoulderPitch"], "position": [1.1]},
        {"sec": 100, "nanosec": 350_000_000, "frame_id": "", "name": ["wheel_left"], "position": [3.0]},
        {"sec": 100, "nanosec": 400_000_000, "frame_id": "", "name": ["LElbowRoll", "RElbowRoll"], "position": [0.1]},
        {"sec": 100, "nanosec": 450_000_000, "frame_id": "", "name": ["RElbowRoll"], "position": [float("nan")]},
        {"sec": 100, "nanosec": 500_000_000, "frame_id": "", "name": ["RElbowRoll"], "position": [1e200]},
        {"sec": 0, "nanosec": 0, "frame_id": "", "name": ["RElbowRoll"], "position": [0.2]},
    ]
    source = source_from_uri(f"ros2:joint_states?arm=nao&domain={domain}&ns=/nao1")
    source.open()
    try:
        peer = Peer("pub", "rt/nao1/joint_states", json.dumps(spec), "10")
        frames = []
        deadline = time.monotonic() + 10
        while len(frames) < 3 and time.monotonic() < deadline:
            t0 = time.perf_counter()
            frames += source.poll()
            assert time.perf_counter() - t0 < 0.05  # poll never waits for data
            time.sleep(0.005)
        peer.results()
        frames += source.poll()
        counters = source.counters.as_dict()
    finally:
        source.close()
    assert counters == {"received": 7, "accepted": 3,
                        "rejected": {"no_arm_joints": 1, "length_mismatch": 1, "non_finite": 1, "out_of_range": 1},
                        "ignored": {}}
    assert [f.t_s for f in frames[:2]] == [pytest.approx(100.25), pytest.approx(100.3)]
    np.testing.assert_allclose(frames[0].arms_aa, arm.to_canonical(full), atol=1e-12)
    np.testing.assert_allclose(frames[1].arms_aa, arm.to_canonical({**full, "LShoulderPitch": 1.1}), atol=1e-12)
    last = frames[2]
    np.testing.assert_allclose(
        last.arms_aa, arm.to_canonical({**full, "LShoulderPitch": 1.1, "RElbowRoll": 0.2}), atol=1e-12)
    assert last.t_s == last.t_arrival_s  # zero stamp: arrival time
    assert frames[0].arms_aa.shape == (6, 3)


def test_sink_and_source_share_one_ros_node(domain):
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    sink = sink_from_uri(f"ros2:/hand_cmd?hand=leap_right&domain={domain}&node=gesture_hands")
    source = source_from_uri(f"ros2:/joint_states?arm=nao&domain={domain}&node=gesture_hands")
    sink.open()
    source.open()
    try:
        entries = Peer("graph", "16", "10", "gesture_hands", "2").results()
        writer = sink.publisher.writer.guid.bytes.hex()
        reader = source.subscription.reader.guid.bytes.hex()
    finally:
        source.close()
        sink.close()
    (node,) = [n for n in entries[-1]["nodes"] if n["name"] == "gesture_hands"]
    assert node["writers"] == [writer] and node["readers"] == [reader]


def test_source_fileno_turns_readable_on_arrival(domain):
    import select

    from b2h_robot.ros2.msgs import JointState, joint_state
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    source = source_from_uri(f"ros2:/arm_wake?arm=nao&domain={domain}")
    assert source.fileno() is None  # not open yet
    source.open()
    try:
        with Ros2Node("wake_pub", domain_id=domain, discovery=False) as node:
            pub = node.create_publisher("/arm_wake", JointState, PROFILES["default"])
            fd = source.fileno()
            assert pub.wait_for_match(1, 5.0)
            assert select.select([fd], [], [], 0.05)[0] == []
            for k in range(3):
                pub.publish(joint_state(["LShoulderPitch"], [0.1 * k], 1.0 + k))
                assert select.select([fd], [], [], 2.0)[0] == [fd]
                frames = source.poll()
                assert [f.t_s for f in frames] == [1.0 + k]
                assert select.select([fd], [], [], 0.05)[0] == []  # drained: quiet until the next sample
    finally:
        source.close()


def test_ros_localhost_only_keeps_node_on_loopback(domain, monkeypatch):
    """With ROS_LOCALHOST_ONLY=1 and no CYCLONEDDS_URI the node binds to loopback by itself, so a
    loopback-only peer (unicast discovery on 127.0.0.1, multicast off) finds it."""
    loopback = os.environ["CYCLONEDDS_URI"]
    monkeypatch.delenv("CYCLONEDDS_URI")
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    sink = sink_from_uri(f"ros2:/hand_local?hand=leap_right&domain={domain}&discovery=0")
    sink.open()
    try:
        peer = Peer("sub", "rt/hand_local", "1", "10", env={"CYCLONEDDS_URI": loopback})
        assert sink.publisher.wait_for_match(1, 10.0)
        profile = sink.profile
        sink.write(_frame(0, 2.0, RobotCommand("leap_right", profile.joint_names, profile.rest_rad.copy(), 2.0),
                          np.random.default_rng(2)))
        (msg,) = peer.results()
    finally:
        sink.close()
    assert msg["position"] == profile.rest_rad.tolist()


def test_go_rest_moves_to_rest_within_the_velocity_caps(domain):
    """QA: at shutdown the sink published the rest pose as one target, a jump at whatever speed the robot's
    controller allows.  Now it ramps there from the last command, one JointState per tick at the node's rate,
    each step within the hand's caps; with no command ever published it publishes nothing."""
    from b2h_robot.ros2.msgs import JointState
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES

    sink = sink_from_uri(f"ros2:/hand_rest?hand=leap_right&domain={domain}&discovery=0")
    sink.set_rate(50.0)
    sink.open()
    try:
        with Ros2Node("rest_reader", domain_id=domain) as reader:
            sub = reader.create_subscription("/hand_rest", JointState, PROFILES["default"])
            assert sub.wait_for_match(1, 10.0) and sink.publisher.wait_for_match(1, 10.0)
            sink.go_rest()  # nothing commanded yet: nothing to undo
            assert sink.rest_commands == 0
            prof = sink.profile
            far = prof.lower_rad + 0.9 * (prof.upper_rad - prof.lower_rad)  # far from rest on every joint
            sink.write(_frame(0, 2.0, RobotCommand("leap_right", prof.joint_names, far, 2.0), np.random.default_rng(3)))
            import threading

            ramp = threading.Thread(target=sink.go_rest)  # taken as it comes: the reader keeps the last 10 only
            ramp.start()
            got: list = []
            deadline = time.monotonic() + 8.0
            while (ramp.is_alive() or len(got) < 1 + sink.rest_commands) and time.monotonic() < deadline:
                got += sub.take()
                time.sleep(0.005)
            ramp.join()
    finally:
        sink.close()
    q = np.array([m.position for m in got])
    assert len(q) == 1 + sink.rest_commands and sink.rest_commands > 5
    np.testing.assert_allclose(q[0], far)
    np.testing.assert_allclose(q[-1], prof.rest_rad, atol=1e-12)  # it arrived
    steps = np.abs(np.diff(q, axis=0))
    assert np.all(steps <= prof.velocity_cap_rad_s / 50.0 + 1e-9), steps.max(axis=0)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
    assert np.all(np.diff(stamps) > 0)  # node-clock stamps go on from the last frame's


def test_source_refuses_a_huge_joint_state_without_decoding_it(domain):
    """QA: a JointState of 100,000 joints was decoded in Python inside poll(), holding the node's loop for about
    0.2 s (a 1,000,000-joint one for 2 s), and then counted as accepted.  A sample over MAX_SAMPLE_BYTES serialized
    is now refused unread (``too_large``) and the good sample behind it still arrives."""
    from b2h_robot.ros2.msgs import JointState, joint_state
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    source = source_from_uri(f"ros2:/arm_huge?arm=nao&domain={domain}&discovery=0")
    source.open()
    try:
        with Ros2Node("huge_pub", domain_id=domain, discovery=False) as node:
            pub = node.create_publisher("/arm_huge", JointState, PROFILES["default"])
            assert pub.wait_for_match(1, 10.0) and source.subscription.wait_for_match(1, 10.0)
            n = 100_000
            assert pub.publish(joint_state([f"j{i}" for i in range(n)] + ["LShoulderPitch"], [0.0] * n + [0.5], 1.0))
            assert pub.publish(joint_state(["LShoulderPitch"], [0.25], 2.0))
            frames, worst = [], 0.0
            deadline = time.monotonic() + 10.0
            while source.counters.received < 2 and time.monotonic() < deadline:
                t0 = time.perf_counter()
                frames += source.poll()
                worst = max(worst, time.perf_counter() - t0)
                time.sleep(0.002)
    finally:
        source.close()
    assert source.counters.as_dict() == {"received": 2, "accepted": 1, "rejected": {"too_large": 1}, "ignored": {}}
    assert [f.t_s for f in frames] == [2.0]
    assert worst < 0.1, f"poll() held the loop {worst:.3f} s"


def test_source_refuses_a_stamp_with_nanosec_beyond_a_second(domain):
    """QA: a header stamp with nanosec >= 1e9 (builtin_interfaces/Time forbids it) was accepted and read as
    sec + 4.0 s, a frame from the future that made the node resync its clock.  It is now refused
    (``invalid_stamp``) and leaves the joint state as it was."""
    from b2h_robot.ros2.msgs import Header, JointState, Time
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    def msg(sec: int, nanosec: int, q: float) -> JointState:
        return JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=""), name=["LShoulderPitch"],
                          position=[q], velocity=[], effort=[])  # fmt: skip

    source = source_from_uri(f"ros2:/arm_nsec?arm=nao&domain={domain}&discovery=0")
    source.open()
    try:
        with Ros2Node("nsec_pub", domain_id=domain, discovery=False) as node:
            pub = node.create_publisher("/arm_nsec", JointState, PROFILES["default"])
            assert pub.wait_for_match(1, 10.0) and source.subscription.wait_for_match(1, 10.0)
            for m in (msg(10, 0, 0.1), msg(10, 4_000_000_000, 0.9), msg(11, 999_999_999, 0.2)):
                assert pub.publish(m)
            frames = []
            deadline = time.monotonic() + 10.0
            while source.counters.received < 3 and time.monotonic() < deadline:
                frames += source.poll()
                time.sleep(0.002)
    finally:
        source.close()
    assert source.counters.as_dict() == {"received": 3, "accepted": 2, "rejected": {"invalid_stamp": 1}, "ignored": {}}
    assert [f.t_s for f in frames] == [10.0, pytest.approx(11.999999999)]


@pytest.mark.parametrize("uri", ["ros2:/hand_cmd?hand=leap_right&human=/hand_cmd",
                                 "ros2:hand_cmd?hand=leap_right&ns=/r2&human=/r2/hand_cmd"])
def test_sink_refuses_a_human_topic_that_is_the_command_topic(uri):
    """QA: ``human=`` naming the command topic was accepted, and the robot's controller on it got a 96-entry
    human-hand JointState between every two hand commands.  It is refused, naming the parameter and the topic."""
    from b2h_robot.common.uri import UriError

    with pytest.raises(UriError, match=r"human=.* is the hand command topic /(r2/)?hand_cmd"):
        sink_from_uri(uri)


def test_hand_command_stamps_are_the_times_the_safety_stage_capped_them_at(domain):
    """QA: commands were stamped with the pose's NodeFrame.t_s, which follows the source's rate, not with the
    command's own time; a run from a 50 Hz robot at 60 Hz showed steps of up to 1.76x the velocity cap per stamp
    difference.  A command now carries its RobotCommand.t_s (the human hands keep the pose's time)."""
    from b2h_robot.ros2.msgs import JointState
    from b2h_robot.ros2.node import Ros2Node
    from b2h_robot.ros2.qos import PROFILES

    sink = sink_from_uri(f"ros2:/hand_stamp?hand=leap_right&domain={domain}&discovery=0&human=human_stamp")
    sink.open()
    try:
        with Ros2Node("stamp_reader", domain_id=domain) as reader:
            sub = reader.create_subscription("/hand_stamp", JointState, PROFILES["default"])
            human = reader.create_subscription("/human_stamp", JointState, PROFILES["default"])
            assert sub.wait_for_match(1, 10.0) and human.wait_for_match(1, 10.0)
            assert sink.publisher.wait_for_match(1, 10.0)
            prof = sink.profile
            rng = np.random.default_rng(4)
            for k in range(3):  # ticks 1/60 s apart, each a full cap step; the pose's time moved 5 ms a tick
                q = prof.rest_rad + k * prof.velocity_cap_rad_s / 60.0
                cmd = RobotCommand("leap_right", prof.joint_names, q, 1.0 + k / 60.0)
                sink.write(_frame(k, 0.9 + 0.005 * k, cmd, rng))
            got, got_h = [], []
            deadline = time.monotonic() + 5.0
            while (len(got) < 3 or len(got_h) < 3) and time.monotonic() < deadline:
                got += sub.take()
                got_h += human.take()
                time.sleep(0.005)
    finally:
        sink.close()
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got]
    assert stamps == pytest.approx([1.0 + k / 60.0 for k in range(3)], abs=1e-9)
    q = np.array([m.position for m in got])
    assert np.all(np.abs(np.diff(q, axis=0)) / np.diff(stamps)[:, None] <= prof.velocity_cap_rad_s * (1 + 1e-6))
    assert [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in got_h] == pytest.approx(
        [0.9 + 0.005 * k for k in range(3)], abs=1e-9)


def test_two_distros_in_one_run_name_the_endpoint_and_its_option(domain):
    """QA: a source with distro=humble and a sink with distro=jazzy were refused as 'ros_discovery_info already uses
    16-byte GIDs in domain N; a second node asked for 24', naming neither URI nor distro=."""
    from b2h_robot.sources.ros2 import from_uri as source_from_uri

    sink = sink_from_uri(f"ros2:/h_d?hand=leap_right&domain={domain}&distro=jazzy")
    source = source_from_uri(f"ros2:/js_d?arm=nao&domain={domain}&distro=humble")
    sink.open()
    try:
        with pytest.raises(ValueError, match=r"ros2:/js_d: option distro='humble': ros_discovery_info .* same distro="):
            source.open()
    finally:
        source.close()
        sink.close()
