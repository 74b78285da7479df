"""QA2: ``hw emulate`` honours --baud and --protocol, or refuses them naming the option.

Before, ``--hand leap_right --baud 57600`` still answered only at 4 Mbaud, ``--protocol dynamixel --baud 12345``
answered at 57600 and ``--hand leap_right --protocol feetech-scs`` emulated Dynamixel servos.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

import b2h_robot.testing as testing
from b2h_robot.cli.main import main


@pytest.fixture
def emulated(monkeypatch):
    """Runs ``hw emulate`` in-process for a moment; returns the emulators it started."""
    made = []
    real = testing.VirtualBus

    def capture(emu):
        made.append(emu)
        return real(emu)

    monkeypatch.setattr(testing, "VirtualBus", capture)

    def run(*argv: str):
        made.clear()
        assert main(["hw", "emulate", *argv, "--seconds", "0.05"]) == 0
        (emu,) = made
        return emu

    return run


@pytest.mark.parametrize("argv, protocol, baud", [
    (["--hand", "leap_right"], "dynamixel", 4_000_000),
    (["--hand", "leap_right", "--baud", "57600"], "dynamixel", 57_600),
    (["--hand", "leap_right", "--protocol", "dynamixel", "--baud", "1000000"], "dynamixel", 1_000_000),
    (["--hand", "amazinghand_right", "--baud", "500000"], "feetech-scs", 500_000),
    (["--protocol", "dynamixel"], "dynamixel", 57_600),  # the factory baud
    (["--protocol", "dynamixel", "--baud", "4000000"], "dynamixel", 4_000_000),
    (["--protocol", "feetech-sts", "--baud", "115200"], "feetech-sts", 115_200),
])  # fmt: skip
def test_emulated_servos_listen_at_the_baud_asked_for(emulated, argv, protocol, baud, capsys):
    emu = emulated(*argv)
    assert emu.protocol == protocol
    assert {emu.baud_of(s) for s in emu.servos} == {baud}
    assert f"at {baud} baud" in capsys.readouterr().err


@pytest.mark.parametrize("argv, words", [
    (["--hand", "leap_right", "--protocol", "feetech-scs"],
     "--protocol feetech-scs does not match leap_right's dynamixel"),
    (["--hand", "amazinghand_right", "--protocol", "dynamixel"], "--protocol dynamixel does not match"),
    (["--protocol", "dynamixel", "--baud", "12345"], "--baud 12345 is not supported by dynamixel; choose from"),
    (["--hand", "leap_right", "--baud", "500000"], "--baud 500000 is not supported by dynamixel"),
    (["--hand", "amazinghand_right", "--baud", "4000000"], "--baud 4000000 is not supported by feetech-scs"),
    (["--protocol", "feetech-sts", "--baud", "0"], "--baud 0 is not supported by feetech-sts"),
])  # fmt: skip
def test_contradicting_or_unsupported_options_are_refused_naming_the_option(argv, words, capsys):
    assert main(["hw", "emulate", *argv, "--seconds", "0.05"]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err and "emulating" not in err, err


def test_emulate_at_another_baud_answers_there_and_not_at_the_profile_baud():
    argv = [sys.executable, "-m", "b2h_robot", "hw", "emulate", "--hand", "leap_right", "--baud", "57600",
            "--seconds", "30"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        path = proc.stdout.readline().strip()
        assert path.endswith("ttyB2H0"), path

        def ping(*extra: str) -> subprocess.CompletedProcess:
            return subprocess.run([sys.executable, "-m", "b2h_robot", "hw", "ping", "--port", path, "--hand",
                                   "leap_right", *extra], capture_output=True, text=True, timeout=60)  # fmt: skip

        ok = ping("--baud", "57600")
        assert ok.returncode == 0 and ok.stdout.count(" ok") == 16, ok.stdout + ok.stderr
        quiet = ping("--id", "0")  # the profile's 4 Mbaud: nobody there
        assert quiet.returncode == 1 and "NO REPLY" in quiet.stdout, quiet.stdout + quiet.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=10)
