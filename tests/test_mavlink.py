"""The MAVLink bridge: frames, telemetry -> uav/state, uav/setpoint -> autopilot, bad input.

The autopilot is a test peer written with pymavlink on a UDP socket on loopback; the bridge
runs as its own process (``python -m twin.commands.mavlink``) on a real Zenoh router.
"""

from __future__ import annotations

import math
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from tests.support.paths import ROOT
from twin.contract import msgs
from twin.contract.validate import InvalidMessage, decode
from twin.devices.mavlink.frames import FrameMap

# -- frames (pure) -------------------------------------------------------------------------


def _rot_zyx(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    return rz @ ry @ rx


def _zyx_of(r: np.ndarray) -> tuple[float, float, float]:
    return (
        math.atan2(r[2, 1], r[2, 2]),
        -math.asin(max(-1.0, min(1.0, r[2, 0]))),
        math.atan2(r[1, 0], r[0, 0]),
    )


def test_default_frame_is_enu_and_origin_is_subtracted() -> None:
    f = FrameMap(origin_ned=(1.0, 2.0, 0.8))
    assert f.vector_to_world(1.0, 2.0, 3.0) == pytest.approx((2.0, 1.0, -3.0))
    # 10 m north, 20 m east, 30 m up of the EKF origin, which is 0.8 m above the sea.
    assert f.position_to_world(11.0, 22.0, -30.0) == pytest.approx((20.0, 10.0, 30.8))
    assert f.position_to_ned(20.0, 10.0, 30.8) == pytest.approx((11.0, 22.0, -30.0))


def test_heading_zero_puts_world_x_north_and_y_west() -> None:
    f = FrameMap(heading_rad=0.0)
    assert f.vector_to_world(1.0, 2.0, 3.0) == pytest.approx((1.0, -2.0, -3.0))


def test_frame_round_trips_and_is_a_proper_rotation() -> None:
    rng = np.random.default_rng(5)
    for _ in range(50):
        h = rng.uniform(-math.pi, math.pi)
        f = FrameMap(heading_rad=h, origin_ned=tuple(rng.uniform(-50, 50, 3)))
        p = tuple(rng.uniform(-200, 200, 3))
        assert f.position_to_ned(*f.position_to_world(*p)) == pytest.approx(p, abs=1e-9)
        m = np.array([f.vector_to_world(*e) for e in np.eye(3)]).T
        assert np.linalg.det(m) == pytest.approx(1.0)
        assert m @ m.T == pytest.approx(np.eye(3))


def test_attitude_matches_the_rotation_matrices() -> None:
    """R_world_flu = M R_ned_frd F with M the NED->world matrix, F = diag(1, -1, -1)."""
    rng = np.random.default_rng(7)
    flu_to_frd = np.diag([1.0, -1.0, -1.0])
    for _ in range(100):
        h = rng.uniform(-math.pi, math.pi)
        roll, pitch, yaw = rng.uniform(-1.2, 1.2), rng.uniform(-1.2, 1.2), rng.uniform(-3, 3)
        f = FrameMap(heading_rad=h)
        m = np.array([f.vector_to_world(*e) for e in np.eye(3)]).T
        expected = _zyx_of(m @ _rot_zyx(roll, pitch, yaw) @ flu_to_frd)
        got = f.attitude_to_world(roll, pitch, yaw)
        assert got[:2] == pytest.approx(expected[:2], abs=1e-9)
        assert math.remainder(got[2] - expected[2], 2 * math.pi) == pytest.approx(0.0, abs=1e-9)
        assert math.remainder(f.yaw_to_ned(got[2]) - yaw, 2 * math.pi) == pytest.approx(0.0)


def test_global_position_about_the_origin() -> None:
    f = FrameMap(origin_lla=(54.0, 10.0, 0.0))
    x, y, z = f.global_to_world(54.001, 10.002, 42.0)
    north = math.radians(0.001) * 6371008.8
    east = math.radians(0.002) * 6371008.8 * math.cos(math.radians(54.0))
    assert (x, y, z) == pytest.approx((east, north, 42.0))


# -- the bridge's handling, in process -----------------------------------------------------


def _wire(encoded, system: int = 1):
    """A message as the bridge gets it: packed by an autopilot (system 1), parsed back."""
    from pymavlink.dialects.v20 import common

    return common.MAVLink(None).parse_buffer(encoded.pack(common.MAVLink(None, system, 1)))[0]


def test_position_sources_power_and_landed(client) -> None:
    from pymavlink.dialects.v20 import common as mav

    from twin.devices.mavlink.bridge import MavlinkBridge
    from twin.devices.mavlink.links import UdpLink

    link = UdpLink(f"udpin:127.0.0.1:{_free_udp_port()}", 255, 191)
    m = mav.MAVLink(None)
    try:
        bridge = MavlinkBridge(client(), link, FrameMap(origin_lla=(54.0, 10.0, 0.0)))
        bridge.handle_mavlink(_wire(m.heartbeat_encode(2, 3, 0, 0, 4)), None, 0.0)
        assert bridge.target_system == 1 and bridge.current_state(0.0) is None
        # Only GLOBAL_POSITION_INT: 0.001 deg north, 120 m AMSL, 1 m/s east.
        fix = m.global_position_int_encode(0, 540010000, 100000000, 120000, 119200, 0, 100, 0, 0)
        bridge.handle_mavlink(_wire(fix), None, 1.0)
        s = bridge.current_state(1.0)
        north = math.radians(0.001) * 6371008.8
        assert (s.position.x, s.position.y, s.position.z) == pytest.approx((0.0, north, 120.0))
        assert (s.velocity.x, s.velocity.y) == pytest.approx((1.0, 0.0))
        # LOCAL_POSITION_NED is preferred while fresh; GLOBAL again once it is stale.
        bridge.handle_mavlink(_wire(m.local_position_ned_encode(0, 1, 2, -3, 0, 0, 0)), None, 1.1)
        assert bridge.current_state(1.2).position.z == pytest.approx(3.0)
        assert bridge.current_state(1.55).position.z == pytest.approx(3.0)
        bridge.handle_mavlink(_wire(fix), None, 1.6)
        assert bridge.current_state(1.7).position.z == pytest.approx(120.0)
        assert bridge.current_state(2.5) is None  # nothing fresh: nothing published
        # Power: SYS_STATUS until BATTERY_STATUS comes, which then wins (6 x 4 V x 20 A).
        status = m.sys_status_encode(0, 0, 0, 0, 24000, 1000, 50, 0, 0, 0, 0, 0, 0)
        bridge.handle_mavlink(_wire(status), None, 3.0)
        assert bridge.telemetry.power_w == pytest.approx(240.0)
        cells = [4000] * 6 + [65535] * 4
        battery = m.battery_status_encode(0, 0, 0, 2500, cells, 2000, -1, 5000, 70)
        bridge.handle_mavlink(_wire(battery), None, 3.5)
        bridge.handle_mavlink(_wire(status), None, 3.6)
        assert bridge.telemetry.power_w == pytest.approx(480.0)
        assert bridge.telemetry.energy_j == pytest.approx(500_000.0)  # 5000 hJ consumed
        bridge.handle_mavlink(_wire(m.extended_sys_state_encode(0, 1)), None, 3.7)
        assert bridge.telemetry.landed
        # Another system, a NaN attitude, garbage: counted, ignored, nothing changes.
        bridge.handle_mavlink(_wire(m.attitude_encode(0, 0.5, 0, 0, 0, 0, 0), 7), None, 4.0)
        bridge.handle_mavlink(_wire(m.attitude_encode(0, math.nan, 0, 0, 0, 0, 0)), None, 4.0)
        m.robust_parsing = True
        bridge.handle_mavlink(m.parse_buffer(b"\x00garbage")[0], None, 4.0)
        assert bridge.telemetry.attitude == (0.0, 0.0, 0.0)
        assert (bridge.c.ignored, bridge.c.rejected_fields, bridge.c.bad_data) == (1, 1, 1)
    finally:
        link.close()


# -- the bridge as a process ---------------------------------------------------------------


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Autopilot(threading.Thread):
    """A pretend autopilot: pymavlink's UDP connection toward the bridge, 50 Hz telemetry,
    collecting what the bridge sends back."""

    def __init__(self, port: int) -> None:
        super().__init__(daemon=True)
        os.environ["MAVLINK20"] = "1"
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="common"
        )
        self.local = (10.0, 20.0, -30.0, 1.0, 2.0, -0.5)  # n, e, d, vn, ve, vd
        self.attitude = (0.1, 0.2, 0.3)
        self.received: queue.SimpleQueue = queue.SimpleQueue()
        self.running = True

    def run(self) -> None:
        mav, i = self.conn.mav, 0
        while self.running:
            if i % 10 == 0:
                mav.heartbeat_send(2, 12, 0, 0, 4)  # quadrotor, PX4, active
            ms = i * 20
            mav.local_position_ned_send(ms, *self.local)
            mav.attitude_send(ms, *self.attitude, 0.0, 0.0, 0.0)
            mav.sys_status_send(0, 0, 0, 500, 24000, 1500, 80, 0, 0, 0, 0, 0, 0)
            while (m := self.conn.recv_match(blocking=False)) is not None:
                self.received.put(m)
            i += 1
            time.sleep(0.02)

    def stop(self) -> None:
        self.running = False
        self.join(timeout=2.0)
        self.conn.close()


@pytest.fixture
def bridge(router, twin_id):
    _, endpoint = router
    port = _free_udp_port()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.commands.mavlink",
            "--mavlink",
            f"udpin:127.0.0.1:{port}",
            "--connect",
            endpoint,
            "--twin-id",
            twin_id,
            "--origin-ned",
            "0,0,0.8",
        ],
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        yield proc, port
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()


def test_bridge_maps_telemetry_setpoints_and_survives_bad_input(
    bridge, client, twin_id, wait_until
) -> None:
    proc, port = bridge
    bus = client()
    states: queue.SimpleQueue[msgs.UavState] = queue.SimpleQueue()
    invalid: list[str] = []
    health: list[msgs.Health] = []

    def on_state(_s: str, payload: bytes) -> None:
        try:
            states.put(decode(msgs.UavState, payload))
        except InvalidMessage as err:
            invalid.append(str(err))

    bus.subscribe("uav/state", on_state)
    bus.subscribe("health/uav", lambda _s, p: health.append(decode(msgs.Health, p)))
    pilot = Autopilot(port)
    pilot.start()
    try:
        latest: list[msgs.UavState] = []

        def newest() -> msgs.UavState | None:
            while not states.empty():
                latest.append(states.get_nowait())
            return latest[-1] if latest else None

        def complete() -> bool:
            # A state goes out once a position is fresh; the attitude and SYS_STATUS of the
            # same 50 Hz round are separate datagrams and can land after it.
            s = newest()
            return s is not None and s.electrical_power_w != 0.0 and s.attitude_rpy.x != 0.0

        assert wait_until(complete, timeout_s=10.0), proc.stdout
        s = newest()
        # ENU world, origin 0.8 m below the EKF origin: (e, n, -d + 0.8).
        assert (s.position.x, s.position.y, s.position.z) == pytest.approx((20.0, 10.0, 30.8))
        assert (s.velocity.x, s.velocity.y, s.velocity.z) == pytest.approx((2.0, 1.0, 0.5))
        rpy = (s.attitude_rpy.x, s.attitude_rpy.y, s.attitude_rpy.z)
        assert rpy == pytest.approx((0.1, -0.2, math.pi / 2 - 0.3), abs=1e-6)  # float32 on wire
        assert s.electrical_power_w == pytest.approx(24.0 * 15.0)
        seqs = [m.header.seq for m in latest]  # every state so far, in arrival order
        assert s.header.source == "mavlink" and seqs == list(range(seqs[0], s.header.seq + 1))

        # The planner's setpoint -> SET_POSITION_TARGET_LOCAL_NED in the autopilot's NED.
        assert bus.wait_alive(["alive/uav"], timeout_s=5.0)
        pub = bus.publisher("uav/setpoint")
        sp = msgs.UavSetpoint(
            position=msgs.Vector3(x=5.0, y=6.0, z=40.8),
            velocity_ff=msgs.Vector3(x=0.1, y=0.2, z=0.3),
            yaw_rad=0.5,
        )
        got = []

        def setpoint_arrived() -> bool:
            while not pilot.received.empty():
                m = pilot.received.get_nowait()
                if m.get_type() == "SET_POSITION_TARGET_LOCAL_NED":
                    got.append(m)
            return bool(got)

        for seq in range(100):
            sp.header.seq, sp.header.source = seq, "planner"
            pub.put(sp)
            if wait_until(setpoint_arrived, timeout_s=0.05):
                break
        assert got, "no SET_POSITION_TARGET_LOCAL_NED reached the autopilot"
        t = got[0]
        assert (t.x, t.y, t.z) == pytest.approx((6.0, 5.0, -40.0), abs=1e-5)
        assert (t.vx, t.vy, t.vz) == pytest.approx((0.2, 0.1, -0.3), abs=1e-6)
        assert t.yaw == pytest.approx(math.pi / 2 - 0.5, abs=1e-6)
        assert t.coordinate_frame == 1  # MAV_FRAME_LOCAL_NED
        assert (t.target_system, t.target_component) == (1, 1)
        assert t.type_mask == 64 | 128 | 256 | 2048  # position, velocity and yaw used

        # Garbage datagrams (from the autopilot's socket and from a stranger) and NaN fields.
        stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        rng = np.random.default_rng(1)
        for _ in range(20):
            junk = bytes([0xFD]) + rng.bytes(40)
            stranger.sendto(junk, ("127.0.0.1", port))
            pilot.conn.write(rng.bytes(30))
        stranger.close()
        pilot.local = (float("nan"), 20.0, -30.0, 1.0, 2.0, -0.5)
        time.sleep(0.3)
        pilot.local = (12.0, 20.0, -30.0, 1.0, 2.0, -0.5)  # then a new, good position

        def moved() -> bool:
            s = newest()
            return s is not None and s.position.y == pytest.approx(12.0)

        assert wait_until(moved, timeout_s=5.0)
        assert proc.poll() is None, "the bridge died on bad input"
        assert not invalid, invalid  # nothing invalid was ever published

        def counted() -> bool:
            st = health[-1].stats if health else {}
            return st.get("mavlink_bad_data", 0) >= 1 and st.get("mavlink_rejected", 0) >= 1

        assert wait_until(counted, timeout_s=3.0), health[-1] if health else "no health"
        assert health[-1].stats["setpoints_sent"] >= 1
    finally:
        pilot.stop()
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=5.0) == 0


def test_bad_link_and_arguments_exit_2(router) -> None:
    _, endpoint = router
    for args, text in (
        (["--mavlink", "udpin:nohostport"], "udpin:HOST:PORT"),
        (["--mavlink", "udpin:127.0.0.1:14550", "--origin-ned", "1,2"], "--origin-ned"),
    ):
        out = subprocess.run(
            [sys.executable, "-m", "twin.commands.mavlink", *args, "--connect", endpoint],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=20,
        )
        assert out.returncode == 2, out.stderr
        assert text in out.stderr and "Traceback" not in out.stderr
