"""Retargeting conventions: fists close, flat hands open, pointing points, spreads abduct, sides mirror."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from b2h_robot.profiles import load_hand_profile
from b2h_robot.retarget import HandPipeline, JointSpaceRetargeter
from b2h_robot.retarget.command import RobotCommand
from b2h_robot.skeleton.anatomy import compose_hand, named_shape
from b2h_robot.skeleton.hand import hand_fk

FLEX_FINGERS = ("index", "middle", "ring")


def _q(profile, retargeter, shape: str) -> dict[str, float]:
    q = retargeter(named_shape(shape, profile.side_index))
    q = profile.clamp(q)
    return dict(zip(profile.joint_names, q, strict=True))


def _closure(profile, name: str, value: float) -> float:
    """0 at the lower limit, 1 at the upper limit."""
    k = profile.joint_index(name)
    return (value - profile.lower_rad[k]) / (profile.upper_rad[k] - profile.lower_rad[k])


# ------------------------------------------------------------------ joint space (AmazingHand, gripper)

@pytest.mark.parametrize("side", ["right", "left"])
def test_amazinghand_fist_closes_flat_opens_point_points(side):
    p = load_hand_profile(f"amazinghand_{side}")
    r = JointSpaceRetargeter(p)
    fist, flat, point = (_q(p, r, s) for s in ("fist", "flat", "point"))
    for f in FLEX_FINGERS:
        assert _closure(p, f"{f}_flex", fist[f"{f}_flex"]) > 0.9, f
        assert _closure(p, f"{f}_flex", flat[f"{f}_flex"]) < 0.05, f
        assert abs(flat[f"{f}_abd"]) < 1e-6
    assert fist["thumb_flex"] > flat["thumb_flex"] + 0.5
    # pointing: index extended, the others flexed
    assert _closure(p, "index_flex", point["index_flex"]) < 0.1
    for f in ("middle", "ring"):
        assert _closure(p, f"{f}_flex", point[f"{f}_flex"]) > 0.9
    # the actuators of a closed finger go toward (+90, -90) deg, of an open one toward (-35, +35)
    q = np.array(list(fist.values()))
    ang = np.degrees(p.actuator_angles_rad(q))
    assert ang[0] > 80 and ang[1] < -80


@pytest.mark.parametrize("side", ["right", "left"])
def test_amazinghand_spread_maps_to_abduction_toward_the_thumb(side):
    p = load_hand_profile(f"amazinghand_{side}")
    r = JointSpaceRetargeter(p)
    opened = _q(p, r, "open")  # index spreads toward the thumb, ring away from it
    assert opened["index_abd"] > 0.1 and opened["ring_abd"] < -0.1 and abs(opened["middle_abd"]) < 1e-6
    # a single-finger spread moves only that finger's abduction, by the profile gain
    spread = np.zeros(5)
    spread[1] = 0.2
    q = r(compose_hand(p.side_index, np.zeros((5, 3)), spread))
    assert q[p.joint_index("index_abd")] == pytest.approx(0.2, abs=1e-9)
    assert q[p.joint_index("middle_abd")] == pytest.approx(0.0, abs=1e-9)


def test_joint_space_left_and_right_mirror():
    rng = np.random.default_rng(3)
    for base in ("amazinghand", "leap", "allegro", "shadow"):
        pr, pl = load_hand_profile(f"{base}_right"), load_hand_profile(f"{base}_left")
        rr, rl = JointSpaceRetargeter(pr), JointSpaceRetargeter(pl)
        for _ in range(20):
            flex, spread = rng.uniform(-0.2, 1.5, (5, 3)), rng.uniform(-0.4, 0.4, 5)
            np.testing.assert_allclose(rr(compose_hand(1, flex, spread)), rl(compose_hand(0, flex, spread)),
                                       atol=1e-9)  # fmt: skip


def test_gripper_hand_closure_to_grip_opening():
    p = load_hand_profile("gripper_sts3215")
    r = JointSpaceRetargeter(p)
    flat, relaxed, fist = (_q(p, r, s)["grip"] for s in ("flat", "relaxed", "fist"))
    assert flat > relaxed > fist
    assert _closure(p, "grip", flat) > 0.95 and _closure(p, "grip", fist) < 0.05


def test_joint_space_batches():
    p = load_hand_profile("amazinghand_right")
    r = JointSpaceRetargeter(p)
    hands = np.stack([named_shape(s, 1) for s in ("flat", "fist", "point")])
    np.testing.assert_allclose(r(hands), np.stack([r(h) for h in hands]))


# ------------------------------------------------------------------ keypoint (LEAP, MuJoCo kinematics)

mujoco = pytest.importorskip("mujoco", reason="keypoint retargeting needs mujoco (pip install 'b2h-robot[sim]')")
from b2h_robot.retarget.keypoint import KeypointRetargeter, fingertip_direction_error_rad, human_hand_frame  # noqa: E402


@pytest.fixture(scope="module")
def leap():
    out = {}
    for side in ("right", "left"):
        p = load_hand_profile(f"leap_{side}")
        out[side] = (p, KeypointRetargeter(p))
    return out


def _solve(r: KeypointRetargeter, hand_aa: np.ndarray) -> np.ndarray:
    r.reset()
    return r(hand_aa)


@pytest.mark.parametrize("side", ["right", "left"])
def test_leap_fist_flat_point(leap, side):
    p, r = leap[side]
    qs = {s: dict(zip(p.joint_names, _solve(r, named_shape(s, p.side_index)), strict=True))
          for s in ("flat", "fist", "point")}  # fmt: skip
    for f in FLEX_FINGERS:
        # fist: the finger's total flexion is large, every flexion joint toward its closed limit
        total = sum(qs["fist"][f"{f}_{j}"] for j in ("mcp", "pip", "dip"))
        assert total > 2.5, (f, total)
        assert qs["fist"][f"{f}_pip"] > 1.0
        # flat: straight
        for j in ("mcp", "pip", "dip"):
            assert abs(qs["flat"][f"{f}_{j}"]) < 0.15, (f, j, qs["flat"][f"{f}_{j}"])
        # rest calibration: a flat hand gives straight, closed fingers (no splay from the wider finger spacing)
        assert abs(qs["flat"][f"{f}_abd"]) < 0.05, (f, qs["flat"][f"{f}_abd"])
        # curled fingers do not splay (the abduction prior)
        assert abs(qs["fist"][f"{f}_abd"]) < 0.45, (f, qs["fist"][f"{f}_abd"])
    # pointing: index extended, middle and ring flexed
    assert sum(qs["point"][f"index_{j}"] for j in ("mcp", "pip", "dip")) < 0.4
    for f in ("middle", "ring"):
        assert sum(qs["point"][f"{f}_{j}"] for j in ("mcp", "pip", "dip")) > 2.5


@pytest.mark.parametrize("side", ["right", "left"])
def test_leap_tracks_fingertip_directions(leap, side):
    p, r = leap[side]
    rng = np.random.default_rng(7)
    errs = []
    for k in range(12):
        flex = rng.uniform(0.0, 1.4, (5, 3))
        flex[0] *= 0.4
        hand = compose_hand(p.side_index, flex, rng.uniform(-0.25, 0.25, 5))
        q = _solve(r, hand)
        kp, _ = hand_fk(hand, p.side_index, apply_wrist=False)
        vec = r.robot_vectors(q)[: len(r.fingers)]
        errs.append(np.degrees(fingertip_direction_error_rad(vec, kp[r._tip_kp] - kp[0], r.robot_frame,
                                                             human_hand_frame(kp))))  # fmt: skip
        assert np.all(q >= p.safe_lower_rad - 1e-12) and np.all(q <= p.safe_upper_rad + 1e-12), k
    errs = np.array(errs)
    fingers = list(r.fingers)
    non_thumb = [fingers.index(f) for f in FLEX_FINGERS]
    assert np.median(errs[:, non_thumb]) < 5.0, np.median(errs, 0)


def test_leap_spread_moves_the_index_tip_toward_the_thumb_side(leap):
    for side in ("right", "left"):
        p, r = leap[side]
        across = r.robot_frame[:, 1]  # ring -> index direction of the robot
        idx = r.fingers.index("index")
        spread = np.zeros(5)
        tips = []
        for s in (-0.3, 0.0, 0.3):
            spread[1] = s
            q = _solve(r, compose_hand(p.side_index, np.zeros((5, 3)), spread))
            tips.append(r.kin.positions(q)[r._tip[idx]] @ across)
        assert tips[0] < tips[1] < tips[2], (side, tips)


def test_leap_open_hand_spreads_the_fingers_apart(leap):
    for side in ("right", "left"):
        p, r = leap[side]
        i, k = r._tip[r.fingers.index("index")], r._tip[r.fingers.index("ring")]
        span = {}
        for s in ("flat", "open"):
            pos = r.kin.positions(_solve(r, named_shape(s, p.side_index)))
            span[s] = np.linalg.norm(pos[i] - pos[k])
        assert span["open"] > span["flat"] + 0.02, (side, span)


def test_leap_left_and_right_mirror(leap):
    rng = np.random.default_rng(11)
    rr, rl = leap["right"][1], leap["left"][1]
    for _ in range(5):
        flex, spread = rng.uniform(0.0, 1.3, (5, 3)), rng.uniform(-0.3, 0.3, 5)
        qr = _solve(rr, compose_hand(1, flex, spread))
        ql = _solve(rl, compose_hand(0, flex, spread))
        np.testing.assert_allclose(qr, ql, atol=2e-3)


def test_leap_warm_start_is_smooth_on_a_smooth_sequence(leap):
    p, r = leap["right"]
    r.reset()
    t = np.linspace(0, 2 * math.pi, 60)
    prev = None
    for k, tk in enumerate(t):
        flex = np.full((5, 3), 0.6 + 0.5 * math.sin(tk))
        q = r(compose_hand(1, flex))
        if prev is not None:
            assert np.max(np.abs(q - prev)) < 0.25, k
        prev = q


def test_raw_keypoints_in_any_frame_give_the_same_answer(leap):
    """The hand frame is estimated from the palm keypoints: a rotated, shifted copy retargets the same."""
    p, r = leap["right"]
    hand = named_shape("relaxed", 1)
    kp, _ = hand_fk(hand, 1, apply_wrist=False)
    from b2h_robot.skeleton.rotations import aa_to_matrix

    R = aa_to_matrix(np.array([0.3, -1.2, 0.7]))
    r.reset()
    q1 = r.retarget_keypoints(kp)
    r.reset()
    q2 = r.retarget_keypoints(kp @ R.T + np.array([0.1, -0.2, 0.3]))
    np.testing.assert_allclose(q1, q2, atol=1e-6)


def test_which_leap_thumb_limits_are_used_where(leap, tmp_path):
    """The profile is the authority (docs/conventions.md): retargeting bounds, safety stage and sim/ MJCF use it.

    The Menagerie LEAP MJCF has different thumb ranges (th_axl, th_mcp); a model with other ranges never
    widens what the retargeting may command.
    """
    p, r = leap["right"]
    thumb = [p.joint_index(n) for n in ("thumb_cmc", "thumb_abd", "thumb_mcp", "thumb_ip")]
    design = np.array([(-0.349, 2.094), (-0.47, 2.443), (-1.20, 1.90), (-1.34, 1.88)])
    np.testing.assert_array_equal(np.stack([p.lower_rad[thumb], p.upper_rad[thumb]], 1), design)
    # retargeting bounds = profile limits minus the safety margin
    np.testing.assert_allclose(r.lower_rad, p.lower_rad + p.limit_margin_rad)
    np.testing.assert_allclose(r.upper_rad, p.upper_rad - p.limit_margin_rad)
    # the project's MJCF carries the profile's ranges
    for side in ("right", "left"):
        ps, rs = leap[side]
        np.testing.assert_allclose(rs.kin.model_range, np.stack([ps.lower_rad, ps.upper_rad], 1), atol=1e-6)
    # a model whose thumb ranges are narrower/wider (as Menagerie's) changes nothing the retargeting allows
    from b2h_robot.resources import resource_path

    xml = resource_path("sim", "leap_right.xml").read_text()
    assert 'range="-1.2 1.9"' in xml
    other = tmp_path / "leap_right.xml"
    other.write_text(xml.replace('range="-1.2 1.9"', 'range="-0.47 2.443"'))
    r2 = KeypointRetargeter(p, mjcf_path=other)
    assert not np.allclose(r2.kin.model_range[thumb], design)
    np.testing.assert_allclose(r2.lower_rad, r.lower_rad)
    np.testing.assert_allclose(r2.upper_rad, r.upper_rad)
    menagerie = Path(__file__).resolve().parents[2] / "shared" / "models" / "menagerie" / "leap_hand" / "right_hand.xml"
    if menagerie.is_file():
        m = mujoco.MjModel.from_xml_path(str(menagerie))
        rng_of = {m.joint(j).name: tuple(np.round(m.jnt_range[j], 3)) for j in range(m.njnt)}
        # Menagerie's th_axl / th_mcp ranges differ from the profile's thumb_abd / thumb_mcp (docs/hands.md)
        assert rng_of["th_axl"] != tuple(design[1]) and rng_of["th_mcp"] != tuple(design[2])


# ------------------------------------------------------------------ pipeline

@pytest.mark.parametrize("name", ["leap_right", "leap_left", "amazinghand_right", "amazinghand_left",
                                  "gripper_sts3215", "shadow_right", "shadow_left", "allegro_right",
                                  "allegro_left"])  # fmt: skip
def test_pipeline_contract(name):
    pipe = HandPipeline(name)
    p = pipe.profile
    hands = np.stack([named_shape("fist", 0), named_shape("fist", 1)])
    cmd = pipe.step(hands, 0.0)
    assert isinstance(cmd, RobotCommand) and cmd.hand == name and cmd.joint_names == p.joint_names
    np.testing.assert_allclose(cmd.q_rad, p.rest_rad)  # the first command is the rest pose
    t = 0.0
    for _ in range(100):
        t += 1 / 60
        cmd = pipe.step(hands, t)
    target = p.clamp(pipe.retarget(hands[p.side_index]))
    np.testing.assert_allclose(cmd.q_rad, target, atol=1e-4)  # converged to the (clamped) retargeted fist
    # a NaN hand holds
    bad = hands.copy()
    bad[p.side_index, 3, 0] = np.nan
    held = pipe.step(bad, t + 0.1)
    np.testing.assert_array_equal(held.q_rad, cmd.q_rad)
    assert pipe.metrics()["input_rejected"] == 1 and pipe.metrics()["non_finite_held"] == 1
    # the other hand's NaN does not matter
    other = hands.copy()
    other[1 - p.side_index, 3, 0] = np.nan
    assert np.all(np.isfinite(pipe.step(other, t + 0.2).q_rad))
    # rest_command eases toward rest
    t += 0.2
    for _ in range(200):
        t += 1 / 60
        rest = pipe.rest_command(t)
    np.testing.assert_allclose(rest.q_rad, p.rest_rad, atol=1e-9)
    with pytest.raises(ValueError, match=r"\(2, 16, 3\)"):
        pipe.step(np.zeros((16, 3)), t)


@pytest.mark.parametrize("name", ["amazinghand_right", "amazinghand_left"])
def test_profile_signs_agree_with_the_mjcf(name):
    """Positive flexion curls toward the palm face, positive abduction moves toward the thumb, in sim/ too.

    (For LEAP, keypoint retargeting reads the signs from the MJCF itself; test_leap_fist_flat_point shows a
    human fist gives positive flexion there.)
    """
    from b2h_robot.resources import resource_path
    from b2h_robot.retarget.kinematics import MjcfHandKinematics

    p = load_hand_profile(name)
    sites = ("palm",) + tuple(f"{f}_tip" for f in FLEX_FINGERS) + tuple(f"{f}_base" for f in FLEX_FINGERS)
    kin = MjcfHandKinematics(resource_path("sim", p.sim.mjcf), p.joint_names, sites)
    pos0 = kin.positions(np.zeros(p.n_joints))
    thumb_side = pos0[4] - pos0[6]  # ring base -> index base
    flex_joint = "_flex"
    for k, f in enumerate(FLEX_FINGERS):
        dist = []
        for sgn in (1.0, -1.0):
            q = np.zeros(p.n_joints)
            q[p.joint_index(f + flex_joint)] = 0.3 * sgn
            dist.append(np.linalg.norm(kin.positions(q)[1 + k] - pos0[0]))
        assert dist[0] < dist[1], (f, dist)  # flexing brings the tip toward the palm face
        q = np.zeros(p.n_joints)
        q[p.joint_index(f"{f}_abd")] = 0.2
        assert (kin.positions(q)[1 + k] - pos0[1 + k]) @ thumb_side > 0, f
