"""Hand profiles: one TOML file per robot hand in ``hw/``, loaded and validated into :class:`HandProfile`.

A profile is the authority on a hand: its joint names and order, joint limits (rad), velocity caps
(rad/s), rest pose, the actuator map (servo ID, model, ticks per turn, zero offset, direction, current
limit, register settings, and the coupling from joints to actuators), the bus defaults, the safety
margin and the retargeting settings.  ``docs/hands.md`` describes the schema field by field.

Couplings are linear: each actuator's angle relative to its zero is ``sum_j coupling[j] * q_j +
offset_rad`` (radians).  A direct-drive joint has ``coupling = {joint = 1.0}``; the AmazingHand's
differential finger pair has ``{index_flex = 1.0, index_abd = 1.0}`` and ``{index_flex = -1.0,
index_abd = 1.0}``.  Ticks are ``zero_ticks + direction * angle * ticks_per_turn / (2 pi)``.

Every error names the file, the field and the offending value.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from b2h_robot.bus.family import FAMILIES, MAX_SERVO_ID, SERVO_PROTOCOLS, ServoFamily
from b2h_robot.bus.tables import encode_value
from b2h_robot.common.validate import ConfigError, Fields, read_toml
from b2h_robot.resources import resource_dir
from b2h_robot.skeleton.joints import FINGERS

#: ``bus.protocol`` values: a servo family (:mod:`b2h_robot.bus.family`) or "none" (simulation only)
PROTOCOLS = (*SERVO_PROTOCOLS, "none")
RETARGET_METHODS = ("joint_space", "keypoint")
ANGLE_KINDS = ("flex", "spread", "twist")
#: Profile names shipped in ``hw/`` (the contract's list).
SHIPPED_PROFILES = (
    "leap_right",
    "leap_left",
    "amazinghand_right",
    "amazinghand_left",
    "gripper_sts3215",
    "shadow_right",
    "shadow_left",
    "allegro_right",
    "allegro_left",
)


class HandProfileError(ConfigError):
    """A hand profile file is missing, malformed or inconsistent; the message names file, field, value."""


@dataclass(frozen=True)
class BusConfig:
    """Default bus settings (the sink's URI may override port and baud)."""

    protocol: str  # "dynamixel" | "feetech-sts" | "feetech-scs" | "none" (simulation only)
    baud: int
    port: str | None = None
    protocol_version: float | None = None  # Dynamixel protocol (2.0); None for Feetech


@dataclass(frozen=True)
class Actuator:
    """One servo: where it is, how its ticks relate to the joints, and what to write at bring-up."""

    id: int
    model: str
    ticks_per_turn: int
    zero_ticks: int
    direction: int  # +1 or -1
    current_limit_ma: float | None
    registers: dict[str, int]  # register settings by control-table name, raw units
    coupling: dict[str, float]  # joint name -> coefficient (rad of actuator per rad of joint)
    offset_rad: float = 0.0  # actuator angle (rad, before direction) when all coupled joints are 0
    min_ticks: int = 0
    max_ticks: int = 0  # inclusive; set from ticks_per_turn - 1 when absent
    model_number: int | None = None
    firmware_version: int | None = None  # the firmware the servo must report (None: any)


@dataclass(frozen=True)
class SimInfo:
    """How the hand appears in MuJoCo: the project's MJCF in ``sim/`` and/or a Menagerie model."""

    mjcf: str | None  # file name in sim/ (None for Menagerie-only hands)
    menagerie: str | None  # path relative to a local mujoco_menagerie checkout
    fingers: tuple[str, ...]  # fingers with sites, anatomical order (thumb, index, ...)
    palm_site: str = "palm"
    #: where keypoint retargeting's palm->tip vectors start: the counterpart of the human wrist keypoint
    origin_site: str = "palm"

    @property
    def tip_sites(self) -> tuple[str, ...]:
        return tuple(f"{f}_tip" for f in self.fingers)

    @property
    def base_sites(self) -> tuple[str, ...]:
        return tuple(f"{f}_base" for f in self.fingers)


@dataclass(frozen=True)
class JointMap:
    """One robot joint of the joint-space retargeting: ``q = offset + gain * sum(w * human_angle)``."""

    joint: str
    sources: tuple[tuple[int, int, int], ...]  # (finger index in FINGERS, joint 0..2, kind index in ANGLE_KINDS)
    weights: tuple[float, ...]
    gain: float
    offset_rad: float


@dataclass(frozen=True)
class KeypointSettings:
    """Keypoint-optimisation settings (see ``b2h_robot.retarget.keypoint``)."""

    scale: float = 1.0  # robot size / human size: human vectors are multiplied by it
    normalize_lengths: bool = True  # also scale each vector by (robot straight length / human flat length)
    rest_calibration: bool = False  # rotate each non-thumb human vector so the flat hand maps to the straight robot
    tip_weight: float = 1.0  # palm -> tip vectors
    base_tip_weight: float = 1.0  # finger base -> tip vectors
    thumb_weight: float = 1.0  # extra weight on the thumb's terms
    smooth_weight: float = 0.002  # temporal regulariser toward the last solution (m^2 per rad^2)
    prior_weight: float = 0.0  # pull toward the joint-space map's answer (m^2 per rad^2): anatomy for redundant DoFs
    abduction_prior_weight: float = 0.0  # extra prior on the non-thumb "<finger>_abd" joints (curled fingers)
    damping: float = 1e-3  # Levenberg-Marquardt damping
    iterations: int = 4  # Gauss-Newton iterations per frame


@dataclass(frozen=True)
class RetargetSettings:
    method: str
    joint_map: tuple[JointMap, ...]
    keypoint: KeypointSettings


@dataclass(frozen=True)
class HandProfile:
    """A validated hand profile. Arrays are read-only, in joint order."""

    name: str
    side: str  # "left" | "right"
    description: str
    sim_only: bool
    joint_names: tuple[str, ...]
    lower_rad: np.ndarray
    upper_rad: np.ndarray
    rest_rad: np.ndarray
    velocity_cap_rad_s: np.ndarray
    bus: BusConfig
    actuators: tuple[Actuator, ...]
    sim: SimInfo
    retarget: RetargetSettings
    limit_margin_rad: float
    source_path: Path
    sources: tuple[str, ...] = ()
    #: how far (rad) a servo may read outside its joint's limits when the bus engages it and still be eased
    #: into range without asking; further out, the bus refuses unless told to ramp (docs/bringup.md)
    open_tolerance_rad: float = 0.05
    _coupling: np.ndarray = field(default=None, repr=False)  # (n_act, n_joint)
    _offsets: np.ndarray = field(default=None, repr=False)  # (n_act,)

    # ------------------------------------------------------------------ basic facts
    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def side_index(self) -> int:
        """0 = left, 1 = right (the canonical hand index)."""
        return 0 if self.side == "left" else 1

    @property
    def safe_lower_rad(self) -> np.ndarray:
        """The lower limits the safety stage clamps to (limit plus margin)."""
        return self.lower_rad + self.limit_margin_rad

    @property
    def safe_upper_rad(self) -> np.ndarray:
        return self.upper_rad - self.limit_margin_rad

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise ValueError(f"{self.name}: unknown joint {name!r}; joints are {self.joint_names}") from None

    def actuator_ids(self) -> tuple[int, ...]:
        return tuple(a.id for a in self.actuators)

    # ------------------------------------------------------------------ calibration
    def _check_q(self, q_rad: np.ndarray) -> np.ndarray:
        q = np.asarray(q_rad, dtype=np.float64)
        if q.shape != (self.n_joints,):
            raise ValueError(f"{self.name}: q_rad: expected shape ({self.n_joints},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise ValueError(f"{self.name}: q_rad: non-finite value in {q.tolist()}")
        return q

    def actuator_angles_rad(self, q_rad: np.ndarray) -> np.ndarray:
        """Each actuator's angle (rad) relative to its zero, couplings applied, before direction."""
        if not self.actuators:
            raise ValueError(f"{self.name}: simulation-only profile has no actuators")
        return self._coupling @ self._check_q(q_rad) + self._offsets

    def actuator_ticks(self, q_rad: np.ndarray) -> np.ndarray:
        """Goal position (ticks) of every actuator, in actuator order, for joint angles ``q_rad``.

        Values are rounded and clipped to each actuator's [min_ticks, max_ticks].
        """
        ang = self.actuator_angles_rad(q_rad)
        tpt = np.array([a.ticks_per_turn for a in self.actuators], dtype=np.float64)
        zero = np.array([a.zero_ticks for a in self.actuators], dtype=np.float64)
        sign = np.array([a.direction for a in self.actuators], dtype=np.float64)
        ticks = np.rint(zero + sign * ang * tpt / (2.0 * np.pi))
        lo = np.array([a.min_ticks for a in self.actuators])
        hi = np.array([a.max_ticks for a in self.actuators])
        return np.clip(ticks, lo, hi).astype(np.int64)

    def joints_from_ticks(self, ticks: np.ndarray) -> np.ndarray:
        """Joint angles (rad) from present positions (ticks, actuator order); inverse of actuator_ticks."""
        if not self.actuators:
            raise ValueError(f"{self.name}: simulation-only profile has no actuators")
        t = np.asarray(ticks, dtype=np.float64)
        if t.shape != (len(self.actuators),):
            raise ValueError(f"{self.name}: ticks: expected shape ({len(self.actuators)},), got {t.shape}")
        tpt = np.array([a.ticks_per_turn for a in self.actuators], dtype=np.float64)
        zero = np.array([a.zero_ticks for a in self.actuators], dtype=np.float64)
        sign = np.array([a.direction for a in self.actuators], dtype=np.float64)
        ang = sign * (t - zero) * 2.0 * np.pi / tpt
        q, *_ = np.linalg.lstsq(self._coupling, ang - self._offsets, rcond=None)
        return q

    def clamp(self, q_rad: np.ndarray) -> np.ndarray:
        """Clip to the safety stage's limits (profile limits minus the margin)."""
        return np.clip(np.asarray(q_rad, dtype=np.float64), self.safe_lower_rad, self.safe_upper_rad)


# ====================================================================== loading


def _resolve(name_or_path: str | Path) -> Path:
    p = Path(name_or_path)
    hw = resource_dir("hw")
    if p.suffix == ".toml" or p.is_file() or len(p.parts) > 1:
        if not p.is_file() and len(p.parts) == 1 and (hw / p.name).is_file():
            return hw / p.name  # "leap_right.toml": the shipped file
        if not p.is_file():
            raise HandProfileError(f"{p}: hand profile file not found")
        return p
    cand = hw / f"{name_or_path}.toml"
    if not cand.is_file():
        avail = sorted(x.stem for x in hw.glob("*.toml"))
        raise HandProfileError(f"unknown hand profile {str(name_or_path)!r}; available in {hw}: {avail}")
    return cand


def list_hand_profiles() -> tuple[str, ...]:
    """Names of the profiles in ``hw/``."""
    return tuple(sorted(x.stem for x in resource_dir("hw").glob("*.toml")))


def load_hand_profile(name_or_path: str | Path) -> HandProfile:
    """Load and validate a hand profile by name (``"leap_right"``, found in ``hw/``) or by file path."""
    path = _resolve(name_or_path)
    return _parse(read_toml(path, HandProfileError), path)


def _parse(raw: dict, path: Path) -> HandProfile:
    c = Fields(path, HandProfileError)
    c.unknown(raw, {"hand", "bus", "joints", "actuator_defaults", "actuators", "sim", "retarget", "safety"}, "")
    hand = c.get(raw, "hand", "", dict)
    c.unknown(hand, {"name", "side", "description", "sim_only", "sources"}, "hand")
    name = c.get(hand, "name", "hand", str)
    if path.stem != name:
        raise c.fail("hand.name", f"must equal the file name {path.stem!r}", name)
    side = c.get(hand, "side", "hand", str)
    if side not in ("left", "right"):
        raise c.fail("hand.side", "expected 'left' or 'right'", side)
    description = c.get(hand, "description", "hand", str, "")
    sim_only = c.get(hand, "sim_only", "hand", bool, False)
    srcs = c.get(hand, "sources", "hand", list, [])
    if not all(isinstance(s, str) for s in srcs):
        raise c.fail("hand.sources", "expected a list of strings", srcs)

    # ---- joints
    joints = c.get(raw, "joints", "", list)
    if not joints:
        raise c.fail("joints", "at least one joint is required", joints)
    names: list[str] = []
    lo, hi, rest, vcap = [], [], [], []
    for i, j in enumerate(joints):
        pre = f"joints[{i}]"
        if not isinstance(j, dict):
            raise c.fail(pre, "expected a table", j)
        c.unknown(j, {"name", "lower_rad", "upper_rad", "rest_rad", "velocity_cap_rad_s", "note"}, pre)
        n = c.get(j, "name", pre, str)
        if n in names:
            raise c.fail(f"{pre}.name", "duplicate joint name", n)
        names.append(n)
        pre = f"joints[{i}] ({n})"
        lo.append(c.get(j, "lower_rad", pre, float))
        hi.append(c.get(j, "upper_rad", pre, float))
        if not lo[-1] < hi[-1]:
            raise c.fail(f"{pre}.upper_rad", f"must be greater than lower_rad={lo[-1]}", hi[-1])
        rest.append(c.get(j, "rest_rad", pre, float, 0.0))
        v = c.get(j, "velocity_cap_rad_s", pre, float)
        if not v > 0.0:
            raise c.fail(f"{pre}.velocity_cap_rad_s", "must be positive", v)
        vcap.append(v)
    lower, upper, rest_a, vcap_a = (np.array(x, dtype=np.float64) for x in (lo, hi, rest, vcap))

    # ---- safety
    safety = c.get(raw, "safety", "", dict, {})
    c.unknown(safety, {"limit_margin_rad", "open_tolerance_rad"}, "safety")
    margin = c.get(safety, "limit_margin_rad", "safety", float, 0.01)
    if margin < 0.0:
        raise c.fail("safety.limit_margin_rad", "must be >= 0", margin)
    open_tol = c.get(safety, "open_tolerance_rad", "safety", float, 0.05)
    if not 0.0 <= open_tol <= 0.5:
        raise c.fail("safety.open_tolerance_rad", "must be in [0, 0.5] rad", open_tol)
    for k, n in enumerate(names):
        if upper[k] - lower[k] <= 2.0 * margin:
            raise c.fail(f"joints[{k}] ({n})", f"range [{lower[k]}, {upper[k]}] is narrower than twice the margin",
                         margin)
        if not (lower[k] + margin <= rest_a[k] <= upper[k] - margin):
            raise c.fail(
                f"joints[{k}] ({n}).rest_rad",
                f"must lie within the limits minus the margin [{lower[k] + margin:.4f}, {upper[k] - margin:.4f}]",
                rest_a[k],
            )

    # ---- bus
    bus_t = c.get(raw, "bus", "", dict)
    c.unknown(bus_t, {"protocol", "baud", "port", "protocol_version"}, "bus")
    protocol = c.get(bus_t, "protocol", "bus", str)
    if protocol not in PROTOCOLS:
        raise c.fail("bus.protocol", f"expected one of {PROTOCOLS}", protocol)
    baud = c.get(bus_t, "baud", "bus", int, 0)
    if protocol != "none" and baud <= 0:
        raise c.fail("bus.baud", "must be a positive integer", baud)
    port = c.get(bus_t, "port", "bus", str, None)
    pver = c.get(bus_t, "protocol_version", "bus", float, None)
    fam = FAMILIES.get(protocol)
    if fam is not None and fam.protocol_version is not None and pver != fam.protocol_version:
        raise c.fail("bus.protocol_version", f"only {protocol} protocol {fam.protocol_version} is supported", pver)
    bus = BusConfig(protocol=protocol, baud=baud, port=port, protocol_version=pver)
    if sim_only != (protocol == "none"):
        raise c.fail("bus.protocol", "must be 'none' exactly when hand.sim_only is true", protocol)

    # ---- actuators
    defaults = c.get(raw, "actuator_defaults", "", dict, {})
    acts_raw = c.get(raw, "actuators", "", list, [])
    if sim_only and acts_raw:
        raise c.fail("actuators", "a simulation-only profile has no actuators", len(acts_raw))
    if not sim_only and not acts_raw:
        raise c.fail("actuators", "a hardware profile needs at least one actuator", acts_raw)
    actuators: list[Actuator] = []
    own_regs: list[set[str]] = []  # the register names each actuator sets itself (the rest: actuator_defaults)
    act_fields = {
        "id", "model", "model_number", "ticks_per_turn", "zero_ticks", "direction", "current_limit_ma",
        "registers", "coupling", "joint", "offset_rad", "min_ticks", "max_ticks", "firmware_version", "note",
    }  # fmt: skip
    c.unknown(defaults, act_fields - {"id", "joint", "coupling", "note"}, "actuator_defaults")
    for i, a0 in enumerate(acts_raw):
        pre = f"actuators[{i}]"
        if not isinstance(a0, dict):
            raise c.fail(pre, "expected a table", a0)
        c.unknown(a0, act_fields, pre)
        a = dict(defaults)
        regs = dict(defaults.get("registers", {}))
        regs.update(a0.get("registers", {}))
        own_regs.append(set(a0.get("registers", {})))
        a.update(a0)
        a["registers"] = regs
        aid = c.get(a, "id", pre, int)
        if not 0 <= aid <= MAX_SERVO_ID:
            raise c.fail(f"{pre}.id", f"servo ID must be in 0..{MAX_SERVO_ID}", aid)
        if aid in [x.id for x in actuators]:
            raise c.fail(f"{pre}.id", "duplicate servo ID on one bus", aid)
        pre = f"actuators[{i}] (id {aid})"
        model = c.get(a, "model", pre, str)
        tpt = c.get(a, "ticks_per_turn", pre, int)
        if tpt <= 0:
            raise c.fail(f"{pre}.ticks_per_turn", "must be positive", tpt)
        zero = c.get(a, "zero_ticks", pre, int)
        mn = c.get(a, "min_ticks", pre, int, 0)
        mx = c.get(a, "max_ticks", pre, int, tpt - 1)
        if not (0 <= mn <= zero <= mx):
            raise c.fail(f"{pre}.zero_ticks", f"must satisfy 0 <= min_ticks={mn} <= zero_ticks <= max_ticks={mx}", zero)
        direction = c.get(a, "direction", pre, int)
        if direction not in (1, -1):
            raise c.fail(f"{pre}.direction", "expected +1 or -1", direction)
        cur = c.get(a, "current_limit_ma", pre, (int, float), None)
        if cur is not None and not cur > 0:
            raise c.fail(f"{pre}.current_limit_ma", "must be positive (or absent)", cur)
        for rk, rv in regs.items():
            if not isinstance(rv, int) or isinstance(rv, bool):
                raise c.fail(f"{pre}.registers.{rk}", "register values are integers (raw units)", rv)
        if ("joint" in a0) == ("coupling" in a0):
            raise c.fail(pre, "give exactly one of 'joint' (direct drive) or 'coupling' (table joint -> coefficient)")
        if "joint" in a0:
            coupling = {c.get(a, "joint", pre, str): 1.0}
        else:
            coupling = {}
            for jn, cv in c.get(a, "coupling", pre, dict).items():
                if isinstance(cv, bool) or not isinstance(cv, (int, float)) or not math.isfinite(cv):
                    raise c.fail(f"{pre}.coupling.{jn}", "expected a finite number", cv)
                coupling[jn] = float(cv)
        for jn in coupling:
            if jn not in names:
                raise c.fail(f"{pre}.coupling", f"unknown joint {jn!r}; joints are {names}", jn)
        off = c.get(a, "offset_rad", pre, float, 0.0)
        mnum = c.get(a, "model_number", pre, int, None)
        fw = c.get(a, "firmware_version", pre, int, None)
        if fw is not None and not 0 <= fw <= 255:
            raise c.fail(f"{pre}.firmware_version", "must be in 0..255", fw)
        if protocol in FAMILIES:  # the servo family knows its models' ticks per turn and model numbers
            wrong = FAMILIES[protocol].check_actuator(model, tpt, mnum)
            if wrong is not None:
                fld, what = wrong
                raise c.fail(f"{pre}.{fld}", what, {"model": model, "ticks_per_turn": tpt, "model_number": mnum}[fld])
        actuators.append(Actuator(aid, model, tpt, zero, direction, None if cur is None else float(cur),
                                  regs, coupling, off, mn, mx, mnum, fw))  # fmt: skip
    n_act = len(actuators)
    C = np.zeros((n_act, len(names)))
    for r, a in enumerate(actuators):
        for jn, cv in a.coupling.items():
            C[r, names.index(jn)] = cv
    offsets = np.array([a.offset_rad for a in actuators], dtype=np.float64)
    if n_act:
        if np.linalg.matrix_rank(C) < len(names):
            raise c.fail("actuators", "the couplings do not determine every joint (coupling matrix is rank-deficient)")
        # every point of the joint box must map to ticks inside [min_ticks, max_ticks]
        corners_lo = np.where(C > 0, C * lower, C * upper).sum(1) + offsets
        corners_hi = np.where(C > 0, C * upper, C * lower).sum(1) + offsets
        for r, a in enumerate(actuators):
            k = a.ticks_per_turn / (2 * np.pi)
            t1, t2 = a.zero_ticks + a.direction * corners_lo[r] * k, a.zero_ticks + a.direction * corners_hi[r] * k
            if min(t1, t2) < a.min_ticks - 0.5 or max(t1, t2) > a.max_ticks + 0.5:
                raise c.fail(
                    f"actuators[{r}] (id {a.id})",
                    f"joint limits reach ticks {min(t1, t2):.0f}..{max(t1, t2):.0f}, outside "
                    f"[{a.min_ticks}, {a.max_ticks}]",
                )
            if protocol in FAMILIES:
                goal_lo = max(a.min_ticks, int(np.rint(min(t1, t2))))
                goal_hi = min(a.max_ticks, int(np.rint(max(t1, t2))))
                _check_registers(c, f"actuators[{r}] (id {a.id})", a, FAMILIES[protocol], goal_lo, goal_hi,
                                 own_regs[r])  # fmt: skip

    # ---- sim
    sim_t = c.get(raw, "sim", "", dict)
    c.unknown(sim_t, {"mjcf", "menagerie", "fingers", "palm_site", "origin_site"}, "sim")
    mjcf = c.get(sim_t, "mjcf", "sim", str, None)
    menag = c.get(sim_t, "menagerie", "sim", str, None)
    if mjcf is None and menag is None:
        raise c.fail("sim", "give 'mjcf' (a file in sim/) and/or 'menagerie' (a path in a Menagerie checkout)")
    if mjcf is not None and ("/" in mjcf or not mjcf.endswith(".xml")):
        raise c.fail("sim.mjcf", "expected a bare file name in sim/ ending in .xml", mjcf)
    fingers = c.get(sim_t, "fingers", "sim", list, [])
    for f in fingers:
        if f not in FINGERS:
            raise c.fail("sim.fingers", f"unknown finger; expected names from {FINGERS}", f)
    palm_site = c.get(sim_t, "palm_site", "sim", str, "palm")
    origin_site = c.get(sim_t, "origin_site", "sim", str, palm_site)
    sim = SimInfo(mjcf=mjcf, menagerie=menag, fingers=tuple(fingers), palm_site=palm_site, origin_site=origin_site)

    # ---- retarget
    rt = c.get(raw, "retarget", "", dict)
    c.unknown(rt, {"method", "joint_map", "keypoint"}, "retarget")
    method = c.get(rt, "method", "retarget", str)
    if method not in RETARGET_METHODS:
        raise c.fail("retarget.method", f"expected one of {RETARGET_METHODS}", method)
    jmaps: list[JointMap] = []
    for i, m in enumerate(c.get(rt, "joint_map", "retarget", list, [])):
        pre = f"retarget.joint_map[{i}]"
        if not isinstance(m, dict):
            raise c.fail(pre, "expected a table", m)
        c.unknown(m, {"joint", "sources", "weights", "gain", "offset_rad"}, pre)
        jn = c.get(m, "joint", pre, str)
        if jn not in names:
            raise c.fail(f"{pre}.joint", f"unknown joint; joints are {names}", jn)
        if jn in [x.joint for x in jmaps]:
            raise c.fail(f"{pre}.joint", "joint mapped twice", jn)
        src = c.get(m, "sources", pre, list)
        parsed = []
        for s in src:
            parsed.extend(_parse_source(c, f"{pre}.sources", s))
        if not parsed:
            raise c.fail(f"{pre}.sources", "at least one source angle is required", src)
        w = c.get(m, "weights", pre, list, None)
        if w is None:
            weights = tuple([1.0 / len(parsed)] * len(parsed))
        else:
            if len(w) != len(parsed) or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in w):
                raise c.fail(f"{pre}.weights", f"expected {len(parsed)} numbers (one per expanded source)", w)
            weights = tuple(float(x) for x in w)
        jmaps.append(JointMap(jn, tuple(parsed), weights, c.get(m, "gain", pre, float, 1.0),
                              c.get(m, "offset_rad", pre, float, 0.0)))  # fmt: skip
    if method == "joint_space":
        missing = [n for n in names if n not in [x.joint for x in jmaps]]
        if missing:
            raise c.fail("retarget.joint_map", "joint_space retargeting needs a map for every joint; missing", missing)
    kp_t = c.get(rt, "keypoint", "retarget", dict, {})
    kp_fields = {f for f in KeypointSettings.__dataclass_fields__}
    c.unknown(kp_t, kp_fields, "retarget.keypoint")
    kp_kwargs: dict[str, Any] = {}
    for f in kp_fields:
        if f in kp_t:
            typ = int if f == "iterations" else bool if f in ("normalize_lengths", "rest_calibration") else float
            v = c.get(kp_t, f, "retarget.keypoint", typ)
            if (typ is int and v < 1) or (typ is float and v < 0) or (f == "scale" and v <= 0):  # bool: any
                raise c.fail(f"retarget.keypoint.{f}", "out of range", v)
            kp_kwargs[f] = v
    if method == "keypoint":
        if mjcf is None:
            raise c.fail("sim.mjcf", "keypoint retargeting needs the hand's MJCF in sim/", mjcf)
        if not fingers:
            raise c.fail("sim.fingers", "keypoint retargeting needs fingers with sites", fingers)
    retarget = RetargetSettings(method, tuple(jmaps), KeypointSettings(**kp_kwargs))

    arrs = [lower, upper, rest_a, vcap_a, C, offsets]
    for arr in arrs:
        arr.setflags(write=False)
    return HandProfile(
        name=name, side=side, description=description, sim_only=sim_only, joint_names=tuple(names),
        lower_rad=lower, upper_rad=upper, rest_rad=rest_a, velocity_cap_rad_s=vcap_a, bus=bus,
        actuators=tuple(actuators), sim=sim, retarget=retarget, limit_margin_rad=margin, source_path=path,
        sources=tuple(srcs), _coupling=C, _offsets=offsets, open_tolerance_rad=open_tol,
    )  # fmt: skip


#: ``operating_mode`` values under which the node's goal positions are obeyed, by control table (the manuals):
#: Dynamixel X 3 = position, 4 = extended position, 5 = current-based position (the LEAP Hand's); Feetech STS
#: 0 = position servo (1 speed, 2 PWM and 3 step mode ignore goal positions).  The SCS series has no such register.
POSITION_MODES: dict[str, dict[int, str]] = {
    "dynamixel_x": {3: "position", 4: "extended position", 5: "current-based position"},
    "feetech_sts": {0: "position servo"},
}
#: registers the bus itself owns: a profile setting them would change the servo's ID or baud under the bus, or
#: fight the torque / goal / EEPROM-lock sequence of bring-up
BUS_OWNED_REGISTERS = ("id", "baud_rate", "protocol_type", "torque_enable", "goal_position", "lock")
#: limit registers that leave the servo unable to move (or to hold) at 0: they must be positive
POSITIVE_REGISTERS = ("velocity_limit", "current_limit", "pwm_limit", "max_torque_limit", "torque_limit")


def _check_registers(c: Fields, pre: str, a: Actuator, fam: ServoFamily, goal_lo: int, goal_hi: int,
                     own: set[str]) -> None:  # fmt: skip
    """An actuator's ``registers`` against its model's control table and the node's needs (docs/hands.md).

    ``goal_lo..goal_hi``: the goal ticks the joint limits reach; ``own``: the names the actuator sets itself
    (the others come from ``[actuator_defaults]``, and the message says so).
    """
    table = fam.model(a.model).table

    def where(rk: str) -> str:
        return f"{pre}.registers.{rk}" if rk in own else f"actuator_defaults.registers.{rk} (for {pre})"

    names: dict[str, str] = {}  # canonical name -> the profile's spelling
    for rk, rv in a.registers.items():
        fld = where(rk)
        if rk not in table:
            known = sorted(r.name for r in table.registers if r.writable and r.name not in BUS_OWNED_REGISTERS)
            raise c.fail(fld, f"no register of that name in the {a.model}'s control table ({table.family}); "
                              f"writable registers: {known}", rk)  # fmt: skip
        reg = table[rk]
        if reg.name in names:
            raise c.fail(fld, f"register {reg.name} is set twice (also as {names[reg.name]!r})", rv)
        names[reg.name] = rk
        if not reg.writable:
            raise c.fail(fld, f"register {reg.name} is read-only", rv)
        if reg.name in BUS_OWNED_REGISTERS:
            raise c.fail(fld, f"register {reg.name} is set by the bus itself, not by a profile", rv)
        if reg.lo is not None and reg.hi is not None and not reg.lo <= rv <= reg.hi:
            raise c.fail(fld, f"out of the register's range {reg.lo}..{reg.hi}", rv)
        try:
            encode_value(reg, rv)  # sign-magnitude: refuses a magnitude past the sign bit
            bits = 8 * reg.size
            if not (-(1 << (bits - 1)) <= rv < (1 << (bits - 1)) if reg.encoding == "s" else rv < (1 << bits)):
                raise ValueError
        except ValueError:
            raise c.fail(fld, f"does not fit the {reg.size}-byte register ({reg.encoding} encoding)", rv) from None
        if reg.name in POSITIVE_REGISTERS and rv <= 0:
            raise c.fail(fld, "must be positive (0 leaves the servo unable to move)", rv)
        if reg.name == "operating_mode":
            modes = POSITION_MODES.get(table.family, {})
            if rv not in modes:
                allowed = ", ".join(f"{k} ({v})" for k, v in modes.items())
                raise c.fail(fld, f"the node drives goal positions: expected a position-control mode, {allowed}", rv)

    def value(name: str) -> tuple[str, int]:
        spelled = names.get(name)
        return (spelled, a.registers[spelled]) if spelled is not None else (name, table[name].default)

    if "min_position_limit" in table and ("min_position_limit" in names or "max_position_limit" in names):
        (lo_k, lo_v), (hi_k, hi_v) = value("min_position_limit"), value("max_position_limit")
        if lo_v > goal_lo:
            raise c.fail(where(lo_k), f"the hardware limit must let the joints reach tick {goal_lo} "
                                                    f"(joint limits reach {goal_lo}..{goal_hi})", lo_v)  # fmt: skip
        if hi_v < goal_hi:
            raise c.fail(where(hi_k), f"the hardware limit must let the joints reach tick {goal_hi} "
                                                    f"(joint limits reach {goal_lo}..{goal_hi})", hi_v)  # fmt: skip
    creg = fam.goal_current_register
    if creg is not None and a.current_limit_ma is not None:  # written to the goal current register at bring-up
        raw, hi = fam.goal_current_raw(a.current_limit_ma), table[creg].hi
        lim_k, lim_v = value("current_limit") if "current_limit" in table else (None, None)
        per = fam.current_ma_per_unit
        if hi is not None and raw > hi:
            what = f"the {a.model}'s {creg} register takes at most {hi} ({hi * per:g} mA)"
            raise c.fail(f"{pre}.current_limit_ma", what, a.current_limit_ma)
        if lim_v is not None and raw > lim_v:
            what = f"above the servo's current_limit register ({lim_k} = {lim_v}, {lim_v * per:g} mA)"
            raise c.fail(f"{pre}.current_limit_ma", what, a.current_limit_ma)


def _parse_source(c: Fields, fld: str, s: Any) -> list[tuple[int, int, int]]:
    """``"index.flex1"`` -> one source; ``"index.flex"`` -> the finger's three joints."""
    if not isinstance(s, str) or "." not in s:
        raise c.fail(fld, "expected '<finger>.<flex|spread|twist>[1|2|3]', e.g. 'index.flex1'", s)
    finger, kind = s.split(".", 1)
    if finger not in FINGERS:
        raise c.fail(fld, f"unknown finger; expected one of {FINGERS}", s)
    k = kind.rstrip("123")
    if k not in ANGLE_KINDS or len(kind) - len(k) > 1:
        raise c.fail(fld, f"unknown angle; expected one of {ANGLE_KINDS} with an optional joint number 1..3", s)
    fi, ki = FINGERS.index(finger), ANGLE_KINDS.index(k)
    if kind == k:
        return [(fi, j, ki) for j in range(3)]
    return [(fi, int(kind[-1]) - 1, ki)]
