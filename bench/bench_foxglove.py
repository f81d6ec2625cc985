"""The live Foxglove bridge under load: messages bridged per second, what is dropped, and
what it costs the twin.

    python -m bench.bench_foxglove [--duration 60] [--json out.json]

A lockstep run at full speed (the heaviest load the twin makes: ~10 keys x several hundred
ticks a second) with ``twin launch --foxglove PORT``, and one WebSocket client subscribed to
every channel, as the Foxglove app showing every panel would be. Reported: the bridge's own
counts (its exit line: received, bridged, derived, dropped when behind), what reached the
client and the sequence gaps it saw per twin key (the SDK's per-client backlog drops the
oldest when the client is slower), and the real-time factor beside one run without the
bridge.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import tempfile
import threading
import time
import uuid
from pathlib import Path

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from tests.support.cli import twin_cmd
from twin import recording
from twin.bus.endpoints import free_port
from twin.contract import msgs

SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]


def _launch(args: list[str]) -> tuple[subprocess.Popen, Path]:
    tmp = Path(tempfile.mkdtemp())
    summary = tmp / "summary.json"
    cmd = twin_cmd("launch", "--no-progress", "--no-record")
    cmd += ["--twin-id", f"bench-{uuid.uuid4().hex[:6]}", "--summary-json", str(summary), *args]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return proc, summary


class Client:
    """Subscribes to every advertised channel; counts messages, bytes and seq gaps."""

    def __init__(self) -> None:
        self.messages = 0
        self.bytes = 0
        self.gaps = 0
        self.first_s: float | None = None
        self.last_s = 0.0
        self._last_seq: dict[tuple[str, str], int] = {}
        self._topics: dict[int, str] = {}

    def run(self, port: int, proc: subprocess.Popen) -> None:
        while True:
            try:
                ws = connect(f"ws://127.0.0.1:{port}", subprotocols=SUBPROTOCOLS)
                break
            except OSError:
                if proc.poll() is not None:
                    return
                time.sleep(0.1)
        with ws:
            try:
                for msg in ws:
                    self._frame(ws, msg)
            except ConnectionClosed:
                return

    def _frame(self, ws, msg: str | bytes) -> None:
        if isinstance(msg, str):
            d = json.loads(msg)
            if d["op"] == "advertise":
                subs = []
                for c in d["channels"]:
                    sub_id = len(self._topics) + 1
                    self._topics[sub_id] = c["topic"]
                    subs.append({"id": sub_id, "channelId": c["id"]})
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            return
        if msg[0] != 1:
            return
        now = time.monotonic()
        self.first_s = self.first_s or now
        self.last_s = now
        self.messages += 1
        self.bytes += len(msg)
        topic = self._topics[int.from_bytes(msg[1:5], "little")]
        if msgs.message_type_for(topic) is not None and (h := recording.parse_header(msg[13:])):
            last = self._last_seq.get((topic, h.source))
            if last is not None and h.seq > last + 1:
                self.gaps += h.seq - last - 1
            self._last_seq[(topic, h.source)] = h.seq


def _bridge_stats(output: str) -> dict[str, int]:
    line = re.search(r"foxglove: stopped: (.*) \(CPU", output)
    if not line:
        return {}
    return {k: int(v) for k, v in (item.rsplit(" ", 1) for item in line[1].split(", "))}


def measure(duration_s: float) -> dict:
    port = free_port()
    proc, summary = _launch(["--duration", str(duration_s), "--foxglove", str(port)])
    client = Client()
    reader = threading.Thread(target=client.run, args=(port, proc), daemon=True)
    reader.start()
    out, _ = proc.communicate()
    reader.join(timeout=10)
    with_bridge = json.loads(summary.read_text())
    plain, plain_summary = _launch(["--duration", str(duration_s)])
    plain.communicate()
    without = json.loads(plain_summary.read_text())
    stats = _bridge_stats(out)
    span = client.last_s - (client.first_s or client.last_s)
    return {
        "duration_s": duration_s,
        "bridge": stats,
        "bridge_msgs_per_wall_s": stats.get("received", 0) / with_bridge["clock_wall_s"],
        "client_messages": client.messages,
        "client_msgs_per_s": client.messages / span if span else 0.0,
        "client_mb_per_s": client.bytes / span / 1e6 if span else 0.0,
        "client_seq_gaps": client.gaps,
        "real_time_factor_with_bridge": with_bridge["real_time_factor"],
        "real_time_factor_without": without["real_time_factor"],
        "exit_code_with_bridge": proc.returncode,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=60.0, help="sim s of the lockstep run")
    p.add_argument("--json", help="also write the figures here")
    args = p.parse_args()
    res = measure(args.duration)
    print(json.dumps(res, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
