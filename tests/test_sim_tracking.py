"""Lockstep stepping and tracking of commands at 60 Hz; Menagerie loading with a checked joint map."""

import dataclasses
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.sim.scene import MujocoScene, SimModelError  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"
MENAGERIE = SHARED / "models" / "menagerie"


def sinusoid_targets(prof, t_s: float, freq_hz: float = 0.5, frac: float = 0.8) -> np.ndarray:
    """Smooth targets within the limits: every joint swings over ``frac`` of its range, eased in from rest."""
    mid = (prof.lower_rad + prof.upper_rad) / 2
    amp = frac * (prof.upper_rad - prof.lower_rad) / 2
    phase = 0.7 * np.arange(prof.n_joints)
    q = mid + amp * np.sin(2 * np.pi * freq_hz * t_s + phase)
    w = min(1.0, t_s)
    return np.clip(prof.rest_rad + w * (q - prof.rest_rad), prof.lower_rad, prof.upper_rad)


TRACKED = ["leap_right", "amazinghand_left", "gripper_sts3215", "allegro_right", "allegro_left", "shadow_right",
           "shadow_left"]  # fmt: skip


@pytest.mark.parametrize("hand", TRACKED)
def test_joints_track_60hz_commands_within_a_few_degrees(hand):
    sc = MujocoScene.for_hand(hand, dt_s=1 / 60)
    prof = sc.hand(hand).profile
    for k in range(180):
        sc.step({hand: sinusoid_targets(prof, k / 60)})
    tr = sc.tracking(hand)
    assert tr.n_ticks == 180
    # peak joint speeds here reach ~3 rad/s; the servos lag by well under a tick's worth of motion
    assert np.degrees(tr.overall_rms_rad) < 1.5, tr.to_dict()
    assert np.degrees(tr.overall_max_rad) < 3.0, tr.to_dict()
    # the record holds what was commanded and what the sim did
    t, cmd, sim = sc.hand(hand).log.arrays()
    assert cmd.shape == sim.shape == (180, prof.n_joints)
    np.testing.assert_allclose(cmd[-1], sinusoid_targets(prof, 179 / 60))


def test_a_tracking_failure_is_measured_not_hidden():
    """Weak gains must show up as a large error: the metric is a real measurement."""
    sc = MujocoScene.for_hand("leap_right")
    m = sc.model
    m.actuator_gainprm[:, 0] = 0.05
    m.actuator_biasprm[:, 1] = -0.05
    prof = sc.hand("leap_right").profile
    for k in range(120):
        sc.step({"leap_right": sinusoid_targets(prof, k / 60)})
    assert np.degrees(sc.tracking("leap_right").overall_max_rad) > 10.0


def test_lockstep_one_tick_per_step_with_the_requested_substeps():
    sc = MujocoScene.for_hand("leap_left", dt_s=1 / 60, substeps=8)
    assert sc.substeps == 8
    assert sc.model.opt.timestep == pytest.approx(1 / 480)
    for _ in range(30):
        sc.step({})
    assert sc.time_s == pytest.approx(0.5, abs=1e-9)
    assert sc.ticks == 30
    default = MujocoScene.for_hand("leap_left", dt_s=1 / 60)
    assert default.model.opt.timestep <= 0.002 + 1e-12


def test_step_rejects_bad_targets_with_clear_errors():
    sc = MujocoScene.for_hand("leap_right")
    with pytest.raises(ValueError, match=r"expected shape \(16,\)"):
        sc.step({"leap_right": np.zeros(3)})
    with pytest.raises(ValueError, match="finite"):
        sc.step({"leap_right": np.full(16, np.nan)})
    with pytest.raises(KeyError, match="leap_left"):
        sc.step({"leap_left": np.zeros(16)})
    # a simulation-only profile without an MJCF of ours (Menagerie only) is pointed to Menagerie
    shadow = load_hand_profile("shadow_right")
    menagerie_only = dataclasses.replace(shadow, sim=dataclasses.replace(shadow.sim, mjcf=None))
    with pytest.raises(SimModelError, match="Menagerie"):
        MujocoScene.for_hand(menagerie_only)


def test_two_hand_scene_steps_both_hands_independently():
    sc = MujocoScene.two_hands()
    assert sc.hands == ("leap_left", "leap_right")
    prof = sc.hand("leap_left").profile
    q = prof.rest_rad.copy()
    q[prof.joint_index("index_mcp")] = 1.2
    for _ in range(40):
        sc.step({"leap_left": q})
    assert sc.joint_positions("leap_left")[prof.joint_index("index_mcp")] == pytest.approx(1.2, abs=0.03)
    assert abs(sc.joint_positions("leap_right")[prof.joint_index("index_mcp")]) < 0.03
    m = sc.metrics()
    assert set(m["tracking"]) == {"leap_left", "leap_right"}
    assert m["range_mismatches"] == {}


@pytest.mark.skipif(not MENAGERIE.is_dir(), reason=f"no local Menagerie copy at {MENAGERIE}")
def test_menagerie_leap_loads_with_the_joint_map_and_reports_range_differences():
    sc = MujocoScene.for_hand("leap_right", menagerie=True, menagerie_root=MENAGERIE)
    h = sc.hand("leap_right")
    assert h.model_joint_names[h.profile.joint_index("thumb_abd")] == "right/th_axl"
    # the Menagerie thumb ranges differ from the profile, which is the authority (docs/conventions.md)
    mism = {j: (m, p) for j, m, p in h.range_mismatches}
    assert set(mism) == {"right/th_axl", "right/th_mcp"}
    assert mism["right/th_mcp"][1] == pytest.approx((-1.2, 1.9))
    prof = h.profile
    q = prof.rest_rad.copy()
    q[prof.joint_index("index_mcp")] = 1.0
    for _ in range(90):
        sc.step({"leap_right": q})
    assert sc.joint_positions("leap_right")[prof.joint_index("index_mcp")] == pytest.approx(1.0, abs=0.1)


@pytest.mark.skipif(not MENAGERIE.is_dir(), reason=f"no local Menagerie copy at {MENAGERIE}")
def test_menagerie_joint_map_is_checked_at_load(monkeypatch):
    from b2h_robot.sim import menagerie

    rel, jmap = menagerie.MENAGERIE_MODELS["leap_right"]
    bad = dict(jmap, index_mcp="if_mcp_typo")
    monkeypatch.setitem(menagerie.MENAGERIE_MODELS, "leap_right", (rel, bad))
    with pytest.raises(SimModelError, match="if_mcp_typo"):
        MujocoScene.for_hand("leap_right", menagerie=True, menagerie_root=MENAGERIE)


def test_menagerie_root_errors_are_clear(tmp_path, monkeypatch):
    from b2h_robot.sim.menagerie import find_menagerie_root

    monkeypatch.setenv("MENAGERIE_ROOT", str(tmp_path / "nope"))
    with pytest.raises(FileNotFoundError, match="MENAGERIE_ROOT"):
        find_menagerie_root()
    with pytest.raises(FileNotFoundError, match="leap_hand"):
        MujocoScene.for_hand("leap_right", menagerie=True, menagerie_root=tmp_path)


@pytest.mark.parametrize("side", ["right", "left"])
def test_allegro_loads_our_mjcf_by_default_and_a_menagerie_model_with_menagerie_1(tmp_path, side):
    """The profile names both: sim/allegro_<side>.xml by default, ``wonik_allegro/<side>_hand.xml`` under a root.

    No Allegro Menagerie model is available offline, so the Menagerie tree here holds a stand-in (our model with
    the actuators renamed as Menagerie names them, ``ffa0`` ...): what is checked is the path resolution and the
    identity joint map, bound through the actuators' joint transmissions.
    """
    import re

    from b2h_robot.resources import resource_path

    hand = f"allegro_{side}"
    ours = MujocoScene.for_hand(hand)
    assert ours.source == str(resource_path("sim", f"{hand}.xml"))
    model = tmp_path / "menagerie" / "wonik_allegro" / f"{side}_hand.xml"
    model.parent.mkdir(parents=True)
    xml = resource_path("sim", f"{hand}.xml").read_text()
    model.write_text(re.sub(r'<position name="(\w\w)j(\d)"', r'<position name="\1a\2"', xml))
    sc = MujocoScene.for_hand(hand, menagerie=True, menagerie_root=tmp_path / "menagerie")
    assert sc.source == str(model)
    m = sc.model
    assert {m.actuator(i).name for i in range(m.nu)} >= {f"{side}/ffa0", f"{side}/tha3"}
    prof = sc.hand(hand).profile
    q = prof.rest_rad.copy()
    q[prof.joint_index("mfj1")] = 1.0
    for _ in range(60):
        sc.step({hand: q})
    assert sc.joint_positions(hand)[prof.joint_index("mfj1")] == pytest.approx(1.0, abs=0.03)


def test_shadow_loads_our_mjcf_by_default_and_a_menagerie_model_with_menagerie_1(tmp_path):
    """sim/shadow_right.xml by default; ``shadow_hand/right_hand.xml`` under a Menagerie root with menagerie=1.

    No Shadow Menagerie model is available offline: the tree holds stand-ins made from our model.  One drives
    every joint through its own actuator (it loads, through the identity joint map); one drives FF's J1 and J2
    through a single tendon actuator, as the real hand (and Menagerie) couple them: it is refused, naming both.
    """
    import re

    from b2h_robot.resources import resource_path

    ours = MujocoScene.for_hand("shadow_right")
    assert ours.source == str(resource_path("sim", "shadow_right.xml"))
    root = tmp_path / "menagerie"
    model = root / "shadow_hand" / "right_hand.xml"
    model.parent.mkdir(parents=True)
    xml = resource_path("sim", "shadow_right.xml").read_text()
    model.write_text(re.sub(r'<position name="rh_(\w+)"', r'<position name="rh_A_\1"', xml))
    sc = MujocoScene.for_hand("shadow_right", menagerie=True, menagerie_root=root)
    assert sc.source == str(model)
    assert "right/rh_A_THJ4" in {sc.model.actuator(i).name for i in range(sc.model.nu)}
    coupled = re.sub(r'\s*<position name="rh_FFJ[12]"[^>]*/>', "", xml)
    coupled = coupled.replace(
        "  <actuator>",
        '  <tendon>\n    <fixed name="rh_T_FFJ0"><joint joint="rh_FFJ1" coef="1"/><joint joint="rh_FFJ2" coef="1"/>'
        "</fixed>\n  </tendon>\n  <actuator>\n"
        '    <position name="rh_A_FFJ0" tendon="rh_T_FFJ0" ctrlrange="0 3.1416"/>',
    )
    model.write_text(coupled)
    with pytest.raises(SimModelError, match=r"no actuator drives joint\(s\) .*rh_FFJ2.*rh_FFJ1"):
        MujocoScene.for_hand("shadow_right", menagerie=True, menagerie_root=root)


def test_shadow_left_menagerie_model_binds_through_its_lh_joint_names(tmp_path):
    """The left Shadow Hand's joints are ``lh_*`` in the profile, as in the vendor's driver and the Menagerie's
    ``left_hand.xml``: with menagerie=1 they bind by name; a left model with the right hand's ``rh_*`` names is
    refused with the missing name.  The stand-in Menagerie model is our sim/shadow_left.xml."""
    from b2h_robot.resources import resource_path

    model = tmp_path / "shadow_hand" / "left_hand.xml"
    model.parent.mkdir(parents=True)
    xml = resource_path("sim", "shadow_left.xml").read_text()
    model.write_text(xml)
    sc = MujocoScene.for_hand("shadow_left", menagerie=True, menagerie_root=tmp_path)
    h = sc.hand("shadow_left")
    assert sc.source == str(model)
    assert h.model_joint_names[:2] == ("left/lh_FFJ4", "left/lh_FFJ3")
    assert all(n.startswith("left/lh_") for n in h.model_joint_names)
    q = h.profile.rest_rad.copy()
    q[h.profile.joint_index("lh_MFJ3")] = 1.0
    for _ in range(60):
        sc.step({"shadow_left": q})
    assert sc.joint_positions("shadow_left")[h.profile.joint_index("lh_MFJ3")] == pytest.approx(1.0, abs=0.03)
    model.write_text(xml.replace('"lh_', '"rh_'))
    with pytest.raises(SimModelError, match="lh_FFJ4"):
        MujocoScene.for_hand("shadow_left", menagerie=True, menagerie_root=tmp_path)
