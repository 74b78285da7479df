"""What the ROS 2 sink and source share: their node URI parameters, the settings they resolve, the node.

Pure Python at import time (``qos`` and ``node``, which need cyclonedds, are imported when used).
"""

from __future__ import annotations

from typing import Any

from b2h_robot.ros2 import names

#: URI query parameters of every ``ros2:`` endpoint -> (type, default); sink and source add their own.
NODE_PARAMS: dict[str, tuple[type, Any]] = {
    "domain": (str, None),
    "qos": (str, "default"),
    "node": (str, "b2h_robot"),
    "ns": (str, "/"),
    "discovery": (bool, True),
    "distro": (str, None),
}


def node_kwargs(params: dict[str, Any]) -> dict[str, Any]:
    """Parsed :data:`NODE_PARAMS` values -> the keyword arguments of :meth:`Ros2Endpoint._setup_endpoint`."""
    return {
        "domain_id": params["domain"],
        "qos": params["qos"],
        "node_name": params["node"],
        "namespace": params["ns"],
        "discovery": params["discovery"],
        "distro": params["distro"],
    }


class Ros2Endpoint:
    """Mixin of a sink or source on one ROS 2 topic: validated names, domain, distro, QoS and its node."""

    def _setup_endpoint(
        self,
        topic: str,
        *,
        domain_id: int | str | None,
        qos: str,
        node_name: str,
        namespace: str,
        discovery: bool,
        distro: str | None,
    ) -> None:
        """Resolve and validate the endpoint's settings; raises ValueError naming the bad one."""
        from b2h_robot.ros2.qos import qos_profile

        self.namespace = names.validate_namespace(namespace)
        self.topic = names.resolve_topic(topic, self.namespace)
        self.node_name = names.validate_node_name(node_name)
        self.domain_id = names.resolve_domain_id(domain_id)
        self.distro = names.resolve_distro(distro)
        self.qos = qos_profile(qos)
        self.discovery = discovery
        self.name = f"ros2:{self.topic}"

    @staticmethod
    def _check_stamp(stamp: str, stamps: tuple[str, ...]) -> str:
        if stamp not in stamps:
            raise ValueError(f"invalid stamp {stamp!r}: expected one of {', '.join(stamps)}")
        return stamp

    def _new_node(self) -> Any:
        """A :class:`b2h_robot.ros2.node.Ros2Node` with this endpoint's node settings."""
        from b2h_robot.ros2.node import Ros2Node

        try:
            return Ros2Node(self.node_name, self.namespace, self.domain_id, discovery=self.discovery,
                            distro=self.distro)  # fmt: skip
        except ValueError as e:  # one discovery layout per process and domain: name this endpoint and its option
            if "ros_discovery_info" not in str(e):
                raise
            raise ValueError(f"{self.name}: option distro={self.distro!r}: {e}; give every ros2: source and sink of "
                             "the run the same distro= (or none: ROS_DISTRO, else jazzy)") from None
