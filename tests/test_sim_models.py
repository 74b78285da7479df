"""The MJCF models in sim/: they compile, match the profiles (names, ranges, sites) and the generator."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.resources import resource_dir, resource_path  # noqa: E402
from b2h_robot.sim import build  # noqa: E402
from b2h_robot.sim.scene import MujocoScene, SimModelError, bind_hand  # noqa: E402

HANDS = [
    "leap_right", "leap_left", "amazinghand_right", "amazinghand_left", "gripper_sts3215", "allegro_right",
    "allegro_left", "shadow_right", "shadow_left",
]  # fmt: skip


def _raw(name: str):
    return mujoco.MjModel.from_xml_path(str(resource_path("sim", load_hand_profile(name).sim.mjcf)))


def test_committed_models_equal_the_generator_output():
    for fname, fn in build.all_models().items():
        on_disk = (resource_dir("sim") / fname).read_text()
        assert on_disk == fn(), f"sim/{fname} is stale: run python -m b2h_robot.sim.build"


@pytest.mark.parametrize("name", HANDS)
def test_model_joint_actuator_and_site_names_match_the_profile(name):
    prof = load_hand_profile(name)
    m = _raw(name)
    joints = {m.joint(i).name for i in range(m.njnt)}
    assert set(prof.joint_names) <= joints
    # actuators: exactly the profile joints, same names, each on its own joint, in profile order
    acts = [m.actuator(i).name for i in range(m.nu)]
    assert tuple(acts) == prof.joint_names
    for i, a in enumerate(acts):
        assert m.joint(int(m.actuator_trnid[i, 0])).name == a
    sites = {m.site(i).name for i in range(m.nsite)}
    want = {"palm", *prof.sim.tip_sites, *prof.sim.base_sites}
    assert want <= sites, want - sites


@pytest.mark.parametrize("name", HANDS)
def test_joint_and_control_ranges_equal_the_profile_limits(name):
    prof = load_hand_profile(name)
    m = _raw(name)
    for j, lo, hi in zip(prof.joint_names, prof.lower_rad, prof.upper_rad, strict=True):
        np.testing.assert_allclose(m.jnt_range[m.joint(j).id], [lo, hi], atol=1e-6, err_msg=j)
        np.testing.assert_allclose(m.actuator_ctrlrange[m.actuator(j).id], [lo, hi], atol=1e-6, err_msg=j)
        assert m.jnt_limited[m.joint(j).id]


def test_scene_two_hands_has_both_hands_under_prefixes():
    m = mujoco.MjModel.from_xml_path(str(resource_path("sim", "scene_two_hands.xml")))
    joints = {m.joint(i).name for i in range(m.njnt)}
    acts = {m.actuator(i).name for i in range(m.nu)}
    for prof_name, prefix in build.SCENE_PREFIX.items():
        prof = load_hand_profile(prof_name)
        assert {prefix + j for j in prof.joint_names} <= joints
        assert {prefix + j for j in prof.joint_names} <= acts
    assert m.nlight >= 1 and m.ncam >= 1


def test_binding_reports_every_missing_joint_by_name():
    leap = load_hand_profile("leap_right")
    m = mujoco.MjModel.from_xml_path(str(resource_path("sim", "amazinghand_right.xml")))
    with pytest.raises(SimModelError) as e:
        bind_hand(m, leap)
    msg = str(e.value)
    assert "16 profile joint(s) missing" in msg or "missing" in msg
    for j in ("index_mcp", "index_pip", "thumb_cmc", "thumb_ip"):
        assert j in msg
    # a map that names a joint the profile does not have is refused too
    with pytest.raises(SimModelError, match="not_a_joint"):
        bind_hand(m, leap, joint_map={"not_a_joint": "x"})


def test_amazinghand_distal_phalanx_follows_the_flexion():
    sc = MujocoScene.for_hand("amazinghand_right")
    prof = sc.hand("amazinghand_right").profile
    q = prof.rest_rad.copy()
    q[prof.joint_index("index_flex")] = 1.2
    for _ in range(60):
        sc.step({"amazinghand_right": q})
    m, d = sc.model, sc.data
    distal = d.qpos[m.jnt_qposadr[m.joint("right/index_flex_distal").id]]
    prox = d.qpos[m.jnt_qposadr[m.joint("right/index_flex").id]]
    # the profile's flex is -35 deg with the finger straight: the distal phalanx turns with the flexion from there
    assert abs(distal - build.DISTAL_COUPLING * (prox - build.OPEN_FLEX_RAD)) < np.radians(1.0)
    assert abs(prox - 1.2) < np.radians(2.0)
