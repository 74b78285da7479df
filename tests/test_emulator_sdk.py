"""The vendors' SDKs, unmodified, against the virtual bus through a real pty."""

from __future__ import annotations

import time

import pytest

from b2h_robot.testing import DynamixelEmulator, EmulatedServo, FeetechEmulator, VirtualBus

dx = pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
sc = pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")


def _dxl_bus(n=4, baud_code=6, **kw):
    servos = [EmulatedServo(i, "XC330-M288-T", baud_code=baud_code, **kw) for i in range(n)]
    return VirtualBus(DynamixelEmulator(servos))


def test_dynamixel_sdk_ping_read_write_sync():
    with _dxl_bus() as vb:
        port, ph = dx.PortHandler(vb.path), dx.PacketHandler(2.0)
        assert port.openPort() and port.setBaudRate(4_000_000)
        assert ph.ping(port, 2)[:2] == (1240, dx.COMM_SUCCESS)
        assert ph.ping(port, 9)[1] == dx.COMM_RX_TIMEOUT
        assert ph.write1ByteTxRx(port, 1, 64, 1) == (dx.COMM_SUCCESS, 0)
        assert ph.write1ByteTxRx(port, 1, 11, 5) == (dx.COMM_SUCCESS, 7)  # EEPROM with torque on: access error
        sw = dx.GroupSyncWrite(port, ph, 116, 4)
        for i in range(4):
            ph.write1ByteTxRx(port, i, 64, 1)
            sw.addParam(i, list((1500 + 100 * i).to_bytes(4, "little")))
        assert sw.txPacket() == dx.COMM_SUCCESS
        time.sleep(0.3)  # 0.3 s at ~7000 ticks/s: every shaft reaches its goal
        sr = dx.GroupSyncRead(port, ph, 132, 4)
        for i in range(4):
            sr.addParam(i)
        assert sr.txRxPacket() == dx.COMM_SUCCESS
        assert [sr.getData(i, 132, 4) for i in range(4)] == [1500, 1600, 1700, 1800]
        assert sr.fastSyncRead() == dx.COMM_SUCCESS
        assert [sr.getData(i, 132, 4) for i in range(4)] == [1500, 1600, 1700, 1800]
        found, _ = ph.broadcastPing(port)
        assert sorted(found) == [0, 1, 2, 3] and all(v[0] == 1240 for v in found.values())
        st = vb.emulator.stats
        assert st.count("sync_write") == 1 and st.count("sync_read") == 1 and st.count("fast_sync_read") == 1
        port.closePort()


def test_servos_at_another_baud_stay_silent():
    with _dxl_bus(n=1, baud_code=3) as vb:  # the servo is at 1 Mbaud
        port, ph = dx.PortHandler(vb.path), dx.PacketHandler(2.0)
        port.openPort()
        port.setBaudRate(4_000_000)
        assert ph.ping(port, 0)[1] == dx.COMM_RX_TIMEOUT
        port.setBaudRate(1_000_000)
        assert ph.ping(port, 0)[1] == dx.COMM_SUCCESS
        port.closePort()


def test_two_feetech_word_orders_in_one_process_break_the_sdk_helpers():
    """Why the bus layer encodes words itself: the SDK's word order is global (set by the last PacketHandler)."""
    sts = FeetechEmulator([EmulatedServo(1, "STS3215")])
    scs = FeetechEmulator([EmulatedServo(1, "SCS0009")])
    with VirtualBus(sts) as v1, VirtualBus(scs) as v2:
        p1, p2 = sc.PortHandler(v1.path), sc.PortHandler(v2.path)
        p1.openPort(), p2.openPort()
        h1 = sc.PacketHandler(0)
        assert h1.ping(p1, 1)[:2] == (777, sc.COMM_SUCCESS)
        h2 = sc.PacketHandler(1)  # flips the module-global word order for h1 too
        assert h2.ping(p2, 1)[:2] == (1284, sc.COMM_SUCCESS)
        assert h1.ping(p1, 1)[0] != 777  # 777 = 0x0309 decoded big-endian
        p1.closePort(), p2.closePort()


def test_unplug_makes_the_port_fail_and_replug_brings_it_back():
    with _dxl_bus(n=1) as vb:
        port, ph = dx.PortHandler(vb.path), dx.PacketHandler(2.0)
        port.openPort()
        port.setBaudRate(4_000_000)
        assert ph.ping(port, 0)[1] == dx.COMM_SUCCESS
        vb.unplug()
        with pytest.raises(OSError):  # pyserial's SerialException is an OSError
            for _ in range(3):
                port.is_using = False
                ph.ping(port, 0)
        vb.replug()
        port2 = dx.PortHandler(vb.path)
        port2.openPort()
        port2.setBaudRate(4_000_000)
        assert ph.ping(port2, 0)[1] == dx.COMM_SUCCESS
        port2.closePort()


def test_servos_left_idle_for_minutes_still_answer_the_first_ping():
    """QA: after a few minutes without traffic (``hw emulate`` waiting for the next ``hw scan``) the first packet
    made every servo integrate its motor model over the whole idle spell in 20 ms steps (30 000 steps for the
    longest, 600 s) before it answered: the replies came after the SDK's time-out and ``hw scan`` found none.
    The servos' clock here jumps 600 s ahead, as an idle spell does; every one of them answers at once."""
    idle = {"s": 0.0}

    def clock() -> float:
        return time.monotonic() + idle["s"]

    servos = [EmulatedServo(i, "XC330-M288-T", baud_code=6, clock=clock) for i in range(8)]
    with VirtualBus(DynamixelEmulator(servos)) as vb:
        port, ph = dx.PortHandler(vb.path), dx.PacketHandler(2.0)
        assert port.openPort() and port.setBaudRate(4_000_000)
        assert ph.write1ByteTxRx(port, 3, 64, 1) == (dx.COMM_SUCCESS, 0)  # one servo holding torque
        for _ in range(2):
            idle["s"] += 600.0
            assert [ph.ping(port, i)[1] for i in range(8)] == [dx.COMM_SUCCESS] * 8
        port.closePort()
    assert servos[3].temp_c == pytest.approx(25.0, abs=0.5)  # held at rest: no heating, cooled to ambient
