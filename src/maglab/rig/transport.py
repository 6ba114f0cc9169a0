"""Byte transports of the wire protocol: UDP datagrams (one frame each) and serial lines
(frames back to back, split by :class:`~maglab.rig.protocol.FrameScanner`).

A transport has ``send(frame)``, ``recv(timeout) -> bytes | None`` (one whole frame, or None
at the timeout), ``fileno()`` and ``close()``. Client side: :class:`UdpClient`,
:class:`SerialLine` (pyserial opens and configures the port, the hot path then reads the file
descriptor directly: pyserial re-configures the tty on every change of its timeout). Rig side:
:class:`UdpServer` and :class:`PtyServer` (a pseudo-terminal pair whose slave a host opens as a
serial port).
"""

from __future__ import annotations

import os
import select
import socket
import time
from urllib.parse import parse_qs, urlparse

from maglab.errors import ParameterError, RigError
from maglab.rig.protocol import FrameScanner

__all__ = ["UdpClient", "UdpServer", "SerialLine", "PtyServer", "parse_udp", "parse_serial",
           "LOOPBACK"]

LOOPBACK = ("127.0.0.1", "::1", "localhost")
_MAX_DATAGRAM = 256


def parse_udp(url: str, *, who: str) -> tuple[str, int]:
    """``udp://HOST:PORT`` -> ``(host, port)``."""
    u = urlparse(url)
    if u.scheme != "udp" or not u.hostname or u.port is None:
        raise ParameterError(f"{who}: expected udp://HOST:PORT (e.g. udp://127.0.0.1:5005), "
                             f"got {url!r}")
    return u.hostname, u.port


def parse_serial(url: str, *, who: str) -> tuple[str, int]:
    """``serial:///dev/ttyACM0?baud=1000000`` -> ``(path, baud)`` (default 1000000 baud)."""
    u = urlparse(url)
    if u.scheme != "serial" or not u.path:
        raise ParameterError(f"{who}: expected serial:///dev/PATH[?baud=N], got {url!r}")
    q = parse_qs(u.query)
    unknown = sorted(set(q) - {"baud"})
    if unknown:
        raise ParameterError(f"{who}: unknown serial option {unknown[0]!r}; allowed: baud")
    try:
        baud = int(q.get("baud", ["1000000"])[0])
    except ValueError:
        raise ParameterError(f"{who}: baud must be a whole number, got {q['baud'][0]!r}")\
            from None
    if baud <= 0:
        raise ParameterError(f"{who}: baud must be > 0, got {baud}")
    return u.path, baud


def _family(host: str):
    return socket.AF_INET6 if ":" in host else socket.AF_INET


def _udp_socket(host: str, port: int, how: str) -> socket.socket:
    """A UDP socket ``connect``-ed (the host's end) or ``bind``-ed (the rig's) to
    ``host:port``; an address that cannot be resolved or used is refused in one line that
    names it (not the resolver's bare ``Name or service not known``)."""
    sock = socket.socket(_family(host), socket.SOCK_DGRAM)
    try:
        getattr(sock, how)((host, port))
    except OSError as exc:
        sock.close()
        verb = "reach" if how == "connect" else "listen on"
        raise ParameterError(f"udp://{host}:{port}: cannot {verb} it "
                             f"({exc.strerror or exc})") from None
    return sock


class UdpClient:
    """The host's end of a UDP link to ``host:port``. ``recv`` busy-polls the socket for up
    to ``spin`` [s] before it sleeps in ``select``: the loop's core is its own, and a sleeping
    wait adds a wake-up (tens of microseconds on a virtual machine) to every round trip."""

    def __init__(self, host: str, port: int, *, spin: float = 4e-4) -> None:
        self.spin = spin
        self.sock = _udp_socket(host, port, "connect")
        self.sock.setblocking(False)
        self._buf = bytearray(_MAX_DATAGRAM)
        self._view = memoryview(self._buf)

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, frame) -> None:
        try:
            self.sock.send(frame)
        except (ConnectionRefusedError, BlockingIOError):
            pass  # nobody listening (yet): a lost datagram, as UDP is

    def recv(self, timeout: float) -> bytes | None:
        now = time.monotonic()
        deadline = now + timeout
        spin_until = now + min(self.spin, timeout)
        recv_into = self.sock.recv_into
        while True:
            try:
                n = recv_into(self._buf)
                return bytes(self._view[:n])
            except BlockingIOError:
                pass
            except ConnectionRefusedError:  # ICMP port unreachable from an earlier send
                pass
            now = time.monotonic()
            if now < spin_until:
                continue
            left = deadline - now
            if left <= 0:
                return None
            select.select([self.sock], [], [], left)

    def close(self) -> None:
        self.sock.close()


class UdpServer:
    """The rig's end: bound to ``host:port`` (port 0 picks a free one, see ``address``);
    answers the peer of the last frame received."""

    def __init__(self, host: str, port: int) -> None:
        self.sock = _udp_socket(host, port, "bind")
        self.sock.setblocking(False)
        self.peer = None

    @property
    def address(self) -> str:
        host, port = self.sock.getsockname()[:2]
        return f"udp://{host}:{port}"

    def fileno(self) -> int:
        return self.sock.fileno()

    def send(self, frame) -> None:
        if self.peer is not None:
            try:
                self.sock.sendto(frame, self.peer)
            except OSError:
                pass  # the host's socket is gone: a lost datagram

    def recv(self, timeout: float) -> bytes | None:
        try:
            data, self.peer = self.sock.recvfrom(_MAX_DATAGRAM)
            return data
        except BlockingIOError:
            if timeout <= 0:
                return None
        if not select.select([self.sock], [], [], timeout)[0]:
            return None
        try:
            data, self.peer = self.sock.recvfrom(_MAX_DATAGRAM)
            return data
        except (BlockingIOError, ConnectionRefusedError):
            return None

    def close(self) -> None:
        self.sock.close()


class _StreamFrames:
    """Frames out of a byte-stream file descriptor."""

    def __init__(self, fd: int) -> None:
        self.fd = fd
        self.scanner = FrameScanner()
        self.pending: list[bytes] = []

    def send(self, frame) -> None:
        view = memoryview(frame)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                select.select([], [self.fd], [], 0.01)
                continue
            except OSError:  # the other end went away
                return
            view = view[n:]

    def recv(self, timeout: float) -> bytes | None:
        deadline = time.monotonic() + timeout
        while not self.pending:
            left = deadline - time.monotonic()
            if not select.select([self.fd], [], [], max(left, 0.0))[0]:
                return None
            try:
                data = os.read(self.fd, 4096)
            except BlockingIOError:
                continue
            except OSError:  # pty slave closed (EIO)
                time.sleep(min(max(left, 0.0), 0.001))
                if time.monotonic() >= deadline:
                    return None
                continue
            self.pending.extend(self.scanner.feed(data))
        return self.pending.pop(0)

    def fileno(self) -> int:
        return self.fd


class SerialLine(_StreamFrames):
    """A serial port (or the slave of a pty) opened with pyserial: 8N1, raw, no flow
    control, ``baud`` bits per second."""

    def __init__(self, path: str, baud: int) -> None:
        import serial

        try:
            self.port = serial.Serial(path, baudrate=baud, bytesize=8, parity="N", stopbits=1,
                                      timeout=0, xonxoff=False, rtscts=False, exclusive=True)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise RigError(f"serial://{path}: cannot open ({exc})") from None
        super().__init__(self.port.fileno())

    def close(self) -> None:
        self.port.close()


class PtyServer(_StreamFrames):
    """A pseudo-terminal pair for the virtual rig: the rig reads and writes the master,
    ``slave_path`` is the tty a host opens as ``serial://PATH``."""

    def __init__(self) -> None:
        import tty

        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: a binary serial line
        self.slave_path = os.ttyname(slave)
        self._slave = slave  # kept open so the master never reads EIO between hosts
        os.set_blocking(master, False)
        super().__init__(master)

    def close(self) -> None:
        for fd in (self.fd, self._slave):
            try:
                os.close(fd)
            except OSError:
                pass
