"""QA round 2 safety findings on the byte-exact virtual bus: the goal stream never outruns the velocity caps
after a servo was eased in or came back (checked against the bus's own send times), the operator's stop
ends an ease-in at open, and a stop while the bus is unplugged is reported (rest and torque-off not sent).
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk", reason="dynamixel-sdk (the 'dynamixel' extra) is not installed")
pytest.importorskip("scservo_sdk", reason="feetech-servo-sdk (the 'feetech' extra) is not installed")

import bus_checks  # noqa: E402
from bus_checks import frame  # noqa: E402

from b2h_robot.bus.port import BusError  # noqa: E402
from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.sinks.registry import make_sink  # noqa: E402
from b2h_robot.testing import virtual_bus_for_profile  # noqa: E402


def cap_violations(profile, goal_log) -> list:
    """:func:`bus_checks.cap_violations` with the bus's own step bound (``max_step_dt_s``, 0.05 s) and 1.5 ticks of
    rounding (coupled hands' goals round twice)."""
    return bus_checks.cap_violations(profile, goal_log, tick_slack=1.5, max_dt_s=0.05)


def _rest_stream(sink, profile, n: int) -> None:
    """Commands far from where the eased-in servo is, as fast as the bus takes them (no sleep)."""
    for k in range(n):
        sink.write(frame(profile, profile.rest_rad, seq=k))


# ================================================================================ finding 1
@pytest.mark.parametrize(("name", "start", "opts"), [
    ("leap_right", {1: 1800}, ""),  # 0.066 rad below, inside the tolerance: eased in without asking
    ("leap_right", {1: 1700, 5: 1780}, "&out_of_limits=ramp"),
    ("amazinghand_right", {1: 345}, "&out_of_limits=ramp"),  # coupled: a finger's two servos
])  # fmt: skip
def test_the_first_goals_after_an_ease_in_keep_to_the_caps(name, start, opts):
    """QA: the hold that ends an ease-in did not restart the rate limiter's clock, so the first tick a few ms
    later was licensed a max_step_dt_s step (1855 -> 2048 in 4.6 ms: ~64 rad/s against a 6 rad/s cap)."""
    profile = load_hand_profile(name)
    scheme = "dynamixel" if profile.bus.protocol == "dynamixel" else "feetech"
    with virtual_bus_for_profile(profile, position_ticks=start) as vb:
        sink = make_sink(f"{scheme}:{vb.path}?hand={name}{opts}")
        sink.open()
        try:
            assert sink.bus.counters.ramps >= 1
            _rest_stream(sink, profile, 40)
            log = list(sink.bus.goal_log)
            assert sum(kind == "hold" for _t, kind, _g in log) >= 2  # the engage hold and the end-of-ramp hold
            assert cap_violations(profile, log) == []
        finally:
            sink.close()


def test_a_servo_eased_in_after_it_revives_rejoins_the_stream_at_the_caps():
    """QA: REVPOS=1810 SCHED=revive: the revived servo, eased in inside a poll, was licensed a step by the
    time of the tick before (1856 -> 1921 in 12 ms, allowed 49 ticks)."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&read_every=1")
        sink.open()
        bus = sink.bus
        try:
            bus.options.reprobe_interval_s = 0.0
            _rest_stream(sink, profile, 5)
            emu.power_off(1)
            for _ in range(10):
                _rest_stream(sink, profile, 1)
                time.sleep(0.004)
            assert bus.motors[1].silent
            emu.power_on(1, position_ticks=1810)  # 33 ticks below its lower limit: eased in
            n0 = len(bus.goal_log)
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and (bus.motors[1].silent or bus.counters.ramps < 1
                                                   or bus.motors[1].ramp_target_ticks is not None):  # fmt: skip
                _rest_stream(sink, profile, 1)
            _rest_stream(sink, profile, 30)
            assert bus.counters.revived >= 1 and bus.counters.ramps >= 1
            assert bus.motors[1].ramp_target_ticks is None
            log = list(bus.goal_log)[n0:]
            # (the revival's first hold is where the servo came back: the goals sent while it was off never reached
            # it, so that hold starts a new stretch; every tick after it is checked)
            assert cap_violations(profile, log) == []
        finally:
            sink.close()


# ================================================================================ finding 2
def test_a_stop_during_the_ease_in_at_open_ends_it_at_once():
    """QA: SIGINT while a servo was eased in at 0.05 rad/s was logged, but the ramp went on for 10 s."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile, position_ticks={1: 1500}) as vb:
        emu = vb.emulator
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&out_of_limits=ramp&ramp_speed=0.05")
        stop = threading.Event()
        sink.bind_stop_event(stop)
        threading.Timer(0.5, stop.set).start()
        t0 = time.monotonic()
        sink.open()  # the ease-in alone would take about 11 s
        took = time.monotonic() - t0
        try:
            assert took < 2.0, took
            bus = sink.bus
            assert bus.motors[1].ramp_target_ticks is None and bus.motors[1].held_off
            assert not emu.servo(1).torque_on  # stopped where it was
            assert emu.servo(1).get("profile_velocity") == 0  # its speed register restored
            assert all(emu.servo(a.id).torque_on for a in profile.actuators if a.id != 1)
        finally:
            sink.close()
        vb.drain()
        assert not any(s.torque_on for s in emu.servos)  # then the normal shutdown: torque off


def test_the_nodes_stop_reaches_a_servo_sink_being_eased_in():
    from b2h_robot.formats.clip import Clip
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sources.replay import ReplaySource

    t = np.arange(40) / 20.0
    clip = Clip(fps=20.0, arms=np.zeros((len(t), 6, 3), np.float32))
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile, position_ticks={1: 1500}) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right&out_of_limits=ramp&ramp_speed=0.05")
        node = Node(StreamDriver(ReplaySource(clip, loop=True), StreamingInference(HandGenerator(), rate_hz=60.0)),
                    [sink], LoopConfig(rate_hz=60.0, duration_s=20.0, status_every_s=0))  # fmt: skip
        threading.Timer(0.5, node.stop).start()  # what SIGINT / SIGTERM call (cli/run.py)
        t0 = time.monotonic()
        node.run()
        took = time.monotonic() - t0
        vb.drain()
        assert took < 4.0, took  # not the 11 s of the ease-in
        assert not any(s.torque_on for s in vb.emulator.servos)


# ================================================================================ finding 3
def _open_and_stream(vb, profile):
    sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right")
    sink.open()
    q = 0.5 * (profile.safe_lower_rad + profile.safe_upper_rad)
    for k in range(20):
        sink.write(frame(profile, q, seq=k))
        time.sleep(0.005)
    return sink


def test_a_stop_while_unplugged_says_rest_and_torque_off_were_not_sent():
    """QA: SCHED=unplug_stop: node_stopped failed=None, exit 0, all 16 servos left torque-on off-rest."""
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = _open_and_stream(vb, profile)
        vb.unplug()
        sink.write(frame(profile, profile.rest_rad))  # the tick that finds the port gone
        assert not sink.bus.connected
        t0 = time.monotonic()
        with pytest.raises(BusError, match="rest pose could not be sent") as e:
            sink.go_rest()
        assert vb.path in str(e.value)
        with pytest.raises(BusError, match="torque off could not be sent") as e:
            sink.close()
        assert vb.path in str(e.value) and "torque-on" in str(e.value)
        assert time.monotonic() - t0 < 3.0  # the port is waited for once, briefly
        sink.close()  # a second close says nothing more


def test_a_port_back_during_the_shutdown_wait_gets_rest_and_torque_off():
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = _open_and_stream(vb, profile)
        vb.unplug()
        sink.write(frame(profile, profile.rest_rad))
        assert not sink.bus.connected
        threading.Timer(0.3, vb.replug).start()
        sink.go_rest()
        sink.close()
        vb.drain()
        assert sink.bus.counters.reconnects == 1
        assert not any(s.torque_on for s in vb.emulator.servos)
        last = sink.bus.goal_log[-1][2]
        rest = sink.bus.goal_ticks(profile.rest_rad)
        assert [last[a.id] for a in profile.actuators] == [int(v) for v in rest]
        assert cap_violations(profile, list(sink.bus.goal_log)) == []


def test_the_node_fails_when_it_stopped_with_the_hand_unplugged():
    from b2h_robot.formats.clip import Clip
    from b2h_robot.model import HandGenerator
    from b2h_robot.node.loop import LoopConfig, Node, StreamDriver
    from b2h_robot.node.stream import StreamingInference
    from b2h_robot.sources.replay import ReplaySource

    clip = Clip(fps=20.0, arms=np.zeros((40, 6, 3), np.float32))
    profile = load_hand_profile("leap_right")
    with virtual_bus_for_profile(profile) as vb:
        sink = make_sink(f"dynamixel:{vb.path}?hand=leap_right")
        node = Node(StreamDriver(ReplaySource(clip, loop=True), StreamingInference(HandGenerator(), rate_hz=60.0)),
                    [sink], LoopConfig(rate_hz=60.0, duration_s=20.0, status_every_s=0))  # fmt: skip
        threading.Timer(0.6, vb.unplug).start()
        threading.Timer(0.9, node.stop).start()
        node.run()
    assert node.failed is not None and vb.path in node.failed and "torque off could not be sent" in node.failed
