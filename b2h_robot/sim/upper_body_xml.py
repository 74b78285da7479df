"""Generator of ``sim/upper_body_<hand>.xml``: the upper-body robot with a robot hand at each wrist.

Called by :mod:`b2h_robot.sim.build` (``python -m b2h_robot.sim.build`` writes every model; the staleness
test compares the committed files with this output).  The robot stands on a pedestal in MuJoCo's Z-up world,
facing -Y (the ``front`` camera), its left toward +X, like the two-hand scene.  Inside, everything is built
in the canonical frame (body ``robot``, rotated by ``CANON_TO_WORLD``): torso, neck and head fixed, two arms
with the joints of :mod:`b2h_robot.sim.upper_body` at the canonical skeleton's joint positions
(:mod:`b2h_robot.skeleton.body`), and the hand models of ``sim/`` attached at the wrists under the prefixes
``left/`` and ``right/`` (their root frame is the canonical hand frame, so they mount without a rotation).

Arm servos are position actuators strong enough to follow a gesture within a few degrees (the arm's links
are gravity-compensated, as a robot's arm controller would do); the hands keep their own servo models.
"""

from __future__ import annotations

import numpy as np

from b2h_robot.profiles import load_hand_profile
from b2h_robot.sim.build import CANON_TO_WORLD, _camera_xml, _f, _v, quat_wxyz, scene_assets_xml
from b2h_robot.sim.upper_body import ARM_JOINT_TABLE, arm_axis
from b2h_robot.skeleton.body import ARM_OFFSETS_LEFT_M

#: hand name in ``mujoco:upper_body?hand=NAME`` -> (left profile or None, right profile)
UPPER_BODY_HANDS: dict[str, tuple[str | None, str]] = {
    "leap": ("leap_left", "leap_right"),
    "amazinghand": ("amazinghand_left", "amazinghand_right"),
    "gripper": (None, "gripper_sts3215"),  # one gripper profile (right); the left wrist carries a flange
    "allegro": ("allegro_left", "allegro_right"),
    "shadow": ("shadow_left", "shadow_right"),
}
SPINE3_HEIGHT_M = 1.25  # world height of the canonical origin (spine3, mid-chest)
#: arm servo gains: stiff position servos (N m / rad, N m s / rad), effort cap (N m)
ARM_SERVO = {"kp": 1000.0, "kv": 40.0, "force": 60.0, "armature": 0.02, "damping": 1.0}
_MIRROR = np.array([-1.0, 1.0, 1.0])


def upper_body_file(hand: str) -> str:
    return f"upper_body_{hand}.xml"


def _p(side: str, xyz) -> str:
    a = np.asarray(xyz, dtype=float)
    return _v(a if side == "left" else a * _MIRROR)


def _torso() -> list[str]:
    g = 'contype="0" conaffinity="0"'
    return [
        f'      <geom name="chest" type="ellipsoid" size="0.15 0.19 0.1" pos="0 -0.05 -0.01" material="shell" {g}/>',
        f'      <geom name="chest_light" type="cylinder" size="0.035 0.006" pos="0 0.0 0.098" material="eye" {g}/>',
        f'      <geom name="chest_ring" type="cylinder" size="0.05 0.004" pos="0 0.0 0.094" material="accent" {g}/>',
        f'      <geom name="waist" type="cylinder" size="0.09 0.06" pos="0 -0.27 -0.01" zaxis="0 1 0" '
        f'material="joint" {g}/>',
        f'      <geom name="hips" type="ellipsoid" size="0.12 0.07 0.09" pos="0 -0.36 -0.01" material="shell" {g}/>',
        f'      <geom name="pedestal" type="cylinder" size="0.06 {_f((SPINE3_HEIGHT_M - 0.4) / 2)}" '
        f'pos="0 {_f(-0.4 - (SPINE3_HEIGHT_M - 0.4) / 2)} -0.01" zaxis="0 1 0" material="joint" {g}/>',
        f'      <geom name="base" type="cylinder" size="0.25 0.02" pos="0 {_f(-SPINE3_HEIGHT_M + 0.02)} -0.01" '
        f'zaxis="0 1 0" material="shell" {g}/>',
        f'      <geom name="neck" type="cylinder" size="0.04 0.05" pos="0 0.18 0" zaxis="0 1 0" material="joint" {g}/>',
        f'      <geom name="head" type="ellipsoid" size="0.1 0.115 0.105" pos="0 0.32 0.01" material="shell" {g}/>',
        f'      <geom name="face" type="ellipsoid" size="0.08 0.05 0.04" pos="0 0.33 0.08" material="visor" {g}/>',
        f'      <geom name="left_eye" type="sphere" size="0.014" pos="0.032 0.335 0.112" material="eye" {g}/>',
        f'      <geom name="right_eye" type="sphere" size="0.014" pos="-0.032 0.335 0.112" material="eye" {g}/>',
        '      <site name="head" pos="0 0.32 0.01"/>',
    ]


def _arm(side: str, hand_model: str | None, indent: str) -> list[str]:
    off_collar, off_shoulder, off_elbow, off_wrist = ARM_OFFSETS_LEFT_M
    names = [f"{side}_{j.suffix}" for j in ARM_JOINT_TABLE]
    rng = {f"{side}_{j.suffix}": (j.lower_rad, j.upper_rad) for j in ARM_JOINT_TABLE}

    def joint(n: str, ind: str) -> str:
        lo, hi = rng[n]
        return f'{ind}<joint name="{n}" axis="{_v(arm_axis(n))}" range="{_f(lo)} {_f(hi)}"/>'

    sgn = 1.0 if side == "left" else -1.0
    u, f = float(off_elbow[0]), float(off_wrist[0])
    i0, i1, i2, i3, i4 = (indent + "  " * k for k in range(5))
    out = [
        f"{i0}<!-- {side} arm -->",
        f'{i0}<body name="{side}_collar" pos="{_p(side, off_collar)}" gravcomp="1">',
        joint(names[0], i1),
        joint(names[1], i1),
        f'{i1}<geom type="capsule" fromto="0 0 0 {_p(side, off_shoulder)}" size="0.035" material="shell"/>',
        f'{i1}<body name="{side}_shoulder" pos="{_p(side, off_shoulder)}" gravcomp="1">',
        *(joint(n, i2) for n in names[2:5]),
        f'{i2}<geom type="sphere" size="0.055" material="joint"/>',
        f'{i2}<geom type="capsule" fromto="{_p(side, (0.05, 0, 0))} {_p(side, (u - 0.05, 0, 0))}" size="0.042" '
        'material="shell"/>',
        f'{i2}<site name="{side}_shoulder" pos="0 0 0"/>',
        f'{i2}<body name="{side}_elbow" pos="{_p(side, off_elbow)}" gravcomp="1">',
        *(joint(n, i3) for n in names[5:7]),
        f'{i3}<geom type="cylinder" size="0.042 0.045" zaxis="0 1 0" material="joint"/>',
        f'{i3}<geom type="capsule" fromto="{_p(side, (0.045, 0, 0))} {_p(side, (f - 0.04, 0, 0))}" size="0.034" '
        'material="shell"/>',
        f'{i3}<site name="{side}_elbow" pos="0 0 0"/>',
        f'{i3}<body name="{side}_wrist" pos="{_p(side, off_wrist)}" gravcomp="1">',
        *(joint(n, i4) for n in names[7:9]),
        f'{i4}<geom type="sphere" size="0.034" material="joint"/>',
        f'{i4}<site name="{side}_wrist" pos="0 0 0"/>',
    ]
    flange = (sgn * 0.028, 0.0, 0.0)
    if hand_model is None:
        out.append(f'{i4}<geom name="{side}_flange" type="cylinder" size="0.03 0.008" pos="{_v(flange)}" '
                   'zaxis="1 0 0" material="joint"/>')  # fmt: skip
    else:
        out += [
            f'{i4}<body name="{side}_hand_mount" pos="{_v((sgn * 0.034, 0.0, 0.0))}">',
            f'{i4}  <attach model="{hand_model}" body="palm" prefix="{side}/"/>',
            f"{i4}</body>",
        ]
    out += [f"{i3}</body>", f"{i2}</body>", f"{i1}</body>", f"{i0}</body>"]
    return out


def upper_body_xml(hand: str) -> str:
    if hand not in UPPER_BODY_HANDS:
        raise ValueError(f"upper body: unknown hand {hand!r}; expected one of {sorted(UPPER_BODY_HANDS)}")
    left, right = UPPER_BODY_HANDS[hand]
    s = ARM_SERVO
    z0 = SPINE3_HEIGHT_M
    look = (0.0, -0.12, z0 - 0.01)
    front = np.array([0.55, -1.52, z0 + 0.25])
    f = np.asarray(look) - front
    dist = float(np.linalg.norm(f))
    azimuth = float(np.degrees(np.arctan2(f[1], f[0])))
    elevation = float(np.degrees(np.arcsin(f[2] / dist)))
    L = [
        f'<mujoco model="upper_body_{hand}">',
        "  <!-- Generated by b2h_robot/sim/upper_body_xml.py (python -m b2h_robot.sim.build); edit the generator."
        " Robot faces -Y, its left is +X, Z up. -->",
        '  <compiler angle="radian" autolimits="true"/>',
        '  <option timestep="0.002" integrator="implicitfast"/>',
        # MuJoCo's default free camera (the viewer's camera on load and on reset) = the front camera: it looks at
        # the statistic center from 1.5 x extent away, at the global azimuth and elevation
        f'  <statistic center="{_v(look)}" extent="{_f(dist / 1.5)}"/>',
        "  <visual>",
        f'    <global azimuth="{_f(azimuth)}" elevation="{_f(elevation)}"/>',
        # offscreen frames without multisampling: a 1280 x 720 frame renders about 2.5x faster in software GL
        '    <quality offsamples="0"/>',
        "  </visual>",
        "  <default>",
        '    <default class="arm">',
        f'      <joint damping="{_f(s["damping"])}" armature="{_f(s["armature"])}" limited="true"/>',
        '      <geom contype="0" conaffinity="0" density="600"/>',
        f'      <position kp="{_f(s["kp"])}" kv="{_f(s["kv"])}" forcerange="{_f(-s["force"])} {_f(s["force"])}"/>',
        '      <site size="0.01" rgba="1 0.2 0.2 0.8" group="4"/>',
        "    </default>",
        "  </default>",
        *scene_assets_xml(),
        '    <material name="shell" rgba="0.93 0.93 0.95 1" specular="0.4" shininess="0.5"/>',
        '    <material name="joint" rgba="0.2 0.22 0.26 1" specular="0.3"/>',
        '    <material name="accent" rgba="0.2 0.55 0.85 1"/>',
        '    <material name="visor" rgba="0.08 0.09 0.12 1" specular="0.8" shininess="0.9"/>',
        '    <material name="eye" rgba="0.4 0.85 1 1" emission="0.8"/>',
    ]
    for prof in (left, right):
        if prof is not None:
            L.append(f'    <model name="{prof}" file="{load_hand_profile(prof).sim.mjcf}"/>')  # the profile's model
    L += [
        "  </asset>",
        "  <worldbody>",
        '    <light name="key" pos="0.9 -1.6 2.6" dir="-0.35 0.6 -0.7" diffuse="0.75 0.75 0.75" castshadow="true"/>',
        '    <light name="fill" pos="-1.2 -1.0 1.9" dir="0.5 0.4 -0.4" diffuse="0.35 0.35 0.35" castshadow="false"/>',
        '    <light name="rim" pos="0 1.2 2.2" dir="0 -0.6 -0.5" diffuse="0.25 0.25 0.28" castshadow="false"/>',
        '    <geom name="floor" type="plane" size="3 3 0.1" material="floor" contype="0" conaffinity="0"/>',
        # the whole upper body with room for the arms' reach, slightly from the robot's left
        _camera_xml("front", front, look, 45),
        _camera_xml("straight", (0.0, -1.5, z0 + 0.1), look, 45),
        _camera_xml("hands", (0.25, -0.95, z0 + 0.05), (0.0, -0.3, z0 - 0.2), 45),
        f'    <body name="robot" pos="0 0 {_f(z0)}" quat="{quat_wxyz(CANON_TO_WORLD)}" childclass="arm">',
        *_torso(),
    ]
    L += _arm("left", left, "      ")
    L += _arm("right", right, "      ")
    L += ["    </body>", "  </worldbody>", "  <actuator>"]
    for side in ("left", "right"):
        for j in ARM_JOINT_TABLE:
            n = f"{side}_{j.suffix}"
            rng = f"{_f(j.lower_rad)} {_f(j.upper_rad)}"
            L.append(f'    <position name="{n}" joint="{n}" class="arm" ctrlrange="{rng}"/>')
    L += ["  </actuator>", "</mujoco>"]
    return "\n".join(L) + "\n"


UPPER_BODY_MODELS = {upper_body_file(h): (lambda h=h: upper_body_xml(h)) for h in UPPER_BODY_HANDS}
