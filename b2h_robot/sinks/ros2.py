"""ROS 2 sink: the robot hand's commanded joints as ``sensor_msgs/msg/JointState`` over DDS.

URI: ``ros2:TOPIC?hand=PROFILE[&domain=N][&qos=default|sensor][&human=TOPIC2][&node=NAME][&ns=NS]
[&frame_id=ID][&stamp=node|wall][&discovery=1|0][&distro=humble|jazzy|...]``, for example
``ros2:/hand_cmd?hand=leap_right`` or ``ros2:hand_cmd?hand=leap_left&ns=/robot2&domain=7``.

Per frame the sink publishes one JointState on ``TOPIC`` (DDS topic ``rt/<topic>``) with the hand
profile's joint names and ``NodeFrame.robot[hand].q_rad`` (rad, already through the safety stage),
``velocity``/``effort`` empty, and a header stamp from the node clock (``stamp=node``: the command's
``t_s``, seconds since the node started, the time its safety stage capped it at; the human hands carry the
pose's ``NodeFrame.t_s``) or from the wall clock at publish time (``stamp=wall``,
seconds since the Unix epoch, as ROS time).  With ``human=TOPIC2`` it also publishes the predicted
human hands on ``TOPIC2``: 96 entries named ``<side>_<joint>_<rx|ry|rz>`` (left then right, joints
in ``HAND_JOINTS`` order, each the canonical axis-angle vector's components, rad).

Relative topic names resolve under ``ns``.  ``domain`` defaults to ``ROS_DOMAIN_ID`` (else 0).
The DDS transport is configured as for any CycloneDDS program, by ``CYCLONEDDS_URI``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from b2h_robot.common.uri import UriError, parse_uri, uri_value_errors
from b2h_robot.profiles import load_hand_profile
from b2h_robot.ros2 import names
from b2h_robot.ros2.endpoint import NODE_PARAMS, Ros2Endpoint, node_kwargs
from b2h_robot.sinks.base import NodeFrame, Sink
from b2h_robot.skeleton.joints import HAND_JOINTS, HANDS

STAMPS = ("node", "wall")
#: The longest the move to the rest pose at shutdown may take, s (as the servo sinks' ``rest_duration_s``): a hand
#: with slow caps far from rest stops short of it, within its caps, rather than holding the shutdown longer.
REST_DURATION_S = 3.0
_PARAMS: dict[str, tuple[type, Any]] = {
    "hand": (str, None),
    "human": (str, None),
    "frame_id": (str, ""),
    "stamp": (str, "node"),
    **NODE_PARAMS,
}

#: Joint names of the human-hands topic: ``left_wrist_rx`` ... ``right_thumb3_rz`` (96 entries).
HUMAN_JOINT_NAMES: tuple[str, ...] = tuple(
    f"{side}_{joint}_{axis}" for side in HANDS for joint in HAND_JOINTS for axis in ("rx", "ry", "rz")
)


class Ros2Sink(Ros2Endpoint, Sink):
    """Publishes a hand's commands (and optionally the human hands) as ROS 2 JointState."""

    def __init__(
        self,
        topic: str,
        hand: str,
        *,
        domain_id: int | str | None = None,
        qos: str = "default",
        human_topic: str | None = None,
        node_name: str = "b2h_robot",
        namespace: str = "/",
        frame_id: str = "",
        stamp: str = "node",
        discovery: bool = True,
        distro: str | None = None,
    ) -> None:
        from b2h_robot.ros2 import qos as _dds_qos  # noqa: F401 - needs cyclonedds: fail here with the extra's name

        self.profile = load_hand_profile(hand)
        self.hand = self.profile.name
        self._setup_endpoint(topic, domain_id=domain_id, qos=qos, node_name=node_name, namespace=namespace,
                             discovery=discovery, distro=distro)  # fmt: skip
        self.human_topic = names.resolve_topic(human_topic, self.namespace) if human_topic else None
        if self.human_topic == self.topic:
            raise ValueError(
                f"human={human_topic!r} is the hand command topic {self.topic}: the 96 human-hand entries would reach "
                "the robot's controller between its commands; give the human hands a topic of their own"
            )
        self.stamp = self._check_stamp(stamp, STAMPS)
        self.frame_id = frame_id
        self._node = None
        self._pub = None
        self._human_pub = None
        self._last_pub = self._last_human_pub = None
        self._last_t_s = 0.0
        self.frames_without_command = 0
        self.rest_commands = 0  # JointStates published by go_rest
        self._q_last: np.ndarray | None = None  # the last published command (go_rest ramps from it)
        self._rate_hz = 60.0  # the node's tick rate (set_rate): go_rest publishes at it

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self._node is not None:
            return
        from b2h_robot.ros2.msgs import JointState

        self._node = self._new_node()
        try:
            self._pub = self._node.create_publisher(self.topic, JointState, self.qos)
            if self.human_topic:
                self._human_pub = self._node.create_publisher(self.human_topic, JointState, self.qos)
        except Exception:
            self.close()
            raise

    @property
    def publisher(self):
        """The hand-command publisher (a :class:`b2h_robot.ros2.node.Publisher`), after ``open()``."""
        return self._pub

    @property
    def human_publisher(self):
        return self._human_pub

    def _stamp_s(self, t_s: float) -> float:
        return t_s if self.stamp == "node" else time.time()

    def write(self, frame: NodeFrame) -> None:
        if self._pub is None:
            raise RuntimeError(f"{self.name}: write() before open()")
        from b2h_robot.ros2.msgs import joint_state

        stamp_s = self._stamp_s(frame.t_s)
        cmd = frame.robot.get(self.hand)
        if cmd is None:
            self.frames_without_command += 1
        else:
            if tuple(cmd.joint_names) != self.profile.joint_names:
                raise ValueError(
                    f"{self.name}: command joints {tuple(cmd.joint_names)} differ from profile "
                    f"{self.hand} joints {self.profile.joint_names}"
                )
            # The command's own time (the one its safety stage capped the step with), not the pose's frame.t_s,
            # which follows the source's rate: stamped with that, a step within the caps read as up to 2x faster.
            self._last_t_s = cmd.t_s
            self._pub.publish(joint_state(self.profile.joint_names, cmd.q_rad, self._stamp_s(cmd.t_s), self.frame_id))
            self._q_last = np.array(cmd.q_rad, dtype=np.float64)
        if self._human_pub is not None:
            hands = np.asarray(frame.hands_aa, dtype=np.float64).reshape(-1)
            if hands.shape != (len(HUMAN_JOINT_NAMES),):
                raise ValueError(f"{self.name}: hands_aa must be (2, 16, 3), got {np.shape(frame.hands_aa)}")
            self._human_pub.publish(joint_state(HUMAN_JOINT_NAMES, hands, stamp_s, self.frame_id))

    def set_rate(self, rate_hz: float) -> None:
        self._rate_hz = float(rate_hz)

    def go_rest(self) -> None:
        """Move the hand to the profile's rest pose within its velocity caps: from the last published command, one
        JointState per tick at the node's rate, through the safety stage (the hand's limits and caps), for at most
        :data:`REST_DURATION_S`.  Blocks while it publishes.  Nothing is published when no command was: the node
        never moved the hand, and a rest target from an unknown pose could be a jump."""
        if self._pub is None or self._q_last is None:
            return
        from b2h_robot.retarget.safety import SafetyStage
        from b2h_robot.ros2.msgs import joint_state

        prof = self.profile
        dt_s = 1.0 / self._rate_hz
        need_s = float(np.max(np.abs(prof.rest_rad - self._q_last) / prof.velocity_cap_rad_s))
        n = max(1, math.ceil(min(need_s, REST_DURATION_S) / dt_s))
        stage = SafetyStage(prof)
        stage.start_from(self._q_last, 0.0)
        t0 = time.monotonic()
        for k in range(1, n + 1):
            q = stage.apply(prof.rest_rad, k * dt_s)
            self._pub.publish(joint_state(prof.joint_names, q, self._stamp_s(self._last_t_s + k * dt_s), self.frame_id))
            self.rest_commands += 1
            if np.array_equal(q, prof.rest_rad):
                break
            time.sleep(max(0.0, t0 + k * dt_s - time.monotonic()))

    def close(self) -> None:
        if self._node is not None:
            self._node.close()
        self._last_pub = self._pub or self._last_pub
        self._last_human_pub = self._human_pub or self._last_human_pub
        self._node = self._pub = self._human_pub = None

    def metrics(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "topic": self.topic,
            "dds_topic": names.ROS_TOPIC_PREFIX + self.topic,
            "domain_id": self.domain_id,
            "qos": self.qos.name,
            "frames_without_command": self.frames_without_command,
            "rest_commands": self.rest_commands,
        }
        pub, human = self._pub or self._last_pub, self._human_pub or self._last_human_pub
        if pub is not None:  # counts survive close(), so the node's final metrics have them
            out.update(published=pub.published, dropped=pub.dropped)
        if self._pub is not None:
            out["subscribers"] = self._pub.matched_count()
        if human is not None:
            out.update(human_topic=self.human_topic, human_published=human.published, human_dropped=human.dropped)
        return out


def from_uri(uri: str) -> Ros2Sink:
    """``ros2:TOPIC?hand=PROFILE&...`` -> :class:`Ros2Sink` (see the module docstring)."""
    parsed = parse_uri(uri, "ros2", _PARAMS)
    p = parsed.params
    if not parsed.rest:
        raise UriError(f"{uri}: missing topic, e.g. 'ros2:/hand_cmd?hand=leap_right'")
    if not p["hand"]:
        raise UriError(f"{uri}: missing parameter 'hand' (the hand profile to command), e.g. '?hand=leap_right'")
    with uri_value_errors(uri):
        return Ros2Sink(
            parsed.rest, p["hand"], human_topic=p["human"], frame_id=p["frame_id"], stamp=p["stamp"], **node_kwargs(p)
        )
