"""``udp://HOST:PORT``: one JSON object per datagram, for robots' own gesture systems.

Two payloads:

- ``{"t": seconds, "arms": [[x, y, z], ...]}``: six canonical axis-angle vectors (ARM_JOINTS order);
- ``{"t": seconds, "joints": {"<robot joint>": radians, ...}}``: the robot's own arm joints, mapped
  through an arm profile (``?profile=nao`` or a path; see docs/arm-profiles.md).  Joints a message
  omits keep their last value; names the profile does not know are ignored and counted in
  ``counters.ignored`` (``unknown_joint``: not a refused frame, not in the node's ``dropped``); a message
  naming none that it knows (``{}`` too) is no frame (``no_known_joint``), so that
  a sender speaking another robot's names does not keep a stalled stream looking live.

``t`` is the sender's clock in seconds (any origin, at most :data:`MAX_ABS_T_S` from it: a Unix time fits, a time
in ms or ns since the epoch, or a number like 1e308, which no clock keeps, is ``bad_t``); the node maps it onto its
own clock.  Every
datagram that cannot be used is dropped and counted by reason (``oversized``, ``not_utf8``,
``bad_json``, ``not_object``, ``bad_t``, ``bad_arms``, ``bad_joints``, ``non_finite``,
``no_arm_profile``, ``no_known_joint``, ``ambiguous``, ``no_payload``); the socket never blocks.

URI: ``udp://HOST:PORT?profile=NAME_OR_PATH&max_datagram_bytes=N`` (default 127.0.0.1:9870).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from b2h_robot.common.uri import parse_host_port, parse_uri
from b2h_robot.skeleton.joints import N_ARM
from b2h_robot.sources.arm_profile import ArmProfile, load_arm_profile
from b2h_robot.sources.base import MAX_ABS_T_S, ArmFrame, angle_reject_reason
from b2h_robot.sources.udp_socket import UdpSource

__all__ = ["UdpJsonSource", "from_uri", "DEFAULT_HOST", "DEFAULT_PORT", "DEFAULT_MAX_DATAGRAM_BYTES"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 9870
DEFAULT_MAX_DATAGRAM_BYTES = 8192
MAX_JOINTS_PER_MESSAGE = 256


class _Reject(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


def _finite_number(x: object) -> bool:
    if not isinstance(x, (int, float)) or isinstance(x, bool):
        return False
    try:
        return math.isfinite(x)
    except OverflowError:  # an integer too large for a float
        return False


class UdpJsonSource(UdpSource):
    name = "udp"
    scheme = "udp"

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        *,
        profile: ArmProfile | None = None,
        max_datagram_bytes: int = DEFAULT_MAX_DATAGRAM_BYTES,
    ) -> None:
        super().__init__(host, port, max_datagram_bytes=max_datagram_bytes)
        self.profile = profile
        self._state = profile.initial_state() if profile is not None else {}

    def input_paths(self) -> list[tuple[str, Path]]:
        path = None if self.profile is None else self.profile.source_path
        return [] if path is None else [("the source's arm profile (profile=)", path)]

    def poll(self) -> list[ArmFrame]:
        out: list[ArmFrame] = []
        for data, arrival in self._rx.recv_all():
            self.counters.received += 1
            try:
                if data is None:
                    raise _Reject("oversized")
                t_s, arms = self._parse(data)
            except _Reject as r:
                self.counters.reject(r.reason)
                continue
            out.append(ArmFrame(t_s=t_s, arms_aa=arms, t_arrival_s=arrival))
            self.counters.accepted += 1
        return out

    def _parse(self, data: bytes) -> tuple[float, np.ndarray]:
        try:
            text = data.decode("utf-8")
        except UnicodeDecodeError:
            raise _Reject("not_utf8") from None
        try:
            obj = json.loads(text)
        except (ValueError, RecursionError):  # JSONDecodeError, or an integer of more than 4300 digits
            raise _Reject("bad_json") from None
        if not isinstance(obj, dict):
            raise _Reject("not_object")
        t = obj.get("t")
        if not _finite_number(t) or not -MAX_ABS_T_S <= t <= MAX_ABS_T_S:
            raise _Reject("bad_t")
        has_arms, has_joints = "arms" in obj, "joints" in obj
        if has_arms and has_joints:
            raise _Reject("ambiguous")
        if has_arms:
            return float(t), self._arms(obj["arms"])
        if has_joints:
            return float(t), self._joints(obj["joints"])
        raise _Reject("no_payload")

    @staticmethod
    def _arms(arms: object) -> np.ndarray:
        if not (isinstance(arms, list) and len(arms) == N_ARM):
            raise _Reject("bad_arms")
        rows = []
        for v in arms:
            if not (isinstance(v, list) and len(v) == 3):
                raise _Reject("bad_arms")
            for x in v:
                if isinstance(x, bool) or not isinstance(x, (int, float)):
                    raise _Reject("bad_arms")
                why = angle_reject_reason(x)
                if why is not None:
                    raise _Reject(why)
            rows.append(v)
        return np.asarray(rows, dtype=np.float64)

    def _joints(self, joints: object) -> np.ndarray:
        if self.profile is None:
            raise _Reject("no_arm_profile")
        if not isinstance(joints, dict) or len(joints) > MAX_JOINTS_PER_MESSAGE:
            raise _Reject("bad_joints")
        update = {}
        for k, v in joints.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise _Reject("bad_joints")
            why = angle_reject_reason(v)
            if why is not None:
                raise _Reject(why)
            if k in self._state:
                update[k] = float(v)
            else:
                self.counters.ignore("unknown_joint")  # the frame is used: not a refusal (not in ``dropped``)
        if not update:  # nothing the profile knows: not a pose, and it must not keep a stalled stream looking live
            raise _Reject("no_known_joint")
        self._state.update(update)
        return self.profile.to_canonical(self._state)


def from_uri(uri: str) -> UdpJsonSource:
    """``udp://HOST:PORT?profile=NAME_OR_PATH&max_datagram_bytes=N``."""
    p = parse_uri(uri, "udp", {"profile": (str, ""), "max_datagram_bytes": (int, DEFAULT_MAX_DATAGRAM_BYTES)})
    host, port = parse_host_port(uri, p.rest, DEFAULT_HOST, DEFAULT_PORT)
    profile = load_arm_profile(p.params["profile"]) if p.params["profile"] else None
    return UdpJsonSource(host, port, profile=profile, max_datagram_bytes=p.params["max_datagram_bytes"])
