"""ROS 2 source: a robot's arm ``sensor_msgs/msg/JointState`` mapped through an arm profile.

URI: ``ros2:TOPIC?arm=PROFILE[&domain=N][&qos=default|sensor][&node=NAME][&ns=NS]
[&stamp=header|arrival][&discovery=1|0][&distro=...]``, for example
``ros2:/joint_states?arm=nao`` or ``ros2:joint_states?arm=configs/my_arm.toml&ns=/robot2``.

``poll()`` takes whatever samples arrived (never blocks; ``fileno()`` turns readable when samples
wait, so the node loop can tick on arrival) and turns each into an :class:`ArmFrame`:
the message's joints are merged into the last known robot joint state (a robot may publish its
joints split over several messages; joints not yet heard of start at the profile's
``defaults_rad``) and the arm profile composes the six canonical arm rotations.  ``t_s`` is the
header stamp (the sender's clock) with ``stamp=header`` unless the stamp is zero, else the arrival
time (``time.monotonic()``).

Rejected samples, counted by reason: ``length_mismatch`` (``name`` and ``position`` differ in
length), ``duplicate_name``, ``no_arm_joints`` (none of the profile's joints in the message, e.g.
a wheel or gripper message on a shared ``/joint_states``), ``non_finite`` (NaN/inf in a joint the
profile reads), ``out_of_range``, ``too_large`` (over :data:`b2h_robot.ros2.node.MAX_SAMPLE_BYTES` serialized:
refused before it is decoded, which would hold the loop), ``undecodable`` and ``invalid_stamp`` (a header
stamp with ``nanosec`` of 1e9 or more, which ROS forbids).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from b2h_robot.common.uri import UriError, parse_uri, uri_value_errors
from b2h_robot.ros2.endpoint import NODE_PARAMS, Ros2Endpoint, node_kwargs
from b2h_robot.sources.arm_profile import load_arm_profile
from b2h_robot.sources.base import ArmFrame, Source, angle_reject_reason

STAMPS = ("header", "arrival")
_PARAMS: dict[str, tuple[type, Any]] = {
    "arm": (str, None),
    "stamp": (str, "header"),
    **NODE_PARAMS,
}


class Ros2Source(Ros2Endpoint, Source):
    """Subscribes to a JointState topic and yields canonical arm frames."""

    def __init__(
        self,
        topic: str,
        arm: str,
        *,
        domain_id: int | str | None = None,
        qos: str = "default",
        node_name: str = "b2h_robot",
        namespace: str = "/",
        stamp: str = "header",
        discovery: bool = True,
        distro: str | None = None,
    ) -> None:
        super().__init__()
        from b2h_robot.ros2 import qos as _dds_qos  # noqa: F401 - needs cyclonedds: fail here with the extra's name

        self.profile = load_arm_profile(arm)
        self._setup_endpoint(topic, domain_id=domain_id, qos=qos, node_name=node_name, namespace=namespace,
                             discovery=discovery, distro=distro)  # fmt: skip
        self.stamp = self._check_stamp(stamp, STAMPS)
        self._arm_joints = frozenset(self.profile.robot_joints)
        self._state = self.profile.initial_state()
        self._node = None
        self._sub = None

    def input_paths(self) -> list[tuple[str, Path]]:
        path = self.profile.source_path
        return [] if path is None else [("the source's arm profile (arm=)", path)]

    def open(self) -> None:
        if self._node is not None:
            return
        from b2h_robot.ros2.msgs import JointState

        self._node = self._new_node()
        try:
            self._sub = self._node.create_subscription(self.topic, JointState, self.qos)
        except Exception:
            self.close()
            raise

    @property
    def subscription(self):
        """The :class:`b2h_robot.ros2.node.Subscription`, after ``open()``."""
        return self._sub

    def fileno(self) -> int | None:
        """Readable while JointState samples wait (lets the node loop sleep in ``select``)."""
        return self._sub.fileno() if self._sub is not None else None

    def poll(self) -> list[ArmFrame]:
        if self._sub is None:
            raise RuntimeError(f"{self.name}: poll() before open()")
        frames: list[ArmFrame] = []
        for msg in self._sub.take():
            arrival = time.monotonic()
            self.counters.received += 1
            frame = self._to_frame(msg, arrival)
            if frame is not None:
                self.counters.accepted += 1
                frames.append(frame)
        for reason, n in self._sub.pop_refused().items():  # too large to decode in a tick, or not decodable
            self.counters.received += n
            self.counters.rejected[reason] += n
        return frames

    def _to_frame(self, msg: Any, arrival: float) -> ArmFrame | None:
        joint_names, positions = msg.name, msg.position
        if len(joint_names) != len(positions):
            self.counters.reject("length_mismatch")
            return None
        if len(set(joint_names)) != len(joint_names):
            self.counters.reject("duplicate_name")
            return None
        update = {n: p for n, p in zip(joint_names, positions, strict=True) if n in self._arm_joints}
        if not update:
            self.counters.reject("no_arm_joints")
            return None
        for v in update.values():
            why = angle_reject_reason(v)
            if why is not None:
                self.counters.reject(why)  # the joint state keeps its last good values
                return None
        stamp = msg.header.stamp
        if stamp.nanosec >= 1_000_000_000:  # builtin_interfaces/Time: nanosec in [0, 1e9); a sender's bug
            self.counters.reject("invalid_stamp")
            return None
        self._state.update(update)
        if self.stamp == "header" and (stamp.sec != 0 or stamp.nanosec != 0):
            t_s = stamp.sec + stamp.nanosec * 1e-9
        else:
            t_s = arrival
        return ArmFrame(t_s=t_s, arms_aa=self.profile.to_canonical(self._state), t_arrival_s=arrival)

    @property
    def joint_state_rad(self) -> dict[str, float]:
        """The robot joint angles the last accepted frame was composed from."""
        return dict(self._state)

    def close(self) -> None:
        if self._node is not None:
            self._node.close()
        self._node = self._sub = None

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {"topic": self.topic, "domain_id": self.domain_id, "qos": self.qos.name,
                               **self.counters.as_dict()}
        if self._sub is not None:
            out["publishers"] = self._sub.matched_count()
        return out


def from_uri(uri: str) -> Ros2Source:
    """``ros2:TOPIC?arm=PROFILE&...`` -> :class:`Ros2Source` (see the module docstring)."""
    parsed = parse_uri(uri, "ros2", _PARAMS)
    p = parsed.params
    if not parsed.rest:
        raise UriError(f"{uri}: missing topic, e.g. 'ros2:/joint_states?arm=nao'")
    if not p["arm"]:
        raise UriError(f"{uri}: missing parameter 'arm' (the arm profile of the robot), e.g. '?arm=nao'")
    with uri_value_errors(uri):
        return Ros2Source(parsed.rest, p["arm"], stamp=p["stamp"], **node_kwargs(p))
