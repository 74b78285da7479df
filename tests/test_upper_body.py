"""The upper-body robot: arm mapping (canonical rotations -> 18 hinges), the MJCF, the mujoco:upper_body sink.

The mapping is checked against the canonical skeleton's own forward kinematics (skeleton.body.arm_fk) through
MuJoCo's forward kinematics of the generated model, so model, mapping and conventions must agree.
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import subprocess  # noqa: E402
import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from b2h_robot.sim.upper_body import (  # noqa: E402
    ARM_JOINT_NAMES,
    ARM_LOWER_RAD,
    ARM_UPPER_RAD,
    ArmRetarget,
    left_arm_angles,
    left_arm_rotations,
)
from b2h_robot.skeleton.body import BODY_POINTS, arm_fk  # noqa: E402
from b2h_robot.skeleton.rotations import aa_to_matrix, axis_rotation, matrix_to_aa  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
X = np.array([1.0, 0.0, 0.0])


def _angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1))))


def _rot_angle_deg(r):
    return float(np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))))


def test_left_arm_angles_reproduce_upper_arm_forearm_and_hand_orientation():
    rng = np.random.default_rng(3)
    worst = np.zeros(3)
    for _ in range(500):
        rc, rs, re, rw = aa_to_matrix(rng.normal(size=(4, 3)) * np.array([[0.2], [1.2], [1.0], [0.5]]))
        up, fo, ha = left_arm_rotations(left_arm_angles(rc, rs, re, rw))
        hu = rc @ rs
        hf = hu @ re
        bent = np.linalg.norm(np.cross(re @ X, X)) > np.sin(np.radians(15))
        errs = (_angle_deg(up @ X, hu @ X), _angle_deg(fo @ X, hf @ X) if bent else 0.0, _rot_angle_deg(ha.T @ hf @ rw))
        worst = np.maximum(worst, errs)
    # the upper arm's direction, the (bent) forearm's direction and the hand's orientation are reproduced exactly
    assert worst.max() < 1e-3, worst


def test_nearly_straight_elbow_keeps_the_forearm_close():
    rng = np.random.default_rng(4)
    for _ in range(200):
        small = matrix_to_aa(axis_rotation("Y", np.array(-rng.uniform(0.0, 0.25)))) + rng.normal(size=3) * 0.03
        rc, rs, re, rw = aa_to_matrix(np.stack([np.zeros(3), rng.normal(size=3), small, np.zeros(3)]))
        up, fo, _ = left_arm_rotations(left_arm_angles(rc, rs, re, rw))
        assert _angle_deg(fo @ X, rc @ rs @ re @ X) < 8.0  # the elbow-plane fade (bend < 15 deg) costs at most this


def test_mirrored_input_gives_the_same_angles_on_both_arms():
    rng = np.random.default_rng(5)
    m = np.diag([-1.0, 1.0, 1.0])
    for _ in range(50):
        left = aa_to_matrix(rng.normal(size=(4, 3)) * 0.6)
        right = np.stack([m @ r @ m for r in left])
        arms = np.stack([matrix_to_aa(left[0]), matrix_to_aa(right[0]), matrix_to_aa(left[1]), matrix_to_aa(right[1]),
                         matrix_to_aa(left[2]), matrix_to_aa(right[2])])  # fmt: skip
        wrists = np.stack([matrix_to_aa(left[3]), matrix_to_aa(right[3])])
        q = ArmRetarget()(arms, wrists)
        np.testing.assert_allclose(q[:9], q[9:], atol=1e-6)


def test_angles_stay_continuous_through_the_shoulder_singularity():
    """Raising the arm sideways through horizontal (the pitch-roll-yaw gimbal) must not flip any joint."""
    ar = ArmRetarget()
    prev = None
    for t in np.linspace(0.0, 1.0, 400):
        arms = np.zeros((6, 3))
        # the left arm from hanging down to 40 deg above horizontal, a little forward, swinging
        arms[2] = matrix_to_aa(
            axis_rotation("Y", np.array(-0.15 * np.sin(6 * t))) @ axis_rotation("Z", np.array(-1.4 + 2.1 * t))
        )
        arms[4] = [0.0, -0.6, 0.0]
        q = ar(arms, np.zeros((2, 3)))
        if prev is not None:
            assert np.max(np.abs(q - prev)) < np.radians(8), np.degrees(np.abs(q - prev)).round(1)
        prev = q
    assert np.all(q >= ARM_LOWER_RAD) and np.all(q <= ARM_UPPER_RAD)


def test_arm_retarget_rejects_bad_shapes_and_values():
    ar = ArmRetarget()
    with pytest.raises(ValueError, match="arms_aa must be"):
        ar(np.zeros((6, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        ar(np.full((6, 3), np.nan), np.zeros((2, 3)))


# ------------------------------------------------------------------------------------------ MuJoCo
mujoco = pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.profiles import load_hand_profile  # noqa: E402
from b2h_robot.retarget.command import RobotCommand  # noqa: E402
from b2h_robot.sim.build import CANON_TO_WORLD  # noqa: E402
from b2h_robot.sim.scene import MujocoScene  # noqa: E402
from b2h_robot.sim.upper_body_xml import SPINE3_HEIGHT_M, UPPER_BODY_HANDS  # noqa: E402
from b2h_robot.sinks.base import NodeFrame  # noqa: E402
from b2h_robot.sinks.mujoco import NoDisplayError, from_uri  # noqa: E402


@pytest.mark.parametrize("hand", sorted(UPPER_BODY_HANDS))
def test_model_elbows_and_wrists_sit_where_the_skeleton_puts_them(hand):
    sc = MujocoScene.upper_body(hand)
    assert set(sc.hands) == {h for h in UPPER_BODY_HANDS[hand] if h}
    assert sc.arms.joint_names == ARM_JOINT_NAMES
    m, d = sc.model, sc.data
    rng = np.random.default_rng(6)
    ar = ArmRetarget()
    for _ in range(20):
        arms = rng.normal(size=(6, 3)) * 0.5
        arms[:2] *= 0.3  # collars move little; their twist (not reproduced) would shift the shoulder
        arms[4:] += [[0, -1.0, 0], [0, 1.0, 0]]  # elbows bent
        q = ar(arms, rng.normal(size=(2, 3)) * 0.3)
        if np.any(q <= ARM_LOWER_RAD + 1e-9) or np.any(q >= ARM_UPPER_RAD - 1e-9):
            ar.reset()
            continue  # clamped at a joint limit: the robot cannot follow exactly
        d.qpos[sc.arms.qpos_adr] = q
        mujoco.mj_forward(m, d)
        pts, _ = arm_fk(arms)
        for name in ("left_shoulder", "left_elbow", "left_wrist", "right_elbow", "right_wrist"):
            want = CANON_TO_WORLD @ pts[BODY_POINTS.index(name)] + [0, 0, SPINE3_HEIGHT_M]
            np.testing.assert_allclose(d.site_xpos[m.site(name).id], want, atol=0.03, err_msg=name)
        ar.reset()


@pytest.mark.parametrize("hand", sorted(h for h, (left, _) in UPPER_BODY_HANDS.items() if left is not None))
def test_two_handed_robots_are_mirror_symmetric(hand):
    """The same angles on both arms and both hands put the left hand's sites at the mirror image (world x -> -x,
    the robot's midplane) of the right's: the left wrist carries the real left hand, mounted as the right."""
    sc = MujocoScene.upper_body(hand)
    left, right = UPPER_BODY_HANDS[hand]
    prof = sc.hand(left).profile
    rng = np.random.default_rng(8)
    n = len(ARM_JOINT_NAMES) // 2
    for _ in range(3):
        q = rng.uniform(prof.lower_rad, prof.upper_rad)
        arm = rng.uniform(ARM_LOWER_RAD[:n], ARM_UPPER_RAD[:n])
        sc.reset({left: q, right: q})
        sc.set_arm_pose(np.concatenate([arm, arm]))
        for s in ("palm", *prof.sim.tip_sites, *prof.sim.base_sites):
            np.testing.assert_allclose(
                sc.site_position(left, s), [-1.0, 1.0, 1.0] * sc.site_position(right, s), atol=1e-9, err_msg=s
            )


def _frame(k, rate, hands, arms):
    t = k / rate
    robot = {}
    for name in hands:
        p = load_hand_profile(name)
        w = 0.5 - 0.5 * np.cos(2 * np.pi * 0.5 * t)
        q = np.clip(p.rest_rad + w * (0.6 * p.upper_rad - p.rest_rad), p.lower_rad, p.upper_rad)
        robot[name] = RobotCommand(name, p.joint_names, q, t)
    return NodeFrame(seq=k, t_s=t, arms_aa=arms(t), hands_aa=np.zeros((2, 16, 3)), robot=robot)


def _waving(t):
    arms = np.zeros((6, 3))
    arms[2] = [0.0, 0.0, -1.2 + 0.4 * np.sin(2 * t)]  # left arm down and swinging sideways
    arms[3] = [0.0, -0.5 * np.sin(1.5 * t), 1.2]
    arms[4] = [0.0, -1.0 - 0.5 * np.sin(3 * t), 0.0]
    arms[5] = [0.0, 1.2, 0.0]
    return arms


def test_sink_drives_arms_and_hands_and_reports_tracking(tmp_path):
    s = from_uri(f"mujoco:upper_body?hand=leap&render={tmp_path / 'ub.mp4'}&width=320&height=180&fps=15")
    assert s.hands == ("leap_left", "leap_right") and s.hand is None and s.name == "mujoco:upper_body?hand=leap"
    s.set_rate(30)
    s.open()
    for k in range(60):
        s.write(_frame(k, 30, s.hands, _waving))
    m = s.metrics()
    s.close()
    # the arms follow the input (servo lag only) and the hands their commands
    assert m["arm_tracking"]["n_ticks"] == 60 and m["arm_tracking"]["rms_deg"] < 4.0, m["arm_tracking"]
    assert m["tracking"]["leap_right"]["rms_deg"] < 6.0
    want = ArmRetarget()(_waving(59 / 30), np.zeros((2, 3)))
    np.testing.assert_allclose(s.scene.data.qpos[s.scene.arms.qpos_adr], want, atol=np.radians(6))
    from b2h_robot.sim.render import read_video

    frames, fps = read_video(tmp_path / "ub.mp4")
    assert frames.shape[1:] == (180, 320, 3) and fps == 15 and len(frames) == 30
    # the inset (a white panel with a grey frame) is in the top-left corner, the robot in the middle
    white = np.all(frames[-1] > 245, axis=-1)
    assert white[15:120, 15:80].mean() > 0.6 and white[:, 160:].mean() < 0.05  # the sky is not white


@pytest.mark.parametrize(
    "hand, hands",
    [
        ("gripper", ("gripper_sts3215",)),
        ("amazinghand", ("amazinghand_left", "amazinghand_right")),
        ("allegro", ("allegro_left", "allegro_right")),
        ("shadow", ("shadow_left", "shadow_right")),
    ],
)
def test_other_hands_at_the_wrists(hand, hands):
    s = from_uri(f"mujoco:upper_body?hand={hand}")
    assert s.hands == hands
    s.set_rate(60)
    for k in range(30):
        s.write(_frame(k, 60, hands, _waving))
    m = s.metrics()
    if hand == "shadow":
        # each hand continues its forearm: elbow -> wrist -> the middle fingertip ~0.2 m further on
        d = s.scene.data
        for side in ("left", "right"):
            elbow, wrist = (d.site(f"{side}_{n}").xpos for n in ("elbow", "wrist"))
            tip = s.scene.site_position(f"shadow_{side}", "middle_tip")
            fore = (wrist - elbow) / np.linalg.norm(wrist - elbow)
            assert 0.18 < (tip - wrist) @ fore < 0.25, (side, (tip - wrist) @ fore)
    s.close()
    assert set(m["tracking"]) == set(hands) and m["missing_commands"] == 0


def test_uri_errors_name_the_option():
    for bad, msg in [
        ("mujoco:upper_body?hand=shadowy", "hand='shadowy'"),
        ("mujoco:leap_right?hand=leap", "upper_body only"),
        ("mujoco:upper_body?menagerie=1", "single hands"),
    ]:
        with pytest.raises(ValueError, match=msg):
            from_uri(bad)


def test_viewer_without_a_display_refuses_with_one_line(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(NoDisplayError, match="needs a display") as e:
        from_uri("mujoco:upper_body?hand=leap&viewer=1")
    assert "mujoco:upper_body?hand=leap&render=robot.mp4" in str(e.value)


def test_readme_live_command_without_a_display_ends_in_one_clear_line():
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    env["PYTHONPATH"] = str(ROOT)
    r = subprocess.run(
        [sys.executable, "-m", "b2h_robot.cli.main", "run", "--config", str(ROOT / "configs" / "vmc_sim.toml")],
        env=env, capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]  # the refusal, from b2h_robot.cli.main, and its hint
    assert len(lines) == 2 and lines[1] == "  (B2H_TRACEBACK=1 shows the traceback)", r.stderr
    assert "Traceback" not in r.stderr, r.stderr
    assert lines[0].startswith("b2h-robot run: ") and "needs a display" in lines[0] and "render=" in lines[0]
