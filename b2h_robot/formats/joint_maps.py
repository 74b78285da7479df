"""Joint maps: which joints of a source skeleton (BVH) stand for the canonical arm and hand joints.

A map names, for every canonical joint (``left_collar`` ... ``right_wrist`` and the 15 finger joints
of each hand, e.g. ``left_index1``), a :class:`BoneSpec`:

* ``joint``: the source joint at the canonical joint's location (where the bone starts);
* ``frame``: the source joint whose *global* rotation orients the bone (default: ``joint``).  Twist
  and helper bones are folded in by pointing ``frame`` at the last joint of the chain, e.g. GENEA's
  upper arm is ``joint = "b_l_arm"``, ``frame = "b_l_arm_twist"``;
* ``tip``: the source joint that marks the end of the bone (default: the source joint of the
  canonical child; for the last finger joints the next joint, a non-degenerate End Site, or the
  incoming bone extended).

plus ``trunk`` (the joint the collars hang from; default: the parent of the left collar joint),
``hips`` (used with the shoulders to find the up axis; default: the root), optional ``up`` and
``left`` axis overrides such as ``"+Z"``, and ``rest``:

* ``"geometric"`` (default): the source rest pose (all channels zero) is expressed in the canonical
  skeleton through bone directions, so an A-pose, a T-pose or any other rest pose maps correctly;
* ``"identity"``: the source rest pose *is* the canonical rest pose (only the world axes differ).
  Used for SMPL-X-named skeletons, whose rotations are already in the canonical (SMPL-X) convention.

Maps for a new skeleton are TOML or JSON files (see docs/formats.md) loaded by :func:`load_joint_map`.
Names may carry a namespace prefix (``mixamorig:LeftArm``): a map entry matches a joint whose name
ends with ``:<entry>`` or ``|<entry>`` when there is no exact match.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from b2h_robot.formats.clip import ClipFormatError
from b2h_robot.formats.files import read_text_file
from b2h_robot.skeleton.joints import FINGER_JOINTS, HANDS

ARM_BONES = ("collar", "shoulder", "elbow", "wrist")
#: Every canonical joint a map may name, per side: the arm chain then the SMPL-X finger joints.
CANONICAL_JOINTS: tuple[str, ...] = tuple(f"{s}_{b}" for s in HANDS for b in ARM_BONES + FINGER_JOINTS)
REQUIRED_JOINTS: tuple[str, ...] = tuple(f"{s}_{b}" for s in HANDS for b in ARM_BONES)
REST_MODES = ("geometric", "identity")
_AXES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")


@dataclass(frozen=True)
class BoneSpec:
    joint: str
    frame: str | None = None
    tip: str | None = None

    @property
    def frame_joint(self) -> str:
        return self.frame or self.joint


@dataclass
class JointMap:
    name: str
    bones: dict[str, BoneSpec]
    description: str = ""
    trunk: str | None = None
    hips: str | None = None
    rest: str = "geometric"
    up: str | None = None
    left: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"joint map {self.name!r}"
        unknown = sorted(set(self.bones) - set(CANONICAL_JOINTS))
        if unknown:
            raise ClipFormatError(f"{where}: unknown canonical joints {unknown}; expected names like 'left_elbow'")
        missing = [j for j in REQUIRED_JOINTS if j not in self.bones]
        if missing:
            raise ClipFormatError(f"{where}: missing required joints {missing}")
        for side in HANDS:
            have = [f for f in FINGER_JOINTS if f"{side}_{f}" in self.bones]
            if have and len(have) != len(FINGER_JOINTS):
                lack = [f"{side}_{f}" for f in FINGER_JOINTS if f"{side}_{f}" not in self.bones]
                raise ClipFormatError(f"{where}: names some {side} finger joints but not {lack}")
        if self.rest not in REST_MODES:
            raise ClipFormatError(f"{where}: key 'rest' must be one of {REST_MODES}, got {self.rest!r}")
        for key in ("up", "left"):
            v = getattr(self, key)
            if v is not None and v.upper() not in _AXES:
                raise ClipFormatError(f"{where}: key {key!r} must be one of {_AXES}, got {v!r}")

    @property
    def has_hands(self) -> bool:
        return "left_index1" in self.bones

    def source_names(self) -> set[str]:
        out: set[str] = set()
        for b in self.bones.values():
            out.update(n for n in (b.joint, b.frame, b.tip) if n)
        out.update(n for n in (self.trunk, self.hips) if n)
        return out


def resolve_name(name: str, names: Iterable[str]) -> str | None:
    """The joint in ``names`` that ``name`` refers to (exact, or with a ``prefix:``/``prefix|``)."""
    names = list(names)
    if name in names:
        return name
    hits = [n for n in names if n.endswith(":" + name) or n.endswith("|" + name)]
    return hits[0] if len(hits) == 1 else None


# ------------------------------------------------------------------------------------ built-in maps

_FINGER_NAMES = ("thumb", "index", "middle", "ring", "pinky")


def _zeggs() -> JointMap:
    bones: dict[str, BoneSpec] = {}
    for side, S in (("left", "Left"), ("right", "Right")):
        bones[f"{side}_collar"] = BoneSpec(f"{S}Shoulder")
        bones[f"{side}_shoulder"] = BoneSpec(f"{S}Arm")
        bones[f"{side}_elbow"] = BoneSpec(f"{S}ForeArm")
        bones[f"{side}_wrist"] = BoneSpec(f"{S}Hand")
        for f in _FINGER_NAMES:
            F = f.capitalize()
            # 1 = MCP (thumb: CMC), 2 = PIP (thumb: MCP), 3 = DIP (thumb: IP), 4 = tip (no rotation of its
            # own; found as the only child of 3, and rigs without it fall back to the End Site or the bone extended)
            for k in (1, 2, 3):
                bones[f"{side}_{f}{k}"] = BoneSpec(f"{S}Hand{F}{k}")
    return JointMap(
        name="zeggs",
        description="ZeroEGGS / Mixamo names: LeftShoulder (clavicle), LeftArm, LeftForeArm, LeftHand, "
        "LeftHandIndex1..4 (1 = MCP, 2 = PIP, 3 = DIP, 4 = tip; thumb 1 = CMC, 2 = MCP, 3 = IP, 4 = tip)",
        hips="Hips",
        bones=bones,
    )


def _genea() -> JointMap:
    bones: dict[str, BoneSpec] = {}
    for side, s in (("left", "l"), ("right", "r")):
        bones[f"{side}_collar"] = BoneSpec(f"b_{s}_shoulder", frame=f"p_{s}_scap", tip=f"b_{s}_arm")
        bones[f"{side}_shoulder"] = BoneSpec(f"b_{s}_arm", frame=f"b_{s}_arm_twist", tip=f"b_{s}_forearm")
        bones[f"{side}_elbow"] = BoneSpec(f"b_{s}_forearm", frame=f"b_{s}_wrist_twist", tip=f"b_{s}_wrist_twist")
        bones[f"{side}_wrist"] = BoneSpec(f"b_{s}_wrist", tip=f"b_{s}_middle1")
        for f in _FINGER_NAMES:
            # thumb0 is a carpal helper (folded into thumb1 through FK); thumb1 = CMC, 2 = MCP, 3 = IP;
            # fingers 1 = MCP, 2 = PIP, 3 = DIP; the tips are End Sites.
            for k in (1, 2, 3):
                bones[f"{side}_{f}{k}"] = BoneSpec(f"b_{s}_{f}{k}")
    return JointMap(
        name="genea",
        description="GENEA 2023 / Talking With Hands: b_l_shoulder + p_l_scap (collar), b_l_arm + "
        "b_l_arm_twist (shoulder), b_l_forearm + b_l_wrist_twist (elbow), b_l_wrist, b_l_thumb0..3, b_l_index1..3",
        hips="b_root",
        bones=bones,
    )


def _smplx() -> JointMap:
    bones: dict[str, BoneSpec] = {}
    for side in HANDS:
        for b in ARM_BONES:
            bones[f"{side}_{b}"] = BoneSpec(f"{side}_{b}")
        for f in FINGER_JOINTS:
            bones[f"{side}_{f}"] = BoneSpec(f"{side}_{f}")
    return JointMap(
        name="smplx",
        description="SMPL-X joint names (left_collar, left_shoulder, left_elbow, left_wrist, left_index1..3, ...); "
        "rest = SMPL-X rest pose, so the rotations are kept as they are (only the world axes are changed)",
        hips="pelvis",
        rest="identity",
        bones=bones,
    )


BUILTIN_MAPS: dict[str, JointMap] = {m.name: m for m in (_zeggs(), _genea(), _smplx())}


def _matches(jm: JointMap, names: list[str]) -> bool:
    return all(resolve_name(jm.bones[j].joint, names) is not None for j in REQUIRED_JOINTS)


def detect_joint_map(names: Iterable[str], where: str = "<bvh>") -> JointMap:
    """The built-in map whose arm joints all appear in ``names``; a clear error if none does."""
    names = list(names)
    for jm in BUILTIN_MAPS.values():
        if _matches(jm, names):
            return jm
    shown = ", ".join(names[:40]) + (" ..." if len(names) > 40 else "")
    raise ClipFormatError(
        f"{where}: no built-in joint map ({', '.join(BUILTIN_MAPS)}) matches this skeleton's joint names "
        f"({shown}); write a joint map file for it and pass it with --joint-map FILE (see docs/formats.md)"
    )


def get_joint_map(name_or_path: str | Path | JointMap) -> JointMap:
    """A built-in map by name (``zeggs``, ``genea``, ``smplx``) or a map file (``.toml``/``.json``)."""
    if isinstance(name_or_path, JointMap):
        return name_or_path
    s = str(name_or_path)
    if s in BUILTIN_MAPS:
        return BUILTIN_MAPS[s]
    return load_joint_map(s)


def load_joint_map(path: str | Path) -> JointMap:
    """Read a joint map from a TOML or JSON file (layout in docs/formats.md)."""
    path = Path(path)
    if not path.is_file():
        raise ClipFormatError(
            f"{path}: joint map file not found (built-in maps: {', '.join(BUILTIN_MAPS)})"
        )
    text = read_text_file(path, "a joint map")
    try:
        if path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            try:
                import tomllib
            except ImportError:  # Python 3.10
                raise ClipFormatError(f"{path}: TOML joint maps need Python 3.11+; use a .json map") from None
            data = tomllib.loads(text)
    except (json.JSONDecodeError, ValueError) as e:
        raise ClipFormatError(f"{path}: cannot parse joint map ({e})") from None
    return joint_map_from_dict(data, str(path))


_TOP_KEYS = {"name", "description", "trunk", "hips", "rest", "up", "left", "joints"}


def joint_map_from_dict(data: dict[str, Any], where: str = "<joint map>") -> JointMap:
    if not isinstance(data, dict):
        raise ClipFormatError(f"{where}: a joint map must be a table/object")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ClipFormatError(f"{where}: unknown keys {unknown}; allowed: {sorted(_TOP_KEYS)}")
    joints = data.get("joints")
    if not isinstance(joints, dict):
        raise ClipFormatError(f"{where}: key 'joints' must be a table mapping canonical joints to source joints")
    bones: dict[str, BoneSpec] = {}
    for canon, spec in joints.items():
        if isinstance(spec, str):
            bones[canon] = BoneSpec(spec)
        elif isinstance(spec, dict):
            bad = sorted(set(spec) - {"joint", "frame", "tip"})
            if bad or "joint" not in spec:
                raise ClipFormatError(
                    f"{where}: joints.{canon} must be a joint name or a table with 'joint' and optional "
                    f"'frame', 'tip' (got keys {sorted(spec)})"
                )
            for k, v in spec.items():
                if not isinstance(v, str):
                    raise ClipFormatError(f"{where}: joints.{canon}.{k} must be a string, got {v!r}")
            bones[canon] = BoneSpec(spec["joint"], spec.get("frame"), spec.get("tip"))
        else:
            raise ClipFormatError(f"{where}: joints.{canon} must be a string or a table, got {spec!r}")
    for key in ("name", "description", "trunk", "hips", "rest", "up", "left"):
        if key in data and not isinstance(data[key], str):
            raise ClipFormatError(f"{where}: key {key!r} must be a string, got {data[key]!r}")
    try:
        return JointMap(
            name=data.get("name", Path(where).stem),
            description=data.get("description", ""),
            trunk=data.get("trunk"),
            hips=data.get("hips"),
            rest=data.get("rest", "geometric"),
            up=data.get("up"),
            left=data.get("left"),
            bones=bones,
        )
    except ClipFormatError as e:
        raise ClipFormatError(f"{where}: {e}") from None
