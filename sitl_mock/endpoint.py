"""The MAVLink wire: TCP servers (one client per port, as SITL), UDP outputs and UDP servers.

Each link has its own pymavlink MAVLink 2 (ardupilotmega) parser and encoder, so sequence
numbers and parse state are per link, its own message intervals (sim seconds) and its own delay
lines for the latency fault. Frames are lost whole with probability `loss` both ways. Corrupt
or unknown frames are counted and ignored; nothing a client sends can crash the mock.

Connection strings: `tcp:HOST:PORT` (a server; port 0 picks a free one), `udp:HOST:PORT` as an
output (`--out`: stream to a ground station there and accept its replies) or as a server
(`--listen`: bind there, answer whoever sent last).
"""

from __future__ import annotations

import errno
import logging
import select
import socket

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from sitl_mock.faults import DelayLine, lose

log = logging.getLogger(__name__)
MAX_PENDING_BYTES = 1 << 20


class EndpointError(ValueError):
    """A connection string that cannot be used (bad syntax, address in use)."""


class _Capture:
    """File-like sink pymavlink writes encoded frames into."""

    def __init__(self) -> None:
        self.chunks: list[bytes] = []

    def write(self, data: bytes) -> None:
        self.chunks.append(bytes(data))

    def take(self) -> bytes:
        data = b"".join(self.chunks)
        self.chunks.clear()
        return data


def parse_address(spec: str) -> tuple[str, str, int]:
    """`tcp:HOST:PORT` / `udp:HOST:PORT` -> (kind, host, port); raises EndpointError."""
    parts = spec.split(":")
    if len(parts) != 3 or parts[0] not in ("tcp", "udp"):
        raise EndpointError(f"bad link '{spec}': expected tcp:HOST:PORT or udp:HOST:PORT")
    try:
        port = int(parts[2])
    except ValueError:
        raise EndpointError(f"bad port in '{spec}'") from None
    if not 0 <= port <= 65535:
        raise EndpointError(f"port out of range in '{spec}'")
    return parts[0], parts[1], port


class Link:
    """One MAVLink channel with its own codec, stream intervals and delay lines."""

    def __init__(self, name: str, sysid: int, compid: int = 1):
        self.name = name
        self._capture = _Capture()
        self.mav = mavlink.MAVLink(self._capture, srcSystem=sysid, srcComponent=compid)
        self.mav.robust_parsing = True
        self.intervals: dict[str, float | None] = {}
        self.next_due: dict[str, float] = {}
        self.out_delay = DelayLine()
        self.in_delay = DelayLine()
        self.bad_frames = 0
        self.frames_in = 0
        self.lost_in = 0
        self.lost_out = 0
        self.generation = 0   # bumped each time the peer changes (streams reset)

    # transport hooks ---------------------------------------------------------------------
    def connected(self) -> bool:
        """True when a peer can hear us."""
        raise NotImplementedError

    def sockets(self) -> list[socket.socket]:
        """Sockets to watch for input."""
        raise NotImplementedError

    def on_readable(self, sock: socket.socket) -> bytes:
        """Read what arrived on `sock` (accepting a client if it is a listener)."""
        raise NotImplementedError

    def write(self, data: bytes) -> None:
        """Send raw bytes to the peer (dropped when nobody is there)."""
        raise NotImplementedError

    def flush(self) -> None:
        """Push out bytes a busy socket left pending."""

    def wants_write(self) -> list[socket.socket]:
        """Sockets with pending output."""
        return []

    def drop(self) -> None:
        """Hang up on the peer (reboot fault)."""

    def close(self) -> None:
        """Release every socket."""

    @property
    def address(self) -> str:
        """The link as a connection string with the real bound port."""
        return self.name

    # codec -------------------------------------------------------------------------------
    def encode(self, msg) -> bytes:
        """Encode one message as a MAVLink 2 frame with this link's sequence number."""
        self.mav.send(msg)
        return self._capture.take()

    def decode(self, data: bytes) -> list:
        """Parse bytes into messages; corrupt and unknown frames are counted and dropped."""
        out = []
        try:
            msgs = self.mav.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - a client must never crash the mock
            self.bad_frames += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return out
        for m in msgs:
            kind = m.get_type()
            if kind == "BAD_DATA" or kind.startswith("UNKNOWN"):
                self.bad_frames += 1
                continue
            self.frames_in += 1
            out.append(m)
        return out

    def reset_streams(self, defaults: dict[str, float | None]) -> None:
        """Back to the default message intervals (a new peer, or a reboot)."""
        self.intervals = dict(defaults)
        self.next_due = {}


class TcpServerLink(Link):
    """A TCP server port serving one client at a time (the next waits in the backlog)."""

    def __init__(self, host: str, port: int, sysid: int):
        super().__init__(f"tcp:{host}:{port}", sysid)
        self.host = host
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((host, port))
        except OSError as exc:
            self.listener.close()
            raise EndpointError(f"cannot listen on tcp:{host}:{port}: {exc.strerror}") from None
        self.listener.listen(4)
        self.listener.setblocking(False)
        self.port = self.listener.getsockname()[1]
        self.client: socket.socket | None = None
        self.pending = bytearray()
        self.accepting = True

    @property
    def address(self) -> str:
        return f"tcp:{self.host}:{self.port}"

    def connected(self) -> bool:
        return self.client is not None

    def sockets(self) -> list[socket.socket]:
        if self.client is not None:
            return [self.client]
        return [self.listener] if self.accepting else []

    def on_readable(self, sock: socket.socket) -> bytes:
        if sock is self.listener:
            try:
                client, _addr = self.listener.accept()
            except OSError:
                return b""
            client.setblocking(False)
            client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.client = client
            self.generation += 1
            self.mav.buf = bytearray()
            self.mav.buf_index = 0
            return b""
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError:
            data = b""
        if not data:
            self.drop()
        return data

    def write(self, data: bytes) -> None:
        if self.client is None:
            return
        if len(self.pending) > MAX_PENDING_BYTES:
            return   # the client is not reading; drop rather than grow without bound
        self.pending += data     # flushed once per loop (Wire.poll): one syscall, not one a frame

    def flush(self) -> None:
        if self.client is None or not self.pending:
            return
        try:
            sent = self.client.send(self.pending)
            del self.pending[:sent]
        except (BlockingIOError, InterruptedError):
            pass
        except OSError as exc:
            if exc.errno not in (errno.EAGAIN, errno.EWOULDBLOCK):
                self.drop()

    def wants_write(self) -> list[socket.socket]:
        return [self.client] if self.client is not None and self.pending else []

    def drop(self) -> None:
        if self.client is not None:
            try:
                self.client.close()
            except OSError:
                pass
        self.client = None
        self.pending.clear()
        self.out_delay.clear()
        self.in_delay.clear()

    def close(self) -> None:
        self.drop()
        self.listener.close()


class UdpLink(Link):
    """UDP: an output to a fixed ground station (`--out`), or a server answering its last sender."""

    def __init__(self, host: str, port: int, sysid: int, server: bool):
        super().__init__(f"udp:{host}:{port}", sysid)
        self.server = server
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        try:
            if server:
                self.sock.bind((host, port))
                self.peer = None
            else:
                self.sock.bind(("0.0.0.0" if host not in ("127.0.0.1", "localhost") else host, 0))
                self.peer = (host, port)
        except OSError as exc:
            self.sock.close()
            raise EndpointError(f"cannot open udp:{host}:{port}: {exc.strerror}") from None
        self.host = host
        self.port = self.sock.getsockname()[1] if server else port
        self.paused = False

    @property
    def address(self) -> str:
        return f"udp:{self.host}:{self.port}"

    def connected(self) -> bool:
        return self.peer is not None and not self.paused

    def sockets(self) -> list[socket.socket]:
        return [self.sock]

    def on_readable(self, sock: socket.socket) -> bytes:
        try:
            data, addr = sock.recvfrom(65536)
        except OSError:
            return b""
        if self.paused:
            return b""
        if self.server and addr != self.peer:
            self.peer = addr
            self.generation += 1
        return data

    def write(self, data: bytes) -> None:
        if self.peer is None or self.paused:
            return
        try:
            self.sock.sendto(data, self.peer)
        except OSError:
            pass   # nobody listening (ICMP refused) is normal for UDP

    def drop(self) -> None:
        self.out_delay.clear()
        self.in_delay.clear()
        if self.server:
            self.peer = None

    def close(self) -> None:
        self.sock.close()


def open_links(listen: list[str], out: list[str], sysid: int) -> list[Link]:
    """Open every link named on the command line; raises EndpointError (closing what opened)."""
    links: list[Link] = []
    try:
        for spec in listen:
            kind, host, port = parse_address(spec)
            links.append(TcpServerLink(host, port, sysid) if kind == "tcp"
                         else UdpLink(host, port, sysid, server=True))
        for spec in out:
            kind, host, port = parse_address(spec)
            if kind != "udp":
                raise EndpointError(f"--out '{spec}': only udp:HOST:PORT outputs are supported")
            links.append(UdpLink(host, port, sysid, server=False))
    except EndpointError:
        for link in links:
            link.close()
        raise
    return links


class Wire:
    """All links together: lossy, delayed send and receive on sim time."""

    def __init__(self, links: list[Link], loss: float, latency_s: float,
                 rng: np.random.Generator):
        self.links = links
        self.loss = loss
        self.latency_s = latency_s
        self.rng = rng

    def send(self, link: Link, msg, now_s: float) -> None:
        """Encode and send `msg` on `link` (after the latency, unless the frame is lost)."""
        if not link.connected():
            return
        data = link.encode(msg)
        if lose(self.rng, self.loss):
            link.lost_out += 1
            return
        if self.latency_s > 0:
            link.out_delay.put(now_s + self.latency_s, data)
        else:
            link.write(data)

    def broadcast(self, msg, now_s: float) -> None:
        """Send `msg` on every connected link."""
        for link in self.links:
            self.send(link, msg, now_s)

    def poll(self, timeout_s: float, now_s: float) -> list[tuple[Link, object]]:
        """Wait up to timeout_s (wall) for input; return the (link, message) pairs now due."""
        readers: dict[socket.socket, Link] = {}
        writers: list[socket.socket] = []
        for link in self.links:
            link.flush()
        for link in self.links:
            for s in link.sockets():
                readers[s] = link
            writers += link.wants_write()
        try:
            r, w, _x = select.select(list(readers), writers, [], max(timeout_s, 0.0))
        except (OSError, ValueError):
            r, w = [], []
        if w:
            for link in self.links:
                link.flush()
        for s in r:
            link = readers[s]
            data = link.on_readable(s)
            if not data:
                continue
            for msg in link.decode(data):
                if lose(self.rng, self.loss):
                    link.lost_in += 1
                    continue
                link.in_delay.put(now_s + self.latency_s, msg)
        return self.due(now_s)

    def due(self, now_s: float) -> list[tuple[Link, object]]:
        """Release delayed output and return delayed input whose time has come."""
        out = []
        for link in self.links:
            for data in link.out_delay.pop_due(now_s):
                link.write(data)
            for msg in link.in_delay.pop_due(now_s):
                out.append((link, msg))
        return out

    def close(self) -> None:
        """Close every link."""
        for link in self.links:
            link.close()
