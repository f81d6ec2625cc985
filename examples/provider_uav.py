"""Example provider of the twin's ``uav`` service: the template for a real device.

It replaces the simulated UAV (``services/uav.py``) on a running twin and needs nothing of
tethertwin but the generated protobuf module ``twin/msgs/tethertwin_pb2.py`` (copy that one
file next to a device's code, or point ``--pb2`` at it) and ``eclipse-zenoh``:

* declares the liveliness token ``alive/uav/<zid>`` (its session's Zenoh id as the last
  chunk) after its subscriptions, so whoever sees the token can rely on them (the launcher
  waits for it before it starts the clock);
* sets the source info of every sample it publishes (its publisher's id, whose zid is the
  session's, and a sequence number): the twin takes ``uav/state`` and ``health/uav`` only
  from the session holding ``alive/uav`` (docs/interfaces.md, "Who may publish a key");
* publishes ``uav/state`` at ``--rate`` (50 Hz) in real time, stamped with a proper header:
  ``seq`` 0, 1, 2 ..., ``tick`` and ``sim_time_s`` of the twin's newest real-time clock (0
  before the first), ``source`` (``--source``);
* reads ``uav/setpoint`` (the planner's station) and holds it with a simple kinematic hover
  model (replace :class:`Hover` by the device's telemetry);
* publishes ``health/uav`` once a second (what the run summary reads: ``energy_j``,
  ``power_max_w``);
* checks what it receives (parse, header, finite, in range, ``seq`` increasing per source)
  and drops the rest, counted;
* stops on SIGINT/SIGTERM: the signal handler only sets a flag, the loop polls it, then the
  session is closed (its token vanishes at once).

It is real time only: a lockstep twin needs an ``ack/uav`` per granted tick, which a device
cannot give (docs/interfaces.md). Run the twin with the simulated UAV left out::

    twin launch --realtime --external uav --listen tcp/127.0.0.1:7447 &
    python examples/provider_uav.py --connect tcp/127.0.0.1:7447
    twin check uav --connect tcp/127.0.0.1:7447
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import queue
import signal
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import zenoh

REPO = Path(__file__).resolve().parents[1]
DEFAULT_PB2 = REPO / "twin" / "msgs" / "tethertwin_pb2.py"
SERVICE = "uav"
G = 9.81
MAX_SOURCES = 64  # setpoint publishers tracked; more is a flood
MAX_BACKLOG_S = 0.25  # late by more than this: skip ahead instead of catching up


def load_messages(path: Path):
    """Import the generated ``tethertwin_pb2`` module from ``path`` (no other twin code)."""
    spec = importlib.util.spec_from_file_location("tethertwin_pb2", path)
    if spec is None or spec.loader is None or not path.is_file():
        raise SystemExit(f"provider_uav: no generated protobuf module at {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules["tethertwin_pb2"] = module
    spec.loader.exec_module(module)
    return module


@contextmanager
def signals_blocked():
    """Block SIGINT/SIGTERM while Zenoh spawns threads: they inherit the mask, so signals are
    delivered to Python's main thread, where the handler runs."""
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


class StopFlag:
    """Set by SIGINT/SIGTERM; the main loop polls it (no Zenoh call in a signal handler)."""

    def __init__(self) -> None:
        self.requested = False
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._handler)

    def _handler(self, signum, frame) -> None:
        self.requested = True


class Hover:
    """Kinematic multirotor holding a station: velocity toward the setpoint (P gain, speed and
    acceleration limits), tilt from the acceleration, momentum-theory power. World frame:
    z up, SI units, attitude roll/pitch/yaw ZYX."""

    def __init__(self, position, mass_kg=6.0, disk_area_m2=0.5, merit=0.7) -> None:
        self.p = list(position)
        self.v = [0.0, 0.0, 0.0]
        self.a = [0.0, 0.0, 0.0]
        self.yaw = 0.0
        self.mass, self.area, self.merit = mass_kg, disk_area_m2, merit
        self.gain_per_s, self.v_max, self.a_max, self.yaw_tau_s = 0.8, 5.0, 3.0, 0.5
        self.energy_j = 0.0
        self.power_w = self.power_max_w = 0.0

    def step(self, dt, target, v_ff, yaw_target) -> None:
        k = self.gain_per_s
        v_want = [k * (t - p) + f for t, p, f in zip(target, self.p, v_ff, strict=True)]
        speed = math.sqrt(sum(c * c for c in v_want))
        if speed > self.v_max:
            v_want = [c * self.v_max / speed for c in v_want]
        a = [(w - v) / max(dt, 0.2) for w, v in zip(v_want, self.v, strict=True)]
        norm = math.sqrt(sum(c * c for c in a))
        if norm > self.a_max:
            a = [c * self.a_max / norm for c in a]
        self.a = a
        self.v = [v + c * dt for v, c in zip(self.v, a, strict=True)]
        self.p = [p + v * dt for p, v in zip(self.p, self.v, strict=True)]
        dyaw = math.remainder(yaw_target - self.yaw, 2 * math.pi)
        self.yaw = math.remainder(self.yaw + dyaw * min(1.0, dt / self.yaw_tau_s), 2 * math.pi)
        self.power_w = self.power(self.thrust())
        self.power_max_w = max(self.power_max_w, self.power_w)
        self.energy_j += self.power_w * dt

    def thrust(self) -> float:
        ax, ay, az = self.a
        return self.mass * math.sqrt(ax * ax + ay * ay + (G + az) ** 2)

    def power(self, thrust_n: float) -> float:
        return thrust_n**1.5 / math.sqrt(2 * 1.225 * self.area) / self.merit

    def attitude(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw (ZYX) that point the thrust along the acceleration plus gravity."""
        ax, ay, az = self.a
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        bx, by, bz = c * ax + s * ay, -s * ax + c * ay, G + az  # in the yawed frame
        return math.atan2(-by, math.hypot(bx, bz)), math.atan2(bx, bz), self.yaw


class Inputs:
    """Checks on received messages, the same as the twin's: a bad one is dropped, counted."""

    def __init__(self, pb) -> None:
        self.pb = pb
        self.last_seq: dict[tuple[str, str], int] = {}
        self.received = self.rejected = self.dropped = 0

    def accept(self, suffix: str, cls, payload: bytes):
        msg = cls()
        try:
            msg.ParseFromString(payload)
        except Exception:  # DecodeError, or a RuntimeWarning on bad UTF-8
            return self._reject(suffix, "does not parse")
        if not msg.HasField("header"):
            return self._reject(suffix, "no header")
        numbers = [msg.header.sim_time_s]
        if cls is self.pb.UavSetpoint:
            numbers += [msg.yaw_rad]
            for v, limit in ((msg.position, 1e5), (msg.velocity_ff, 50.0)):
                if not all(abs(c) <= limit for c in (v.x, v.y, v.z)):  # False for NaN too
                    return self._reject(suffix, f"vector out of range or not finite: {v}")
        elif cls is self.pb.Clock:
            numbers += [msg.sim_time_s, msg.dt_s]
        if not all(math.isfinite(x) for x in numbers):
            return self._reject(suffix, "a number is not finite")
        source_key = (suffix, msg.header.source)
        last = self.last_seq.get(source_key)
        if last is None and len(self.last_seq) >= MAX_SOURCES:
            return self._reject(suffix, "too many sources")
        if last is not None and msg.header.seq <= last:
            return self._reject(suffix, f"seq {msg.header.seq} after {last}")
        if last is not None:
            self.dropped += msg.header.seq - last - 1
        self.last_seq[source_key] = msg.header.seq
        self.received += 1
        return msg

    def _reject(self, suffix: str, why: str):
        self.rejected += 1
        if self.rejected & (self.rejected - 1) == 0:  # the 1st, 2nd, 4th, ... of them
            print(f"provider_uav: dropped {suffix}: {why} (#{self.rejected})", file=sys.stderr)
        return None


class StampedPublisher:
    """A Zenoh publisher whose samples carry their source info (publisher id, sequence)."""

    def __init__(self, pub: zenoh.Publisher) -> None:
        self._pub = pub
        self._sn = 0

    def put(self, payload: bytes) -> None:
        self._sn += 1
        self._pub.put(payload, source_info=zenoh.SourceInfo(self._pub.id, self._sn))


def zenoh_config(connect: list[str]) -> zenoh.Config:
    """A client session to the twin's router: explicit endpoints, no multicast scouting."""
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps("client"))
    conf.insert_json5("connect/endpoints", json.dumps(connect))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--connect", action="append", default=[], metavar="EP", help="router endpoint")
    p.add_argument("--twin-id", default="default", help="keys live under tethertwin/<id>/")
    p.add_argument("--rate", type=float, default=50.0, help="uav/state rate (Hz, default 50)")
    p.add_argument("--source", default="example-uav", help="header.source of what it publishes")
    p.add_argument("--start", default="23,0,50.8", help="initial position x,y,z (m, world)")
    p.add_argument("--pb2", type=Path, default=DEFAULT_PB2, help="path of tethertwin_pb2.py")
    args = p.parse_args(argv)
    if not 0.1 <= args.rate <= 1000.0:
        p.error("--rate must be in [0.1, 1000] Hz")
    try:
        start = [float(c) for c in args.start.split(",")]
    except ValueError:
        start = []
    if len(start) != 3 or not all(math.isfinite(c) for c in start):
        p.error(f"--start must be three numbers x,y,z, got {args.start!r}")
    pb = load_messages(args.pb2)
    prefix = f"tethertwin/{args.twin_id}/"
    stop = StopFlag()
    inbox: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()

    def on_sample(sample: zenoh.Sample) -> None:
        # Zenoh's thread: no work and no Zenoh call here, just hand the bytes over.
        inbox.put((str(sample.key_expr)[len(prefix) :], sample.payload.to_bytes()))

    def publisher(suffix: str, cls) -> StampedPublisher:
        return StampedPublisher(
            session.declare_publisher(
                prefix + suffix,
                encoding=zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(cls.DESCRIPTOR.full_name),
                congestion_control=zenoh.CongestionControl.BLOCK,
                reliability=zenoh.Reliability.RELIABLE,
            )
        )

    connect = args.connect or ["tcp/127.0.0.1:7447"]
    waiting = False
    while True:  # a device may well start before the twin: wait for its router
        try:
            with signals_blocked():
                session = zenoh.open(zenoh_config(connect))
            break
        except zenoh.ZError as exc:
            text = str(exc).split(" at /")[0]
            if "Unable to connect" not in text:  # a bad endpoint: no point in waiting
                print(f"provider_uav: cannot join the twin: {text}", file=sys.stderr)
                return 2
        if not waiting:
            print(f"provider_uav: waiting for the twin at {', '.join(connect)}", file=sys.stderr)
            waiting = True
        for _ in range(20):
            if stop.requested:
                return 0
            time.sleep(0.05)
    try:
        with signals_blocked():
            subs = [
                session.declare_subscriber(prefix + k, on_sample) for k in ("clock", "uav/setpoint")
            ]
        state_pub = publisher("uav/state", pb.UavState)
        health_pub = publisher(f"health/{SERVICE}", pb.Health)
        # After the subscriptions: whoever sees the token can rely on them.
        # The zid chunk binds the uav's keys to this session (what the source info says).
        token = session.liveliness().declare_token(prefix + f"alive/{SERVICE}/{session.zid()}")
        run(args, pb, stop, inbox, state_pub, health_pub, start)
        token.undeclare()
        for sub in subs:
            sub.undeclare()
    finally:
        session.close()
    return 0


def run(args, pb, stop, inbox, state_pub, health_pub, start) -> None:
    """The 50 Hz loop: take inputs, step the model, publish; until a signal."""
    dt = 1.0 / args.rate
    model = Hover(start)
    inputs = Inputs(pb)
    setpoint = None
    clock_tick, clock_time = 0, 0.0  # of the newest real-time clock; 0 before the first
    warned_lockstep = False
    seq = {"uav/state": 0, "health": 0}  # per key: 0, 1, 2, ...

    def stamp(msg, key: str, tick: int, sim_time_s: float) -> None:
        h = msg.header
        h.seq, h.tick, h.sim_time_s, h.source = seq[key], tick, sim_time_s, args.source
        seq[key] += 1

    started = next_tick = time.monotonic()
    next_health = started + 1.0
    while not stop.requested:
        while True:  # everything received since the last tick
            try:
                suffix, payload = inbox.get_nowait()
            except queue.Empty:
                break
            if suffix == "uav/setpoint":
                msg = inputs.accept(suffix, pb.UavSetpoint, payload)
                setpoint = setpoint if msg is None else msg
            elif suffix == "clock":
                clock = inputs.accept(suffix, pb.Clock, payload)
                if clock is None:
                    continue
                if clock.mode == pb.CLOCK_MODE_REALTIME:
                    clock_tick, clock_time = clock.tick, clock.sim_time_s
                elif not warned_lockstep:
                    warned_lockstep = True
                    print(
                        "provider_uav: the twin runs in lockstep, which needs ack/uav for every "
                        "granted tick; this provider is real time only (twin launch --realtime)",
                        file=sys.stderr,
                    )
        if setpoint is not None:
            sp = setpoint
            target = (sp.position.x, sp.position.y, sp.position.z)
            v_ff = (sp.velocity_ff.x, sp.velocity_ff.y, sp.velocity_ff.z)
            model.step(dt, target, v_ff, sp.yaw_rad)
        else:
            model.step(dt, start, (0.0, 0.0, 0.0), 0.0)
        roll, pitch, yaw = model.attitude()
        msg = pb.UavState(
            position=pb.Vector3(x=model.p[0], y=model.p[1], z=model.p[2]),
            velocity=pb.Vector3(x=model.v[0], y=model.v[1], z=model.v[2]),
            attitude_rpy=pb.Vector3(x=roll, y=pitch, z=yaw),
            thrust_n=model.thrust(),
            electrical_power_w=model.power_w,
            energy_j=model.energy_j,
        )
        stamp(msg, "uav/state", clock_tick, clock_time)
        state_pub.put(msg.SerializeToString())
        now = time.monotonic()
        if now >= next_health:
            health = pb.Health(
                service=SERVICE,
                received=inputs.received,
                dropped=inputs.dropped,
                rejected=inputs.rejected,
                published=seq["uav/state"],
                cpu_time_s=time.process_time(),
                stats={"energy_j": model.energy_j, "power_max_w": model.power_max_w},
            )
            stamp(health, "health", clock_tick, clock_time)
            health_pub.put(health.SerializeToString())
            next_health = now + 1.0
        # Absolute deadlines keep the mean rate exact through scheduling jitter (a short
        # backlog is caught up back to back); after a long stall, resume without a burst.
        next_tick += dt
        if next_tick < now - MAX_BACKLOG_S:
            next_tick = now
        while not stop.requested and (left := next_tick - time.monotonic()) > 0:
            time.sleep(min(left, 0.05))
    print(
        f"provider_uav: stopped after {seq['uav/state']} uav/state in "
        f"{time.monotonic() - started:.1f} s ({inputs.received} inputs, "
        f"{inputs.rejected} dropped as invalid)",
        file=sys.stderr,
    )


if __name__ == "__main__":
    sys.exit(main())
