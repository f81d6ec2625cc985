"""The supervisor behind ``twin launch``: router, services, clock, summary.

It hosts an embedded Zenoh router on a free loopback port (or joins ``--connect``), starts
every service as a fresh process (never forked from a process with a session), waits for
their liveliness tokens, drives the clock, and on the end or Ctrl-C stops every child:
clock ``stop`` first, SIGTERM after a grace period, SIGKILL last. Children also get
PR_SET_PDEATHSIG, so a SIGKILLed launcher leaves no orphans.
"""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from twin import msgs, scenario
from twin import record as recording
from twin.bus import Bus, BusConfig, StopFlag, free_port, start_router
from twin.service import Resume
from twin.summary import Fault, RunRecord, report
from twin.validate import InvalidMessage, decode

GRACE_S = 5.0
"""Wall time children get to exit after the clock stops, before SIGTERM (then SIGKILL)."""


def stop_processes(procs: dict[str, subprocess.Popen], grace_s: float) -> dict[str, int | None]:
    """Wait up to ``grace_s`` for the processes to exit, then SIGTERM, then SIGKILL."""
    deadline = time.monotonic() + grace_s
    for proc in procs.values():
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.terminate()
    for proc in procs.values():
        try:
            proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return {name: proc.returncode for name, proc in procs.items()}


@dataclass
class LaunchOptions:
    """What ``twin launch`` was asked for, beyond the scenario."""

    twin_id: str = "default"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    without: list[str] = field(default_factory=list)
    summary_json: str | None = None
    start_timeout_s: float = 60.0
    progress: bool = True
    #: ``--record PATH``: a .mcap file or a directory for a new one; None (--no-record): off.
    record: str | None = "recordings"
    #: ``--overwrite``: an explicit ``--record FILE.mcap`` that exists may be replaced.
    overwrite: bool = False
    rotate_s: float | None = None
    #: ``--secure DIR``: mutual TLS and the ACL made by ``twin secure init DIR``.
    secure: str | None = None
    #: ``--lease-ms``: Zenoh link lease of the router, the supervisor and the children.
    lease_ms: int = BusConfig.lease_ms


@dataclass
class _Restart:
    """A lost service on its way back: due (monotonic s) to start, then its new process."""

    fault: Fault
    due: float
    resume: Resume | None = None
    deadline: float = 0.0


@dataclass
class LaunchResult:
    """How a launch ended: the summary, and whether it ran to the end."""

    summary: dict[str, object]
    completed: bool
    exit_codes: dict[str, int | None]


class Supervisor:
    """One run: owns the bus, the children and the clock."""

    def __init__(self, sc: scenario.Scenario, opts: LaunchOptions, console: Console) -> None:
        self.sc = sc
        self.opts = opts
        self.console = console
        self.children: dict[str, subprocess.Popen] = {}
        self.endpoint = ""
        self.record = RunRecord(dt_s=sc.run.dt_s)
        self._clocked: set[str] = set()
        self._stopping = False
        self._started = 0.0
        self._granted = 0
        self._event_seq = 0
        self.clock_wall_s = 0.0
        self.bus: Bus | None = None
        self.lockstep = sc.run.mode == "lockstep"
        self._acks: queue.SimpleQueue[bytes] = queue.SimpleQueue()
        self._observed: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._lost: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._clock_seq = 0
        self.checkpoints: dict[str, msgs.Checkpoint] = {}
        self._restarts: dict[str, int] = {}
        self._restarting: list[_Restart] = []
        self._drills = sc.faults.drills
        self._to_continue: list[tuple[float, subprocess.Popen]] = []  # (when, stopped drill)
        self._arrived: set[str] = set()  # services whose token appeared (the Zenoh thread adds)
        self._stop_reason: str | None = None
        self._resume_dir = ""
        self.recording_path = (
            recording.resolve_output(opts.record, sc.name, opts.twin_id) if opts.record else None
        )
        self._recording_live = self.recording_path is not None

    # -- processes -----------------------------------------------------------------------

    def simulated(self) -> list[str]:
        """Services this launcher starts itself."""
        skip = set(self.opts.without) | set(self.sc.services.external)
        return [s for s in scenario.SERVICES if s not in skip]

    def clocked(self) -> list[str]:
        """Services that step on the clock and acknowledge each tick."""
        return [s for s in scenario.SERVICES if s not in self.opts.without]

    def _command(self, name: str) -> list[str]:
        run = self.sc.run
        cmd = [sys.executable, "-m", f"services.{name}", "--twin-id", self.opts.twin_id]
        cmd += ["--connect", self.endpoint, "--scenario", self.sc.path]
        cmd += ["--seed", str(run.seed), "--clock", run.mode, "--rate", repr(run.rate_hz)]
        cmd += ["--parent-pid", str(os.getpid()), "--lease-ms", str(self.opts.lease_ms)]
        if self.opts.secure:
            cmd += ["--secure", os.path.abspath(self.opts.secure)]
        for absent in self.opts.without:
            cmd += ["--without", absent]
        return cmd

    def _start(self, name: str, *extra: str) -> None:
        """Start (or restart) one child as a fresh Python process."""
        self.children[name] = subprocess.Popen(
            [*self._command(name), *extra],
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            stdin=subprocess.DEVNULL,
        )

    def start_children(self) -> None:
        """Start each simulated service as a fresh Python process."""
        if self.recording_path is not None:  # first: up before anything is published
            extra = ["--record", str(self.recording_path)]
            if self.opts.rotate_s:
                extra += ["--rotate-s", repr(self.opts.rotate_s)]
            self._start("recorder", *extra)
        for name in self.simulated():
            self._start(name)

    def stop_children(self) -> dict[str, int | None]:
        """Wait GRACE_S for the children to exit, then SIGTERM, then SIGKILL."""
        return stop_processes(self.children, GRACE_S)

    # -- bus -----------------------------------------------------------------------------

    def _subscribe(self, bus: Bus) -> None:
        # Only low-rate keys: the summary comes from the services' health reports, so the
        # supervisor stays off the per-tick data path.
        bus.subscribe("ack/*", lambda _s, payload: self._acks.put(payload))
        for pattern in ("events", "health/*", "state/*"):
            bus.subscribe(pattern, lambda s, payload: self._observed.put((s, payload)))
        bus.watch_liveliness(
            "alive/*",
            lambda s, alive: (self._arrived.add if alive else self._lost.put)(s.split("/")[-1]),
        )

    def _observe(self) -> None:
        """Keep the last health of each service; show warnings and errors as they come."""
        while True:
            try:
                suffix, payload = self._observed.get_nowait()
            except queue.Empty:
                break
            try:
                msg = decode(msgs.message_type_for(suffix), payload)
            except InvalidMessage:
                continue  # the services count what they reject; the summary skips it
            if isinstance(msg, msgs.Health):
                self.record.health[msg.service] = msg
            elif isinstance(msg, msgs.Checkpoint):
                self.checkpoints[msg.service] = msg
            elif isinstance(msg, msgs.Event):
                n = self.record.add_event(msg.kind)
                mine = msg.header.source == "supervisor"  # printed when it was published
                if msg.severity >= msgs.SEVERITY_WARNING and n & (n - 1) == 0 and not mine:
                    self.console.print(  # the 1st, 2nd, 4th, ... of each kind
                        f"[yellow]t={msg.header.sim_time_s:8.2f} s {msg.service}: "
                        f"{msg.kind}: {msg.text} (#{n})"
                    )
        self._supervise()

    @property
    def _granted_s(self) -> float:
        """Sim time of the newest granted tick (s)."""
        return self._granted * self.sc.run.dt_s

    def _supervise(self) -> None:
        """What the clock loop does while it waits: losses, and stopped drills to resume."""
        self._handle_lost()
        now = time.monotonic()
        for due, proc in [c for c in self._to_continue if c[0] <= now]:
            self._to_continue.remove((due, proc))
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)

    def _drill(self, bus: Bus) -> None:
        """Inject the scenario's faults (``[faults]``, ``--inject``) due by the granted time."""
        t_s = self._granted_s
        while self._drills and self._drills[0].at_s <= t_s + 1e-9:
            d = self._drills.pop(0)
            proc = self.children.get(d.target)
            if d.kind == "flood":
                pub = bus.publisher(d.target)
                for i in range(int(d.arg)):
                    pub.put(b"\x08" + bytes([i % 256]) * (i % 7))  # no header: malformed
                what = f"{int(d.arg)} malformed messages on {d.target}"
            elif proc is None or proc.poll() is not None:
                what = f"{d.kind} {d.target}: not running here, skipped"
            else:
                sig = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "hang": signal.SIGUSR1}
                proc.send_signal(sig[d.kind])
                what = f"{d.kind} {d.target}" + (f" for {d.arg:g} s" if d.kind == "stop" else "")
                if d.kind == "stop":
                    self._to_continue.append((time.monotonic() + d.arg, proc))
            self.record.injected.append({"at_s": d.at_s, "kind": d.kind, "target": d.target})
            self.console.print(f"[magenta]drill at t={t_s:.2f} s: {what}")
            self._put_event("fault-injected", d.target, f"drill: {what}", msgs.SEVERITY_WARNING)

    def _handle_lost(self) -> None:
        """A service whose token vanished leaves the clock set at once, and says so.

        Its process is killed (a stopped one must not come back stale), then the scenario's
        ``supervision.on_loss`` decides: queue a restart, go on without it, or end the run.
        """
        while True:
            try:
                name = self._lost.get_nowait()
            except queue.Empty:
                return
            recorder = name == "recorder" and self._recording_live
            if self._stopping or self.bus is None or not (name in self._clocked or recorder):
                continue
            self._clocked.discard(name)
            self._recording_live &= not recorder
            proc = self.children.get(name)
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
            sup = self.sc.supervision
            fault = Fault(
                service=name,
                tick=self._granted,
                sim_time_s=self._granted_s,
                wall_s=time.monotonic() - self._started,
                action="continued",
                restarts=self._restarts.get(name, 0),
            )
            if recorder:  # a new recorder would start a new file: keep this one whole instead
                fault.action = "continued unrecorded (twin recover completes the file)"
            elif proc is None:
                fault.action = "continued (external: not restarted)"
            elif sup.on_loss == "stop":
                fault.action = "stopped the run"
                self._stop_reason = f"{name} lost"
            elif sup.on_loss == "restart" and fault.restarts < sup.max_restarts:
                fault.action = "restarting"
                fault.restarts = self._restarts[name] = fault.restarts + 1
                backoff = sup.restart_backoff_s * 2 ** (fault.restarts - 1)
                self._restarting.append(_Restart(fault, due=time.monotonic() + backoff))
            elif sup.on_loss == "restart":
                fault.action = f"continued ({sup.max_restarts} restarts used up)"
            self.record.faults.append(fault)
            text = f"{name} went away (liveliness lost); {fault.action}"
            self.console.print(f"[red]{text}")
            self._put_event("service-lost", name, text, msgs.SEVERITY_ERROR)

    def _put_event(self, kind: str, service: str, text: str, severity: int) -> None:
        """Publish a supervisor event (counted when it comes back, like everyone's)."""
        ev = msgs.Event(severity=severity, kind=kind, service=service, text=text)
        h = ev.header
        h.seq, h.source = self._event_seq, "supervisor"
        h.tick, h.sim_time_s = self._granted, self._granted_s
        self._event_seq += 1
        self.bus.put("events", ev)

    def _restart_lost(self, acked: dict[str, int], stop: StopFlag) -> None:
        """Lockstep: hold the clock until the queued restarts are done.

        The others first do every granted tick (without the lost one, after their loss
        grace); each new process then makes its initial step at the next tick from the lost
        one's newest checkpoint and is granted from there on.
        """
        self._collect_acks(acked, self._granted, stop)
        while self._restarting and not stop:
            self._advance_restarts(acked)
            self._supervise()  # one lost meanwhile joins the queue
            stop.wait(0.01)

    def _advance_restarts(self, acked: dict[str, int]) -> None:
        """Move each queued restart on without blocking: start it once its back-off is over,
        take it into the clock set once its token is up, give up if it exits or times out.
        (Real time calls this every tick, so the clock never waits for a restart.)"""
        now = time.monotonic()
        for r in list(self._restarting):
            fault, name = r.fault, r.fault.service
            if r.resume is None:
                if now >= r.due:
                    self._spawn(r)
                continue
            if name in self._arrived:
                self._restarting.remove(r)
                self._clocked.add(name)
                acked[name] = self._granted
                fault.action = "restarted"
                fault.recovered_after_s = now - self._started - fault.wall_s
                text = (
                    f"{name} restarted (#{fault.restarts}) at tick {r.resume.tick} from its "
                    f"checkpoint of tick {r.resume.checkpoint_tick}, "
                    f"{fault.recovered_after_s:.2f} s after the loss"
                )
                self.console.print(f"[green]{text}")
                self._put_event("service-restarted", name, text, msgs.SEVERITY_WARNING)
            elif self.children[name].poll() is not None or now > r.deadline:
                self._restarting.remove(r)
                fault.action = "restart failed"
                self.children[name].kill()
                self.console.print(f"[red]{name} did not come back: the run goes on without it")

    def _spawn(self, r: _Restart) -> None:
        """Start the new process of a lost service, resuming after the granted ticks."""
        name = r.fault.service
        self._observe()  # the last health of the lost process, before it is retired
        cp = self.checkpoints.get(name)
        r.resume = Resume(
            tick=self._granted + 1,
            incarnation=r.fault.restarts,
            checkpoint_tick=cp.header.tick if cp is not None else -1,
            values=dict(cp.values) if cp is not None else {},
        )
        path = Path(self._resume_dir) / f"{name}-{r.fault.restarts}.json"
        r.resume.save(path)
        self.record.retire(name)
        self._arrived.discard(name)
        self._start(name, "--resume", str(path))
        r.deadline = time.monotonic() + self.opts.start_timeout_s
        r.fault.resumed_tick, r.fault.checkpoint_tick = r.resume.tick, r.resume.checkpoint_tick

    def _put_clock(self, bus: Bus, tick: int, stop: bool) -> None:
        run = self.sc.run
        t = tick * run.dt_s
        mode = msgs.CLOCK_MODE_LOCKSTEP if run.mode == "lockstep" else msgs.CLOCK_MODE_REALTIME
        clock = msgs.Clock(tick=tick, sim_time_s=t, dt_s=run.dt_s, mode=mode, stop=stop)
        h = clock.header
        h.seq, h.tick, h.sim_time_s, h.source = self._clock_seq, tick, t, "supervisor"
        self._clock_seq += 1
        bus.put("clock", clock)

    def _collect_acks(self, acked: dict[str, int], until_tick: int, stop: StopFlag) -> None:
        """Take acks until every clocked service has acknowledged ``until_tick``.

        A service silent past twice the input timeout raises an ``ack-timeout`` event; one
        that died leaves the clock set so the run goes on without it, one that is alive
        but slow is waited for again.
        """
        timeout_s = 2.0 * self.sc.run.input_timeout_s + 1.0
        deadline = time.monotonic() + timeout_s
        while not stop and any(acked[s] < until_tick for s in self._clocked):
            self._supervise()
            try:
                payload = self._acks.get(timeout=0.05)
            except queue.Empty:
                if time.monotonic() < deadline:
                    continue
                late = sorted(s for s in self._clocked if acked[s] < until_tick)
                self.record.add_event("ack-timeout")
                self.console.print(f"[red]tick {until_tick}: no ack from {', '.join(late)}")
                self._clocked -= {s for s in late if not self._alive(s)}
                deadline = time.monotonic() + timeout_s
                continue
            try:
                ack = decode(msgs.Ack, payload)
            except InvalidMessage:
                continue
            if ack.service in acked:
                acked[ack.service] = max(acked[ack.service], ack.tick)

    def run_clock(self, bus: Bus, stop: StopFlag) -> bool:
        """Drive ticks 0..N; returns True when the run reached its end.

        Lockstep grants ticks ``grant`` at a time and keeps at most ``window`` granted ticks
        ahead of the slowest acknowledgement. Each service steps tick k only on inputs
        stamped k - 1, so the payloads are the same for any grant and window; granting in
        batches saves two messages per service per tick and lets the processes overlap.
        Real time grants one tick per dt of wall time (divided by the speed).
        """
        run = self.sc.run
        n = run.ticks
        lockstep = run.mode == "lockstep"
        self._clocked = set(self.clocked())
        acked = {s: -1 for s in self._clocked}
        step = max(1, min(run.grant, run.window)) if lockstep else 1
        progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            TextColumn("{task.fields[sim]:>9.1f} s sim"),
            TextColumn("x{task.fields[rtf]:.1f} real time"),
            TimeElapsedColumn(),
            console=self.console,
            disable=not self.opts.progress,
            transient=False,
        )
        started = time.monotonic()
        last_update = 0.0
        granted = -1
        with progress:
            task = progress.add_task(self.sc.name, total=n, sim=0.0, rtf=0.0)
            while granted < n:
                tick = min(granted + step, n)
                if lockstep:
                    self._collect_acks(acked, tick - run.window, stop)
                else:
                    wall = started + tick * run.dt_s / run.speed
                    while not stop and time.monotonic() < wall:
                        time.sleep(min(0.002, max(wall - time.monotonic(), 0.0)))
                    self._supervise()
                if self._restarting and lockstep:
                    self._restart_lost(acked, stop)
                elif self._restarting:
                    self._advance_restarts(acked)
                last = tick == n or bool(stop) or self._stop_reason is not None
                self._put_clock(bus, tick, last)
                granted = self._granted = tick
                if self._drills and not last:
                    self._drill(bus)
                self._stopping |= last
                now = time.monotonic()
                if now - last_update > 0.2 or last:
                    self._observe()
                    done = min(acked.values(), default=tick) if lockstep else tick
                    sim = max(done, 0) * run.dt_s
                    progress.update(
                        task, completed=done, sim=sim, rtf=sim / max(now - started, 1e-9)
                    )
                    last_update = now
                if last:
                    if lockstep:
                        self._collect_acks(acked, tick, stop)
                    self.clock_wall_s = time.monotonic() - started
                    self.record.ticks = tick
                    progress.update(task, completed=tick, sim=tick * run.dt_s)
                    return tick == n
        return False

    def _wait_started(self, bus: Bus, wanted: list[str], stop: StopFlag) -> bool:
        """Wait for every service; give up early when a child exits or on Ctrl-C.

        A simulated service is up when its liveliness token is. An external one (a device,
        another machine) likewise; in real time its first message on one of its keys will do.
        """
        external = [s for s in self.clocked() if s in self.sc.services.external]
        heard: set[str] = set()
        if not self.lockstep:
            for name in external:
                for key in scenario.PROVIDES[name]:
                    bus.subscribe(key, lambda _s, _p, name=name: heard.add(name))
        for name in external:
            keys = ", ".join(scenario.PROVIDES[name])
            how = (
                "and acknowledge granted ticks on ack/" + name
                if self.lockstep
                else (f"or publish one of {keys}")
            )
            self.console.print(
                f"waiting for external [bold]{name}[/]: declare liveliness alive/{name} {how}"
            )
        deadline = time.monotonic() + self.opts.start_timeout_s
        while not stop and time.monotonic() < deadline:
            pending = [w for w in wanted if w.split("/")[-1] not in heard]
            if bus.wait_alive(pending, timeout_s=0.5):
                return True
            dead = [n for n, p in self.children.items() if p.poll() is not None]
            if dead:
                self.console.print(f"[red]{', '.join(dead)} exited during start-up (see above)")
                return False
        alive = set(bus.alive("alive/*"))
        missing = sorted(w for w in wanted if w not in alive and w.split("/")[-1] not in heard)
        self.console.print(f"[red]not up after {self.opts.start_timeout_s} s: {', '.join(missing)}")
        for name in (m.split("/")[-1] for m in missing):
            if name in external:
                self.console.print(
                    f"[red]  external {name} publishes {', '.join(scenario.PROVIDES[name])}; "
                    f"check it with: twin check {name} --connect {self.endpoint}"
                )
        return False

    def _alive(self, name: str) -> bool:
        proc = self.children.get(name)
        return proc is None or proc.poll() is None

    def run(self) -> LaunchResult:
        """The whole launch, from router to summary."""
        stop = StopFlag()
        self._started = time.monotonic()
        if self.opts.connect:
            secure = self.opts.secure
            bus = Bus(
                BusConfig(
                    twin_id=self.opts.twin_id,
                    connect=self.opts.connect,
                    lease_ms=self.opts.lease_ms,
                    tls_dir=secure,
                    identity="supervisor" if secure else None,
                )
            )
            self.endpoint = self.opts.connect[0]
        else:
            listen = self.opts.listen or [f"tcp/127.0.0.1:{free_port()}"]
            bus = start_router(
                listen,
                twin_id=self.opts.twin_id,
                lease_ms=self.opts.lease_ms,
                tls_dir=self.opts.secure,
            )
            self.endpoint = listen[0]
        completed = False
        self.bus = bus
        with bus, tempfile.TemporaryDirectory(prefix="tethertwin-resume-") as resume_dir:
            self._resume_dir = resume_dir
            self._subscribe(bus)
            try:
                self.start_children()
                wanted = [f"alive/{s}" for s in self.clocked()]
                if self.recording_path is not None:  # nothing is missed: it is up at tick 0
                    wanted.append("alive/recorder")
                self.console.print(
                    f"twin [bold]{self.opts.twin_id}[/] on {self.endpoint}: waiting for "
                    f"{', '.join(self.clocked())}"
                )
                if self._wait_started(bus, wanted, stop):
                    completed = self.run_clock(bus, stop)
            finally:
                self._stopping = True
                if not completed:
                    self._put_clock(bus, self.sc.run.ticks, True)
                codes = self.stop_children()
                time.sleep(0.2)  # the children's last health reports
                self._observe()
        summary = report(self.record)
        summary.update(
            scenario=self.sc.name,
            seed=self.sc.run.seed,
            mode=self.sc.run.mode,
            completed=completed,
            exit_codes=codes,
            supervisor_cpu_time_s=time.process_time(),
            wall_time_s=time.monotonic() - self._started,
            clock_wall_s=self.clock_wall_s,
            real_time_factor=self.record.ticks * self.sc.run.dt_s / self.clock_wall_s
            if self.clock_wall_s
            else None,
            stopped_by=self._stop_reason,
        )
        if self.recording_path is not None:
            summary["recording"] = recording.check(self.recording_path, summary["services"])
        return LaunchResult(summary=summary, completed=completed, exit_codes=codes)


def print_summary(summary: dict[str, object], console: Console) -> None:
    """The run summary as two tables: physics, then messages per service."""
    t = Table(title=f"run summary: {summary['scenario']} (seed {summary['seed']})")
    t.add_column("quantity")
    t.add_column("value", justify="right")
    rows = [
        ("simulated time", f"{summary['sim_time_s']:.1f} s"),
        ("time fouled", f"{summary['time_fouled_s']:.2f} s"),
        ("time taut", f"{summary['time_taut_s']:.2f} s"),
        ("time slack (dipping)", f"{summary['time_slack_s']:.2f} s"),
        (
            "UAV-end tension max / mean",
            f"{summary['tension_b_max_n']:.1f} / {summary['tension_b_mean_n']:.1f} N",
        ),
        (
            "length tracking error max / rms",
            f"{summary['length_error_max_m']:.3f} / {summary['length_error_rms_m']:.3f} m",
        ),
        ("max heave", f"{summary['heave_max_m']:.2f} m"),
        (
            "heave tolerance (mean) / used",
            f"{summary['heave_tolerance_mean_m']:.2f} m / "
            f"{summary['heave_tolerance_used'] or 0:.2f}",
        ),
        (
            "UAV energy / peak power",
            f"{summary['uav_energy_wh']:.1f} Wh / {summary['uav_power_max_w']:.0f} W",
        ),
        ("winch energy", f"{summary['winch_energy_wh']:.2f} Wh"),
        ("events", ", ".join(f"{k} x{v}" for k, v in summary["events"].items()) or "none"),
    ]
    for row in rows:
        t.add_row(*row)
    console.print(t)
    m = Table(title="messages per service")
    for col in (
        "service",
        "published",
        "received",
        "dropped",
        "rejected",
        "stale",
        "loop ms mean/max",
    ):
        m.add_column(col, justify="right")
    for name, h in summary["services"].items():
        m.add_row(
            name,
            str(h["published"]),
            str(h["received"]),
            str(h["dropped"]),
            str(h["rejected"]),
            str(h["stale"]),
            f"{h['loop_time_mean_ms']:.2f} / {h['loop_time_max_ms']:.1f}",
        )
    console.print(m)
    if summary.get("faults"):
        f = Table(title="faults and recoveries")
        for col in ("service", "lost at", "action", "resumed at tick", "from checkpoint", "after"):
            f.add_column(col, justify="right")
        for fault in summary["faults"]:
            after = fault["recovered_after_s"]
            f.add_row(
                fault["service"],
                f"{fault['sim_time_s']:.2f} s (tick {fault['tick']})",
                fault["action"],
                str(fault["resumed_tick"] if fault["resumed_tick"] is not None else "-"),
                str(fault["checkpoint_tick"] if fault["checkpoint_tick"] is not None else "-"),
                f"{after:.2f} s" if after is not None else "-",
            )
        console.print(f)
    if summary.get("stopped_by"):
        console.print(f"[red]run stopped early: {summary['stopped_by']}")
    if summary.get("recording"):
        console.print(recording.describe_check(summary["recording"]))


def launch(
    sc: scenario.Scenario, opts: LaunchOptions, console: Console | None = None
) -> LaunchResult:
    """Run the twin; prints progress and the summary, writes ``opts.summary_json``."""
    console = console or Console(stderr=False)
    result = Supervisor(sc, opts, console).run()
    print_summary(result.summary, console)
    if opts.summary_json:
        Path(opts.summary_json).parent.mkdir(parents=True, exist_ok=True)
        Path(opts.summary_json).write_text(json.dumps(result.summary, indent=2))
    return result
