"""Who may publish what (docs/security.md).

Each key has a provider (:func:`provider_of`), and only the session holding that provider's
liveliness token may put on it. Tokens are declared as ``<suffix>/<zid>`` and every publisher
stamps its samples' source info, so a subscriber can tell who sent a sample; a sample from any
other session is dropped before any callback or inbox and counted. The first session seen
holding a token is pinned (:class:`Trust`); a second one is an impostor, never trusted, and
cannot hide the pinned one's loss. Each subscription filters through a :class:`_Gate`."""

from __future__ import annotations

import logging
import re
import threading
import time
from collections import deque
from collections.abc import Callable

import zenoh
import zenoh.ext

from twin.contract.topology import PROVIDES, SUPERVISOR

log = logging.getLogger(__name__)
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
DataCallback = Callable[[str, bytes], None]
LivelinessCallback = Callable[..., None]  # (suffix, alive) or, with_zid, (suffix, alive, zid)
ImpostorCallback = Callable[[str, str | None], None]

_DATA_PROVIDER = {k: name for name, keys in PROVIDES.items() for k in keys}
_OWN_KEYS = ("ack", "health", "state")  # <kind>/<service> keys, put by that service
_ZID = re.compile(r"^[0-9a-f]{1,32}$")
_PASS, _DROP, _HOLD = range(3)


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
