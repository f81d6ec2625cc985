"""The Zenoh layer every tethertwin process uses.

One :class:`Bus` is one Zenoh session bound to one twin: keys are ``tethertwin/<twin-id>/<suffix>``
and every method takes the suffix only. The topology is a star: the launcher hosts an embedded
router (:func:`start_router`) and each service opens a client session to it, so no zenohd and
no multicast are needed (containers and CI often have no multicast).

Rules baked in here (see docs "Pitfalls" in ARCHITECTURE.md):

- Publishing is reliable with congestion control BLOCK: once the queues towards a lagging
  subscriber are full (socket buffers and Zenoh queues, tens of MB), the publisher waits
  instead of dropping. Zenoh closes a link that stays blocked for 5 s (its
  ``wait_before_close``), losing what was queued: the stalled side's token flaps and sequence
  numbers show the gap.
- Callbacks run on a Python thread zenoh-python feeds from its network thread. They must
  return quickly and must not call Zenoh (put, declare, get): push the payload into a
  ``queue.SimpleQueue`` and handle it in the service's own thread. A stuck callback stalls
  its session's link and, through BLOCK, the publishers feeding it.
- The session is always closed (``with Bus(...)``, ``close()``, on garbage collection, and at
  interpreter exit before threads are joined): a session left open with callback subscribers
  hangs the interpreter at exit, because zenoh-python runs each callback on a non-daemon thread.
- A publisher cannot tell when a remote subscriber is in place: subscribers declare a liveliness
  token after their subscriptions and publishers wait for it (:meth:`Bus.wait_alive`).
- SIGINT/SIGTERM are blocked while the session spawns its threads, so signals land in
  Python's threads; handle them with :class:`StopFlag` (set a flag, poll it with short sleeps).
- Open sessions only in the process that uses them: a process forked after opening a session
  hangs. Start services with ``subprocess`` (or multiprocessing's ``spawn``).
"""

from __future__ import annotations

import atexit
import json
import logging
import signal
import socket
import threading
import time
import weakref
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType, TracebackType
from typing import Any

import zenoh
from google.protobuf.message import Message

from twin.msgs import message_type_for

log = logging.getLogger(__name__)

ROOT = "tethertwin"
MODES = ("client", "peer", "router")
#: Missed keep-alives per lease before a link is declared dead (lease / 4 between messages).
KEEP_ALIVE = 4

Payload = Message | bytes | bytearray | memoryview
DataCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[[str, bool], None]

_FORBIDDEN_IN_ID = set("/*$?#") | set(" \t\n")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    """``tcp/127.0.0.1:<port>``, on a free port when ``port`` is None."""
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


@dataclass
class BusConfig:
    """How a process joins the twin's Zenoh network.

    twin_id:  namespace chunk, keys live under ``tethertwin/<twin_id>/``.
    mode:     "client" (services), "router" (the launcher), or "peer".
    connect:  endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
    listen:   endpoints to listen on (router); empty means none, never Zenoh's 0.0.0.0 default.
    lease_ms: link lease (ms); a hung peer is declared dead after about one lease. 800 ms by
              default, so a hung service is reported within a second.
    tls_dir:  directory written by ``twin secure init`` (twin/secure.py): mutual TLS and, on
              a router, the access control in ``acl.json5``. ``tcp/`` endpoints become
              ``tls/`` (same host and port); other protocols are refused, and only TLS links
              are accepted. A router presents ``router.pem`` and requires a client
              certificate from the twin's CA; a client presents ``<identity>.pem`` and checks
              the router's certificate against ``ca.pem`` and the endpoint's host name or IP.
              Client and router modes only (a peer could link to peers past the router's ACL).
    identity: whose certificate a client presents (the service name: the ACL knows it by its
              common name); required for a client with tls_dir. A router uses ``router``
              unless told otherwise.
    """

    twin_id: str = "default"
    mode: str = "client"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    lease_ms: int = 800
    tls_dir: str | None = None
    identity: str | None = None


def _validate(cfg: BusConfig) -> None:
    check_twin_id(cfg.twin_id)
    if cfg.mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {cfg.mode!r}")
    if cfg.mode == "client" and not cfg.connect:
        raise ValueError("a client needs connect endpoints (multicast scouting is off)")
    if cfg.mode == "router" and not cfg.listen:
        raise ValueError("a router needs listen endpoints")
    if cfg.lease_ms < 100:
        raise ValueError(f"lease_ms must be >= 100, got {cfg.lease_ms}")
    if cfg.tls_dir is not None:
        if cfg.mode == "peer":
            raise ValueError("TLS (tls_dir) supports client and router modes, not peer")
        if cfg.mode == "client" and not cfg.identity:
            raise ValueError("a TLS client needs an identity (the service whose certificate)")


def make_config(cfg: BusConfig) -> zenoh.Config:
    """The Zenoh config for ``cfg``: explicit endpoints, no multicast, < 1 s failure detection."""
    _validate(cfg)
    zc = zenoh.Config()

    def put(path: str, value: Any) -> None:
        zc.insert_json5(path, json.dumps(value))

    tls = cfg.tls_dir is not None
    put("mode", cfg.mode)
    put("connect/endpoints", [tls_endpoint(e) for e in cfg.connect] if tls else list(cfg.connect))
    # Explicit, even when empty: a router's default listens on tcp/[::]:7447 (all interfaces).
    put("listen/endpoints", [tls_endpoint(e) for e in cfg.listen] if tls else list(cfg.listen))
    put("scouting/multicast/enabled", False)
    # Without multicast nothing is scouted, and the default delay makes a router's or peer's
    # open() wait 500 ms for nothing.
    put("scouting/delay", 0)
    # Clients learn everything from their router; gossip only helps peers find each other
    # through a router, so keep it for peer and router modes.
    put("scouting/gossip/enabled", cfg.mode != "client")
    put("transport/link/tx/lease", cfg.lease_ms)
    put("transport/link/tx/keep_alive", KEEP_ALIVE)
    if tls:
        _configure_tls(cfg, zc, put)
    return zc


# -- TLS and access control (files written by ``twin secure init``, twin/secure.py) ----------

#: Base name of the CA's files in a tls_dir (``ca.pem``; ``ca.key`` never leaves the operator).
CA_NAME = "ca"
#: Identity (file base name) of the router's certificate.
ROUTER_IDENTITY = "router"
#: The router's access_control section (JSON5) in a tls_dir.
ACL_FILE = "acl.json5"


def tls_files(tls_dir: str | Path, identity: str) -> dict[str, Path]:
    """Paths of ``identity``'s files in ``tls_dir``: {"ca", "cert", "key"} (may not exist)."""
    root = Path(tls_dir)
    return {
        "ca": root / f"{CA_NAME}.pem",
        "cert": root / f"{identity}.pem",
        "key": root / f"{identity}.key",
    }


def tls_endpoint(endpoint: str) -> str:
    """``tcp/host:port`` -> ``tls/host:port``; a ``tls/`` endpoint is kept; others raise."""
    proto, sep, rest = endpoint.partition("/")
    if not sep or not rest:
        raise ValueError(f"endpoint must be <protocol>/<address>, got {endpoint!r}")
    if proto in ("tcp", "tls"):
        return f"tls/{rest}"
    raise ValueError(f"with TLS an endpoint must be tcp/ or tls/, got {endpoint!r}")


def _configure_tls(cfg: BusConfig, zc: zenoh.Config, put: Callable[[str, Any], None]) -> None:
    assert cfg.tls_dir is not None
    root = Path(cfg.tls_dir).expanduser().resolve()
    if not root.is_dir():
        raise FileNotFoundError(
            f"TLS directory {cfg.tls_dir!r} does not exist (make one with: twin secure init DIR)"
        )
    identity = cfg.identity or ROUTER_IDENTITY
    files = tls_files(root, identity)
    needed = dict(files)
    if cfg.mode == "router":
        needed["acl"] = root / ACL_FILE
    missing = [str(p) for p in needed.values() if not p.is_file()]
    if missing:
        raise FileNotFoundError(
            f"TLS files missing for {identity!r}: {', '.join(missing)} "
            "(twin secure init DIR --services ... makes them)"
        )
    if files["key"].stat().st_mode & 0o077:
        log.warning("%s is readable by other users: chmod 600 it", files["key"])
    # Only TLS links, in and out: a plain tcp/ endpoint or listener cannot slip in.
    put("transport/link/protocols", ["tls"])
    put("transport/link/tls/root_ca_certificate", str(files["ca"]))
    # Mutual TLS: the router requires a certificate from the CA, a client presents its own.
    put("transport/link/tls/enable_mtls", True)
    put("transport/link/tls/verify_name_on_connect", True)
    if cfg.mode == "router":
        put("transport/link/tls/listen_certificate", str(files["cert"]))
        put("transport/link/tls/listen_private_key", str(files["key"]))
    # A client's certificate; also a router's when it links to another router.
    put("transport/link/tls/connect_certificate", str(files["cert"]))
    put("transport/link/tls/connect_private_key", str(files["key"]))
    if cfg.mode == "router":
        # JSON5 (comments allowed), parsed by Zenoh itself; a broken file fails open() loudly.
        zc.insert_json5("access_control", needed["acl"].read_text())


def check_twin_id(twin_id: str) -> str:
    """Return ``twin_id`` if it is a single, non-wild key chunk; else raise ValueError."""
    if not twin_id or _FORBIDDEN_IN_ID & set(twin_id):
        raise ValueError(f"twin id must be one non-empty key chunk without /*$?#, got {twin_id!r}")
    return twin_id


def key(twin_id: str, suffix: str) -> str:
    """Full key ``tethertwin/<twin_id>/<suffix>``; ``suffix`` may hold wildcards (* or **)."""
    check_twin_id(twin_id)
    if not suffix or suffix.startswith("/") or suffix.endswith("/") or "//" in suffix:
        raise ValueError(f"key suffix must be chunks separated by single '/', got {suffix!r}")
    return f"{ROOT}/{twin_id}/{suffix}"


def suffix_of(twin_id: str, full_key: str) -> str:
    """Inverse of :func:`key`: ``tethertwin/<twin_id>/usv/state`` -> ``usv/state``."""
    prefix = f"{ROOT}/{check_twin_id(twin_id)}/"
    if not full_key.startswith(prefix) or len(full_key) == len(prefix):
        raise ValueError(f"{full_key!r} is not a key of twin {twin_id!r}")
    return full_key[len(prefix) :]


def _encoding_for(suffix: str) -> zenoh.Encoding:
    """application/protobuf with the message's full name as schema, when the key is known."""
    cls = message_type_for(suffix)
    if cls is None:
        return zenoh.Encoding.APPLICATION_OCTET_STREAM
    return zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(cls.DESCRIPTOR.full_name)


def _serialise(suffix: str, msg: Payload) -> bytes:
    """Bytes to put on ``suffix``; a message must be of the type :data:`twin.msgs.KEYS` says."""
    if isinstance(msg, Message):
        expected = message_type_for(suffix)
        if expected is not None and not isinstance(msg, expected):
            raise TypeError(
                f"key {suffix!r} carries {expected.DESCRIPTOR.full_name}, "
                f"not {msg.DESCRIPTOR.full_name}"
            )
        return msg.SerializeToString()
    if isinstance(msg, bytes | bytearray | memoryview):
        return bytes(msg)
    raise TypeError(f"payload must be a protobuf message or bytes, not {type(msg).__name__}")


@contextmanager
def _signals_blocked() -> Iterator[None]:
    """Block SIGINT/SIGTERM in this thread while Zenoh spawns its runtime threads.

    Threads inherit the signal mask, so Zenoh's threads never take these signals and the
    kernel delivers them to a Python thread, where handlers run and blocking calls wake up.
    """
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _close_session(session: zenoh.Session) -> None:
    # Runs from close(), from garbage collection, or at interpreter exit: must not touch the
    # Bus object itself (weakref.finalize would keep it alive).
    try:
        session.close()
    except Exception:  # closing must never raise at exit
        log.exception("closing the Zenoh session failed")


# Finalizers of the sessions still open, closed before the interpreter joins threads.
_open_sessions: set[weakref.finalize] = set()


def _close_open_sessions() -> None:
    for fin in list(_open_sessions):
        fin()
    _open_sessions.clear()


# zenoh-python runs each callback subscriber on a non-daemon Python thread that ends only when
# its session closes, and the interpreter joins non-daemon threads BEFORE atexit handlers run:
# a plain atexit hook never gets its turn. threading._register_atexit (CPython 3.9+, what
# concurrent.futures uses) runs before that join; fall back to atexit elsewhere.
getattr(threading, "_register_atexit", atexit.register)(_close_open_sessions)


class Inbox:
    """A subscription whose samples wait in Zenoh's queue (:meth:`Bus.inbox`)."""

    def __init__(self, sub: zenoh.Subscriber, suffix_of: Callable[[str], str]) -> None:
        self._sub = sub
        self._suffix_of = suffix_of

    def take(self, max_n: int = 5000) -> list[tuple[str, bytes]]:
        """Up to ``max_n`` queued (suffix, payload) pairs, oldest first; [] when empty."""
        out = []
        while len(out) < max_n:
            sample = self._sub.try_recv()
            if sample is None:
                break
            if sample.kind == zenoh.SampleKind.PUT:  # a delete carries no message
                out.append((self._suffix_of(str(sample.key_expr)), sample.payload.to_bytes()))
        return out


class Publisher:
    """A declared publisher on one key: reliable, congestion control BLOCK.

    ``put`` blocks when the network queues towards a subscriber are full, instead of dropping.
    A subscriber declared elsewhere only receives puts made after its declaration reached the
    router; wait for the subscriber's liveliness token (:meth:`Bus.wait_alive`) first. Zenoh's
    own matching status cannot tell: a client's publisher reports "matched" from the start.
    """

    def __init__(self, zpub: zenoh.Publisher, suffix: str) -> None:
        self._pub = zpub
        self.suffix = suffix

    @property
    def key_expr(self) -> str:
        """The full key this publisher puts on."""
        return str(self._pub.key_expr)

    def put(self, msg: Payload) -> None:
        """Publish a protobuf message (serialised here) or pre-serialised bytes."""
        self._pub.put(_serialise(self.suffix, msg))

    def undeclare(self) -> None:
        """Stop publishing on this key."""
        self._pub.undeclare()


class Bus:
    """A Zenoh session for one twin. Use as a context manager, or call :meth:`close`.

    Entities declared through the bus (subscribers, tokens, publishers) live until the bus is
    closed; each declare method also returns the Zenoh object so it can be undeclared earlier.
    """

    def __init__(self, cfg: BusConfig | None = None) -> None:
        self.cfg = cfg if cfg is not None else BusConfig()
        self.twin_id = self.cfg.twin_id
        self._prefix = f"{ROOT}/{self.twin_id}/"
        zcfg = make_config(self.cfg)
        with _signals_blocked():
            self._session = zenoh.open(zcfg)
        # Safety net: close on garbage collection or at interpreter exit even if the owner
        # forgot, because an open session with callbacks hangs the interpreter at exit.
        self._finalizer = weakref.finalize(self, _close_session, self._session)
        _open_sessions.add(self._finalizer)
        self._lock = threading.Lock()
        # Zenoh undeclares an entity when its Python object is dropped: hold them all.
        self._entities: list[Any] = []
        self._publishers: dict[str, Publisher] = {}
        # Per liveliness watcher: its full key pattern and the suffixes it sees alive now.
        self._watched: dict[int, tuple[zenoh.KeyExpr, set[str]]] = {}

    # -- lifecycle -----------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran (or the finalizer did)."""
        return not self._finalizer.alive

    def close(self) -> None:
        """Close the session (undeclares everything). Idempotent."""
        self._finalizer()
        _open_sessions.discard(self._finalizer)
        with self._lock:
            self._entities.clear()
            self._publishers.clear()

    def __enter__(self) -> Bus:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    @property
    def session(self) -> zenoh.Session:
        """The underlying Zenoh session, for what this class does not wrap."""
        self._check_open()
        return self._session

    def key(self, suffix: str) -> str:
        """Full key of ``suffix`` in this bus's twin."""
        return key(self.twin_id, suffix)

    def _check_open(self) -> None:
        if self.closed:
            raise RuntimeError("the bus is closed")

    def _keep(self, entity: Any) -> Any:
        with self._lock:
            self._entities.append(entity)
        return entity

    def _suffix(self, full_key: str) -> str:
        # Keys delivered to this twin's subscriptions always carry the prefix.
        return full_key[len(self._prefix) :] if full_key.startswith(self._prefix) else full_key

    # -- publish -------------------------------------------------------------------------

    def publisher(self, suffix: str, *, express: bool = False) -> Publisher:
        """Declare a publisher on ``suffix`` (reliable, BLOCK, protobuf encoding with schema).

        ``express`` sends each message at once instead of letting Zenoh batch under load:
        lower latency, lower throughput.
        """
        self._check_open()
        zpub = self._session.declare_publisher(
            self.key(suffix),
            encoding=_encoding_for(suffix),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            express=express,
        )
        pub = Publisher(zpub, suffix)
        self._keep(pub)
        return pub

    def put(self, suffix: str, msg: Payload) -> None:
        """One-off publish on ``suffix``, through a publisher cached per key."""
        with self._lock:
            pub = self._publishers.get(suffix)
        if pub is None:
            pub = self.publisher(suffix)
            with self._lock:
                pub = self._publishers.setdefault(suffix, pub)
        pub.put(msg)

    # -- subscribe -----------------------------------------------------------------------

    def subscribe(self, pattern_suffix: str, callback: DataCallback) -> zenoh.Subscriber:
        """Call ``callback(suffix, payload)`` for every sample on ``pattern_suffix``.

        ``pattern_suffix`` may use Zenoh wildcards (``health/*``, ``**``). The callback runs on
        a Zenoh thread: it must not block or call Zenoh; push into a queue instead. Exceptions
        it raises are logged and swallowed so one bad message cannot kill the link.

        Samples wait in socket buffers and Zenoh queues (tens of MB) before BLOCK throttles the
        publisher, so a slow callback first shows as latency: compare the header's sim time.
        """
        self._check_open()

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return  # a delete carries no message
            suffix = self._suffix(str(sample.key_expr))
            try:
                callback(suffix, sample.payload.to_bytes())
            except Exception:
                log.exception("subscriber callback failed on %s", suffix)

        with _signals_blocked():  # the callback's Python thread is spawned here
            sub = self._session.declare_subscriber(self.key(pattern_suffix), on_sample)
        return self._keep(sub)

    def inbox(self, pattern_suffix: str, capacity: int = 65536) -> Inbox:
        """Samples on ``pattern_suffix`` queued inside Zenoh, taken in batches by polling.

        No Python thread and no wake-up per sample, unlike :meth:`subscribe`: for a consumer
        of everything (the recorder), where those cost more than the work. A full queue
        holds the link back (nothing is dropped).
        """
        self._check_open()
        sub = self._session.declare_subscriber(
            self.key(pattern_suffix), zenoh.handlers.FifoChannel(capacity)
        )
        return Inbox(self._keep(sub), self._suffix)

    # -- liveliness ----------------------------------------------------------------------

    def declare_token(self, suffix: str) -> zenoh.LivelinessToken:
        """Declare a liveliness token on ``suffix``; it vanishes when the session ends.

        Declare it AFTER the subscriptions: declarations reach the router in order, so whoever
        sees the token can rely on those subscriptions receiving its next put.
        """
        self._check_open()
        return self._keep(self._session.liveliness().declare_token(self.key(suffix)))

    def watch_liveliness(
        self, pattern_suffix: str, callback: LivelinessCallback
    ) -> zenoh.Subscriber:
        """Call ``callback(suffix, alive)`` when a token matching the pattern appears or goes.

        Changes only: each token is reported alive once, then gone once. Tokens already alive
        are reported first. A killed process is reported
        within milliseconds (its socket closes), a hung one after about one lease. Same
        threading rules as :meth:`subscribe`.
        """
        self._check_open()
        pattern = self.key(pattern_suffix)
        seen: set[str] = set()
        watch_id = id(seen)
        with self._lock:
            self._watched[watch_id] = (zenoh.KeyExpr(pattern), seen)

        def on_sample(sample: zenoh.Sample) -> None:
            suffix = self._suffix(str(sample.key_expr))
            is_alive = sample.kind == zenoh.SampleKind.PUT
            with self._lock:
                # Zenoh may report a token alive twice (history and live declaration racing):
                # pass on changes only.
                if is_alive == (suffix in seen):
                    return
                (seen.add if is_alive else seen.discard)(suffix)
            try:
                callback(suffix, is_alive)
            except Exception:
                log.exception("liveliness callback failed on %s", suffix)

        def on_undeclared() -> None:
            with self._lock:
                self._watched.pop(watch_id, None)

        handler = zenoh.handlers.Callback(on_sample, on_undeclared)
        with _signals_blocked():
            sub = self._session.liveliness().declare_subscriber(pattern, handler, history=True)
        return self._keep(sub)

    def alive(self, pattern_suffix: str, timeout_s: float = 1.0) -> list[str]:
        """Suffixes of the tokens alive now matching the pattern (sorted; waits <= timeout_s)."""
        self._check_open()
        pattern = zenoh.KeyExpr(self.key(pattern_suffix))
        with self._lock:
            watched = [
                (w_pattern, set(seen))
                for w_pattern, seen in self._watched.values()
                if w_pattern.intersects(pattern)
            ]
        # zenoh 1.10.2: when this session also has a liveliness subscriber intersecting the
        # query, a get sometimes completes at once with no reply (~1-3 % in trials, often a
        # few in a row). Retry an empty answer, and add what our own watchers see alive.
        found: set[str] = set()
        for attempt in range(3 if watched else 1):
            if attempt:
                time.sleep(0.002)
            replies = self._session.liveliness().get(pattern, timeout=timeout_s)
            found = {self._suffix(str(r.ok.key_expr)) for r in replies if r.ok is not None}
            if found:
                break
        for _, seen in watched:
            found.update(s for s in seen if pattern.includes(self.key(s)))
        return sorted(found)

    def wait_alive(self, suffixes: list[str], timeout_s: float = 5.0) -> bool:
        """Wait until every token in ``suffixes`` is alive; False after ``timeout_s`` seconds."""
        deadline = time.monotonic() + timeout_s
        missing = set(suffixes)
        while missing:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            missing -= set(self.alive("**", timeout_s=min(0.2, remaining)))
            if missing:
                time.sleep(0.005)
        return True


def start_router(
    listen: list[str], twin_id: str = "default", lease_ms: int = 800, tls_dir: str | None = None
) -> Bus:
    """Open an embedded Zenoh router in this process, listening on ``listen``.

    Clients join with ``BusConfig(mode="client", connect=[<one of listen>])``. The router's
    own session is a full Bus too (the launcher publishes ``clock`` through it). With
    ``tls_dir`` it listens on TLS only, requires client certificates and enforces the ACL;
    its own session is inside the router and not subject to the ACL.
    """
    return Bus(
        BusConfig(
            twin_id=twin_id, mode="router", listen=list(listen), lease_ms=lease_ms, tls_dir=tls_dir
        )
    )


class StopFlag:
    """Set by SIGINT/SIGTERM (or :meth:`set`); the main loop polls it.

    The handler only sets a flag: waiting on a ``threading.Event`` set from a handler
    deadlocked in trials with Zenoh threads around. Install it from the main thread.
    """

    def __init__(self, signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> None:
        self._set = False
        #: The signal that set the flag, or None.
        self.signum: int | None = None
        for sig in signals:
            signal.signal(sig, self._handler)

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.signum = signum
        self._set = True

    def set(self) -> None:
        """Ask the loop to stop."""
        self._set = True

    def is_set(self) -> bool:
        """True once a stop was asked for."""
        return self._set

    def __bool__(self) -> bool:
        return self._set

    def wait(self, timeout_s: float | None = None, poll_s: float = 0.05) -> bool:
        """Sleep in ``poll_s`` steps until set or ``timeout_s`` elapsed; return is_set()."""
        deadline = None if timeout_s is None else time.monotonic() + timeout_s
        while not self._set:
            remaining = poll_s if deadline is None else deadline - time.monotonic()
            if remaining <= 0:
                break
            time.sleep(min(poll_s, remaining))
        return self._set
