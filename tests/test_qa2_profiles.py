"""QA2: a hand profile's ``registers`` table is checked at load against the servo's control table and the node's needs.

Before, a typo (``operating_mod``) loaded and escaped ``run`` as a raw KeyError at bring-up; a PWM operating mode,
hardware position limits narrower than the joint limits and ``velocity_limit = 0`` were written to the servos.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from b2h_robot.profiles import HandProfileError, load_hand_profile
from b2h_robot.resources import resource_path

LEAP_REGS = "registers = { operating_mode = 5, position_p_gain = 600,"
GRIPPER_REGS = "registers = { torque_limit = 500 }"


def _variant(tmp_path: Path, base: str, name: str, old: str, new: str) -> Path:
    text = resource_path("hw", f"{base}.toml").read_text()
    assert text.count(old) >= 1, old
    text = text.replace(f'name = "{base}"', f'name = "{name}"', 1).replace(old, new, 1)
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _leap(tmp_path: Path, name: str, extra: str, *, replace: str = LEAP_REGS) -> Path:
    new = replace.replace("registers = { ", f"registers = {{ {extra}, ")
    return _variant(tmp_path, "leap_right", name, replace, new)


def _refused(path: Path, *needles: str) -> str:
    with pytest.raises(HandProfileError) as ei:
        load_hand_profile(path)
    msg = str(ei.value)
    assert str(path) in msg, msg
    for n in needles:
        assert n in msg, msg
    return msg


def test_unknown_register_name_is_refused_at_load_naming_file_field_and_value(tmp_path):
    p = _variant(tmp_path, "leap_right", "typo", "operating_mode = 5", "operating_mod = 5")
    msg = _refused(p, "registers.operating_mod", "no register of that name", "XC330-M288-T", "'operating_mod'")
    assert "operating_mode" in msg  # the known names are listed


def test_operating_mode_must_be_a_position_control_mode(tmp_path):
    p = _variant(tmp_path, "leap_right", "pwm", "operating_mode = 5", "operating_mode = 16")
    _refused(p, "registers.operating_mode", "position-control mode", "got 16")
    for mode in (3, 4, 5):  # position, extended position, current-based position (the LEAP Hand's)
        ok = _variant(tmp_path, "leap_right", f"mode{mode}", "operating_mode = 5", f"operating_mode = {mode}")
        assert load_hand_profile(ok).actuators[0].registers["operating_mode"] == mode
    for mode in (0, 1, 2):  # current, velocity, ... : goal positions are ignored
        bad = _variant(tmp_path, "leap_right", f"bad{mode}", "operating_mode = 5", f"operating_mode = {mode}")
        _refused(bad, "operating_mode", f"got {mode}")


def test_feetech_sts_operating_mode_must_be_position_servo_mode(tmp_path):
    ok = _variant(tmp_path, "gripper_sts3215", "g0", GRIPPER_REGS,
                  "registers = { torque_limit = 500, operating_mode = 0 }")  # fmt: skip
    assert load_hand_profile(ok).actuators[0].registers["operating_mode"] == 0
    bad = _variant(tmp_path, "gripper_sts3215", "g1", GRIPPER_REGS, "registers = { operating_mode = 1 }")
    _refused(bad, "actuators[0] (id 6).registers.operating_mode", "0 (position servo)", "got 1")


def test_hardware_position_limits_must_contain_the_joint_tick_range(tmp_path):
    p = _leap(tmp_path, "maxpos", "max_position_limit = 2100")
    _refused(p, "registers.max_position_limit", "1365..2731", "got 2100")
    p = _leap(tmp_path, "minpos", "min_position_limit = 1500")
    _refused(p, "registers.min_position_limit", "got 1500")
    # on one actuator only, in its own table: the field is that actuator's
    own = _variant(tmp_path, "leap_right", "own", "registers = { position_p_gain = 450, position_d_gain = 150 }",
                   "registers = { position_p_gain = 450, position_d_gain = 150, max_position_limit = 2600 }")
    _refused(own, "field 'actuators[0] (id 0).registers.max_position_limit'", "got 2600")
    ok = _leap(tmp_path, "wide", "min_position_limit = 500, max_position_limit = 3700")
    assert load_hand_profile(ok).actuators[0].registers["max_position_limit"] == 3700


def test_velocity_and_force_limits_must_be_positive(tmp_path):
    _refused(_leap(tmp_path, "v0", "velocity_limit = 0"), "registers.velocity_limit", "must be positive", "got 0")
    _refused(_leap(tmp_path, "c0", "current_limit = 0"), "registers.current_limit", "got 0")
    assert load_hand_profile(_leap(tmp_path, "v1", "velocity_limit = 300")).actuators[3].registers["velocity_limit"]
    # profile velocity / acceleration 0 means "no profile" (unlimited) in the e-Manual: allowed
    assert load_hand_profile(_leap(tmp_path, "pv0", "profile_velocity = 0, profile_acceleration = 0"))
    bad = _variant(tmp_path, "gripper_sts3215", "t0", GRIPPER_REGS, "registers = { torque_limit = 0 }")
    _refused(bad, "registers.torque_limit", "got 0")


def test_read_only_bus_owned_and_out_of_range_registers_are_refused_at_load(tmp_path):
    _refused(_leap(tmp_path, "ro", "present_position = 5"), "present_position", "read-only")
    _refused(_leap(tmp_path, "te", "torque_enable = 1"), "torque_enable", "set by the bus")
    _refused(_leap(tmp_path, "idr", "id = 3"), "registers.id", "set by the bus")
    _refused(_leap(tmp_path, "baud", "baud_rate = 1"), "baud_rate", "set by the bus")
    _refused(_leap(tmp_path, "huge", "velocity_i_gain = 99999999"), "velocity_i_gain", "0..16383")
    _refused(_leap(tmp_path, "neg", "shutdown = -1"), "registers.shutdown", "got -1")
    _refused(_leap(tmp_path, "twice", "\"Operating Mode\" = 3", replace="registers = { operating_mode = 5"),
             "set twice")  # fmt: skip


def test_current_limit_ma_must_fit_the_goal_current_register_and_current_limit(tmp_path):
    p = _variant(tmp_path, "leap_right", "cur", "current_limit_ma = 350", "current_limit_ma = 100000")
    _refused(p, "current_limit_ma", "at most 1750")
    p = _leap(tmp_path, "curlim", "current_limit = 300")
    _refused(p, "current_limit_ma", "current_limit = 300", "got 350.0")


def test_the_shipped_profiles_still_load():
    for name in ("leap_right", "leap_left", "amazinghand_right", "amazinghand_left", "gripper_sts3215"):
        prof = load_hand_profile(name)
        assert all(re.fullmatch(r"[a-z0-9_]+", k) for a in prof.actuators for k in a.registers)
