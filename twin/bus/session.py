"""A Zenoh session for one twin (:class:`Bus`) and the embedded router (:func:`start_router`);
what it declares to put and to take in batches: :mod:`twin.bus.publisher`, :mod:`twin.bus.inbox`.

One :class:`Bus` is one Zenoh session bound to one twin: keys are ``tethertwin/<twin-id>/<suffix>``
and every method takes the suffix only. The topology is a star: the launcher hosts an embedded
router (:func:`start_router`) and each service opens a client session to it, so no zenohd and
no multicast are needed (containers and CI often have no multicast).

Rules baked in here (docs/architecture.md, "Pitfalls we measured"):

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
  Python's threads; handle them with :class:`twin.bus.lifecycle.StopFlag` (set a flag, poll
  it with short sleeps).
- Open sessions only in the process that uses them: a process forked after opening a session
  hangs. Start services with ``subprocess`` (or multiprocessing's ``spawn``).

Who may put on which key, and how a sample from anyone else is dropped: :mod:`twin.bus.trust`.
"""

from __future__ import annotations

import atexit
import dataclasses
import datetime
import logging
import threading
import time
import weakref
from collections.abc import Callable
from types import TracebackType
from typing import Any

import zenoh
import zenoh.ext

from twin.bus.config import HEARTBEAT_S, LEASE_MS, BusConfig, make_config
from twin.bus.inbox import Inbox
from twin.bus.keys import ROOT, key
from twin.bus.lifecycle import StopFlag, default_connect, signals_blocked
from twin.bus.publisher import Payload, Publisher, encoding_for
from twin.bus.trust import (
    PIN_WAIT_S,
    TOKEN_QUERY_S,
    DataCallback,
    ImpostorCallback,
    LivelinessCallback,
    Trust,
    _Gate,
    sample_zid,
    split_token,
)

log = logging.getLogger(__name__)
#: Period (s) of a history inbox's queries for samples it may have missed last: only matters
#: for a sample lost at the very end; gaps before a newer sample are recovered at once.
RECOVERY_QUERY_S = 1.0
#: Wall time (s) a query of the publishers' caches may take (:meth:`Bus.query_caches`).
CACHE_QUERY_S = 10.0
#: Wall time (s) past a query's own timeout that its caller waits for Zenoh to end it.
QUERY_GRACE_S = 5.0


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
        with signals_blocked():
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
            encoding=encoding_for(suffix),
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

        with signals_blocked():  # the callback's Python thread is spawned here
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

        with signals_blocked():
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
