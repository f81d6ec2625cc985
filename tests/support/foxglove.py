"""A Foxglove client of a live run: a `websockets` client that negotiates the subprotocol,
reads serverInfo and advertise, subscribes to the wanted topics as they are advertised, and
keeps the binary messageData and time frames, until the launcher stops the bridge. Used by
the Foxglove bridge's tests and the secured twin's."""

from __future__ import annotations

import json
import re
import struct
import subprocess
import time
from dataclasses import dataclass, field

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from tests.support.paths import ROOT

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]  # the same protocol, renamed
WANTED = ("uav/state", "tether/state", "foxglove/scene", "bridge/health")


@dataclass
class Session:
    """What a Foxglove client saw of one live run, and how the run ended."""

    started: float = 0.0  # monotonic s of the launch
    subprotocol: str | None = None
    server_info: dict = field(default_factory=dict)
    channels: dict[str, dict] = field(default_factory=dict)  # topic -> advertised channel
    frames: dict[str, list[tuple[int, bytes]]] = field(default_factory=dict)  # (log ns, data)
    server_times_ns: list[int] = field(default_factory=list)
    statuses: list[str] = field(default_factory=list)  # the server's status messages
    output: str = ""
    exit_code: int | None = None
    port_free_after: bool = False
    #: Wall seconds from the launch to the connection and to each topic's subscription.
    connected_after_s: float | None = None
    subscribed_after_s: dict[str, float] = field(default_factory=dict)

    def frames_of(self, topic: str) -> list[tuple[int, bytes]]:
        """The frames of ``topic``; none is a failure that says what the client saw."""
        got = self.frames.get(topic)
        assert got, (
            f"no {topic} frame: frames { ({t: len(f) for t, f in self.frames.items()}) }, "
            f"connected after {self.connected_after_s} s, subscribed after "
            f"{self.subscribed_after_s}, {len(self.server_times_ns)} time frames, statuses "
            f"{self.statuses}, exit code "
            f"{self.exit_code}; the launcher's output ends:\n{self.output[-3000:]}"
        )
        return got


def _connect(port: int, deadline: float, launcher: subprocess.Popen):
    """A client connection, retried while the bridge starts (it comes up beside the twin)."""
    while True:
        try:
            return connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS, open_timeout=5)
        except OSError:
            assert launcher.poll() is None and time.monotonic() < deadline, "no bridge came up"
            time.sleep(0.2)


def _subscribe_new(ws, s: Session, subs: dict[int, str], active: dict[str, int]) -> None:
    """Subscribe to each wanted topic once it is advertised, and again when it is advertised
    on another channel or its subscription was refused (``subs``: every subscription id ->
    its topic; ``active``: topic -> the channel id subscribed to)."""
    new = [t for t in WANTED if t in s.channels and active.get(t) != s.channels[t]["id"]]
    if new:
        ids = {len(subs) + i + 1: t for i, t in enumerate(new)}
        ws.send(
            json.dumps(
                {
                    "op": "subscribe",
                    "subscriptions": [
                        {"id": i, "channelId": s.channels[t]["id"]} for i, t in ids.items()
                    ],
                }
            )
        )
        subs.update(ids)
        active.update({t: s.channels[t]["id"] for t in new})
        s.subscribed_after_s.update({t: round(time.monotonic() - s.started, 2) for t in new})


def _forget(active: dict[str, int], channel_ids: set[int]) -> None:
    """Drop the subscriptions of these channels (gone, or refused by the server)."""
    for topic in [t for t, c in active.items() if c in channel_ids]:
        del active[topic]


def _read(ws, s: Session, subs: dict[int, str], active: dict[str, int]) -> None:
    """One frame: JSON control messages (serverInfo, advertise, unadvertise, status),
    binary messageData (op 1) and time (op 2)."""
    msg = ws.recv(timeout=1.0)
    if isinstance(msg, str):
        d = json.loads(msg)
        if d["op"] == "serverInfo":
            s.server_info = d
        elif d["op"] == "advertise":
            s.channels.update({c["topic"]: c for c in d["channels"]})
        elif d["op"] == "unadvertise":
            gone = set(d["channelIds"])
            s.channels = {t: c for t, c in s.channels.items() if c["id"] not in gone}
            _forget(active, gone)
        elif d["op"] == "status":
            s.statuses.append(d.get("message", ""))
            # A subscription the server refused is asked for again (a busy machine once saw
            # "Unknown channel ID" for a channel it had advertised).
            refused = re.fullmatch(r"Unknown channel ID: (\d+)", d.get("message", ""))
            if refused:
                _forget(active, {int(refused[1])})
        return
    if msg[0] == 1:
        _op, sub_id, log_ns = struct.unpack_from("<BIQ", msg)
        s.frames.setdefault(subs[sub_id], []).append((log_ns, msg[13:]))
    elif msg[0] == 2:
        s.server_times_ns.append(struct.unpack_from("<BQ", msg)[1])


def watch(port: int, launcher: subprocess.Popen, s: Session) -> None:
    """Read the live run until the launcher has stopped the bridge."""
    ws = _connect(port, time.monotonic() + 240, launcher)
    s.connected_after_s = round(time.monotonic() - s.started, 2)
    s.subprotocol = ws.subprotocol
    subs: dict[int, str] = {}
    active: dict[str, int] = {}
    with ws:
        while True:
            try:
                _read(ws, s, subs, active)
            except TimeoutError:
                pass
            except ConnectionClosed:
                return  # the run ended: the launcher stopped the bridge
            _subscribe_new(ws, s, subs, active)


def launch_watched(cmd: list[str], port: int) -> Session:
    """Run ``twin launch ... --foxglove PORT`` (``cmd``), watched by one client from start to
    end: what it saw, the launcher's output and exit code."""
    launcher = subprocess.Popen(
        cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
    )
    s = Session(started=time.monotonic())
    try:
        watch(port, launcher, s)
        s.output, _ = launcher.communicate(timeout=120)
    finally:
        if launcher.poll() is None:
            launcher.kill()
            launcher.communicate()
    s.exit_code = launcher.returncode
    return s
