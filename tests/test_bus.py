"""twin.bus.session on real Zenoh: an embedded router, client sessions in this process and in fresh
subprocesses, loopback only, multicast off."""

from __future__ import annotations

import json
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
import zenoh

from tests.support.paths import ROOT
from twin.bus.config import BusConfig, make_config
from twin.bus.endpoints import free_port, loopback_endpoint
from twin.bus.keys import key, suffix_of
from twin.bus.session import CACHE_QUERY_S, Bus
from twin.bus.trust import PIN_WAIT_S, RECONCILE_S, Trust, _Gate, provider_of, split_token
from twin.contract.msgs import Ack, Event, Header, Health, UavState, UsvState, Vector3, WindState

Router = tuple[Bus, str]
Client = Callable[[], Bus]
WaitUntil = Callable[..., bool]  # the wait_until fixture (conftest.py)

# A service-shaped child: token + publisher, loops until SIGTERM (StopFlag) or SIGKILL.
# argv: endpoint, twin id, mode ("serve" | "raise").
CHILD = """
import sys
from twin.bus.session import Bus, BusConfig
from twin.bus.lifecycle import StopFlag
from twin.contract.msgs import Header, UavState

endpoint, twin_id, mode = sys.argv[1:4]
stop = StopFlag()
# Deliberately no `with` / close(): the bus must close itself however the process ends.
bus = Bus(BusConfig(twin_id=twin_id, connect=[endpoint]))
bus.subscribe("**", lambda suffix, payload: None)
bus.watch_liveliness("**", lambda suffix, alive: None)
pub = bus.publisher("uav/state")
bus.declare_token("svc/child")
if mode == "raise":
    raise RuntimeError("child failed on purpose")
seq = 0
while not stop.wait(0.02):
    pub.put(UavState(header=Header(seq=seq, source="child"), thrust_n=12.5))
    seq += 1
"""


@contextmanager
def child_process(
    endpoint: str, twin_id: str, mode: str, tmp_path: Path
) -> Iterator[subprocess.Popen[bytes]]:
    """Run CHILD in a fresh interpreter; kill it if the test leaves it running."""
    err = (tmp_path / f"child-{mode}.err").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, endpoint, twin_id, mode], cwd=ROOT, stderr=err
    )
    try:
        yield proc
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=5)
        err.close()


def ready(subscriber: Bus, publisher: Bus, name: str = "ready/sub") -> None:
    """Subscriber declares a token after its subscriptions; the publisher waits to see it.

    Zenoh cannot tell a client's publisher when a remote subscription is in place (its
    matching status is always true); declarations arrive in order, so the token can.
    """
    subscriber.declare_token(name)
    assert publisher.wait_alive([name], timeout_s=2.0)


def liveliness_queue(bus: Bus, pattern: str) -> queue.SimpleQueue[tuple[str, bool]]:
    events: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
    bus.watch_liveliness(pattern, lambda suffix, alive: events.put((suffix, alive)))
    return events


# -- pure helpers ----------------------------------------------------------------------------


def test_key_and_suffix_of() -> None:
    assert key("t1", "usv/state") == "tethertwin/t1/usv/state"
    assert key("t1", "health/*") == "tethertwin/t1/health/*"
    assert suffix_of("t1", "tethertwin/t1/usv/state") == "usv/state"
    for bad_id in ["", "a/b", "*", "a b", "x$"]:
        with pytest.raises(ValueError):
            key(bad_id, "usv/state")
    for bad_suffix in ["", "/usv", "usv/", "usv//state"]:
        with pytest.raises(ValueError):
            key("t1", bad_suffix)
    with pytest.raises(ValueError):
        suffix_of("t1", "tethertwin/t2/usv/state")


def test_free_port_is_bindable() -> None:
    port = free_port()
    assert 1024 <= port <= 65535
    with socket.socket() as s:
        s.bind(("127.0.0.1", port))


def test_make_config() -> None:
    ep = loopback_endpoint()
    zc = make_config(BusConfig(mode="router", listen=[ep], lease_ms=1500))
    assert json.loads(zc.get_json("mode")) == "router"
    assert json.loads(zc.get_json("listen/endpoints")) == [ep]
    assert json.loads(zc.get_json("scouting/multicast/enabled")) is False
    assert json.loads(zc.get_json("transport/link/tx/lease")) == 1500
    assert json.loads(zc.get_json("transport/link/tx/keep_alive")) == 4
    client = make_config(BusConfig(connect=[ep]))
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("scouting/gossip/enabled")) is False
    with pytest.raises(ValueError, match="connect"):
        make_config(BusConfig(mode="client"))
    with pytest.raises(ValueError, match="listen"):
        make_config(BusConfig(mode="router"))
    with pytest.raises(ValueError, match="mode"):
        make_config(BusConfig(mode="server", connect=[ep]))
    with pytest.raises(ValueError, match="identity"):
        make_config(BusConfig(connect=[ep], tls_dir="/nowhere"))
    with pytest.raises(FileNotFoundError, match="twin secure init"):
        make_config(BusConfig(connect=[ep], tls_dir="/nowhere", identity="uav"))


def test_client_without_router_fails_fast() -> None:
    start = time.monotonic()
    with pytest.raises(zenoh.ZError):
        Bus(BusConfig(connect=[loopback_endpoint()]))
    assert time.monotonic() - start < 2.0


# -- in-process sessions through the router --------------------------------------------------


def test_pubsub_roundtrip_protobuf(client: Client) -> None:
    a, b = client(), client()
    got: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    b.subscribe("usv/state", lambda suffix, payload: got.put((suffix, payload)))
    ready(b, a)
    pub = a.publisher("usv/state")
    assert pub.key_expr == a.key("usv/state")
    msg = UsvState(
        header=Header(seq=7, tick=3, sim_time_s=0.3, source="test"),
        winch_point=Vector3(x=1.0, y=-2.0, z=0.5),
        heave_m=0.42,
        hs_m=1.9,
    )
    pub.put(msg)
    suffix, payload = got.get(timeout=2.0)
    assert suffix == "usv/state"
    assert UsvState.FromString(payload) == msg
    # Bus.put with pre-serialised bytes takes the same path.
    a.put("usv/state", msg.SerializeToString())
    assert UsvState.FromString(got.get(timeout=2.0)[1]) == msg


def test_put_checks_the_message_type(client: Client) -> None:
    a = client()
    with pytest.raises(TypeError, match=r"tethertwin\.v1\.UsvState"):
        a.put("usv/state", WindState())
    with pytest.raises(TypeError):
        a.put("usv/state", "not bytes")  # type: ignore[arg-type]


def test_wildcard_subscriptions_and_twin_isolation(
    router: Router, client: Client, twin_id: str, wait_until: WaitUntil
) -> None:
    """Patterns match by chunks, and a twin id on the same router sees only its own keys."""
    a, b = client(), client()
    health: list[str] = []
    everything: list[str] = []
    b.subscribe("health/*", lambda suffix, payload: health.append(suffix))
    b.subscribe("**", lambda suffix, payload: everything.append(suffix))
    # Same router, another twin: must never reach our subscribers.
    other = Bus(BusConfig(twin_id=f"{twin_id}-other", connect=[router[1]]))
    try:
        for name in ("winch", "uav"):  # a provides these keys; events need some token
            a.declare_token(f"alive/{name}")
        ready(b, a)
        other.put("health/winch", Health(service="other"))
        a.put("health/winch", Health(service="winch"))
        a.put("health/uav", Health(service="uav"))
        a.put("events", Event(kind="test", text="hello"))
        a.put("ack/winch", Ack(tick=1, service="winch"))
        assert wait_until(lambda: len(everything) >= 4)
        time.sleep(0.05)  # nothing further must trickle in
        assert health == ["health/winch", "health/uav"]
        assert everything == ["health/winch", "health/uav", "events", "ack/winch"]
    finally:
        other.close()


def test_liveliness_history_and_undeclare(client: Client, wait_until: WaitUntil) -> None:
    a, b = client(), client()
    token = a.declare_token("svc/early")
    assert wait_until(lambda: b.alive("svc/*", timeout_s=0.2) == ["svc/early"])
    events = liveliness_queue(b, "svc/*")
    assert events.get(timeout=2.0) == ("svc/early", True)  # history: already alive
    a.declare_token("svc/late")
    assert events.get(timeout=2.0) == ("svc/late", True)
    # A session with a liveliness watcher of its own must still answer alive() completely
    # (zenoh 1.10.2 sometimes returns an empty get then; the bus works around it).
    assert all(b.alive("svc/*") == ["svc/early", "svc/late"] for _ in range(50))
    token.undeclare()
    assert events.get(timeout=2.0) == ("svc/early", False)
    a.close()  # a clean close withdraws the remaining token
    assert events.get(timeout=2.0) == ("svc/late", False)
    assert b.alive("svc/*", timeout_s=0.5) == []


def test_block_loses_nothing_to_a_slow_subscriber(client: Client, wait_until: WaitUntil) -> None:
    n = 20_000
    a, b = client(), client()
    seqs: list[int] = []

    def slow(suffix: str, payload: bytes) -> None:
        seqs.append(Ack.FromString(payload).header.seq)
        if len(seqs) % 100 == 0:
            time.sleep(0.001)  # lag behind the publisher on purpose

    b.subscribe("ack/bench", slow)
    a.declare_token("alive/bench")  # its provider: nothing waits for a token
    ready(b, a)
    pub = a.publisher("ack/bench")
    for i in range(n):
        pub.put(Ack(header=Header(seq=i, source="bench"), tick=i, service="bench"))
    assert wait_until(lambda: len(seqs) >= n, timeout_s=15.0), f"got {len(seqs)} of {n}"
    assert seqs == list(range(n))


def test_inbox_keeps_everything_in_order_past_its_capacity(
    client: Client, wait_until: WaitUntil
) -> None:
    """A queue of 64 inside Zenoh, 5000 puts, taken in batches: the link is held back while
    it is full, nothing is dropped, order and keys are kept."""
    n = 5000
    a, b = client(), client()
    inbox = b.inbox("ack/*", capacity=64)
    for name in ("one", "two"):
        a.declare_token(f"alive/{name}")
    ready(b, a)
    # Until b knows a provider's token its samples are held, then released behind the other
    # key's (seen once on a busy machine): the order across keys holds between trusted ones.
    assert wait_until(lambda: b.trust.known("alive/one") and b.trust.known("alive/two"))
    pubs = [a.publisher("ack/one"), a.publisher("ack/two")]
    done = threading.Event()

    def publish() -> None:
        for i in range(n):
            pubs[i % 2].put(Ack(header=Header(seq=i, source="bench"), tick=i))
        done.set()

    threading.Thread(target=publish, daemon=True).start()
    got: list[tuple[str, int]] = []
    deadline = time.monotonic() + 30
    while len(got) < n and time.monotonic() < deadline:
        batch = inbox.take(100)
        assert len(batch) <= 100
        got += [(suffix, Ack.FromString(p).tick) for suffix, p in batch]
        if not batch:
            time.sleep(0.001)
    assert [t for _, t in got] == list(range(n))
    assert all(suffix == ("ack/one", "ack/two")[t % 2] for suffix, t in got)
    assert done.wait(10)
    assert inbox.take() == []


def test_a_bus_closes_after_its_inbox_was_undeclared(client: Client) -> None:
    """Undeclaring twice is no error, and the session closes whatever its inboxes said."""
    bus = client()
    inbox = bus.inbox("ack/*")
    inbox.undeclare()
    inbox.undeclare()
    bus.close()
    assert bus.closed


def test_an_inbox_never_takes_its_own_sessions_puts(client: Client) -> None:
    """Its own put into a full queue would block the thread that empties it for good (a
    recorder's health put under a flood): an inbox gets other sessions' samples only."""
    a, b = client(), client()
    inbox = b.inbox("ack/*", capacity=4)
    a.declare_token("alive/one")
    b.declare_token("alive/two")
    ready(b, a)
    done = threading.Event()

    def publish() -> None:
        own = b.publisher("ack/two")
        for i in range(50):  # far more than the queue holds, none taken meanwhile
            own.put(Ack(header=Header(seq=i, source="two"), tick=i))
        done.set()

    threading.Thread(target=publish, daemon=True).start()
    assert done.wait(60), "a put into the session's own full inbox blocked"
    a.publisher("ack/one").put(Ack(header=Header(seq=0, source="one"), tick=7))
    got: list[tuple[str, int]] = []
    deadline = time.monotonic() + 30
    while not got and time.monotonic() < deadline:
        got = [(suffix, Ack.FromString(p).tick) for suffix, p in inbox.take()]
        time.sleep(0.01)
    assert got == [("ack/one", 7)]


def test_close_is_idempotent(client: Client) -> None:
    a = client()
    a.close()
    a.close()
    assert a.closed
    with pytest.raises(RuntimeError):
        a.put("events", b"")


# -- a service in a fresh process ------------------------------------------------------------


def test_subprocess_roundtrip_and_sigkill_liveliness(
    router: Router, client: Client, twin_id: str, tmp_path: Path
) -> None:
    watcher = client()
    events = liveliness_queue(watcher, "svc/*")
    states: queue.SimpleQueue[bytes] = queue.SimpleQueue()
    watcher.subscribe("uav/state", lambda suffix, payload: states.put(payload))
    with child_process(router[1], twin_id, "serve", tmp_path) as proc:
        assert events.get(timeout=10.0) == ("svc/child", True)
        state = UavState.FromString(states.get(timeout=5.0))
        assert state.header.source == "child"
        assert state.thrust_n == 12.5
        assert watcher.alive("svc/*") == ["svc/child"]

        proc.send_signal(signal.SIGKILL)
        start = time.monotonic()
        assert events.get(timeout=2.0) == ("svc/child", False)
        lost_after = time.monotonic() - start
        assert lost_after < 2.0
        assert proc.wait(timeout=5) == -signal.SIGKILL
    assert watcher.alive("svc/*", timeout_s=0.5) == []


@pytest.mark.parametrize(("mode", "rc"), [("sigterm", 0), ("raise", 1)])
def test_subprocess_exits_cleanly_without_close(
    router: Router, client: Client, twin_id: str, tmp_path: Path, mode: str, rc: int
) -> None:
    """A session left open with callbacks must not hang the interpreter at exit."""
    events = liveliness_queue(client(), "svc/*")
    child_mode = "raise" if mode == "raise" else "serve"
    with child_process(router[1], twin_id, child_mode, tmp_path) as proc:
        assert events.get(timeout=10.0) == ("svc/child", True)
        if mode == "sigterm":
            os.kill(proc.pid, signal.SIGTERM)
        try:
            assert proc.wait(timeout=5.0) == rc
        except subprocess.TimeoutExpired:
            pytest.fail(f"child ({mode}) hung at exit")
        assert events.get(timeout=2.0) == ("svc/child", False)


# -- pinning: each key to the session holding its provider's token ---------------------------


def _collect(bus: Bus, pattern: str) -> queue.SimpleQueue[tuple[str, bytes]]:
    got: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
    bus.subscribe(pattern, lambda suffix, payload: got.put((suffix, payload)))
    return got


def test_tokens_carry_the_zid_and_samples_their_source(client: Client, wait_until) -> None:
    """Callers see ``alive/<name>``; the network sees ``alive/<name>/<zid>``."""
    a, b = client(), client()
    seen: queue.SimpleQueue[tuple[str, bool, str | None]] = queue.SimpleQueue()
    b.watch_liveliness("alive/*", lambda s, alive, zid: seen.put((s, alive, zid)), with_zid=True)
    a.declare_token("alive/uav")
    assert seen.get(timeout=3.0) == ("alive/uav", True, a.zid)
    # A raw get, not the bus's: zenoh 1.10.2 sometimes answers a session that has a
    # liveliness watcher with nothing at all, so an empty answer is asked again.
    raw: list[str] = []
    assert wait_until(
        lambda: (
            raw.extend(
                str(r.ok.key_expr)
                for r in b.session.liveliness().get(b.key("alive/**"), timeout=1.0)
                if r.ok
            )
            or raw
        ),
        timeout_s=10.0,
    )
    assert raw == [b.key(f"alive/uav/{a.zid}")]
    assert split_token(f"alive/uav/{a.zid}") == ("alive/uav", a.zid)
    assert split_token("alive/uav") == ("alive/uav", None)
    assert provider_of("uav/state") == "alive/uav" and provider_of("clock") == "alive/supervisor"
    assert provider_of("state/winch") == "alive/winch" and provider_of("bench/x") is None


def test_a_stranger_cannot_put_on_a_pinned_key(client: Client, wait_until) -> None:
    winch, uav, stranger = client(), client(), client()
    got = _collect(uav, "tether/state")
    events = _collect(uav, "events")
    uav.declare_token("alive/uav")
    winch.declare_token("alive/winch")
    assert stranger.wait_alive(["alive/uav", "alive/winch"], timeout_s=3.0)
    assert wait_until(lambda: "alive/winch" in uav.alive("alive/*", timeout_s=0.2))
    stranger.put("tether/state", b"forged")
    stranger.put("events", b"forged-event")
    winch.put("tether/state", b"real")
    winch.put("events", b"real-event")
    assert got.get(timeout=3.0) == ("tether/state", b"real")
    assert events.get(timeout=3.0) == ("events", b"real-event")
    assert wait_until(lambda: uav.foreign() == {"tether/state": 1, "events": 1}, timeout_s=3.0)
    assert "no token of this twin" in uav.trust.last_foreign  # events came last
    assert got.empty() and events.empty()


def test_an_impostor_is_reported_and_cannot_hide_a_loss(client: Client, wait_until) -> None:
    watcher, real, impostor = client(), client(), client()
    changes: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
    impostors: queue.SimpleQueue[tuple[str, str | None]] = queue.SimpleQueue()
    watcher.watch_liveliness("alive/*", lambda s, alive: changes.put((s, alive)))
    watcher.watch_impostors(lambda s, zid: impostors.put((s, zid)))
    got = _collect(watcher, "winch/state")
    real.declare_token("alive/winch")
    assert changes.get(timeout=3.0) == ("alive/winch", True)
    impostor.declare_token("alive/winch")
    assert impostors.get(timeout=3.0) == ("alive/winch", impostor.zid)
    impostor.put("winch/state", b"impostor")
    real.put("winch/state", b"real")
    assert got.get(timeout=3.0) == ("winch/state", b"real")
    real.close()  # the real holder goes: reported although the impostor still holds a token
    assert changes.get(timeout=3.0) == ("alive/winch", False)
    assert watcher.alive("alive/*", timeout_s=0.5) == []
    impostor.put("winch/state", b"impostor-again")
    # The restarted provider (a new session) is trusted at once.
    restarted = client()
    restarted.declare_token("alive/winch")
    assert changes.get(timeout=3.0) == ("alive/winch", True)
    restarted.put("winch/state", b"restarted")
    assert got.get(timeout=3.0) == ("winch/state", b"restarted")
    assert watcher.foreign()["winch/state"] == 2
    assert got.empty() and changes.empty() and impostors.empty()


def test_a_sample_ahead_of_its_token_waits_for_it(client: Client) -> None:
    """Held while its provider is unknown, delivered once the token names its session."""
    sub = client()
    got = _collect(sub, "uav/state")
    sub.declare_token("alive/recorder")  # some token: the twin is pinned from now on
    early = zenoh.open(_raw_config(sub))
    try:
        pub = early.declare_publisher(sub.key("uav/state"))
        pub.put(b"early", source_info=zenoh.SourceInfo(pub.id, 1))
        time.sleep(0.3)
        assert got.empty()
        token = early.liveliness().declare_token(sub.key(f"alive/uav/{early.zid()}"))
        assert got.get(timeout=3.0) == ("uav/state", b"early")
        token.undeclare()
    finally:
        early.close()


def test_a_legacy_provider_without_zid_still_works(client: Client, wait_until: WaitUntil) -> None:
    """A token without a zid chunk pins "no source info": raw puts pass, stamped ones do not."""
    sub, stamped = client(), client()
    got = _collect(sub, "uav/state")
    legacy = zenoh.open(_raw_config(sub))
    try:
        token = legacy.liveliness().declare_token(sub.key("alive/uav"))
        assert sub.wait_alive(["alive/uav"], timeout_s=3.0)
        stamped.put("uav/state", b"stamped")
        legacy.put(sub.key("uav/state"), b"legacy")
        assert got.get(timeout=3.0) == ("uav/state", b"legacy")
        token.undeclare()
    finally:
        legacy.close()
    # The stamped sample came over another link: it may arrive after the token went, be
    # held and be judged (dropped) only after PIN_WAIT_S and a token query.
    assert wait_until(lambda: sub.foreign() == {"uav/state": 1}, timeout_s=PIN_WAIT_S + 10)
    assert got.empty()


def test_an_unknown_provider_is_let_in_after_the_wait(client: Client) -> None:
    """No token ever (a legacy twin): samples wait PIN_WAIT_S, then pass in order."""
    a, b = client(), client()
    got = _collect(b, "usv/state")
    ready(b, a)
    start = time.monotonic()
    for i in range(50):
        a.put("usv/state", str(i).encode())
    first = got.get(timeout=PIN_WAIT_S + 3.0)
    assert time.monotonic() - start >= PIN_WAIT_S * 0.9
    rest = [got.get(timeout=3.0) for _ in range(49)]
    assert [int(p) for _, p in [first, *rest]] == list(range(50))


def test_a_held_sample_is_judged_only_after_a_token_query_answered_after_it() -> None:
    """A busy machine: the sender's token comes late. Its held events wait past PIN_WAIT_S
    until a token query asked after they came is answered; a stranger's are dropped then."""
    trust = Trust("twin/t/")
    trust.token("alive/recorder/aa", True, mine=True)  # a token is pinned: strangers are dropped
    got: list[bytes] = []
    gate = _Gate(trust, lambda _suffix, payload: got.append(payload))
    asked_before = time.monotonic()
    gate.offer("events", "bb", b"slow provider")
    gate.offer("events", "cc", b"stranger")
    time.sleep(PIN_WAIT_S * 1.1)
    gate.flush(expire=True, asked_at=asked_before)  # an answer from before they came: no proof
    assert gate.holding and not got and not trust.foreign()
    trust.token("alive/uav/bb", True, queried=True)  # what an answered query asked now finds
    gate.flush(expire=True, asked_at=time.monotonic())
    assert got == [b"slow provider"] and not gate.holding
    assert trust.foreign() == {"events": 1}


def _raw_config(bus: Bus) -> zenoh.Config:
    """A raw zenoh client config joining ``bus``'s router."""
    zc = zenoh.Config()
    zc.insert_json5("mode", json.dumps("client"))
    zc.insert_json5("connect/endpoints", json.dumps(bus.cfg.connect))
    zc.insert_json5("scouting/multicast/enabled", "false")
    return zc


def test_a_token_removal_zenoh_lost_is_found_by_two_full_token_queries() -> None:
    """Trust.reconcile: a pinned holder missing from two complete, non-empty answers
    RECONCILE_S apart is gone; an empty answer, one answer alone, a holder pinned after the
    query was asked, or this session's own token are never taken for gone."""
    trust = Trust("tethertwin/t/")
    zid_a, zid_b, zid_me = "a" * 32, "b" * 32, "c" * 32
    trust.token(f"alive/recorder/{zid_a}", True)
    trust.token(f"alive/me/{zid_me}", True, mine=True)
    t0 = time.monotonic() + 0.001  # both were pinned before this query was asked
    other = {f"alive/uav/{zid_b}"}
    assert not trust.reconcile(set(), t0 + 5 * RECONCILE_S)  # empty: proves nothing
    assert not trust.reconcile(other, t0)  # the first miss only
    assert not trust.reconcile({f"alive/recorder/{zid_a}"}, t0 + RECONCILE_S / 2)  # back
    assert not trust.reconcile(other, t0 + RECONCILE_S)  # the count starts again
    assert trust.alive() == {"alive/recorder": zid_a, "alive/me": zid_me}
    assert trust.reconcile(other, t0 + 2 * RECONCILE_S)
    assert trust.alive() == {"alive/me": zid_me}  # its own token is never reconciled away
    # The next holder of the token is pinned, not taken for an impostor of the stale one.
    trust.token(f"alive/recorder/{zid_b}", True)
    assert trust.alive()["alive/recorder"] == zid_b
    # A stale answer cannot revive the old holder: the removal counts as seen.
    assert not trust.token(f"alive/recorder/{zid_a}", True, queried=True)
    late = time.monotonic() + 10.0  # a holder pinned after the query was asked: left alone
    assert not trust.reconcile(other, late - 20.0) and not trust.reconcile(other, late)


def test_query_caches_of_more_than_a_reply_channel_never_blocks(
    client: Client, wait_until: WaitUntil
) -> None:
    """This session's own cache of 300 (a reply channel holds 256): its replies come before
    ``get`` returns, and with a channel ``get`` itself blocked for good (as on a busy
    machine any cache's may: a recorder stuck at its end, seen on CI)."""
    bus = client()
    bus.declare_token("alive/uav")
    assert bus.wait_alive(["alive/uav"], timeout_s=5.0)
    uav = bus.publisher("uav/state")
    for seq in range(300):
        uav.put(UavState(header=Header(seq=seq, source="uav")))
    inbox = bus.inbox("**")
    done: list[int] = []
    threading.Thread(target=lambda: done.append(bus.query_caches(inbox)), daemon=True).start()
    assert wait_until(lambda: bool(done), timeout_s=CACHE_QUERY_S + 10), "query_caches blocked"
    assert done == [300]
    got: list[int] = []
    assert wait_until(
        lambda: (
            got.extend(UavState.FromString(p).header.seq for _, p in inbox.take())
            or len(got) >= 300
        ),
        timeout_s=PIN_WAIT_S + 10,
    )
    assert got == list(range(300))


def test_query_caches_gives_every_cached_sample_of_trusted_publishers(
    client: Client, wait_until: WaitUntil
) -> None:
    """Bus.query_caches: all an advanced publisher's cache holds, through the inbox's filter
    (a stranger's cache on a pinned provider's key is dropped and counted)."""
    pub, stranger, witness, sub = client(), client(), client(), client()
    pub.declare_token("alive/uav")
    live = _collect(witness, "uav/state")
    ready(witness, pub)
    ready(witness, stranger, "ready/stranger")
    uav = pub.publisher("uav/state")
    for seq in range(300):
        uav.put(UavState(header=Header(seq=seq, source="uav")))
    stranger.publisher("uav/state").put(UavState(header=Header(seq=0, source="forged")))
    # Every put has been delivered (the witness saw them) before the inbox exists: on a busy
    # machine some would still be on their way and reach its subscription live.
    assert wait_until(
        lambda: live.qsize() == 300 and witness.foreign() == {"uav/state": 1}, timeout_s=20.0
    )
    inbox = sub.inbox("**")  # a plain subscription: it got none of them
    assert sub.wait_alive(["alive/uav"], timeout_s=5.0)
    assert sub.query_caches(inbox) == 301
    got: list[int] = []
    assert wait_until(
        lambda: (
            got.extend(UavState.FromString(p).header.seq for _, p in inbox.take())
            or (len(got) >= 300 and sub.foreign() == {"uav/state": 1})
        ),
        timeout_s=PIN_WAIT_S + 10,
    ), (len(got), sub.foreign())
    assert got == list(range(300))
