"""``twin check``: the verdicts on synthetic streams, the bus path, the CLI's exit codes.

The judging (:func:`twin.commands.check_verdicts.assess`) is tested on streams built here with
known flaws; the observing (:func:`twin.commands.check_watch.observe`) on a real router, with a
lockstep clock published by the test and with the simulated twin itself (its own uav service
must pass).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from tests.support.paths import ROOT
from twin.commands import check
from twin.commands.check_verdicts import assess
from twin.commands.check_watch import KeyStats, Observation, UsageError
from twin.contract import msgs, topology

LOCKSTEP, REALTIME = msgs.CLOCK_MODE_LOCKSTEP, msgs.CLOCK_MODE_REALTIME


def uav(seq: int, t: float = 0.0, x: float = 23.0, source: str = "dev") -> bytes:
    msg = msgs.UavState(position=msgs.Vector3(x=x, y=0.0, z=50.8), thrust_n=60.0)
    msg.header.seq, msg.header.sim_time_s, msg.header.source = seq, t, source
    msg.header.tick = round(t * 50)
    return msg.SerializeToString()


def clock(t: float, mode: int = REALTIME, dt: float = 0.02) -> msgs.Clock:
    return msgs.Clock(tick=round(t / dt), sim_time_s=t, dt_s=dt, mode=mode)


def observed(
    stream, duration: float = 3.0, mode: int | None = None, dt: float = 0.02, alive: bool = True
) -> Observation:
    """An observation of uav/state from (wall time, payload, clock or None) triples."""
    ks = KeyStats("uav/state", msgs.UavState)
    for wall, payload, clk in stream:
        ks.add(payload, wall, clk)
    obs = Observation("uav", "test", 0.0, duration, {"uav/state": ks}, alive_at_end=alive)
    if mode is not None:
        obs.clock_mode, obs.clock_dt_s, obs.clock_messages = mode, dt, 1
    return obs


def good(n: int = 150, rate: float = 50.0, **kw) -> list:
    return [(i / rate, uav(i, i / rate, **kw), None) for i in range(n)]


def statuses(report: dict) -> dict[str, str]:
    return {c["check"]: c["status"] for c in report["checks"]}


def test_a_good_stream_is_conformant() -> None:
    report = assess(observed(good()))
    assert report["conformant"], report["problems"]
    assert set(statuses(report).values()) == {"pass"}
    assert report["keys"]["uav/state"]["wall_rate_hz"] == pytest.approx(50.0, rel=0.01)


@pytest.mark.parametrize(
    ("stream", "check_name", "text"),
    [
        (good(30, rate=10.0), "rate", "9.7 Hz (wall"),
        ([*good(149), (2.99, uav(149, x=float("nan")), None)], "ranges", "non-finite"),
        ([*good(149), (2.99, uav(149, x=200000.0), None)], "ranges", "out-of-range"),
        ([*good(149), (2.99, b"\xff\xff\xff", None)], "decode", "malformed"),
        ([*good(149), (2.99, msgs.UavState().SerializeToString(), None)], "decode", "header"),
        ([*good(149), (2.99, uav(148, 2.99), None)], "stamps", "repeated"),
        ([*good(149), (2.99, uav(149, 1.0), None)], "stamps", "rewind"),
        ([(i / 50, uav(3 * i, i / 50), None) for i in range(150)], "gaps", "lost"),
        ([*good(149), (2.99, uav(0, source="other"), None)], "sources", "2 publishers"),
        (good(100), "silence", "longest pause"),  # silent for the last second
    ],
    ids=[
        "slow",
        "nan",
        "range",
        "garbage",
        "no-header",
        "repeat",
        "rewind",
        "gaps",
        "two",
        "quiet",
    ],
)
def test_each_flaw_fails_its_check(stream, check_name: str, text: str) -> None:
    report = assess(observed(stream))
    assert not report["conformant"]
    assert statuses(report)[check_name] == "fail", report["checks"]
    assert any(check_name in p and text in p for p in report["problems"]), report["problems"]


def test_a_lost_message_is_a_warning_and_an_empty_source_too() -> None:
    stream = [(i / 50, uav(i + (i > 70), i / 50, source=""), None) for i in range(150)]
    report = assess(observed(stream))
    assert report["conformant"], report["problems"]
    assert statuses(report)["gaps"] == "warn" and statuses(report)["sources"] == "warn"


def test_lockstep_judges_sim_time_not_wall_time() -> None:
    # One message per tick, in a burst at ~500 Hz of wall time, then nothing: a lockstep twin.
    stream = [(i / 500, uav(i, i * 0.02), clock(i * 0.02, LOCKSTEP)) for i in range(150)]
    report = assess(observed(stream, mode=LOCKSTEP))
    assert report["conformant"], report["problems"]
    assert "silence" not in statuses(report)
    assert report["keys"]["uav/state"]["sim_rate_hz"] == pytest.approx(50.0)
    # Two messages per tick is twice the rate.
    doubled = [(i / 500, uav(i, (i // 2) * 0.02), None) for i in range(300)]
    assert statuses(assess(observed(doubled, mode=LOCKSTEP)))["rate"] == "fail"
    # The same burst with no clock is judged on the wall clock: 150 in 0.3 s, then silence.
    bad = assess(observed([(w, p, None) for w, p, _ in stream]))
    assert statuses(bad)["silence"] == "fail"
    assert any("wall, no clock" in c["detail"] for c in bad["checks"])


def test_real_time_stamps_must_follow_the_clock() -> None:
    behind = [(i / 50, uav(i, i / 50), clock(i / 50 + 1.0)) for i in range(150)]
    report = assess(observed(behind, mode=REALTIME))
    assert statuses(report)["lag"] == "fail" and statuses(report)["rate"] == "pass"
    frozen = [(i / 50, uav(i, 0.0), clock(i / 50)) for i in range(150)]
    report = assess(observed(frozen, mode=REALTIME))
    assert statuses(report)["rate"] == "fail"
    assert any("does not advance" in p for p in report["problems"])


def test_expected_rate_comes_from_the_option_then_the_clock() -> None:
    stream = [(i / 100, uav(i, i / 100), None) for i in range(300)]
    assert assess(observed(stream, mode=REALTIME, dt=0.01))["expected_rate_hz"] == 100.0
    assert statuses(assess(observed(stream, mode=REALTIME, dt=0.01)))["rate"] == "pass"
    assert statuses(assess(observed(stream)))["rate"] == "fail"  # 100 Hz, 50 expected
    assert statuses(assess(observed(stream), rate_hz=100.0))["rate"] == "pass"
    assert statuses(assess(observed(stream), rate_hz=90.0, tolerance=0.2))["rate"] == "pass"


def test_liveliness_must_be_there_and_stay() -> None:
    assert "no liveliness token" in assess(observed(good(), alive=False))["problems"][0]
    obs = observed(good())
    obs.alive_lost = 1  # lost and back: a provider may rejoin, so a warning, not a failure
    report = assess(obs)
    assert report["conformant"] and report["problems"] == []
    [verdict] = [c for c in report["checks"] if c["check"] == "liveliness"]
    assert verdict["status"] == "warn" and "lost during the check, and back" in verdict["detail"]


def test_every_key_of_a_service_is_checked() -> None:
    keys = {k: KeyStats(k, msgs.message_type_for(k)) for k in topology.PROVIDES["planner"]}
    for i in range(150):
        for k in ("planner/reference", "winch/command"):
            msg = msgs.message_type_for(k)()
            msg.header.seq, msg.header.source = i, "planner"
            keys[k].add(msg.SerializeToString(), i / 50, None)
    report = assess(Observation("planner", "t", 0.0, 3.0, keys, alive_at_end=True))
    assert report["problems"] == ["uav/setpoint: messages: nothing received in 3.0 s"]
    json.dumps(report, allow_nan=False)  # what --json prints


# -- on a real bus -------------------------------------------------------------------------


def test_observe_a_lockstep_provider_on_the_bus(router, client, twin_id) -> None:
    """The test plays supervisor (lockstep clock, 8 ticks a grant) and provider at once."""
    bus = client()
    bus.declare_token("alive/uav")
    bus.declare_token("alive/supervisor")  # clocks count only from the supervisor's session
    pub = bus.publisher("uav/state")
    running = True

    def provide() -> None:
        tick = 0
        while running:
            for _ in range(8):
                bus.put("clock", _stamped(clock(tick * 0.02, LOCKSTEP), tick))
                pub.put(uav(tick, tick * 0.02, source="uav"))
                tick += 1
            time.sleep(0.02)  # 400 ticks per wall second

    thread = threading.Thread(target=provide, daemon=True)
    thread.start()
    try:
        _, endpoint = router
        report = check.check("uav", [endpoint], twin_id=twin_id, duration_s=1.0)
    finally:
        running = False
        thread.join(timeout=2.0)
    assert report["conformant"], report["problems"]
    assert report["clock"]["mode"] == "lockstep" and report["clock"]["dt_s"] == 0.02
    fig = report["keys"]["uav/state"]
    assert fig["sim_rate_hz"] == pytest.approx(50.0) and fig["wall_rate_hz"] > 200.0


def _stamped(msg: msgs.Clock, seq: int) -> msgs.Clock:
    msg.header.seq, msg.header.tick, msg.header.source = seq, msg.tick, "supervisor"
    msg.header.sim_time_s = msg.sim_time_s
    return msg


def test_the_simulated_uav_service_passes_in_lockstep(router, client, twin_id) -> None:
    """The reference implementation (twin/services/uav.py) on a lockstep clock the test grants."""
    _, endpoint = router
    absent = [a for name in ("disturbance", "winch", "planner") for a in ("--without", name)]
    service = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "twin.services.uav",
            "--connect",
            endpoint,
            "--twin-id",
            twin_id,
            "--clock",
            "lockstep",
            *absent,
        ],
        cwd=ROOT,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    bus = client()
    bus.declare_token("alive/supervisor")  # the uav takes clocks from this session only
    running = True

    def grant() -> None:  # 8 ticks per clock message, ~400 ticks per wall second
        tick = 7
        while running:
            bus.put("clock", _stamped(clock(tick * 0.02, LOCKSTEP), tick // 8))
            tick += 8
            time.sleep(0.02)

    thread = threading.Thread(target=grant, daemon=True)
    try:
        assert bus.wait_alive(["alive/uav"], timeout_s=20.0)
        thread.start()
        report = check.check("uav", [endpoint], twin_id=twin_id, duration_s=1.0)
    finally:
        running = False
        if thread.is_alive():
            thread.join(timeout=2.0)
        service.send_signal(signal.SIGTERM)
        assert service.wait(timeout=10.0) == 0
    assert report["conformant"], report["problems"]
    assert report["clock"]["mode"] == "lockstep"
    assert report["keys"]["uav/state"]["sim_rate_hz"] == pytest.approx(50.0)
    assert report["keys"]["uav/state"]["sources"] == ["uav"]


@pytest.mark.parametrize(
    ("args", "text"),
    [
        (["uav", "--duration", "0"], "--duration"),
        (["uav", "--rate-hz", "-5"], "--rate-hz"),
        (["uav", "--tolerance", "1.5"], "--tolerance"),
        (["uav", "--twin-id", "a/b"], "twin id"),
    ],
    ids=["duration", "rate", "tolerance", "twin-id"],
)
def test_usage_errors_exit_2_with_a_message(args: list[str], text: str, capsys) -> None:
    assert check.main(args) == 2
    assert text in capsys.readouterr().err


def test_an_unknown_service_is_a_usage_error(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        check.main(["nosuch"])
    assert exc.value.code == 2
    assert "invalid choice: 'nosuch'" in capsys.readouterr().err


def test_an_unreachable_network_exits_2_without_a_traceback() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "twin.commands.check", "uav", "--connect", "tcp/127.0.0.1:1"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=30,
        env=dict(os.environ, COLUMNS="200"),
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert "cannot join the Zenoh network at tcp/127.0.0.1:1" in out.stderr
    assert "Traceback" not in out.stderr


def test_check_a_secured_twin(tmp_path, twin_id) -> None:
    """Mutual TLS: the check presents a certificate of the twin's CA; without one it cannot join."""
    from twin.bus.config import BusConfig
    from twin.bus.endpoints import free_port
    from twin.bus.session import Bus, start_router
    from twin.commands import secure

    tls = tmp_path / "secrets"
    secure.init(tls)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = start_router([endpoint], twin_id=twin_id, tls_dir=str(tls))
    cfg = BusConfig(twin_id=twin_id, connect=[endpoint], tls_dir=str(tls), identity="uav")
    provider = Bus(cfg)
    running = True

    def provide() -> None:
        pub, seq, start = provider.publisher("uav/state"), 0, time.monotonic()
        while running:
            pub.put(uav(seq, source="uav"))
            seq += 1
            # On a 50 Hz grid of the wall clock: on a busy machine a late put is caught up,
            # not carried forward as a lower rate the check would rightly fail.
            time.sleep(max(0.0, start + seq * 0.02 - time.monotonic()))

    thread = threading.Thread(target=provide, daemon=True)
    try:
        provider.declare_token("alive/uav")
        thread.start()
        report = check.check("uav", [endpoint], twin_id, duration_s=1.0, tls_dir=str(tls))
        assert report["conformant"], report["problems"]
        with pytest.raises(UsageError, match="needs --secure"):
            check.check("uav", [endpoint], twin_id, duration_s=1.0)
    finally:
        running = False
        thread.join(timeout=2.0)
        provider.close()
        router.close()
