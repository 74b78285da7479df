"""``b2h-robot hw ...`` against the virtual bus."""

from __future__ import annotations

import io
import shutil
import subprocess
import sys
import time

import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

from b2h_robot.bus.tables import model_by_name  # noqa: E402
from b2h_robot.cli.hw import _parse_ids  # noqa: E402
from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.testing import (  # noqa: E402
    DynamixelEmulator,
    EmulatedServo,
    FeetechEmulator,
    VirtualBus,
    virtual_bus_for_profile,
)


def test_scan_finds_servos_at_their_bauds(capsys):
    servos = [EmulatedServo(0, "XC330-M288-T", baud_code=6), EmulatedServo(1, "XC330-M288-T", baud_code=3),
              EmulatedServo(2, "XM430-W350-T", baud_code=1)]  # fmt: skip
    with VirtualBus(DynamixelEmulator(servos)) as vb:
        assert main(["hw", "scan", "--port", vb.path, "--protocol", "dynamixel", "--latency-ms", "4"]) == 0
    out = capsys.readouterr().out
    lines = [ln.split() for ln in out.splitlines()[2:]]
    assert [(ln[0], ln[1], ln[2]) for ln in lines] == [("57600", "2", "XM430-W350-T"), ("1000000", "1", "XC330-M288-T"),
                                                       ("4000000", "0", "XC330-M288-T")]  # fmt: skip


def test_scan_feetech_by_ping(capsys):
    with VirtualBus(FeetechEmulator([EmulatedServo(3, "SCS0009"), EmulatedServo(5, "SCS0009")])) as vb:
        assert main(["hw", "scan", "--port", vb.path, "--protocol", "feetech-scs", "--bauds", "1000000",
                     "--ids", "1-6"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert [ln.split()[1:3] for ln in out.splitlines()[2:]] == [["3", "SCS0009"], ["5", "SCS0009"]]


def test_ping_checks_models_against_the_profile(capsys):
    with virtual_bus_for_profile("amazinghand_right") as vb:
        assert main(["hw", "ping", "--port", vb.path, "--hand", "amazinghand_right"]) == 0
        vb.emulator.silence(4)
        assert main(["hw", "ping", "--port", vb.path, "--hand", "amazinghand_right"]) == 1
    out = capsys.readouterr().out
    assert "NO REPLY" in out and out.count(" ok") >= 8 + 7


def test_status_table(capsys):
    with virtual_bus_for_profile("leap_right") as vb:
        vb.emulator.inject_error(3, "overheating")
        assert main(["hw", "status", "--port", vb.path, "--hand", "leap_right"]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln for ln in out.splitlines()[3:]}
    assert len(rows) == 16 and "overheating" in rows["3"] and "XC330-M288-T" in rows["0"]
    assert "+0.000" in rows["1"]  # at rest (2048 ticks = straight finger)


@pytest.mark.parametrize("protocol,model", [("dynamixel", "XC330-M288-T"), ("feetech-scs", "SCS0009")])
def test_without_baud_or_profile_the_factory_baud_is_used(protocol, model, capsys):
    """A new servo straight from the box answers bring-up commands given only --protocol (Dynamixel X: 57 600
    baud; Feetech: 1 Mbaud), as docs/bringup.md shows them."""
    emu = DynamixelEmulator([EmulatedServo(1, model)]) if protocol == "dynamixel" else \
        FeetechEmulator([EmulatedServo(1, model)])  # fmt: skip
    with VirtualBus(emu) as vb:
        assert main(["hw", "set-id", "--port", vb.path, "--protocol", protocol, "--id", "1", "--new-id", "4",
                     "--yes"]) == 0  # fmt: skip
        assert emu.servos[0].id == 4
        assert main(["hw", "ping", "--port", vb.path, "--protocol", protocol, "--id", "9"]) == 1  # nobody at 9
    assert "NO REPLY" in capsys.readouterr().out


def test_calibrate_writes_a_file_beside_the_profile_not_eeprom(tmp_path, capsys):
    src = load_hand_profile("gripper_sts3215").source_path
    prof = tmp_path / "gripper_sts3215.toml"
    shutil.copy(src, prof)
    with virtual_bus_for_profile("gripper_sts3215") as vb:
        servo = vb.emulator.servo(6)
        flash_before = bytes(servo.flash)
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", str(prof), "--yes", "--range-seconds", "0.2"]) == 0
        assert bytes(servo.flash) == flash_before
        assert vb.emulator.stats.count("sync_write") == 0
    err = capsys.readouterr().err
    assert "full range for 0.2 s." in err  # not "for 0 s"
    # nobody moved the emulated joint: said on stderr and in the file (it wrote min = max = zero without a word)
    assert "warning: servo(s) [6] did not move during the 0.2 s of recording" in err
    text = (tmp_path / "gripper_sts3215.calibration.toml").read_text()
    assert "# WARNING: servo(s) [6] did not move" in text
    zero = load_hand_profile("gripper_sts3215").actuator_ticks(load_hand_profile("gripper_sts3215").rest_rad)[0]
    assert "id = 6" in text and f"zero_ticks = {zero}" in text and "min_ticks" in text


@pytest.mark.parametrize("protocol,model", [("dynamixel", "XC330-M288-T"), ("feetech-sts", "STS3215")])
def test_set_id(protocol, model, monkeypatch, capsys):
    kw = {"baud_code": 6} if protocol == "dynamixel" else {}
    emu = DynamixelEmulator([EmulatedServo(1, model, **kw)]) if protocol == "dynamixel" else \
        FeetechEmulator([EmulatedServo(1, model)])  # fmt: skip
    baud = "4000000" if protocol == "dynamixel" else "1000000"
    with VirtualBus(emu) as vb:
        args = ["hw", "set-id", "--port", vb.path, "--protocol", protocol, "--baud", baud, "--id", "1",
                "--new-id", "7"]  # fmt: skip
        monkeypatch.setattr("builtins.input", lambda _prompt: "n")
        assert main(args) == 1 and emu.servos[0].id == 1
        assert main([*args, "--yes"]) == 0
        assert emu.servos[0].id == 7
        emu.servos[0].power_cycle()
        assert emu.servos[0].id == 7  # persisted (Feetech: the lock was opened around the write)


def test_emulate_prints_a_path_that_the_other_tools_open():
    proc = subprocess.Popen([sys.executable, "-m", "b2h_robot", "hw", "emulate", "--hand", "leap_right",
                             "--seconds", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    try:
        path = proc.stdout.readline().strip()
        assert path.endswith("ttyB2H0"), path
        t0 = time.monotonic()
        rc = subprocess.run([sys.executable, "-m", "b2h_robot", "hw", "ping", "--port", path, "--hand", "leap_right"],
                            capture_output=True, text=True, timeout=60)  # fmt: skip
        assert rc.returncode == 0, rc.stdout + rc.stderr
        assert rc.stdout.count(" ok") == 16 and time.monotonic() - t0 < 30
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_set_baud_dynamixel():
    emu = DynamixelEmulator([EmulatedServo(3, "XC330-M288-T", baud_code=1)])  # factory default: 57600
    with VirtualBus(emu) as vb:
        assert main(["hw", "set-baud", "--port", vb.path, "--protocol", "dynamixel", "--baud", "57600", "--id", "3",
                     "--new-baud", "4000000", "--yes"]) == 0  # fmt: skip
        assert emu.servos[0].get("baud_rate") == 6


def test_status_shows_each_servo_against_its_limits(capsys):
    with virtual_bus_for_profile("leap_right", position_ticks={1: 0, 6: 2100, 14: 1230}) as vb:
        assert main(["hw", "status", "--port", vb.path, "--hand", "leap_right"]) == 0
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln for ln in out.splitlines()[3:19]}
    assert "1843..3502" in rows["1"] and "OUT 162.0 deg below (1843 ticks)" in rows["1"]
    assert "inside" in rows["6"] and "inside" in rows["0"]
    assert "OUT 3.2 deg below (36 ticks)" in rows["14"]  # 1230 vs 1266: inside the 5.7 deg tolerance
    assert "servo 1 (index_mcp): reads 0 ticks" in out and "the sink refuses to turn torque on" in out
    assert "servo 14 (thumb_mcp): reads 1230 ticks" in out and "the sink eases it in" in out


# ------------------------------------------------------------------------------------------ user mistakes
NOPE = "/dev/ttyNOPE"  # no such port: each mistake must be found before the port is opened ("no such serial port")


@pytest.mark.parametrize("argv,words", [
    (["calibrate", "--port", NOPE, "--hand", "leap_right", "--range-seconds", "nan", "--yes"],
     "--range-seconds must be a finite number > 0, got nan"),
    (["calibrate", "--port", NOPE, "--hand", "leap_right", "--range-seconds", "-1", "--yes"],
     "--range-seconds must be a finite number > 0, got -1.0"),
    (["calibrate", "--port", NOPE, "--hand", "leap_right", "--range-seconds", "0"], "--range-seconds must be"),
    (["calibrate", "--port", NOPE, "--hand", "leap_right", "--range-seconds", "inf"], "--range-seconds must be"),
    (["calibrate", "--port", NOPE, "--hand", "leap_right", "--out", "/proc/b2h-calib.toml"], "--out: cannot write in"),
    (["ping", "--port", NOPE, "--protocol", "dynamixel", "--id", "1", "--latency-ms", "-1"],
     "--latency-ms must be a finite number >= 0, got -1.0"),
    (["ping", "--port", NOPE, "--protocol", "dynamixel", "--id", "1", "--latency-ms", "nan"], "--latency-ms must be"),
    (["status", "--port", NOPE, "--hand", "leap_right", "--latency-ms", "inf"], "--latency-ms must be"),
    (["ping", "--port", NOPE, "--protocol", "dynamixel", "--id", "1", "--baud", "12345"],
     "--baud 12345 is not supported by dynamixel; choose from [9600, 57600"),
    (["scan", "--port", NOPE, "--protocol", "feetech-scs", "--ids", "20-0"], "--ids: '20-0' is an empty range"),
    (["scan", "--port", NOPE, "--protocol", "feetech-scs", "--ids", "abc"],
     "--ids: 'abc' is not an ID range like 0-20"),
    (["scan", "--port", NOPE, "--protocol", "feetech-scs", "--ids", "1,,3"], "--ids: '' is not an ID range"),
    (["scan", "--port", NOPE, "--protocol", "feetech-scs", "--ids", "0-300"], "--ids: servo IDs must be in 0..252"),
    (["scan", "--port", NOPE, "--protocol", "dynamixel", "--bauds", "57600,abc"],
     "--bauds: 'abc' is not a baud rate like 57600"),
    (["scan", "--port", NOPE, "--protocol", "feetech-sts", "--bauds", "1000000,4000000"],
     "--bauds 4000000 is not supported by feetech-sts; choose from"),
    (["scan", "--port", NOPE, "--latency-ms", "-2"], "--latency-ms must be"),
    (["set-id", "--port", NOPE, "--protocol", "dynamixel", "--id", "300", "--new-id", "4"],
     "--id must be a servo ID in 0..252, got 300"),
    (["set-id", "--port", NOPE, "--protocol", "dynamixel", "--id", "4", "--new-id", "4"], "nothing to change"),
    (["set-baud", "--port", NOPE, "--protocol", "dynamixel", "--id", "1", "--new-baud", "57600"], "nothing to change"),
    (["set-baud", "--port", NOPE, "--protocol", "dynamixel", "--id", "1", "--new-baud", "12345"],
     "--new-baud 12345 is not supported by dynamixel"),
    (["emulate", "--protocol", "dynamixel", "--latency-extra-ms", "-5"],
     "--latency-extra-ms must be a finite number >= 0, got -5.0"),
    (["emulate", "--protocol", "dynamixel", "--latency-extra-ms", "inf"], "--latency-extra-ms must be"),
    (["emulate", "--protocol", "dynamixel", "--corrupt", "2"], "--corrupt must be a probability in [0, 1], got 2.0"),
    (["emulate", "--protocol", "dynamixel", "--drop", "-1"], "--drop must be a probability in [0, 1], got -1.0"),
    (["emulate", "--protocol", "dynamixel", "--drop", "nan"], "--drop must be a probability in [0, 1], got nan"),
])  # fmt: skip
def test_option_mistakes_are_one_line_exit_2_before_the_port_opens(argv, words, capsys):
    assert main(["hw", *argv]) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("  (B2H_TRACEBACK")]
    assert lines == [lines[0]] and lines[0].startswith("b2h-robot hw: ") and words in lines[0], err
    assert "Traceback" not in err and "_prob" not in err and "latency_s" not in err


def test_id_ranges():
    assert _parse_ids("0-3") == [0, 1, 2, 3]
    assert _parse_ids(" 5 , 7-8") == [5, 7, 8]
    assert _parse_ids("9-9") == [9]


def _folder_as_calibration(tmp_path):
    """A copy of gripper_sts3215's profile whose default calibration path is a folder."""
    prof = tmp_path / "gripper_sts3215.toml"
    shutil.copy(load_hand_profile("gripper_sts3215").source_path, prof)
    (tmp_path / "gripper_sts3215.calibration.toml").mkdir()
    return prof


def test_calibrate_checks_its_output_before_it_touches_the_servos(tmp_path, capsys):
    prof = _folder_as_calibration(tmp_path)
    (tmp_path / "afile").write_text("x")
    cases = [([], "the calibration file beside gripper_sts3215's profile (give --out FILE): "),
             (["--out", str(tmp_path)], f"--out: {tmp_path} is a folder"),
             (["--out", str(tmp_path / "afile" / "c.toml")], "--out: cannot create the folder")]  # fmt: skip
    with virtual_bus_for_profile("gripper_sts3215") as vb:
        for extra, words in cases:
            assert main(["hw", "calibrate", "--port", vb.path, "--hand", str(prof), "--yes", "--range-seconds",
                         "0.1", *extra]) == 2  # fmt: skip
            err = capsys.readouterr().err
            assert words in err and "Traceback" not in err, (extra, err)
        assert sum(vb.emulator.stats.instructions.values()) == 0  # not even a ping; torque not turned off


def test_calibrate_prints_the_calibration_when_it_cannot_be_written_after_all(tmp_path, monkeypatch, capsys):
    def full_disk(*_a, **_k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("os.fsync", full_disk)
    earlier = tmp_path / "c.toml"
    earlier.write_text("# an earlier calibration\n")
    with virtual_bus_for_profile("gripper_sts3215") as vb:
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", "gripper_sts3215", "--yes", "--range-seconds",
                     "0.1", "--out", str(earlier)]) == 1  # fmt: skip
    cap = capsys.readouterr()
    assert "id = 6" in cap.out and "zero_ticks = " in cap.out
    assert "No space left on device" in cap.err and "printed above" in cap.err
    # the file that was there is untouched (not truncated, not half-written), and no temporary file is left
    assert earlier.read_text() == "# an earlier calibration\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.toml"]


def test_eof_at_a_confirmation_is_no_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "stdin", io.StringIO(""))  # stdin closed: input() raises EOFError
    emu = DynamixelEmulator([EmulatedServo(1, "XC330-M288-T")])
    with VirtualBus(emu) as vb:
        base = ["--port", vb.path, "--protocol", "dynamixel", "--id", "1"]
        assert main(["hw", "set-id", *base, "--new-id", "5"]) == 1
        assert main(["hw", "set-baud", *base, "--new-baud", "1000000"]) == 1
        assert emu.stats.count("write") == 0 and emu.servos[0].id == 1 and emu.servos[0].get("baud_rate") == 1
    err = capsys.readouterr().err
    assert err.count("b2h-robot hw: no answer on stdin; pass --yes to confirm") == 2 and "EOFError" not in err, err
    prof = _folder_as_calibration(tmp_path)
    out = tmp_path / "c.toml"
    with virtual_bus_for_profile("gripper_sts3215") as vb:
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", str(prof), "--out", str(out)]) == 1
        position = model_by_name("STS3215").table["present_position"].address
        reads = [params[0] for _t, name, _id, params in vb.emulator.stats.log if name == "read"]
        assert reads and position not in reads  # no zero pose was recorded (a ping and torque off came before)
    err = capsys.readouterr().err
    assert "no answer on stdin" in err and "EOFError" not in err and not out.exists()
