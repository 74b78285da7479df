"""A ROS 2 node over CycloneDDS: publishers and subscriptions on ``rt/`` topics, graph information.

ROS 2 (since Foxy) maps each process's context to one DDS participant and announces the nodes it
hosts, with the GIDs of their readers and writers, on the ``ros_discovery_info`` topic; that is
what ``ros2 node list`` shows.  This module does the same: every :class:`Ros2Node` in a process
shares one participant per domain, and when ``discovery`` is on the participant publishes a
``ParticipantEntitiesInfo`` (reliable, transient local, keep last 1, as ``rmw_cyclonedds_cpp``)
whenever a node's endpoints change.

``Subscription.take()`` never blocks, ``Publisher.publish()`` blocks at most
:data:`b2h_robot.ros2.qos.MAX_BLOCKING_S`.  ``Subscription.fileno()`` gives a pipe that turns
readable when samples wait, for a loop that sleeps in ``select()``; behind it one helper thread
blocks in a DDS waitset (no Python code runs in CycloneDDS's own receive threads).

Call :meth:`Ros2Node.close` when done; the participant is deleted when its last node closes
(:func:`open_participant_count` tells how many are open).
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any

from b2h_robot.ros2 import names
from b2h_robot.ros2.dds_config import loopback_config_xml
from b2h_robot.ros2.msgs import DISCOVERY_TOPIC, discovery_types
from b2h_robot.ros2.qos import DISCOVERY, QosProfile, dds_qos

try:
    from cyclonedds._clayer import ddspy_take
    from cyclonedds.core import (
        DDSException,
        Entity,
        GuardCondition,
        InstanceState,
        ReadCondition,
        SampleState,
        ViewState,
        WaitSet,
    )
    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
except ImportError as exc:  # pragma: no cover - depends on the installed extras
    raise ImportError("ROS 2 support needs cyclonedds: pip install 'b2h-robot[ros2]'") from exc

#: Participant USER_DATA that rmw_cyclonedds_cpp sets (the security enclave of the context).
PARTICIPANT_USER_DATA = b"enclave=/;"
#: The largest serialized sample (bytes) a :class:`Subscription` decodes by default.  Decoding runs in Python, at
#: about 2 us per JointState entry: a 1,000,000-joint message held the node's loop for 2 s.  64 KiB is some 2,000
#: named joints (a humanoid publishes well under 100) and decodes in about 10 ms; larger samples are refused unread.
MAX_SAMPLE_BYTES = 64 * 1024


def _delete_entity(entity: Entity) -> None:
    """Delete a DDS entity now (and, for a participant, all its children) instead of at garbage
    collection; this is what ``Entity.__del__`` does, made explicit and idempotent."""
    ref = getattr(entity, "_ref", None)
    if ref is not None and Entity._entities.get(ref) is entity:
        del Entity._entities[ref]
        entity._delete(ref)


def _gid(entity: Entity, gid_bytes: int) -> list[int]:
    """The rmw GID of an entity: its 16-byte DDS GUID, zero-padded to ``gid_bytes``."""
    raw = entity.guid.bytes
    return list(raw) + [0] * (gid_bytes - len(raw))


@dataclass
class _NodeEntry:
    namespace: str
    name: str
    announce: bool = True  # listed on ros_discovery_info
    readers: list[Any] = field(default_factory=list)
    writers: list[Any] = field(default_factory=list)


class _DomainContext:
    """One participant per (process, domain), shared by every node in the process."""

    def __init__(self, domain_id: int) -> None:
        self.domain_id = domain_id
        # As a ROS 2 node does: ROS_LOCALHOST_ONLY / ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST keep the
        # traffic on loopback, unless CYCLONEDDS_URI says explicitly what to do.
        self.domain = None
        if names.localhost_only() and not os.environ.get("CYCLONEDDS_URI", "").strip():
            self.domain = Domain(domain_id, loopback_config_xml())
        self.participant = DomainParticipant(domain_id, qos=Qos(Policy.Userdata(data=PARTICIPANT_USER_DATA)))
        self.topics: dict[tuple[str, type], Topic] = {}
        self.nodes: list[_NodeEntry] = []
        self.gid_bytes: int | None = None
        self.discovery_writer: DataWriter | None = None

    def topic(self, dds_name: str, msg_type: type) -> Topic:
        key = (dds_name, msg_type)
        if key not in self.topics:
            self.topics[key] = Topic(self.participant, dds_name, msg_type)
        return self.topics[key]

    def enable_discovery(self, gid_bytes: int) -> None:
        if self.gid_bytes is not None and self.gid_bytes != gid_bytes:
            raise ValueError(
                f"ros_discovery_info already uses {self.gid_bytes}-byte GIDs in domain {self.domain_id}; "
                f"a second node asked for {gid_bytes} (one distro per process)"
            )
        if self.discovery_writer is None:
            types = discovery_types(gid_bytes)
            topic = self.topic(DISCOVERY_TOPIC, types.ParticipantEntitiesInfo)
            self.discovery_writer = DataWriter(self.participant, topic, dds_qos(DISCOVERY, max_blocking_s=0.1))
            self.gid_bytes = gid_bytes

    def publish_graph(self) -> None:
        """Announce the nodes of this participant (merged by namespace and name)."""
        if self.discovery_writer is None or self.gid_bytes is None:
            return
        types = discovery_types(self.gid_bytes)
        merged: dict[tuple[str, str], tuple[list, list]] = {}
        for node in self.nodes:
            if not node.announce:
                continue
            readers, writers = merged.setdefault((node.namespace, node.name), ([], []))
            readers.extend(node.readers)
            writers.extend(node.writers)
        infos = [
            types.NodeEntitiesInfo(
                node_namespace=ns,
                node_name=name,
                reader_gid_seq=[types.Gid(data=_gid(r, self.gid_bytes)) for r in readers],
                writer_gid_seq=[types.Gid(data=_gid(w, self.gid_bytes)) for w in writers],
            )
            for (ns, name), (readers, writers) in merged.items()
        ]
        msg = types.ParticipantEntitiesInfo(
            gid=types.Gid(data=_gid(self.participant, self.gid_bytes)), node_entities_info_seq=infos
        )
        self.discovery_writer.write(msg)

    def close(self) -> None:
        _delete_entity(self.participant)  # deletes topics, readers and writers with it
        if self.domain is not None:
            _delete_entity(self.domain)
        self.topics.clear()
        self.discovery_writer = None


_lock = threading.RLock()
_contexts: dict[int, _DomainContext] = {}


def open_participant_count() -> int:
    """How many DDS participants this process holds open through :class:`Ros2Node`."""
    with _lock:
        return len(_contexts)


class _Wakeup:
    """A pipe that turns readable when a reader holds unread samples.

    A helper thread blocks in a DDS waitset on the reader's "not read" condition (the ctypes call
    releases the GIL), writes one byte, and waits until :meth:`rearm` (called after each take)
    before watching again; a guard condition wakes it for :meth:`close`.
    """

    def __init__(self, participant: DomainParticipant, reader: DataReader) -> None:
        self._r, self._w = os.pipe()
        os.set_blocking(self._r, False)
        os.set_blocking(self._w, False)
        self._waitset = WaitSet(participant)
        self._cond = ReadCondition(reader, SampleState.NotRead | ViewState.Any | InstanceState.Any)
        self._guard = GuardCondition(participant)
        self._waitset.attach(self._cond)
        self._waitset.attach(self._guard)
        self._armed = threading.Event()
        self._armed.set()
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="ros2-wakeup", daemon=True)
        self._thread.start()

    def fileno(self) -> int:
        return self._r

    def _run(self) -> None:
        while True:
            self._armed.wait()
            if self._closed:
                return
            if self._waitset.wait(1_000_000_000) > 0 and not self._closed:
                self._armed.clear()
                try:
                    os.write(self._w, b"\0")
                except BlockingIOError:
                    pass

    def rearm(self) -> None:
        try:
            while os.read(self._r, 4096):
                pass
        except BlockingIOError:
            pass
        self._armed.set()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._guard.set(True)
        self._armed.set()
        self._thread.join(timeout=5.0)
        for e in (self._cond, self._guard, self._waitset):
            _delete_entity(e)
        os.close(self._r)
        os.close(self._w)


class _Endpoint:
    """What publishers and subscriptions share: the node, the ROS topic, the QoS, matching, closing."""

    def __init__(self, node: Ros2Node, topic: str, profile: QosProfile) -> None:
        self._node = node
        self.topic = topic
        self.profile = profile

    def matched_count(self) -> int:
        raise NotImplementedError

    def wait_for_match(self, count: int = 1, timeout_s: float = 5.0) -> bool:
        deadline = time.monotonic() + timeout_s
        while self.matched_count() < count:
            if time.monotonic() > deadline:
                return False
            time.sleep(0.005)
        return True

    def close(self) -> None:
        self._node._remove(self)


class Publisher(_Endpoint):
    """A ROS 2 publisher: one DDS writer on ``rt/<topic>``."""

    def __init__(self, node: Ros2Node, writer: DataWriter, topic: str, profile: QosProfile) -> None:
        super().__init__(node, topic, profile)
        self.writer = writer
        self.published = 0
        self.dropped = 0

    def publish(self, msg: Any) -> bool:
        """Write one sample; False (and counted in ``dropped``) if a reliable writer timed out."""
        try:
            self.writer.write(msg)
        except DDSException:
            self.dropped += 1
            return False
        self.published += 1
        return True

    def matched_count(self) -> int:
        return len(self.writer.get_matched_subscriptions())


class Subscription(_Endpoint):
    """A ROS 2 subscription: one DDS reader on ``rt/<topic>``; ``take()`` never blocks."""

    def __init__(
        self, node: Ros2Node, reader: DataReader, topic: str, profile: QosProfile,
        max_sample_bytes: int = MAX_SAMPLE_BYTES,
    ) -> None:  # fmt: skip
        super().__init__(node, topic, profile)
        self.reader = reader
        self.max_sample_bytes = max_sample_bytes
        #: Samples taken but not returned since the last :meth:`pop_refused`, by reason: ``too_large`` (over
        #: ``max_sample_bytes`` serialized, not decoded) and ``undecodable`` (the bytes do not decode as the type).
        self.refused: dict[str, int] = {}
        self._waitset: WaitSet | None = None
        self._wakeup: _Wakeup | None = None

    def fileno(self) -> int:
        """A descriptor that is readable while samples wait to be taken (for ``select``)."""
        if self._wakeup is None:
            self._wakeup = _Wakeup(self._node._ctx.participant, self.reader)
        return self._wakeup.fileno()

    def take(self, batch: int = 64) -> list[Any]:
        """All samples received since the last call, oldest first (each has ``.sample_info``);
        the reader's history (the QoS depth) bounds how many wait between calls."""
        out: list[Any] = []
        data_type = self.reader._topic.data_type
        mask = SampleState.Any | ViewState.Any | InstanceState.Any
        while True:
            # DataReader.take, with the size checked before the (Python) decoding rather than after
            got = ddspy_take(self.reader._ref, mask, batch)
            if isinstance(got, int):
                raise DDSException(got, f"Occurred while taking data in {self.reader!r}")
            for data, info in got:
                if not info.valid_data:
                    continue
                if len(data) > self.max_sample_bytes:
                    self.refused["too_large"] = self.refused.get("too_large", 0) + 1
                    continue
                try:
                    sample = data_type.deserialize(data)
                except Exception:  # noqa: BLE001 - bytes from the network: any decoding failure refuses the sample
                    self.refused["undecodable"] = self.refused.get("undecodable", 0) + 1
                    continue
                sample.sample_info = info
                out.append(sample)
            if len(got) < batch:
                if self._wakeup is not None:
                    self._wakeup.rearm()
                return out

    def pop_refused(self) -> dict[str, int]:
        """The samples :meth:`take` refused since the last call, by reason (and reset the count)."""
        out, self.refused = self.refused, {}
        return out

    def wait_for_data(self, timeout_s: float) -> bool:
        """Block until a sample is available (for tools and benchmarks, not for the node loop)."""
        if self._waitset is None:
            self._waitset = WaitSet(self._node._ctx.participant)
            mask = SampleState.NotRead | ViewState.Any | InstanceState.Any
            self._waitset.attach(ReadCondition(self.reader, mask))
        return self._waitset.wait(int(timeout_s * 1e9)) > 0

    def matched_count(self) -> int:
        return len(self.reader.get_matched_publications())


class Ros2Node:
    """A ROS 2 node named ``namespace/name`` in a ROS domain, with no ROS installation.

    ``domain_id``: None reads ``ROS_DOMAIN_ID`` (default 0).  With ``ROS_LOCALHOST_ONLY=1`` or
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and no ``CYCLONEDDS_URI``, traffic stays on loopback.
    ``discovery``: announce the node on ``ros_discovery_info`` so ``ros2 node list`` shows it;
    ``distro`` picks the GID layout of that message (None reads ``ROS_DISTRO``, default Jazzy;
    Humble and older use 24-byte GIDs).
    """

    def __init__(
        self,
        name: str = "b2h_robot",
        namespace: str = "/",
        domain_id: int | str | None = None,
        *,
        discovery: bool = True,
        distro: str | None = None,
    ) -> None:
        self.name = names.validate_node_name(name)
        self.namespace = names.validate_namespace(namespace)
        self.domain_id = names.resolve_domain_id(domain_id)
        self.distro = names.resolve_distro(distro)
        self.discovery = bool(discovery)
        self._entry = _NodeEntry(self.namespace, self.name, announce=self.discovery)
        self._endpoints: list[Publisher | Subscription] = []
        self._closed = False
        with _lock:
            ctx = _contexts.get(self.domain_id)
            created = ctx is None
            if created:
                ctx = _DomainContext(self.domain_id)
            try:
                if self.discovery:
                    ctx.enable_discovery(names.GID_BYTES_BY_DISTRO[self.distro])
            except Exception:
                if created:
                    ctx.close()
                raise
            _contexts[self.domain_id] = ctx
            ctx.nodes.append(self._entry)
            self._ctx = ctx
            ctx.publish_graph()

    @property
    def participant(self) -> DomainParticipant:
        return self._ctx.participant

    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError(f"ROS 2 node {self.namespace.rstrip('/')}/{self.name} is closed")

    def create_publisher(self, topic: str, msg_type: type, profile: QosProfile) -> Publisher:
        """A publisher on ROS topic ``topic`` (relative names resolve under the node's namespace)."""
        return self._create_endpoint(Publisher, topic, msg_type, profile)

    def create_subscription(self, topic: str, msg_type: type, profile: QosProfile) -> Subscription:
        """A subscription on ROS topic ``topic`` (relative names resolve under the node's namespace)."""
        return self._create_endpoint(Subscription, topic, msg_type, profile)

    def _create_endpoint(self, kind: type, topic: str, msg_type: type, profile: QosProfile) -> Any:
        """One DDS writer (``kind`` Publisher) or reader (Subscription) on ``rt/<topic>``, listed in the graph."""
        with _lock:
            self._check_open()
            full = names.resolve_topic(topic, self.namespace)
            dds_topic = self._ctx.topic(names.ROS_TOPIC_PREFIX + full, msg_type)
            writes = kind is Publisher
            dds_cls, graph = (DataWriter, self._entry.writers) if writes else (DataReader, self._entry.readers)
            entity = dds_cls(self._ctx.participant, dds_topic, dds_qos(profile))
            endpoint = kind(self, entity, full, profile)
            self._endpoints.append(endpoint)
            graph.append(entity)
            self._ctx.publish_graph()
            return endpoint

    def _remove(self, endpoint: Publisher | Subscription) -> None:
        with _lock:
            if endpoint not in self._endpoints:
                return
            self._endpoints.remove(endpoint)
            if isinstance(endpoint, Publisher):
                self._entry.writers.remove(endpoint.writer)
                _delete_entity(endpoint.writer)
            else:
                self._entry.readers.remove(endpoint.reader)
                if endpoint._wakeup is not None:
                    endpoint._wakeup.close()
                if endpoint._waitset is not None:
                    _delete_entity(endpoint._waitset)
                _delete_entity(endpoint.reader)
            if not self._closed:
                self._ctx.publish_graph()

    def close(self) -> None:
        """Delete this node's endpoints; the participant goes with the process's last node."""
        with _lock:
            if self._closed:
                return
            self._closed = True
            for endpoint in list(self._endpoints):
                self._remove(endpoint)
            ctx = self._ctx
            ctx.nodes.remove(self._entry)
            if ctx.nodes:
                ctx.publish_graph()
            else:
                ctx.close()
                del _contexts[self.domain_id]

    def __enter__(self) -> Ros2Node:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
