"""A bound, non-blocking UDP socket that drains what arrived, bounding datagram size and count, and the
base of the sources that read one (``udp://``, ``vmc://``)."""

from __future__ import annotations

import socket
import time

from b2h_robot.sources.base import Source

__all__ = [
    "UdpReceiver", "UdpSource", "DEFAULT_MAX_DATAGRAM_BYTES", "DEFAULT_MAX_DATAGRAMS_PER_POLL", "MAX_UDP_PAYLOAD_BYTES",
]

DEFAULT_MAX_DATAGRAM_BYTES = 16384
DEFAULT_MAX_DATAGRAMS_PER_POLL = 2048
#: the largest payload of a UDP datagram over IPv4 (65535 less the IP and UDP headers)
MAX_UDP_PAYLOAD_BYTES = 65507


class UdpReceiver:
    """``recv_all()`` returns ``[(payload, arrival_s)]``; oversized datagrams come back as ``None`` payloads."""

    def __init__(
        self,
        host: str,
        port: int,
        *,
        max_datagram_bytes: int = DEFAULT_MAX_DATAGRAM_BYTES,
        max_datagrams_per_poll: int = DEFAULT_MAX_DATAGRAMS_PER_POLL,
        rcvbuf_bytes: int = 1 << 20,
    ) -> None:
        if not 16 <= max_datagram_bytes <= MAX_UDP_PAYLOAD_BYTES:
            raise ValueError(f"max_datagram_bytes must be 16 to {MAX_UDP_PAYLOAD_BYTES} (the largest UDP payload), "
                             f"got {max_datagram_bytes}")  # fmt: skip
        if max_datagrams_per_poll < 1:
            raise ValueError(f"max_datagrams_per_poll must be >= 1, got {max_datagrams_per_poll}")
        self.host, self.port = host, port
        self.max_datagram_bytes = max_datagram_bytes
        self.max_datagrams_per_poll = max_datagrams_per_poll
        self._rcvbuf = rcvbuf_bytes
        self._sock: socket.socket | None = None

    def open(self) -> None:
        if self._sock is not None:
            return
        family = socket.AF_INET6 if ":" in self.host else socket.AF_INET
        sock = socket.socket(family, socket.SOCK_DGRAM)
        try:  # no SO_REUSEADDR: on Linux it would let a second node bind the same UDP port and steal datagrams
            try:
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self._rcvbuf)
            except OSError:
                pass
            sock.bind((self.host, self.port))
        except OSError as e:
            sock.close()
            raise OSError(f"cannot bind UDP {self.host}:{self.port}: {e}") from None
        sock.setblocking(False)
        self._sock = sock
        self.port = sock.getsockname()[1]

    @property
    def address(self) -> tuple[str, int]:
        return self.host, self.port

    def fileno(self) -> int | None:
        return None if self._sock is None else self._sock.fileno()

    def recv_all(self) -> list[tuple[bytes | None, float]]:
        if self._sock is None:
            raise RuntimeError("UdpReceiver.recv_all() before open()")
        out: list[tuple[bytes | None, float]] = []
        limit = self.max_datagram_bytes
        for _ in range(self.max_datagrams_per_poll):
            try:
                data = self._sock.recv(limit + 1)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP errors reported on the socket; nothing to read
                break
            now = time.monotonic()
            out.append((None if len(data) > limit else data, now))
        return out

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


class UdpSource(Source):
    """A source fed by one :class:`UdpReceiver`, named ``<scheme>://HOST:PORT`` (the bound port once open)."""

    scheme = "udp"

    def __init__(self, host: str, port: int, *, max_datagram_bytes: int = DEFAULT_MAX_DATAGRAM_BYTES) -> None:
        super().__init__()
        self._rx = UdpReceiver(host, port, max_datagram_bytes=max_datagram_bytes)
        self.name = f"{self.scheme}://{host}:{port}"

    def open(self) -> None:
        self._rx.open()
        self.name = f"{self.scheme}://{self._rx.host}:{self._rx.port}"

    @property
    def address(self) -> tuple[str, int]:
        """The bound (host, port); the port is the real one when 0 was asked for."""
        return self._rx.address

    def fileno(self) -> int | None:
        return self._rx.fileno()

    def close(self) -> None:
        self._rx.close()
