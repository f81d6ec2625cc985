"""``twin viewer``: a live run in Rerun, the same scene as ``twin replay``.

A read-only bus client (it publishes nothing and is in no clock set, so it cannot slow the
lockstep clock): Zenoh callbacks only put the payload into a bounded queue; when the queue is
full the message is dropped and counted. The main thread takes the queue every
:data:`BATCH_S` of wall time, decodes it and sends what is complete as columns with
:mod:`twin.viewers.scene` (entities, styles, blueprint and timelines of ``twin
replay``). Sim time (``header.sim_time_s``) is its timeline.

Complete means every per-tick key has reached the tick: some entities join keys of one tick
(the wind arrow sits on the UAV) or of the tick before (the reference tether on A and B), and
a batch whose end cut between two keys' samples of one tick lost those rows. A tick is held
back until every per-tick key heard lately has shown it (:data:`HOLD_S`), and everything held
is sent at the end, so nothing is dropped but what the queue drops (counted) and what does
not decode (counted).

Where it shows: ``spawn`` a native viewer (needs a display), ``web`` Rerun's web viewer served
on 127.0.0.1 only (never opens a browser here), or a URL of a running viewer
(``rerun+http://HOST:PORT/proxy``); ``--save FILE.rrd`` also writes what it sent. It ends
after the clock's ``stop`` (a ``web`` server keeps serving until Ctrl-C or SIGTERM) and says
how many messages it showed and dropped.
"""

from __future__ import annotations

import math
import queue
import socket
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from twin.bus.config import BusConfig
from twin.bus.endpoints import free_port
from twin.bus.lifecycle import StopFlag
from twin.bus.session import Bus
from twin.contract import msgs
from twin.contract.run_tables import PROVIDES_KEYS
from twin.contract.topology import OPTIONAL, PROVIDES, VIEWS
from twin.viewers import rerun_process
from twin.viewers import scene as rerun_scene
from twin.viewers.layout import blueprint

BATCH_S = 0.2
"""Wall time between two batches sent to Rerun (s)."""
QUEUE_MESSAGES = 50_000
"""Messages the queue holds (about 10 s of a 50 Hz lockstep run at 10x): beyond, dropped."""
QUIET_S = 0.5
"""After the clock's stop, end once nothing arrived for this long (s of wall time)..."""
LINGER_S = 5.0
"""...once every per-tick key seen has shown the stop's tick; else (a provider that died, or
one that never steps that tick) once nothing arrived for this long: a provider descheduled
on a busy machine for more than QUIET_S no longer loses its last message (seen on CI)."""
PER_TICK = tuple(k for k in rerun_scene.WANTED if k in PROVIDES_KEYS and k not in OPTIONAL)
"""The keys shown that their providers publish once a tick (topology.PROVIDES), so at the
stop's tick too; not power/state, which the UAV publishes only with its power model on (a
view would wait for it in every run without)."""
HOLD_S = 5.0
"""A per-tick key holds newer ticks back while it was heard within this long (wall s; a
provider counts as heard when its token appears, so a key not yet seen holds too). In lockstep
no key runs ahead of a slow one by more than a tick; this bounds the wait for a lost one."""
NAME = "viewer"
"""Its identity with ``--secure`` (a read-only one in the ACL, twin.commands.secure.READ_ONLY)."""
TOKEN = VIEWS[NAME]
"""The viewer's liveliness token: declared once it is subscribed."""
SERVER_UP_S = 20.0
"""Wall time to wait for a started Rerun server's port (s)."""


@dataclass
class ViewerOptions:
    """What ``twin viewer`` was asked for."""

    twin_id: str = "default"
    connect: list[str] = field(default_factory=list)
    #: the twin's TLS directory (twin secure init): mutual TLS as :data:`NAME`
    tls_dir: str | None = None
    #: None (only --save), "spawn", "web" or the URL of a running viewer.
    show: str | None = None
    save: str | None = None
    web_port: int = 0
    grpc_port: int = 0
    queue_messages: int = QUEUE_MESSAGES
    #: keep a web server serving after the run's stop, until a signal
    serve_after_stop: bool = True


@dataclass
class ViewerResult:
    """What the viewer did: messages taken from the bus, dropped (queue full), not shown
    because they do not decode (or have no usable sim time), rows sent."""

    received: int = 0
    dropped: int = 0
    undecodable: int = 0
    rows: int = 0
    batches: int = 0
    stopped_by_clock: bool = False


def _wait_port(port: int, proc: subprocess.Popen, timeout_s: float) -> None:
    """Until 127.0.0.1:``port`` accepts; raises OSError if ``proc`` exits or time is up."""
    deadline = time.monotonic() + timeout_s
    while True:
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        if proc.poll() is not None:
            raise OSError(f"the Rerun viewer exited with code {proc.returncode}")
        if time.monotonic() > deadline:
            raise OSError(f"the Rerun viewer did not listen on port {port} in {timeout_s} s")
        time.sleep(0.1)


class LiveViewer:
    """The bus -> bounded queue -> Rerun pipeline; owns the Rerun server it starts."""

    def __init__(self, opts: ViewerOptions) -> None:
        self.opts = opts
        self.result = ViewerResult()
        self._queue: queue.Queue[tuple[str, bytes]] = queue.Queue(maxsize=opts.queue_messages)
        self.server: subprocess.Popen | None = None
        self.url: str | None = None
        self._rec: Any = None
        self._previous: rerun_scene.Columns | None = None
        self._stop_seen = False
        self._stop_tick = 0
        self._newest_tick: dict[str, int] = {}  # per-tick key -> newest tick received
        self._heard: dict[str, float] = {}  # per-tick key -> when it (or its provider) was last
        self._held: dict[str, list[Any]] = {k: [] for k in rerun_scene.WANTED}
        self._last_arrival = time.monotonic()

    # -- bus side (Zenoh threads: never block) --------------------------------------------

    def on_sample(self, suffix: str, payload: bytes) -> None:
        """Queue a sample, or drop and count it when the queue is full."""
        try:
            self._queue.put_nowait((suffix, payload))
        except queue.Full:
            self.result.dropped += 1

    def on_token(self, name: str, alive: bool) -> None:
        """A provider came up: its per-tick keys hold newer ticks back from now on."""
        provider = name.removeprefix("alive/")
        if alive and provider in PROVIDES:
            now = time.monotonic()
            for key in PROVIDES[provider]:
                if key in PER_TICK:
                    self._heard[key] = now

    # -- Rerun side ------------------------------------------------------------------------

    def start_sink(self) -> str | None:
        """Start the Rerun server (web, spawn) before anything arrives; the URL to send to."""
        show = self.opts.show
        if show is None:
            return None
        if show not in ("web", "spawn"):
            return show
        grpc = self.opts.grpc_port or free_port()
        if show == "web":
            web = self.opts.web_port or free_port()
            self.server = rerun_process.start_web_server(web, grpc)
            _wait_port(web, self.server, SERVER_UP_S)
            print(
                f"serving the live web viewer (loopback only): {rerun_process.web_url(web, grpc)}"
            )
        else:
            if not rerun_process.has_display():
                raise OSError("--show spawn needs a display (DISPLAY or WAYLAND_DISPLAY)")
            cmd = [rerun_process.rerun_binary(), "--port", str(grpc)]
            self.server = subprocess.Popen(
                cmd,
                start_new_session=True,
                stdin=subprocess.DEVNULL,
                env=rerun_process.analytics_off_env(),
            )
            print(f"opened the Rerun viewer (gRPC port {grpc})")
        _wait_port(grpc, self.server, SERVER_UP_S)
        return f"rerun+http://127.0.0.1:{grpc}/proxy"

    def _open_stream(self, first: rerun_scene.Columns) -> Any:
        """The recording stream, its sinks and blueprint (framed on the first batch)."""
        import rerun as rr

        rid = f"live-{self.opts.twin_id}-{time.strftime('%Y%m%d-%H%M%S', time.gmtime())}"
        rec = rr.RecordingStream(rerun_scene.APP_ID, recording_id=rid, send_properties=False)
        sinks: list[Any] = []
        if self.opts.save:
            Path(self.opts.save).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(self.opts.save)))
        if self.url:
            sinks.append(rr.GrpcSink(self.url))
        rec.set_sinks(*sinks, default_blueprint=blueprint(first, live=True))
        rec.send_recording_name(f"live: twin {self.opts.twin_id}")
        rerun_scene.log_styles(rec)
        return rec

    def _take(self) -> dict[str, list[bytes]]:
        raw: dict[str, list[bytes]] = {}
        while True:
            try:
                suffix, payload = self._queue.get_nowait()
            except queue.Empty:
                return raw
            raw.setdefault(suffix, []).append(payload)
            self.result.received += 1

    def _see_stop(self, clocks: list[bytes]) -> None:
        for c in rerun_scene.decoded(msgs.Clock, clocks):
            if c.stop:
                self._stop_seen, self._stop_tick = True, c.tick

    def _hold(self, raw: dict[str, list[bytes]]) -> None:
        """Decode a batch into the held messages; note each per-tick key's newest tick."""
        now = time.monotonic()
        for key, cls in rerun_scene.WANTED.items():
            payloads = raw.get(key, ())
            got = rerun_scene.decoded(cls, payloads)
            self.result.undecodable += len(payloads) - len(got)
            self._held[key] += got
            if got and key in PER_TICK:
                newest = max(m.header.tick for m in got)
                self._newest_tick[key] = max(newest, self._newest_tick.get(key, newest))
                self._heard[key] = now

    def _complete_tick(self) -> float:
        """The newest tick every per-tick key heard within :data:`HOLD_S` has reached."""
        now = time.monotonic()
        # A copy first (one C call): Zenoh's thread may add a key meanwhile.
        heard = [k for k, t in list(self._heard.items()) if now - t <= HOLD_S]
        return min((self._newest_tick.get(k, -1) for k in heard), default=math.inf)

    def _release(self, upto: float) -> dict[str, list[Any]]:
        """The held messages up to tick ``upto`` (the per-tick keys'; all others), in order."""
        out: dict[str, list[Any]] = {}
        for key, held in self._held.items():
            limit = upto if key in PER_TICK else math.inf  # events join nothing
            ready = [m for m in held if m.header.tick <= limit]
            if ready:
                self._held[key] = [m for m in held if m.header.tick > limit]
                out[key] = sorted(ready, key=lambda m: (m.header.sim_time_s, m.header.tick))
        return out

    def step(self, flush: bool = False) -> bool:
        """Take the queue and send what is complete (``flush``: all held) as one batch;
        True if anything came."""
        raw = self._take()
        if raw:
            self._last_arrival = time.monotonic()
            self._see_stop(raw.pop("clock", []))
            self._hold(raw)
        by_key = self._release(math.inf if flush else self._complete_tick())
        if by_key:
            self._send(rerun_scene.columns_of(by_key))
        return bool(raw)

    def _send(self, cols: rerun_scene.Columns) -> None:
        """One batch to Rerun; the stream is opened (and framed) on the first."""
        if self._rec is None:
            self._rec = self._open_stream(cols)
        sent = rerun_scene.send(cols, self._rec, before=self._previous)
        self.result.rows += sum(sent.values())
        self.result.batches += 1
        if cols.usv or cols.uav:  # where the next batch's first references find A and B
            self._previous = cols

    def finished(self) -> bool:
        """The clock said stop and nothing arrived since for :data:`QUIET_S` (for
        :data:`LINGER_S` while a per-tick key seen has not shown the stop's tick)."""
        if not self._stop_seen:
            return False
        behind = any(t < self._stop_tick for t in self._newest_tick.values())
        return time.monotonic() - self._last_arrival > (LINGER_S if behind else QUIET_S)

    def close(self) -> None:
        """Flush the stream and stop the server this viewer started."""
        if self._rec is not None:
            self._rec.flush()
            self._rec.disconnect()
        if self.server is not None:
            rerun_process.stop_server(self.server)

    def run(self, stop: StopFlag) -> ViewerResult:
        """Subscribe and show until the run stops (or a signal); returns what it did."""
        rerun_process.analytics_off()
        self.url = self.start_sink()
        secure = self.opts.tls_dir
        cfg = BusConfig(
            twin_id=self.opts.twin_id,
            connect=self.opts.connect,
            tls_dir=secure,
            identity=NAME if secure else None,
        )
        try:
            with Bus(cfg) as bus:
                for key in (*rerun_scene.WANTED, "clock"):
                    bus.subscribe(key, self.on_sample)
                bus.watch_liveliness("alive/*", self.on_token)
                # After the subscriptions: whoever sees it (twin launch --viewer waits for
                # it, briefly) knows they are in place. No supervisor watches this name.
                bus.declare_token(TOKEN)
                while not stop and not self.finished():
                    if not self.step():
                        stop.wait(BATCH_S)
                self.step(flush=True)
            self.result.stopped_by_clock = self._stop_seen
            if self.server is not None and self.opts.show == "web" and self.opts.serve_after_stop:
                print("the run has ended; still serving until Ctrl-C", flush=True)
                while not stop and self.server.poll() is None:
                    stop.wait(0.5)
        finally:
            self.close()
        return self.result
