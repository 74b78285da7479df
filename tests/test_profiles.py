"""Hand profiles: the shipped files load, carry the vendors' facts, and bad files fail with clear errors."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.profiles import SHIPPED_PROFILES, HandProfileError, list_hand_profiles, load_hand_profile
from b2h_robot.resources import resource_path

LEAP_NAMES = (
    "index_abd", "index_mcp", "index_pip", "index_dip", "middle_abd", "middle_mcp", "middle_pip", "middle_dip",
    "ring_abd", "ring_mcp", "ring_pip", "ring_dip", "thumb_cmc", "thumb_abd", "thumb_mcp", "thumb_ip",
)  # fmt: skip
AH_NAMES = ("index_flex", "index_abd", "middle_flex", "middle_abd", "ring_flex", "ring_abd", "thumb_flex", "thumb_abd")


def test_every_contract_profile_is_shipped_and_loads():
    assert set(SHIPPED_PROFILES) <= set(list_hand_profiles())
    for name in SHIPPED_PROFILES:
        p = load_hand_profile(name)
        assert p.name == name
        assert p.side in ("left", "right")
        n = p.n_joints
        for arr in (p.lower_rad, p.upper_rad, p.rest_rad, p.velocity_cap_rad_s):
            assert arr.shape == (n,)
        assert np.all(p.lower_rad < p.upper_rad)
        assert np.all((p.rest_rad >= p.safe_lower_rad) & (p.rest_rad <= p.safe_upper_rad))
        assert np.all(p.velocity_cap_rad_s > 0)
        assert p.sim_only == (not p.actuators)


def test_load_by_path_equals_load_by_name():
    p = load_hand_profile(resource_path("hw", "leap_right.toml"))
    assert p.joint_names == load_hand_profile("leap_right").joint_names


def test_leap_facts_match_the_profile_specification():
    for side in ("right", "left"):
        p = load_hand_profile(f"leap_{side}")
        assert p.joint_names == LEAP_NAMES
        assert p.bus.protocol == "dynamixel" and p.bus.baud == 4_000_000 and p.bus.protocol_version == 2.0
        assert [a.id for a in p.actuators] == list(range(16))
        expect = {
            "abd": (-1.047, 1.047), "mcp": (-0.314, 2.23), "pip": (-0.506, 1.885), "dip": (-0.366, 2.042),
            "thumb_cmc": (-0.349, 2.094), "thumb_abd": (-0.47, 2.443), "thumb_mcp": (-1.20, 1.90),
            "thumb_ip": (-1.34, 1.88),
        }  # fmt: skip
        for k, n in enumerate(LEAP_NAMES):
            lo, hi = expect[n] if n.startswith("thumb") else expect[n.split("_")[1]]
            assert (p.lower_rad[k], p.upper_rad[k]) == (lo, hi), n
        for a in p.actuators:
            assert a.model == "XC330-M288-T" and a.model_number == 1240
            assert a.ticks_per_turn == 4096 and a.zero_ticks == 2048 and a.direction in (1, -1)
            assert a.registers["operating_mode"] == 5
            assert a.current_limit_ma is not None and 350 <= a.current_limit_ma <= 550
            pid = (a.registers["position_p_gain"], a.registers["position_i_gain"], a.registers["position_d_gain"])
            assert pid == ((450, 0, 150) if a.id in (0, 4, 8) else (600, 0, 200)), a.id
        # straight finger = 2048 ticks
        assert np.all(p.actuator_ticks(np.zeros(16)) == 2048)
        q = np.zeros(16)
        q[1] = math.pi / 2
        assert p.actuator_ticks(q)[1] == 2048 + 1024


def test_amazinghand_differential_pairs():
    p = load_hand_profile("amazinghand_right")
    assert p.joint_names == AH_NAMES
    assert p.bus.protocol == "feetech-scs" and p.bus.baud == 1_000_000
    assert [a.id for a in p.actuators] == list(range(1, 9))
    assert all(a.ticks_per_turn == 1024 and a.model == "SCS0009" for a in p.actuators)
    deg = math.radians
    fi, ai = p.joint_index("index_flex"), p.joint_index("index_abd")
    q = np.zeros(8)
    q[fi] = deg(-35)
    open_ = np.degrees(p.actuator_angles_rad(q)[:2])
    q[fi] = deg(90)
    closed = np.degrees(p.actuator_angles_rad(q)[:2])
    np.testing.assert_allclose(open_, [-35, 35], atol=1e-9)
    np.testing.assert_allclose(closed, [90, -90], atol=1e-9)
    # abduction moves both motors of the pair the same way, nothing else
    q = np.zeros(8)
    q[ai] = 0.2
    ang = p.actuator_angles_rad(q)
    assert ang[0] == pytest.approx(ang[1]) and abs(ang[0]) == pytest.approx(0.2)
    assert np.all(ang[2:] == 0)
    # left hand: the mirrored build flips the abduction sign, flexion pattern unchanged
    pl = load_hand_profile("amazinghand_left")
    assert pl.joint_names == AH_NAMES
    np.testing.assert_allclose(pl.actuator_angles_rad(q)[:2], -ang[:2])
    q[fi] = 0.5
    assert pl.actuator_angles_rad(q)[0] - pl.actuator_angles_rad(q)[1] == pytest.approx(1.0)


@pytest.mark.parametrize("name", [n for n in SHIPPED_PROFILES if not load_hand_profile(n).sim_only])
def test_ticks_round_trip_and_stay_in_range(name):
    p = load_hand_profile(name)
    rng = np.random.default_rng(0)
    tick_rad = max(2 * math.pi / a.ticks_per_turn for a in p.actuators)
    for _ in range(200):
        q = rng.uniform(p.lower_rad, p.upper_rad)
        t = p.actuator_ticks(q)
        assert t.dtype.kind == "i" and t.shape == (len(p.actuators),)
        assert np.all(t >= [a.min_ticks for a in p.actuators]) and np.all(t <= [a.max_ticks for a in p.actuators])
        np.testing.assert_allclose(p.joints_from_ticks(t), q, atol=tick_rad)


def test_gripper_and_sim_only_profiles():
    g = load_hand_profile("gripper_sts3215")
    assert g.joint_names == ("grip",) and g.lower_rad[0] == 0.0
    assert g.bus.protocol == "feetech-sts" and g.actuators[0].ticks_per_turn == 4096
    # Shadow's joints carry the vendor's side prefix (rh_ / lh_), as its driver and the Menagerie name them
    sim_only = [("shadow_right", "rh_FFJ4"), ("shadow_left", "lh_FFJ4"), ("allegro_right", "ffj0"),
                ("allegro_left", "ffj0")]  # fmt: skip
    for name, first in sim_only:
        p = load_hand_profile(name)
        assert p.sim_only and p.bus.protocol == "none" and not p.actuators
        # our sim/<name>.xml by default, the Menagerie model still named for menagerie=1
        assert p.joint_names[0] == first and p.sim.menagerie and p.sim.mjcf == f"{name}.xml"
        with pytest.raises(ValueError, match="simulation-only"):
            p.actuator_ticks(p.rest_rad)


@pytest.mark.parametrize("base", ["leap", "amazinghand", "allegro", "shadow"])
def test_left_and_right_profiles_mirror(base):
    """A left profile is its right one with another side and model: the same joints (names, order, limits, rest,
    caps), safety margin and retargeting settings (maps term for term); the mirrored model does the mirroring.
    Shadow's joint names carry the vendor's side prefix (``rh_`` -> ``lh_``), the only difference in its maps."""
    r, left = load_hand_profile(f"{base}_right"), load_hand_profile(f"{base}_left")
    assert (r.side, left.side) == ("right", "left") and (r.side_index, left.side_index) == (1, 0)
    if base == "shadow":
        assert all(n.startswith("rh_") for n in r.joint_names) and all(n.startswith("lh_") for n in left.joint_names)
        maps = tuple(dataclasses.replace(m, joint="lh_" + m.joint[3:]) for m in r.retarget.joint_map)
        r = dataclasses.replace(r, joint_names=tuple("lh_" + n[3:] for n in r.joint_names),
                                retarget=dataclasses.replace(r.retarget, joint_map=maps))  # fmt: skip
    assert r.joint_names == left.joint_names
    for field_ in ("lower_rad", "upper_rad", "rest_rad", "velocity_cap_rad_s"):
        np.testing.assert_array_equal(getattr(r, field_), getattr(left, field_), err_msg=field_)
    assert r.limit_margin_rad == left.limit_margin_rad and r.sim_only == left.sim_only
    assert r.retarget == left.retarget
    assert r.sim.fingers == left.sim.fingers and r.sim.origin_site == left.sim.origin_site
    assert r.sim.mjcf == f"{base}_right.xml" and left.sim.mjcf == f"{base}_left.xml"
    if r.sim.menagerie:  # the Menagerie's own left model (the sim-only hands)
        assert left.sim.menagerie == r.sim.menagerie.replace("right_hand.xml", "left_hand.xml") != r.sim.menagerie


# ------------------------------------------------------------------ validation errors

def _write(tmp_path: Path, name: str, text: str) -> Path:
    p = tmp_path / f"{name}.toml"
    p.write_text(text)
    return p


def _leap_text() -> str:
    return resource_path("hw", "leap_right.toml").read_text()


@pytest.mark.parametrize(
    "old, new, field, value",
    [
        ('baud = 4000000', 'baud = "fast"', "bus.baud", "'fast'"),
        ('protocol = "dynamixel"', 'protocol = "canbus"', "bus.protocol", "'canbus'"),
        ('upper_rad = 2.23', 'upper_rad = -1.0', "(index_mcp).upper_rad", "-1.0"),
        ('velocity_cap_rad_s = 4.0', 'velocity_cap_rad_s = -4.0', "(index_abd).velocity_cap_rad_s", "-4.0"),
        ('direction = 1', 'direction = 2', "direction", "2"),
        ('method = "keypoint"', 'method = "magic"', "retarget.method", "'magic'"),
        ('side = "right"', 'side = "up"', "hand.side", "'up'"),
        ('zero_ticks = 2048', 'zero_ticks = 9000', "zero_ticks", "9000"),
    ],
)
def test_errors_name_file_field_and_value(tmp_path, old, new, field, value):
    text = _leap_text()
    assert old in text
    path = _write(tmp_path, "leap_right", text.replace(old, new, 1))
    with pytest.raises(HandProfileError) as ei:
        load_hand_profile(path)
    msg = str(ei.value)
    assert str(path) in msg and field in msg and value in msg, msg


def test_structural_errors(tmp_path):
    text = _leap_text()
    with pytest.raises(HandProfileError, match="unknown field"):
        load_hand_profile(_write(tmp_path, "leap_right", text.replace("[safety]", "[safety]\nmargin = 1", 1)))
    with pytest.raises(HandProfileError, match="must equal the file name"):
        load_hand_profile(_write(tmp_path, "other", text))
    with pytest.raises(HandProfileError, match="duplicate servo ID"):
        load_hand_profile(_write(tmp_path, "leap_right", text.replace("id = 1\n", "id = 0\n", 1)))
    from b2h_robot.bus.family import MAX_SERVO_ID

    last = text.replace("id = 15\n", f"id = {MAX_SERVO_ID}\n", 1)  # the bus's highest ID is a servo's; one more is not
    assert MAX_SERVO_ID in [a.id for a in load_hand_profile(_write(tmp_path, "leap_right", last)).actuators]
    too_high = rf"'actuators\[15\]\.id': servo ID must be in 0\.\.{MAX_SERVO_ID}, got 253$"
    with pytest.raises(HandProfileError, match=too_high):
        load_hand_profile(_write(tmp_path, "leap_right", text.replace("id = 15\n", "id = 253\n", 1)))
    with pytest.raises(HandProfileError, match="not valid TOML"):
        load_hand_profile(_write(tmp_path, "leap_right", text + "\n[[[broken"))
    with pytest.raises(HandProfileError, match="unknown hand profile 'nope'"):
        load_hand_profile("nope")
    bad_rest = text.replace("rest_rad = 0.0", "rest_rad = 1.047", 1)
    with pytest.raises(HandProfileError, match=r"rest_rad.*got 1\.047$"):  # the number, not np.float64(1.047)
        load_hand_profile(_write(tmp_path, "leap_right", bad_rest))


def test_profile_by_file_name():
    assert load_hand_profile("leap_right.toml").name == "leap_right"
