"""QA3 of the ``hw`` bring-up tools against the emulator over a real pty (the vendors' SDKs, no mocks): the Feetech
EEPROM lock after a failed set-baud / set-id, a port lost while calibrating, model numbers and --out at calibrate,
--new-id against the profile's IDs."""

from __future__ import annotations

import threading
import time

import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

from b2h_robot.bus.tables import model_by_name  # noqa: E402
from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.testing import EmulatedServo, FeetechEmulator, VirtualBus, virtual_bus_for_profile  # noqa: E402

STS = model_by_name("STS3215").table


def _on_write_to(emu, register: str, action) -> None:
    """``action()`` once, just before the servo acts on the first write to ``register`` (on the emulator's thread)."""
    address = STS[register].address
    done = []

    def hook(name, _sid, params):
        if name == "write" and params and params[0] == address and not done:
            done.append(1)
            action()

    emu.on_instruction = hook


def _lost_reply(emu):
    def action():
        emu.faults.drop_next = 1  # the servo takes the write; its reply never comes

    return action


@pytest.mark.parametrize("command, register", [
    (["set-baud", "--id", "1", "--new-baud", "500000"], "baud_rate"),
    (["set-id", "--id", "1", "--new-id", "7"], "id"),
])  # fmt: skip
def test_a_failed_feetech_change_closes_the_eeprom_lock_where_the_servo_answers(command, register, capsys):
    """The reply to the baud (ID) write is lost: the servo has switched, the tool gives up.  Before, the EEPROM
    lock stayed open (lock = 0: every later EEPROM write kept over a power cycle); now it is closed at the baud / ID
    the servo answers at, and the error says so."""
    servo = EmulatedServo(1, "STS3215")
    emu = FeetechEmulator([servo])
    with VirtualBus(emu) as vb:
        _on_write_to(emu, register, _lost_reply(emu))
        rc = main(["hw", *command, "--port", vb.path, "--protocol", "feetech-sts", "--baud", "1000000", "--yes"])
        vb.drain()
        assert rc == 1
        assert servo.get(register) == (1 if register == "baud_rate" else 7)  # it did switch (code 1: 500000)
        assert servo.get("lock") == 1, "the EEPROM lock was left open"
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "EEPROM lock (lock) is closed again" in lines[0], err
    now = "answers at 500000 baud now" if register == "baud_rate" else "answers at its new ID 7"
    assert now in lines[0] and "Traceback" not in err


def test_a_feetech_servo_out_of_reach_after_set_baud_is_said_to_be_unlocked_until_power_cycled(capsys):
    """The bus goes (adapter pulled) right after the baud write: the lock cannot be closed anywhere, and the one-line
    error now says it may be open until the servo is power-cycled (before: only 'port lost')."""
    servo = EmulatedServo(1, "STS3215")
    emu = FeetechEmulator([servo])
    with VirtualBus(emu) as vb:
        _on_write_to(emu, "baud_rate", vb.unplug)
        rc = main(["hw", "set-baud", "--port", vb.path, "--protocol", "feetech-sts", "--baud", "1000000",
                   "--id", "1", "--new-baud", "500000", "--yes"])  # fmt: skip
        assert rc == 1
        assert servo.get("lock") == 0  # open indeed, as the message says
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "answers neither as ID 1 at 500000 baud nor as ID 1 at 1000000 baud" in lines[0]
    assert "may be open until it is power-cycled" in lines[0]


def test_set_id_with_a_hand_refuses_a_new_id_outside_the_profile(capsys):
    """``hw set-id --hand amazinghand_right --new-id 20`` gave the servo an ID the node never drives (the profile has
    1..8) without a word; now it is refused (exit 2) naming the profile's IDs, before the port is opened."""
    with virtual_bus_for_profile("amazinghand_right") as vb:
        vb.emulator.servos = [vb.emulator.servo(1)]  # one servo on the bus, as set-id wants
        assert main(["hw", "set-id", "--port", vb.path, "--hand", "amazinghand_right", "--id", "1", "--new-id", "20",
                     "--yes"]) == 2  # fmt: skip
        assert vb.emulator.servo(1).id == 1 and sum(vb.emulator.stats.instructions.values()) == 0
        err = capsys.readouterr().err
        lines = [ln for ln in err.splitlines() if not ln.startswith("  (B2H_TRACEBACK")]
        assert len(lines) == 1 and "--new-id 20 is not one of the servo IDs of --hand amazinghand_right " \
            "([1, 2, 3, 4, 5, 6, 7, 8])" in err, err  # fmt: skip
        assert main(["hw", "set-id", "--port", vb.path, "--hand", "amazinghand_right", "--id", "1", "--new-id", "2",
                     "--yes"]) == 0  # an ID of the profile goes ahead
        assert vb.emulator.servos[0].id == 2


def test_calibrate_refuses_servos_of_another_model_than_the_profile(tmp_path, capsys):
    """``hw calibrate`` never compared the model numbers the servos report with the profile's models: an XM430 on
    LEAP's ID 3 (or a whole other hand on the bus) was calibrated as an XC330.  Now it refuses before recording,
    naming the servo, the model found and the profile's, and touches nothing (torque stays as it was)."""
    out = tmp_path / "c.toml"
    with virtual_bus_for_profile("leap_right", models={3: "XM430-W350-T"}) as vb:
        for s in vb.emulator.servos:
            s.set("torque_enable", 1)
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", "leap_right", "--yes", "--range-seconds", "0.1",
                     "--out", str(out)]) == 1  # fmt: skip
        assert all(s.torque_on for s in vb.emulator.servos)
        assert vb.emulator.stats.count("write") == 0
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    assert "servo 3 reports model number 1020 (XM430-W350-T), but leap_right says XC330-M288-T (1240)" in err
    assert not out.exists()


@pytest.mark.parametrize("shipped, words", [
    ("leap_left", "is the hand profile of another hand, 'leap_left' (hand.name = 'leap_left')"),
    ("leap_right", "is a copy of leap_right's hand profile (hand.name = 'leap_right')"),
])  # fmt: skip
def test_calibrate_refuses_an_out_that_is_another_hand_profile(shipped, words, tmp_path, capsys):
    """``hw calibrate --hand leap_right --out hw/leap_left.toml`` replaced LEAP left's profile with a calibration
    (only the profile being calibrated was refused).  Any existing hand profile is now refused, naming it, before the
    bus is touched; the file is left as it was."""
    from b2h_robot.profiles import load_hand_profile

    target = tmp_path / f"{shipped}.toml"  # a copy: on the old code the shipped one would be replaced
    target.write_bytes(load_hand_profile(shipped).source_path.read_bytes())
    before = target.read_bytes()
    with virtual_bus_for_profile("leap_right") as vb:
        assert main(["hw", "calibrate", "--port", vb.path, "--hand", "leap_right", "--yes", "--range-seconds", "0.1",
                     "--out", str(target)]) == 2  # fmt: skip
        assert sum(vb.emulator.stats.instructions.values()) == 0
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if not ln.startswith("  (B2H_TRACEBACK")]
    assert len(lines) == 1 and f"--out: {target} {words}" in lines[0], err
    assert target.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == [target.name]


def test_a_port_lost_while_calibrating_prints_what_was_recorded(tmp_path, capsys):
    """The adapter pulled (or the emulator killed) during ``hw calibrate``'s recording threw away the zero pose and
    the ranges: only 'port lost' was said.  Now they are printed (as when the file cannot be written) before the
    one-line error, exit 1, and no file is written."""
    out = tmp_path / "c.toml"
    with virtual_bus_for_profile("amazinghand_right", position_ticks=500) as vb:
        def move_then_pull():  # one finger is moved, then the adapter is pulled, half-way through the window
            time.sleep(0.4)
            vb.emulator.servo(3).pos_ticks = 560.0
            time.sleep(0.4)
            vb.unplug()

        t = threading.Thread(target=move_then_pull)
        t.start()
        rc = main(["hw", "calibrate", "--port", vb.path, "--hand", "amazinghand_right", "--yes", "--range-seconds",
                   "30", "--out", str(out)])  # fmt: skip
        t.join()
    assert rc == 1
    cap = capsys.readouterr()
    assert "port lost" in cap.err.splitlines()[-1] and "printed above" in cap.err.splitlines()[-1], cap.err
    assert "of 30 s, the calibration was not written to" in cap.err.splitlines()[-1]
    assert "Traceback" not in cap.err
    assert cap.out.count("[[actuators]]") == 8 and "# INCOMPLETE: the bus was lost after" in cap.out
    block = cap.out.split("id = 3\n")[1]
    assert block.startswith("zero_ticks = 500\nmin_ticks = 500\nmax_ticks = 560\n"), cap.out
    assert not out.exists()
