"""UDP JSON source on a real loopback socket: both payloads, bad payloads, arm profiles."""

from __future__ import annotations

import json
import socket
import time

import numpy as np
import pytest

from b2h_robot.common.uri import UriError
from b2h_robot.skeleton.body import arm_fk
from b2h_robot.sources.arm_profile import ArmProfileError, load_arm_profile, parse_arm_profile
from b2h_robot.sources.registry import make_source


def _open(uri: str):
    src = make_source(uri)
    src.open()
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    return src, tx


def _poll(src, n: int, timeout_s: float = 2.0) -> list:
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out.extend(src.poll())
        time.sleep(0.002)
    time.sleep(0.02)
    return out + src.poll()


def _dirs(arms):
    pts, _ = arm_fk(arms)
    u = lambda v: np.round(v / np.linalg.norm(v), 6)  # noqa: E731
    return u(pts[3] - pts[2]), u(pts[4] - pts[3]), u(pts[7] - pts[6]), u(pts[8] - pts[7])


def test_arms_payload():
    src, tx = _open("udp://127.0.0.1:0")
    try:
        arms = np.random.default_rng(0).normal(0, 0.4, (6, 3))
        for k in range(3):
            tx.sendto(json.dumps({"t": 10.0 + k / 60, "arms": arms.tolist()}).encode(), src.address)
        frames = _poll(src, 3)
    finally:
        tx.close()
        src.close()
    assert [f.t_s for f in frames] == pytest.approx([10.0, 10.0 + 1 / 60, 10.0 + 2 / 60])
    assert np.allclose(frames[0].arms_aa, arms)
    assert src.counters.accepted == 3 and not src.counters.rejected


def test_joints_payload_through_the_nao_profile():
    src, tx = _open("udp://127.0.0.1:0?profile=nao")
    try:
        # NAO with every joint at 0 points both arms straight forward
        zero = {j: 0.0 for j in load_arm_profile("nao").robot_joints}
        tx.sendto(json.dumps({"t": 1.0, "joints": zero}).encode(), src.address)
        # partial update: only the shoulder pitches (arms down); other joints keep their last value
        tx.sendto(json.dumps({"t": 1.1, "joints": {"LShoulderPitch": np.pi / 2, "RShoulderPitch": np.pi / 2}}).encode(),
                  src.address)  # fmt: skip
        tx.sendto(json.dumps({"t": 1.2, "joints": {"LElbowRoll": -np.pi / 2, "HeadYaw": 0.3}}).encode(), src.address)
        frames = _poll(src, 3)
    finally:
        tx.close()
        src.close()
    assert len(frames) == 3
    lu, lf, ru, rf = _dirs(frames[0].arms_aa)
    assert np.allclose([lu, lf, ru, rf], [[0, 0, 1]] * 4, atol=1e-6)
    lu, lf, ru, rf = _dirs(frames[1].arms_aa)
    assert np.allclose([lu, ru], [[0, -1, 0]] * 2, atol=1e-6)
    _, lf, _, _ = _dirs(frames[2].arms_aa)
    assert np.allclose(lf, [-1, 0, 0], atol=1e-6)  # left forearm bent toward the midline (the body's right)
    assert src.counters.ignored["unknown_joint"] == 1  # HeadYaw is not an arm joint of the profile
    assert "unknown_joint" not in src.counters.rejected  # the frame was used: not a refusal


def test_a_joints_message_naming_no_known_joint_is_no_frame():
    """{"joints": {}} and a message of another robot's joint names only were frames: they kept a stalled stream
    looking live with the last pose."""
    src, tx = _open("udp://127.0.0.1:0?profile=nao")
    try:
        zero = {j: 0.0 for j in load_arm_profile("nao").robot_joints}
        tx.sendto(json.dumps({"t": 1.0, "joints": zero}).encode(), src.address)
        tx.sendto(json.dumps({"t": 1.1, "joints": {}}).encode(), src.address)
        tx.sendto(json.dumps({"t": 1.2, "joints": {"HeadYaw": 0.3, "l_shoulder_pitch": 0.1}}).encode(), src.address)
        tx.sendto(json.dumps({"t": 1.3, "joints": {"LElbowRoll": -0.5}}).encode(), src.address)
        frames = _poll(src, 2)
    finally:
        tx.close()
        src.close()
    assert len(frames) == 2 and [f.t_s for f in frames] == [1.0, 1.3]
    assert src.counters.rejected["no_known_joint"] == 2 and src.counters.ignored["unknown_joint"] == 2


def test_reachy_profile_zero_hangs_and_pitch_raises_forward():
    p = load_arm_profile("reachy")
    zero = {j: 0.0 for j in p.robot_joints}
    lu, lf, ru, rf = _dirs(p.to_canonical(zero))
    assert np.allclose([lu, lf, ru, rf], [[0, -1, 0]] * 4, atol=1e-6)
    lu, _, ru, _ = _dirs(p.to_canonical({**zero, "l_shoulder_pitch": -np.pi / 2, "r_shoulder_pitch": -np.pi / 2}))
    assert np.allclose([lu, ru], [[0, 0, 1]] * 2, atol=1e-6)
    lu, _, ru, _ = _dirs(p.to_canonical({**zero, "l_shoulder_roll": np.pi / 2, "r_shoulder_roll": -np.pi / 2}))
    assert np.allclose(lu, [1, 0, 0], atol=1e-6) and np.allclose(ru, [-1, 0, 0], atol=1e-6)
    _, lf, _, rf = _dirs(p.to_canonical({**zero, "l_elbow_pitch": -np.pi / 2, "r_elbow_pitch": -np.pi / 2}))
    assert np.allclose([lf, rf], [[0, 0, 1]] * 2, atol=1e-6)


BAD = [
    (b"\xff\xfe{", "not_utf8"),
    (b"{not json", "bad_json"),
    (b"[1, 2, 3]", "not_object"),
    (b'{"arms": []}', "bad_t"),
    (b'{"t": "now", "arms": []}', "bad_t"),
    (b'{"t": true, "arms": []}', "bad_t"),
    (b'{"t": 1.0}', "no_payload"),
    (b'{"t": 1.0, "arms": [[0, 0, 0]]}', "bad_arms"),
    (b'{"t": 1.0, "arms": [[0, 0, "x"], [0,0,0], [0,0,0], [0,0,0], [0,0,0], [0,0,0]]}', "bad_arms"),
    (b'{"t": 1.0, "arms": [[0, 0, NaN], [0,0,0], [0,0,0], [0,0,0], [0,0,0], [0,0,0]]}', "non_finite"),
    (b'{"t": Infinity, "arms": []}', "bad_t"),
    (b'{"t": 1.0, "joints": {"LShoulderPitch": 1.0}}', "no_arm_profile"),
    (b'{"t": 1.0, "arms": [], "joints": {}}', "ambiguous"),
    (b'{"t": 1.0, "arms": ' + b"[" * 5000 + b"]" * 5000 + b"}", "oversized"),
    # numbers no rotation survives: each used to raise out of poll() and stop the node
    (b'{"t": 1.0, "arms": [[1e155, 0, 0], [0,0,0], [0,0,0], [0,0,0], [0,0,0], [0,0,0]]}', "out_of_range"),
    (b'{"t": 1.0, "arms": [[1001, 0, 0], [0,0,0], [0,0,0], [0,0,0], [0,0,0], [0,0,0]]}', "out_of_range"),
    (b'{"t": 1.0, "arms": [[1' + b"0" * 400 + b', 0, 0], [0,0,0], [0,0,0], [0,0,0], [0,0,0], [0,0,0]]}', "non_finite"),
    (b'{"t": 1' + b"0" * 400 + b', "arms": []}', "bad_t"),
    (b'{"t": 1e308, "arms": []}', "bad_t"),  # finite, but no clock: the node's time mapping would lose the ticks
    (b'{"t": -1e308, "arms": []}', "bad_t"),
    (b'{"t": 1.7e12, "arms": []}', "bad_t"),  # a Unix time in milliseconds, taken for seconds
    (b'{"t": 1' + b"0" * 4400 + b', "arms": []}', "bad_json"),  # past Python's 4300-digit int limit
]


def test_bad_payloads_are_counted_by_reason_and_good_ones_still_pass():
    src, tx = _open("udp://127.0.0.1:0")
    try:
        for data, _ in BAD:
            tx.sendto(data, src.address)
        tx.sendto(json.dumps({"t": 5.0, "arms": np.zeros((6, 3)).tolist()}).encode(), src.address)
        frames = _poll(src, 1)
    finally:
        tx.close()
        src.close()
    assert len(frames) == 1 and frames[0].t_s == 5.0
    expected: dict[str, int] = {}
    for _, reason in BAD:
        expected[reason] = expected.get(reason, 0) + 1
    assert dict(src.counters.rejected) == expected
    assert src.counters.received == len(BAD) + 1


def test_bad_joint_values_with_a_profile():
    src, tx = _open("udp://127.0.0.1:0?profile=nao")
    try:
        tx.sendto(b'{"t": 1.0, "joints": {"LShoulderPitch": "up"}}', src.address)
        tx.sendto(b'{"t": 1.0, "joints": {"LShoulderPitch": NaN}}', src.address)
        tx.sendto(b'{"t": 1.0, "joints": [1, 2]}', src.address)
        tx.sendto(b'{"t": 1.0, "joints": {"LShoulderPitch": 1e200}}', src.address)
        tx.sendto(b'{"t": 1.0, "joints": {"LShoulderPitch": 1' + b"0" * 400 + b"}}", src.address)
        tx.sendto(b'{"t": 2.0, "joints": {"LShoulderPitch": 0.5}}', src.address)
        frames = _poll(src, 1)
    finally:
        tx.close()
        src.close()
    assert dict(src.counters.rejected) == {"bad_joints": 2, "non_finite": 2, "out_of_range": 1}
    # the refused values never reached the joint state: the good datagram after them is the profile's pose
    assert len(frames) == 1 and frames[0].t_s == 2.0
    np.testing.assert_allclose(frames[0].arms_aa, load_arm_profile("nao").to_canonical({"LShoulderPitch": 0.5}))


def test_uri_errors_name_the_parameter():
    with pytest.raises(UriError, match="max_datagram_bytes"):
        make_source("udp://127.0.0.1:0?max_datagram_bytes=lots")
    with pytest.raises(ValueError, match="max_datagram_bytes must be 16 to 65507"):  # was a MemoryError in poll()
        make_source("udp://127.0.0.1:0?max_datagram_bytes=99999999999")
    with pytest.raises(UriError, match="unknown parameter 'bogus'"):
        make_source("udp://127.0.0.1:0?bogus=1")
    with pytest.raises(UriError, match="port"):
        make_source("udp://127.0.0.1:99999")
    with pytest.raises(ArmProfileError, match="unknown arm profile 'nosuch'"):
        make_source("udp://127.0.0.1:0?profile=nosuch")
    with pytest.raises(UriError, match="unknown scheme"):
        make_source("tcp://127.0.0.1:1")


def test_arm_profile_schema_errors_name_field_and_value():
    base = {"name": "x", "joint": [{"canonical": "left_elbow", "chain": [{"joint": "j", "axis": [0, 1, 0]}]}]}
    parse_arm_profile(base, "p.toml")
    with pytest.raises(ArmProfileError, match=r"joint\[0\]\.canonical.*'left_knee'"):
        parse_arm_profile({**base, "joint": [{**base["joint"][0], "canonical": "left_knee"}]}, "p.toml")
    with pytest.raises(ArmProfileError, match=r"joint\[0\]\.chain\[0\]\.axis"):
        zero_axis = [{"canonical": "left_elbow", "chain": [{"joint": "j", "axis": [0, 0, 0]}]}]
        parse_arm_profile({**base, "joint": zero_axis}, "p.toml")
    with pytest.raises(ArmProfileError, match=r"defaults_rad\.k"):
        parse_arm_profile({**base, "defaults_rad": {"k": 1.0}}, "p.toml")
    with pytest.raises(ArmProfileError, match="'colour'"):
        parse_arm_profile({**base, "colour": "red"}, "p.toml")


def test_a_second_receiver_on_the_same_port_fails_clearly():
    first = make_source("udp://127.0.0.1:0")
    first.open()
    try:
        second = make_source(f"udp://127.0.0.1:{first.address[1]}")
        with pytest.raises(OSError, match="cannot bind UDP 127.0.0.1"):
            second.open()
    finally:
        first.close()
