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

Clients cannot flood the console or hold the stop: what the server logs about them (bad
frames, unknown channels) is counted and shown at the 1st, 2nd, 4th, ... of each kind
(:class:`ClientNoise`), and a client that stopped reading is dropped at the stop
(:func:`stop_server`).
"""

from __future__ import annotations

import argparse
import collections
import logging
import os
import re
import socket
import struct
import sys
import threading
import time
from dataclasses import asdict, dataclass

import foxglove
import zenoh
from foxglove import Channel, Context, Schema
from foxglove.websocket import Capability
from google.protobuf.message import DecodeError, Message

from twin import recording
from twin.bus.config import BusConfig
from twin.bus.lifecycle import StopFlag, default_connect
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.topology import VIEWS
from twin.service.argtypes import bounded_int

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
TOKEN = VIEWS[NAME]
"""The bridge's liveliness token, declared once it serves (it publishes nothing)."""
EXIT_REFUSED = 2
"""Exit code when the bridge cannot start: the port is taken, the host does not resolve."""
STOP_S = 1.0
"""Wall time the server gets to close its clients' connections when it stops. A client that
stopped reading cannot be sent its close frame once its socket's buffers are full, and the
SDK waits for that without a bound (seen: SIGTERM ignored for over 40 s): it is dropped."""
MAX_NOISE_KINDS = 64
"""Kinds of client problems counted by name; more (text a client chose) share one kind."""
_NUMBERS = re.compile(r"\d+")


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

    def discard(self, taken: int = 0) -> None:
        """Drop and count what is queued, and ``taken`` samples taken but not bridged."""
        with self._lock:
            self.dropped += taken + len(self._items)
            self._items.clear()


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
    """Samples dropped because the bridge was behind (queue full, or unbridged at the stop)."""
    foreign: int = 0
    """Samples the bus dropped: not from their key's provider (twin.bus.session pinning)."""
    scene_skipped: int = 0
    """Messages no scene could be made of (NaN or infinity where the scene needs a number)."""
    client_errors: int = 0
    """Problems the server had with clients (bad frames, unknown channels, ...)."""
    clients_dropped: int = 0
    """Clients dropped at the stop because they did not read (their close could not be sent)."""


class ClientNoise(logging.Filter):
    """The SDK's warnings and errors (about its clients), thinned out like the services'
    rejected input: each kind (the text without its numbers) is let through at its 1st, 2nd,
    4th, 8th, ... time, with its count; all are counted (``total``). A handler's filter: the
    SDK logs to loggers of its own under ``foxglove.``."""

    def __init__(self) -> None:
        super().__init__()
        self.total = 0
        self._kinds: dict[str, int] = {}
        self._lock = threading.Lock()  # the SDK logs from several threads

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING or not record.name.startswith(f"{NAME}."):
            return True
        text = record.getMessage()
        kind = _NUMBERS.sub("#", text)
        with self._lock:
            self.total += 1
            if kind not in self._kinds and len(self._kinds) >= MAX_NOISE_KINDS:
                kind = "(other kinds)"
            n = self._kinds[kind] = self._kinds.get(kind, 0) + 1
        if n & (n - 1):
            return False
        record.msg, record.args = f"{text} (this kind so far: {n})", ()
        return True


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


def stop_server(server: foxglove.WebSocketServer) -> int:
    """Stop the server, in about :data:`STOP_S` at most; returns how many clients were dropped
    for not reading."""
    port = server.port  # first: while stop() runs, the server cannot be read
    stopping = threading.Thread(target=server.stop, name="foxglove-stop", daemon=True)
    stopping.start()
    stopping.join(STOP_S)
    if not stopping.is_alive():
        return 0
    dropped = drop_clients(port)
    stopping.join(STOP_S)
    if stopping.is_alive():
        log.warning("the server did not stop in %.0f s; exiting without it", 2 * STOP_S)
    return dropped


def drop_clients(port: int) -> int:
    """Reset this process's TCP connections on local ``port`` (the server's clients): a write
    blocked on one fails at once, and its socket closes with a reset, its buffers freed.
    Linux: the sockets are found in /proc/self/fd (the SDK gives no handle on them)."""
    dropped = 0
    for name in os.listdir("/proc/self/fd"):
        try:
            fd = os.dup(int(name))
        except OSError:  # closed meanwhile
            continue
        try:
            sock = socket.socket(fileno=fd)
        except OSError:  # not a socket
            os.close(fd)
            continue
        with sock:  # closes the duplicate only
            if _is_connection_on(sock, port):
                sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
                sock.shutdown(socket.SHUT_RDWR)
                dropped += 1
    return dropped


def _is_connection_on(sock: socket.socket, port: int) -> bool:
    """A connected TCP socket whose local port is ``port`` (not the listener: it has no peer)."""
    if sock.family not in (socket.AF_INET, socket.AF_INET6) or sock.type != socket.SOCK_STREAM:
        return False
    try:
        sock.getpeername()
    except OSError:
        return False
    return sock.getsockname()[1] == port


def _run_loop(
    bridge: Bridge, queue: SampleQueue, bus: Bus, server, stop: StopFlag, noise: ClientNoise
) -> None:
    """Take queued samples into the bridge until stopped; time and health on the way. What
    is still unbridged at the stop is dropped (counted)."""
    next_time = next_health = time.monotonic()
    left = 0
    while not stop:
        batch = queue.take()
        left = _bridge_until_stopped(bridge, batch, stop)
        if not batch:
            time.sleep(POLL_S)
        now = time.monotonic()
        if now >= next_time:
            server.broadcast_time(bridge.last_log_ns)
            next_time = now + TIME_PERIOD_S
        if now >= next_health:
            _sync_counts(bridge, queue, bus, noise)
            bridge.publish_health()
            next_health = now + HEALTH_PERIOD_S
    queue.discard(left)


def _bridge_until_stopped(bridge: Bridge, batch: list[tuple[str, bytes]], stop: StopFlag) -> int:
    """Bridge the batch, or its part before a stop (a batch of large messages takes
    seconds: the stop does not wait for it); returns how many were left."""
    for i, (suffix, payload) in enumerate(batch):
        if stop:
            return len(batch) - i
        bridge.handle(suffix, payload)
    return 0


def _sync_counts(bridge: Bridge, queue: SampleQueue, bus: Bus, noise: ClientNoise) -> None:
    """Counts kept elsewhere (the queue's drops, the bus's foreign samples, the clients'
    errors) into the stats."""
    bridge.stats.dropped = queue.dropped
    bridge.stats.foreign = sum(bus.foreign().values())
    bridge.stats.client_errors = noise.total


def serve(args: argparse.Namespace, stop: StopFlag, noise: ClientNoise) -> int:
    """Bridge the twin at ``args.connect`` to Foxglove clients until SIGINT/SIGTERM."""
    connect = args.connect or default_connect(args.twin_id)
    identity = NAME if args.secure else None
    try:
        bus = Bus(
            BusConfig(twin_id=args.twin_id, connect=connect, tls_dir=args.secure, identity=identity)
        )
    except (ValueError, OSError, zenoh.ZError) as exc:  # bad id or endpoint, no router or files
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
            _run_loop(bridge, queue, bus, server, stop, noise)
        finally:
            bridge.stats.clients_dropped = stop_server(server)
            _sync_counts(bridge, queue, bus, noise)
    counts = ", ".join(f"{k} {v}" for k, v in asdict(bridge.stats).items())
    log.info("stopped: %s (CPU %.1f s)", counts, time.process_time())
    return 0


port_number = bounded_int(0, 65535, "a port number")
"""argparse type of ``--port``: 0 (a free port) to 65535."""
