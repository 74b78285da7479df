"""Kinematic sanity of the hand models: flexion curls toward the palm, thumbs oppose, left mirrors right."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest

pytest.importorskip("mujoco", reason="the [sim] extra (mujoco) is not installed")

from b2h_robot.sim.scene import MujocoScene  # noqa: E402

MIRROR = np.array([-1.0, 1.0, 1.0])


def _tip(sc, hand, q, site):
    sc.reset({hand: q})
    return sc.site_in_hand_frame(hand, site)


@pytest.mark.parametrize(
    "hand,flex_joints",
    [
        ("leap_right", ["index_mcp", "index_pip", "index_dip", "middle_mcp", "ring_pip", "thumb_cmc"]),
        ("leap_left", ["index_mcp", "middle_pip", "ring_dip", "thumb_cmc"]),
        ("amazinghand_right", ["index_flex", "middle_flex", "ring_flex", "thumb_flex"]),
        ("amazinghand_left", ["index_flex", "ring_flex", "thumb_flex"]),
    ],
)
def test_positive_flexion_moves_the_fingertip_to_the_palm_side(hand, flex_joints):
    sc = MujocoScene.for_hand(hand)
    prof = sc.hand(hand).profile
    zero = prof.rest_rad.copy()  # LEAP: straight fingers (0); AmazingHand: open (-30 deg of motor half-difference)
    for j in flex_joints:
        finger = j.split("_")[0]
        q = zero.copy()
        q[prof.joint_index(j)] += 0.8
        y0 = _tip(sc, hand, zero, f"{finger}_tip")[1]
        y1 = _tip(sc, hand, q, f"{finger}_tip")[1]
        # the palm faces -Y in the canonical hand frame: the tip must move at least 1 cm palm-ward
        assert y1 < y0 - 0.01, (j, y0, y1)


def test_leap_fingers_point_along_the_arm_and_the_thumb_is_on_the_thumb_side():
    for hand, sgn in (("leap_right", -1.0), ("leap_left", 1.0)):
        sc = MujocoScene.for_hand(hand)
        sc.reset()
        idx = sc.site_in_hand_frame(hand, "index_tip")
        ring = sc.site_in_hand_frame(hand, "ring_tip")
        thumb = sc.site_in_hand_frame(hand, "thumb_tip")
        assert sgn * idx[0] > 0.2  # LEAP fingers reach 228 mm from the wrist mount
        assert idx[2] > ring[2]  # index on the thumb side (+Z) of the ring finger
        assert thumb[2] > idx[2]


@pytest.mark.parametrize("hand", ["leap_right", "amazinghand_right"])
def test_thumb_opposes_the_index_finger(hand):
    """A pinch pose (found by optimisation offline) brings the thumb tip within 1 cm of the index tip."""
    pinch = {
        "leap_right": {"index_abd": -0.36, "index_mcp": 0.87, "index_pip": 1.12, "index_dip": 0.24,
                       "thumb_cmc": 1.18, "thumb_abd": 0.28, "thumb_mcp": 0.37, "thumb_ip": 0.6},
        "amazinghand_right": {"index_flex": 0.65, "index_abd": 0.27, "thumb_flex": 0.41, "thumb_abd": 0.13},
    }[hand]  # fmt: skip
    sc = MujocoScene.for_hand(hand)
    prof = sc.hand(hand).profile
    q = prof.rest_rad.copy()
    for j, v in pinch.items():
        q[prof.joint_index(j)] = v
    assert np.all(q >= prof.lower_rad) and np.all(q <= prof.upper_rad)
    d_rest = np.linalg.norm(_tip(sc, hand, prof.rest_rad, "thumb_tip") - _tip(sc, hand, prof.rest_rad, "index_tip"))
    sc.reset({hand: q})
    thumb, index = sc.site_in_hand_frame(hand, "thumb_tip"), sc.site_in_hand_frame(hand, "index_tip")
    assert np.linalg.norm(thumb - index) < 0.01 < d_rest
    assert thumb[1] < sc.site_in_hand_frame(hand, "palm")[1]  # the pinch happens on the palm side


def _in_hand_frame(sc, hand: str, xpos: np.ndarray) -> np.ndarray:
    """World points (n, 3) in the hand's root (canonical) frame."""
    h = sc.hand(hand)
    R = sc.data.xmat[h.palm_body_id].reshape(3, 3)
    return (xpos - sc.data.xpos[h.palm_body_id]) @ R


@pytest.mark.parametrize("base", ["leap", "amazinghand", "allegro", "shadow"])
def test_left_model_is_the_mirror_image_of_the_right(base):
    """The same joint angles put every site, body and geom of the left model at the mirror image (x -> -x in the
    hand frame) of the right model's, over random poses within the limits."""
    pair = (f"{base}_left", f"{base}_right")
    left, right = (MujocoScene.for_hand(h) for h in pair)
    prof = left.hand(pair[0]).profile
    assert left.model.nbody == right.model.nbody and left.model.ngeom == right.model.ngeom
    assert left.model.nsite == right.model.nsite
    rng = np.random.default_rng(3)
    sites = ["palm", *prof.sim.tip_sites, *prof.sim.base_sites]
    for _ in range(5):
        q = rng.uniform(prof.lower_rad, prof.upper_rad)
        left.reset({pair[0]: q})
        right.reset({pair[1]: q})
        for s in sites:
            np.testing.assert_allclose(
                left.site_in_hand_frame(pair[0], s), MIRROR * right.site_in_hand_frame(pair[1], s), atol=1e-9, err_msg=s
            )
        # every body and geom of the hand (the scene's floor and mount excluded), in model order: the generator
        # writes both sides from one description, so the k-th element of one is the mirror of the other's
        for kind in ("xpos", "geom_xpos"):
            a = _in_hand_frame(left, pair[0], getattr(left.data, kind))
            b = _in_hand_frame(right, pair[1], getattr(right.data, kind))
            np.testing.assert_allclose(a[1:], MIRROR * b[1:], atol=1e-9, err_msg=kind)


@pytest.mark.parametrize("base", ["leap", "amazinghand", "allegro", "shadow"])
def test_the_mirrored_human_hand_drives_the_left_hand_to_the_mirrored_pose(base):
    """A left human hand that is the mirror image of a right one (``skeleton.hand.mirror_aa``, as the model's
    two hands relate) drives the left robot hand, through its profile's retargeting, to the mirror image of the
    right robot hand's pose: named shapes and random finger poses, every fingertip and finger base."""
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.skeleton.anatomy import compose_hand, named_shape
    from b2h_robot.skeleton.hand import hand_keypoints, mirror_aa

    names = (f"{base}_left", f"{base}_right")
    pipes = [HandPipeline(n) for n in names]
    scenes = [MujocoScene.for_hand(n) for n in names]
    prof = pipes[0].profile
    rng = np.random.default_rng(11)
    rights = [named_shape(s, 1) for s in ("relaxed", "point", "fist")]
    rights += [compose_hand(1, rng.uniform(-0.1, 1.4, (5, 3)), rng.uniform(-0.3, 0.3, 5)) for _ in range(2)]
    for right in rights:
        left = mirror_aa(right)
        kp = hand_keypoints(np.stack([left, right]))
        np.testing.assert_allclose(kp[0], MIRROR * kp[1], atol=1e-12)  # the human hands are mirror images
        for sc, pipe, n, hand in zip(scenes, pipes, names, (left, right), strict=True):
            sc.reset({n: pipe.profile.clamp(pipe.retarget(hand))})
        for site in (*prof.sim.tip_sites, *prof.sim.base_sites):
            np.testing.assert_allclose(
                scenes[0].site_in_hand_frame(names[0], site),
                MIRROR * scenes[1].site_in_hand_frame(names[1], site),
                atol=1e-6,
                err_msg=site,
            )


def test_two_hand_scene_is_mirror_symmetric_in_the_world():
    sc = MujocoScene.two_hands()
    prof = sc.hand("leap_left").profile
    q = np.random.default_rng(5).uniform(prof.lower_rad, prof.upper_rad)
    sc.reset({"leap_left": q, "leap_right": q})
    for s in ("palm", "index_tip", "thumb_tip", "ring_base"):
        np.testing.assert_allclose(
            sc.site_position("leap_left", s), MIRROR * sc.site_position("leap_right", s), atol=1e-9, err_msg=s
        )
    # the robot's left hand is on its left (+X in the scene) and both hands are in front of the torso (-Y)
    assert sc.site_position("leap_left", "palm")[0] > 0.1
    assert sc.site_position("leap_right", "palm")[1] < 0.0


def test_gripper_opening_separates_the_jaws():
    sc = MujocoScene.for_hand("gripper_sts3215")
    prof = sc.hand("gripper_sts3215").profile
    gaps = []
    for g in (0.0, 0.5, prof.upper_rad[0]):
        sc.reset({"gripper_sts3215": np.array([g])})
        gaps.append(np.linalg.norm(sc.site_position("gripper_sts3215", "thumb_tip")
                                   - sc.site_position("gripper_sts3215", "index_tip")))
    assert gaps[0] < 0.01 < gaps[1] < gaps[2]


# ------------------------------------------------------------------ Allegro and Shadow, right and left
# The tests below are written in the right hand's frame; a left hand's sites are mirrored into it (x -> -x), so
# each assertion reads the same for both sides and checks the left model's own kinematics (its axes and signs).
def _site_r(sc, hand: str, site: str) -> np.ndarray:
    """``site`` of ``hand`` in the hand frame, the left hand's mirrored into the right hand's frame."""
    p = sc.site_in_hand_frame(hand, site)
    return p if sc.hand(hand).profile.side == "right" else MIRROR * p


def _tip_r(sc, hand, q, site):
    sc.reset({hand: q})
    return _site_r(sc, hand, site)


def _retargeted_tip_distances(hand: str, fingers: tuple[str, ...]) -> dict[str, dict[str, float]]:
    """Flat, relaxed and fist human hands (both sides; the pipeline takes its profile's side) through the real
    pipeline (joint-space map, safety stage) into the simulated servos, 1.5 s each: every ``fingers`` tip's
    distance to the palm site (m), per shape."""
    from b2h_robot.retarget import HandPipeline
    from b2h_robot.skeleton.anatomy import named_shape

    sc = MujocoScene.for_hand(hand)
    pipe = HandPipeline(hand)
    palm = sc.site_in_hand_frame(hand, "palm")
    dist, t = {}, 0.0
    for shape in ("flat", "relaxed", "fist"):
        hands = np.stack([named_shape(shape, 0), named_shape(shape, 1)])
        for _ in range(90):
            t += sc.dt_s
            sc.step({hand: pipe.step(hands, t).q_rad}, t_s=t)
        dist[shape] = {f: float(np.linalg.norm(sc.site_in_hand_frame(hand, f"{f}_tip") - palm)) for f in fingers}
    return dist


AL_HANDS = ["allegro_right", "allegro_left"]
AL_FINGERS = {"ff": "index", "mf": "middle", "rf": "ring"}


def _al_tip(sc, site, **joints):
    """``site`` (right hand's frame, see ``_site_r``) with the profile's rest pose and ``joints`` set."""
    (hand,) = sc.hands
    prof = sc.hand(hand).profile
    q = prof.rest_rad.copy()
    for j, v in joints.items():
        q[prof.joint_index(j)] = v
    assert np.all(q >= prof.lower_rad) and np.all(q <= prof.upper_rad), joints
    return _tip_r(sc, hand, q, site)


@pytest.mark.parametrize("AL", AL_HANDS)
def test_allegro_layout_size_and_mass(AL):
    """Fingers along -X (right hand; +X for the left) from a 95 mm palm, index on the thumb side (+Z), the thumb
    beside the palm at rest."""
    sc = MujocoScene.for_hand(AL)
    sc.reset()
    s = {n: _site_r(sc, AL, n) for n in ("index_tip", "middle_tip", "ring_tip", "thumb_tip", "middle_base")}
    assert s["middle_tip"][0] == pytest.approx(-(0.095 + 0.0007 + 0.0164 + 0.054 + 0.0384 + 0.0387), abs=1e-6)
    assert s["index_tip"][2] > s["middle_tip"][2] + 0.04 > s["ring_tip"][2] + 0.08
    assert s["thumb_tip"][2] > 0.15 and s["thumb_tip"][0] > s["middle_base"][0]  # out to the thumb side
    assert s["thumb_tip"][1] < 0.0  # rest thj0 = 0.3: already turned a little palm-ward
    m = sc.model
    palm = m.body(f"{sc.hand(AL).profile.side}/palm").id
    assert m.body_subtreemass[palm] == pytest.approx(1.08, abs=0.005)  # the manual's ~1.08 kg


@pytest.mark.parametrize("AL", AL_HANDS)
@pytest.mark.parametrize("prefix", sorted(AL_FINGERS))
def test_allegro_flexion_curls_each_finger_toward_the_palm(prefix, AL):
    sc = MujocoScene.for_hand(AL)
    site = f"{AL_FINGERS[prefix]}_tip"
    y0 = _al_tip(sc, site)[1]
    for k in (1, 2, 3):
        y_pos = _al_tip(sc, site, **{f"{prefix}j{k}": 0.8})[1]
        y_neg = _al_tip(sc, site, **{f"{prefix}j{k}": -0.15})[1]
        assert y_pos < y0 - 0.02 < y0 + 0.002 < y_neg, (k, y0, y_pos, y_neg)  # palm = -Y; negative: back


@pytest.mark.parametrize("AL", AL_HANDS)
@pytest.mark.parametrize("prefix", sorted(AL_FINGERS))
def test_allegro_j0_turns_a_flexed_fingertip_toward_the_thumb(prefix, AL):
    """j0 turns the finger about its own long axis: positive swings a flexed tip to the thumb side (+Z)."""
    sc = MujocoScene.for_hand(AL)
    site = f"{AL_FINGERS[prefix]}_tip"
    j0, j1 = f"{prefix}j0", f"{prefix}j1"
    bent = _al_tip(sc, site, **{j1: 0.8})
    plus = _al_tip(sc, site, **{j1: 0.8, j0: 0.3})
    minus = _al_tip(sc, site, **{j1: 0.8, j0: -0.3})
    assert plus[2] > bent[2] + 0.02 and minus[2] < bent[2] - 0.02, (bent, plus, minus)
    # a straight finger rolls in place (the tip stays on the axis), as on the real hand
    straight = _al_tip(sc, site)
    np.testing.assert_allclose(_al_tip(sc, site, **{j0: 0.4}), straight, atol=1e-5)  # XML rounding


@pytest.mark.parametrize("AL", AL_HANDS)
def test_allegro_thumb_joints(AL):
    sc = MujocoScene.for_hand(AL)
    prof = sc.hand(AL).profile
    lo, hi = (float(b[prof.joint_index("thj0")]) for b in (prof.lower_rad, prof.upper_rad))
    # thj0 swings the thumb from beside the palm to under it (-Y), toward the middle of the hand
    beside, under = _al_tip(sc, "thumb_tip", thj0=lo), _al_tip(sc, "thumb_tip", thj0=hi)
    assert under[1] < beside[1] - 0.08 and under[2] < beside[2] - 0.05, (beside, under)
    # thj2, thj3 curl the thumb toward the fingers (-X in the right hand's frame)
    x0 = _al_tip(sc, "thumb_tip")[0]
    for j in ("thj2", "thj3"):
        assert _al_tip(sc, "thumb_tip", **{j: 0.8})[0] < x0 - 0.02, j
    # thj1 rolls the thumb: a straight thumb stays, a curled, opposed one turns toward the fingers' midline
    np.testing.assert_allclose(_al_tip(sc, "thumb_tip", thj1=0.6), _al_tip(sc, "thumb_tip"), atol=1e-5)
    curled = {"thj0": 1.1, "thj2": 0.6, "thj3": 0.6}
    z0 = _al_tip(sc, "thumb_tip", **curled)[2]
    assert _al_tip(sc, "thumb_tip", thj1=0.6, **curled)[2] < z0 - 0.02
    # an opposed, curled thumb comes to the index fingertip's side of the palm when the index curls too
    pinch_thumb = _al_tip(sc, "thumb_tip", thj0=1.3, thj1=0.9, thj2=0.6, thj3=0.6)
    assert pinch_thumb[1] < _site_r(sc, AL, "palm")[1] - 0.05


@pytest.mark.parametrize("AL", AL_HANDS)
def test_allegro_retargeted_flat_relaxed_fist_are_ordered(AL):
    """The real pipeline (joint-space map, safety stage) and servos: a fist curls nearer the palm than flat."""
    dist = _retargeted_tip_distances(AL, ("index", "middle", "ring", "thumb"))
    for f in ("index", "middle", "ring"):
        d = [dist[s][f] for s in ("flat", "relaxed", "fist")]
        assert d[0] > d[1] + 0.01 > d[2] + 0.05, (f, d)
        assert d[2] < 0.08, (f, d)  # fist: the tip is back at the palm
    assert dist["fist"]["thumb"] < dist["flat"]["thumb"] - 0.03, dist


# ------------------------------------------------------------------ Shadow Dexterous Hand (sim/shadow_right.xml)
SH_HANDS = ["shadow_right", "shadow_left"]
SH_FINGERS = {"FF": "index", "MF": "middle", "RF": "ring", "LF": "pinky"}


def _sh_tip(sc, site, **joints):
    """``site`` (right hand's frame, see ``_site_r``) with the profile's rest pose and ``joints`` (names without
    the side's ``rh_`` / ``lh_``) set."""
    (hand,) = sc.hands
    prof = sc.hand(hand).profile
    q = prof.rest_rad.copy()
    jp = "rh_" if prof.side == "right" else "lh_"
    for j, v in joints.items():
        q[prof.joint_index(f"{jp}{j}")] = v
    assert np.all(q >= prof.lower_rad) and np.all(q <= prof.upper_rad), joints
    return _tip_r(sc, hand, q, site)


@pytest.mark.parametrize("SH", SH_HANDS)
def test_shadow_layout_size_and_mass(SH):
    """Knuckles 95 / 99 / 95 / 86.5 mm from the wrist, 22 mm apart; 45 + 25 + 26 mm fingers; the thumb at 45 deg."""
    sc = MujocoScene.for_hand(SH)
    q0 = {j: 0.0 for j in ("FFJ2", "FFJ1", "MFJ2", "MFJ1", "RFJ2", "RFJ1", "LFJ5", "LFJ2", "LFJ1", "THJ4")}
    base = {f: _sh_tip(sc, f"{f}_base", **q0) for f in SH_FINGERS.values()}
    tip = {f: _sh_tip(sc, f"{f}_tip", **q0) for f in (*SH_FINGERS.values(), "thumb")}
    for f, x, z in (("index", 0.095, 0.033), ("middle", 0.099, 0.011), ("ring", 0.095, -0.011),
                    ("pinky", 0.0865, -0.033)):  # fmt: skip
        np.testing.assert_allclose(base[f], [-x, 0.0, z], atol=1e-6, err_msg=f)
        np.testing.assert_allclose(tip[f], [-(x + 0.045 + 0.025 + 0.026), 0.0, z], atol=1e-6, err_msg=f)
    thumb = tip["thumb"] - _sh_tip(sc, "thumb_base", **q0)
    assert np.linalg.norm(thumb) == pytest.approx(0.038 + 0.032 + 0.0275, abs=5e-5)  # XML rounding
    # in the palm plane, 45 deg between the fingers' direction (-X) and the thumb side (+Z)
    np.testing.assert_allclose(thumb / np.linalg.norm(thumb), [-np.sqrt(0.5), 0.0, np.sqrt(0.5)], atol=1e-4)
    m = sc.model
    side = sc.hand(SH).profile.side
    assert m.body_subtreemass[m.body(f"{side}/palm").id] == pytest.approx(0.80, abs=0.005)  # hand without forearm


@pytest.mark.parametrize("SH", SH_HANDS)
@pytest.mark.parametrize("f", sorted(SH_FINGERS))
def test_shadow_flexion_curls_each_finger_toward_the_palm(f, SH):
    sc = MujocoScene.for_hand(SH)
    site = f"{SH_FINGERS[f]}_tip"
    y0 = _sh_tip(sc, site)[1]
    for k in (3, 2, 1):
        y_pos = _sh_tip(sc, site, **{f"{f}J{k}": 0.8})[1]
        assert y_pos < y0 - 0.01, (k, y0, y_pos)  # palm = -Y
    assert _sh_tip(sc, site, **{f"{f}J3": -0.2})[1] > y0 + 0.01  # J3 can bend back (-15 deg)


@pytest.mark.parametrize("SH", SH_HANDS)
@pytest.mark.parametrize("f, sign", [("FF", -1.0), ("MF", -1.0), ("RF", 1.0), ("LF", 1.0)])
def test_shadow_j4_abduction_directions(f, sign, SH):
    """Positive J4: FF, MF away from the thumb (FF toward the middle finger), RF, LF toward the thumb side (+Z)."""
    sc = MujocoScene.for_hand(SH)
    site = f"{SH_FINGERS[f]}_tip"
    z0 = _sh_tip(sc, site)[2]
    dz = _sh_tip(sc, site, **{f"{f}J4": 0.3})[2] - z0
    assert sign * dz > 0.02, dz
    assert -sign * (_sh_tip(sc, site, **{f"{f}J4": -0.3})[2] - z0) > 0.02
    if f == "FF":  # toward the middle finger: the two tips come closer
        mid = _sh_tip(sc, "middle_tip")
        assert np.linalg.norm(_sh_tip(sc, site, FFJ4=0.3) - mid) < np.linalg.norm(_sh_tip(sc, site) - mid) - 0.01


@pytest.mark.parametrize("SH", SH_HANDS)
def test_shadow_lfj5_cups_the_palm(SH):
    """LFJ5 lifts the little finger's metacarpal palm-ward and toward the thumb side."""
    sc = MujocoScene.for_hand(SH)
    for site in ("pinky_base", "pinky_tip"):
        a, b = _sh_tip(sc, site, LFJ5=0.0), _sh_tip(sc, site, LFJ5=0.7)
        assert b[1] < a[1] - 0.015 and b[2] > a[2] + 0.005, (site, a, b)
    # the other fingers do not move
    np.testing.assert_allclose(_sh_tip(sc, "ring_tip", LFJ5=0.7), _sh_tip(sc, "ring_tip", LFJ5=0.0), atol=1e-9)


@pytest.mark.parametrize("SH", SH_HANDS)
def test_shadow_thumb_joints(SH):
    sc = MujocoScene.for_hand(SH)
    palm = _site_r(sc, SH, "palm")
    rest = _sh_tip(sc, "thumb_tip", THJ4=0.0)
    # THJ4 lifts the thumb out of the palm plane to the palm side (abduction into opposition)
    lifted = _sh_tip(sc, "thumb_tip", THJ4=1.2)
    assert lifted[1] < rest[1] - 0.07, (rest, lifted)
    # THJ3 (+-12 deg) turns the same way, a little
    assert _sh_tip(sc, "thumb_tip", THJ3=0.2)[1] < _sh_tip(sc, "thumb_tip")[1] - 0.005
    # THJ5 rotates about the thumb's rest direction: a flat thumb barely moves, a lifted one swings across
    # the palm toward the fingers (-Z) when positive, away when negative
    assert np.linalg.norm(_sh_tip(sc, "thumb_tip", THJ4=0.0, THJ5=0.7) - rest) < 1e-6
    toward = _sh_tip(sc, "thumb_tip", THJ4=1.2, THJ5=0.7)
    away = _sh_tip(sc, "thumb_tip", THJ4=1.2, THJ5=-0.7)
    assert toward[2] < lifted[2] - 0.03 < away[2] - 0.06, (lifted, toward, away)
    # THJ2, THJ1 curl the thumb toward the fingers: in the palm plane toward the first finger's side at THJ4 = 0,
    # back toward the palm face when it is opposed
    index_base = _site_r(sc, SH, "index_base")
    for j in ("THJ2", "THJ1"):
        curled = _sh_tip(sc, "thumb_tip", THJ4=0.0, **{j: 0.6})
        assert np.linalg.norm(curled - index_base) < np.linalg.norm(rest - index_base) - 0.01, j
        opp = _sh_tip(sc, "thumb_tip", THJ4=1.2, THJ5=0.7, **{j: 0.6})
        assert np.linalg.norm(opp - palm) < np.linalg.norm(toward - palm) - 0.005, j


@pytest.mark.parametrize(
    "finger, pose",
    [
        ("index", {"THJ5": 0.26, "THJ4": 1.09, "THJ3": -0.16, "THJ2": 0.09, "THJ1": 0.99,
                   "FFJ3": 0.79, "FFJ2": 1.45, "FFJ1": 0.13}),
        ("middle", {"THJ5": 0.77, "THJ4": 1.14, "THJ3": -0.1, "THJ2": 0.44, "THJ1": 0.05,
                    "MFJ3": 0.33, "MFJ2": 1.51, "MFJ1": 0.95}),
        ("ring", {"THJ5": 0.98, "THJ4": 1.22, "THJ3": 0.2, "THJ2": -0.03, "THJ1": 0.93,
                  "RFJ3": 0.5, "RFJ2": 1.44, "RFJ1": 1.5}),
        ("pinky", {"THJ5": 0.93, "THJ4": 1.2, "THJ3": 0.2, "THJ2": 0.23, "THJ1": -0.26,
                   "LFJ5": 0.76, "LFJ3": -0.17, "LFJ2": 1.17, "LFJ1": 1.55}),
    ],
)  # fmt: skip
def test_shadow_thumb_opposes_every_finger(finger, pose):
    """The thumb tip meets each fingertip within the joint ranges (the little finger needs LFJ5's cupping)."""
    sc = MujocoScene.for_hand("shadow_right")
    gap = np.linalg.norm(_sh_tip(sc, "thumb_tip", **pose) - _sh_tip(sc, f"{finger}_tip", **pose))
    assert gap < 0.005, gap
    if finger == "pinky":
        flat_palm = {**pose, "LFJ5": 0.0}
        assert np.linalg.norm(_sh_tip(sc, "thumb_tip", **flat_palm) - _sh_tip(sc, "pinky_tip", **flat_palm)) > 0.03


@pytest.mark.parametrize("SH", SH_HANDS)
def test_shadow_retargeted_flat_relaxed_fist_are_ordered(SH):
    """The real pipeline (joint-space map, safety stage) and servos: a fist curls nearer the palm than flat."""
    dist = _retargeted_tip_distances(SH, ("index", "middle", "ring", "pinky", "thumb"))
    for f in ("index", "middle", "ring", "pinky"):
        d = [dist[s][f] for s in ("flat", "relaxed", "fist")]
        assert d[0] > d[1] + 0.005 > d[2] + 0.05, (f, d)
        assert d[2] < 0.06, (f, d)  # fist: the tip is back at the palm
    assert dist["flat"]["thumb"] > dist["relaxed"]["thumb"] > dist["fist"]["thumb"] + 0.02, dist
