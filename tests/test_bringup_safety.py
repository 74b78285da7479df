"""Bring-up safety on the byte-exact virtual bus with the real SDKs: a hand that is not where it could be,
or not fit to move, never gets a goal outside its limits, and nothing jumps.

Ground truth for "inside the limits" is computed here from the profile alone (the ticks of the joint box's
corners), not taken from the bus.
"""

from __future__ import annotations

import itertools
import logging
import time

import numpy as np
import pytest
from bus_checks import cap_violations, frame, torque_on_writes

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

from b2h_robot.bus.hand_bus import (  # noqa: E402
    FirmwareMismatchError,
    GarbledRepliesError,
    HandBus,
    ModelMismatchError,
    OutOfLimitsError,
    VoltageError,
)
from b2h_robot.cli.main import main  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.sinks.registry import make_sink  # noqa: E402
from b2h_robot.testing import emulator_for_profile, virtual_bus_for_profile  # noqa: E402
from b2h_robot.testing.virtual_bus import VirtualBus  # noqa: E402

GOAL_ADDR = {"dynamixel": 116, "feetech-sts": 42, "feetech-scs": 42}


def corner_tick_range(profile) -> tuple[np.ndarray, np.ndarray]:
    """Each servo's ticks over every corner of the joint box (brute force, independent of the bus)."""
    corners = np.array(list(itertools.product(*zip(profile.lower_rad, profile.upper_rad, strict=True))))
    ticks = np.array([profile.actuator_ticks(c) for c in corners])
    return ticks.min(0), ticks.max(0)


def assert_goals_inside(profile, goals: list[dict[int, int]]) -> None:
    lo, hi = corner_tick_range(profile)
    rad_tick = max(2 * np.pi / a.ticks_per_turn for a in profile.actuators)
    ids = [a.id for a in profile.actuators]
    for g in goals:
        for k, sid in enumerate(ids):
            if sid in g:
                assert lo[k] <= g[sid] <= hi[k], (sid, g[sid], lo[k], hi[k])
        if all(sid in g for sid in ids):
            q = profile.joints_from_ticks(np.array([g[sid] for sid in ids]))
            assert np.all(q >= profile.lower_rad - rad_tick) and np.all(q <= profile.upper_rad + rad_tick), q




def assert_steps_within_caps(profile, log: list) -> None:
    """Between consecutive goal packets (the bus's send times), no servo's goal moves faster than its joint's
    cap (direct-drive hands; one tick of rounding allowed).  A hold packet sets a servo's goal to where it
    is (torque was off: after a reboot, a revival, a reconnect), so it starts a new stretch for that servo."""
    assert all(len(a.coupling) == 1 for a in profile.actuators)
    bad = cap_violations(profile, log, tick_slack=1)
    assert not bad, bad


# ================================================================================ positions at open
def test_leap_with_every_servo_at_0_ticks_is_refused_and_nothing_moves():
    """The issue's first finding: 0 ticks = -180 deg on every joint.  Before: one Sync Write of 16 goals at
    -180 deg, torque on, then a 180 deg jump.  Now: refused, every servo named, no goal, no torque."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile, position_ticks=0) as vb:
        bus = HandBus(profile, vb.path)
        with pytest.raises(OutOfLimitsError) as e:
            bus.open()
        vb.drain()
        msg = str(e.value)
        for a in profile.actuators:
            joint = next(iter(a.coupling))
            assert f"servo {a.id} ({joint}): reads 0 ticks = -180.0 deg; limits " in msg
        assert "servo 1 (index_mcp): reads 0 ticks = -180.0 deg; limits 1843..3502 ticks = -18.0..+127.8 deg; " \
               "OUTSIDE by 1843 ticks = 162.0 deg below the limits of index_mcp" in msg  # fmt: skip
        assert "all 16 servos read exactly the same position, 0 ticks" in msg
        assert "b2h-robot hw calibrate" in msg and "zero_ticks" in msg and "out_of_limits=ramp" in msg
        assert vb.emulator.stats.sync_write_addresses[116] == 0  # not one goal went out
        assert torque_on_writes(vb.emulator, "dynamixel") == 0
        assert not any(s.torque_on for s in vb.emulator.servos)


def test_run_exits_non_zero_with_the_message(capsys, gesture_clip):
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile, position_ticks=0) as vb:
        rc = main(["run", "--source", f"replay:{gesture_clip}?loop=1", "--sink", f"dynamixel:{vb.path}?hand=leap_right",
                   "--duration", "1", "--log-level", "error"])  # fmt: skip
        vb.drain()
        assert rc == 1
        err = capsys.readouterr().err
        assert "refusing to turn torque on: 16 servo(s) read outside their joint limits" in err
        assert vb.emulator.stats.sync_write_addresses[116] == 0 and not any(s.torque_on for s in vb.emulator.servos)


@pytest.mark.parametrize("name", ["amazinghand_right", "gripper_sts3215"])
def test_feetech_hands_far_outside_are_refused(name):
    profile = load_hand_profile(name)
    with virtual_bus_for_profile(profile, position_ticks=0) as vb:
        with pytest.raises(OutOfLimitsError, match="refusing to turn torque on") as e:
            HandBus(profile, vb.path).open()
        vb.drain()
        for a in profile.actuators:
            assert f"servo {a.id} (" in str(e.value)
        assert vb.emulator.stats.sync_write_addresses[42] == 0
        assert torque_on_writes(vb.emulator, profile.bus.protocol) == 0


def test_ramp_option_eases_servos_into_range_at_the_stated_speed():
    profile = load_hand_profile("leap_right")
    start = {1: 1500, 14: 800, 0: 2048 + 1500}  # 29.5, 40.6 and 71.8 deg outside
    with virtual_bus_for_profile(profile, position_ticks=start) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&out_of_limits=ramp&ramp_speed=1.5&read_every=1")
        t0 = time.monotonic()
        sink.open()
        took = time.monotonic() - t0
        bus = sink.bus
        vb.drain()
        # the servos' own speed limit was set before torque on: 1.5 rad/s / (0.229 rev/min) -> 62 units
        assert all(emu.servo(i).get("profile_velocity") == 0 for i in start)  # restored afterwards
        writes = [(name, pid, params) for _t, name, pid, params in emu.stats.log if name == "write"]
        pv = [(pid, params[2] | params[3] << 8) for name, pid, params in writes if params[0] == 112]
        assert sorted(pid for pid, v in pv if v == 62) == sorted(start)
        for sid in start:
            order = [params[0] for name, pid, params in writes
                     if pid == sid and (params[0] == 112 or (params[0] == 64 and params[2] == 1))]  # fmt: skip
            assert order[:2] == [112, 64]  # speed limit first, then torque on
        # slowest joint: 71.8 deg - tolerance at 1.5 rad/s is ~0.8 s; it took at least the time at the speed
        assert 0.7 < took < 6.0, took
        goals = emu.sync_write_values(116)
        assert_goals_inside(profile, goals)
        lo, hi = corner_tick_range(profile)
        for k, a in enumerate(profile.actuators):
            assert lo[k] <= emu.servo(a.id).get("present_position") <= hi[k]
        assert bus.counters.ramps == 3 and all(st.ramp_target_ticks is None for st in bus.motors)
        # then it follows commands within the caps
        for _k in range(30):
            sink.write(frame(profile, profile.safe_upper_rad, 0.0))
            time.sleep(0.005)
        assert_steps_within_caps(profile, list(bus.goal_log))
        vb.drain()
        assert_goals_inside(profile, emu.sync_write_values(116))
        sink.close()


def test_a_servo_just_outside_is_eased_in_without_asking():
    profile = load_hand_profile("gripper_sts3215")
    a = profile.actuators[0]
    lo, _hi = corner_tick_range(profile)
    start = int(lo[0]) - 30  # 30 ticks = 2.6 deg outside, inside the 0.1 rad tolerance
    with virtual_bus_for_profile(profile, position_ticks=start) as vb:
        bus = HandBus(profile, vb.path)
        bus.open()
        vb.drain()
        goals = vb.emulator.sync_write_values(42)
        assert_goals_inside(profile, goals)
        assert goals[0][a.id] != start and bus.counters.ramps == 1
        assert vb.emulator.servo(a.id).get("goal_velocity") == 0  # restored
        assert lo[0] <= vb.emulator.servo(a.id).get("present_position")
        bus.close()


def test_same_raw_value_everywhere_inside_the_limits_is_a_warning(caplog):
    profile = load_hand_profile("leap_right")
    caplog.set_level(logging.WARNING, logger="b2h_robot.node.bus")
    with virtual_bus_for_profile(profile, position_ticks=2100) as vb:
        bus = HandBus(profile, vb.path)
        bus.open()
        assert "all 16 servos read exactly the same position, 2100 ticks" in caplog.text
        bus.close()


# ================================================================================ plausibility at open
def test_every_model_mismatch_is_named():
    profile = load_hand_profile("leap_right")
    emu = emulator_for_profile(profile, models={3: "XM430-W350-T", 9: "XL330-M288-T"})
    with VirtualBus(emu) as vb:
        with pytest.raises(ModelMismatchError) as e:
            HandBus(profile, vb.path).open()
        assert "servo 3 reports model number 1020" in str(e.value)
        assert "servo 9 reports model number 1200" in str(e.value)
        assert torque_on_writes(emu, "dynamixel") == 0


def test_firmware_other_than_the_profile_says_is_refused(tmp_path):
    text = load_hand_profile("leap_right").source_path.read_text()
    text = text.replace("model_number = 1240\n", "model_number = 1240\nfirmware_version = 52\n", 1)
    path = tmp_path / "leap_right.toml"
    path.write_text(text)
    profile = load_hand_profile(path)
    assert profile.actuators[5].firmware_version == 52
    with virtual_bus_for_profile(profile, firmware={i: 46 if i in (0, 15) else 52 for i in range(16)}) as vb:
        with pytest.raises(FirmwareMismatchError, match="servo 0 has firmware 46, the profile says 52") as e:
            HandBus(profile, vb.path).open()
        assert "servo 15 has firmware 46" in str(e.value) and "firmware_version" in str(e.value)
        assert "servo 1 " not in str(e.value)
        assert torque_on_writes(vb.emulator, "dynamixel") == 0
    with virtual_bus_for_profile(profile, firmware=52) as vb:
        bus = HandBus(profile, vb.path)
        bus.open()
        bus.close()


@pytest.mark.parametrize("name", ["leap_right", "amazinghand_right", "gripper_sts3215"])
def test_two_servos_on_one_id_are_named_before_torque_on(name):
    profile = load_hand_profile(name)
    sid = profile.actuators[-1].id
    with virtual_bus_for_profile(profile) as vb:
        rest = vb.emulator.servo(sid).get("present_position")
        vb.emulator.add_twin(sid, position_ticks=rest + 150)
        with pytest.raises(GarbledRepliesError, match=rf"servo {sid}: \d of \d replies garbled") as e:
            HandBus(profile, vb.path).open()
        assert "two servos probably answer on each of these IDs" in str(e.value) and "hw set-id" in str(e.value)
        assert vb.emulator.stats.collisions > 0
        assert vb.emulator.stats.sync_write_addresses[GOAL_ADDR[profile.bus.protocol]] == 0
        assert torque_on_writes(vb.emulator, profile.bus.protocol) == 0


def test_twins_with_identical_replies_come_through_intact():
    """Two servos of one model at one position answer a ping identically: the collision is invisible."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        vb.emulator.add_twin(4, position_ticks=vb.emulator.servo(4).pos_ticks)
        from b2h_robot.bus.port import make_port

        port = make_port("dynamixel", vb.path, profile.bus.baud)
        port.open()
        assert port.ping(4) == 1240 and vb.emulator.stats.collisions >= 1
        port.close()


@pytest.mark.parametrize(("name", "volts", "shown"), [("leap_right", 3.1, "3.1 V, outside its 3.5..7.0 V"),
                                                       ("gripper_sts3215", 14.6, "14.6 V, outside its 4.0..14.0 V")])
def test_voltage_outside_the_servo_range_is_refused(name, volts, shown):
    profile = load_hand_profile(name)
    sid = profile.actuators[0].id
    with virtual_bus_for_profile(profile) as vb:
        vb.emulator.set_supply(sid, volts)
        with pytest.raises(VoltageError, match=f"servo {sid} reads {shown}") as e:
            HandBus(profile, vb.path).open()
        assert "supply" in str(e.value)
        assert torque_on_writes(vb.emulator, profile.bus.protocol) == 0


# ================================================================================ faults mid-run
def _stream(sink, profile, n: int, k0: int = 0, sleep_s: float = 0.004) -> None:
    mid = 0.5 * (profile.safe_lower_rad + profile.safe_upper_rad)
    amp = 0.45 * (profile.safe_upper_rad - profile.safe_lower_rad)
    for k in range(k0, k0 + n):
        sink.write(frame(profile, mid + amp * np.sin(k / 3.0 + np.arange(profile.n_joints)), 0.0, k))
        time.sleep(sleep_s)


@pytest.mark.parametrize("name", ["leap_right", "gripper_sts3215"])
def test_power_loss_mid_run_comes_back_without_a_jump(name, caplog):
    """Input voltage error, then silence, then the servo back at another position: hold policy."""
    caplog.set_level(logging.WARNING, logger="b2h_robot.node.bus")
    profile = load_hand_profile(name)
    scheme = "dynamixel" if profile.bus.protocol == "dynamixel" else "feetech"
    a = profile.actuators[-1]
    lo, hi = corner_tick_range(profile)
    k_act = len(profile.actuators) - 1
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"{scheme}:{vb.path}?hand={name}&read_every=1")
        sink.open()
        bus = sink.bus
        bus.options.reprobe_interval_s = 0.0
        _stream(sink, profile, 10)
        emu.brownout(a.id)
        _stream(sink, profile, 5, 10)
        assert "input_voltage" in bus.motors[k_act].errors
        emu.power_off(a.id)
        _stream(sink, profile, 5, 15)
        assert bus.motors[k_act].silent
        back = int(lo[k_act] + 0.3 * (hi[k_act] - lo[k_act]))  # the finger dropped while unpowered
        emu.power_on(a.id, position_ticks=back)
        n_before = len(bus.goal_log)
        for k in range(20, 200, 20):  # revived within a few ticks (later if a starved emulator silenced others)
            _stream(sink, profile, 20, k)
            if not any(st.silent for st in bus.motors):
                break
        vb.drain()
        assert not bus.motors[k_act].silent and bus.counters.revived >= 1 and emu.servo(a.id).torque_on
        log = list(bus.goal_log)[n_before:]
        hold = next(g for _t, kind, g in log if kind == "hold" and a.id in g)
        assert hold[a.id] == back  # held where it came back, exactly
        # every later goal of that servo moves away from there within its cap
        ts = [t for t, _kind, g in log if a.id in g]
        vals = [g[a.id] for _t, _kind, g in log if a.id in g]
        k = vals.index(back)
        cap = profile.velocity_cap_rad_s[profile.joint_index(next(iter(a.coupling)))]
        cap_ticks = cap * a.ticks_per_turn / (2 * np.pi)
        for (t0, v0), (t1, v1) in itertools.pairwise(list(zip(ts, vals, strict=True))[k:]):
            assert abs(v1 - v0) <= cap_ticks * (t1 - t0) + 1, (v0, v1, t1 - t0)
        assert max(vals[k:]) - min(vals[k:]) > 10  # and it did follow the stream again
        assert_goals_inside(profile, emu.sync_write_values(GOAL_ADDR[profile.bus.protocol]))
        assert f"servo {a.id} reports input_voltage" in caplog.text
        sink.close()


def test_a_servo_that_comes_back_far_outside_stays_off_and_the_others_keep_moving(caplog):
    caplog.set_level(logging.WARNING, logger="b2h_robot.node.bus")
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1")
        sink.open()
        sink.bus.options.reprobe_interval_s = 0.0
        sink.bus.options.silent_after = 4  # a loaded machine can starve the emulator for a read or two
        _stream(sink, profile, 5)
        emu.power_off(2)
        _stream(sink, profile, 8, 5)
        emu.power_on(2, position_ticks=200)  # someone turned the horn: far outside index_pip's limits
        _stream(sink, profile, 10, 10)
        vb.drain()
        m = sink.metrics()
        assert m["held_off_ids"] == [2] and not m["limp"] and m["revived"] >= 1
        assert not emu.servo(2).torque_on and emu.servo(3).torque_on
        assert "servo 2 (index_pip): reads 200 ticks" in caplog.text
        assert_goals_inside(profile, emu.sync_write_values(116))
        moved = np.ptp([g[3] for g in emu.sync_write_values(116)[-10:]])
        assert moved > 0  # the others keep moving
        # someone turns the finger back into range by hand: it is engaged where it is, then follows
        emu.servo(2).pos_ticks = 2300.0
        n_before = len(sink.bus.goal_log)
        for k in range(20, 120, 5):  # (a starved emulator can make servos go silent; they come back one per tick)
            _stream(sink, profile, 5, k)
            if not sink.metrics()["held_off_ids"] and not sink.metrics()["silent_ids"]:
                break
        vb.drain()
        assert sink.metrics()["held_off_ids"] == [] and emu.servo(2).torque_on
        log = list(sink.bus.goal_log)[n_before:]
        assert next(g for _t, kind, g in log if kind == "hold") == {2: 2300}
        assert_steps_within_caps(profile, log)
        assert "inside the limits again; engaging" in caplog.text
        sink.close()


def test_reconnect_after_the_hand_was_moved_starts_from_where_it_is():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1&reconnect_s=0")
        sink.open()
        bus = sink.bus
        _stream(sink, profile, 10)
        vb.unplug()
        _stream(sink, profile, 3, 10)
        for s in emu.servos:  # power lost too, and the fingers were moved meanwhile (inside their limits)
            s.advance()
            s.power_cycle()
            s.pos_ticks += 40
        where = {s.id: int(round(s.pos_ticks)) for s in emu.servos}
        vb.replug()
        n_before = len(bus.goal_log)
        _stream(sink, profile, 20, 13)
        vb.drain()
        assert bus.counters.reconnects == 1
        log = list(bus.goal_log)[n_before:]
        assert log[0][1] == "hold"
        assert log[0][2] == where  # held exactly where the fingers are now
        assert_steps_within_caps(profile, log)
        assert_goals_inside(profile, emu.sync_write_values(116))
        sink.close()


# ================================================================================ source rate vs node rate
def test_a_20fps_source_into_a_60hz_node_never_outruns_the_caps(tmp_path):
    """The issue's second finding: a 20 fps clip into the 60 Hz node.  The frames' pose stamps advance every
    third tick; limiting by them let every third packet move 0.30 rad in 17 ms (17.6 rad/s against 6).
    Now every packet is limited by the time it goes out (the bus's own send times, checked against the
    wire packet for packet)."""
    from b2h_robot.formats.clip import Clip, load_clip, save_clip
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sources.replay import ReplaySource

    t = np.arange(80) / 20.0
    arms = np.zeros((len(t), 6, 3), np.float32)
    arms[:, 2, 2], arms[:, 3, 2] = -1.1 + 0.5 * np.sin(2.0 * t), 1.1 - 0.5 * np.sin(2.0 * t)
    arms[:, 4, 1], arms[:, 5, 1] = 0.8 * np.sin(3.0 * t), -0.8 * np.sin(3.0 * t)
    save_clip(Clip(fps=20.0, arms=arms), tmp_path / "clip20.npz")
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right")
        stream = StreamingInference(HandGenerator(), rate_hz=60.0)
        src = ReplaySource(load_clip(tmp_path / "clip20.npz"), loop=True)
        node = Node(StreamDriver(src, stream), [sink], LoopConfig(rate_hz=60.0, duration_s=1.5, status_every_s=0))
        node.run()
        vb.drain()
        wire = vb.emulator.sync_write_values(116)
        received = [t for t, name, _pid, prm in vb.emulator.stats.log if name == "sync_write" and prm[0] == 116]
    log = list(sink.bus.goal_log)
    assert [g for _t, _k, g in log] == wire and len(log) > 40
    # the send times are real: each packet reached the emulator after it, and a moment later, not a frame later
    lag = np.array(received) - np.array([t for t, _k, _g in log])
    assert np.all(lag >= 0) and np.median(lag) < 0.01, (lag.min(), np.median(lag))
    assert log[0][1] == "hold" and all(v == 2048 for v in log[0][2].values())  # held where it was
    assert_steps_within_caps(profile, log)
    assert_goals_inside(profile, wire)
    ids = [a.id for a in profile.actuators]
    moved = np.ptp(np.array([[g[i] for i in ids] for g in wire]), axis=0)
    assert moved.max() > 100  # the hand did follow the gesture


def test_after_a_reboot_the_servo_is_held_where_it_sagged_to():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1&policy=reboot")
        sink.open()
        bus = sink.bus
        _stream(sink, profile, 10)
        emu.inject_error(9, "electrical_shock")  # torque off by its own protection...
        emu.clear_error(9)  # ...the cause is gone, the latch stays until the reboot
        vb.drain()
        s9 = emu.servo(9)
        with s9.lock:
            s9.advance()
            s9.pos_ticks += 90  # the finger sagged meanwhile
            sagged = int(round(s9.pos_ticks))
        n_before = len(bus.goal_log)
        _stream(sink, profile, 30, 10)
        vb.drain()
        assert bus.counters.reboots == 1 and s9.torque_on
        log = list(bus.goal_log)[n_before:]
        holds = [g for _t, kind, g in log if kind == "hold"]
        assert holds and holds[0] == {9: sagged}
        assert_steps_within_caps(profile, log)
        assert_goals_inside(profile, emu.sync_write_values(116))
        sink.close()


# ================================================================================ the emulator's new knobs
def test_power_loss_knobs_act_like_a_servo_losing_power():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        s = vb.emulator.servo(5)
        s.set("torque_enable", 1)
        vb.emulator.brownout(5, volts=3.0)
        assert s.get("present_input_voltage") == 30 and s.get("hardware_error_status") == 0x01 and not s.torque_on
        vb.emulator.power_off(5)
        assert s.silent
        vb.emulator.power_on(5, position_ticks=1000)
        assert not s.silent and s.get("present_position") == 1000 and s.get("hardware_error_status") == 0
        assert s.get("present_input_voltage") == 50 and not s.torque_on and s.get("goal_position") == 1000


def test_twin_replies_collide_byte_for_byte():
    """Two servos on one ID: the reply on the wire is the wired-AND of both; the SDK sees a CRC error."""
    from b2h_robot.bus.wire import dxl_crc16, dxl_status

    profile = load_hand_profile("leap_right")
    emu = emulator_for_profile(profile)
    twin = emu.add_twin(2, position_ticks=3000)
    a, b = emu.servo(2).read_bytes(132, 4), twin.read_bytes(132, 4)
    read = bytes([0xFF, 0xFF, 0xFD, 0x00, 2, 7, 0, 0x02, 132, 0, 4, 0])
    replies = emu.feed(read + dxl_crc16(read).to_bytes(2, "little"))
    assert len(replies) == 1 and emu.stats.collisions == 1
    expected = bytes(x & y for x, y in zip(dxl_status(2, 0, a), dxl_status(2, 0, b), strict=True))
    assert replies[0][1] == expected
    assert dxl_crc16(expected[:-2]) != expected[-2] | expected[-1] << 8


@pytest.mark.parametrize("policy", ["limp", "reboot"])
def test_power_loss_under_the_limp_and_reboot_policies(policy):
    """limp: torque off on the whole hand at the voltage error; reboot: the sagging supply brings the error
    straight back after each reboot, so the hand goes limp after max_reboots.  Either way nothing moves
    when the servo comes back: a limp hand stays limp until resume(), which holds it where it is."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1&policy={policy}")
        sink.open()
        bus = sink.bus
        bus.options.reprobe_interval_s = 0.0
        _stream(sink, profile, 5)
        emu.brownout(7)
        _stream(sink, profile, 12, 5)
        assert bus.limp and "servo 7" in bus.limp_reason and "input_voltage" in bus.limp_reason
        assert bus.counters.reboots == (3 if policy == "reboot" else 0)
        emu.power_off(7)
        _stream(sink, profile, 5, 17)
        emu.power_on(7, position_ticks=2300)
        n_goals = vb.emulator.stats.sync_write_addresses[116]
        _stream(sink, profile, 10, 22)
        vb.drain()
        assert vb.emulator.stats.sync_write_addresses[116] == n_goals and not any(s.torque_on for s in emu.servos)
        bus.resume()
        vb.drain()
        hold = bus.goal_log[-1]
        assert hold[1] == "hold" and hold[2][7] == 2300 and emu.servo(7).torque_on
        n_before = len(bus.goal_log) - 1
        _stream(sink, profile, 20, 32)
        assert_steps_within_caps(profile, list(bus.goal_log)[n_before:])
        assert_goals_inside(profile, emu.sync_write_values(116))
        sink.close()
