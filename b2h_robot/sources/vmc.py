"""``vmc://HOST:PORT``: a VMC protocol receiver ("Marionette") on a real UDP socket (docs/node.md, "Sources").

VMC is OSC 1.0 over UDP.  The receiver takes ``/VMC/Ext/Bone/Pos ,sfffffff`` (bone name, position,
rotation quaternion x y z w) for the Unity HumanBodyBones it needs, in bundles or as plain messages,
in any order, and emits one canonical arm frame per sender frame:

- frame ticks: at ``/VMC/Ext/T`` (the sender's time, used as the frame timestamp) or, for a sender
  that sends no ``T``, at the end of each bundle that carried bones; a sender that sends plain
  messages and no ``T`` ticks when a bone repeats, or at the end of a poll in which every arm bone
  it sends has been updated;
- conversion: Unity is left-handed, +Y up, +Z forward, +X to the avatar's right; the canonical frame
  (SMPL-X) is its mirror image in X, so a Unity quaternion (x, y, z, w) is (x, -y, -z, w) canonical;
- calibration: avatars differ in rest pose.  With a T-pose calibration (rest local rotations of the
  trunk and arm bones, captured from the live stream on request or loaded from a JSON file), the
  canonical local rotation of bone i is ``P_i (L_i R_i^-1) P_i^-1`` where ``L_i`` is its live local
  rotation, ``R_i`` its rest local rotation and ``P_i`` the rest global rotation of its parent.
  Without one, the avatar's bones are taken to be identity in the T-pose (VRM normalised bones);
- robustness: oversized and malformed datagrams, wrong argument types, non-finite values and zero
  quaternions are dropped and counted by reason (``rejected``); messages of other OSC programs (addresses
  outside ``/VMC/``) are counted ``unknown_address`` under ``ignored`` (they refuse no frame, so they are not
  in the node's ``dropped``); the socket never blocks.

URI: ``vmc://HOST:PORT?calibration=FILE&calibration_out=FILE&max_datagram_bytes=N`` (default
127.0.0.1:39539).  ``calibration`` loads a calibration; ``calibration_out`` is where a calibration
captured on request (:meth:`VmcSource.request_calibration`, SIGUSR1 to ``b2h-robot run``) is saved.
"""

from __future__ import annotations

import json
import logging
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from b2h_robot.common.paths import check_output_path, same_file
from b2h_robot.common.uri import parse_host_port, parse_uri
from b2h_robot.skeleton.rotations import quat_conjugate, quat_multiply, unit_quat_to_aa, unit_quats_to_aa_floats
from b2h_robot.sources.base import MAX_ABS_T_S, ArmFrame
from b2h_robot.sources.osc import OscBundle, OscError, OscMessage, decode_packet, message_layout
from b2h_robot.sources.udp_socket import DEFAULT_MAX_DATAGRAM_BYTES, UdpSource

__all__ = [
    "VmcSource",
    "VmcCalibration",
    "from_uri",
    "unity_to_canonical_quat",
    "ARM_BONES",
    "DEFAULT_HOST",
    "DEFAULT_PORT",
]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 39539
CALIBRATION_FORMAT = "b2h-vmc-calibration-v1"

#: Unity HumanBodyBones for the six canonical arm joints, in ARM_JOINTS order.
ARM_BONES: tuple[str, ...] = (
    "LeftShoulder",  # left_collar
    "RightShoulder",  # right_collar
    "LeftUpperArm",  # left_shoulder
    "RightUpperArm",  # right_shoulder
    "LeftLowerArm",  # left_elbow
    "RightLowerArm",  # right_elbow
)
#: Bones a frame cannot do without (the collars are optional in Unity humanoids and VRM).
REQUIRED_BONES = frozenset(ARM_BONES[2:])
TRUNK_BONES: tuple[str, ...] = ("Hips", "Spine", "Chest", "UpperChest")
#: Parent chain (root first) of each arm bone in the Unity humanoid hierarchy.
_CHAINS: dict[str, tuple[str, ...]] = {
    "LeftShoulder": TRUNK_BONES,
    "RightShoulder": TRUNK_BONES,
    "LeftUpperArm": TRUNK_BONES + ("LeftShoulder",),
    "RightUpperArm": TRUNK_BONES + ("RightShoulder",),
    "LeftLowerArm": TRUNK_BONES + ("LeftShoulder", "LeftUpperArm"),
    "RightLowerArm": TRUNK_BONES + ("RightShoulder", "RightUpperArm"),
}
CALIBRATION_BONES: tuple[str, ...] = TRUNK_BONES + ARM_BONES
_WANTED = frozenset(CALIBRATION_BONES)

BONE_ADDRESS = "/VMC/Ext/Bone/Pos"
TIME_ADDRESS = "/VMC/Ext/T"
#: VMC addresses that are valid but carry nothing the node uses (root, blend shapes, camera, ...).
_KNOWN_PREFIX = "/VMC/"

_BONE_PREFIX = b"/VMC/Ext/Bone/Pos\x00\x00\x00,sfffffff\x00\x00\x00"  # address and type tags, padded
_WANTED_NAMES = frozenset(b.encode() for b in CALIBRATION_BONES)


def _keep_message(raw: bytes) -> bool:
    """Decode only what the receiver uses: bones it needs, the time, and non-VMC addresses (to count them)."""
    if raw.startswith(_BONE_PREFIX):
        end = raw.find(b"\x00", len(_BONE_PREFIX))
        return end < 0 or raw[len(_BONE_PREFIX) : end] in _WANTED_NAMES
    if raw.startswith(b"/VMC/"):  # the time, and bone messages with unexpected arguments (to count them)
        return raw.startswith((TIME_ADDRESS.encode() + b"\x00", BONE_ADDRESS.encode() + b"\x00"))
    return True


#: the node's logger (b2h_robot.node.log formats its records: JSON lines or text on stderr)
_log = logging.getLogger("b2h_robot.node.vmc")
_isfinite = math.isfinite
_BUNDLE_TAG = b"#bundle\x00"
_I32 = struct.Struct(">i")
_BONE_VALUES = struct.Struct(">7f")
_TIME_VALUE = {"f": struct.Struct(">f"), "d": struct.Struct(">d")}
#: a sender that sent /VMC/Ext/T and then sends bones without one for this long (arrival, s) no longer sends it: the
#: receiver ticks at bundle ends again (another program took over the port, or the sender was reconfigured); a
#: sender that splits a frame over several bundles sends its T within the same frame, well inside this
TIME_LOST_S = 1.0
#: consecutive learnt layouts that never matched the next datagram before learning stops (a sender whose
#: structure changes every frame would otherwise pay for the learning on every datagram)
_MAX_FUTILE_LAYOUTS = 16


class _BundleLayout:
    """The structure of one flat VMC bundle and what the receiver does with its messages, in order.

    Learnt from a datagram that the full decoder accepted: every byte except the numeric argument
    payloads (and the bundle's time tag, which VMC does not use) is structure.  A later datagram with
    the same length and the same structure bytes decodes to the same messages with other numbers, so
    the receiver replays the recorded actions on the numbers alone (:meth:`VmcSource._replay`):
    same values, same rejections, without walking the 50-odd messages again.
    """

    def __init__(self, data: bytes, variable: np.ndarray, actions: tuple) -> None:
        self.size = len(data)
        # the datagram as one integer with its variable bytes masked out: one Python big-integer AND
        # and compare per datagram (after the node's idle gap between ticks it costs about half of
        # the same test in numpy, docs/performance.md)
        self.mask = int.from_bytes(np.where(variable, 0, 0xFF).astype(np.uint8).tobytes(), "little")
        self.template = int.from_bytes(data, "little") & self.mask
        self.actions = actions

    def matches(self, data: bytes) -> bool:
        return len(data) == self.size and int.from_bytes(data, "little") & self.mask == self.template

    @classmethod
    def learn(cls, data: bytes) -> _BundleLayout | None:
        """The layout of a flat bundle of messages (None for anything else: those always take the full path)."""
        if data[:8] != _BUNDLE_TAG or len(data) < 16:
            return None
        variable = np.zeros(len(data), dtype=bool)
        variable[8:16] = True  # the time tag
        actions = []
        pos, size = 16, len(data)
        while pos < size:
            n = _I32.unpack_from(data, pos)[0]
            start = pos + 4
            pos = start + n
            if data[start] != 0x2F:  # a nested bundle
                return None
            lay = message_layout(data, start, pos)
            if lay is None:
                return None
            address, tags, first_arg, numeric = lay
            for a, b in numeric:
                variable[a:b] = True
            if not _keep_message(data[start:pos]):
                continue
            if address == BONE_ADDRESS:
                if tags != "sfffffff":
                    actions.append(("bad_bone_args",))
                    continue
                name_end = data.find(b"\x00", first_arg)
                name = data[first_arg:name_end].decode("utf-8")
                if name in _WANTED:
                    actions.append(("bone", name, numeric[0][0]))
            elif address == TIME_ADDRESS:
                actions.append(("time", tags, first_arg) if tags in _TIME_VALUE else ("bad_time",))
            elif not address.startswith(_KNOWN_PREFIX):
                actions.append(("ignored", "unknown_address"))
        return cls(data, variable, tuple(actions))
_UNITY_TO_CANONICAL = np.array([1.0, -1.0, -1.0, 1.0])
_IDENTITY_Q = np.array([0.0, 0.0, 0.0, 1.0])
_IDENTITY_T = (0.0, 0.0, 0.0, 1.0)


def _unit(q: tuple[float, float, float, float]) -> np.ndarray:
    arr = np.array(q, dtype=np.float64)
    return arr / np.linalg.norm(arr)


def _short(value: object, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (a calibration value may be a huge number or a long list)."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def unity_to_canonical_quat(q_xyzw: np.ndarray) -> np.ndarray:
    """Unity (left-handed, +X right) quaternion(s) (x, y, z, w) -> canonical SMPL-X: (x, -y, -z, w)."""
    return np.asarray(q_xyzw, dtype=np.float64) * _UNITY_TO_CANONICAL


@dataclass
class VmcCalibration:
    """Rest-pose local rotations (Unity convention, x y z w) of the trunk and arm bones."""

    rest_unity: dict[str, np.ndarray]
    source_path: Path | None = None  # the file it was loaded from (:meth:`load`)

    def to_json(self) -> dict:
        return {
            "format": CALIBRATION_FORMAT,
            "convention": "Unity local rotations, quaternion x y z w, captured in the avatar's T-pose",
            "bones": {k: [float(x) for x in v] for k, v in sorted(self.rest_unity.items())},
        }

    def save(self, path: str | Path) -> Path:
        """Write the calibration to ``path`` through a temporary file beside it, fsynced and renamed over it: a
        write that fails (a full disk, a file size limit, the folder gone) leaves a calibration already there as it
        was and no temporary behind."""
        path = Path(path)
        target = path.resolve() if path.is_symlink() else path  # through a link: the file it points at
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        try:
            with tmp.open("w", encoding="utf-8") as f:
                f.write(json.dumps(self.to_json(), indent=2) + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, target)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | Path) -> VmcCalibration:
        path = Path(path)
        try:
            raw = json.loads(path.read_text())
        except FileNotFoundError:
            raise ValueError(f"{path}: calibration file not found") from None
        except IsADirectoryError:
            raise ValueError(f"{path}: a folder, expected a calibration file (.json)") from None
        except UnicodeDecodeError:
            raise ValueError(f"{path}: not a calibration file (not text; a calibration is JSON)") from None
        except OSError as e:
            raise ValueError(f"{path}: cannot read the calibration ({e.strerror or e})") from None
        except json.JSONDecodeError as e:
            raise ValueError(f"{path}: calibration is not valid JSON ({e})") from None
        if not isinstance(raw, dict):
            kind = {list: "an array", str: "a string", bool: "a boolean", type(None): "null"}.get(type(raw), "a number")
            raise ValueError(f"{path}: not a calibration: the file holds {kind}, expected a JSON object with the "
                             f"fields 'format' ({CALIBRATION_FORMAT!r}) and 'bones'")  # fmt: skip
        if raw.get("format") != CALIBRATION_FORMAT:
            raise ValueError(f"{path}: field 'format' must be {CALIBRATION_FORMAT!r}, got {raw.get('format')!r}")
        bones = raw.get("bones")
        if not isinstance(bones, dict):
            raise ValueError(f"{path}: field 'bones' must be an object of bone name -> [x, y, z, w], got {bones!r}")
        rest = {}
        for name, q in bones.items():
            if name not in _WANTED:
                raise ValueError(f"{path}: field 'bones.{name}' is not a calibrated bone; expected {CALIBRATION_BONES}")
            arr = None
            if isinstance(q, list) and len(q) == 4 and all(type(x) in (int, float) for x in q):
                try:
                    arr = np.array([float(x) for x in q], dtype=np.float64)
                except OverflowError:  # an integer beyond any float
                    arr = None
            big = float(np.abs(arr).max()) if arr is not None and np.all(np.isfinite(arr)) else 0.0
            if big == 0.0 or big * np.linalg.norm(arr / big) < 1e-6:  # scaled first: 1e300 has a norm too
                raise ValueError(f"{path}: field 'bones.{name}' must be a finite non-zero [x, y, z, w] of 4 numbers, "
                                 f"got {_short(q)}")  # fmt: skip
            arr = arr / big
            rest[name] = arr / np.linalg.norm(arr)
        missing = [b for b in ARM_BONES if b in REQUIRED_BONES and b not in rest]
        if missing:  # a capture always holds them; without them the file would silently be no calibration
            raise ValueError(f"{path}: field 'bones' has no {', '.join(missing)}: a calibration holds at least the "
                             f"upper and lower arms ({', '.join(b for b in ARM_BONES if b in REQUIRED_BONES)})")
        return cls(rest, source_path=path)

    def transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """``(P, R_inv)``, each (6, 4) canonical quaternions in ARM_BONES order."""
        rest = {k: unity_to_canonical_quat(v) for k, v in self.rest_unity.items()}
        P = np.empty((6, 4))
        R_inv = np.empty((6, 4))
        for i, bone in enumerate(ARM_BONES):
            g = _IDENTITY_Q
            for parent in _CHAINS[bone]:
                g = quat_multiply(g, rest.get(parent, _IDENTITY_Q))
            P[i] = g
            R_inv[i] = quat_conjugate(rest.get(bone, _IDENTITY_Q))
        return P, R_inv


class VmcSource(UdpSource):
    name = "vmc"
    scheme = "vmc"

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        calibration: VmcCalibration | None = None,
        calibration_out: str | Path | None = None,
        max_datagram_bytes: int = DEFAULT_MAX_DATAGRAM_BYTES,
    ) -> None:
        super().__init__(host, port, max_datagram_bytes=max_datagram_bytes)
        self.calibration_out = Path(calibration_out) if calibration_out else None
        # bone -> latest rotation (Unity convention, x y z w) as received: finite, non-zero, not yet normalised
        self._latest: dict[str, tuple[float, float, float, float]] = {}
        self._updated: set[str] = set()  # arm bones updated since the last emitted frame
        self._seen_time = False  # the sender sends /VMC/Ext/T: tick on it only
        self._untimed_since: float | None = None  # arrival of the first bones since the last valid T
        self._plain_arrival: float | None = None  # arrival of the last plain (unbundled) bone message
        self._calib_requested = False
        self.calibration: VmcCalibration | None = None
        self._P = np.tile(_IDENTITY_Q, (6, 1))
        self._P_inv = self._P.copy()
        self._R_inv = self._P.copy()
        if calibration is not None:
            self.set_calibration(calibration)
        self._calibration_in = None if calibration is None else calibration.source_path
        self._out: list[ArmFrame] = []
        self._layout: _BundleLayout | None = None
        self._layout_hit = False
        self._futile_layouts = 0

    def input_paths(self) -> list[tuple[str, Path]]:
        """The calibration file read at start: no output of the run (``--metrics-out``, a recording) may write over
        it.  ``calibration_out`` may be that same file (load the last calibration, replace it with a new capture: the
        save is atomic); it is then listed once, as the output, which no other output may write over either."""
        path = self._calibration_in
        if path is None or (self.calibration_out is not None and same_file(path, self.calibration_out)):
            return []
        return [(f"the calibration file of {self.name} (option calibration)", path)]

    def output_paths(self) -> list[tuple[str, Path]]:
        out = self.calibration_out
        return [] if out is None else [(f"{self.name}: option calibration_out", out)]

    def open(self) -> None:
        if self.calibration_out is not None:  # refused at start, not when the performer stands in the T-pose
            check_output_path(self.calibration_out, "calibration_out")
        super().open()

    # -- calibration -------------------------------------------------------------------------------

    def set_calibration(self, calibration: VmcCalibration | None) -> None:
        self.calibration = calibration
        if calibration is None:
            self._P = np.tile(_IDENTITY_Q, (6, 1))
            self._R_inv = self._P.copy()
        else:
            self._P, self._R_inv = calibration.transforms()
        self._P_inv = quat_conjugate(self._P)

    def request_calibration(self) -> bool:
        """Capture the T-pose calibration from the next complete frame (the performer stands in a T-pose)."""
        self._calib_requested = True
        return True

    def capture_calibration(self) -> VmcCalibration:
        """Use the latest received bone rotations as the T-pose now; saved to ``calibration_out`` if set."""
        rest = {b: _unit(self._latest[b]) for b in CALIBRATION_BONES if b in self._latest}
        missing = sorted(REQUIRED_BONES - set(rest))
        if missing:
            raise ValueError(f"cannot capture a VMC calibration: bones {missing} not received yet")
        calib = VmcCalibration(rest)
        self.set_calibration(calib)
        bones = ", ".join(sorted(rest))
        if self.calibration_out is None:
            _log.info("vmc: T-pose calibration captured (bones %s), in use; not saved (no calibration_out)", bones)
            return calib
        try:
            calib.save(self.calibration_out)
        except OSError as e:  # the calibration is in use all the same; only the file is missing
            _log.error("vmc: T-pose calibration captured (bones %s) and in use, but not saved to %s: %s (a "
                       "calibration already there is kept)", bones, self.calibration_out, e.strerror or e)  # fmt: skip
        else:
            _log.info("vmc: T-pose calibration captured (bones %s), in use and saved to %s", bones,
                      self.calibration_out)  # fmt: skip
        return calib

    # -- decoding ----------------------------------------------------------------------------------

    def poll(self) -> list[ArmFrame]:
        self._out = []
        for data, arrival in self._rx.recv_all():
            self.counters.received += 1
            if data is None:
                self.counters.reject("oversized")
                continue
            layout = self._layout
            if layout is not None and layout.matches(data):  # the sender's usual frame: numbers only
                self._layout_hit = True
                self._futile_layouts = 0
                bundle_time = self._replay(layout, data, arrival)
                if bundle_time is None and self._updated:
                    self._check_time_lost(arrival)
                if self._updated and (bundle_time is not None or not self._seen_time):
                    self._emit(arrival if bundle_time is None else bundle_time, arrival)
                continue
            try:
                packet = decode_packet(data, keep=_keep_message)
            except OscError as e:
                self.counters.reject(e.reason)
                continue
            if isinstance(packet, OscMessage):
                self._message(packet, arrival, in_bundle=False)
            else:
                bundle_time = self._bundle(packet, arrival)
                if bundle_time is None and self._updated:
                    self._check_time_lost(arrival)
                if self._updated and (bundle_time is not None or not self._seen_time):
                    self._emit(arrival if bundle_time is None else bundle_time, arrival)
                self._learn(data)
        # plain messages from a sender without /VMC/Ext/T: a frame once every arm bone it sends is updated
        if not self._seen_time and self._plain_arrival is not None and self._frame_complete():
            self._emit(self._plain_arrival, self._plain_arrival)
        self._plain_arrival = None
        return self._out

    def _learn(self, data: bytes) -> None:
        if self._futile_layouts >= _MAX_FUTILE_LAYOUTS:
            return
        if self._layout is not None and not self._layout_hit:
            self._futile_layouts += 1
        self._layout = _BundleLayout.learn(data)
        self._layout_hit = False

    def _replay(self, layout: _BundleLayout, data: bytes, arrival: float) -> float | None:
        """:meth:`_bundle` for a datagram with ``layout``'s structure; returns its last valid /VMC/Ext/T."""
        t = None
        for act in layout.actions:
            kind = act[0]
            if kind == "bone":
                self._bone_values(act[1], _BONE_VALUES.unpack_from(data, act[2]), arrival, True)
            elif kind == "time":
                v = _TIME_VALUE[act[1]].unpack_from(data, act[2])[0]
                if not math.isfinite(v) or abs(v) > MAX_ABS_T_S:
                    self.counters.reject("bad_time")
                    continue
                self._time_seen()
                t = float(v)
            elif kind == "ignored":
                self.counters.ignore(act[1])
            else:
                self.counters.reject(kind)
        return t

    def _check_time_lost(self, arrival: float) -> None:
        """Bones arrived without a /VMC/Ext/T: after :data:`TIME_LOST_S` of that, the sender sends none (any more)."""
        if not self._seen_time:
            return
        if self._untimed_since is None:
            self._untimed_since = arrival
        elif arrival - self._untimed_since > TIME_LOST_S:
            self._seen_time = False
            self._untimed_since = None
            _log.warning("vmc: no /VMC/Ext/T for %.1f s while bones arrive: the sender no longer sends its time; "
                         "frames now tick at the end of each bundle (or when a bone repeats), timestamped on arrival",
                         TIME_LOST_S)  # fmt: skip

    def _time_seen(self) -> None:
        self._seen_time = True
        self._untimed_since = None

    def _frame_complete(self) -> bool:
        seen = {b for b in ARM_BONES if b in self._latest}
        return REQUIRED_BONES <= self._updated and seen <= self._updated

    def _bundle(self, bundle: OscBundle, arrival: float) -> float | None:
        """Apply a bundle's messages; returns the last /VMC/Ext/T time in it (or None)."""
        t = None
        for el in bundle.elements:
            if isinstance(el, OscBundle):
                tt = self._bundle(el, arrival)
                t = tt if tt is not None else t
            else:
                tt = self._message(el, arrival, in_bundle=True)
                t = tt if tt is not None else t
        return t

    def _message(self, msg: OscMessage, arrival: float, *, in_bundle: bool) -> float | None:
        addr = msg.address
        if addr == BONE_ADDRESS:
            self._bone(msg, arrival, in_bundle)
            return None
        if addr == TIME_ADDRESS:
            if msg.typetags not in ("f", "d") or not math.isfinite(msg.args[0]) or abs(msg.args[0]) > MAX_ABS_T_S:
                self.counters.reject("bad_time")
                return None
            self._time_seen()
            t = float(msg.args[0])
            if not in_bundle and self._updated:
                self._emit(t, arrival)
            return t
        if not addr.startswith(_KNOWN_PREFIX):  # another program's OSC: no part of a frame, so no frame refused
            self.counters.ignore("unknown_address")
        return None

    def _bone(self, msg: OscMessage, arrival: float, in_bundle: bool) -> None:
        if msg.typetags != "sfffffff":
            self.counters.reject("bad_bone_args")
            return
        name = msg.args[0]
        if name not in _WANTED:
            return  # a bone the node does not use (Head, fingers, legs, ...)
        self._bone_values(name, msg.args[1:8], arrival, in_bundle)

    def _bone_values(self, name: str, args: tuple, arrival: float, in_bundle: bool) -> None:
        """A wanted bone's position and rotation ``(px, py, pz, qx, qy, qz, qw)`` (Python floats)."""
        # the arguments are Python floats (from float32): math.isfinite on them is np.isfinite on the float64 array
        if not (_isfinite(args[0]) and _isfinite(args[1]) and _isfinite(args[2]) and _isfinite(args[3])
                and _isfinite(args[4]) and _isfinite(args[5]) and _isfinite(args[6])):  # fmt: skip
            self.counters.reject("non_finite")
            return
        q = args[3:7]
        if q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] < 1e-12:  # |q| < 1e-6
            self.counters.reject("zero_quaternion")
            return
        if not in_bundle and self._seen_time:
            self._check_time_lost(arrival)
        if not in_bundle and not self._seen_time and name in self._updated:
            self._emit(arrival, arrival)  # a repeated bone starts a new frame
        self._latest[name] = q
        if name in ARM_BONES:
            self._updated.add(name)
        if not in_bundle:
            self._plain_arrival = arrival


    def _emit(self, t_s: float, arrival: float) -> None:
        self._updated.clear()
        if not REQUIRED_BONES <= self._latest.keys():
            self.counters.reject("incomplete_frame")
            return
        if self._calib_requested:
            self._calib_requested = False
            self.capture_calibration()
        latest = self._latest
        if self.calibration is None:  # P = R = identity: P (L R^-1) P^-1 is L itself
            # six rotations: Python floats cost less than numpy calls here (rotations.unit_quats_to_aa_floats);
            # Unity -> canonical flips y and z; finite and non-zero by construction: normalise, convert
            unit = []
            for b in ARM_BONES:
                x, y, z, w = latest.get(b, _IDENTITY_T)
                n = math.sqrt(x * x + y * y + z * z + w * w)
                unit.append((x / n, -y / n, -z / n, w / n))
            arms_aa = np.array(unit_quats_to_aa_floats(unit))
        else:  # the product is linear in L, so its length does not matter before the normalisation below
            L = np.array([latest.get(b, _IDENTITY_T) for b in ARM_BONES]) * _UNITY_TO_CANONICAL
            local = quat_multiply(quat_multiply(self._P, quat_multiply(L, self._R_inv)), self._P_inv)
            local = local / np.sqrt(np.add.reduce(local * local, axis=-1, keepdims=True))
            arms_aa = unit_quat_to_aa(local)
        self._out.append(ArmFrame(t_s=float(t_s), arms_aa=arms_aa, t_arrival_s=arrival))
        self.counters.accepted += 1


def from_uri(uri: str) -> VmcSource:
    """``vmc://HOST:PORT?calibration=FILE&calibration_out=FILE&max_datagram_bytes=N``."""
    p = parse_uri(
        uri,
        "vmc",
        {
            "calibration": (str, ""),
            "calibration_out": (str, ""),
            "max_datagram_bytes": (int, DEFAULT_MAX_DATAGRAM_BYTES),
        },
    )
    host, port = parse_host_port(uri, p.rest, DEFAULT_HOST, DEFAULT_PORT)
    calib = VmcCalibration.load(p.params["calibration"]) if p.params["calibration"] else None
    return VmcSource(
        host,
        port,
        calibration=calib,
        calibration_out=p.params["calibration_out"] or None,
        max_datagram_bytes=p.params["max_datagram_bytes"],
    )
