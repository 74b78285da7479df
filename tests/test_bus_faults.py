"""More fault kinds: added latency, stale replies (flushed), old firmware, and that faults reach the logs."""

from __future__ import annotations

import logging
import time

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

from b2h_robot.bus.hand_bus import BusOptions, HandBus  # noqa: E402
from b2h_robot.bus.port import CommError, make_port  # noqa: E402
from b2h_robot.bus.tables import model_by_name  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.testing import EmulatedServo, FeetechEmulator, VirtualBus, virtual_bus_for_profile  # noqa: E402


def test_small_latency_is_absorbed_and_large_latency_times_out_then_recovers():
    profile = load_hand_profile("amazinghand_right")
    with virtual_bus_for_profile(profile) as vb:
        bus = HandBus(profile, vb.path, options=BusOptions(read_every=1, latency_ms=16.0, silent_after=3))
        bus.open()
        vb.emulator.faults.latency_s = 0.005  # well inside the 34 ms reply timeout
        for _k in range(3):
            bus.command(profile.rest_rad)
        assert bus.counters.reads_incomplete == 0
        vb.emulator.faults.latency_s = 0.08  # later than the timeout: every reply misses
        bus.command(profile.rest_rad)
        assert bus.counters.reads_incomplete == 1 and bus.port.counters.timeouts > 0
        vb.emulator.faults.latency_s = 0.0
        time.sleep(0.6)  # the late replies land in the input buffer: stale
        bus.command(profile.rest_rad)
        assert bus.counters.reads_incomplete == 1  # the stale bytes were flushed, fresh replies read
        assert bus.metrics()["silent_ids"] == []
        bus.close()


def test_stale_reply_is_flushed_not_taken_for_the_answer():
    """feetech's clearPort() does not discard input; a late reply of the same servo would be read as fresh."""
    servo = EmulatedServo(1, "SCS0009", position_ticks=100)
    emu = FeetechEmulator([servo])
    with VirtualBus(emu) as vb:
        # timeout 2 x 10 + 2 ms: far shorter than the 50 ms late reply, long enough for a loaded machine
        port = make_port("feetech-scs", vb.path, 1_000_000, retries=0, latency_ms=10.0)
        port.open()
        m = model_by_name("SCS0009")
        emu.faults.latency_s = 0.05
        with pytest.raises(CommError):
            port.read(1, m, "present_position")  # times out; the reply (100) comes 50 ms late
        emu.faults.latency_s = 0.0
        servo.pos_ticks = 700.0
        time.sleep(0.15)
        assert port.read(1, m, "present_position") == 700
        port.close()


def test_old_firmware_uses_plain_sync_read():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile, firmware=44) as vb:
        bus = HandBus(profile, vb.path, options=BusOptions(read_every=1))
        bus.open()
        vb.emulator.reset_stats()
        for _k in range(4):
            bus.command(profile.rest_rad)
        retries = bus.counters.read_retries  # a reply missed on a loaded machine is read again, by plain Sync Read
        assert vb.emulator.stats.count("fast_sync_read") == 0 and vb.emulator.stats.count("sync_read") == 4 + retries
        assert bus.counters.reads_incomplete == 0
        bus.close()


def test_faults_reach_the_log(caplog):
    profile = load_hand_profile("leap_right")
    caplog.set_level(logging.WARNING, logger="b2h_robot.node.bus")
    with virtual_bus_for_profile(profile) as vb:
        bus = HandBus(profile, vb.path, options=BusOptions(read_every=1, reconnect_interval_s=0.0))
        bus.open()
        vb.emulator.silence(11)
        vb.emulator.inject_error(2, "overheating")
        for k in range(4):
            bus.command(profile.rest_rad + 0.01 * k)
        vb.unplug()
        for _k in range(4, 7):
            assert bus.command(profile.rest_rad) is False
        vb.replug()
        vb.emulator.silence(11, False)
        for _k in range(7, 10):
            bus.command(profile.rest_rad)
        text = caplog.text
        assert "servo 11 stopped answering" in text
        assert "servo 2 reports overheating" in text
        assert "port lost" in text or "disappeared" in text
        assert "reconnected; 16 servos answering" in text
        m = bus.metrics()
        assert m["ticks"] == 10 and m["goals_sent"] + m["ticks_dropped"]["disconnected"] == 10
        assert np.isclose(m["motors"][0]["voltage_v"], 5.0)
        bus.close()


@pytest.mark.parametrize("hand", ["amazinghand_right", "leap_right"])
def test_waiting_for_a_reply_sleeps_instead_of_polling_the_port(hand):
    """The SDKs poll a port opened with timeout=0 until a reply is complete: thousands of reads (a core's worth of
    CPU) for a servo that answers 20 ms late.  Each read now first sleeps until a byte arrives (select), so a
    transaction takes a few reads however long the reply takes."""
    profile = load_hand_profile(hand)
    with virtual_bus_for_profile(profile) as vb:
        bus = HandBus(profile, vb.path, options=BusOptions(read_every=1, latency_ms=16.0))
        bus.open()
        ser = bus.port._port.ser
        calls = {"n": 0}
        read = ser.read

        def counted(n=1):
            calls["n"] += 1
            return read(n)

        ser.read = counted
        vb.emulator.faults.latency_s = 0.02  # inside the 34 ms reply time-out
        packets = bus.port.counters.tx_packets
        bus.command(profile.rest_rad)
        assert bus.counters.reads_incomplete == 0
        sent = bus.port.counters.tx_packets - packets  # the goals' Sync Write, then the status reads
        assert sent >= 2 and calls["n"] < 10 * (sent + len(profile.actuators)), (calls["n"], sent)
        bus.close()
