"""MuJoCo hands driven in lockstep with the node, with commanded-vs-simulated tracking records.

A :class:`MujocoScene` holds one compiled MuJoCo model with one or more robot hands in it.  Each hand is
bound to its profile (:func:`bind_hand`): every profile joint must exist in the model (under the hand's
name prefix, or through a joint-name map for Menagerie models) together with a joint-transmission
actuator, or loading fails with the list of what is missing.  :meth:`MujocoScene.step` takes joint targets
(rad, profile order) for every hand, advances the physics by exactly one node tick (``substeps`` steps of
``dt_s / substeps``), and records the simulated joint angles against the commands.

Single hands are loaded inside a small scene (floor, sky, lights) that attaches the hand's MJCF from
``resource_dir("sim")`` with the prefix ``"<side>/"``, the same prefixes the two-hand scene uses; the hand's
root frame is turned from the canonical (Y-up) frame into MuJoCo's Z-up world, palm down.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import quoteattr

import numpy as np

from b2h_robot.profiles import HandProfile, load_hand_profile
from b2h_robot.resources import resource_path
from b2h_robot.sim._mj import mujoco

DEFAULT_DT_S = 1.0 / 60.0
MAX_SUBSTEP_S = 0.002  # physics step the substep count is chosen for when none is given
TWO_HANDS = "two_hands"
TWO_HAND_PROFILES = ("leap_left", "leap_right")
UPPER_BODY = "upper_body"


class SimModelError(ValueError):
    """A model does not fit its hand profile (missing joints, actuators or sites)."""


# ====================================================================== tracking records
@dataclass(frozen=True)
class JointTracking:
    """Tracking error of one hand: simulated minus commanded joint angle, per joint (rad)."""

    hand: str
    joint_names: tuple[str, ...]
    rms_rad: np.ndarray
    max_rad: np.ndarray
    n_ticks: int

    @property
    def overall_rms_rad(self) -> float:
        return float(np.sqrt(np.mean(self.rms_rad**2))) if self.n_ticks else 0.0

    @property
    def overall_max_rad(self) -> float:
        return float(np.max(self.max_rad)) if self.n_ticks else 0.0

    def to_dict(self) -> dict[str, Any]:
        deg = np.degrees
        return {
            "hand": self.hand,
            "n_ticks": self.n_ticks,
            "rms_deg": round(float(deg(self.overall_rms_rad)), 3),
            "max_deg": round(float(deg(self.overall_max_rad)), 3),
            "per_joint": {
                n: {"rms_deg": round(float(deg(r)), 3), "max_deg": round(float(deg(m)), 3)}
                for n, r, m in zip(self.joint_names, self.rms_rad, self.max_rad, strict=True)
            },
        }


@dataclass
class TrackingLog:
    """Commanded and simulated joint angles of one hand, one row per tick."""

    hand: str
    joint_names: tuple[str, ...]
    t_s: list[float] = field(default_factory=list)
    cmd: list[np.ndarray] = field(default_factory=list)
    sim: list[np.ndarray] = field(default_factory=list)

    def append(self, t_s: float, q_cmd: np.ndarray, q_sim: np.ndarray) -> None:
        self.t_s.append(float(t_s))
        self.cmd.append(np.array(q_cmd, dtype=np.float64))
        self.sim.append(np.array(q_sim, dtype=np.float64))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(t_s (T,), commanded (T, n), simulated (T, n))."""
        n = len(self.joint_names)
        if not self.t_s:
            return np.zeros(0), np.zeros((0, n)), np.zeros((0, n))
        return np.array(self.t_s), np.stack(self.cmd), np.stack(self.sim)

    def stats(self, skip_ticks: int = 0) -> JointTracking:
        _, c, s = self.arrays()
        e = (s - c)[skip_ticks:]
        n = len(self.joint_names)
        if len(e) == 0:
            return JointTracking(self.hand, self.joint_names, np.zeros(n), np.zeros(n), 0)
        return JointTracking(
            self.hand, self.joint_names, np.sqrt(np.mean(e**2, axis=0)), np.max(np.abs(e), axis=0), len(e)
        )


# ====================================================================== binding a hand to a model
@dataclass
class SimHand:
    """Where one profile's joints, actuators and sites are in a compiled model."""

    profile: HandProfile
    prefix: str
    model_joint_names: tuple[str, ...]
    joint_ids: np.ndarray
    qpos_adr: np.ndarray
    actuator_ids: np.ndarray
    site_ids: dict[str, int]
    palm_body_id: int
    range_mismatches: tuple[tuple[str, tuple[float, float], tuple[float, float]], ...]
    log: TrackingLog

    @property
    def name(self) -> str:
        return self.profile.name


@dataclass
class SimArms:
    """The upper-body robot's arm joints (:data:`b2h_robot.sim.upper_body.ARM_JOINT_NAMES`) in a compiled model."""

    joint_names: tuple[str, ...]
    qpos_adr: np.ndarray
    actuator_ids: np.ndarray
    log: TrackingLog


def bind_arms(model: Any) -> SimArms:
    """Find every arm joint and its position actuator (same name) or raise :class:`SimModelError`."""
    from b2h_robot.sim.upper_body import ARM_JOINT_NAMES

    joints = {model.joint(i).name for i in range(model.njnt)}
    acts = {model.actuator(i).name for i in range(model.nu)}
    missing = [n for n in ARM_JOINT_NAMES if n not in joints or n not in acts]
    if missing:
        raise SimModelError(f"upper body: arm joint(s) or actuator(s) missing from the model: {missing}")
    return SimArms(
        joint_names=ARM_JOINT_NAMES,
        qpos_adr=np.array([model.jnt_qposadr[model.joint(n).id] for n in ARM_JOINT_NAMES], dtype=np.int64),
        actuator_ids=np.array([model.actuator(n).id for n in ARM_JOINT_NAMES], dtype=np.int64),
        log=TrackingLog("arms", ARM_JOINT_NAMES),
    )


def bind_hand(
    model: Any,
    profile: HandProfile,
    *,
    prefix: str = "",
    joint_map: dict[str, str] | None = None,
    require_sites: bool = True,
) -> SimHand:
    """Check that ``model`` has every joint (with an actuator) of ``profile`` and return the index map.

    ``joint_map`` maps profile joint names to model joint names (identity when None); ``prefix`` is put in
    front of every model name (joints, sites and the ``palm`` body).  Raises :class:`SimModelError` listing
    every missing joint, actuator and (when ``require_sites``) site.
    """
    mj = mujoco()
    jmap = joint_map or {}
    extra = sorted(set(jmap) - set(profile.joint_names))
    if extra:
        raise SimModelError(f"{profile.name}: joint_map names joints the profile does not have: {extra}")
    names = tuple(prefix + jmap.get(j, j) for j in profile.joint_names)
    model_joints = [model.joint(i).name for i in range(model.njnt)]
    pairs = zip(profile.joint_names, names, strict=True)
    missing = [f"{j} (model name {n!r})" for j, n in pairs if n not in model_joints]
    if missing:
        raise SimModelError(
            f"{profile.name}: {len(missing)} profile joint(s) missing from the model: {missing}; "
            f"the model's joints are {model_joints}"
        )
    jids = np.array([model.joint(n).id for n in names], dtype=np.int64)
    # the actuator driving each joint: a joint transmission on it
    by_joint = {}
    for a in range(model.nu):
        if model.actuator_trntype[a] == mj.mjtTrn.mjTRN_JOINT:
            by_joint.setdefault(int(model.actuator_trnid[a, 0]), a)
    no_act = [n for n, j in zip(names, jids, strict=True) if int(j) not in by_joint]
    if no_act:
        raise SimModelError(f"{profile.name}: no actuator drives joint(s) {no_act}")
    act_ids = np.array([by_joint[int(j)] for j in jids], dtype=np.int64)

    site_names = (profile.sim.palm_site, *profile.sim.tip_sites, *profile.sim.base_sites)
    # every site of the hand (under its prefix), by its name without the prefix
    site_ids = {
        model.site(i).name[len(prefix):]: i for i in range(model.nsite) if model.site(i).name.startswith(prefix)
    }
    if require_sites:
        miss = [prefix + s for s in site_names if s not in site_ids]
        if miss:
            raise SimModelError(f"{profile.name}: site(s) missing from the model: {miss}")
    # the hand's root frame: its "palm" body, else the body that carries the palm site
    palm_body = prefix + "palm"
    if palm_body in [model.body(i).name for i in range(model.nbody)]:
        palm_id = model.body(palm_body).id
    elif profile.sim.palm_site in site_ids:
        palm_id = int(model.site_bodyid[site_ids[profile.sim.palm_site]])
    else:
        raise SimModelError(f"{profile.name}: the model has neither a body {palm_body!r} nor a palm site")

    mism = []
    for i, n in enumerate(names):
        lo, hi = (float(x) for x in model.jnt_range[jids[i]])
        plo, phi = float(profile.lower_rad[i]), float(profile.upper_rad[i])
        if abs(lo - plo) > 1e-6 or abs(hi - phi) > 1e-6:
            mism.append((n, (lo, hi), (plo, phi)))
    return SimHand(
        profile=profile,
        prefix=prefix,
        model_joint_names=names,
        joint_ids=jids,
        qpos_adr=np.array([model.jnt_qposadr[j] for j in jids], dtype=np.int64),
        actuator_ids=act_ids,
        site_ids=site_ids,
        palm_body_id=int(palm_id),
        range_mismatches=tuple(mism),
        log=TrackingLog(profile.name, profile.joint_names),
    )


# ====================================================================== scenes
_MOUNT_HEIGHT_M = 0.3


def single_hand_scene_xml(model_file: Path, prefix: str) -> str:
    """A scene (floor, sky, lights) with one hand model attached at 0.3 m, palm down, under ``prefix``."""
    from b2h_robot.sim.build import CANON_TO_WORLD, quat_wxyz, scene_assets_xml

    q = quat_wxyz(CANON_TO_WORLD)  # canonical (Y up) hand frame -> MuJoCo's Z-up world, palm down
    return "\n".join(
        [
            '<mujoco model="single_hand">',
            '  <compiler angle="radian" autolimits="true"/>',
            '  <option timestep="0.002" integrator="implicitfast"/>',
            *scene_assets_xml(),
            f'    <model name="hand" file={quoteattr(str(Path(model_file).resolve()))}/>',
            "  </asset>",
            "  <worldbody>",
            '    <light name="key" pos="0.4 -0.8 1.4" dir="-0.3 0.5 -0.8" diffuse="0.8 0.8 0.8" castshadow="false"/>',
            '    <light name="fill" pos="-0.6 -0.5 1.0" dir="0.4 0.4 -0.5" diffuse="0.3 0.3 0.3" castshadow="false"/>',
            '    <geom name="floor" type="plane" size="1 1 0.1" material="floor" contype="0" conaffinity="0"/>',
            f'    <body name="mount" pos="0 0 {_MOUNT_HEIGHT_M}" quat="{q}">',
            f'      <attach model="hand" body="palm" prefix="{prefix}"/>',
            "    </body>",
            "  </worldbody>",
            "</mujoco>",
        ]
    )


class MujocoScene:
    """One MuJoCo model with one or more bound hands, stepped one node tick at a time."""

    def __init__(
        self,
        model: Any,
        hands: list[SimHand],
        *,
        dt_s: float = DEFAULT_DT_S,
        substeps: int | None = None,
        source: str = "",
        arms: SimArms | None = None,
    ):
        mj = mujoco()
        if not (np.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a positive number of seconds, got {dt_s!r}")
        if substeps is None:
            substeps = max(1, int(np.ceil(dt_s / MAX_SUBSTEP_S - 1e-9)))
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps!r}")
        self.model = model
        self.dt_s = float(dt_s)
        self.substeps = int(substeps)
        self.model.opt.timestep = self.dt_s / self.substeps
        self.data = mj.MjData(model)
        self.source = source
        self._hands = {h.name: h for h in hands}
        self.arms = arms
        self.ticks = 0
        self.reset()

    # ------------------------------------------------------------------ construction
    @classmethod
    def for_hand(
        cls,
        hand: str | HandProfile,
        *,
        dt_s: float = DEFAULT_DT_S,
        substeps: int | None = None,
        menagerie: bool = False,
        menagerie_root: str | Path | None = None,
    ) -> MujocoScene:
        """A single hand: the project's MJCF from ``sim/`` (or its Menagerie model when ``menagerie``)."""
        mj = mujoco()
        profile = hand if isinstance(hand, HandProfile) else load_hand_profile(hand)
        prefix = f"{profile.side}/"
        if menagerie:
            from b2h_robot.sim.menagerie import menagerie_model

            path, jmap = menagerie_model(profile, menagerie_root)
            require_sites = False
        else:
            if not profile.sim.mjcf:
                raise SimModelError(
                    f"{profile.name}: no MJCF of ours in sim/ (profile sim.mjcf is empty); "
                    "load its Menagerie model instead (menagerie=True, MENAGERIE_ROOT)"
                )
            path, jmap, require_sites = resource_path("sim", profile.sim.mjcf), None, True
        model = mj.MjModel.from_xml_string(single_hand_scene_xml(path, prefix))
        bound = bind_hand(model, profile, prefix=prefix, joint_map=jmap, require_sites=require_sites)
        return cls(model, [bound], dt_s=dt_s, substeps=substeps, source=str(path))

    @classmethod
    def two_hands(cls, *, dt_s: float = DEFAULT_DT_S, substeps: int | None = None) -> MujocoScene:
        """``sim/scene_two_hands.xml``: left and right LEAP hands in front of a robot torso."""
        mj = mujoco()
        from b2h_robot.sim.build import SCENE_PREFIX

        path = resource_path("sim", "scene_two_hands.xml")
        model = mj.MjModel.from_xml_path(str(path))
        hands = [bind_hand(model, load_hand_profile(n), prefix=SCENE_PREFIX[n]) for n in TWO_HAND_PROFILES]
        return cls(model, hands, dt_s=dt_s, substeps=substeps, source=str(path))

    @classmethod
    def upper_body(cls, hand: str = "leap", *, dt_s: float = DEFAULT_DT_S, substeps: int | None = None) -> MujocoScene:
        """``sim/upper_body_<hand>.xml``: the upper-body robot, ``hand`` (leap, amazinghand, gripper, allegro,
        shadow) at the wrists."""
        mj = mujoco()
        from b2h_robot.sim.upper_body_xml import UPPER_BODY_HANDS, upper_body_file

        if hand not in UPPER_BODY_HANDS:
            raise ValueError(f"upper_body: hand={hand!r}: expected one of {sorted(UPPER_BODY_HANDS)}")
        path = resource_path("sim", upper_body_file(hand))
        model = mj.MjModel.from_xml_path(str(path))
        hands = [
            bind_hand(model, load_hand_profile(name), prefix=f"{side}/")
            for side, name in zip(("left", "right"), UPPER_BODY_HANDS[hand], strict=True)
            if name is not None
        ]
        return cls(model, hands, dt_s=dt_s, substeps=substeps, source=str(path), arms=bind_arms(model))

    @classmethod
    def from_name(cls, name: str, **kw: Any) -> MujocoScene:
        """``two_hands`` or a hand profile name."""
        return cls.two_hands(**kw) if name == TWO_HANDS else cls.for_hand(name, **kw)

    # ------------------------------------------------------------------ state
    @property
    def hands(self) -> tuple[str, ...]:
        return tuple(self._hands)

    def hand(self, name: str) -> SimHand:
        try:
            return self._hands[name]
        except KeyError:
            raise KeyError(f"no hand {name!r} in this scene; hands are {self.hands}") from None

    @property
    def time_s(self) -> float:
        return float(self.data.time)

    def reset(self, q_rad: dict[str, np.ndarray] | None = None) -> None:
        """Put every hand at ``q_rad[hand]`` (default: the profile's rest pose), at rest, and clear the logs."""
        mj = mujoco()
        mj.mj_resetData(self.model, self.data)
        for name, h in self._hands.items():
            q = h.profile.rest_rad if q_rad is None or name not in q_rad else q_rad[name]
            q = self._check_target(h, q)
            self.data.qpos[h.qpos_adr] = q
            self.data.ctrl[h.actuator_ids] = q
            h.log = TrackingLog(h.name, h.profile.joint_names)
        if self.arms is not None:
            self.arms.log = TrackingLog("arms", self.arms.joint_names)
        self._satisfy_joint_couplings()
        self.ticks = 0
        mj.mj_forward(self.model, self.data)

    def _satisfy_joint_couplings(self) -> None:
        """Start coupled joints (joint equality constraints, e.g. a distal phalanx) where the coupling puts them."""
        mj = mujoco()
        m = self.model
        for e in range(m.neq):
            if m.eq_type[e] != mj.mjtEq.mjEQ_JOINT or not m.eq_active0[e]:
                continue
            j1, j2 = int(m.eq_obj1id[e]), int(m.eq_obj2id[e])
            c = m.eq_data[e, :5]
            if j2 < 0:
                continue
            # MuJoCo's joint coupling: y - y0 = poly(x - x0), with x0, y0 the joints' reference values (qpos0)
            a1, a2 = m.jnt_qposadr[j1], m.jnt_qposadr[j2]
            x = self.data.qpos[a2] - m.qpos0[a2]
            self.data.qpos[a1] = m.qpos0[a1] + c[0] + c[1] * x + c[2] * x**2 + c[3] * x**3 + c[4] * x**4

    @staticmethod
    def _check_target(h: SimHand, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (h.profile.n_joints,):
            raise ValueError(f"{h.name}: joint targets: expected shape ({h.profile.n_joints},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{h.name}: joint targets must be finite, got {q.tolist()}")
        return q

    def joint_positions(self, hand: str) -> np.ndarray:
        """Simulated joint angles (rad) of ``hand`` in profile order."""
        return self.data.qpos[self.hand(hand).qpos_adr].copy()

    def site_position(self, hand: str, site: str) -> np.ndarray:
        """World position (m) of one of the hand's sites (``palm``, ``index_tip``, ...)."""
        h = self.hand(hand)
        if site not in h.site_ids:
            raise KeyError(f"{hand}: no site {site!r} in this model; sites: {sorted(h.site_ids)}")
        return self.data.site_xpos[h.site_ids[site]].copy()

    def site_in_hand_frame(self, hand: str, site: str) -> np.ndarray:
        """Position of a site in the hand's root (canonical, palm) frame: x -> along the fingers (sign by side)."""
        h = self.hand(hand)
        b = h.palm_body_id
        R = self.data.xmat[b].reshape(3, 3)
        return R.T @ (self.site_position(hand, site) - self.data.xpos[b])

    # ------------------------------------------------------------------ stepping
    def set_arm_pose(self, q_rad: np.ndarray) -> None:
        """Put the arms at ``q_rad`` (ARM_JOINT_NAMES order) at rest, commands too (a start pose, no motion)."""
        mj = mujoco()
        a = self._arms_or_raise()
        q = self._check_arm_target(q_rad)
        self.data.qpos[a.qpos_adr] = q
        self.data.qvel[:] = 0.0
        self.data.ctrl[a.actuator_ids] = q
        mj.mj_forward(self.model, self.data)

    def _arms_or_raise(self) -> SimArms:
        if self.arms is None:
            raise ValueError("this scene has no arms (only the upper_body scene has)")
        return self.arms

    def _check_arm_target(self, q: np.ndarray) -> np.ndarray:
        a = self._arms_or_raise()
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (len(a.joint_names),) or not np.all(np.isfinite(q)):
            raise ValueError(f"arm targets: expected {len(a.joint_names)} finite angles (rad), got shape {q.shape}")
        return q

    def step(
        self, targets: dict[str, np.ndarray], t_s: float | None = None, *, arms_rad: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Advance one node tick with the given joint targets (rad, profile order) and record tracking.

        Hands without a target keep their last one; ``arms_rad`` are the upper body's arm joint targets
        (ARM_JOINT_NAMES order; None keeps the last).  Returns the simulated joint angles per hand.
        """
        mj = mujoco()
        unknown = sorted(set(targets) - set(self._hands))
        if unknown:
            raise KeyError(f"targets for hand(s) {unknown} not in this scene; hands are {self.hands}")
        for name, q in targets.items():
            h = self._hands[name]
            self.data.ctrl[h.actuator_ids] = self._check_target(h, q)
        if arms_rad is not None:
            self.data.ctrl[self._arms_or_raise().actuator_ids] = self._check_arm_target(arms_rad)
        mj.mj_step(self.model, self.data, self.substeps)  # nstep: the substeps in one call, same physics
        self.ticks += 1
        t = self.time_s if t_s is None else float(t_s)
        out = {}
        for name, h in self._hands.items():
            q_sim = self.data.qpos[h.qpos_adr].copy()
            h.log.append(t, self.data.ctrl[h.actuator_ids], q_sim)
            out[name] = q_sim
        if self.arms is not None:
            self.arms.log.append(t, self.data.ctrl[self.arms.actuator_ids], self.data.qpos[self.arms.qpos_adr])
        return out

    def tracking(self, hand: str, skip_ticks: int = 0) -> JointTracking:
        return self.hand(hand).log.stats(skip_ticks)

    def metrics(self) -> dict[str, Any]:
        return {
            "source": self.source,
            "ticks": self.ticks,
            "dt_s": self.dt_s,
            "substeps": self.substeps,
            "sim_time_s": round(self.time_s, 6),
            "tracking": {n: self.tracking(n).to_dict() for n in self.hands},
            **({"arm_tracking": self.arms.log.stats().to_dict()} if self.arms is not None else {}),
            "range_mismatches": {
                n: [{"joint": j, "model_rad": list(m), "profile_rad": list(p)} for j, m, p in h.range_mismatches]
                for n, h in self._hands.items()
                if h.range_mismatches
            },
        }

