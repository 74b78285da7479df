"""The MCAP recorder's own CDR encoding (b2h_robot.formats.ros2_cdr) against mcap-ros2-support's encoder: the same
bytes for every message the recorder writes, with names of every length (every alignment) and edge values."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("mcap_ros2", reason="MCAP tests need the mcap extra: pip install 'b2h-robot[mcap]'")

from mcap_ros2._dynamic import serialize_dynamic  # noqa: E402 - the reference encoder

from b2h_robot.formats import ros2_bag as bag  # noqa: E402
from b2h_robot.formats import ros2_cdr as cdr  # noqa: E402


def _reference(datatype: str):
    return serialize_dynamic(datatype, bag.msgdef(datatype))[datatype]


def _stamp(t_ns: int) -> dict:
    sec, nanosec = cdr.split_stamp(t_ns)
    return {"sec": sec, "nanosec": nanosec}


def _header(t_ns: int) -> dict:
    return {"stamp": _stamp(t_ns), "frame_id": ""}


STAMPS_NS = [0, 1, 999_999_999, 1_000_000_000, 1_798_185_526_405_307_123, 2**31 * 1_000_000_000 - 1]


def test_split_stamp_is_whole_seconds_and_the_nanoseconds_left():
    assert cdr.split_stamp(0) == (0, 0) and cdr.split_stamp(999_999_999) == (0, 999_999_999)
    assert cdr.split_stamp(1_798_185_526_405_307_123) == (1_798_185_526, 405_307_123)
    header = bag.tf_message(np.zeros((6, 3)), np.zeros((2, 16, 3)), 2_000_000_001)["transforms"][0]["header"]
    assert header["stamp"] == {"sec": 2, "nanosec": 1}


@pytest.mark.parametrize("t_ns", STAMPS_NS)
def test_tf_message_of_the_frame_tree_is_the_reference_bytes(t_ns):
    rng = np.random.default_rng(t_ns % 1000)
    enc = cdr.TfEncoder(bag.FRAME_TREE.parents, bag.FRAME_TREE.children, bag.FRAME_TREE.translations_m)
    ref = _reference(bag.TF_MESSAGE)
    for scale in (0.0, 0.3, 3.0):
        arms, hands = rng.normal(0, scale, (6, 3)), rng.normal(0, scale, (2, 16, 3))
        assert enc.encode(bag.frame_quaternions(arms, hands), t_ns) == ref(bag.tf_message(arms, hands, t_ns))


def test_tf_encoder_of_any_tree_and_its_errors():
    names = ["w", "ab", "abc", "abcd", "abcde", "é", ""]  # every string length mod 4, and a 2-byte UTF-8 name
    parents, children = names, names[::-1]
    tr = np.arange(len(names) * 3, dtype=np.float64).reshape(-1, 3) - 7.5
    q = np.random.default_rng(0).normal(size=(len(names), 4))
    transforms = []
    for k, (parent, child) in enumerate(zip(parents, children, strict=True)):
        transforms.append({
            "header": {"stamp": _stamp(5), "frame_id": parent},
            "child_frame_id": child,
            "transform": {"translation": dict(zip("xyz", map(float, tr[k]), strict=True)),
                          "rotation": dict(zip("xyzw", map(float, q[k]), strict=True))},
        })  # fmt: skip
    msg = {"transforms": transforms}
    assert cdr.TfEncoder(parents, children, tr).encode(q, 5) == _reference(bag.TF_MESSAGE)(msg)
    with pytest.raises(ValueError, match=r"expected rotations of shape \(7, 4\), got \(6, 4\)"):
        cdr.TfEncoder(parents, children, tr).encode(q[:6], 5)
    with pytest.raises(ValueError, match="one parent and one"):
        cdr.TfEncoder(parents[:3], children, tr)


@pytest.mark.parametrize("n_joints", [0, 1, 2, 16, 17])
def test_joint_state_is_the_reference_bytes(n_joints):
    rng = np.random.default_rng(n_joints)
    names = ["j" * (1 + i % 5) for i in range(n_joints)]
    pos = rng.normal(size=n_joints)
    for t_ns in STAMPS_NS:
        ref = _reference(bag.JOINT_STATE)({"header": _header(t_ns), "name": names, "position": pos.tolist(),
                                           "velocity": [], "effort": []})  # fmt: skip
        assert cdr.joint_state(t_ns, names, pos) == ref


def test_diagnostic_array_is_the_reference_bytes():
    statuses = [
        {"level": 0, "name": "b2h_robot: node", "message": "ok", "hardware_id": "",
         "values": [{"key": "seq", "value": "3"}, {"key": "t_s", "value": "0.016667"}]},
        {"level": 2, "name": "x", "message": "", "hardware_id": "ab", "values": []},
        {"level": 3, "name": "", "message": "stalled é", "hardware_id": "abc",
         "values": [{"key": "k" * i, "value": "v" * (7 - i)} for i in range(7)]},
    ]  # fmt: skip
    ref = _reference(bag.DIAGNOSTIC_ARRAY)
    for n in range(len(statuses) + 1):
        for t_ns in STAMPS_NS:
            assert cdr.diagnostic_array(t_ns, statuses[:n]) == ref({"header": _header(t_ns), "status": statuses[:n]})


def test_rotations_of_reads_back_what_encode_wrote_and_nothing_else():
    enc = cdr.TfEncoder(bag.FRAME_TREE.parents, bag.FRAME_TREE.children, bag.FRAME_TREE.translations_m)
    q = np.random.default_rng(2).normal(size=(enc.n, 4))
    data = enc.encode(q, 123_456_789_012)
    np.testing.assert_array_equal(enc.rotations_of(data), q)
    assert enc.rotations_of(data[:-8]) is None  # another length
    other = bytearray(data)
    other[40] ^= 0xFF  # a byte of a name, a count or a translation: another tree
    assert enc.rotations_of(bytes(other)) is None
    moved = cdr.TfEncoder(bag.FRAME_TREE.parents, bag.FRAME_TREE.children, bag.FRAME_TREE.translations_m + 0.01)
    assert moved.rotations_of(data) is None  # the same names with other rest offsets
