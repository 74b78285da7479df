"""HandBus and the dynamixel:/feetech: sinks on the virtual bus: wire discipline, faults, reconnection, limits."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

from b2h_robot.bus.hand_bus import BusOptions, HandBus, ModelMismatchError  # noqa: E402
from b2h_robot.bus.port import BusError  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.retarget.command import RobotCommand  # noqa: E402
from b2h_robot.sinks.base import NodeFrame  # noqa: E402
from b2h_robot.sinks.registry import make_sink  # noqa: E402
from b2h_robot.testing import (  # noqa: E402
    DynamixelEmulator,
    EmulatedServo,
    VirtualBus,
    emulator_for_profile,
    virtual_bus_for_profile,
)

DT = 1.0 / 60.0


def _frame(k: int, profile, q) -> NodeFrame:
    t = 100.0 + k * DT
    cmd = RobotCommand(profile.name, profile.joint_names, np.asarray(q, dtype=np.float64), t)
    return NodeFrame(seq=k, t_s=t, arms_aa=np.zeros((6, 3)), hands_aa=np.zeros((2, 16, 3)), robot={profile.name: cmd})


def _wave(profile, k: int) -> np.ndarray:
    mid = 0.5 * (profile.safe_lower_rad + profile.safe_upper_rad)
    amp = 0.4 * (profile.safe_upper_rad - profile.safe_lower_rad)
    return mid + amp * np.sin(2 * np.pi * k / 90.0 + np.arange(profile.n_joints))


def _run(sink, profile, n: int, start: int = 0, sleep: bool = False) -> None:
    for k in range(start, start + n):
        sink.write(_frame(k, profile, _wave(profile, k)))
        if sleep:
            time.sleep(DT / 4)


@pytest.fixture
def leap():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=3")
        sink.open()
        yield profile, vb, sink
        sink.close()


def test_leap_one_sync_write_per_tick_and_configuration(leap):
    profile, vb, sink = leap
    emu = vb.emulator
    s0 = emu.servo(0)
    assert s0.get("operating_mode") == 5 and s0.get("return_delay_time") == 0
    assert s0.get("position_p_gain") == 450 and emu.servo(1).get("position_p_gain") == 600  # abduction softer
    assert emu.servo(1).get("goal_current") == 350 and all(s.torque_on for s in emu.servos)
    emu.reset_stats()
    _run(sink, profile, 60)
    assert vb.drain()
    st = emu.stats
    assert st.count("sync_write") == 60 and st.sync_write_addresses[116] == 60
    assert st.count("fast_sync_read") == 20  # read_every=3, firmware 52 has Fast Sync Read
    assert st.count("write") == 0  # nothing else on the wire per tick
    m = sink.metrics()
    assert m["goals_sent"] == 60 and sum(m["ticks_dropped"].values()) == 0
    assert [s.get("goal_position") for s in emu.servos] == [mm["goal_ticks"] for mm in m["motors"]]
    assert m["motors"][0]["temperature_c"] is not None and m["motors"][0]["current_ma"] is not None


def test_eeprom_written_only_when_different():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        bus = HandBus(profile, vb.path)
        bus.open()
        assert bus.counters.eeprom_writes == 32  # return delay + operating mode on 16 servos
        bus.close()
        bus2 = HandBus(profile, vb.path)
        bus2.open()
        assert bus2.counters.eeprom_writes == 0  # read first: already right
        bus2.close()


def test_model_mismatch_is_refused():
    profile = load_hand_profile("leap_right")
    emu = emulator_for_profile(profile)
    emu.servos[3] = EmulatedServo(3, "XM430-W350-T", baud_code=6)
    with VirtualBus(emu) as vb:
        with pytest.raises(ModelMismatchError, match="servo 3 reports model number 1020"):
            HandBus(profile, vb.path).open()


def test_missing_servo_at_open():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        vb.emulator.silence(7)
        with pytest.raises(BusError, match=r"servos \[7\]"):
            HandBus(profile, vb.path, options=BusOptions(retries=0)).open()
        bus = HandBus(profile, vb.path, options=BusOptions(retries=0, allow_missing=True))
        bus.open()
        assert bus.metrics()["silent_ids"] == [7]
        bus.close()


@pytest.mark.parametrize("fault", ["corrupt_next", "drop_next"])
def test_corrupt_and_dropped_replies_are_retried(leap, fault):
    profile, vb, sink = leap
    setattr(vb.emulator.faults, fault, 1)
    _run(sink, profile, 3)  # tick 3 reads
    m = sink.metrics()
    assert m["read_retries"] >= 1 and m["reads_incomplete"] == 0 and m["silent_ids"] == []
    assert m["wire"]["corrupt" if fault == "corrupt_next" else "timeouts"] >= 1
    assert m["goals_sent"] == 3


def test_silent_servo_is_reported_and_the_others_keep_moving(leap):
    profile, vb, sink = leap
    emu = vb.emulator
    emu.silence(5)
    _run(sink, profile, 12)
    m = sink.metrics()
    assert m["silent_ids"] == [5] and m["silent_events"] == 1 and m["goals_sent"] == 12
    vb.drain()
    assert emu.servo(6).get("goal_position") == m["motors"][6]["goal_ticks"]
    emu.silence(5, False)
    sink.bus.options.reprobe_interval_s = 0.0
    _run(sink, profile, 6, start=12)
    m = sink.metrics()
    assert m["silent_ids"] == [] and m["revived"] == 1


def test_hold_policy_reports_and_keeps_going(leap):
    profile, vb, sink = leap
    vb.emulator.inject_error(2, "overload")
    _run(sink, profile, 6)
    m = sink.metrics()
    assert m["faults"] == {"overload": 1} and not m["limp"]
    assert m["motors"][2]["errors"] == ["overload"] and m["goals_sent"] == 6
    assert not vb.emulator.servo(2).torque_on and vb.emulator.servo(3).torque_on


def test_limp_policy_turns_the_hand_off():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1&policy=limp")
        sink.open()
        vb.emulator.inject_error(4, "overheating")
        _run(sink, profile, 5)
        vb.drain()
        m = sink.metrics()
        assert m["limp"] and "servo 4" in m["limp_reason"] and m["ticks_dropped"]["limp"] == 4
        assert not any(s.torque_on for s in vb.emulator.servos)
        sink.close()


def test_reboot_policy_recovers_a_transient_fault_and_escalates_a_persistent_one():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1&policy=reboot")
        sink.open()
        emu = vb.emulator
        emu.inject_error(9, "electrical_shock")
        emu.clear_error(9)  # the cause is gone, the latch stays until reboot
        _run(sink, profile, 3)
        m = sink.metrics()
        assert m["reboots"] == 1 and not m["limp"] and emu.stats.count("reboot") == 1
        assert emu.servo(9).torque_on and emu.servo(9).get("position_p_gain") == 600  # settings restored
        emu.inject_error(9, "overload")  # persistent: comes back after every reboot
        _run(sink, profile, 8, start=3)
        m = sink.metrics()
        assert m["limp"] and "persists after 3 reboots" in m["limp_reason"]
        sink.close()


def test_feetech_reboot_policy_is_a_torque_cycle():
    profile = load_hand_profile("gripper_sts3215")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"feetech:{vb.path}?hand=gripper_sts3215&read_every=1&policy=reboot")
        sink.open()
        vb.emulator.inject_error(6, "overload")
        vb.emulator.clear_error(6)
        _run(sink, profile, 3)
        m = sink.metrics()
        assert m["faults"] == {"overload": 1} and m["reboots"] == 1 and not m["limp"]
        assert vb.emulator.servo(6).torque_on and vb.emulator.stats.count("reboot") == 0
        sink.close()


def test_unplugged_port_is_detected_and_reconnected(leap):
    profile, vb, sink = leap
    sink.bus.options.reconnect_interval_s = 0.0
    _run(sink, profile, 5)
    vb.unplug()
    _run(sink, profile, 5, start=5)
    m = sink.metrics()
    assert not m["connected"] and m["disconnects"] == 1 and m["ticks_dropped"]["disconnected"] >= 4
    vb.emulator.servo(3).power_cycle()  # the hand lost power too: torque off, RAM defaults
    vb.replug()
    _run(sink, profile, 5, start=10)
    m = sink.metrics()
    assert m["connected"] and m["reconnects"] == 1
    assert m["goals_sent"] + sum(m["ticks_dropped"].values()) == m["ticks"]  # no tick lost silently
    assert vb.emulator.servo(3).torque_on and vb.emulator.servo(3).get("goal_current") == 350


def test_sts_and_scs_buses_in_one_process():
    hands = [load_hand_profile("amazinghand_right"), load_hand_profile("gripper_sts3215")]
    buses = [virtual_bus_for_profile(p) for p in hands]
    for b in buses:
        b.start()
    try:
        sinks = [make_sink(f"feetech:{b.path}?hand={p.name}&read_every=2") for b, p in zip(buses, hands, strict=True)]
        for s in sinks:
            s.open()
        for k in range(40):
            for s, p in zip(sinks, hands, strict=True):
                s.write(_frame(k, p, _wave(p, k)))
            time.sleep(0.005)
        for s, b in zip(sinks, buses, strict=True):
            b.drain()
            m = s.metrics()
            assert m["goals_sent"] == 40 and m["silent_ids"] == [] and m["reads_incomplete"] == 0
            assert [sv.get("goal_position") for sv in b.emulator.servos] == [x["goal_ticks"] for x in m["motors"]]
            measured = [x["position_ticks"] for x in m["motors"]]
            truth = [sv.get("present_position") for sv in b.emulator.servos]
            assert all(abs(x - t) < 200 for x, t in zip(measured, truth, strict=True)), (measured, truth)
            last = {x["id"]: x["goal_ticks"] for x in m["motors"]}
            assert b.emulator.sync_write_values(42)[-1] == last  # bytes decoded in the servo's own word order
        assert buses[0].emulator.stats.count("sync_read") == 0  # SCS: sequential reads
        assert buses[1].emulator.stats.count("sync_read") == 1 + 20  # one at open (hold position), one per read
        for s in sinks:
            s.close()
    finally:
        for b in buses:
            b.close()


def test_wild_commands_never_leave_the_profile(leap):
    profile, vb, sink = leap
    rng = np.random.default_rng(1)
    lo, hi = sink.bus._tick_lo, sink.bus._tick_hi
    for k in range(40):
        q = rng.normal(0, 20, profile.n_joints)
        q[rng.random(profile.n_joints) < 0.1] = np.nan
        sink.write(_frame(k, profile, q))
    vb.drain()
    goals = vb.emulator.sync_write_values(116)
    assert len(goals) >= 40
    for g in goals:
        ticks = np.array([g[a.id] for a in profile.actuators])
        assert np.all(ticks >= lo) and np.all(ticks <= hi)
    assert vb.emulator.servo(0).rejected_writes == 0
    m = sink.metrics()
    assert m["clamped"]["joint"] > 0 and m["clamped"]["nonfinite"] > 0


def test_shutdown_moves_to_rest_and_turns_torque_off():
    profile = load_hand_profile("amazinghand_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"feetech:{vb.path}?hand=amazinghand_right")
        sink.open()
        q = profile.safe_lower_rad + 0.3 * (profile.safe_upper_rad - profile.safe_lower_rad)
        for k in range(20):
            sink.write(_frame(k, profile, q))
        sink.close()
        sink.close()  # twice is fine
        vb.drain()
        rest = profile.actuator_ticks(profile.rest_rad)
        assert [s.get("goal_position") for s in vb.emulator.servos] == rest.tolist()
        assert not any(s.torque_on for s in vb.emulator.servos)


def test_uri_errors_name_the_problem():
    from b2h_robot.common.uri import UriError

    with pytest.raises(UriError, match="'hand' is required"):
        make_sink("dynamixel:/dev/ttyUSB0")
    with pytest.raises(UriError, match="unknown parameter 'speed'"):
        make_sink("dynamixel:/dev/ttyUSB0?hand=leap_right&speed=3")
    with pytest.raises(UriError, match="drives"):
        make_sink("feetech:/dev/ttyUSB0?hand=leap_right")
    with pytest.raises(UriError, match="fault_policy"):
        make_sink("dynamixel:/dev/ttyUSB0?hand=leap_right&policy=explode")


def test_emulator_rejects_nothing_the_bus_sends():
    """The bus never writes something a real servo would refuse (range, access, EEPROM rules)."""
    profile = load_hand_profile("leap_right")
    emu = DynamixelEmulator([EmulatedServo(a.id, a.model, baud_code=6) for a in profile.actuators])
    with VirtualBus(emu) as vb:
        bus = HandBus(profile, vb.path)
        bus.open()
        for k in range(10):
            bus.command(_wave(profile, k))
        bus.close()
        vb.drain()
    assert sum(s.rejected_writes for s in emu.servos) == 0


HARDWARE_PROFILES = ["leap_right", "leap_left", "amazinghand_right", "amazinghand_left", "gripper_sts3215"]


@pytest.mark.parametrize("name", HARDWARE_PROFILES)
def test_every_shipped_hardware_profile_runs_on_its_virtual_bus(name):
    """Register names, models and calibration of each shipped profile fit the servos' control tables."""
    profile = load_hand_profile(name)
    scheme = "dynamixel" if profile.bus.protocol == "dynamixel" else "feetech"
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"{scheme}:{vb.path}?hand={name}&read_every=1")
        sink.open()
        _run(sink, profile, 3)
        m = sink.metrics()
        assert m["goals_sent"] == 3 and m["reads_incomplete"] == 0 and m["silent_ids"] == []
        for a in profile.actuators:
            for reg, value in a.registers.items():
                assert vb.emulator.servo(a.id).get(reg) == value, (a.id, reg)
        sink.close()
        vb.drain()
        assert sum(s.rejected_writes for s in vb.emulator.servos) == 0


@pytest.mark.parametrize("kind", ["folder", "file", "dev_null"])
def test_a_path_that_is_no_serial_port_is_named_so(tmp_path, kind):
    """A folder, a regular file or a device that takes no serial settings (/dev/null) is refused as 'not a serial
    port', not with pyserial's 'Inappropriate ioctl for device'."""
    from b2h_robot.bus.port import PortLost, make_port

    path = {"folder": tmp_path, "file": tmp_path / "notes.txt", "dev_null": "/dev/null"}[kind]
    if kind == "file":
        path.write_text("x")
    port = make_port("dynamixel", str(path), 57600)
    with pytest.raises(PortLost, match=rf"^{path}: not a serial port \(expected a tty such as /dev/ttyUSB0"):
        port.open()
    assert not port.is_open
