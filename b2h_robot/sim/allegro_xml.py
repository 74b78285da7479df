"""Generator of ``sim/allegro_right.xml`` and ``sim/allegro_left.xml``: the Wonik Allegro Hand (v3/v4) in primitive
geometry.

Called by :mod:`b2h_robot.sim.build` (``python -m b2h_robot.sim.build`` writes every model; the staleness test
compares the committed files with this output).  Frame: the canonical hand frame of every hand model of ours
(origin at the wrist mount, palm normal -Y, fingers along -X for the right hand, thumb side +Z;
docs/conventions.md).  Joint names and limits come from ``hw/allegro_<side>.toml`` (the profile is the authority;
the generator writes its limits into the joint ranges and actuator ctrlranges).  Everything below is written for
the right hand; the left hand (Wonik's left Allegro Hand, the mirror image of the right) is that geometry mirrored
in the X = 0 plane as :mod:`b2h_robot.sim.build` mirrors LEAP (positions and geom directions x -> -x, hinge axes
a -> -M a), so the same joint angle gives the mirrored motion and every sign below holds for both hands.

Dimensions are the vendor's published kinematics of the Allegro Hand (Wonik Robotics: the user's manual and the
kinematic description that ships with its ROS driver), turned into our frame:

* palm 95 mm long (wrist mount to the finger bases), 113 mm wide, 40.8 mm thick, its centre 9.3 mm to the back
  of the fingers' axis plane; hand mass ~1.08 kg (manual), here 0.42 kg palm and 0.165 kg per finger;
* three fingers 43.5 mm apart (index on the thumb side), the index and ring fingers canted 5 deg outward in the
  palm plane and their bases 2.2 mm nearer the wrist than the middle finger's;
* per finger: joint 0 at the palm, joint 1 16.4 mm further, joint 2 54.0 mm beyond joint 1, joint 3 38.4 mm
  beyond joint 2, the fingertip (a 12 mm radius dome) 38.7 mm beyond joint 3; links 19.6 mm (palm normal) by
  27.5 mm (across);
* thumb: joint 0 (``thj0``) 49 mm from the wrist mount, 19.3 mm to the thumb side and 18.2 mm to the back of
  the finger plane, its axis along the hand's long axis (turned 5 deg in the palm plane); joint 1 30.4 mm
  nearer the wrist, 5 mm palm-ward and 37.4 mm to the thumb side of joint 0; then 17.7 mm to joint 2, 51.4 mm
  to joint 3 and 54.3 mm to the thumb tip (a 12 mm radius dome), all along the thumb, which at ``thj0 = 0``
  points to the thumb side (+Z), 5 deg toward the wrist.

Joint axes and signs (the vendor's):

* ``<f>j0`` (f = ff, mf, rf) turns the finger about its own long axis at the palm: a straight finger rolls in
  place, a flexed one swings its tip sideways; positive moves a flexed fingertip toward the thumb side.
* ``<f>j1`` .. ``<f>j3``: flexion about the across-the-palm axis; positive curls toward the palm.
* ``thj0``: about the hand's long axis; the thumb lies beside the palm at the low end of its range and swings
  under the palm (opposition) as it grows.
* ``thj1``: about the thumb's own long axis (a roll; it turns the plane the thumb curls in); positive turns the
  curl toward the fingers.
* ``thj2``, ``thj3``: flexion; positive curls the thumb toward the fingers.
"""

from __future__ import annotations

import numpy as np

from b2h_robot.sim.build import _chain, _f, _finish, _header, _ranges, _Side, _v

#: joint torque capped at ~0.7 N m (the manual's maximum joint torque); the real hand runs a torque-level PD of
#: its own, these gains are ours: a 60 Hz command stream is tracked within ~1.5 deg against gravity
#: (tests/test_sim_tracking.py: 0.7 deg RMS); a larger kv only adds lag
SERVO_ALLEGRO = {"kp": 20.0, "kv": 0.3, "armature": 0.002, "damping": 0.05, "force": 0.7}

_PALM_LEN, _PALM_HALF = 0.095, (0.0475, 0.0204, 0.0565)  # (along, normal, across) half sizes (m)
_PALM_BACK_Y = 0.0093  # palm box centre behind the fingers' axis plane (+Y = back of the hand)
_MIDDLE_BASE_X = -(_PALM_LEN + 0.0007)  # the middle finger's joint 0, just beyond the palm's end
_FINGER_PITCH = 0.0435
_CANT_RAD = np.radians(5.0)  # index and ring canted outward in the palm plane
_SIDE_SETBACK = 0.0022  # index and ring bases this much nearer the wrist than the middle finger's
_SEG = {"j0_j1": 0.0164, "j1_j2": 0.054, "j2_j3": 0.0384, "j3_tip": 0.0387}
_TIP_R = 0.012
_LINK_HALF = (0.0098, 0.01375)  # link half sizes: palm normal, across
_FINGERS = {"index": ("ff", 1.0), "middle": ("mf", 0.0), "ring": ("rf", -1.0)}  # name -> (prefix, side sign)
# thumb (right hand, canonical frame, all joints at 0)
_TH_BASE = np.array([-0.049, 0.0182, 0.0193])
_TH_TILT_RAD = np.radians(5.0)
_TH_A0 = np.array([np.cos(_TH_TILT_RAD), 0.0, -np.sin(_TH_TILT_RAD)])  # thj0 axis: the hand's long axis
_TH_U = np.array([np.sin(_TH_TILT_RAD), 0.0, np.cos(_TH_TILT_RAD)])  # the thumb's direction at thj0 = 0
_TH_J1 = np.array([0.0304, -0.005, 0.0374])  # thj1 from thj0
_TH_SEG = {"j1_j2": 0.0177, "j2_j3": 0.0514, "j3_tip": 0.0543}
_MASS = {"palm": 0.42, "base": 0.03, "proximal": 0.065, "medial": 0.04, "distal": 0.03}  # kg; 0.165 per finger


def _box_along(sd: _Side, d: np.ndarray, length: float, half_normal: float, half_across: float) -> str:
    """Attributes of a box from 0 to ``length`` along ``d`` (unit, perpendicular to the palm normal).

    The box's own axes are explicit: z along ``d``, y the back-of-hand normal (+Y), x = y cross z (across); all
    given for the right hand and mirrored by ``sd`` (a box is its own mirror image about its axes).
    """
    y = np.array([0.0, 1.0, 0.0])
    x = np.cross(y, d)
    c = 0.5 * length * d
    return (f'type="box" pos="{sd.p(c)}" size="{_f(half_across)} {_f(half_normal)} {_f(length / 2)}" '
            f'xyaxes="{sd.p(x)} {sd.p(y)}"')  # fmt: skip


def _finger(sd: _Side, name: str, prefix: str, sgn: float, rng: dict) -> list[str]:
    d = np.array([-np.cos(_CANT_RAD * sgn), 0.0, np.sin(_CANT_RAD * sgn)])  # distal direction
    flex = np.cross(d, (0.0, -1.0, 0.0))  # across the palm: positive curls d toward the palm (-Y)
    base = np.array([_MIDDLE_BASE_X + abs(sgn) * _SIDE_SETBACK, 0.0, sgn * _FINGER_PITCH])
    j = {k: rng[f"{prefix}j{k}"] for k in range(4)}
    hn, ha = _LINK_HALF
    g = _SEG
    tip_c = g["j3_tip"] - _TIP_R

    def jn(k: int, axis: np.ndarray) -> str:
        return f'<joint name="{prefix}j{k}" axis="{sd.ax(axis)}" range="{_f(j[k][0])} {_f(j[k][1])}"/>'

    def box(length: float, mat: str, m: float) -> str:
        return f'<geom {_box_along(sd, d, length, hn, ha)} material="{mat}" mass="{_f(m)}"/>'

    ind = "      "
    return [
        f"{ind}<!-- {name} ({prefix}) -->",
        f'{ind}<site name="{name}_base" pos="{sd.p(base + g["j0_j1"] * d)}"/>',
        *_chain(ind, [
            (f'<body name="{prefix}_base" pos="{sd.p(base)}">', [jn(0, d), box(g["j0_j1"], "servo", _MASS["base"])]),
            (f'<body name="{prefix}_proximal" pos="{sd.p(g["j0_j1"] * d)}">',
             [jn(1, flex), box(g["j1_j2"], "link", _MASS["proximal"])]),
            (f'<body name="{prefix}_medial" pos="{sd.p(g["j1_j2"] * d)}">',
             [jn(2, flex), box(g["j2_j3"], "servo", _MASS["medial"])]),
            (f'<body name="{prefix}_distal" pos="{sd.p(g["j2_j3"] * d)}">', [
                jn(3, flex),
                box(tip_c, "link", _MASS["distal"] * 0.6),
                f'<geom type="sphere" pos="{sd.p(tip_c * d)}" size="{_f(_TIP_R)}" material="tip" '
                f'mass="{_f(_MASS["distal"] * 0.4)}"/>',
                f'<site name="{name}_tip" pos="{sd.p(g["j3_tip"] * d)}"/>',
            ]),
        ]),
    ]  # fmt: skip


def _thumb(sd: _Side, rng: dict) -> list[str]:
    u, a0 = _TH_U, _TH_A0
    flex = np.array([0.0, -1.0, 0.0])  # thj2, thj3: curl the thumb (+Z) toward the fingers (-X)
    hn, ha = _LINK_HALF
    s = _TH_SEG
    tip_c = s["j3_tip"] - _TIP_R
    j = {k: rng[f"thj{k}"] for k in range(4)}

    def jn(k: int, axis: np.ndarray) -> str:
        return f'<joint name="thj{k}" axis="{sd.ax(axis)}" range="{_f(j[k][0])} {_f(j[k][1])}"/>'

    def box(length: float, mat: str, m: float) -> str:
        return f'<geom {_box_along(sd, u, length, hn, ha)} material="{mat}" mass="{_f(m)}"/>'

    ind = "      "
    # the thumb's base block: from the thj0 axis out to thj1 (the motor housing on the back of the palm)
    hub_len = float(np.linalg.norm(_TH_J1))
    hub = (f'type="box" pos="{sd.p(0.5 * _TH_J1)}" size="0.015 0.015 {_f(hub_len / 2)}" '
           f'zaxis="{sd.p(_TH_J1 / hub_len)}"')  # fmt: skip
    return [
        f"{ind}<!-- thumb (th) -->",
        f'{ind}<site name="thumb_base" pos="{sd.p(_TH_BASE)}"/>',
        *_chain(ind, [
            (f'<body name="th_base" pos="{sd.p(_TH_BASE)}">',
             [jn(0, a0), f'<geom {hub} material="servo" mass="{_f(_MASS["base"])}"/>']),
            (f'<body name="th_proximal" pos="{sd.p(_TH_J1)}">',
             [jn(1, u), box(s["j1_j2"], "servo", _MASS["proximal"] * 0.4)]),
            (f'<body name="th_medial" pos="{sd.p(s["j1_j2"] * u)}">',
             [jn(2, flex), box(s["j2_j3"], "link", _MASS["proximal"] * 0.6 + _MASS["medial"] * 0.5)]),
            (f'<body name="th_distal" pos="{sd.p(s["j2_j3"] * u)}">', [
                jn(3, flex),
                box(tip_c, "servo", _MASS["medial"] * 0.5 + _MASS["distal"] * 0.6),
                f'<geom type="sphere" pos="{sd.p(tip_c * u)}" size="{_f(_TIP_R)}" material="tip" '
                f'mass="{_f(_MASS["distal"] * 0.4)}"/>',
                f'<site name="thumb_tip" pos="{sd.p(s["j3_tip"] * u)}"/>',
            ]),
        ]),
    ]  # fmt: skip


def allegro_xml(side: str = "right") -> str:
    """The model of the ``side`` ("right" | "left") hand: the right hand's geometry, mirrored for the left."""
    sd = _Side(side)
    rng = _ranges(f"allegro_{side}")
    hl, hn, ha = _PALM_HALF
    L = _header(f"allegro_{side}", SERVO_ALLEGRO)
    L += [
        "  <worldbody>",
        '    <body name="palm">',
        f'      <geom name="palm" type="box" pos="{sd.p((-hl, _PALM_BACK_Y, 0.0))}" size="{_v((hl, hn, ha))}" '
        f'material="palm" mass="{_f(_MASS["palm"])}"/>',
        f'      <geom name="wrist_mount" type="cylinder" pos="{sd.p((0.004, _PALM_BACK_Y, 0.0))}" '
        f'zaxis="{sd.p((1.0, 0.0, 0.0))}" size="0.03 0.004" material="servo" mass="0"/>',
        f'      <site name="palm" pos="{sd.p((-hl, 0.0, 0.0))}"/>',
        '      <site name="wrist" pos="0 0 0"/>',
    ]
    for name, (prefix, sgn) in _FINGERS.items():
        L += _finger(sd, name, prefix, sgn, rng)
    L += _thumb(sd, rng)
    L += ["    </body>", "  </worldbody>"]
    return _finish(L, list(rng.items()))


ALLEGRO_MODELS = {f"allegro_{side}.xml": (lambda side=side: allegro_xml(side)) for side in ("right", "left")}
