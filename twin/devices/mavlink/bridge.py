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
published at ``--rate-hz`` (50 Hz) from the newest telemetry (zero-order hold) while a position
is at most ``--telemetry-timeout`` (0.5 s) old; headers carry seq 0, 1, 2 ..., the tick and
sim time of the twin's newest real-time clock (0 before the first) and ``--source``. The
token ``alive/uav`` is declared once the first valid position is in, after the
subscriptions. ``health/uav`` once a second counts what came in, what was rejected and why.

Bad input never stops the bridge: garbage datagrams and bad CRCs (pymavlink's BAD_DATA),
NaN/infinite or out-of-range fields, messages from other systems, invalid setpoints (decoded
and checked like every service's input, ``twin.contract.validate``) are counted and dropped.
"""

from __future__ import annotations

import logging
import math
import queue
import time
from typing import Any

import zenoh

from twin.bus.lifecycle import StopFlag
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.defaults import RATE_HZ
from twin.contract.validate import InvalidMessage, decode
from twin.devices.mavlink.frames import FrameMap
from twin.devices.mavlink.links import MavutilLink, UdpLink, _dialect
from twin.devices.mavlink.telemetry import BridgeCounters, Telemetry, _finite
from twin.service.input_gate import InputGate

log = logging.getLogger("mavlink")

SERVICE = "uav"
#: SET_POSITION_TARGET_LOCAL_NED.type_mask: use position, velocity, yaw; ignore the rest.
IGNORE_ACCEL = 64 | 128 | 256
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
TYPE_MASK = IGNORE_ACCEL | IGNORE_YAW_RATE
_UINT16_UNKNOWN = 65535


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
                        "tick: a device cannot; run the twin with --clock realtime"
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
