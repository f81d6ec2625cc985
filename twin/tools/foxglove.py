"""``twin foxglove``: the twin live in Foxglove, over the Foxglove WebSocket protocol.

A read-only client of the twin's Zenoh network and a WebSocket server of ``foxglove-sdk``
(subprotocol ``foxglove.sdk.v1``, the same protocol as ``foxglove.websocket.v1``), bound to
127.0.0.1 by default. It offers the same channels a recording holds (docs/recording.md):

- one channel per key of the twin (``uav/state``, ``ack/winch``, ...), message encoding
  ``protobuf``, schema the ``FileDescriptorSet`` of ``tethertwin.proto`` named after the
  message (``tethertwin.v1.UavState``); the payload is the bytes the service published;
- the derived Foxglove scene channels of :class:`twin.recording.Foxglove3D`
  (``foxglove/transforms/*``, ``foxglove/scene``, ``foxglove/tether_points``,
  ``foxglove/log``);
- ``bridge/health`` (JSON, once a second of wall time): the bridge's own counts.

Log time = sim time (ns since 0, ``header.sim_time_s``); the server's time (the ``time``
capability) follows the newest sim time it bridged. A channel is advertised with the first
message of its key.

It never slows the twin: the Zenoh callback only appends to a bounded queue
(:class:`SampleQueue`); when the bridge falls behind, new samples are dropped and counted,
and the publishers are never held back. A payload that does not decode as its key's message,
or whose header has no usable sim time, is counted (``undecodable``) and not bridged. The
counts are in ``bridge/health`` and in the line printed at exit (SIGINT/SIGTERM: the server
is stopped and its port freed).
"""

from __future__ import annotations

import argparse
import collections
import logging
import sys
import threading
import time
from dataclasses import asdict, dataclass

import foxglove
import zenoh
from foxglove import Channel, Context, Schema
from foxglove.websocket import Capability
from google.protobuf.message import DecodeError, Message

from twin import msgs, recording
from twin.argtypes import bounded_int
from twin.runtime.bus import Bus, BusConfig, default_connect
from twin.runtime.process import StopFlag, die_with_parent

log = logging.getLogger("foxglove")

NAME = "foxglove"
DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
QUEUE_CAPACITY = 20000
"""Samples the bridge may fall behind by before it drops (~2 s of lockstep at full speed)."""
BATCH = 5000
POLL_S = 0.002
"""Sleep when nothing is queued (wall s)."""
TIME_PERIOD_S = 0.1
"""How often the server's time is sent to the clients (wall s)."""
HEALTH_PERIOD_S = 1.0
"""How often ``bridge/health`` is published (wall s)."""
HEALTH_TOPIC = "bridge/health"
TOKEN = f"alive/{NAME}"
"""The bridge's liveliness token, declared once it serves (it publishes nothing)."""
EXIT_REFUSED = 2
"""Exit code when the bridge cannot start: the port is taken, the host does not resolve."""


class SampleQueue:
    """A bounded queue between Zenoh's callback thread and the bridge's loop.

    ``offer`` never blocks and never waits for the loop: when ``capacity`` samples are
    queued, the new one is dropped and counted (the publishers are never held back).
    """

    def __init__(self, capacity: int = QUEUE_CAPACITY) -> None:
        self.capacity = capacity
        self.dropped = 0
        self._items: collections.deque[tuple[str, bytes]] = collections.deque()
        self._lock = threading.Lock()

    def offer(self, suffix: str, payload: bytes) -> None:
        """Queue one sample, or drop and count it when the queue is full (Zenoh callback)."""
        with self._lock:
            if len(self._items) >= self.capacity:
                self.dropped += 1
            else:
                self._items.append((suffix, payload))

    def take(self, max_n: int = BATCH) -> list[tuple[str, bytes]]:
        """Up to ``max_n`` samples, oldest first; [] when empty."""
        with self._lock:
            n = min(max_n, len(self._items))
            return [self._items.popleft() for _ in range(n)]


@dataclass
class BridgeStats:
    """What the bridge did, since it started (counts of messages)."""

    received: int = 0
    """Samples taken from the queue."""
    bridged: int = 0
    """Twin payloads sent on their key's channel."""
    derived: int = 0
    """Derived scene messages sent (``foxglove/*``)."""
    undecodable: int = 0
    """Payloads not decoding as their key's message, or without a usable sim time."""
    unknown_key: int = 0
    """Samples on a key no message type is known for (not bridged)."""
    dropped: int = 0
    """Samples dropped because the bridge was behind (queue full)."""
    foreign: int = 0
    """Samples the bus dropped: not from their key's provider (twin.runtime.bus pinning)."""
    scene_skipped: int = 0
    """Messages no scene could be made of (NaN or infinity where the scene needs a number)."""


class Bridge:
    """Twin payloads to Foxglove channels of one ``foxglove.Context`` (no Zenoh here).

    ``scene_period_s`` (sim time) thins out the derived scene and point cloud, as the
    recorder's ``--scene-hz`` does (0: every tether/state).
    """

    def __init__(self, context: Context, scene_period_s: float = 1.0 / recording.SCENE_HZ) -> None:
        self.context = context
        self.stats = BridgeStats()
        self.scene = recording.Foxglove3D(scene_period_s)
        self.last_log_ns = 0
        self._channels: dict[str, tuple[Channel, type[Message]] | None] = {}
        self._health = Channel(HEALTH_TOPIC, message_encoding="json", context=context)

    def _channel(self, topic: str, cls: type[Message] | None) -> tuple[Channel, type] | None:
        """The channel of a topic and its message class, made (and advertised) on the topic's
        first message; None for a topic without a message class (also remembered)."""
        if topic in self._channels:
            return self._channels[topic]
        made = None
        if cls is not None:
            schema = Schema(
                name=cls.DESCRIPTOR.full_name, encoding="protobuf", data=recording.schema_data(cls)
            )
            channel = Channel(
                topic, schema=schema, message_encoding="protobuf", context=self.context
            )
            made = (channel, cls)
        self._channels[topic] = made
        return made

    def _key_channel(self, suffix: str) -> tuple[Channel, type] | None:
        """The channel of a twin key (the message type is looked up once per key)."""
        if suffix in self._channels:
            return self._channels[suffix]
        return self._channel(suffix, msgs.message_type_for(suffix))

    def handle(self, suffix: str, payload: bytes) -> None:
        """Bridge one sample of key ``suffix``, and what the scene derives from it."""
        self.stats.received += 1
        entry = self._key_channel(suffix)
        if entry is None:
            self.stats.unknown_key += 1
            return
        channel, cls = entry
        try:
            msg = cls.FromString(payload)
        except DecodeError:
            self.stats.undecodable += 1
            return
        # Every twin message starts with a Header; the sim time must be able to stamp it.
        if not (msg.HasField("header") and recording.plausible_time(msg.header.sim_time_s)):
            self.stats.undecodable += 1
            return
        log_ns = round(msg.header.sim_time_s * 1e9)
        self.last_log_ns = max(self.last_log_ns, log_ns)
        channel.log(payload, log_time=log_ns)
        self.stats.bridged += 1
        for topic, derived in self.scene.feed(suffix, payload, log_ns):
            derived_channel, _ = self._channel(topic, type(derived))
            derived_channel.log(derived.SerializeToString(), log_time=log_ns)
            self.stats.derived += 1
        self.stats.scene_skipped = self.scene.skipped

    def publish_health(self) -> None:
        """The counts on ``bridge/health`` (JSON), at the newest sim time bridged."""
        self._health.log(asdict(self.stats), log_time=self.last_log_ns)


def start_server(context: Context, host: str, port: int, twin_id: str) -> foxglove.WebSocketServer:
    """The WebSocket server on ``host:port`` (port 0: a free one); RuntimeError if it cannot."""
    return foxglove.start_server(
        name=f"tethertwin {twin_id}",
        host=host,
        port=port,
        context=context,
        capabilities=[Capability.Time],
        supported_encodings=["protobuf", "json"],
    )


def _run_loop(bridge: Bridge, queue: SampleQueue, bus: Bus, server, stop: StopFlag) -> None:
    """Take queued samples into the bridge until stopped; time and health on the way."""
    next_time = next_health = time.monotonic()
    while not stop:
        batch = queue.take()
        for suffix, payload in batch:
            bridge.handle(suffix, payload)
        if not batch:
            time.sleep(POLL_S)
        now = time.monotonic()
        if now >= next_time:
            server.broadcast_time(bridge.last_log_ns)
            next_time = now + TIME_PERIOD_S
        if now >= next_health:
            _sync_counts(bridge, queue, bus)
            bridge.publish_health()
            next_health = now + HEALTH_PERIOD_S


def _sync_counts(bridge: Bridge, queue: SampleQueue, bus: Bus) -> None:
    """Counts kept elsewhere (the queue's drops, the bus's foreign samples) into the stats."""
    bridge.stats.dropped = queue.dropped
    bridge.stats.foreign = sum(bus.foreign().values())


def serve(args: argparse.Namespace, stop: StopFlag) -> int:
    """Bridge the twin at ``args.connect`` to Foxglove clients until SIGINT/SIGTERM."""
    connect = args.connect or default_connect(args.twin_id)
    try:
        bus = Bus(BusConfig(twin_id=args.twin_id, connect=connect))
    except (ValueError, zenoh.ZError) as exc:  # a bad twin id or endpoint, no router there
        print(f"twin foxglove: error: cannot join {', '.join(connect)}: {exc}", file=sys.stderr)
        return EXIT_REFUSED
    with bus:
        queue = SampleQueue(args.queue)
        bus.subscribe("**", queue.offer)  # first: once the port is open, nothing is missed
        context = Context()
        try:
            server = start_server(context, args.host, args.port, args.twin_id)
        except RuntimeError as exc:  # foxglove's error: port taken, host unknown
            where = f"{args.host}:{args.port}"
            print(f"twin foxglove: error: cannot serve on {where}: {exc}", file=sys.stderr)
            return EXIT_REFUSED
        bridge = Bridge(context, 1.0 / args.scene_hz if args.scene_hz > 0 else 0.0)
        bus.declare_token(TOKEN)  # serving: twin launch starts the clock once it sees this
        try:
            log.info(
                "twin %s at %s live on ws://%s:%d (Foxglove: Open connection)",
                args.twin_id,
                ", ".join(connect),
                args.host,
                server.port,
            )
            _run_loop(bridge, queue, bus, server, stop)
            _sync_counts(bridge, queue, bus)
        finally:
            server.stop()
    counts = ", ".join(f"{k} {v}" for k, v in asdict(bridge.stats).items())
    log.info("stopped: %s (CPU %.1f s)", counts, time.process_time())
    return 0


port_number = bounded_int(0, 65535, "a port number")
"""argparse type of ``--port``: 0 (a free port) to 65535."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The options of ``twin foxglove`` (and of ``python -m twin.tools.foxglove``)."""
    p.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="EP",
        help="Zenoh endpoint of the twin's router (repeatable; default: the endpoint file "
        "twin launch writes for --twin-id, else tcp/127.0.0.1:7447)",
    )
    p.add_argument("--twin-id", default="default", help="twin namespace: keys tethertwin/<id>/...")
    p.add_argument(
        "--port",
        type=port_number,
        default=DEFAULT_PORT,
        help="WebSocket port (default %(default)s; 0: a free one, printed)",
    )
    p.add_argument(
        "--host",
        default=DEFAULT_HOST,
        help="address to bind (default %(default)s: this machine only; 0.0.0.0 exposes the "
        "twin's data, unauthenticated, to the network)",
    )
    p.add_argument(
        "--scene-hz",
        type=float,
        default=recording.SCENE_HZ,
        metavar="HZ",
        help=f"rate (sim time) of the derived scene (default {recording.SCENE_HZ:g}; 0: every "
        "tether/state)",
    )
    p.add_argument(
        "--queue",
        type=int,
        default=QUEUE_CAPACITY,
        metavar="N",
        help="samples the bridge may fall behind by before it drops new ones (counted); "
        "default %(default)s",
    )
    p.add_argument(
        "--parent-pid",
        type=int,
        help="exit when this process (twin launch) dies (Linux PR_SET_PDEATHSIG)",
    )


DESCRIPTION = (
    "Serve the twin live to Foxglove over WebSocket (foxglove-sdk): every key of the twin "
    "with its protobuf schema, plus the derived 3-D scene channels of recordings, log time = "
    "sim time. Read-only; never slows the twin (drops and counts when behind). In Foxglove: "
    "Open connection -> Foxglove WebSocket -> ws://127.0.0.1:8765. Stops on Ctrl-C/SIGTERM."
)


def add_foxglove_cli(sub: argparse._SubParsersAction) -> None:
    """Register ``twin foxglove``."""
    p = sub.add_parser(
        "foxglove", help="serve the live twin to Foxglove (WebSocket)", description=DESCRIPTION
    )
    add_arguments(p)
    p.set_defaults(func=run_cli)


def run_cli(args: argparse.Namespace) -> int:
    """``twin foxglove``: 0 stopped cleanly, 2 could not start."""
    logging.basicConfig(level=logging.INFO, format=f"{NAME}: %(message)s")
    stop = StopFlag()
    if args.parent_pid:
        die_with_parent(args.parent_pid)
    return serve(args, stop)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``python -m twin.tools.foxglove`` (what ``twin launch --foxglove`` runs)."""
    p = argparse.ArgumentParser(prog="twin foxglove", description=DESCRIPTION)
    add_arguments(p)
    return run_cli(p.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
