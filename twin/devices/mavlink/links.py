"""MAVLink links: a plain UDP socket (:class:`UdpLink`) or any pymavlink connection
(:class:`MavutilLink`), opened from a spec string (:func:`open_link`)."""

from __future__ import annotations

import logging
import os
import select
import socket
from typing import Any

log = logging.getLogger("mavlink")
_MAX_DATAGRAMS = 512  # per poll: a flood must not starve the publishing


class BridgeError(ValueError):
    """Bad arguments, a link that cannot be opened, pymavlink missing: exit status 2."""


def _dialect():
    """pymavlink's MAVLink 2 ``common`` dialect (MAVLink 1 frames parse too)."""
    try:
        from pymavlink.dialects.v20 import common
    except ImportError:
        raise BridgeError("pymavlink is not installed: pip install 'tethertwin[mavlink]'") from None
    return common


# -- links ---------------------------------------------------------------------------------


class UdpLink:
    """``udpin:HOST:PORT`` (listen; reply to the autopilot once its heartbeat is heard) or
    ``udpout:HOST:PORT`` (send to that address). Each datagram is parsed on its own, so a
    garbage datagram cannot swallow the next good one."""

    def __init__(self, spec: str, system_id: int, component_id: int) -> None:
        kind, _, address = spec.partition(":")
        host, sep, port = address.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise BridgeError(f"--mavlink {spec!r}: expected {kind}:HOST:PORT")
        mav = _dialect()
        self.listening = kind in ("udpin", "udp")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            if self.listening:
                self.sock.bind((host, int(port)))
                self.peer: tuple[str, int] | None = None
            else:
                self.peer = (socket.gethostbyname(host), int(port))
        except OSError as exc:
            self.sock.close()
            raise BridgeError(f"--mavlink {spec!r}: {exc}") from None
        self.sock.setblocking(False)
        self.mav = mav.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self.parser = mav.MAVLink(None)
        self.parser.robust_parsing = True
        self.truncated = 0
        self._header_len = mav.HEADER_LEN_V1 + 2  # what a fresh parser expects first

    def write(self, buf: bytes) -> None:
        """Called by ``self.mav.*_send``: to the autopilot, once its address is known."""
        if self.peer is not None:
            try:
                self.sock.sendto(buf, self.peer)
            except OSError as exc:
                log.debug("send failed: %s", exc)

    def poll(self, timeout_s: float) -> list[tuple[Any, tuple[str, int] | None]]:
        """Messages received within ``timeout_s`` (at most a few hundred datagrams)."""
        ready, _, _ = select.select([self.sock], [], [], max(timeout_s, 0.0))
        out: list[tuple[Any, tuple[str, int] | None]] = []
        if not ready:
            return out
        for _ in range(_MAX_DATAGRAMS):
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:  # e.g. ICMP port unreachable reported on a later recv
                continue
            p = self.parser
            for m in p.parse_buffer(data) or ():
                out.append((m, addr))
            if p.buf_len():  # a frame cut short: drop it, start the next datagram clean
                self.truncated += 1
                p.buf, p.buf_index, p.expected_length = bytearray(), 0, self._header_len
        return out

    def set_peer(self, addr: tuple[str, int] | None) -> None:
        if self.listening and addr is not None:
            self.peer = addr

    def close(self) -> None:
        self.sock.close()


class MavutilLink:
    """Any other pymavlink connection string: ``tcp:HOST:PORT``, a serial device, ..."""

    def __init__(self, spec: str, system_id: int, component_id: int, baud: int) -> None:
        _dialect()
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        try:
            self.conn = mavutil.mavlink_connection(
                spec,
                baud=baud,
                source_system=system_id,
                source_component=component_id,
                dialect="common",
                robust_parsing=True,
                autoreconnect=True,
            )
        except Exception as exc:  # serial/socket errors of every kind
            raise BridgeError(f"--mavlink {spec!r}: {exc}") from None
        self.mav = self.conn.mav
        self.truncated = 0

    def poll(self, timeout_s: float) -> list[tuple[Any, tuple[str, int] | None]]:
        out: list[tuple[Any, tuple[str, int] | None]] = []
        self.conn.select(max(timeout_s, 0.0))
        for _ in range(_MAX_DATAGRAMS):
            try:
                m = self.conn.recv_msg()
            except Exception as exc:  # a broken serial read must not end the bridge
                log.warning("mavlink read failed: %s", exc)
                break
            if m is None:
                break
            out.append((m, None))
        return out

    def set_peer(self, addr: tuple[str, int] | None) -> None:
        pass

    def close(self) -> None:
        self.conn.close()


def open_link(spec: str, system_id: int = 255, component_id: int = 191, baud: int = 57600):
    """A link for a pymavlink-style connection string."""
    if spec.startswith(("udpin:", "udpout:", "udp:")):
        return UdpLink(spec, system_id, component_id)
    if not spec:
        raise BridgeError("--mavlink: empty connection string")
    return MavutilLink(spec, system_id, component_id, baud)
