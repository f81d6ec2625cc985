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

Pinning (docs/security.md): each key has a provider (:func:`provider_of`), and only the
session holding that provider's liveliness token may put on it. Tokens are declared as
``<suffix>/<zid>`` and every publisher stamps its samples' source info, so a subscriber can
tell who sent a sample; a sample from any other session is dropped before any callback or
inbox and counted (:meth:`Bus.foreign`). Callers keep using ``alive/<name>``: the zid chunk
is added and removed here. The first session seen holding a token is pinned; a second one is
an impostor (:meth:`Bus.watch_impostors`), never trusted, and cannot hide the pinned one's loss.
"""

from __future__ import annotations

import atexit
import dataclasses
import datetime
import itertools
import json
import logging
import os
import re
import signal
import socket
import tempfile
import threading
import time
import weakref
from collections import deque
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any

import zenoh
import zenoh.ext
from google.protobuf.message import Message

from twin.bus.process import StopFlag
from twin.contract.msgs import message_type_for
from twin.contract.topology import PROVIDES, SUPERVISOR

log = logging.getLogger(__name__)

ROOT = "tethertwin"
MODES = ("client", "peer", "router")
LEASE_MS = 5000
"""Default link lease (ms): long enough that a busy machine never drops a live link (issue 11).
A death is found from the process (the launcher) or its closed socket, not from the lease."""
#: Missed keep-alives per lease before a link is declared dead (lease / 4 between messages).
KEEP_ALIVE = 4

#: Samples an advanced publisher keeps for late or restarted subscribers: 10 s at 50 Hz.
CACHE_SAMPLES = 500
#: Period (s) of a history inbox's queries for samples it may have missed last: only matters
#: for a sample lost at the very end; gaps before a newer sample are recovered at once.
RECOVERY_QUERY_S = 1.0
#: Wall time (s) a query of the publishers' caches may take (:meth:`Bus.query_caches`).
CACHE_QUERY_S = 10.0
#: Wall time (s) past a query's own timeout that its caller waits for Zenoh to end it.
QUERY_GRACE_S = 5.0
#: Period (s) of an advanced publisher's heartbeat: subscribers detect a lost last sample.
HEARTBEAT_S = 0.5
#: Wall time (s) a sample waits for its provider's token before it is judged without one.
PIN_WAIT_S = 1.0
#: Wall time (s) a token query may take. A held sample is judged without a token only after a
#: query asked after it came was answered in full: on a busy machine the token watcher and the
#: query lag, and a provider whose token is merely slow must not be taken for a stranger.
TOKEN_QUERY_S = 5.0
#: Wall time (s) between two full token queries that must both miss a pinned holder's token
#: before it is taken as gone without Zenoh reporting its removal (:meth:`Trust.reconcile`).
RECONCILE_S = 1.0
#: Samples one subscription holds while their providers' tokens are unknown (memory bound);
#: beyond it the oldest is judged at once, as if it had waited PIN_WAIT_S.
HOLD_MAX = 65536
#: Provider of ``events``: any session holding a pinned token of the twin.
ANY = "*"

Payload = Message | bytes | bytearray | memoryview
DataCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[..., None]  # (suffix, alive) or, with_zid, (suffix, alive, zid)
ImpostorCallback = Callable[[str, str | None], None]

_DATA_PROVIDER = {k: name for name, keys in PROVIDES.items() for k in keys}
_OWN_KEYS = ("ack", "health", "state")  # <kind>/<service> keys, put by that service
_ZID = re.compile(r"^[0-9a-f]{1,32}$")
_PASS, _DROP, _HOLD = range(3)

_FORBIDDEN_IN_ID = set("/*$?#") | set(" \t\n")


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    """``tcp/127.0.0.1:<port>``, on a free port when ``port`` is None."""
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


# -- finding the twin: the default endpoint and the endpoint file ---------------------------

DEFAULT_PORT = 7447
"""Zenoh's usual port: the launcher's router listens on it when it is free."""
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
ENDPOINT_DIR_ENV = "TETHERTWIN_RUNTIME_DIR"
"""Overrides where endpoint files live (tests, several users sharing a directory)."""


def endpoint_dir() -> Path:
    """Where a launcher writes the endpoint of each twin it hosts.

    ``$TETHERTWIN_RUNTIME_DIR``, else ``$XDG_RUNTIME_DIR/tethertwin``, else
    ``<tmp>/tethertwin-<uid>`` (per user). The same rule is in the provider kit
    (``kit/src/tethertwin_msgs/provider.py``), which must not import the twin.
    """
    if os.environ.get(ENDPOINT_DIR_ENV):
        return Path(os.environ[ENDPOINT_DIR_ENV])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / ROOT
    return Path(tempfile.gettempdir()) / f"{ROOT}-{os.getuid()}"


def endpoint_file(twin_id: str) -> Path:
    """The file holding the router endpoint of twin ``twin_id`` (one line)."""
    return endpoint_dir() / f"{check_twin_id(twin_id)}.endpoint"


def write_endpoint(twin_id: str, endpoint: str) -> Path:
    """Publish ``endpoint`` as twin ``twin_id``'s (atomically: readers never see half)."""
    path = endpoint_file(twin_id)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(endpoint + "\n")
    tmp.replace(path)
    return path


def remove_endpoint(twin_id: str, endpoint: str) -> None:
    """Remove the endpoint file if it still names ``endpoint`` (not a newer launcher's)."""
    if read_endpoint(twin_id) == endpoint:
        endpoint_file(twin_id).unlink(missing_ok=True)


def read_endpoint(twin_id: str) -> str | None:
    """The endpoint a launcher wrote for ``twin_id``, or None when there is no file."""
    try:
        text = endpoint_file(twin_id).read_text().strip()
    except OSError:
        return None
    return text or None


def default_connect(twin_id: str) -> list[str]:
    """Where to find twin ``twin_id`` when no ``--connect`` is given: its endpoint file,
    else :data:`DEFAULT_ENDPOINT`."""
    return [read_endpoint(twin_id) or DEFAULT_ENDPOINT]


def open_when_up(
    cfg: BusConfig, stop: StopFlag | None = None, say: Callable[[str], None] | None = None
) -> Bus | None:
    """A client :class:`Bus`, waiting and retrying (every 0.5 s) until the router is up.

    With no ``cfg.connect`` the endpoint is looked up again at every try (a launcher
    started later writes it). Returns None when ``stop`` is set first; a bad endpoint or
    config raises at once.
    """
    told = False
    while True:
        attempt = dataclasses.replace(cfg, connect=cfg.connect or default_connect(cfg.twin_id))
        try:
            return Bus(attempt)
        except zenoh.ZError as exc:
            if "Unable to connect" not in str(exc):
                raise
            if not told and say is not None:
                say(f"waiting for the twin at {', '.join(attempt.connect)} (retrying)")
            told = True
        if stop is not None and stop.wait(0.5):
            return None
        if stop is None:
            time.sleep(0.5)


@dataclass
class BusConfig:
    """How a process joins the twin's Zenoh network.

    twin_id:  namespace chunk, keys live under ``tethertwin/<twin_id>/``.
    mode:     "client" (services), "router" (the launcher), or "peer".
    connect:  endpoints to connect to, e.g. ``["tcp/127.0.0.1:7447"]``.
    listen:   endpoints to listen on (router); empty means none, never Zenoh's 0.0.0.0 default.
    lease_ms: link lease (ms): a link silent this long is closed. 5 s by default
              (:data:`LEASE_MS`), so load never closes a live link.
    tls_dir:  directory written by ``twin secure init`` (twin/commands/secure.py): mutual TLS
              and, on a router, the access control in ``acl.json5``. ``tcp/`` endpoints become
              ``tls/`` (same host and port); other protocols are refused, and only TLS links
              are accepted. A router presents ``router.pem`` and requires a client
              certificate from the twin's CA; a client presents ``<identity>.pem`` and checks
              the router's certificate against ``ca.pem`` and the endpoint's host name or IP.
              Client and router modes only (a peer could link to peers past the router's ACL).
    identity: whose certificate a client presents (the service name: the ACL knows it by its
              common name); required for a client with tls_dir. A router uses ``router``
              unless told otherwise.
    cache_samples: publishers are zenoh.ext advanced publishers keeping this many samples
              per key for subscribers that missed them (a restarted recorder), with publisher
              detection and a heartbeat; 0 makes plain publishers (source info stamped
              explicitly, nothing cached).
    """

    twin_id: str = "default"
    mode: str = "client"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    lease_ms: int = LEASE_MS
    tls_dir: str | None = None
    identity: str | None = None
    cache_samples: int = CACHE_SAMPLES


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
    if cfg.cache_samples < 0:
        raise ValueError(f"cache_samples must be >= 0, got {cfg.cache_samples}")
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


# -- TLS and access control (files written by ``twin secure init``, twin/commands/secure.py) --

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
    """Bytes to put on ``suffix``; a message must be of the type
    :data:`twin.contract.msgs.KEYS` says."""
    if isinstance(msg, Message):
        expected = message_type_for(suffix)
        if expected is not None and not isinstance(msg, expected):
            raise TypeError(
                f"key {suffix!r} carries {expected.DESCRIPTOR.full_name}, "
                f"not {msg.DESCRIPTOR.full_name}"
            )
        return msg.SerializeToString(deterministic=True)  # map fields in key order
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


def provider_of(suffix: str) -> str | None:
    """Whose liveliness token entitles a session to put on ``suffix``.

    ``alive/<service>`` for a service's data keys (:data:`twin.contract.topology.PROVIDES`) and its
    own ``ack/``, ``health/`` and ``state/<service>``; ``alive/supervisor`` for ``clock``;
    :data:`ANY` for ``events`` (any pinned holder of a token); None for other keys (not pinned).
    """
    if suffix == "events":
        return ANY
    if suffix == "clock":
        return f"alive/{SUPERVISOR}"
    name = _DATA_PROVIDER.get(suffix)
    if name is None:
        kind, _, rest = suffix.partition("/")
        name = rest if kind in _OWN_KEYS and rest and "/" not in rest else None
    return None if name is None else f"alive/{name}"


def split_token(suffix: str) -> tuple[str, str | None]:
    """``alive/winch/<zid>`` -> (``alive/winch``, zid); a legacy ``alive/winch`` -> (it, None).

    A zid chunk follows at least two chunks (tokens are ``<kind>/<name>``).
    """
    head, _, last = suffix.rpartition("/")
    if "/" in head and _ZID.match(last):
        return head, last
    return suffix, None


def join_token(name: str, zid: str | None) -> str:
    """The inverse of :func:`split_token`."""
    return name if zid is None else f"{name}/{zid}"


def sample_zid(sample: zenoh.Sample) -> str | None:
    """The session (zid) that published ``sample``, or None when it set no source info."""
    info = sample.source_info
    return None if info is None else str(info.source_id.zid)


class Trust:
    """Who holds which liveliness token, and so which session may put on which key.

    The first holder seen of a token is pinned; later holders are impostors (reported once,
    never trusted, not even after the pinned one leaves). When the pinned holder's token
    goes, the token is free for the next new holder: the provider's restarted process.
    Tokens without a zid chunk (legacy providers) pin "no source info" (zid None). A holder
    whose token went stays trusted until a new one is pinned: its last samples may come after.

    Before a provider's token is known, its samples are held (:data:`PIN_WAIT_S`): a sample
    may overtake its sender's token. A provider never pinned in this session is then taken
    on trust (legacy, unverified) until a token comes; one pinned before is not (its held
    samples are dropped and counted).
    """

    def __init__(self, prefix: str) -> None:
        self.lock = threading.RLock()
        self._prefix = prefix
        self._keys: dict[str, zenoh.KeyExpr] = {}
        self._holders: dict[str, set[str | None]] = {}
        self._seen: set[tuple[str, str | None]] = set()  # (token, zid) the watcher reported
        self._pinned: dict[str, str | None] = {}
        self._pinned_at: dict[str, float] = {}  # monotonic s when the holder was pinned
        self._mine: set[str] = set()  # tokens this session declared
        # Pinned holders missing from a full token query: {token: (zid, first missed at)}.
        self._absent: dict[str, tuple[str | None, float]] = {}
        # The last holder of a token that went, trusted until a new holder is pinned: its
        # last samples (a final ack, health at exit) may arrive after its token's removal.
        self._former: dict[str, str | None] = {}
        self._ever: set[str] = set()
        self._open: set[str] = set()
        self._impostors: dict[str, set[str | None]] = {}
        self._watchers: list[tuple[zenoh.KeyExpr, LivelinessCallback, bool]] = []
        self._impostor_watchers: list[ImpostorCallback] = []
        self._provider_cache: dict[str, str | None] = {}
        self._foreign: dict[str, int] = {}
        #: Samples dropped so far as foreign (read without the lock: one int).
        self.foreign_total = 0
        #: Why the newest foreign sample was dropped.
        self.last_foreign = ""
        #: Bumped on every change of who is trusted (gates then judge held samples again).
        self.version = 0

    # -- tokens --------------------------------------------------------------------------

    def token(
        self, token_suffix: str, alive: bool, mine: bool = False, queried: bool = False
    ) -> bool:
        """A token appeared or went; True if that changed anything.

        ``mine``: this session declared it, so it holds the token whoever was seen first.
        ``queried``: found by a liveliness query, which cannot say when a token went: taken
        only for a token the watcher never reported (else a stale answer could revive it).
        """
        name, zid = split_token(token_suffix)
        with self.lock:
            if queried and (name, zid) in self._seen:
                return False
            holders = self._holders.setdefault(name, set())
            if mine and self._pinned.get(name, zid) != zid:
                self._impostors.setdefault(name, set()).add(self._pinned.pop(name))
            if mine:
                self._mine.add(name)
            if not queried:
                self._seen.add((name, zid))
            if alive == (zid in holders):
                return False  # Zenoh may report a token twice (history and live racing)
            (holders.add if alive else holders.discard)(zid)
            if alive and name not in self._pinned and zid not in self._impostors.get(name, ()):
                self._pin(name, zid)
            elif alive and self._pinned.get(name, ...) != zid:
                self._impostors.setdefault(name, set()).add(zid)
                for cb in list(self._impostor_watchers):
                    _safely(cb, name, zid)
            elif not alive and name in self._pinned and self._pinned[name] == zid:
                self._former[name] = self._pinned.pop(name)
                self._notify(name, False, zid)
            self.version += 1
            return True

    def _pin(self, name: str, zid: str | None) -> None:
        self._pinned[name] = zid
        self._pinned_at[name] = time.monotonic()
        self._former.pop(name, None)
        self._ever.add(name)
        self._open -= {name, ANY}
        self._notify(name, True, zid)

    def _notify(self, name: str, alive: bool, zid: str | None) -> None:
        for pattern, cb, with_zid in list(self._watchers):
            if pattern.intersects(self._key(name)):
                _safely(cb, name, alive, zid) if with_zid else _safely(cb, name, alive)

    def _key(self, name: str) -> zenoh.KeyExpr:
        ke = self._keys.get(name)
        if ke is None:
            ke = self._keys[name] = zenoh.KeyExpr(self._prefix + name)
        return ke

    def watch(self, pattern: zenoh.KeyExpr, cb: LivelinessCallback, with_zid: bool) -> Callable:
        """Register a watcher; the pinned tokens alive now are reported first. Returns undo."""
        entry = (pattern, cb, with_zid)
        with self.lock:
            self._watchers.append(entry)
            for name, zid in list(self._pinned.items()):
                if pattern.intersects(self._key(name)):
                    _safely(cb, name, True, zid) if with_zid else _safely(cb, name, True)
        return lambda: self._watchers.remove(entry) if entry in self._watchers else None

    def watch_impostors(self, cb: ImpostorCallback) -> None:
        """``cb(token suffix, zid)`` once per impostor, the ones known now first."""
        with self.lock:
            self._impostor_watchers.append(cb)
            for name, zids in self._impostors.items():
                for zid in zids:
                    _safely(cb, name, zid)

    def alive(self) -> dict[str, str | None]:
        """Pinned tokens alive now: {token suffix: holder zid}."""
        with self.lock:
            return dict(self._pinned)

    def reconcile(self, present: set[str], asked_at: float) -> bool:
        """A complete answer to a liveliness query for every token of the twin, asked at
        ``asked_at`` (monotonic s), holds the token suffixes ``present``. A holder pinned
        before the query whose token is missing from two such answers :data:`RECONCILE_S`
        apart has gone, even if the watcher never reported it. Returns True if that changed
        anything.

        Zenoh may lose a token's removal on a busy machine (a killed recorder's token was
        still reported alive after 390 s): without this, the stale holder would stay pinned
        and the next process holding the token would be taken for an impostor. An empty
        answer proves nothing (zenoh 1.10.2 sometimes gives one to a session with a
        liveliness watcher), nor does one answer alone; a holder pinned after the query was
        asked is left alone (the answer may predate it).
        """
        if not present:
            return False
        with self.lock:
            absent = {
                name: zid
                for name, zid in self._pinned.items()
                if name not in self._mine
                and self._pinned_at.get(name, asked_at) < asked_at
                and join_token(name, zid) not in present
            }
            for name in [n for n, (zid, _) in self._absent.items() if absent.get(n, ...) != zid]:
                del self._absent[name]
            gone = []
            for name, zid in absent.items():
                if asked_at - self._absent.setdefault(name, (zid, asked_at))[1] >= RECONCILE_S:
                    gone.append((name, zid))
                    del self._absent[name]
        for name, zid in gone:
            log.warning("token %s of %s went without a removal from Zenoh", name, zid)
            self.token(join_token(name, zid), False)
        return bool(gone)

    def known(self, name: str) -> bool:
        """True once any holder of ``name`` was seen."""
        with self.lock:
            return name in self._holders

    # -- samples -------------------------------------------------------------------------

    def provider(self, suffix: str) -> str | None:
        """:func:`provider_of`, cached."""
        try:
            return self._provider_cache[suffix]
        except KeyError:
            who = self._provider_cache[suffix] = provider_of(suffix)
            return who

    def verdict(self, suffix: str, zid: str | None) -> int:
        """_PASS, _DROP or _HOLD (provider unknown yet) for a sample from session ``zid``."""
        who = self.provider(suffix)
        if who is None:
            return _PASS
        with self.lock:
            if who == ANY:
                if zid in self._former.values():
                    return _PASS
                if self._pinned:
                    return _PASS if zid in self._pinned.values() else _HOLD
                return _PASS if ANY in self._open else _HOLD
            if who in self._pinned:
                return _PASS if self._pinned[who] == zid else _DROP
            if who in self._former and self._former[who] == zid:
                return _PASS
            return _PASS if who in self._open else _HOLD

    def expire(self, suffix: str) -> int:
        """A sample held PIN_WAIT_S: dropped if its provider was ever pinned, else let in."""
        who = self.provider(suffix)
        with self.lock:
            if (self._ever if who == ANY else who in self._ever) or who is None:
                return _DROP
            if who not in self._open:
                self._open.add(who)  # a provider without a token (legacy): unverified from now on
                self.version += 1
            return _PASS

    def drop(self, suffix: str, zid: str | None, why: str) -> None:
        """Count a sample dropped as foreign."""
        with self.lock:
            self._foreign[suffix] = self._foreign.get(suffix, 0) + 1
            self.foreign_total += 1
            sender = f"session {zid}" if zid else "a session without source info"
            self.last_foreign = f"{suffix}: from {sender}: {why}"

    def why(self, suffix: str) -> str:
        """Why a sample on ``suffix`` from another session is not trusted."""
        who = self.provider(suffix)
        with self.lock:
            holder = self._pinned.get(who, ...) if who != ANY else ...
        if who == ANY:
            return "it holds no token of this twin"
        if holder is ...:
            return f"{who} is held by no session now"
        return f"{who} is held by session {holder or '(legacy, no source info)'}"

    def foreign(self) -> dict[str, int]:
        """Samples dropped so far per key."""
        with self.lock:
            return dict(self._foreign)


def _safely(cb: Callable[..., None], *args: object) -> None:
    try:
        cb(*args)
    except Exception:
        log.exception("liveliness callback failed on %s", args[0])


class _Gate:
    """One subscription's filter: passes trusted samples in order, holds unknown ones.

    Held samples are judged again when the trust table changes (a token came or went) and
    once they have waited PIN_WAIT_S; a key's later samples wait behind its held ones.
    """

    def __init__(self, trust: Trust, deliver: DataCallback) -> None:
        self._trust = trust
        self._deliver = deliver
        self.lock = threading.Lock()  # taken before the trust's lock, never after
        self._held: deque[tuple[float, str, str | None, object]] = deque()
        self._held_keys: dict[str, int] = {}
        self._version = -1  # of the trust table, when the held samples were last judged

    @property
    def holding(self) -> bool:
        """True while samples wait for their providers' tokens."""
        return bool(self._held)

    def offer(self, suffix: str, zid: str | None, payload: object) -> None:
        """A received sample: delivered, dropped (counted) or held. ``payload`` is passed on
        as it is (its bytes, or what the subscription carries with them)."""
        with self.lock:
            if suffix not in self._held_keys:
                verdict = self._trust.verdict(suffix, zid)
                if verdict != _HOLD:
                    self._settle(verdict, suffix, zid, payload)
                    return
            self._held.append((time.monotonic(), suffix, zid, payload))
            self._held_keys[suffix] = self._held_keys.get(suffix, 0) + 1
            if len(self._held) > HOLD_MAX:  # the oldest is judged early, as if expired
                self._expire_oldest()
            self._flush(expire=False)

    def flush(self, expire: bool = False, asked_at: float = float("inf")) -> None:
        """Settle what the tokens known now decide; with ``expire`` also what waited too long
        and came before ``asked_at`` (monotonic s: when the answered token query was asked)."""
        with self.lock:
            self._flush(expire, asked_at)

    def _flush(self, expire: bool, asked_at: float = float("inf")) -> None:
        if self._version != self._trust.version:
            self._version = self._trust.version
            self._rejudge()
        if not expire:
            return
        deadline = min(time.monotonic() - PIN_WAIT_S, asked_at)
        while self._held and self._held[0][0] <= deadline:
            self._expire_oldest()

    def _rejudge(self) -> None:
        held, self._held, self._held_keys = self._held, deque(), {}
        for item in held:
            _, suffix, zid, payload = item
            verdict = _HOLD if suffix in self._held_keys else self._trust.verdict(suffix, zid)
            if verdict == _HOLD:
                self._held.append(item)
                self._held_keys[suffix] = self._held_keys.get(suffix, 0) + 1
            else:
                self._settle(verdict, suffix, zid, payload)

    def _expire_oldest(self) -> None:
        _, suffix, zid, payload = self._held.popleft()
        left = self._held_keys.pop(suffix) - 1
        if left:
            self._held_keys[suffix] = left
        verdict = self._trust.verdict(suffix, zid)
        if verdict == _HOLD:
            verdict = self._trust.expire(suffix)
        self._settle(verdict, suffix, zid, payload)

    def _settle(self, verdict: int, suffix: str, zid: str | None, payload: object) -> None:
        if verdict == _PASS:
            try:
                self._deliver(suffix, payload)
            except Exception:
                log.exception("subscriber callback failed on %s", suffix)
        else:
            self._trust.drop(suffix, zid, self._trust.why(suffix))


def routed_at_s(sample: zenoh.Sample) -> float | None:
    """When the router took ``sample`` in (Unix s, its clock), or None if it is unstamped.

    Zenoh's routers stamp what they forward with their hybrid logical clock (NTP64 from the
    Unix epoch).
    """
    ts = sample.timestamp
    return None if ts is None else ts.get_time_as_ntp64().as_secs_f64()


class Inbox:
    """A subscription whose samples wait in Zenoh's queue (:meth:`Bus.inbox`).

    ``stamped``: :meth:`take` gives each sample's :func:`routed_at_s` as a third element.
    """

    def __init__(
        self,
        sub: zenoh.Subscriber,
        pattern_suffix: str,
        suffix_of: Callable[[str], str],
        gate: Callable,
        stamped: bool = False,
    ) -> None:
        self._sub = sub
        self.pattern_suffix = pattern_suffix
        self._suffix_of = suffix_of
        self._stamped = stamped
        self._ready: list[tuple] = []
        self._undeclared = False
        # A stamped sample goes through the filter as (payload, stamp): it holds it opaque.
        if stamped:
            self.gate = gate(lambda s, p: self._ready.append((s, *p)))
        else:
            self.gate = gate(lambda s, p: self._ready.append((s, p)))

    def offer(self, sample: zenoh.Sample) -> None:
        """Queue a sample as if the subscription had received it (filtered the same way)."""
        if sample.kind == zenoh.SampleKind.PUT:  # a delete carries no message
            suffix = self._suffix_of(str(sample.key_expr))
            data = sample.payload.to_bytes()
            if self._stamped:
                data = (data, routed_at_s(sample))
            self.gate.offer(suffix, sample_zid(sample), data)

    def undeclare(self) -> None:
        """Stop the subscription and drop what it queued (Zenoh refuses to take from an
        undeclared subscriber). Idempotent."""
        if not self._undeclared:
            self._undeclared = True
            self._sub.undeclare()

    def take(self, max_n: int = 5000) -> list[tuple]:
        """Up to ``max_n`` queued trusted (suffix, payload) pairs, oldest first; [] when empty.
        Stamped: (suffix, payload, routed_at_s) triples."""
        self.gate.flush()
        while len(self._ready) < max_n:
            sample = self._sub.try_recv()
            if sample is None:
                break
            self.offer(sample)
        with self.gate.lock:
            out, self._ready = self._ready[:max_n], self._ready[max_n:]
        return out


class Publisher:
    """A declared publisher on one key: reliable, congestion control BLOCK, source info set.

    ``put`` blocks when the network queues towards a subscriber are full, instead of dropping.
    A subscriber declared elsewhere only receives puts made after its declaration reached the
    router; wait for the subscriber's liveliness token (:meth:`Bus.wait_alive`) first. Zenoh's
    own matching status cannot tell: a client's publisher reports "matched" from the start.
    """

    def __init__(self, zpub: zenoh.Publisher | zenoh.ext.AdvancedPublisher, suffix: str) -> None:
        self._pub = zpub
        self.suffix = suffix
        # An advanced publisher stamps its source info itself; a plain one is told to.
        self._id = None if isinstance(zpub, zenoh.ext.AdvancedPublisher) else zpub.id
        self._sn = itertools.count(1)

    @property
    def key_expr(self) -> str:
        """The full key this publisher puts on."""
        return str(self._pub.key_expr)

    def put(self, msg: Payload) -> None:
        """Publish a protobuf message (serialised here) or pre-serialised bytes."""
        data = _serialise(self.suffix, msg)
        if self._id is None:
            self._pub.put(data)
        else:
            self._pub.put(data, source_info=zenoh.SourceInfo(self._id, next(self._sn)))

    def undeclare(self) -> None:
        """Stop publishing on this key."""
        self._pub.undeclare()


class Bus:
    """A Zenoh session for one twin. Use as a context manager, or call :meth:`close`.

    Entities declared through the bus (subscribers, tokens, publishers) live until the bus is
    closed; each declare method also returns the Zenoh object so it can be undeclared earlier.
    Every subscription passes only samples its keys' providers sent (see the module's
    "Pinning"); :meth:`foreign` counts the others.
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
        #: This session's Zenoh id: the zid chunk of its tokens, the source of its samples.
        self.zid = str(self._session.zid())
        self._lock = threading.Lock()
        # Zenoh undeclares an entity when its Python object is dropped: hold them all.
        self._entities: list[Any] = []
        self._publishers: dict[str, Publisher] = {}
        self._inboxes: list[Inbox] = []
        self.trust = Trust(self._prefix)
        self._gates: list[_Gate] = []
        self._flushing = threading.Event()
        self._watch_tokens()

    # -- lifecycle -----------------------------------------------------------------------

    @property
    def closed(self) -> bool:
        """True once :meth:`close` ran (or the finalizer did)."""
        return not self._finalizer.alive

    def close(self) -> None:
        """Close the session (undeclares everything). Idempotent."""
        self._flushing.set()
        with self._lock:
            inboxes, self._inboxes = self._inboxes, []
        # First: a delivery blocked on a full inbox holds Zenoh's close up until its
        # timeout (measured: 15 s, then an error); undeclared, it is dropped at once.
        try:
            if not self.closed:
                for inbox in inboxes:
                    inbox.undeclare()
        finally:  # whatever the undeclare said, the session closes
            self._finalizer()
            _open_sessions.discard(self._finalizer)
            with self._lock:
                self._entities.clear()
                self._publishers.clear()
                self._gates.clear()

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

        An advanced publisher with a cache of ``cfg.cache_samples`` (see :class:`BusConfig`),
        or a plain one when that is 0; both set the samples' source info. ``express`` sends
        each message at once instead of letting Zenoh batch under load: lower latency, lower
        throughput.
        """
        self._check_open()
        qos: dict[str, Any] = dict(
            encoding=_encoding_for(suffix),
            congestion_control=zenoh.CongestionControl.BLOCK,
            reliability=zenoh.Reliability.RELIABLE,
            express=express,
        )
        n = self.cfg.cache_samples
        if n:
            zpub = zenoh.ext.declare_advanced_publisher(
                self._session,
                self.key(suffix),
                cache=zenoh.ext.CacheConfig(n),
                sample_miss_detection=zenoh.ext.MissDetectionConfig(
                    heartbeat=HEARTBEAT_S, sporadic_heartbeat=None
                ),
                publisher_detection=True,
                **qos,
            )
        else:
            zpub = self._session.declare_publisher(self.key(suffix), **qos)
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

    def _gate(self, deliver: DataCallback) -> _Gate:
        gate = _Gate(self.trust, deliver)
        with self._lock:
            self._gates.append(gate)
            first = len(self._gates) == 1
        if first:  # held samples also expire when nothing else happens
            threading.Thread(target=self._expire_held, name="bus-held", daemon=True).start()
        return gate

    def _flush_gates(self) -> None:
        with self._lock:
            gates = [g for g in self._gates if g.holding]
        for gate in gates:
            gate.flush()

    def _expire_held(self) -> None:
        """Judge held samples that waited PIN_WAIT_S, after asking for their providers' tokens
        (the watcher's history may lag or, rarely, miss a token declared as it started).

        Only samples that came before a query the router answered in full are judged: an
        answer cut off by TOKEN_QUERY_S proves nothing about a token, so they wait on.
        """
        while not self._flushing.wait(PIN_WAIT_S / 4):
            with self._lock:
                gates = [g for g in self._gates if g.holding]
            if not gates:
                continue
            asked_at = time.monotonic()
            try:
                answered = self._tokens_now(TOKEN_QUERY_S)[1]
            except zenoh.ZError:  # closing: nothing left to judge
                return
            if answered:
                for gate in gates:
                    gate.flush(expire=True, asked_at=asked_at)

    def _tokens_now(self, timeout_s: float) -> tuple[set[str], bool]:
        """Ask the router for every token of the twin: (their suffixes, answered in full).
        Each is offered to the trust table; a full answer also clears holders whose token
        went without Zenoh saying so (:meth:`Trust.reconcile`)."""
        asked = time.monotonic()
        replies = self._session.liveliness().get(self.key("**"), timeout=timeout_s)
        present = {self._suffix(str(r.ok.key_expr)) for r in replies if r.ok is not None}
        complete = time.monotonic() - asked < timeout_s * 0.9
        changed = False
        for suffix in present:
            changed |= self.trust.token(suffix, True, queried=True)
        if complete:
            changed |= self.trust.reconcile(present, asked)
        if changed:
            self._flush_gates()
        return present, complete

    def subscribe(self, pattern_suffix: str, callback: DataCallback) -> zenoh.Subscriber:
        """Call ``callback(suffix, payload)`` for every trusted sample on ``pattern_suffix``.

        ``pattern_suffix`` may use Zenoh wildcards (``health/*``, ``**``). The callback runs on
        a Zenoh thread: it must not block or call Zenoh; push into a queue instead. Exceptions
        it raises are logged and swallowed so one bad message cannot kill the link. Samples
        from a session other than their key's provider never reach it (:meth:`foreign`).

        Samples wait in socket buffers and Zenoh queues (tens of MB) before BLOCK throttles the
        publisher, so a slow callback first shows as latency: compare the header's sim time.
        """
        self._check_open()
        gate = self._gate(callback)

        def on_sample(sample: zenoh.Sample) -> None:
            if sample.kind != zenoh.SampleKind.PUT:
                return  # a delete carries no message
            suffix = self._suffix(str(sample.key_expr))
            gate.offer(suffix, sample_zid(sample), sample.payload.to_bytes())

        with _signals_blocked():  # the callback's Python thread is spawned here
            sub = self._session.declare_subscriber(self.key(pattern_suffix), on_sample)
        return self._keep(sub)

    def inbox(
        self,
        pattern_suffix: str,
        capacity: int = 65536,
        *,
        history: bool = False,
        stamped: bool = False,
    ) -> Inbox:
        """Samples on ``pattern_suffix`` queued inside Zenoh, taken in batches by polling.

        No Python thread and no wake-up per sample, unlike :meth:`subscribe`: for a consumer
        of everything (the recorder), where those cost more than the work. A full queue
        holds the link back (nothing is dropped). Filtered as :meth:`subscribe` is.

        Other sessions' samples only: this session's own put into a full queue would block
        the very thread that empties it (measured: a recorder's health put under a flood,
        stuck for good). Record your own puts yourself.

        ``history``: a zenoh.ext advanced subscriber that also fetches what the advanced
        publishers' caches hold (at once, from publishers that appear later, and every
        :data:`RECOVERY_QUERY_S` for samples found missing): what a restarted recorder
        missed while it was down. It repeats samples the live subscription had too.

        ``stamped``: each sample taken comes with when the router took it in (see
        :class:`Inbox`): when it was sent, however late this process takes it.
        """
        self._check_open()
        key = self.key(pattern_suffix)
        queue = zenoh.handlers.FifoChannel(capacity)
        if history:
            sub = zenoh.ext.declare_advanced_subscriber(
                self._session,
                key,
                queue,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True),
                recovery=zenoh.ext.RecoveryConfig(
                    periodic_queries=datetime.timedelta(seconds=RECOVERY_QUERY_S)
                ),
                subscriber_detection=True,
                allowed_origin=zenoh.Locality.REMOTE,
            )
        else:
            sub = self._session.declare_subscriber(key, queue, allowed_origin=zenoh.Locality.REMOTE)
        inbox = Inbox(self._keep(sub), pattern_suffix, self._suffix, self._gate, stamped)
        with self._lock:
            self._inboxes.append(inbox)
        return inbox

    def query_caches(self, inbox: Inbox, timeout_s: float = CACHE_QUERY_S) -> int:
        """Ask every advanced publisher's cache on the inbox's keys for all it holds and queue
        the answers in ``inbox`` (filtered as its samples are); returns how many came.

        A history subscription alone is not enough: zenoh-ext delivers a publisher's samples
        in order from the first it delivered, so on a busy machine, where a live sample can
        overtake the cache's answer, the older ones are dropped for good (measured: 4 of 24
        launches with a recorder SIGKILL at load average 13 lost samples that way). Replies
        are taken until all caches answered or ``timeout_s``; they repeat what was delivered
        already.

        The replies are offered to the inbox as they come, in Zenoh's thread: with a reply
        channel (256 deep) a full one blocked ``get`` itself whenever its 257th reply came
        before ``get`` returned: always for this session's own cache, and on a busy machine
        for any (seen on CI: a recorder stuck at its end for good).
        """
        self._check_open()
        selector = self.key(f"{inbox.pattern_suffix}/@adv/**")
        done = threading.Event()
        count = [0]

        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                inbox.offer(reply.ok)
                count[0] += 1

        self._session.get(
            selector,
            zenoh.handlers.Callback(on_reply, done.set, indirect=False),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            accept_replies=zenoh.ReplyKeyExpr.ANY,
            timeout=timeout_s,
        )
        done.wait(timeout_s + QUERY_GRACE_S)  # Zenoh ends the query at its timeout
        return count[0]

    def foreign(self) -> dict[str, int]:
        """Samples dropped per key because their session is not the key's provider."""
        return self.trust.foreign()

    # -- liveliness ----------------------------------------------------------------------

    def _watch_tokens(self) -> None:
        """Follow every token of the twin: the trust table behind pinning and watchers."""

        def on_token(sample: zenoh.Sample) -> None:
            suffix = self._suffix(str(sample.key_expr))
            if self.trust.token(suffix, sample.kind == zenoh.SampleKind.PUT):
                self._flush_gates()

        with _signals_blocked():
            sub = self._session.liveliness().declare_subscriber(
                self.key("**"), on_token, history=True
            )
        self._keep(sub)

    def declare_token(self, suffix: str) -> zenoh.LivelinessToken:
        """Declare the liveliness token ``suffix`` (as ``<suffix>/<zid>``) while the session lives.

        Declare it AFTER the subscriptions: declarations reach the router in order, so whoever
        sees the token can rely on those subscriptions receiving its next put. This bus pins
        itself as the holder at once.
        """
        self._check_open()
        full = f"{suffix}/{self.zid}"
        token = self._session.liveliness().declare_token(self.key(full))
        if self.trust.token(full, True, mine=True):
            self._flush_gates()
        return self._keep(token)

    def watch_liveliness(
        self, pattern_suffix: str, callback: LivelinessCallback, *, with_zid: bool = False
    ) -> Callable[[], None]:
        """Call ``callback(suffix, alive)`` when a token matching the pattern appears or goes.

        ``suffix`` is the token as declared (``alive/<name>``, without the zid chunk); with
        ``with_zid`` the callback also gets the holder's zid (None: a legacy token). Only the
        pinned holder counts: an impostor's token is never reported (see
        :meth:`watch_impostors`) and cannot hide the pinned holder's loss. Changes only; tokens
        alive now are reported first. A killed process is reported within milliseconds (its
        socket closes), a hung one after about one lease. Same threading rules as
        :meth:`subscribe`. Returns a function that stops the watching.
        """
        self._check_open()
        return self.trust.watch(zenoh.KeyExpr(self.key(pattern_suffix)), callback, with_zid)

    def watch_impostors(self, callback: ImpostorCallback) -> None:
        """``callback(token suffix, zid)`` once per session holding a token pinned to another."""
        self.trust.watch_impostors(callback)

    def alive(self, pattern_suffix: str, timeout_s: float = 1.0) -> list[str]:
        """Token suffixes alive now matching the pattern (sorted; waits <= timeout_s).

        Pinned holders only; a token in a liveliness query's answer not yet seen by this bus's
        watcher counts too (the watcher's history may still be on its way).
        """
        self._check_open()
        pattern = zenoh.KeyExpr(self.key(pattern_suffix))
        present, _complete = self._tokens_now(timeout_s)
        queried = {split_token(suffix)[0] for suffix in present}
        found = {n for n in queried if not self.trust.known(n)} | set(self.trust.alive())
        return sorted(n for n in found if pattern.intersects(zenoh.KeyExpr(self.key(n))))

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
    listen: list[str],
    twin_id: str = "default",
    lease_ms: int = LEASE_MS,
    tls_dir: str | None = None,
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
