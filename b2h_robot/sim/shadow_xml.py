"""Generator of ``sim/shadow_right.xml`` and ``sim/shadow_left.xml``: the Shadow Dexterous Hand (E series) in
primitive geometry.

Called by :mod:`b2h_robot.sim.build` (``python -m b2h_robot.sim.build`` writes every model; the staleness test
compares the committed files with this output).  Frame: the canonical hand frame of every hand model of ours
(origin at the wrist mount, palm normal -Y, fingers along -X for the right hand, thumb side +Z;
docs/conventions.md).  Joint names and limits come from ``hw/shadow_<side>.toml`` (the profile is the authority;
the generator writes its limits into the joint ranges and actuator ctrlranges).  Everything below is written for
the right hand; the left hand (Shadow's left hand, the mirror image of the right) is that geometry mirrored in
the X = 0 plane as :mod:`b2h_robot.sim.build` mirrors LEAP (positions and geom directions x -> -x, hinge axes
a -> -M a), so the same joint angle gives the mirrored motion and every sign below holds for both hands; both
models use the profile's joint names, the vendor's: ``rh_*`` for the right hand, ``lh_*`` for the left.  The
wrist (WRJ2, WRJ1) is not modelled as joints: it is not in the profile and stays at 0, so the wrist housing is
fixed geometry and the origin is the WRJ1 (flexion) axis.

Dimensions are Shadow Robot Company's published figures for the E-series hand (technical specification, user
manual, and the link lengths of its published kinematic description), turned into our frame; no XML or mesh of
anyone's is copied:

* the knuckles (J4 and J3 axes, which cross) 95 mm from the wrist for the first (FF) and ring (RF) fingers,
  99 mm for the middle finger (MF), 22 mm apart across the palm (FF 33 mm to the thumb side of the palm's
  centre line, MF 11 mm, RF -11 mm, the little finger (LF) -33 mm);
* per finger: proximal phalanx 45 mm (J3 to J2), middle 25 mm (J2 to J1), distal 26 mm (J1 to the tip; the
  spec's overall "tip of finger to middle of knuckle" is 100 mm, the pad reaching a few mm beyond the
  kinematic tip point, where our capsule ends);
* the little finger's metacarpal (LFJ5) hinges 20.7 mm from the wrist, on the little finger's line; its
  knuckle is 65.8 mm further (86.5 mm from the wrist); the LFJ5 axis lies in the palm plane, inclined 35 deg
  from the hand's long axis toward the thumb side, so a positive LFJ5 cups the palm (the little finger's
  knuckle moves palm-ward and toward the thumb);
* thumb: THJ5 at 29 mm from the wrist, 34 mm to the thumb side and 8.5 mm palm-ward of the finger plane; at
  all-zero the thumb lies in the palm plane pointing 45 deg between the fingers' direction and the thumb
  side; proximal 38 mm (THJ4 to THJ3), THJ3 and THJ2 at one point (the hub), middle 32 mm (THJ2 to THJ1),
  distal 27.5 mm (THJ1 to the tip);
* palm 84 mm wide and 22 mm thick (the spec's), 99 mm from the middle knuckle to the wrist axis; mass of the
  hand from the wrist on 0.8 kg (our estimate: the spec's 4.3 kg is the whole hand with its forearm, where the
  20 motors sit; palm and wrist housing 0.4 kg, 70 g per finger, 90 g the thumb, 30 g the little finger's
  metacarpal).

Joint axes and signs (the vendor's conventions, as ``hw/shadow_right.toml`` and its joint-space map use them):

* ``<F>J3``, ``<F>J2``, ``<F>J1`` (F = FF, MF, RF, LF): flexion about the across-the-palm axis; positive curls
  toward the palm.  J1 and J2 are independent, position-actuated joints here (the real hand couples them
  with a tendon; docs/sim.md says why they are not coupled in this model).
* ``<F>J4``: abduction about the palm normal at the knuckle; positive moves FF and MF away from the thumb (FF
  toward the middle finger, MF toward the ring finger), RF and LF toward the thumb side.
* ``LFJ5``: the little finger's metacarpal, positive cups the palm.
* ``THJ5``: rotation of the thumb base about the thumb's rest direction (45 deg in the palm plane); positive
  swings a thumb that THJ4 has lifted across the palm toward the fingers (opposition).
* ``THJ4``: about the in-plane axis across the thumb's rest direction; positive lifts the thumb out of the
  palm plane to the palm side (abduction, into opposition).  ``THJ3`` (+-12 deg) is parallel to THJ4 at the
  end of the proximal phalanx, positive the same way.
* ``THJ2``, ``THJ1``: about the axis that is the palm normal at all-zero (it turns with THJ4); positive curls
  the thumb toward the fingers (in the palm plane toward the first finger at THJ4 = 0; across the palm when
  THJ4 has lifted the thumb).
"""

from __future__ import annotations

import numpy as np

from b2h_robot.sim.build import _chain, _f, _finish, _fr, _header, _ranges, _Side, _v

#: the real hand's joints are tendon-driven from motors in the forearm under the vendor's own position control;
#: these gains are ours: a 60 Hz command stream is tracked within ~1.5 deg against gravity
#: (tests/test_sim_tracking.py); the effort cap of 1 N m is our choice too (~10 N at the first finger's tip)
SERVO_SHADOW = {"kp": 10.0, "kv": 0.15, "armature": 0.001, "damping": 0.02, "force": 1.0}

_D = np.array([-1.0, 0.0, 0.0])  # the fingers' direction (right hand)
_FLEX = np.array([0.0, 0.0, 1.0])  # flexion axis: positive curls -X toward the palm (-Y)
_KNUCKLE_X = {"ff": -0.095, "mf": -0.099, "rf": -0.095}
_FINGER_Z = {"ff": 0.033, "mf": 0.011, "rf": -0.011, "lf": -0.033}
_FINGERS = {"index": "ff", "middle": "mf", "ring": "rf", "pinky": "lf"}  # site name -> joint prefix
#: J4 axis (the palm normal, signed): positive away from the thumb (-Z) for FF/MF, toward it (+Z) for RF/LF
_J4_AXIS = {"ff": (0.0, -1.0, 0.0), "mf": (0.0, -1.0, 0.0), "rf": (0.0, 1.0, 0.0), "lf": (0.0, 1.0, 0.0)}
_SEG = {"proximal": 0.045, "middle": 0.025, "distal": 0.026}
_RADIUS = {"proximal": 0.0095, "middle": 0.0088, "distal": 0.0082}  # capsule radii of the phalanges
_LF_J5 = np.array([-0.0207, 0.0, -0.033])
_LF_META = 0.0658  # LFJ5 to the little finger's knuckle, along -X
_LF_J5_AXIS = np.array([-np.cos(np.radians(35.0)), 0.0, np.sin(np.radians(35.0))])
_PALM_HALF_Y = 0.011
_PALM_Z = (-0.042, 0.042)  # the spec's 84 mm palm width
_TH_BASE = np.array([-0.029, -0.0085, 0.034])
_TH_U = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2.0)  # the thumb's direction at all-zero (in the palm plane)
_TH_B = np.array([1.0, 0.0, 1.0]) / np.sqrt(2.0)  # THJ4/THJ3 axis: b x u = -Y, positive lifts to the palm side
_TH_SEG = {"proximal": 0.038, "middle": 0.032, "distal": 0.0275}
_MASS = {
    "palm": 0.30, "wrist": 0.10, "lf_metacarpal": 0.03,
    "knuckle": 0.01, "proximal": 0.03, "middle": 0.017, "distal": 0.013,
    "th_base": 0.01, "th_proximal": 0.04, "th_hub": 0.005, "th_middle": 0.02, "th_distal": 0.015,
}  # fmt: skip  # kg; 0.80 in all


def _prefix(sd: _Side) -> str:
    """The vendor's joint-name prefix of the side: ``rh_`` (right hand) or ``lh_`` (left hand)."""
    return "rh_" if sd.side == "right" else "lh_"


def _capsule(
    sd: _Side, d: np.ndarray, length: float, r: float, mat: str, m: float, start: float = 0.0
) -> str:  # fmt: skip
    """A capsule along ``d`` whose rounded ends reach from ``start`` to ``length`` (its ends stay on the segment)."""
    a, b = (start + r) * d, (length - r) * d
    return f'<geom type="capsule" fromto="{sd.p(a)} {sd.p(b)}" size="{_f(r)}" material="{mat}" mass="{_f(m)}"/>'


def _knuckle_geom(sd: _Side, r: float = 0.0095, half: float = 0.0095) -> str:
    return (f'<geom type="cylinder" size="{_f(r)} {_f(half)}" zaxis="{sd.p((0.0, 0.0, 1.0))}" material="servo" '
            f'mass="{_f(_MASS["knuckle"])}"/>')  # fmt: skip


def _finger(sd: _Side, name: str, prefix: str, base: np.ndarray, rng: dict, ind: str) -> list[str]:
    P = prefix.upper()

    def jn(k: int, axis) -> str:
        n = f"{_prefix(sd)}{P}J{k}"
        lo, hi = rng[n]
        return f'<joint name="{n}" axis="{sd.ax(axis)}" range="{_fr(lo)} {_fr(hi)}"/>'

    s, r = _SEG, _RADIUS
    return [
        f"{ind}<!-- {name} ({P}) -->",
        f'{ind}<site name="{name}_base" pos="{sd.p(base)}"/>',
        *_chain(ind, [
            (f'<body name="{prefix}_knuckle" pos="{sd.p(base)}">', [jn(4, _J4_AXIS[prefix]), _knuckle_geom(sd)]),
            (f'<body name="{prefix}_proximal">',
             [jn(3, _FLEX), _capsule(sd, _D, s["proximal"], r["proximal"], "link", _MASS["proximal"])]),
            (f'<body name="{prefix}_middle" pos="{sd.p(s["proximal"] * _D)}">',
             [jn(2, _FLEX), _capsule(sd, _D, s["middle"], r["middle"], "link", _MASS["middle"])]),
            (f'<body name="{prefix}_distal" pos="{sd.p(s["middle"] * _D)}">', [
                jn(1, _FLEX),
                _capsule(sd, _D, s["distal"], r["distal"], "tip", _MASS["distal"]),
                f'<site name="{name}_tip" pos="{sd.p(s["distal"] * _D)}"/>',
            ]),
        ]),
    ]  # fmt: skip


def _little_finger(sd: _Side, rng: dict) -> list[str]:
    jp = _prefix(sd)
    lo, hi = rng[f"{jp}LFJ5"]
    half = 0.0095  # metacarpal half width: the palm's strip on the little finger's line, z = -0.0425 .. -0.0235
    box_c = np.array([-0.5 * _LF_META, 0.0, 0.0])
    ind = "      "
    return [
        f"{ind}<!-- little finger (LF): metacarpal LFJ5, then J4..J1 -->",
        f'{ind}<body name="lf_metacarpal" pos="{sd.p(_LF_J5)}">',
        f'{ind}  <joint name="{jp}LFJ5" axis="{sd.ax(_LF_J5_AXIS)}" range="{_fr(lo)} {_fr(hi)}"/>',
        f'{ind}  <geom type="box" pos="{sd.p(box_c)}" '
        f'size="{_f(0.5 * _LF_META - 0.003)} {_f(_PALM_HALF_Y)} {_f(half)}" '
        f'material="palm" mass="{_f(_MASS["lf_metacarpal"])}"/>',
        *_finger(sd, "pinky", "lf", np.array([-_LF_META, 0.0, 0.0]), rng, ind + "  "),
        f"{ind}</body>",
    ]


def _thumb(sd: _Side, rng: dict) -> list[str]:
    u, b = _TH_U, _TH_B
    flex = np.array([0.0, -1.0, 0.0])  # THJ2, THJ1 at all-zero: positive turns u toward -b (the fingers)
    s = _TH_SEG

    def jn(n: str, axis) -> str:
        lo, hi = rng[f"{_prefix(sd)}{n}"]
        return f'<joint name="{_prefix(sd)}{n}" axis="{sd.ax(axis)}" range="{_fr(lo)} {_fr(hi)}"/>'

    ind = "      "
    hub = (f'<geom type="cylinder" size="0.0095 0.009" zaxis="{sd.p(b)}" material="servo" '
           f'mass="{_f(_MASS["th_hub"])}"/>')  # fmt: skip
    base = (f'<geom type="cylinder" size="0.011 0.01" zaxis="{sd.p(u)}" pos="{sd.p(-0.004 * u)}" material="servo" '
            f'mass="{_f(_MASS["th_base"])}"/>')  # fmt: skip
    return [
        f"{ind}<!-- thumb (TH) -->",
        f'{ind}<site name="thumb_base" pos="{sd.p(_TH_BASE)}"/>',
        *_chain(ind, [
            (f'<body name="th_base" pos="{sd.p(_TH_BASE)}">', [jn("THJ5", -u), base]),
            ('<body name="th_proximal">',
             [jn("THJ4", b), _capsule(sd, u, s["proximal"], 0.0105, "link", _MASS["th_proximal"], start=0.004)]),
            (f'<body name="th_hub" pos="{sd.p(s["proximal"] * u)}">', [jn("THJ3", b), hub]),
            ('<body name="th_middle">',
             [jn("THJ2", flex), _capsule(sd, u, s["middle"], 0.0095, "link", _MASS["th_middle"])]),
            (f'<body name="th_distal" pos="{sd.p(s["middle"] * u)}">', [
                jn("THJ1", flex),
                _capsule(sd, u, s["distal"], 0.0088, "tip", _MASS["th_distal"]),
                f'<site name="thumb_tip" pos="{sd.p(s["distal"] * u)}"/>',
            ]),
        ]),
    ]  # fmt: skip


def shadow_xml(side: str = "right") -> str:
    """The model of the ``side`` ("right" | "left") hand: the right hand's geometry, mirrored for the left."""
    sd = _Side(side)
    rng = _ranges(f"shadow_{side}")
    hy = _PALM_HALF_Y
    z_lf = -0.0235  # the little finger's metacarpal takes the palm's ulnar strip beyond LFJ5
    main_x, main_z = (-0.088, 0.0), (z_lf, _PALM_Z[1])
    heel_x, heel_z = (_LF_J5[0], 0.0), (_PALM_Z[0], z_lf)

    def box(name: str, xs, zs, mat: str, m: float) -> str:
        c = (0.5 * (xs[0] + xs[1]), 0.0, 0.5 * (zs[0] + zs[1]))
        h = (0.5 * (xs[1] - xs[0]), hy, 0.5 * (zs[1] - zs[0]))
        return f'      <geom name="{name}" type="box" pos="{sd.p(c)}" size="{_v(h)}" material="{mat}" mass="{_f(m)}"/>'

    area_main = (main_x[1] - main_x[0]) * (main_z[1] - main_z[0])
    area_heel = (heel_x[1] - heel_x[0]) * (heel_z[1] - heel_z[0])
    m_main = _MASS["palm"] * area_main / (area_main + area_heel)
    L = _header(f"shadow_{side}", SERVO_SHADOW)
    L += [
        "  <worldbody>",
        '    <body name="palm">',
        box("palm", main_x, main_z, "palm", m_main),
        box("palm_heel", heel_x, heel_z, "palm", _MASS["palm"] - m_main),
        # the wrist housing (WRJ1 flexion axis across the palm at the origin, WRJ2 34 mm toward the forearm),
        # fixed: the wrist joints are not in the profile and stay at 0
        f'      <geom name="wrist_wrj1" type="cylinder" pos="{sd.p((0.006, 0.0, 0.0))}" size="0.013 0.03" '
        f'zaxis="{sd.p((0.0, 0.0, 1.0))}" material="servo" mass="{_f(_MASS["wrist"] * 0.5)}"/>',
        f'      <geom name="wrist_wrj2" type="cylinder" pos="{sd.p((0.034, 0.0, 0.0))}" size="0.014 0.014" '
        f'zaxis="{sd.p((0.0, 1.0, 0.0))}" material="servo" mass="{_f(_MASS["wrist"] * 0.5)}"/>',
        f'      <site name="palm" pos="{sd.p((-0.05, 0.0, 0.0))}"/>',
        '      <site name="wrist" pos="0 0 0"/>',
    ]
    for name, prefix in _FINGERS.items():
        if prefix != "lf":
            base = np.array([_KNUCKLE_X[prefix], 0.0, _FINGER_Z[prefix]])
            L += _finger(sd, name, prefix, base, rng, "      ")
    L += _little_finger(sd, rng)
    L += _thumb(sd, rng)
    L += ["    </body>", "  </worldbody>"]
    return _finish(L, list(rng.items()))


SHADOW_MODELS = {f"shadow_{side}.xml": (lambda side=side: shadow_xml(side)) for side in ("right", "left")}
