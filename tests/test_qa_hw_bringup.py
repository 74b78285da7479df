"""QA of the ``hw`` bring-up workflow against the emulator over a real pty (the vendors' SDKs, no mocks)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")


def _ignore_sigint() -> None:  # what a non-interactive shell does to a command started with '&'
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_emulate_stops_cleanly_on_kill_and_removes_its_pty_folder(sig):
    """``kill PID`` (SIGTERM), a closed terminal (SIGHUP) and Ctrl-C (SIGINT, even when a shell started it in the
    background with SIGINT ignored) stop ``hw emulate`` like Ctrl-C: status 0, the counts printed, its
    /tmp/b2h-vbus-* folder removed.  Before, SIGTERM and SIGHUP killed it at once and left the folder behind, and
    SIGINT did nothing to an emulator started with '&'."""
    proc = subprocess.Popen([sys.executable, "-m", "b2h_robot", "hw", "emulate", "--hand", "amazinghand_right",
                             "--seconds", "60"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_ignore_sigint)  # fmt: skip
    try:
        path = proc.stdout.readline().strip()
        assert path.endswith("ttyB2H0"), path
        assert os.path.lexists(path)
        proc.send_signal(sig)
        _out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "instructions:" in err and "Traceback" not in err, err
    assert not Path(path).parent.exists()


def test_calibrating_again_keeps_the_earlier_calibration_as_bak(tmp_path, capsys):
    """A second ``hw calibrate`` (a retry, a slip of the hand, nobody moving the joints) replaced the first
    calibration file without a word; the earlier one is now kept as FILE.bak and the line that says where the
    new one went names it."""
    from b2h_robot.cli.main import main
    from b2h_robot.testing import virtual_bus_for_profile

    out = tmp_path / "c.toml"
    with virtual_bus_for_profile("amazinghand_right", position_ticks=500) as vb:
        argv = ["hw", "calibrate", "--port", vb.path, "--hand", "amazinghand_right", "--yes", "--range-seconds",
                "0.1", "--out", str(out)]  # fmt: skip
        assert main(argv) == 0
        first = out.read_text()
        assert "zero_ticks = 500" in first
        capsys.readouterr()
        for s in vb.emulator.servos:
            s.pos_ticks = 510.0  # the hand moved by hand (torque is off)
        assert main(argv) == 0
    said = capsys.readouterr().out
    bak = tmp_path / "c.toml.bak"
    assert bak.read_text() == first
    assert "zero_ticks = 510" in out.read_text()
    assert f"wrote {out} (the file that was there is kept as {bak})" in said
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml", "c.toml.bak"]


def test_scan_ids_picks_the_servos_shown_on_dynamixel_too(capsys):
    """``hw scan --protocol dynamixel --ids 0-3`` listed all 16 LEAP servos: --ids was silently ignored on
    Dynamixel (broadcast ping).  Now only those IDs are shown, and the others are counted on stderr."""
    from b2h_robot.cli.main import main
    from b2h_robot.testing import virtual_bus_for_profile

    with virtual_bus_for_profile("leap_right") as vb:
        assert main(["hw", "scan", "--port", vb.path, "--protocol", "dynamixel", "--bauds", "4000000",
                     "--ids", "0-3"]) == 0  # fmt: skip
        cap = capsys.readouterr()
        assert [ln.split()[1] for ln in cap.out.splitlines()[2:]] == ["0", "1", "2", "3"]
        assert "4000000 baud: 4 servo(s) (and 12 outside --ids)" in cap.err
        assert main(["hw", "scan", "--port", vb.path, "--protocol", "dynamixel", "--bauds", "4000000"]) == 0
        assert len(capsys.readouterr().out.splitlines()[2:]) == 16  # without --ids: everyone


def test_calibrate_says_once_a_second_how_long_is_left_and_who_moved(tmp_path, capsys):
    """The 10 s recording window of ``hw calibrate`` was silent: no sign it was running, nor whether the servos
    being moved were seen.  Now a line a second on stderr says the time and how many servos have moved."""
    import threading
    import time

    from b2h_robot.cli.main import main
    from b2h_robot.testing import virtual_bus_for_profile

    with virtual_bus_for_profile("amazinghand_right") as vb:
        def move_one():  # a hand moves one finger's servo, torque off, half a second into the window
            time.sleep(0.5)
            vb.emulator.servo(3).pos_ticks += 40

        t = threading.Thread(target=move_one)
        t.start()
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", "amazinghand_right", "--yes",
                     "--range-seconds", "2.5", "--out", str(tmp_path / "c.toml")]) == 0  # fmt: skip
        t.join()
    err = capsys.readouterr().err
    assert "  1 of 2.5 s: 1 of 8 servos moved so far" in err, err
    assert "  2 of 2.5 s: 1 of 8 servos moved so far" in err, err


def test_a_long_feetech_scan_says_what_it_is_doing(capsys):
    """``hw scan --protocol feetech-scs --ids 0-252`` pings ID after ID: 18 s a baud at the default latency, with
    nothing printed until the baud was done.  Now it says so when it starts and every 50 IDs."""
    from b2h_robot.cli.main import main
    from b2h_robot.testing import EmulatedServo, FeetechEmulator, VirtualBus

    with VirtualBus(FeetechEmulator([EmulatedServo(3, "SCS0009"), EmulatedServo(70, "SCS0009")])) as vb:
        assert main(["hw", "scan", "--port", vb.path, "--protocol", "feetech-scs", "--bauds", "1000000",
                     "--ids", "0-120", "--latency-ms", "1"]) == 0  # fmt: skip
    cap = capsys.readouterr()
    assert [ln.split()[1] for ln in cap.out.splitlines()[2:]] == ["3", "70"]
    lines = cap.err.splitlines()
    assert lines[0] == "  1000000 baud: pinging 121 IDs one by one..."
    assert "... 50 of 121 IDs, 1 servo(s) so far" in lines[1] and "... 100 of 121 IDs, 2 servo(s) so far" in lines[2]


def test_a_wrong_baud_is_named_with_a_hint_to_scan(tmp_path, capsys):
    """``hw calibrate --baud 1000000`` on a 4 Mbaud LEAP said only 'servo 0 does not answer'; ``hw status`` and
    ``hw ping`` printed rows of NO REPLY and nothing else.  Each now names the baud it tried and points at scan."""
    from b2h_robot.cli.main import main
    from b2h_robot.testing import virtual_bus_for_profile

    with virtual_bus_for_profile("leap_right") as vb:
        for action, extra in [("calibrate", ["--yes", "--range-seconds", "0.1", "--out", str(tmp_path / "c.toml")]),
                              ("status", []), ("ping", [])]:  # fmt: skip
            assert main(["hw", action, "--port", vb.path, "--hand", "leap_right", "--baud", "1000000", *extra]) == 1
            err = capsys.readouterr().err
            assert "answer" in err and " at 1000000 baud (dynamixel)" in err and "hw scan" in err, (action, err)
            assert "Traceback" not in err
        assert main(["hw", "ping", "--port", vb.path, "--hand", "leap_right"]) == 0
        assert "hw scan" not in capsys.readouterr().err
    assert not (tmp_path / "c.toml").exists()
