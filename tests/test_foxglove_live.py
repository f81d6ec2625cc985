"""The live Foxglove bridge (twin/viewers/foxglove_live.py), seen by a client of the Foxglove
WebSocket protocol: a real-time run of `twin launch --foxglove PORT`, and a `websockets` client that
negotiates the subprotocol, reads serverInfo and advertise, subscribes, and decodes the binary
messageData frames with the protobuf classes. Bad input, drops and refusals without a twin; and
clients that misbehave (one that stops reading, one that floods bad frames) against `twin
foxglove` on a router of the test's own."""

from __future__ import annotations

import base64
import itertools
import json
import math
import re
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from foxglove import Context
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf import descriptor_pb2
from websockets.client import ClientProtocol
from websockets.frames import Frame, Opcode
from websockets.protocol import State
from websockets.typing import Subprotocol
from websockets.uri import parse_uri

from tests.support.bus import new_twin_id
from tests.support.cli import twin_cmd
from tests.support.foxglove import SUBPROTOCOLS, Session, launch_watched
from tests.support.paths import ROOT
from twin.bus.endpoints import free_port
from twin.bus.session import Bus
from twin.commands import main as cli
from twin.contract import msgs
from twin.viewers.foxglove_live import Bridge, SampleQueue

DURATION_S = 10.0  # long enough that a client slowed by a busy machine still sees most of it
pytestmark = pytest.mark.timeout(300)


def _port_free(port: int) -> bool:
    with socket.socket() as sock:
        try:
            sock.bind(("127.0.0.1", port))
        except OSError:
            return False
        return True


@pytest.fixture(scope="module")
def live() -> Session:
    """A real-time run with the bridge, watched by one Foxglove client from start to end."""
    port = free_port()
    cmd = twin_cmd("launch", "--clock", "realtime")
    cmd += ["--no-record"]
    cmd += ["--duration", str(DURATION_S), "--no-progress", "--foxglove", str(port)]
    cmd += ["--twin-id", new_twin_id("fox")]
    s = launch_watched(cmd, port)
    s.port_free_after = _port_free(port)
    return s


def _stats_at_exit(output: str) -> dict[str, int]:
    line = re.search(r"foxglove: stopped: (.*) \(CPU", output)
    assert line, output
    return {k: int(v) for k, v in (item.rsplit(" ", 1) for item in line[1].split(", "))}


def test_protocol_and_schemas_are_advertised(live: Session) -> None:
    assert live.subprotocol in SUBPROTOCOLS
    assert "time" in live.server_info["capabilities"]
    assert "protobuf" in live.server_info["supportedEncodings"]
    uav = live.channels["uav/state"]
    assert (uav["encoding"], uav["schemaName"], uav["schemaEncoding"]) == (
        "protobuf",
        "tethertwin.v1.UavState",
        "protobuf",
    )
    fds = descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(uav["schema"]))
    proto = next(f for f in fds.file if f.package == "tethertwin.v1")
    assert "UavState" in {m.name for m in proto.message_type}
    assert live.channels["foxglove/scene"]["schemaName"] == "foxglove.SceneUpdate"
    # every key of the twin is bridged: the services' own and the supervisor's
    for topic in ("usv/state", "env/wind", "winch/state", "planner/reference", "clock"):
        assert live.channels[topic]["schemaName"].startswith("tethertwin.v1."), topic
    assert any(t.startswith("health/") for t in live.channels)


def test_twin_messages_decode_on_sim_time(live: Session) -> None:
    frames = live.frames_of("uav/state")
    assert len(frames) >= 10
    states = [msgs.UavState.FromString(data) for _, data in frames]
    assert {st.header.source for st in states} == {"uav"}
    for (log_ns, _), st in zip(frames, states, strict=True):
        assert log_ns == round(st.header.sim_time_s * 1e9)  # log time = sim time
    times = [st.header.sim_time_s for st in states]
    assert all(b > a for a, b in itertools.pairwise(times))
    assert times[-1] <= DURATION_S + 1e-9
    assert all(0.0 < st.position.z < 200.0 for st in states)  # flying, not in the sea
    assert all(math.isfinite(st.electrical_power_w) and st.thrust_n > 0 for st in states)
    counts = {t: len(f) for t, f in live.frames.items()}
    tethers = [msgs.TetherState.FromString(d) for _, d in live.frames.get("tether/state", [])]
    assert tethers, (counts, sorted(live.channels), live.output[-3000:])
    assert {t.header.source for t in tethers} == {"winch"} and tethers[-1].length_m > 0


def test_scene_channel_decodes(live: Session) -> None:
    frames = live.frames_of("foxglove/scene")
    assert len(frames) >= 5
    updates = [SceneUpdate.FromString(data) for _, data in frames]
    ids = {e.id for e in updates[-1].entities}
    assert {"tether", "uav", "boat", "sea_surface"} <= ids
    assert all(e.frame_id == "world" for e in updates[-1].entities)
    logs = [ns for ns, _ in frames]
    assert logs == sorted(logs) and len(set(logs)) == len(logs)
    assert live.server_times_ns and max(live.server_times_ns) <= round(DURATION_S * 1e9)


def test_run_unharmed_bridge_counts_and_stops_cleanly(live: Session) -> None:
    assert live.exit_code == 0, live.output  # the bridge never fails the run
    assert "Traceback" not in live.output
    stats = _stats_at_exit(live.output)
    assert stats["received"] == stats["bridged"] + stats["undecodable"] + stats["unknown_key"]
    assert stats["bridged"] >= len(live.frames_of("uav/state")) and stats["undecodable"] == 0
    health = [json.loads(data) for _, data in live.frames_of("bridge/health")]
    assert health and health[-1]["bridged"] <= stats["bridged"]
    assert live.port_free_after  # SIGTERM stopped the server: its port is free again


def test_a_bridge_that_cannot_serve_is_a_reason_not_a_stop() -> None:
    """The run goes on to its end without it, and says the view asked for never came."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = sock.getsockname()[1]
        cmd = twin_cmd("launch", "--clock", "realtime", "--duration", "1")
        cmd += ["--no-record", "--no-progress", "--foxglove", str(port)]
        for service in ("disturbance", "winch", "uav", "planner"):  # the clock alone
            cmd += ["--without", service]
        cmd += ["--twin-id", new_twin_id("fox")]
        run = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    out = run.stdout + run.stderr
    assert run.returncode == 3, out  # degraded: the clock reached the end
    assert f"twin foxglove: error: cannot serve on 127.0.0.1:{port}" in out
    assert "foxglove: not up (exited with code 2); the run goes on without it" in out
    assert "foxglove lost (not up: exited with code 2): the run went on without it" in out


# -- without a twin ----------------------------------------------------------------------------


def _header(seq: int, t_s: float, source: str) -> msgs.Header:
    return msgs.Header(seq=seq, tick=seq, sim_time_s=t_s, source=source)


def test_bad_input_is_counted_never_bridged() -> None:
    bridge = Bridge(Context(), scene_period_s=0.0)
    good = msgs.UavState(header=_header(0, 0.5, "uav")).SerializeToString()
    no_time = msgs.UavState(header=_header(1, math.inf, "uav")).SerializeToString()
    nan_tether = msgs.TetherState(header=_header(0, 0.5, "winch"))
    nan_tether.lowest_point.x = math.nan
    bridge.handle("uav/state", good)
    bridge.handle("uav/state", b"\xff\xff\xff")  # not protobuf
    bridge.handle("uav/state", no_time)  # sim time that cannot stamp it
    bridge.handle("winch/command", b"")  # no header at all
    bridge.handle("no/such/key", good)
    bridge.handle("tether/state", nan_tether.SerializeToString())  # raw yes, no scene
    s = bridge.stats
    assert (s.received, s.bridged, s.undecodable, s.unknown_key) == (6, 2, 3, 1)
    assert s.scene_skipped == 1 and s.derived == 1  # the uav/state's frame transform
    assert bridge.last_log_ns == 500_000_000


def test_a_full_queue_drops_and_counts_never_blocks() -> None:
    q = SampleQueue(capacity=100)
    for i in range(250):
        q.offer("uav/state", bytes([i]))
    assert q.dropped == 150
    taken = q.take(1000)
    assert [p for _, p in taken] == [bytes([i]) for i in range(100)]  # oldest kept, in order
    q.offer("uav/state", b"x")
    assert q.take() == [("uav/state", b"x")] and q.dropped == 150


def test_a_taken_port_or_no_router_is_refused_in_one_line(
    router: tuple[object, str], twin_id: str, capsys: pytest.CaptureFixture[str]
) -> None:
    _, endpoint = router
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        port = str(sock.getsockname()[1])
        code = cli.main(["foxglove", "--port", port, "--connect", endpoint, "--twin-id", twin_id])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err
    assert f"twin foxglove: error: cannot serve on 127.0.0.1:{port}: " in err
    code = cli.main(["foxglove", "--port", "0", "--connect", f"tcp/127.0.0.1:{free_port()}"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("twin foxglove: error: cannot join tcp/127.0.0.1:")


# -- clients that misbehave ----------------------------------------------------------------------


class BareClient:
    """A Foxglove client on a bare socket (the frames made and parsed by websockets' sans-I/O
    protocol): it reads only when asked, so it can stop reading, as a stalled tab would."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket()
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # before: the window
        self.sock.settimeout(10)
        self.sock.connect(("127.0.0.1", port))
        uri = parse_uri(f"ws://127.0.0.1:{port}")
        self.proto = ClientProtocol(uri, subprotocols=[Subprotocol(p) for p in SUBPROTOCOLS])
        self.proto.send_request(self.proto.connect())
        self._flush()
        while self.proto.state is State.CONNECTING:
            self._receive()
        assert self.proto.state is State.OPEN, self.proto.handshake_exc

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def _flush(self) -> None:
        self.sock.sendall(b"".join(self.proto.data_to_send()))

    def _receive(self) -> None:
        data = self.sock.recv(65536)
        self.proto.receive_data(data) if data else self.proto.receive_eof()

    def send(self, message: str | bytes) -> None:
        if isinstance(message, str):
            self.proto.send_text(message.encode())
        else:
            self.proto.send_binary(message)
        self._flush()

    def frames(self, timeout_s: float = 60.0) -> Iterator[Frame]:
        """Every frame from the server, read as it comes, until it closes the connection."""
        deadline = time.monotonic() + timeout_s
        while self.proto.state is not State.CLOSED:
            assert time.monotonic() < deadline, "the server said nothing wanted in time"
            self._receive()
            yield from (e for e in self.proto.events_received() if isinstance(e, Frame))

    def subscribe(self, topic: str) -> None:
        """Subscribe to ``topic`` once advertised, and read until a message on it came."""
        channel = None
        for f in self.frames():
            if f.opcode is Opcode.BINARY and f.data[0] == 1:
                return  # messageData: subscribed
            if f.opcode is not Opcode.TEXT:
                continue
            msg = json.loads(f.data)
            advertised = {c["topic"]: c["id"] for c in msg.get("channels", ())}
            # Asked again after an "Unknown channel ID": the SDK advertises a channel a moment
            # before it takes subscriptions to it.
            if topic in advertised or (msg["op"] == "status" and channel is not None):
                channel = advertised.get(topic, channel)
                sub = {"id": 1, "channelId": channel}
                self.send(json.dumps({"op": "subscribe", "subscriptions": [sub]}))
        raise AssertionError(f"the server closed before a message on {topic} came")


def _start_bridge(endpoint: str, twin_id: str, *extra: str) -> tuple[subprocess.Popen, int]:
    """``twin foxglove`` on a free port: the process and its port, once it serves."""
    cmd = [sys.executable, "-m", "twin.commands.foxglove", "--connect", endpoint]
    cmd += ["--twin-id", twin_id, "--port", "0", *extra]
    proc = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    for line in proc.stdout:
        if served := re.search(r"live on ws://127\.0\.0\.1:(\d+)", line):
            return proc, int(served[1])
    raise AssertionError(f"the bridge exited with code {proc.wait()} before it served")


def _stop(proc: subprocess.Popen) -> str:
    """SIGTERM, and the rest of its output once it has exited (killed if not in 30 s)."""
    proc.send_signal(signal.SIGTERM)
    try:
        return proc.communicate(timeout=30)[0]
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _unsent_bytes(local_port: int, remote_port: int) -> int:
    """Bytes queued in this machine's TCP socket ``local_port`` -> ``remote_port``, unsent."""
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        _sl, local, remote, _st, queues, *_ = line.split()
        if (int(local.split(":")[1], 16), int(remote.split(":")[1], 16)) == (
            local_port,
            remote_port,
        ):
            return int(queues.split(":")[0], 16)
    return 0


def _stuck(local_port: int, remote_port: int) -> bool:
    """That socket holds unsent bytes that do not move: a writer to it is blocked (20 MB were
    sent to it, more than its buffers hold)."""
    before = _unsent_bytes(local_port, remote_port)
    time.sleep(0.5)
    return before > 0 and _unsent_bytes(local_port, remote_port) == before


def _tether(tick: int, points: int = 2000) -> bytes:
    """A tether state with a long shape (~50 kB): a few fill a socket's buffers."""
    m = msgs.TetherState(header=_header(tick, tick * 0.02, "winch"), length_m=100.0)
    for i in range(points):
        p = m.shape.add()
        p.x, p.z = i * 0.05, 10.0
    return m.SerializeToString()


def test_a_client_that_stops_reading_cannot_hold_the_stop(
    router: tuple[Bus, str], twin_id: str, wait_until
) -> None:
    """The SDK's stop waits for each client's close frame to be written: for a client that
    reads nothing, for ever. The bridge drops it and exits with its counts."""
    bus, endpoint = router
    bridge, port = _start_bridge(endpoint, twin_id, "--scene-hz", "0.001")
    bus.declare_token("alive/winch")
    tether = bus.publisher("tether/state")
    publishing = threading.Thread(target=lambda: [tether.put(_tether(k)) for k in range(400)])
    try:
        client = BareClient(port)
        publishing.start()  # ~20 MB, at Zenoh's pace
        client.subscribe("tether/state")  # then it reads no more
        publishing.join()
        assert wait_until(lambda: _stuck(port, client.port), timeout_s=60)
        started = time.monotonic()
        out = _stop(bridge)
    finally:
        if bridge.poll() is None:
            _stop(bridge)
        publishing.join()
    assert bridge.returncode == 0, out
    stats = _stats_at_exit(out)
    assert stats["clients_dropped"] == 1 and stats["bridged"] > 1, out
    assert time.monotonic() - started < 30  # communicate's bound: it exited, it did not hang


def test_a_flood_of_bad_frames_is_counted_in_a_few_lines(
    router: tuple[Bus, str], twin_id: str
) -> None:
    """Each frame for a channel nobody advertised is an error of the SDK's: shown at the 1st,
    2nd, 4th, ... of its kind with its count, and every one counted."""
    _, endpoint = router
    bridge, port = _start_bridge(endpoint, twin_id)
    dropped = False
    try:
        client = BareClient(port)
        try:
            for _ in range(20_000):
                client.send(struct.pack("<BI", 1, 99) + b"junk")  # clientMessageData, ch. 99
            subscribe = {"op": "subscribe", "subscriptions": [{"id": 1, "channelId": 7}]}
            client.send(json.dumps(subscribe))
            client.proto.send_close()
            client._flush()
            for _ in client.frames():  # until the server closed: it has read every frame
                pass
        except ConnectionResetError:
            # The SDK may drop a client that reads none of the status replies it is sent (a
            # busy machine lets them pile up): then fewer frames were read, as many counted.
            dropped = True
        out = _stop(bridge)
    finally:
        if bridge.poll() is None:
            _stop(bridge)
    assert bridge.returncode == 0, out
    errors = _stats_at_exit(out)["client_errors"]
    lines = out.splitlines()
    assert len(lines) < 40, out  # 20,001 before
    unknown = [line for line in lines if "Received message for unknown channel" in line]
    shown = [int(line.rsplit(" ", 1)[1].rstrip(")")) for line in unknown if "so far" in line]
    assert shown and all(n & (n - 1) == 0 for n in shown), out  # the 1st, 2nd, 4th, ...
    if not dropped:
        assert errors == 20_001, out
        assert len(unknown) == 15 and unknown[-1].endswith("(this kind so far: 16384)"), out
        assert sum("subscribe to unknown channel" in line for line in lines) == 1
    else:
        assert 1 <= errors <= 20_001 and len(unknown) <= 15, out
