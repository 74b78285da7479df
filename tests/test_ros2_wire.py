"""ROS 2 wire format and settings, without any network: CDR bytes built by hand from the XCDR1
rules, names, domain ids, QoS, the loopback configuration and the sink/source URIs."""

from __future__ import annotations

import struct
import xml.etree.ElementTree as ET

import pytest

pytest.importorskip("cyclonedds", reason="ROS 2 tests need the ros2 extra: pip install 'b2h-robot[ros2]'")

from b2h_robot.common.uri import UriError  # noqa: E402
from b2h_robot.formats.ros2_cdr import CdrWriter  # noqa: E402 - the CDR rules, written out (tests/test_ros2_cdr.py)
from b2h_robot.ros2 import names  # noqa: E402
from b2h_robot.ros2.dds_config import loopback_config_xml, unicast_config_xml  # noqa: E402
from b2h_robot.ros2.msgs import JointState, Time, discovery_types, joint_state, time_from_s, time_to_s  # noqa: E402
from b2h_robot.ros2.qos import PROFILES, dds_qos, qos_profile  # noqa: E402


def expected_joint_state(sec, nanosec, frame_id, names_, position, velocity=(), effort=()) -> bytes:
    w = CdrWriter()
    w.i32(sec)
    w.u32(nanosec)
    w.string(frame_id)
    w.u32(len(names_))
    for n in names_:
        w.string(n)
    for values in (position, velocity, effort):
        w.u32(len(values))
        for v in values:
            w.f64(v)
    return w.bytes()


def test_joint_state_cdr_bytes_match_hand_built_ros2_encoding():
    msg = joint_state(["index_abd", "index_mcp", "thumb_ip"], [0.125, -0.5, 1.75], 12.5, "palm")
    expected = expected_joint_state(12, 500_000_000, "palm", ["index_abd", "index_mcp", "thumb_ip"],
                                    [0.125, -0.5, 1.75])
    got = msg.serialize()
    assert got[:4] == b"\x00\x01\x00\x00"
    assert got == expected
    # The doubles start on an 8-byte boundary of the payload: the sequence count ends at offset
    # 4 + 4 + 4 + 5 (+3 pad) + 4 + 14 (+2) + 14 (+2) + 13 (+3) = 72, then 4 bytes of count -> 76 -> pad to 80.
    body = expected[4:]
    assert struct.unpack_from("<I", body, 72)[0] == 3
    assert body[76:80] == b"\x00\x00\x00\x00"
    assert struct.unpack_from("<d", body, 80)[0] == 0.125


def test_joint_state_cdr_with_velocity_effort_and_odd_alignment():
    # frame_id of length 2 (+NUL = 3 bytes) and one name leave the position count at an offset
    # that is 4 mod 8, so a pad of 4 must precede the first double; the velocity and effort
    # counts after it then force their own padding again.
    names_ = ["grip"]
    msg = joint_state(names_, [0.3], -1.7, "ab", velocity_rad_s=[2.0], effort_nm=[-0.25])
    expected = expected_joint_state(-2, 300_000_000, "ab", names_, [0.3], [2.0], [-0.25])
    assert msg.serialize() == expected
    back = JointState.deserialize(expected)
    assert back.header.stamp == Time(sec=-2, nanosec=300_000_000)
    assert back.header.frame_id == "ab"
    assert list(back.name) == names_
    assert list(back.position) == [0.3] and list(back.velocity) == [2.0] and list(back.effort) == [-0.25]


def test_empty_joint_state_encoding():
    assert joint_state([], [], 0.0).serialize() == expected_joint_state(0, 0, "", [], [])


def test_time_conversion_follows_ros_convention():
    assert time_from_s(1.7) == Time(sec=1, nanosec=700_000_000)
    assert time_from_s(-1.7) == Time(sec=-2, nanosec=300_000_000)
    assert time_from_s(2.9999999999) == Time(sec=3, nanosec=0)
    assert time_to_s(time_from_s(123.456789)) == pytest.approx(123.456789, abs=1e-9)
    with pytest.raises(ValueError, match="t_s"):
        time_from_s(float("nan"))
    with pytest.raises(ValueError, match="int32"):
        time_from_s(3e9)


def test_joint_state_rejects_length_mismatch():
    with pytest.raises(ValueError, match="2 names but 1 positions"):
        joint_state(["a", "b"], [0.0], 0.0)
    with pytest.raises(ValueError, match="velocity"):
        joint_state(["a"], [0.0], 0.0, velocity_rad_s=[1.0, 2.0])


@pytest.mark.parametrize("gid_bytes", [16, 24])
def test_participant_entities_info_encoding(gid_bytes):
    t = discovery_types(gid_bytes)
    g1 = t.Gid(data=list(range(gid_bytes)))
    g2 = t.Gid(data=[0xAB] * gid_bytes)
    msg = t.ParticipantEntitiesInfo(
        gid=g1,
        node_entities_info_seq=[t.NodeEntitiesInfo(node_namespace="/", node_name="b2h_robot",
                                                   reader_gid_seq=[], writer_gid_seq=[g2])],
    )
    w = CdrWriter()
    w.body += bytes(range(gid_bytes))  # octet[N], no count, no alignment
    w.u32(1)
    w.string("/")
    w.string("b2h_robot")
    w.u32(0)  # readers
    w.u32(1)  # writers
    w.body += bytes([0xAB] * gid_bytes)
    assert msg.serialize() == w.bytes()


def test_topic_names_map_to_rt_prefix():
    assert names.dds_topic_name("/hand_cmd") == "rt/hand_cmd"
    assert names.dds_topic_name("hand_cmd", "/robot1") == "rt/robot1/hand_cmd"
    assert names.dds_topic_name("/abs/x", "/robot1") == "rt/abs/x"
    assert names.validate_namespace("robot1/left") == "/robot1/left"
    for bad in ("", "/", "/a//b", "/a/", "/1abc", "~/x", "/a b", "/a__b"):
        with pytest.raises(ValueError, match="topic name"):
            names.resolve_topic(bad)
    with pytest.raises(ValueError, match="node name"):
        names.validate_node_name("b2h-robot")
    with pytest.raises(ValueError, match="namespace"):
        names.validate_namespace("/robot1/")


def test_domain_id_from_value_env_or_default(monkeypatch):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    assert names.resolve_domain_id(None) == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "42")
    assert names.resolve_domain_id(None) == 42
    assert names.resolve_domain_id("7") == 7
    assert names.resolve_domain_id(3) == 3
    monkeypatch.setenv("ROS_DOMAIN_ID", "")
    assert names.resolve_domain_id(None) == 0
    monkeypatch.setenv("ROS_DOMAIN_ID", "abc")
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID 'abc'"):
        names.resolve_domain_id(None)
    with pytest.raises(ValueError, match="domain 233"):
        names.resolve_domain_id(233)


def test_distro_decides_gid_size(monkeypatch):
    monkeypatch.delenv("ROS_DISTRO", raising=False)
    assert names.resolve_distro(None) == "jazzy"
    monkeypatch.setenv("ROS_DISTRO", "humble")
    assert names.GID_BYTES_BY_DISTRO[names.resolve_distro(None)] == 24
    assert names.GID_BYTES_BY_DISTRO[names.resolve_distro("Iron")] == 16
    with pytest.raises(ValueError, match="unknown distro 'melodic'"):
        names.resolve_distro("melodic")


def test_qos_profiles_match_ros2_defaults():
    assert (PROFILES["default"].reliable, PROFILES["default"].transient_local, PROFILES["default"].depth) == (
        True, False, 10)
    assert (PROFILES["sensor"].reliable, PROFILES["sensor"].depth) == (False, 5)
    from cyclonedds.qos import Policy

    q = dds_qos(PROFILES["default"])
    assert q[Policy.History] == Policy.History.KeepLast(depth=10)
    assert q[Policy.Durability] == Policy.Durability.Volatile
    assert isinstance(q[Policy.Reliability], Policy.Reliability.Reliable)
    assert q[Policy.DataRepresentation] == Policy.DataRepresentation(use_cdrv0_representation=True)
    assert dds_qos(PROFILES["sensor"])[Policy.Reliability] == Policy.Reliability.BestEffort
    with pytest.raises(ValueError, match="unknown qos 'fast'"):
        qos_profile("fast")


def test_loopback_config_binds_to_loopback_without_multicast():
    root = ET.fromstring(loopback_config_xml())
    ns = {"c": "https://cdds.io/config"}
    iface = root.find("c:Domain/c:General/c:Interfaces/c:NetworkInterface", ns)
    assert iface is not None and iface.get("address") == "127.0.0.1"
    assert root.find("c:Domain/c:General/c:AllowMulticast", ns).text == "false"
    peers = [p.get("address") for p in root.findall("c:Domain/c:Discovery/c:Peers/c:Peer", ns)]
    assert peers == ["127.0.0.1"]
    named = ET.fromstring(unicast_config_xml("eth0", ["10.0.0.2", "10.0.0.3"]))
    assert named.find("c:Domain/c:General/c:Interfaces/c:NetworkInterface", ns).get("name") == "eth0"
    with pytest.raises(ValueError, match="peers"):
        unicast_config_xml("eth0", "10.0.0.2")


def test_sink_uri_parsing_and_errors(monkeypatch):
    from b2h_robot.sinks.ros2 import HUMAN_JOINT_NAMES, from_uri

    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    sink = from_uri("ros2:hand_cmd?hand=leap_right&domain=5&qos=sensor&human=human_hands&ns=/robot1&stamp=wall")
    assert (sink.topic, sink.human_topic, sink.domain_id, sink.qos.name, sink.hand) == (
        "/robot1/hand_cmd", "/robot1/human_hands", 5, "sensor", "leap_right")
    assert sink.name == "ros2:/robot1/hand_cmd" and sink.stamp == "wall"
    assert len(HUMAN_JOINT_NAMES) == 96 and HUMAN_JOINT_NAMES[0] == "left_wrist_rx"
    assert HUMAN_JOINT_NAMES[-1] == "right_thumb3_rz"
    with pytest.raises(UriError, match="missing parameter 'hand'"):
        from_uri("ros2:/hand_cmd")
    with pytest.raises(UriError, match="missing topic"):
        from_uri("ros2:?hand=leap_right")
    with pytest.raises(UriError, match="unknown parameter 'rate'"):
        from_uri("ros2:/hand_cmd?hand=leap_right&rate=5")
    with pytest.raises(UriError, match="unknown qos 'fast'"):
        from_uri("ros2:/hand_cmd?hand=leap_right&qos=fast")
    with pytest.raises(UriError, match="invalid domain '999'"):
        from_uri("ros2:/hand_cmd?hand=leap_right&domain=999")
    with pytest.raises(UriError, match="stamp"):
        from_uri("ros2:/hand_cmd?hand=leap_right&stamp=gps")
    with pytest.raises(UriError, match="no_such_hand"):
        from_uri("ros2:/hand_cmd?hand=no_such_hand")


def test_source_uri_parsing_and_errors(monkeypatch):
    from b2h_robot.sources.ros2 import from_uri

    monkeypatch.setenv("ROS_DOMAIN_ID", "9")
    src = from_uri("ros2:joint_states?arm=nao&ns=/pepper&qos=sensor&stamp=arrival")
    assert (src.topic, src.domain_id, src.qos.name, src.stamp, src.profile.name) == (
        "/pepper/joint_states", 9, "sensor", "arrival", "nao")
    assert src.name == "ros2:/pepper/joint_states"
    with pytest.raises(UriError, match="missing parameter 'arm'"):
        from_uri("ros2:/joint_states")
    with pytest.raises(UriError, match="unknown arm profile 'nope'"):
        from_uri("ros2:/joint_states?arm=nope")
    with pytest.raises(UriError, match="topic name"):
        from_uri("ros2:/joint states?arm=nao")
    with pytest.raises(UriError, match="stamp"):
        from_uri("ros2:/joint_states?arm=nao&stamp=sender")
    with pytest.raises(RuntimeError, match="before open"):
        src.poll()


def test_registries_build_ros2_sink_and_source():
    from b2h_robot.sinks.registry import make_sink
    from b2h_robot.sinks.ros2 import Ros2Sink
    from b2h_robot.sources.registry import make_source
    from b2h_robot.sources.ros2 import Ros2Source

    sink = make_sink("ros2:/hand_cmd?hand=amazinghand_left&domain=3")
    assert isinstance(sink, Ros2Sink) and sink.hand == "amazinghand_left"
    source = make_source("ros2:/joint_states?arm=reachy&domain=3")
    assert isinstance(source, Ros2Source) and source.profile.name == "reachy"


def test_localhost_only_follows_ros_environment(monkeypatch):
    monkeypatch.delenv("ROS_AUTOMATIC_DISCOVERY_RANGE", raising=False)
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    assert not names.localhost_only()
    monkeypatch.setenv("ROS_LOCALHOST_ONLY", "1")
    assert names.localhost_only()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")  # the newer variable wins
    assert not names.localhost_only()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")
    assert names.localhost_only()
