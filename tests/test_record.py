"""The record sink: clip layout, robot joint names in meta, hands appearing late, registry URIs."""

from __future__ import annotations

import numpy as np
import pytest

from b2h_robot.common.uri import UriError
from b2h_robot.formats.clip import load_clip
from b2h_robot.retarget.command import RobotCommand
from b2h_robot.sinks.base import NodeFrame
from b2h_robot.sinks.record import RecordSink
from b2h_robot.sinks.registry import make_sink


def _frame(seq, robot=None, status="ok"):
    return NodeFrame(seq=seq, t_s=seq / 60, arms_aa=np.full((6, 3), 0.01 * seq), hands_aa=np.zeros((2, 16, 3)),
                     robot=robot or {}, status=status, t_in_s=None if seq == 0 else 100 + seq / 60)  # fmt: skip


def test_round_trip_with_a_hand_that_appears_late(tmp_path):
    sink = make_sink(f"record:{tmp_path / 'r.npz'}")
    assert isinstance(sink, RecordSink)
    sink.set_rate(60)
    sink.open()
    cmd = lambda s: RobotCommand("gripper_sts3215", ("grip",), np.array([0.1 * s]), s / 60)  # noqa: E731
    sink.write(_frame(0, status="warmup"))
    sink.write(_frame(1, {"gripper_sts3215": cmd(1)}))
    sink.write(_frame(2, {"gripper_sts3215": cmd(2)}, status="stalled"))
    sink.close()
    sink.close()  # safe twice
    c = load_clip(tmp_path / "r.npz")
    assert c.fps == 60 and c.n_frames == 3
    assert np.allclose(c.arms[2], 0.02)
    g = c.extra["robot_gripper_sts3215"]
    assert g.shape == (3, 1) and np.isnan(g[0, 0]) and np.allclose(g[1:, 0], [0.1, 0.2])
    assert c.meta["robot_gripper_sts3215"] == ["grip"]
    assert [c.meta["status_names"][i] for i in c.extra["status"]] == ["warmup", "ok", "stalled"]
    assert np.isnan(c.extra["t_in_s"][0]) and c.extra["t_in_s"][1] == pytest.approx(100 + 1 / 60)
    assert list(c.extra["seq"]) == [0, 1, 2]


def test_uri_options(tmp_path):
    s = make_sink(f"record:{tmp_path / 'x.npz'}?hands=leap_left,leap_right")
    assert s.hands == ("leap_left", "leap_right") and s.hand is None
    assert make_sink(f"record:{tmp_path / 'y.npz'}?hands=leap_right").hand == "leap_right"
    with pytest.raises(UriError, match="path"):
        make_sink("record:")
    with pytest.raises(UriError, match="unknown parameter"):
        make_sink(f"record:{tmp_path / 'z.npz'}?compress=9")
    with pytest.raises(UriError, match="unknown scheme 'printer'"):
        make_sink("printer:lp0")
    with pytest.raises(Exception, match="nosuchhand"):
        make_sink(f"record:{tmp_path / 'z.npz'}?hands=nosuchhand")


@pytest.mark.parametrize("suffix", [".npz", ".mcap"])
def test_a_run_refused_as_it_opens_keeps_an_earlier_recording(tmp_path, capsys, suffix):
    """`b2h-robot run` refused when its source opens (the UDP port held by another program) records no frame: the
    recording already at the path stays as it was (the .npz recorder wrote an empty clip over it, the MCAP one
    truncated it when it opened)."""
    import socket

    from b2h_robot.cli.main import main

    if suffix == ".mcap":
        pytest.importorskip("mcap", reason="the [mcap] extra is not installed")
    rec = tmp_path / f"session{suffix}"
    rec.write_bytes(b"yesterday's recording")
    taken = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    taken.bind(("127.0.0.1", 0))
    port = taken.getsockname()[1]
    try:
        rc = main(["run", "--source", f"udp://127.0.0.1:{port}?profile=nao", "--sink", f"record:{rec}",
                   "--duration", "1", "--log-level", "error"])  # fmt: skip
    finally:
        taken.close()
    assert rc == 2 and f"cannot bind UDP 127.0.0.1:{port}" in capsys.readouterr().err
    assert rec.read_bytes() == b"yesterday's recording"
    assert sorted(p.name for p in tmp_path.iterdir()) == [rec.name]  # no temporary file left either


def test_a_recorder_that_got_no_frame_writes_nothing_and_says_so(tmp_path):
    s = RecordSink(tmp_path / "new" / "r.npz")
    s.open()
    assert (tmp_path / "new").is_dir()  # made by open (the path is checked before the run)
    s.close()
    assert not (tmp_path / "new").exists()  # nothing recorded: no file, and the folder it made is gone again
    s = RecordSink(tmp_path / "r.npz")
    s.open()
    s.close()
    assert not (tmp_path / "r.npz").exists()
    assert s.metrics()["frames"] == 0 and "no file written" in s.metrics()["not_written"]
    s = RecordSink(tmp_path / "r.npz")
    s.open()
    s.write(_frame(0))
    s.close()
    assert load_clip(tmp_path / "r.npz").n_frames == 1 and "not_written" not in s.metrics()


def test_hands_that_name_no_hand_are_refused():
    for uri in ("record:x.npz?hands=,,", "record:x.npz?hands=%20", "record:x.npz?hand=,"):
        with pytest.raises(UriError, match="names no hand"):
            make_sink(uri)
    assert make_sink("record:x.npz?hands=leap_right,").hands == ("leap_right",)
