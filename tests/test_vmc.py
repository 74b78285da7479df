"""VMC receiver on a real loopback socket, with python-osc playing the tracker."""

from __future__ import annotations

import random
import socket
import struct
import time

import numpy as np
import pytest

pytest.importorskip("pythonosc", reason="python-osc (dev extra) plays the VMC tracker in these tests")
from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder  # noqa: E402
from pythonosc.osc_message_builder import OscMessageBuilder  # noqa: E402

from b2h_robot.node.stream import StreamConfig, StreamingInference  # noqa: E402
from b2h_robot.skeleton.body import arm_fk  # noqa: E402
from b2h_robot.skeleton.rotations import axis_rotation, matrix_to_quat, quat_multiply  # noqa: E402
from b2h_robot.sources.osc import OscError, decode_packet  # noqa: E402
from b2h_robot.sources.registry import make_source  # noqa: E402
from b2h_robot.sources.vmc import ARM_BONES, VmcCalibration, VmcSource, unity_to_canonical_quat  # noqa: E402

ID = np.array([0.0, 0.0, 0.0, 1.0])


def _q(axis: str, deg: float) -> np.ndarray:
    """A Unity-space rotation as a quaternion (the matrix algebra is the same in Unity's coordinates)."""
    return matrix_to_quat(axis_rotation(axis, np.radians(deg)))


def bone_msg(name: str, q, pos=(0.0, 0.0, 0.0)) -> bytes:
    m = OscMessageBuilder("/VMC/Ext/Bone/Pos")
    m.add_arg(name)
    for v in list(pos) + [float(x) for x in q]:
        m.add_arg(float(v), "f")
    return m.build().dgram


def time_msg(t: float) -> bytes:
    m = OscMessageBuilder("/VMC/Ext/T")
    m.add_arg(float(t), "f")
    return m.build().dgram


def other_msg(addr: str, *args) -> bytes:
    m = OscMessageBuilder(addr)
    for a in args:
        m.add_arg(a)
    return m.build().dgram


def bundle(parts: list[bytes]) -> bytes:
    from pythonosc.osc_message import OscMessage

    b = OscBundleBuilder(IMMEDIATELY)
    for p in parts:
        b.add_content(OscMessage(p))
    return b.build().dgram


class Tracker:
    """A VMC sender on its own UDP socket (a new one after restart())."""

    def __init__(self, addr):
        self.addr = addr
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.addr)

    def restart(self) -> None:
        self.sock.close()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def vmc():
    src = VmcSource(port=0)
    src.open()
    tr = Tracker(src.address)
    yield src, tr
    tr.close()
    src.close()


def poll_frames(src, n: int, timeout_s: float = 2.0) -> list:
    out = []
    deadline = time.monotonic() + timeout_s
    while len(out) < n and time.monotonic() < deadline:
        out.extend(src.poll())
        time.sleep(0.002)
    time.sleep(0.02)
    out.extend(src.poll())
    return out


# -- an avatar in Unity conventions with known arm angles --------------------------------------------

# arms hanging down: Unity's left arm rests along -X, turn it to -Y (about +Z by +90 deg); right arm
# rests along +X, turn it to -Y (about +Z by -90 deg)
HANG = {"LeftUpperArm": _q("Z", 90), "RightUpperArm": _q("Z", -90)}
# elbows bent so the forearm points forward (+Z in Unity and canonical): global = R_y(+-90), local =
# parent^-1 @ global
ELBOW_FWD = {
    "LeftLowerArm": quat_multiply(_q("Z", -90), _q("Y", 90)),
    "RightLowerArm": quat_multiply(_q("Z", 90), _q("Y", -90)),
}


def pose_parts(pose: dict[str, np.ndarray]) -> list[bytes]:
    return [bone_msg(b, pose.get(b, ID)) for b in ("Hips", "Spine", "Chest") + ARM_BONES]


def directions(arms_aa: np.ndarray) -> dict[str, np.ndarray]:
    pts, _ = arm_fk(arms_aa)
    unit = lambda v: v / np.linalg.norm(v)  # noqa: E731
    return {
        "left_upper": unit(pts[3] - pts[2]),
        "left_fore": unit(pts[4] - pts[3]),
        "right_upper": unit(pts[7] - pts[6]),
        "right_fore": unit(pts[8] - pts[7]),
    }


def test_unity_to_canonical_rule():
    assert np.allclose(unity_to_canonical_quat([0.1, 0.2, 0.3, 0.9]), [0.1, -0.2, -0.3, 0.9])


def test_bundled_pose_known_arm_angles(vmc):
    src, tr = vmc
    tr.send(bundle(pose_parts({**HANG, **ELBOW_FWD}) + [time_msg(12.5)]))
    frames = poll_frames(src, 1)
    assert len(frames) == 1
    f = frames[0]
    assert f.t_s == pytest.approx(12.5)
    d = directions(f.arms_aa)
    down, fwd = np.array([0, -1.0, 0]), np.array([0, 0, 1.0])
    assert np.allclose(d["left_upper"], down, atol=1e-5) and np.allclose(d["right_upper"], down, atol=1e-5)
    assert np.allclose(d["left_fore"], fwd, atol=1e-5) and np.allclose(d["right_fore"], fwd, atol=1e-5)
    # the canonical angles themselves: left shoulder -90 deg about Z (arm from +X down to -Y)
    assert np.allclose(f.arms_aa[2], [0, 0, -np.pi / 2], atol=1e-5)
    assert np.allclose(f.arms_aa[3], [0, 0, np.pi / 2], atol=1e-5)


def test_t_pose_is_canonical_rest(vmc):
    src, tr = vmc
    tr.send(bundle(pose_parts({})))  # no /VMC/Ext/T: the end of the bundle ticks
    (f,) = poll_frames(src, 1)
    assert np.allclose(f.arms_aa, 0.0, atol=1e-6)
    assert f.t_s == pytest.approx(f.t_arrival_s)


def test_plain_messages_shuffled_with_time_ticks(vmc):
    src, tr = vmc
    rng = random.Random(3)
    for k in range(5):
        parts = pose_parts({**HANG, **ELBOW_FWD}) + [other_msg("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0)]
        rng.shuffle(parts)
        for p in parts:
            tr.send(p)
        tr.send(time_msg(1.0 + k / 60))
    frames = poll_frames(src, 5)
    assert [round(f.t_s, 4) for f in frames] == [round(1.0 + k / 60, 4) for k in range(5)]
    for f in frames:
        assert np.allclose(directions(f.arms_aa)["left_fore"], [0, 0, 1], atol=1e-5)
    assert src.counters.rejected.get("unknown_address", 0) == 0  # /VMC/Ext/Root/Pos is known, not counted
    assert src.counters.ignored.get("unknown_address", 0) == 0


def test_shuffled_bundles_and_time_first(vmc):
    src, tr = vmc
    rng = random.Random(5)
    for k in range(4):
        parts = pose_parts(HANG)
        rng.shuffle(parts)
        tr.send(bundle([time_msg(2.0 + k / 30)] + parts))  # T first in the bundle: still this frame's time
    frames = poll_frames(src, 4)
    assert len(frames) == 4
    assert all(np.allclose(directions(f.arms_aa)["left_upper"], [0, -1, 0], atol=1e-5) for f in frames)


def test_plain_messages_without_time(vmc):
    src, tr = vmc
    for _ in range(3):
        for p in pose_parts(HANG):
            tr.send(p)
    frames = poll_frames(src, 3)
    assert len(frames) == 3  # a frame when every arm bone has been updated


def test_garbage_is_counted_and_never_stops_the_stream(vmc):
    src, tr = vmc
    rng = np.random.default_rng(0)
    garbage = [
        b"",
        b"\x00\x01\x02",
        rng.bytes(64),
        b"#bundle\x00" + b"\x00" * 8 + struct.pack(">i", 4096) + b"/VMC",  # element size past the end
        b"/VMC/Ext/Bone/Pos\x00\x00\x00,sff\x00\x00\x00\x00",  # truncated arguments
        bone_msg("LeftUpperArm", [0.0, 0.0, 0.0, 0.0]),  # zero quaternion
        bone_msg("LeftUpperArm", [float("nan"), 0.0, 0.0, 1.0]),  # NaN
        other_msg("/VMC/Ext/Bone/Pos", "LeftUpperArm", 1, 2),  # wrong argument types
        other_msg("/not/vmc", 1.0),
        bone_msg("LeftUpperArm", ID) + b"\x00" * 20000,  # oversized
        b"/VMC/Ext/T\x00\x00,s\x00\x00abc\x00",
    ]
    for g in garbage:
        tr.send(g)
    tr.send(bundle(pose_parts(HANG) + [other_msg("/VMC/Ext/Bone/Pos", "LeftLowerArm", 1.0), time_msg(3.0)]))
    frames = poll_frames(src, 1)
    assert len(frames) == 1 and np.allclose(directions(frames[0].arms_aa)["left_upper"], [0, -1, 0], atol=1e-5)
    rej = src.counters.rejected
    assert rej["malformed"] >= 4
    assert rej["oversized"] == 1
    assert rej["zero_quaternion"] == 1 and rej["non_finite"] == 1
    assert rej["bad_bone_args"] == 2 and rej["bad_time"] == 1
    assert "unknown_address" not in rej and src.counters.ignored["unknown_address"] == 1  # another program's OSC
    assert src.counters.accepted == 1
    assert np.all(np.isfinite(frames[0].arms_aa))


def test_burst_at_ten_times_the_rate_then_sender_restart(vmc):
    src, tr = vmc
    from b2h_robot.model import HandGenerator

    stream = StreamingInference(HandGenerator(), StreamConfig(lookahead_frames=2))
    n = 300
    frames = []
    for k in range(n):  # 600 Hz sender time, sent as fast as possible; the receiver polls every 10 datagrams
        tr.send(bundle(pose_parts(HANG) + [time_msg(100.0 + k / 600)]))  # (a 60 Hz node sees 10 per tick)
        if k % 10 == 9:
            frames.extend(src.poll())
    frames.extend(poll_frames(src, n - len(frames), timeout_s=3.0))
    assert len(frames) == n
    assert all(stream.push(f) for f in frames)
    tr.restart()  # a new process: new source port, its clock starts again near zero
    for k in range(10):
        tr.send(bundle(pose_parts({}) + [time_msg(0.5 + k / 60)]))
    later = poll_frames(src, 10)
    assert len(later) == 10
    assert all(stream.push(f) for f in later)
    assert stream.metrics.counters["clock_resets"] == 1
    out = stream.step(time.monotonic())
    assert np.all(np.isfinite(out.hands_aa))


def test_calibration_from_a_non_t_pose_avatar(vmc, tmp_path):
    """An avatar whose bones are not identity in its rest pose: capture the T-pose, then check angles."""
    src, tr = vmc
    src.calibration_out = tmp_path / "calib.json"
    rest = {
        "Hips": _q("Y", 10),
        "Chest": _q("X", -8),
        "LeftShoulder": _q("Z", 15),
        "RightShoulder": _q("Z", -15),
        "LeftUpperArm": quat_multiply(_q("Z", -15), _q("X", 30)),  # bone frame twisted, arm still along -X
        "RightUpperArm": quat_multiply(_q("Z", 15), _q("X", -30)),
        "LeftLowerArm": _q("X", 40),
        "RightLowerArm": _q("X", -40),
    }
    src.request_calibration()
    tr.send(bundle(pose_parts(rest) + [time_msg(1.0)]))
    (f_rest,) = poll_frames(src, 1)
    assert np.allclose(f_rest.arms_aa, 0.0, atol=1e-5)  # the captured pose is the canonical T-pose
    assert (tmp_path / "calib.json").is_file()

    # pose: the left upper arm hangs down. In world terms the arm turns by R_z(+90) (Unity); the new
    # local = parent_global^-1 @ R_z(90) @ rest_global of the bone.
    def glob(chain):
        g = ID
        for b in chain:
            g = quat_multiply(g, rest.get(b, ID))
        return g

    parent = glob(("Hips", "Spine", "Chest", "UpperChest", "LeftShoulder"))
    bone_rest_global = quat_multiply(parent, rest["LeftUpperArm"])
    target_global = quat_multiply(_q("Z", 90), bone_rest_global)
    local = quat_multiply(parent * np.array([-1, -1, -1, 1.0]), target_global)
    tr.send(bundle(pose_parts({**rest, "LeftUpperArm": local}) + [time_msg(1.1)]))
    (f,) = poll_frames(src, 1)
    d = directions(f.arms_aa)
    assert np.allclose(d["left_upper"], [0, -1, 0], atol=1e-5)
    assert np.allclose(d["right_upper"], [-1, 0, 0], atol=1e-5)  # untouched: still the T-pose

    # the saved calibration gives the same angles in a new receiver
    src2 = make_source(f"vmc://127.0.0.1:0?calibration={tmp_path / 'calib.json'}")
    src2.open()
    try:
        tr2 = Tracker(src2.address)
        tr2.send(bundle(pose_parts({**rest, "LeftUpperArm": local}) + [time_msg(1.2)]))
        (f2,) = poll_frames(src2, 1)
        tr2.close()
    finally:
        src2.close()
    assert np.allclose(f2.arms_aa, f.arms_aa, atol=1e-6)


def test_calibration_file_errors_name_the_field(tmp_path):
    p = tmp_path / "c.json"
    p.write_text('{"format": "b2h-vmc-calibration-v1", "bones": {"LeftUpperArm": [0, 0, 0]}}')
    with pytest.raises(ValueError, match=r"bones\.LeftUpperArm"):
        VmcCalibration.load(p)
    p.write_text('{"format": "other"}')
    with pytest.raises(ValueError, match="format"):
        VmcCalibration.load(p)
    (tmp_path / "d").mkdir()  # a folder and a binary file: a sentence naming them, not a bare [Errno 21] / codec error
    with pytest.raises(ValueError, match=r"d: a folder, expected a calibration file \(\.json\)"):
        VmcCalibration.load(tmp_path / "d")
    (tmp_path / "b.json").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(ValueError, match=r"b\.json: not a calibration file \(not text"):
        VmcCalibration.load(tmp_path / "b.json")


def test_osc_decoder_rejects_and_accepts():
    ok = decode_packet(bone_msg("Head", ID))
    assert ok.address == "/VMC/Ext/Bone/Pos" and ok.args[0] == "Head" and len(ok.args) == 8
    nested = bundle([bone_msg("Head", ID)])
    assert decode_packet(nested).elements[0].args[0] == "Head"
    for bad in (b"/abc", b"xyz\x00", b"#bundle\x00\x00\x00\x00\x00\x00\x00\x00\x01" + b"\x00\x00\x00\x05"):
        with pytest.raises(OscError):
            decode_packet(bad)


def test_calibration_requested_through_a_running_node(tmp_path):
    """``Node.request_calibration()`` (what SIGUSR1 calls in ``b2h-robot run``) captures the next frame."""
    import threading

    from b2h_robot.model import HandGenerator
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.sinks.record import RecordSink

    calib = tmp_path / "calib.json"
    src = VmcSource(port=0, calibration_out=calib)
    rec = RecordSink(tmp_path / "rec.npz")
    node = Node(StreamDriver(src, StreamingInference(HandGenerator())), [rec],
                LoopConfig(rate_hz=60.0, duration_s=1.6, status_every_s=0))  # fmt: skip
    rest = {"LeftUpperArm": _q("X", 25), "RightUpperArm": _q("X", -25), "LeftLowerArm": _q("Y", 20)}

    def play():
        while src.fileno() is None:
            time.sleep(0.005)
        tr = Tracker(src.address)
        for k in range(80):
            if k == 30:
                node.request_calibration()
            tr.send(bundle(pose_parts(rest) + [time_msg(10.0 + k / 60)]))
            time.sleep(1 / 60)
        tr.close()

    th = threading.Thread(target=play, daemon=True)
    th.start()
    node.run()
    th.join(5)
    assert calib.is_file()
    assert VmcCalibration.load(calib).rest_unity.keys() >= {"LeftUpperArm", "RightUpperArm", "LeftLowerArm"}
    from b2h_robot.formats.clip import load_clip

    arms = load_clip(tmp_path / "rec.npz").arms
    assert np.abs(arms[:25]).max() > 0.3  # before: the avatar's rest pose reads as a non-T-pose
    assert np.allclose(arms[-1], 0.0, atol=1e-4)  # after: the same pose is the canonical T-pose


def _frame_datagram(k: int, t: float, extra: bool = True) -> bytes:
    """A VSeeFace-like frame: trunk and arm bones, finger/leg bones, blend shapes, an int, a string, T."""
    parts = [other_msg("/VMC/Ext/Root/Pos", "root", 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)]
    for i, b in enumerate(("Hips", "Spine", "Chest") + ARM_BONES):
        parts.append(bone_msg(b, _q("Z", 10.0 * np.sin(0.1 * k + i)), pos=(0.01 * i, 0.0, 0.0)))
    if extra:
        parts += [bone_msg(f"LeftIndex{j}", _q("X", 5.0 * i + k)) for i, j in enumerate(("Proximal", "Intermediate"))]
        parts += [other_msg("/VMC/Ext/Blend/Val", "Joy", float(k % 7) / 7.0), other_msg("/VMC/Ext/OK", k % 2),
                  other_msg("/other/app", "hello", 1.5)]  # fmt: skip
    parts.append(time_msg(t))
    return bundle(parts)


def _run_source(datagrams: list[bytes], cache: bool):
    src = VmcSource("127.0.0.1", 0)
    if not cache:
        src._futile_layouts = 10**9  # never learn a layout: every datagram through the full decoder

    class Rx:
        def __init__(self) -> None:
            self.i = 0

        def recv_all(self):
            self.i += 1
            return [(datagrams[self.i - 1], float(self.i))] if self.i <= len(datagrams) else []

    src._rx = Rx()
    replay, src.replays = src._replay, 0

    def counted(*a):
        src.replays += 1
        return replay(*a)

    src._replay = counted
    out = []
    for _ in datagrams:
        out += [(f.t_s, f.t_arrival_s, f.arms_aa.tobytes()) for f in src.poll()]
    return out, src.counters.as_dict(), src


def test_layout_cache_replays_exactly_what_the_full_decoder_does():
    """Datagrams with the structure of the last decoded one replay its actions on the new numbers: same
    frames (bit for bit), same counters, under random byte mutations (numbers -> NaN/inf/zero quaternions,
    structure -> misses) and structure changes mid-stream."""
    rng = random.Random(7)
    base = [_frame_datagram(k, 0.1 + k / 60, extra=k < 150 or k > 220) for k in range(300)]
    stream = []
    for k, d in enumerate(base):
        b = bytearray(d)
        if k % 3 == 0:
            for _ in range(rng.randint(1, 4)):
                i = rng.randrange(16, len(b))
                b[i] = rng.choice([0x00, 0x7F, 0xFF, 0x80, rng.randrange(256)])
        if k % 17 == 0:
            b = b[: rng.randrange(1, len(b))]
        stream.append(bytes(b))
    cached, c_counts, src = _run_source(stream, cache=True)
    full, f_counts, _ = _run_source(stream, cache=False)
    assert cached == full and c_counts == f_counts
    assert len(full) > 150 and sum(c_counts["rejected"].values()) > 20  # the mutations were seen and counted
    assert src.replays > 150  # and most datagrams took the cached layout


def test_sender_that_stops_sending_time_is_followed(vmc):
    """A sender with /VMC/Ext/T followed on the same port by one without it (another program, a changed setting):
    after TIME_LOST_S of bones without T the receiver ticks at bundle ends again; it used to wait for a T forever,
    emitting nothing and counting nothing (the node stalled with no reason anywhere)."""
    import b2h_robot.sources.vmc as vmc_module

    TIME_LOST_S = getattr(vmc_module, "TIME_LOST_S", 1.0)
    src, tr = vmc
    for k in range(10):
        tr.send(bundle(pose_parts(HANG) + [time_msg(5.0 + k / 60)]))
    assert len(poll_frames(src, 10)) == 10
    frames = []
    t_end = time.monotonic() + TIME_LOST_S + 0.8
    while time.monotonic() < t_end:
        tr.send(bundle(pose_parts(HANG)))  # the same bones, no T
        time.sleep(1 / 60)
        frames += src.poll()
    frames += poll_frames(src, 0)
    assert len(frames) >= 20, (len(frames), src.counters.as_dict())
    assert all(f.t_s == f.t_arrival_s for f in frames)  # arrival-stamped, as for any sender without T
    tr.send(bundle(pose_parts(HANG) + [time_msg(9.0)]))  # and back: T again is used at once
    (f,) = poll_frames(src, 1)
    assert f.t_s == pytest.approx(9.0)


def test_other_programs_messages_in_used_frames_are_ignored_not_rejected(vmc):
    """A frame bundle that also carries another program's OSC (``/other/app``): every frame is used, so nothing is
    ``rejected`` (the node's ``dropped``); the message is counted ``unknown_address`` under ``ignored``.  Both the
    full decoder (first datagram) and the learnt layout (the rest) count it so; they used to count every used
    frame as rejected."""
    src, tr = vmc
    for k in range(20):
        tr.send(bundle(pose_parts(HANG) + [other_msg("/other/app", "hello", 1.5), time_msg(5.0 + k / 60)]))
    frames = poll_frames(src, 20)
    c = src.counters.as_dict()
    assert len(frames) == 20 and c["accepted"] == 20, c
    assert c["rejected"] == {}, c
    assert c["ignored"] == {"unknown_address": 20}, c


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ('["LeftUpperArm"]', r"not a calibration: the file holds an array, expected a JSON object"),
        ('{"format": "b2h-vmc-calibration-v1", "bones": {}}', r"field 'bones' has no LeftUpperArm, RightUpperArm"),
        ('{"format": "b2h-vmc-calibration-v1", "bones": {"LeftUpperArm": ["a", 0, 0, 1]}}',
         r"field 'bones\.LeftUpperArm' must be a finite non-zero \[x, y, z, w\] of 4 numbers, got \['a', 0, 0, 1\]"),
        ('{"format": "b2h-vmc-calibration-v1", "bones": {"LeftUpperArm": [[0], 0, 0, 1]}}',
         r"field 'bones\.LeftUpperArm' must be .* got \[\[0\], 0, 0, 1\]"),
        ('{"format": "b2h-vmc-calibration-v1", "bones": {"LeftUpperArm": [true, false, false, true]}}',
         r"field 'bones\.LeftUpperArm' must be .* got \[True, False, False, True\]"),
        ('{"format": "b2h-vmc-calibration-v1", "bones": {"LeftUpperArm": [1' + "0" * 400 + ', 0, 0, 1]}}',
         r"field 'bones\.LeftUpperArm' must be .* got \[10000.*\.\.\.$"),
    ],
    ids=["array", "no-bones", "string", "nested", "booleans", "huge-int"],
)
def test_calibration_files_wrong_in_every_way_are_one_line_errors(tmp_path, text, expected):
    """``b2h-robot run --source vmc://...?calibration=FILE`` refuses each with exit 2 and one line naming the file and
    the field; before: numpy's own words with no file ('could not convert string to float'), an OverflowError,
    booleans and an empty bone list taken as a calibration (the run went on with none)."""
    import os
    import subprocess
    import sys

    p = tmp_path / "c.json"
    p.write_text(text)
    with pytest.raises(ValueError, match=expected):
        VmcCalibration.load(p)
    proc = subprocess.run(
        [sys.executable, "-m", "b2h_robot", "run", "--source", f"vmc://127.0.0.1:0?calibration={p}", "--duration", "1",
         "--sink", f"record:{tmp_path / 'out.npz'}"],
        capture_output=True, text=True, timeout=120, env={**os.environ, "B2H_TRACEBACK": ""},
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    first = proc.stderr.strip().splitlines()[0]
    assert first.startswith(f"b2h-robot run: {p}: "), proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "out.npz").exists()


_CAPTURE_SCRIPT = """
import resource, socket, sys, time
from b2h_robot.sources.vmc import VmcSource
sys.path.insert(0, {tests!r})
from test_vmc import bundle, pose_parts, time_msg, HANG
src = VmcSource(port=0, calibration_out={out!r})
src.open()
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
src.request_calibration()
for k in range(50):
    tx.sendto(bundle(pose_parts(HANG) + [time_msg(1.0 + k / 60)]), src.address)
    time.sleep(0.005)
    if src.poll():
        break
print("captured" if src.calibration is not None else "none")
"""


def test_calibration_out_that_cannot_be_written_keeps_the_one_there(tmp_path):
    """SIGUSR1 with ``calibration_out`` over an existing calibration, and the write fails (here a real file size limit,
    as a full disk): the old file stays whole and loadable, no temporary is left, the calibration is used all the
    same and the error says so.  Before: ``write_text`` truncated the old calibration to the limit (unloadable)."""
    import os
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "calib.json"
    VmcCalibration({b: _q("X", 20) for b in ARM_BONES + ("Hips", "Spine", "Chest")}).save(out)
    before = out.read_bytes()
    assert len(before) > 300
    script = _CAPTURE_SCRIPT.format(tests=str(Path(__file__).parent), out=str(out), limit=200)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)})  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "captured"
    assert out.read_bytes() == before, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.json"]
    assert "not saved to" in proc.stderr and "File too large" in proc.stderr


def test_sigusr1_capture_is_logged_as_a_node_event_naming_the_file(tmp_path):
    """``kill -USR1`` a running ``b2h-robot run``: besides ``calibration_requested``, a line (JSON, as every other)
    says the calibration was captured and where it went; before, a capture said nothing (and a failed save printed a
    plain-text line into the JSON log)."""
    import json
    import signal
    import subprocess
    import sys

    out = tmp_path / "c.json"
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen(
        [sys.executable, "-m", "b2h_robot", "run", "--source", f"vmc://127.0.0.1:{port}?calibration_out={out}",
         "--sink", f"record:{tmp_path / 'rec.npz'}", "--duration", "20", "--log-format", "json"],
        stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        lines = []
        for line in proc.stderr:
            lines.append(line)
            if '"node_open"' in line:
                break
        tr = Tracker(("127.0.0.1", port))
        proc.send_signal(signal.SIGUSR1)
        for k in range(60):
            tr.send(bundle(pose_parts(HANG) + [time_msg(1.0 + k / 60)]))
            time.sleep(1 / 60)
        tr.close()
        deadline = time.monotonic() + 10
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        rest = proc.communicate(timeout=60)[1]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    events = [json.loads(x) for x in (lines + rest.splitlines()) if x.strip()]  # every line is a JSON object
    assert proc.returncode == 0
    assert VmcCalibration.load(out).rest_unity.keys() >= set(ARM_BONES)
    captured = [e for e in events if "calibration captured" in e["event"]]
    assert len(captured) == 1 and str(out) in captured[0]["event"], events


def test_an_output_over_the_loaded_calibration_is_refused_before_the_run(tmp_path):
    """``calibration=c.json`` with ``--metrics-out c.json``: refused (exit 2) naming both, the calibration untouched;
    before, the run went on and the metrics JSON replaced the calibration at exit (the source named no input)."""
    import subprocess
    import sys

    cal = tmp_path / "c.json"
    VmcCalibration({b: _q("X", 10) for b in ARM_BONES}).save(cal)
    before = cal.read_bytes()
    proc = subprocess.run(
        [sys.executable, "-m", "b2h_robot", "run", "--source", f"vmc://127.0.0.1:0?calibration={cal}",
         "--sink", f"record:{tmp_path / 'rec.npz'}", "--duration", "0.5", "--metrics-out", str(cal)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "--metrics-out" in proc.stderr and "the calibration file of vmc://" in proc.stderr, proc.stderr
    assert cal.read_bytes() == before
    assert not (tmp_path / "rec.npz").exists()


def test_calibration_out_may_be_the_loaded_calibration_but_no_other_output_may(tmp_path):
    """Load the last calibration and replace it with a new capture: ``calibration=c.json&calibration_out=c.json`` is
    one file read at start and written atomically on a capture, so it runs; ``--metrics-out c.json`` beside it is
    still refused, as an output over another output."""
    from b2h_robot.cli.main import main
    from b2h_robot.sources.vmc import from_uri

    cal = tmp_path / "c.json"
    VmcCalibration({b: _q("X", 10) for b in ARM_BONES}).save(cal)
    before = cal.read_bytes()
    src = from_uri(f"vmc://127.0.0.1:0?calibration={cal}&calibration_out={tmp_path}/./c.json")
    assert src.input_paths() == [] and [p for _, p in src.output_paths()] == [tmp_path / "." / "c.json"]
    uri = f"vmc://127.0.0.1:0?calibration={cal}&calibration_out={cal}"
    rec = ["--sink", f"record:{tmp_path / 'r.npz'}"]
    assert main(["run", "--source", uri, *rec, "--duration", "0.3", "--log-level", "error"]) == 0
    assert cal.read_bytes() == before  # nothing captured: the file as it was
    assert main(["run", "--source", uri, *rec, "--duration", "0.3", "--metrics-out", str(cal)]) == 2
    assert cal.read_bytes() == before


def test_a_sender_time_beyond_1e10_s_is_bad_time_as_udp_t_is(vmc):
    """QA: ``/VMC/Ext/T 3e38`` was taken as a frame time (the UDP source refuses ``t`` beyond 1e10 s as ``bad_t``);
    the node's clock mapping cannot keep such times.  In a bundle (the learnt-layout path too) and plain."""
    src, tr = vmc
    arms = [bone_msg(b, ID) for b in ARM_BONES]
    for k in range(3):  # the same layout three times: learnt, then replayed
        tr.send(bundle([*arms, time_msg(3e38 if k else 1.0)]))
    tr.send(time_msg(-2e10))
    frames = poll_frames(src, 1)
    assert [f.t_s for f in frames] == [1.0]
    assert src.counters.rejected["bad_time"] == 3
