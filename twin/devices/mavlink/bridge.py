"""``twin mavlink``: a MAVLink autopilot (PX4, ArduPilot, a SITL) as the twin's ``uav`` service.

The bridge turns the autopilot's telemetry into ``uav/state`` and the planner's
``uav/setpoint`` into ``SET_POSITION_TARGET_LOCAL_NED``:

=========================== ========================================================
MAVLink in                  ``uav/state``
=========================== ========================================================
LOCAL_POSITION_NED          position, velocity (preferred while it comes)
GLOBAL_POSITION_INT         position, velocity when no LOCAL_POSITION_NED is fresh
ATTITUDE                    attitude_rpy
BATTERY_STATUS / SYS_STATUS electrical_power_w = V x I (BATTERY_STATUS preferred);
                            energy_j from BATTERY_STATUS.energy_consumed, else integrated
EXTENDED_SYS_STATE          landed (MAV_LANDED_STATE_ON_GROUND)
(none)                      thrust_n = 0: MAVLink telemetry does not carry it
=========================== ========================================================

Frames (all right-handed). The autopilot's local frame is NED: x north, y east, z down, from
its EKF origin; its body frame is FRD and ATTITUDE is roll, pitch, yaw (ZYX) of FRD in NED,
yaw clockwise from north. The twin's world frame is z up, origin on the mean sea surface below
the winch point's mean position, x from the boat toward the UAV's station (FLU body). The
bridge is told where that world is, in the autopilot's terms:

* ``--heading-deg H``: compass heading of the world's +x axis (0 north, 90 east, the default,
  which makes the world ENU: x east, y north, z up). With h = H in radians::

      x_w =  n cos h + e sin h        n =  x_w cos h + y_w sin h
      y_w =  n sin h - e cos h        e =  x_w sin h - y_w cos h
      z_w = -d                        d = -z_w

  (the same matrix both ways: it is its own inverse), applied to offsets and velocities.
* ``--origin-ned N,E,D``: the world origin in the autopilot's local NED frame (m). Positions
  are ``p_w = R (p_ned - origin_ned)``, setpoints ``p_ned = R p_w + origin_ned``. E.g. an EKF
  origin (home) on the winch point 0.8 m above the sea: ``--origin-ned 0,0,0.8``.
* ``--origin-lla LAT,LON,ALT``: the world origin for GLOBAL_POSITION_INT (degrees, and the
  AMSL altitude of the mean sea surface, normally 0): a local tangent plane (equirectangular,
  mean Earth radius; < 1 mm error per km of distance) gives (n, e), and z_w = alt - ALT.
  Without it the first fix is the horizontal origin and ALT is 0 (z_w is the AMSL altitude).
* Attitude: roll_w = roll, pitch_w = -pitch, yaw_w = h - yaw (wrapped to [-pi, pi]); the
  setpoint's yaw goes back as yaw = h - yaw_w.

Clocking: real time only (a device cannot acknowledge lockstep ticks). ``uav/state`` is
published at ``--rate`` (50 Hz) from the newest telemetry (zero-order hold) while a position
is at most ``--telemetry-timeout`` (0.5 s) old; headers carry seq 0, 1, 2 ..., the tick and
sim time of the twin's newest real-time clock (0 before the first) and ``--source``. The
token ``alive/uav`` is declared once the first valid position is in, after the
subscriptions. ``health/uav`` once a second counts what came in, what was rejected and why.

Bad input never stops the bridge: garbage datagrams and bad CRCs (pymavlink's BAD_DATA),
NaN/infinite or out-of-range fields, messages from other systems, invalid setpoints (decoded
and checked like every service's input, ``twin.contract.validate``) are counted and dropped.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import queue
import select
import socket
import sys
import time
from dataclasses import dataclass, field
from typing import Any

import zenoh

from twin.bus.config import BusConfig
from twin.bus.process import StopFlag
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.defaults import RATE_HZ
from twin.contract.validate import InvalidMessage, decode
from twin.service.input_gate import InputGate

log = logging.getLogger("mavlink")

SERVICE = "uav"
EARTH_RADIUS_M = 6371008.8
#: SET_POSITION_TARGET_LOCAL_NED.type_mask: use position, velocity, yaw; ignore the rest.
IGNORE_ACCEL = 64 | 128 | 256
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
TYPE_MASK = IGNORE_ACCEL | IGNORE_YAW_RATE
_UINT16_UNKNOWN = 65535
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


def _wrap(angle: float) -> float:
    return math.remainder(angle, 2.0 * math.pi)


# -- frames --------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrameMap:
    """The autopilot's NED frame <-> the twin's world frame (module docstring, "Frames")."""

    heading_rad: float = math.pi / 2
    origin_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
    origin_lla: tuple[float, float, float] | None = None

    def vector_to_world(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        """A NED vector (offset, velocity) in world axes."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (n * c + e * s, n * s - e * c, -d)

    def vector_to_ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """A world vector in NED axes (the same matrix: it is its own inverse)."""
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        return (x * c + y * s, x * s - y * c, -z)

    def position_to_world(self, n: float, e: float, d: float) -> tuple[float, float, float]:
        o = self.origin_ned
        return self.vector_to_world(n - o[0], e - o[1], d - o[2])

    def position_to_ned(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        n, e, d = self.vector_to_ned(x, y, z)
        o = self.origin_ned
        return (n + o[0], e + o[1], d + o[2])

    def attitude_to_world(
        self, roll: float, pitch: float, yaw: float
    ) -> tuple[float, float, float]:
        """ZYX roll, pitch, yaw of FRD in NED -> of FLU in the world frame."""
        return (roll, -pitch, _wrap(self.heading_rad - yaw))

    def yaw_to_ned(self, yaw_w: float) -> float:
        return _wrap(self.heading_rad - yaw_w)

    def global_to_world(
        self, lat_deg: float, lon_deg: float, alt_m: float
    ) -> tuple[float, float, float]:
        """Geodetic position -> world, about ``origin_lla`` (which must be set)."""
        assert self.origin_lla is not None
        lat0, lon0, alt0 = self.origin_lla
        n = math.radians(lat_deg - lat0) * EARTH_RADIUS_M
        e = math.radians(_wrap_deg(lon_deg - lon0)) * EARTH_RADIUS_M * math.cos(math.radians(lat0))
        x, y, _ = self.vector_to_world(n, e, 0.0)
        return (x, y, alt_m - alt0)


def _wrap_deg(angle: float) -> float:
    return math.remainder(angle, 360.0)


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


# -- the bridge ----------------------------------------------------------------------------


def _finite(*values: float) -> bool:
    return all(math.isfinite(v) for v in values)


@dataclass
class Telemetry:
    """Newest valid values from the autopilot, world frame (wall times are monotonic)."""

    position: tuple[float, float, float] | None = None
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    local_at: float = -math.inf
    global_at: float = -math.inf
    global_position: tuple[float, float, float] | None = None
    global_velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    attitude: tuple[float, float, float] = (0.0, 0.0, 0.0)
    power_w: float = 0.0
    power_at: float | None = None
    battery_power: dict[int, tuple[float, float]] = field(default_factory=dict)
    battery_energy_j: dict[int, float] = field(default_factory=dict)
    energy_j: float = 0.0
    power_max_w: float = 0.0
    landed: bool = False


@dataclass
class BridgeCounters:
    mavlink_messages: int = 0
    bad_data: int = 0
    rejected_fields: int = 0
    ignored: int = 0
    setpoints_received: int = 0
    setpoints_sent: int = 0
    setpoints_unsent: int = 0
    published: int = 0
    stale_periods: int = 0
    last_error: str = ""


class MavlinkBridge:
    """One autopilot on one link as the ``uav`` provider of one twin.

    ``step(now)`` does one round (poll the link, forward setpoints, publish when due); ``run``
    loops it until the stop flag is set. Single-threaded: Zenoh callbacks only queue.
    """

    def __init__(
        self,
        bus: Bus,
        link: UdpLink | MavutilLink,
        frame: FrameMap,
        rate_hz: float = RATE_HZ,
        source: str = "mavlink",
        telemetry_timeout_s: float = 0.5,
        position: str = "auto",
        target_system: int | None = None,
        send_yaw: bool = True,
        request_rates: bool = True,
    ) -> None:
        self.mav = _dialect()
        self.bus, self.link, self.frame = bus, link, frame
        self.dt_s = 1.0 / rate_hz
        self.rate_hz = rate_hz
        self.source = source
        self.timeout_s = telemetry_timeout_s
        self.position_mode = position
        self.target_system = target_system
        self.target_component = 0
        self.type_mask = TYPE_MASK | (0 if send_yaw else IGNORE_YAW)
        self.request_rates = request_rates
        self.telemetry = Telemetry()
        self.c = BridgeCounters()
        self.started = time.monotonic()
        self._clock: msgs.Clock | None = None
        self._warned_lockstep = False
        self._heard_autopilot = False
        self._fresh = False
        self._seq: dict[str, int] = {}
        self.gate = InputGate(
            {"clock": msgs.Clock, "uav/setpoint": msgs.UavSetpoint}, self.event, self._note_error
        )
        self._inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._token: zenoh.LivelinessToken | None = None
        self._state_pub = bus.publisher("uav/state")
        self._health_pub = bus.publisher(f"health/{SERVICE}")
        self._events_pub = bus.publisher("events")
        for suffix in ("clock", "uav/setpoint"):
            bus.subscribe(suffix, lambda s, p: self._inbox.put((s, p)))
        self._next_publish = time.monotonic()
        self._next_health = time.monotonic() + 1.0
        self._next_heartbeat = time.monotonic()

    # -- MAVLink in ------------------------------------------------------------------------

    def _reject(self, what: str) -> None:
        self.c.rejected_fields += 1
        self.c.last_error = what
        if self.c.rejected_fields & (self.c.rejected_fields - 1) == 0:
            self.event("bad-mavlink", f"{what} (rejected so far: {self.c.rejected_fields})")

    def handle_mavlink(self, m: Any, addr: tuple[str, int] | None, now: float) -> None:
        """One parsed MAVLink message (BAD_DATA included)."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            self.c.bad_data += 1
            if self.c.bad_data & (self.c.bad_data - 1) == 0:
                self.event("bad-mavlink", f"garbage on the link: {m.reason} (#{self.c.bad_data})")
            return
        self.c.mavlink_messages += 1
        mav = self.mav
        src = m.get_srcSystem()
        if kind == "HEARTBEAT":
            if m.type == mav.MAV_TYPE_GCS or m.autopilot == mav.MAV_AUTOPILOT_INVALID:
                self.c.ignored += 1  # a ground station or a companion: not our vehicle
                return
            if self.target_system is None:
                self.target_system = src
            if src == self.target_system:
                self.target_component = m.get_srcComponent()
                self.link.set_peer(addr)  # reply where the autopilot speaks from
                if not self._heard_autopilot:
                    self._heard_autopilot = True
                    log.info("autopilot: system %d component %d", src, self.target_component)
                    if self.request_rates:
                        self._request_rates()
            else:
                self.c.ignored += 1
            return
        if self.target_system is not None and src != self.target_system:
            self.c.ignored += 1
            return
        handler = getattr(self, f"_on_{kind.lower()}", None)
        if handler is None:
            self.c.ignored += 1
            return
        handler(m, now)

    def _on_local_position_ned(self, m: Any, now: float) -> None:
        if not _finite(m.x, m.y, m.z, m.vx, m.vy, m.vz):
            return self._reject(f"LOCAL_POSITION_NED not finite: {m.x}, {m.y}, {m.z}")
        p = self.frame.position_to_world(m.x, m.y, m.z)
        v = self.frame.vector_to_world(m.vx, m.vy, m.vz)
        if not (all(abs(c) <= 1e5 for c in p) and all(abs(c) <= 100.0 for c in v)):
            return self._reject(f"LOCAL_POSITION_NED out of range: {p}, {v}")
        t = self.telemetry
        t.position, t.velocity, t.local_at = p, v, now
        return None

    def _on_global_position_int(self, m: Any, now: float) -> None:
        lat, lon, alt = m.lat * 1e-7, m.lon * 1e-7, m.alt * 1e-3
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0) or (m.lat == 0 and m.lon == 0):
            return self._reject(f"GLOBAL_POSITION_INT without a fix: lat {lat}, lon {lon}")
        if self.frame.origin_lla is None:
            self.frame = FrameMap(self.frame.heading_rad, self.frame.origin_ned, (lat, lon, 0.0))
            log.info("world origin for GLOBAL_POSITION_INT: first fix %.7f, %.7f", lat, lon)
        p = self.frame.global_to_world(lat, lon, alt)
        v = self.frame.vector_to_world(m.vx * 0.01, m.vy * 0.01, m.vz * 0.01)
        if not all(abs(c) <= 1e5 for c in p):
            return self._reject(f"GLOBAL_POSITION_INT beyond 100 km of the origin: {p}")
        t = self.telemetry
        t.global_position, t.global_velocity, t.global_at = p, v, now
        return None

    def _on_attitude(self, m: Any, _now: float) -> None:
        if not _finite(m.roll, m.pitch, m.yaw) or max(abs(m.roll), abs(m.pitch)) > math.pi:
            return self._reject(f"ATTITUDE not finite or out of range: {m.roll}, {m.pitch}")
        self.telemetry.attitude = self.frame.attitude_to_world(m.roll, m.pitch, m.yaw)
        return None

    def _set_power(self, power_w: float, now: float) -> None:
        t = self.telemetry
        if t.power_at is not None and not t.battery_energy_j:
            t.energy_j += t.power_w * max(now - t.power_at, 0.0)
        t.power_w, t.power_at = power_w, now
        t.power_max_w = max(t.power_max_w, power_w)

    def _on_sys_status(self, m: Any, now: float) -> None:
        t = self.telemetry
        if any(now - at <= 2.0 for _, at in t.battery_power.values()):
            return None  # BATTERY_STATUS is the better source while it comes
        if m.voltage_battery == _UINT16_UNKNOWN or m.current_battery == -1:
            return None  # not measured: keep the last value
        self._set_power(m.voltage_battery * 1e-3 * m.current_battery * 1e-2, now)
        return None

    def _on_battery_status(self, m: Any, now: float) -> None:
        t = self.telemetry
        cells = [v for v in m.voltages if v != _UINT16_UNKNOWN]
        cells += [v for v in getattr(m, "voltages_ext", ()) if v not in (0, _UINT16_UNKNOWN)]
        if m.energy_consumed != -1:
            t.battery_energy_j[m.id] = m.energy_consumed * 100.0  # hJ
            t.energy_j = sum(t.battery_energy_j.values())
        if not cells or m.current_battery == -1:
            return None
        t.battery_power[m.id] = (sum(cells) * 1e-3 * m.current_battery * 1e-2, now)
        self._set_power(sum(p for p, at in t.battery_power.values() if now - at <= 2.0), now)
        return None

    def _on_extended_sys_state(self, m: Any, _now: float) -> None:
        if m.landed_state != self.mav.MAV_LANDED_STATE_UNDEFINED:
            self.telemetry.landed = m.landed_state == self.mav.MAV_LANDED_STATE_ON_GROUND

    def _request_rates(self) -> None:
        """Ask the autopilot to stream what the bridge reads (MAV_CMD_SET_MESSAGE_INTERVAL)."""
        mav = self.mav
        fast = 1e6 / self.rate_hz
        for msg_id, interval_us in (
            (mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, fast),
            (mav.MAVLINK_MSG_ID_ATTITUDE, fast),
            (mav.MAVLINK_MSG_ID_BATTERY_STATUS, 5e5),
            (mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1e6),
        ):
            self.link.mav.command_long_send(
                self.target_system or 0,
                self.target_component,
                mav.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                msg_id,
                interval_us,
                0,
                0,
                0,
                0,
                0,
            )

    # -- Zenoh in --------------------------------------------------------------------------

    def _note_error(self, text: str) -> None:
        self.c.last_error = text

    def _handle_inbox(self) -> None:
        while True:
            try:
                suffix, payload = self._inbox.get_nowait()
            except queue.Empty:
                return
            msg = self.gate.accept(suffix, payload)
            if msg is None:
                continue
            if suffix == "clock":
                if msg.mode == msgs.CLOCK_MODE_REALTIME:
                    self._clock = msg
                elif not self._warned_lockstep:
                    self._warned_lockstep = True
                    text = (
                        "the twin runs in lockstep, which needs ack/uav for every granted "
                        "tick: a device cannot; run the twin with --realtime"
                    )
                    log.warning(text)
                    self.event("lockstep-unsupported", text, msgs.SEVERITY_ERROR)
            else:
                self.c.setpoints_received += 1
                self.send_setpoint(msg)

    def send_setpoint(self, sp: msgs.UavSetpoint) -> None:
        """One ``uav/setpoint`` as SET_POSITION_TARGET_LOCAL_NED (world -> NED)."""
        if self.target_system is None or not self._heard_autopilot:
            self.c.setpoints_unsent += 1
            return
        n, e, d = self.frame.position_to_ned(sp.position.x, sp.position.y, sp.position.z)
        vn, ve, vd = self.frame.vector_to_ned(sp.velocity_ff.x, sp.velocity_ff.y, sp.velocity_ff.z)
        self.link.mav.set_position_target_local_ned_send(
            int(1e3 * (time.monotonic() - self.started)) & 0xFFFFFFFF,
            self.target_system,
            self.target_component,
            self.mav.MAV_FRAME_LOCAL_NED,
            self.type_mask,
            n,
            e,
            d,
            vn,
            ve,
            vd,
            0.0,
            0.0,
            0.0,
            self.frame.yaw_to_ned(sp.yaw_rad),
            0.0,
        )
        self.c.setpoints_sent += 1

    # -- Zenoh out -------------------------------------------------------------------------

    def _stamp(self, suffix: str, msg: Any) -> None:
        seq = self._seq.get(suffix, 0)
        self._seq[suffix] = seq + 1
        clock = self._clock
        h = msg.header
        h.seq, h.source = seq, self.source
        h.tick, h.sim_time_s = (clock.tick, clock.sim_time_s) if clock else (0, 0.0)

    def event(self, kind: str, text: str, severity: int = msgs.SEVERITY_WARNING) -> None:
        ev = msgs.Event(severity=severity, kind=kind, service=SERVICE, text=text)
        self._stamp("events", ev)
        self._events_pub.put(ev)

    def current_state(self, now: float) -> msgs.UavState | None:
        """The ``uav/state`` to publish now, or None while no position is fresh."""
        t = self.telemetry
        local_fresh = now - t.local_at <= self.timeout_s
        global_fresh = now - t.global_at <= self.timeout_s
        if self.position_mode == "local" or (self.position_mode == "auto" and local_fresh):
            position, velocity, fresh = t.position, t.velocity, local_fresh
        else:
            position, velocity, fresh = t.global_position, t.global_velocity, global_fresh
        if not fresh or position is None:
            return None
        return msgs.UavState(
            position=msgs.Vector3(x=position[0], y=position[1], z=position[2]),
            velocity=msgs.Vector3(x=velocity[0], y=velocity[1], z=velocity[2]),
            attitude_rpy=msgs.Vector3(x=t.attitude[0], y=t.attitude[1], z=t.attitude[2]),
            thrust_n=0.0,
            electrical_power_w=t.power_w,
            energy_j=t.energy_j,
            landed=t.landed,
        )

    def _publish_state(self, now: float) -> None:
        state = self.current_state(now)
        if state is None:
            self.c.stale_periods += 1
            if self._fresh:
                self._fresh = False
                self.event(
                    "telemetry-lost",
                    f"no position from the autopilot for {self.timeout_s} s: not publishing "
                    "uav/state",
                    msgs.SEVERITY_ERROR,
                )
            return
        state.header.SetInParent()
        try:  # the twin's own checks, before anyone else sees it
            decode(msgs.UavState, state.SerializeToString())
        except InvalidMessage as err:
            self._reject(f"uav/state would be invalid: {err}")
            return
        if not self._fresh:
            self._fresh = True
            if self._token is None:
                # After the subscriptions: whoever sees the token can rely on them.
                self._token = self.bus.declare_token(f"alive/{SERVICE}")
            else:
                self.event("telemetry-back", "position again", msgs.SEVERITY_INFO)
        self._stamp("uav/state", state)
        self._state_pub.put(state)
        self.c.published += 1

    def health(self) -> msgs.Health:
        c, t = self.c, self.telemetry
        age = time.monotonic() - max(t.local_at, t.global_at)
        return msgs.Health(
            service=SERVICE,
            received=c.mavlink_messages + c.setpoints_received,
            dropped=self.gate.dropped,
            rejected=c.bad_data + c.rejected_fields + self.gate.rejected,
            stale=c.stale_periods,
            published=c.published,
            last_error=c.last_error,
            cpu_time_s=time.process_time(),
            stats={
                "energy_j": t.energy_j,
                "power_max_w": t.power_max_w,
                "mavlink_messages": float(c.mavlink_messages),
                "mavlink_bad_data": float(c.bad_data + getattr(self.link, "truncated", 0)),
                "mavlink_rejected": float(c.rejected_fields),
                "mavlink_ignored": float(c.ignored),
                "setpoints_sent": float(c.setpoints_sent),
                "setpoints_unsent": float(c.setpoints_unsent),
                "inputs_rejected": float(self.gate.rejected),
                "telemetry_age_s": age if math.isfinite(age) else -1.0,
            },
        )

    def _heartbeat(self) -> None:
        """Our own 1 Hz HEARTBEAT, as an onboard controller (what MAVLink components do)."""
        mav = self.mav
        self.link.mav.heartbeat_send(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, mav.MAV_STATE_ACTIVE
        )

    # -- loop ------------------------------------------------------------------------------

    def step(self, max_wait_s: float = 0.01) -> None:
        """Poll the link until the next publication is due (at most ``max_wait_s``), then do
        what is due: setpoints, uav/state, health, heartbeat."""
        now = time.monotonic()
        wait = min(max_wait_s, max(self._next_publish - now, 0.0))
        for m, addr in self.link.poll(wait):
            self.handle_mavlink(m, addr, time.monotonic())
        self._handle_inbox()
        now = time.monotonic()
        if now >= self._next_publish:
            self._publish_state(now)
            self._next_publish += self.dt_s
            if self._next_publish < now - 0.25:  # a long stall: skip ahead, no burst
                self._next_publish = now + self.dt_s
        if now >= self._next_health:
            h = self.health()
            self._stamp(f"health/{SERVICE}", h)
            self._health_pub.put(h)
            self._next_health = now + 1.0
        if now >= self._next_heartbeat:
            self._heartbeat()
            self._next_heartbeat = now + 1.0

    def run(self, stop: StopFlag) -> None:
        while not stop:
            self.step()
        h = self.health()
        self._stamp(f"health/{SERVICE}", h)
        self._health_pub.put(h)


# -- command line --------------------------------------------------------------------------


def join(cfg: BusConfig, stop: StopFlag, wait: bool = True) -> Bus | None:
    """Open the bus; while the router is not up yet (and ``wait``), retry once a second.

    Returns None when ``stop`` is set while waiting. A bad endpoint raises at once.
    """
    announced = False
    while True:
        try:
            return Bus(cfg)
        except zenoh.ZError as exc:
            if not wait or "Unable to connect" not in str(exc):
                raise
        if not announced:
            log.info("waiting for the twin's router at %s ...", ", ".join(cfg.connect))
            announced = True
        if stop.wait(1.0):
            return None


def _triple(text: str, what: str) -> tuple[float, float, float]:
    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not _finite(*values):
        raise BridgeError(f"{what} must be three finite numbers a,b,c, got {text!r}")
    return values  # type: ignore[return-value]


def _arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--mavlink",
        required=True,
        metavar="LINK",
        help="pymavlink connection: udpin:HOST:PORT (listen), udpout:HOST:PORT, tcp:HOST:PORT, "
        "or a serial device (with --baud)",
    )
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="Zenoh endpoint of the twin's router (repeatable; default tcp/127.0.0.1:7447)",
    )
    p.add_argument("--twin-id", default="default", help="twin namespace: keys tethertwin/<id>/...")
    p.add_argument(
        "--heading-deg",
        type=float,
        default=90.0,
        metavar="H",
        help="compass heading of the world's +x axis (default 90: x east, y north, z up)",
    )
    p.add_argument(
        "--origin-ned",
        default="0,0,0",
        metavar="N,E,D",
        help="the world origin (mean sea surface below the winch) in the autopilot's local "
        "NED frame, m (default 0,0,0)",
    )
    p.add_argument(
        "--origin-lla",
        metavar="LAT,LON,ALT",
        help="the world origin for GLOBAL_POSITION_INT: degrees and the AMSL altitude of the "
        "mean sea surface (default: the first fix, altitude 0)",
    )
    p.add_argument(
        "--position",
        choices=("auto", "local", "global"),
        default="auto",
        help="position source: LOCAL_POSITION_NED, GLOBAL_POSITION_INT, or auto (local while "
        "it comes)",
    )
    p.add_argument("--rate", type=float, default=RATE_HZ, metavar="HZ", help="uav/state rate")
    p.add_argument("--source", default="mavlink", help="header.source of what it publishes")
    p.add_argument(
        "--telemetry-timeout",
        type=float,
        default=0.5,
        metavar="S",
        help="stop publishing uav/state when the position is older than this (default 0.5)",
    )
    p.add_argument("--target-system", type=int, help="autopilot system id (default: first heard)")
    p.add_argument("--system-id", type=int, default=255, help="the bridge's MAVLink system id")
    p.add_argument(
        "--component-id", type=int, default=191, help="the bridge's component id (191: onboard)"
    )
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate")
    p.add_argument("--ignore-yaw", action="store_true", help="do not send the setpoint's yaw")
    p.add_argument(
        "--secure",
        metavar="DIR",
        help="a secured twin: the files of `twin secure init DIR` (mutual TLS)",
    )
    p.add_argument(
        "--identity",
        metavar="NAME",
        help="with --secure: whose certificate to present (default uav: the ACL lets it put "
        "uav/state)",
    )
    p.add_argument(
        "--no-wait",
        dest="wait",
        action="store_false",
        help="exit (status 2) when the twin's router is not up, instead of waiting for it",
    )
    p.add_argument(
        "--no-request-rates",
        action="store_true",
        help="do not ask the autopilot for message rates (MAV_CMD_SET_MESSAGE_INTERVAL)",
    )


def add_mavlink_cli(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``twin mavlink`` on the ``twin`` command's sub-parsers."""
    p = subparsers.add_parser(
        "mavlink",
        help="bridge a MAVLink autopilot into the twin as the uav service",
        description=(
            "Publish a MAVLink autopilot's telemetry as uav/state and send the planner's "
            "uav/setpoint to it as SET_POSITION_TARGET_LOCAL_NED. Real time only: run the twin "
            "with --realtime --external uav. Frames: docs/interfaces.md and the module doc."
        ),
    )
    _arguments(p)
    p.set_defaults(func=run_cli)
    return p


def run_cli(args: argparse.Namespace) -> int:
    """``twin mavlink``: 0 after SIGINT/SIGTERM, 2 on bad arguments or an unusable link."""
    logging.basicConfig(level=logging.INFO, format="mavlink: %(message)s")
    stop = StopFlag()
    try:
        if not 1.0 <= args.rate <= 1000.0:
            raise BridgeError(f"--rate must be in [1, 1000] Hz, got {args.rate!r}")
        if not 0.01 <= args.telemetry_timeout <= 60.0:
            raise BridgeError(
                f"--telemetry-timeout must be in [0.01, 60] s, got {args.telemetry_timeout!r}"
            )
        if not math.isfinite(args.heading_deg):
            raise BridgeError("--heading-deg must be finite")
        lla = _triple(args.origin_lla, "--origin-lla") if args.origin_lla else None
        if lla is not None and not (-90 <= lla[0] <= 90 and -180 <= lla[1] <= 180):
            raise BridgeError(f"--origin-lla: latitude/longitude out of range: {lla}")
        frame = FrameMap(
            math.radians(args.heading_deg), _triple(args.origin_ned, "--origin-ned"), lla
        )
        link = open_link(args.mavlink, args.system_id, args.component_id, args.baud)
    except BridgeError as exc:
        print(f"twin mavlink: {exc}", file=sys.stderr)
        return 2
    connect = args.connect or ["tcp/127.0.0.1:7447"]
    try:
        cfg = BusConfig(
            twin_id=args.twin_id,
            mode="client",
            connect=connect,
            tls_dir=args.secure,
            identity=(args.identity or SERVICE) if args.secure else None,
        )
        bus = join(cfg, stop, args.wait)
    except (zenoh.ZError, ValueError, OSError) as exc:
        link.close()
        text = str(exc).split(" at /")[0]
        print(
            f"twin mavlink: cannot join the twin at {', '.join(connect)}: {text}", file=sys.stderr
        )
        return 2
    if bus is None:  # stopped while waiting for the router
        link.close()
        return 0
    try:
        with bus:
            bridge = MavlinkBridge(
                bus,
                link,
                frame,
                rate_hz=args.rate,
                source=args.source,
                telemetry_timeout_s=args.telemetry_timeout,
                position=args.position,
                target_system=args.target_system,
                send_yaw=not args.ignore_yaw,
                request_rates=not args.no_request_rates,
            )
            log.info("listening on %s for the autopilot; twin %s", args.mavlink, args.twin_id)
            bridge.run(stop)
            c = bridge.c
            log.info(
                "stopped: %d uav/state published, %d MAVLink messages, %d bad data, %d "
                "rejected fields, %d setpoints sent",
                c.published,
                c.mavlink_messages,
                c.bad_data,
                c.rejected_fields,
                c.setpoints_sent,
            )
    finally:
        link.close()
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m twin.devices.mavlink``: the same as ``twin mavlink``."""
    p = argparse.ArgumentParser(
        prog="twin mavlink",
        description="Bridge a MAVLink autopilot into a tethertwin as its uav service.",
    )
    _arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
