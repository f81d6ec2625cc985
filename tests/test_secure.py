"""twin.commands.secure and the TLS part of twin.bus on real Zenoh: mutual TLS, the router's
access control by certificate common name, refused logins. Loopback only, random free ports."""

from __future__ import annotations

import argparse
import json
import queue
import stat
import subprocess
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
from rerun.chunk import RrdReader

from tests.support.cli import twin_cmd
from tests.support.foxglove import launch_watched
from twin.bus.config import BusConfig, make_config, tls_endpoint
from twin.bus.endpoints import free_port
from twin.bus.session import Bus, start_router
from twin.commands import secure
from twin.contract import msgs
from twin.contract.topology import PROVIDES
from twin.viewers import foxglove_live as foxglove
from twin.viewers import live as viewer

Router = tuple[Bus, str]
Connect = Callable[..., Bus]
Samples = queue.SimpleQueue[tuple[str, bytes]]
REFUSE_WITHIN_S = 5.0  # a refused login must fail, and fail in bounded time


@pytest.fixture(scope="module")
def tls_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``twin secure init`` output, shared by the module's tests (keys take milliseconds)."""
    root = tmp_path_factory.mktemp("secure") / "secrets"
    secure.init(root)
    return root


def _open_router(twin_id: str, tls_dir: Path) -> Router:
    for attempt in range(3):
        endpoint = f"tcp/127.0.0.1:{free_port()}"
        try:
            return start_router([endpoint], twin_id=twin_id, tls_dir=str(tls_dir)), endpoint
        except zenoh.ZError:  # the free port was taken between probing and binding
            if attempt == 2:
                raise
    raise AssertionError("unreachable")


@pytest.fixture
def tls_router(twin_id: str, tls_dir: Path) -> Iterator[Router]:
    """An embedded router with mTLS and the ACL: (router bus, its tcp/ endpoint)."""
    bus, endpoint = _open_router(twin_id, tls_dir)
    try:
        yield bus, endpoint
    finally:
        bus.close()


@pytest.fixture
def connect(tls_router: Router, twin_id: str, tls_dir: Path) -> Iterator[Connect]:
    """``connect(identity)``: a client presenting ``identity``'s certificate; closed at teardown."""
    opened: list[Bus] = []

    def make(identity: str, directory: Path = tls_dir) -> Bus:
        cfg = BusConfig(
            twin_id=twin_id, connect=[tls_router[1]], tls_dir=str(directory), identity=identity
        )
        bus = Bus(cfg)
        opened.append(bus)
        return bus

    try:
        yield make
    finally:
        for bus in reversed(opened):
            bus.close()


def collect(bus: Bus, pattern: str) -> Samples:
    got: Samples = queue.SimpleQueue()
    bus.subscribe(pattern, lambda suffix, payload: got.put((suffix, payload)))
    return got


def ready(subscriber: Bus, identity: str, *publishers: Bus) -> None:
    """Subscriber declares its (ACL-allowed) token after subscribing; publishers wait for it."""
    subscriber.declare_token(f"alive/{identity}")
    for pub in publishers:
        assert pub.wait_alive([f"alive/{identity}"], timeout_s=3.0)


def receive_until(got: Samples, last: tuple[str, bytes], timeout_s: float = 3.0) -> list:
    """Everything received up to and including ``last`` (fails if ``last`` never comes)."""
    seen: list[tuple[str, bytes]] = []
    deadline = time.monotonic() + timeout_s
    while last not in seen:
        remaining = deadline - time.monotonic()
        assert remaining > 0, f"{last} never arrived; got {seen}"
        try:
            seen.append(got.get(timeout=remaining))
        except queue.Empty:
            continue
    return seen


def drain(got: Samples) -> list[tuple[str, bytes]]:
    out = []
    while not got.empty():
        out.append(got.get_nowait())
    return out


def assert_refused(cfg: BusConfig) -> None:
    start = time.monotonic()
    with pytest.raises(zenoh.ZError):
        Bus(cfg).close()
    assert time.monotonic() - start < REFUSE_WITHIN_S


# -- files and the ACL (no network) ----------------------------------------------------------


def test_init_writes_ca_router_and_service_certificates(tls_dir: Path) -> None:
    ca = x509.load_pem_x509_certificate((tls_dir / "ca.pem").read_bytes())
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    for name in [*secure.DEFAULT_IDENTITIES, "router"]:
        cert = x509.load_pem_x509_certificate((tls_dir / f"{name}.pem").read_bytes())
        cert.verify_directly_issued_by(ca)
        cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value
        eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
        assert ExtendedKeyUsageOID.CLIENT_AUTH in eku
        if name == "router":
            san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
            assert [str(ip) for ip in san.get_values_for_type(x509.IPAddress)] == ["127.0.0.1"]
            assert san.get_values_for_type(x509.DNSName) == ["localhost"]
            assert ExtendedKeyUsageOID.SERVER_AUTH in eku
        else:
            assert cn == name  # the ACL's cert_common_names
            assert ExtendedKeyUsageOID.SERVER_AUTH not in eku
    for key in tls_dir.glob("*.key"):
        assert stat.S_IMODE(key.stat().st_mode) == 0o600, key
    assert stat.S_IMODE(tls_dir.stat().st_mode) == 0o700
    # The ACL is the JSON written after the comment header, and it is what acl_config makes.
    text = (tls_dir / "acl.json5").read_text()
    body = "\n".join(line for line in text.splitlines() if not line.startswith("//"))
    assert json.loads(body) == secure.acl_config(secure.DEFAULT_IDENTITIES)


def test_init_refuses_to_replace_a_ca_unless_forced(tmp_path: Path) -> None:
    secure.init(tmp_path, services=["planner"])
    before = (tmp_path / "ca.pem").read_bytes()
    with pytest.raises(FileExistsError, match=r"ca\.pem"):
        secure.init(tmp_path, services=["planner"])
    assert (tmp_path / "ca.pem").read_bytes() == before
    secure.init(tmp_path, services=["planner"], force=True)
    assert (tmp_path / "ca.pem").read_bytes() != before
    with pytest.raises(ValueError, match="reserved"):
        secure.init(tmp_path / "x", services=["router"])
    with pytest.raises(ValueError, match="service name"):
        secure.init(tmp_path / "x", services=["Bad Name"])


def test_acl_table() -> None:
    acl = secure.acl_config()
    assert acl["enabled"] is True
    assert acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}

    def puts(name: str) -> set[str]:
        return {k.removeprefix("tethertwin/*/") for k in rules[f"put-{name}"]["key_exprs"]}

    def own(name: str) -> set[str]:
        state = {f"state/{name}"} if name in secure.CHECKPOINTED else set()
        return {f"health/{name}", f"ack/{name}", "events"} | state

    assert puts("disturbance") == {"usv/state", "env/wind"} | own("disturbance")
    assert puts("winch") == {"winch/state", "tether/state"} | own("winch")
    assert puts("uav") == {"uav/state", "power/state"} | own("uav")
    assert puts("planner") == {"planner/reference", "winch/command", "uav/setpoint"} | own(
        "planner"
    )
    assert puts("supervisor") == {"clock"} | own("supervisor")
    assert puts("recorder") == {"health/recorder"}
    # The views put nothing: no put rule at all, their token and the common reading only.
    policies = {p["id"]: p["rules"] for p in acl["policies"]}
    for name in secure.READ_ONLY:
        assert secure.allowed_puts(name) == [] and f"put-{name}" not in rules
        assert policies[f"policy-{name}"] == ["read", "deliver", f"alive-{name}"]
    assert {f"alive/{n}" for n in secure.READ_ONLY} == {viewer.TOKEN, foxglove.TOKEN}
    for name in secure.DEFAULT_SERVICES:
        assert rules[f"put-{name}"]["flows"] == ["ingress"]
    for name in secure.DEFAULT_IDENTITIES:
        assert rules[f"alive-{name}"]["key_exprs"] == [
            f"tethertwin/*/alive/{name}",
            f"tethertwin/*/alive/{name}/*",
        ]
    # Every key a service publishes is allowed (checkpoints included: restarts need them).
    for name, keys in PROVIDES.items():
        assert puts(name) >= {*keys, f"state/{name}", f"health/{name}", f"ack/{name}"}
    assert {s["id"]: s["cert_common_names"] for s in acl["subjects"]} == {
        n: [n] for n in secure.DEFAULT_IDENTITIES
    }
    # A device bridge gets only the common keys; a twin id narrows every key.
    one = secure.acl_config(["bridge"], twin_id="t1")
    assert {r["id"]: r["key_exprs"] for r in one["rules"]}["put-bridge"] == [
        "tethertwin/t1/health/bridge",
        "tethertwin/t1/ack/bridge",
        "tethertwin/t1/events",
    ]
    with pytest.raises(ValueError):
        secure.acl_config(["planner"], twin_id="a/b")


def test_make_config_with_tls(tls_dir: Path) -> None:
    ep = "tcp/127.0.0.1:7447"
    zc = make_config(BusConfig(mode="router", listen=[ep], tls_dir=str(tls_dir)))

    def get(path: str) -> object:
        return json.loads(zc.get_json(path))

    assert get("listen/endpoints") == ["tls/127.0.0.1:7447"]
    assert get("transport/link/protocols") == ["tls"]
    assert get("transport/link/tls/enable_mtls") is True
    assert get("transport/link/tls/listen_certificate") == str(tls_dir.resolve() / "router.pem")
    assert get("access_control/default_permission") == "deny"
    client = make_config(
        BusConfig(connect=["tls/localhost:7447"], tls_dir=str(tls_dir), identity="winch")
    )
    assert json.loads(client.get_json("connect/endpoints")) == ["tls/localhost:7447"]
    assert json.loads(client.get_json("transport/link/tls/connect_certificate")) == str(
        tls_dir.resolve() / "winch.pem"
    )
    assert json.loads(client.get_json("access_control/enabled")) is False  # the router's job
    assert tls_endpoint("tcp/[::1]:7447") == "tls/[::1]:7447"
    with pytest.raises(ValueError, match="tcp/ or tls/"):
        make_config(BusConfig(connect=["udp/127.0.0.1:7447"], tls_dir=str(tls_dir), identity="uav"))
    with pytest.raises(ValueError, match="identity"):
        make_config(BusConfig(connect=[ep], tls_dir=str(tls_dir)))
    with pytest.raises(ValueError, match="peer"):
        make_config(BusConfig(mode="peer", connect=[ep], tls_dir=str(tls_dir), identity="uav"))
    with pytest.raises(FileNotFoundError, match="twin secure init"):
        make_config(BusConfig(connect=[ep], tls_dir=str(tls_dir / "nowhere"), identity="uav"))
    with pytest.raises(FileNotFoundError, match="stranger"):
        make_config(BusConfig(connect=[ep], tls_dir=str(tls_dir), identity="stranger"))


def test_cli_init_and_help(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = argparse.ArgumentParser(prog="twin")
    secure.add_secure_cli(p.add_subparsers(dest="command", required=True))
    out = tmp_path / "s"
    args = p.parse_args(
        ["secure", "init", str(out), "--services", "planner,winch", "--hosts", "10.1.2.3,boat"]
    )
    assert args.func(args) == 0
    assert "planner host: ca.pem planner.pem planner.key" in capsys.readouterr().out
    names = [f"{n}.{ext}" for n in ("ca", "planner", "router", "winch") for ext in ("key", "pem")]
    assert sorted(f.name for f in out.iterdir()) == sorted([*names, "acl.json5"])
    router = x509.load_pem_x509_certificate((out / "router.pem").read_bytes())
    san = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["boat"]
    assert args.func(args) == 2  # exists already: refused, with a message
    assert "--force" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        p.parse_args(["secure", "init", "--help"])
    assert "common name is the service name" in capsys.readouterr().out


# -- mutual TLS and the ACL on real Zenoh ----------------------------------------------------


def test_planner_command_reaches_winch_over_mtls(connect: Connect) -> None:
    winch, planner = connect("winch"), connect("planner")
    got = collect(winch, "winch/command")
    ready(winch, "winch", planner)
    planner.put("winch/command", b"reel-in")
    assert got.get(timeout=3.0) == ("winch/command", b"reel-in")


def test_client_without_certificate_is_refused(
    tls_router: Router, twin_id: str, tls_dir: Path
) -> None:
    """It trusts the CA but presents no certificate: the router's mTLS refuses the link."""
    zc = zenoh.Config()
    port = tls_router[1].rsplit(":", 1)[1]
    for path, value in [
        ("mode", "client"),
        ("connect/endpoints", [f"tls/127.0.0.1:{port}"]),
        ("scouting/multicast/enabled", False),
        ("transport/link/tls/root_ca_certificate", str(tls_dir / "ca.pem")),
    ]:
        zc.insert_json5(path, json.dumps(value))
    start = time.monotonic()
    with pytest.raises(zenoh.ZError):
        zenoh.open(zc).close()
    assert time.monotonic() - start < REFUSE_WITHIN_S


def test_plain_tcp_client_is_refused(tls_router: Router, twin_id: str) -> None:
    assert_refused(BusConfig(twin_id=twin_id, connect=[tls_router[1]]))


def test_certificate_from_another_ca_is_refused(
    tls_router: Router, twin_id: str, tmp_path: Path
) -> None:
    """Same name, same file layout, another CA: the router does not trust it, nor it the router."""
    rogue = tmp_path / "rogue"
    secure.init(rogue, services=["planner"])
    assert_refused(
        BusConfig(twin_id=twin_id, connect=[tls_router[1]], tls_dir=str(rogue), identity="planner")
    )


def test_client_checks_the_routers_name(twin_id: str, tmp_path: Path) -> None:
    """A router whose certificate is for another host is refused by the client."""
    elsewhere = tmp_path / "elsewhere"
    secure.init(elsewhere, services=["planner"], hosts=["boat.example"])
    bus, endpoint = _open_router(twin_id, elsewhere)
    try:
        assert_refused(
            BusConfig(
                twin_id=twin_id, connect=[endpoint], tls_dir=str(elsewhere), identity="planner"
            )
        )
    finally:
        bus.close()


def test_put_on_another_services_key_is_dropped(connect: Connect) -> None:
    """The uav's certificate is valid, but winch/command is the planner's: the router drops it.

    The uav's later uav/state travels the same link after it: once that arrives, the dropped
    put would have arrived before it.
    """
    winch, planner, uav = connect("winch"), connect("planner"), connect("uav")
    got = collect(winch, "winch/command")
    states = collect(winch, "uav/state")
    ready(winch, "winch", planner, uav)
    uav.put("winch/command", b"forged")
    uav.put("uav/state", b"uav-state")
    planner.put("winch/command", b"legit")
    assert states.get(timeout=3.0) == ("uav/state", b"uav-state")
    assert receive_until(got, ("winch/command", b"legit")) == [("winch/command", b"legit")]
    time.sleep(0.1)
    assert got.empty()


def test_recorder_reads_everything_and_writes_only_its_health(connect: Connect) -> None:
    recorder, disturbance, winch = connect("recorder"), connect("disturbance"), connect("winch")
    everything = collect(recorder, "**")
    usv = collect(winch, "usv/state")
    health = collect(winch, "health/recorder")
    ready(recorder, "recorder", disturbance)
    ready(winch, "winch", disturbance, recorder)
    disturbance.put("usv/state", b"sea")
    disturbance.put("env/wind", b"wind")
    assert receive_until(everything, ("env/wind", b"wind")) == [
        ("usv/state", b"sea"),
        ("env/wind", b"wind"),
    ]
    recorder.put("usv/state", b"forged")
    recorder.put("health/recorder", b"ok")  # allowed, and after the forged put on one link
    assert health.get(timeout=3.0) == ("health/recorder", b"ok")
    assert receive_until(usv, ("usv/state", b"sea")) == [("usv/state", b"sea")]
    time.sleep(0.1)
    assert usv.empty()


@pytest.mark.parametrize("view", secure.READ_ONLY)
def test_a_view_reads_everything_and_puts_nothing(connect: Connect, view: str) -> None:
    """The viewer's and the bridge's identities: every put refused by the router, a health
    report of its own name included; their token (what the launcher waits for) passes."""
    watcher, disturbance, winch = connect(view), connect("disturbance"), connect("winch")
    everything = collect(watcher, "**")
    heard = collect(winch, "**")
    ready(winch, "winch", disturbance, watcher)
    watcher.declare_token(f"alive/{view}")
    assert winch.wait_alive([f"alive/{view}"], timeout_s=3.0)
    for key in ("usv/state", "events", f"health/{view}", "clock"):
        watcher.put(key, b"from-the-view")
    disturbance.put("usv/state", b"sea")
    assert receive_until(everything, ("usv/state", b"sea"))
    assert receive_until(heard, ("usv/state", b"sea")) == [("usv/state", b"sea")]
    time.sleep(0.3)
    assert drain(heard) == []  # none of the view's puts passed the router


def test_liveliness_tokens_only_under_ones_own_name(connect: Connect) -> None:
    planner, uav = connect("planner"), connect("uav")
    uav.declare_token("alive/winch")  # impersonation: dropped
    token = uav.declare_token("alive/uav")
    assert planner.wait_alive(["alive/uav"], timeout_s=3.0)
    assert planner.alive("alive/*", timeout_s=0.5) == ["alive/uav"]
    token.undeclare()
    deadline = time.monotonic() + 3.0
    while planner.alive("alive/*", timeout_s=0.2) and time.monotonic() < deadline:
        time.sleep(0.02)
    assert planner.alive("alive/*", timeout_s=0.5) == []


def test_router_session_publishes_the_clock(tls_router: Router, connect: Connect) -> None:
    """The launcher's own session lives inside the router: clock reaches every client."""
    router, _ = tls_router
    winch = connect("winch")
    got = collect(winch, "clock")
    winch.declare_token("alive/winch")
    assert router.wait_alive(["alive/winch"], timeout_s=3.0)
    router.put("clock", b"tick")
    assert got.get(timeout=3.0) == ("clock", b"tick")


def test_a_certificate_unknown_to_the_acl_gets_nothing(
    connect: Connect, tls_dir: Path, tmp_path: Path
) -> None:
    """Signed by the twin's CA but not in the ACL: it connects, and every message is denied."""
    from cryptography.hazmat.primitives import serialization

    ca_key = serialization.load_pem_private_key((tls_dir / "ca.key").read_bytes(), None)
    ca_cert = x509.load_pem_x509_certificate((tls_dir / "ca.pem").read_bytes())
    key, cert = secure.make_cert(ca_key, ca_cert, "stranger")  # type: ignore[arg-type]
    other = tmp_path / "other"
    other.mkdir()
    (other / "ca.pem").write_bytes((tls_dir / "ca.pem").read_bytes())
    (other / "stranger.pem").write_bytes(secure.cert_pem(cert))
    (other / "stranger.key").write_bytes(secure.key_pem(key))
    (other / "stranger.key").chmod(0o600)
    stranger, winch, planner = connect("stranger", other), connect("winch"), connect("planner")
    heard_by_stranger = collect(stranger, "events")
    heard_by_winch = collect(winch, "events")
    ready(winch, "winch", planner)
    ready(planner, "planner", winch)  # events pass from a holder of a token of the twin
    stranger.put("events", b"from-stranger")
    planner.put("events", b"from-planner")
    assert heard_by_winch.get(timeout=3.0) == ("events", b"from-planner")
    time.sleep(0.3)
    assert heard_by_winch.empty()
    # Nothing through the router; at most its own put, delivered inside its own session.
    assert set(drain(heard_by_stranger)) <= {("events", b"from-stranger")}


def _secured_launch(tls_dir: Path, *args: str) -> list[str]:
    """``twin launch --secure DIR ARGS`` on a twin id of its own, unrecorded."""
    cmd = twin_cmd("launch", "--secure", str(tls_dir), *args)
    cmd += ["--twin-id", f"sec-{uuid.uuid4().hex[:8]}", "--no-record", "--no-progress"]
    return [*cmd, "--start-timeout", "240"]


def test_a_secured_twin_restarts_a_killed_service(tmp_path: Path, tls_dir: Path) -> None:
    """Checkpoints pass the ACL (state/<name>), so the killed winch resumes from one."""
    out = tmp_path / "summary.json"
    cmd = _secured_launch(tls_dir, "--duration", "8", "--seed", "7", "--inject", "3 kill winch")
    proc = subprocess.run(
        [*cmd, "--summary-json", str(out)], capture_output=True, text=True, timeout=600
    )
    summary = json.loads(out.read_text())
    assert summary["completed"], proc.stdout[-3000:]
    (fault,) = summary["faults"]
    assert fault["service"] == "winch" and fault["action"] == "restarted", fault
    assert fault["checkpoint_tick"] >= 0  # resumed from a checkpoint, not from scratch
    assert summary["tension_b_max_n"] > 1.0
    assert "Traceback" not in proc.stdout + proc.stderr


def test_a_secured_twin_is_watched_live(tmp_path: Path, tls_dir: Path) -> None:
    """Both views join as their read-only identities: the viewer's file has the run, and a
    Foxglove client gets the run's messages through the bridge."""
    port, rrd = free_port(), tmp_path / "live.rrd"
    cmd = _secured_launch(tls_dir, "--clock", "realtime", "--duration", "4", "--viewer", str(rrd))
    seen = launch_watched([*cmd, "--foxglove", str(port)], port)
    assert seen.exit_code == 0, seen.output
    assert "not up" not in seen.output and "Traceback" not in seen.output, seen.output
    states = [msgs.UavState.FromString(data) for _, data in seen.frames_of("uav/state")]
    assert len(states) >= 50 and {s.header.source for s in states} == {"uav"}
    rows = sum(c.num_rows for c in RrdReader(rrd).stream() if c.entity_path == "/world/uav")
    assert rows >= 150, seen.output  # 201 ticks in 4 s; a busy machine's real time may skip


def test_views_that_never_come_up_are_reasons_of_the_run(tmp_path: Path) -> None:
    """A TLS directory without the views' certificates (made before they had any): the run
    goes on to its end, and its outcome names each view asked for and why it is missing."""
    old = tmp_path / "old"
    secure.init(old, services=secure.DEFAULT_SERVICES)
    out = tmp_path / "summary.json"
    cmd = _secured_launch(old, "--duration", "2", "--viewer", str(tmp_path / "live.rrd"))
    cmd += ["--foxglove", str(free_port()), "--summary-json", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    summary = json.loads(out.read_text())
    assert proc.returncode == 3 and summary["clock_completed"], proc.stdout + proc.stderr
    assert sorted(summary["outcome"]["reasons"]) == [
        "foxglove lost (not up: exited with code 2): the run went on without it",
        "viewer lost (not up: exited with code 1): the run went on without it",
    ]
    assert "TLS files missing for 'viewer'" in proc.stderr
