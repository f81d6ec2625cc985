"""The supervisor behind ``twin launch``: router, start-up, liveness, the clock loop, outcome.

It hosts an embedded Zenoh router on a free loopback port (or joins ``--connect``), starts
the children (:mod:`twin.coordinator.children`), waits for their liveliness tokens, drives the
clock, and on the end or Ctrl-C stops every child: clock ``stop`` first, SIGTERM after a
grace period, SIGKILL last. What becomes of a lost service is :mod:`twin.coordinator.restarts`.

Liveness: for a child it started, the process is the authority (:mod:`twin.coordinator.liveness`):
an exit is seen at once, a stop or a hang within seconds, and a vanished token of a process
that runs on is a link problem, waited out rather than killed. A provider from outside has
only its token: lost when it goes, taken back into the clock set when it returns.
"""

from __future__ import annotations

import queue
import signal
import subprocess
import tempfile
import time
from pathlib import Path

import zenoh
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from twin import recording
from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint, remove_endpoint, write_endpoint
from twin.bus.lifecycle import DEFAULT_ENDPOINT, StopFlag
from twin.bus.session import Bus, start_router
from twin.bus.trust import provider_of
from twin.contract import msgs, scenario
from twin.contract.validate import InvalidMessage, decode
from twin.coordinator.children import Children
from twin.coordinator.clock import Grants
from twin.coordinator.console import EventLines, first_line
from twin.coordinator.liveness import HUNG_AFTER_S, HUNG_CPU_S, ProcessWatch, exit_reason
from twin.coordinator.options import LaunchOptions, LaunchResult
from twin.coordinator.restarts import Restart, Restarts
from twin.coordinator.summary import Fault, RunRecord, outcome, report

LINK_GRACE_S = 0.5
"""A child's token gone while its process runs is reported (``link-lost``) after this; an
external provider's, lost after this (a shorter flap is none)."""
RELINK_S = 10.0
"""... and, still gone this long, the child is killed and handled as lost."""
SUPERVISOR_TOKEN = "alive/supervisor"


class Supervisor:
    """One run: owns the bus, the children and the clock."""

    def __init__(self, sc: scenario.Scenario, opts: LaunchOptions, console: Console) -> None:
        self.sc = sc
        self.opts = opts
        self.console = console
        self.children = Children(sc, opts, console)
        self.restarts = Restarts(sc.supervision)
        self._endpoint_path: Path | None = None
        self.run_record = RunRecord(dt_s=sc.run.dt_s)
        self.clock = Grants(sc.run)
        self._stopping = False
        self._started = 0.0
        self._event_seq = 0
        self._sent_events: dict[int, bytes] = {}  # seq -> payload, to tell ours from forgeries
        self.clock_wall_s = 0.0
        self.bus: Bus | None = None
        self.lockstep = sc.run.clock == "lockstep"
        self._acks: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._observed: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        self._tokens: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
        self.checkpoints: dict[str, msgs.Checkpoint] = {}
        self._drills = sc.faults.drills
        self._to_continue: list[tuple[float, subprocess.Popen]] = []  # (when, stopped drill)
        self._names = {*scenario.SERVICES, "recorder"}
        self._tokens_up: set[str] = set()  # whose liveliness token is alive now
        self._watches: dict[str, ProcessWatch] = {}  # children from their first token on
        self._link_gone: dict[str, float] = {}  # child -> when its token went, process running
        self._link_told: set[str] = set()
        self._away: dict[str, Fault] = {}  # external providers lost, until they are back
        self._hung_after_s = max(HUNG_AFTER_S, 2.0 * sc.run.health_period_s)
        # What a service's own watchdog lets a step use is no hang here either.
        self._hung_cpu_s = max(HUNG_CPU_S, sc.supervision.hang_timeout_s)
        self._lines = EventLines(console)
        self._stop_reason: str | None = None
        self._failed_tick: int | None = None  # lockstep: the first step that raised
        self._resume_dir = ""

    # -- processes -----------------------------------------------------------------------

    def _subscribe(self, bus: Bus) -> None:
        # Only low-rate keys: the summary comes from the services' health reports, so the
        # supervisor stays off the per-tick data path.
        bus.subscribe("ack/*", lambda s, payload: self._acks.put((s, payload)))
        for pattern in ("events", "health/*", "state/*"):
            bus.subscribe(pattern, lambda s, payload: self._observed.put((s, payload)))
        bus.watch_liveliness("alive/*", lambda s, up: self._tokens.put((s.split("/")[-1], up)))
        # After the subscriptions, like every token: services take clocks from its session.
        bus.declare_token(SUPERVISOR_TOKEN)

    def _reject(self, why: str, detail: str) -> None:
        """Count a refused supervision message; show the 1st, 2nd, 4th ... of each reason."""
        n = self.run_record.reject(why)
        if n & (n - 1) == 0:
            self._lines.show(f"[yellow]supervisor: rejected {escape(detail)}: {why} (#{n})")

    def _named_by_key(self, suffix: str, claimed: str) -> str | None:
        """The service a Health/Ack/Checkpoint is from: the key's provider (the bus's rule),
        never the payload's."""
        name = (provider_of(suffix) or "").removeprefix("alive/")
        if name not in self._names:
            self._reject("unknown service", suffix)
            return None
        if claimed != name:
            self._reject("names another service than its key", f"{suffix} naming {claimed!r}")
            return None
        return name

    def _take_observed(self) -> None:
        """Keep the last health and checkpoint of each service; show events as they come."""
        while True:
            try:
                suffix, payload = self._observed.get_nowait()
            except queue.Empty:
                return
            try:
                msg = decode(msgs.message_type_for(suffix), payload)
            except InvalidMessage:
                continue  # the services count what they reject; the summary skips it
            if isinstance(msg, msgs.Event):
                self._on_event(msg, payload)
                continue
            name = self._named_by_key(suffix, msg.service)
            if name is None:
                continue
            if isinstance(msg, msgs.Health):
                self.run_record.health[name] = msg
                if name in self._watches:
                    self._watches[name].progress()
            else:
                self.checkpoints[name] = msg

    def _on_event(self, ev: msgs.Event, payload: bytes) -> None:
        """Count an event; print warnings and errors (the 1st, 2nd, 4th ... of each kind)."""
        if ev.header.source == "supervisor":  # ours were counted and printed when published
            if self._sent_events.pop(ev.header.seq, None) != payload:
                self._reject("event posing as the supervisor's", f"event {ev.kind[:40]!r}")
            return
        n = self.run_record.add_event(ev.kind)
        if ev.severity >= msgs.SEVERITY_WARNING and n & (n - 1) == 0:
            self._lines.show(
                f"[yellow]t={ev.header.sim_time_s:8.2f} s {escape(ev.service[:40])}: "
                f"{escape(ev.kind[:40])}: {escape(first_line(ev.text))} (#{n})"
            )
        if ev.kind == "step-failed" and self.lockstep and not self._stop_reason:
            # A step that failed published nothing for its tick, and its readers wait for a
            # live provider (it is slow, not gone): the run cannot go on, so it ends, failed.
            self._stop_reason = f"{ev.service[:40]} {first_line(ev.text)}"
            self._failed_tick = ev.header.tick

    def _supervise(self) -> None:
        """What the clock loop does while it waits: reports, tokens, the children's health,
        stopped drills to resume."""
        self._take_observed()
        self._take_tokens()
        now = time.monotonic()
        self._check_children(now)
        for due, proc in [c for c in self._to_continue if c[0] <= now]:
            self._to_continue.remove((due, proc))
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
        self._lines.flush()

    def _drill(self, bus: Bus) -> None:
        """Inject the scenario's faults (``[faults]``, ``--inject``) due by the granted time."""
        t_s = self.clock.granted_s
        while self._drills and self._drills[0].at_s <= t_s + 1e-9:
            d = self._drills.pop(0)
            proc = self.children.procs.get(d.target)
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
            self.run_record.injected.append({"at_s": d.at_s, "kind": d.kind, "target": d.target})
            self.console.print(f"[magenta]drill at t={t_s:.2f} s: {what}")
            self._put_event("fault-injected", d.target, f"drill: {what}", msgs.SEVERITY_WARNING)

    # -- liveness ------------------------------------------------------------------------

    def _take_tokens(self) -> None:
        """Apply the liveliness changes the Zenoh thread queued."""
        while True:
            try:
                name, up = self._tokens.get_nowait()
            except queue.Empty:
                return
            if name not in self._names:
                continue  # the supervisor's own token, or a stranger's
            if up:
                self._tokens_up.add(name)
                self._token_up(name)
            else:
                self._tokens_up.discard(name)
                self._token_down(name)

    def _token_up(self, name: str) -> None:
        """A token appeared: a child is watched from now on, a lost link or provider is back."""
        if name in self.restarts.names():
            return  # the restart takes it up (_advance_restarts)
        now = time.monotonic()
        proc = self.children.procs.get(name)
        if proc is not None and name not in self._watches and proc.poll() is None:
            self._watch(name, proc)
        since = self._link_gone.pop(name, None)
        if since is not None and name in self._link_told:
            self._link_told.discard(name)
            self._back(name, f"{name} is back after {now - since:.1f} s, same process: kept")
        fault = self._away.pop(name, None)
        if fault is not None:
            self._rejoin(name, fault, now)

    def _rejoin(self, name: str, fault: Fault, now: float) -> None:
        """An external provider is back (a new process, docs/interfaces.md "Coming back"):
        in the clock set again, from the newest granted tick, which it takes as its first
        (its initial step); in real time it is simply used again."""
        fault.action = "came back"
        fault.recovered_after_s = now - self._started - fault.wall_s
        fault.resumed_tick = self.clock.granted
        self.clock.admit(name)
        how = (
            f"in the clock set again from tick {self.clock.granted}"
            if self.lockstep
            else f"used again from tick {self.clock.granted}"
        )
        self._back(
            name,
            f"{name} (external) is back {fault.recovered_after_s:.2f} s after the loss: {how}",
        )

    def _back(self, name: str, text: str) -> None:
        """Say a service is back; re-send the clock, which it may have missed meanwhile."""
        self.console.print(f"[green]{text}")
        self._put_event("service-back", name, text, msgs.SEVERITY_INFO)
        if self.clock.sent and not self.clock.stop_sent:
            self._put_clock(self.bus, self.clock.granted, False)

    def _watch(self, name: str, proc: subprocess.Popen) -> None:
        """Watch a child's process from now on (its token is up)."""
        self._watches[name] = ProcessWatch(proc, self._hung_after_s, self._hung_cpu_s)

    def _token_down(self, name: str) -> None:
        """A token vanished: an external provider is lost; a child's process is asked first."""
        if self._stopping or name in self.restarts.names():
            return
        external = name not in self.children.procs and name in self.clock.clocked
        if name in self._watches or external:
            self._link_gone.setdefault(name, time.monotonic())  # _check_children decides

    def _check_children(self, now: float) -> None:
        """Declare lost each child that exited, stayed stopped, hung, or lost its link."""
        if self._stopping:  # children leave at the end: take them out of the wait only
            self.clock.clocked -= {n for n, w in self._watches.items() if w.proc.poll() is not None}
            return
        for name, watch in list(self._watches.items()):
            reason = watch.verdict(now, self._holds_clock(name))
            if reason is None and name in self._link_gone:
                reason = self._link_verdict(name, watch, now)
            if reason is not None:
                self._lost(name, reason)
        # A provider from outside has only its token; a flap shorter than the grace is none.
        for name, since in list(self._link_gone.items()):
            if name not in self._watches and now - since >= LINK_GRACE_S:
                self._lost(
                    name,
                    f"its liveliness token is gone for {now - since:.1f} s "
                    "(external: no process here to ask)",
                )

    def _holds_clock(self, name: str) -> bool:
        """Lockstep: the clock waits for its ack of a granted tick."""
        return self.lockstep and self.clock.sent > 0 and name in self.clock.late(self.clock.granted)

    def _link_verdict(self, name: str, watch: ProcessWatch, now: float) -> str | None:
        """A child whose token is gone while its process runs: waited for, then let go."""
        gone_s = now - self._link_gone[name]
        if gone_s >= RELINK_S:
            return f"its liveliness token stayed gone for {gone_s:.1f} s while its process ran"
        stopped = watch.sample is not None and watch.sample.stopped  # that has its own verdict
        if gone_s >= LINK_GRACE_S and name not in self._link_told and not stopped:
            self._link_told.add(name)
            text = (
                f"{name}: liveliness token gone, but its process {watch.proc.pid} is "
                f"{watch.describe(now)}: a link problem or a busy machine, not a death; "
                f"waiting up to {RELINK_S:.0f} s for it to come back"
            )
            self.console.print(f"[yellow]{text}")
            self._put_event("link-lost", name, text, msgs.SEVERITY_WARNING)
        return None

    def _lost(self, name: str, reason: str) -> None:
        """A service is lost: out of the clock set, killed if it still runs, then the policy
        (``supervision.on_loss``; the recorder is always restarted at once)."""
        self.clock.clocked.discard(name)
        self._watches.pop(name, None)
        self._link_gone.pop(name, None)
        self._link_told.discard(name)
        proc = self.children.procs.get(name)
        killed = proc is not None and proc.poll() is None
        if killed:  # stopped, hung or unreachable: it must not come back stale
            proc.kill()
            proc.wait()
        fault = Fault(
            service=name,
            tick=self.clock.granted,
            sim_time_s=self.clock.granted_s,
            wall_s=time.monotonic() - self._started,
            action="",
            reason=reason,
            restarts=self.restarts.count(name),
        )
        fault.action = self._loss_action(fault, external=proc is None)
        self.run_record.faults.append(fault)
        text = f"{name} lost: {reason}{'; killed it' if killed else ''}; {fault.action}"
        self.console.print(f"[red]{text}")
        self._put_event("service-lost", name, text, msgs.SEVERITY_ERROR)

    def _loss_action(self, fault: Fault, external: bool) -> str:
        """Apply the loss policy to ``fault``; returns what was done."""
        name = fault.service
        if external:
            self._take_observed()  # its last health: the next process starts afresh
            self.run_record.retire(name, taken_up=False)
            self._away[name] = fault
            return "continued without it until it is back (external: not restarted)"
        action, stops = self.restarts.decide(fault)
        if stops:
            self._stop_reason = f"{name} lost"
        return action

    def _put_event(self, kind: str, service: str, text: str, severity: int) -> None:
        """Publish a supervisor event (on the bus, so it is in the recording) and count it."""
        ev = msgs.Event(severity=severity, kind=kind, service=service, text=text)
        h = ev.header
        h.seq, h.source = self._event_seq, "supervisor"
        h.tick, h.sim_time_s = self.clock.granted, self.clock.granted_s
        payload = ev.SerializeToString()
        self._sent_events[h.seq] = payload
        self._event_seq += 1
        self.run_record.add_event(kind)
        self.bus.put("events", payload)

    # -- restarts ------------------------------------------------------------------------

    def _restart_lost(self, stop: StopFlag) -> None:
        """Lockstep: hold the clock until the queued restarts are done.

        The others first do every granted tick (without the lost one, after their loss
        grace); each new process then makes its initial step at the next tick from the lost
        one's newest checkpoint and is granted from there on. A lost recorder is waited for
        too, so that it misses as little as possible.
        """
        self._collect_acks(self.clock.granted, stop)
        while self.restarts.queue and not stop:
            self._advance_restarts()
            self._supervise()  # one lost meanwhile joins the queue
            stop.wait(0.01)

    def _advance_restarts(self) -> None:
        """Move each queued restart on without blocking: start it once its back-off is over,
        take it into the clock set once its token is up, give up if it exits or times out.
        (Real time calls this every tick, so the clock never waits for a restart.)"""
        now = time.monotonic()
        for r in list(self.restarts.queue):
            fault, name = r.fault, r.fault.service
            if not r.spawned:
                if now >= r.due:
                    self._spawn(r)
                continue
            proc = self.children.procs[name]
            if name in self._tokens_up:
                self.restarts.queue.remove(r)
                self._watch(name, proc)
                fault.action = "restarted"
                fault.recovered_after_s = now - self._started - fault.wall_s
                after = f"{fault.recovered_after_s:.2f} s after the loss"
                if r.resume is None:  # the recorder
                    text = f"{name} restarted (#{fault.restarts}), {after}: the next segment"
                else:
                    self.clock.admit(name)
                    text = (
                        f"{name} restarted (#{fault.restarts}) at tick {r.resume.tick} from its "
                        f"checkpoint of tick {r.resume.checkpoint_tick}, {after}"
                    )
                self.console.print(f"[green]{text}")
                self._put_event("service-restarted", name, text, msgs.SEVERITY_WARNING)
            elif proc.poll() is not None or now > r.deadline:
                self.restarts.queue.remove(r)
                code = proc.poll()
                why = exit_reason(code) if code is not None else "not up in time"
                fault.action = f"restart failed: {why}"
                if code is None:
                    proc.kill()
                    proc.wait()
                text = f"{name} did not come back ({why}): the run goes on without it"
                self.console.print(f"[red]{text}")
                self._put_event("restart-failed", name, text, msgs.SEVERITY_ERROR)

    def _spawn(self, r: Restart) -> None:
        """Start the new process of a lost service, resuming after the granted ticks."""
        name = r.fault.service
        self._take_observed()  # the last health of the lost process, before it is retired
        self.run_record.retire(name)
        self._tokens_up.discard(name)
        r.spawned = True
        r.deadline = time.monotonic() + self.opts.start_timeout_s
        if name == "recorder":
            self.children.start(name, *self.children.recorder_args(continued=True))
            return
        cp = self.checkpoints.get(name)
        self.children.start(
            name, *self.restarts.resume_args(r, self.clock.granted, cp, self._resume_dir)
        )

    # -- clock ---------------------------------------------------------------------------

    def _put_clock(self, bus: Bus, tick: int, stop: bool) -> None:
        bus.put("clock", self.clock.message(tick, stop))

    def _state_of(self, name: str, now: float) -> str:
        """A late service's state, for the ack-timeout message."""
        if name in self._link_gone:
            return "liveliness token gone"
        watch = self._watches.get(name)
        return watch.describe(now) if watch is not None else "external"

    def _take_ack(self, suffix: str, payload: bytes) -> None:
        """An ack counts for the service of its key, and only for a tick granted."""
        try:
            ack = decode(msgs.Ack, payload)
        except InvalidMessage:
            return
        name = self._named_by_key(suffix, ack.service)
        if name is None:
            return
        refused = self.clock.take(name, ack.tick)
        if refused is not None:
            where = suffix if refused.endswith("not clocked") else f"{suffix} of tick {ack.tick}"
            self._reject(refused, where)
        elif name in self._watches:
            self._watches[name].progress()

    def _collect_acks(self, until_tick: int, stop: StopFlag) -> None:
        """Take acks until every clocked service has acknowledged ``until_tick``.

        The clock only waits: a slow service is never dropped for being slow. A death,
        stop or hang takes it out of the clock set (:meth:`_check_children`); a stop reason
        ends the wait (a failed step, :meth:`_on_event`, or a loss the policy stops on: the
        run is ending, and what is still acked would not change how); a silence
        longer than twice the input timeout is said (``ack-timeout``), with what the late
        ones are doing.
        """
        timeout_s = 2.0 * self.sc.run.input_timeout_s + 1.0
        deadline = time.monotonic() + timeout_s
        while not stop and self._stop_reason is None and self.clock.late(until_tick):
            self._supervise()
            try:
                suffix, payload = self._acks.get(timeout=0.05)
            except queue.Empty:
                now = time.monotonic()
                if now < deadline:
                    continue
                late = self.clock.late(until_tick)
                self.run_record.add_event("ack-timeout")
                states = ", ".join(f"{s} ({self._state_of(s, now)})" for s in late)
                self.console.print(f"[yellow]tick {until_tick}: still waiting for {states}")
                deadline = now + timeout_s
                continue
            self._take_ack(suffix, payload)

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
        lockstep = run.clock == "lockstep"
        self.clock.start(self.children.clocked())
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
                    self._collect_acks(tick - run.window, stop)
                else:
                    wall = started + tick * run.dt_s / run.speed
                    while not stop and time.monotonic() < wall:
                        time.sleep(min(0.002, max(wall - time.monotonic(), 0.0)))
                    self._supervise()
                if self.restarts.queue and lockstep:
                    self._restart_lost(stop)
                elif self.restarts.queue:
                    self._advance_restarts()
                last = tick == n or bool(stop) or self._stop_reason is not None
                self._put_clock(bus, tick, last)
                granted = self.clock.granted = tick
                if self._drills and not last:
                    self._drill(bus)
                self._stopping |= last
                now = time.monotonic()
                if now - last_update > 0.2 or last:
                    self._supervise()  # also when no ack had to be waited for
                    done = self.clock.done(tick) if lockstep else tick
                    sim = max(done, 0) * run.dt_s
                    progress.update(
                        task, completed=done, sim=sim, rtf=sim / max(now - started, 1e-9)
                    )
                    last_update = now
                if last:
                    if lockstep:
                        self._collect_acks(tick, stop)
                    self.clock_wall_s = time.monotonic() - started
                    self.run_record.ticks = self._completed(tick)
                    progress.update(task, completed=tick, sim=tick * run.dt_s)
                    return tick == n and self._stop_reason is None
        return False

    def _completed(self, tick: int) -> int:
        """The last tick the run completed: the stop's, or the one before a failed step (it
        and those granted after it were never done)."""
        if self._failed_tick is None:
            return tick
        return max(min(tick, self._failed_tick - 1), 0)

    def _wait_started(self, bus: Bus, wanted: list[str], stop: StopFlag) -> str | None:
        """Wait for every service; give up early when a child exits or on Ctrl-C.

        A simulated service is up when its liveliness token is. An external one (a device,
        another machine) likewise; in real time its first message on one of its keys will do.
        Returns None once all are up, else why not.
        """
        external = [s for s in self.children.clocked() if s in self.sc.services.external]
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
                return None
            dead = self.children.exited()
            if dead:
                why = f"{', '.join(dead)} exited during start-up (see above)"
                self.console.print(f"[red]{why}")
                return why
        if stop:
            return "interrupted during start-up"
        alive = set(bus.alive("alive/*"))
        missing = sorted(w for w in wanted if w not in alive and w.split("/")[-1] not in heard)
        why = f"not up after {self.opts.start_timeout_s} s: {', '.join(missing)}"
        self.console.print(f"[red]{why}")
        for name in (m.split("/")[-1] for m in missing):
            if name in external:
                self.console.print(
                    f"[red]  external {name} publishes {', '.join(scenario.PROVIDES[name])}; "
                    f"check it with: twin check {name} --connect {self.children.endpoint}"
                )
        return why

    def _open_bus(self) -> Bus:
        """The router (or, with --connect, a client session) the supervisor runs on."""
        if self.opts.connect:
            secure = self.opts.secure
            self.children.endpoint = self.opts.connect[0]
            return Bus(
                BusConfig(
                    twin_id=self.opts.twin_id,
                    connect=self.opts.connect,
                    lease_ms=self.opts.lease_ms,
                    tls_dir=secure,
                    identity="supervisor" if secure else None,
                )
            )
        if self.opts.listen:
            self.children.endpoint = self.opts.listen[0]
            return self._router(self.opts.listen)
        return self._default_router()

    def _router(self, listen: list[str]) -> Bus:
        return start_router(
            listen, twin_id=self.opts.twin_id, lease_ms=self.opts.lease_ms, tls_dir=self.opts.secure
        )

    def _default_router(self) -> Bus:
        """No --listen: Zenoh's usual tcp/127.0.0.1:7447 when it is free, else a free port,
        said in one line (another twin or zenohd may hold 7447)."""
        try:
            bus = self._router([DEFAULT_ENDPOINT])
            self.children.endpoint = DEFAULT_ENDPOINT
            return bus
        except zenoh.ZError as exc:
            if "Address already in use" not in str(exc):
                raise
        for attempt in range(3):  # a free port may be taken between probing and binding
            self.children.endpoint = loopback_endpoint()
            try:
                bus = self._router([self.children.endpoint])
                break
            except zenoh.ZError:
                if attempt == 2:
                    raise
        self.console.print(
            f"[yellow]{DEFAULT_ENDPOINT} is taken (another twin or a zenohd?): this twin's "
            f"router listens on {self.children.endpoint} instead"
        )
        return bus

    def _publish_endpoint(self) -> None:
        """Write the endpoint file that the providers and twin check/service/viewer read."""
        try:
            path = write_endpoint(self.opts.twin_id, self.children.endpoint)
        except OSError as exc:
            self.console.print(f"[yellow]could not write the endpoint file: {exc}")
            return
        self._endpoint_path = path
        self.console.print(
            f"twin [bold]{self.opts.twin_id}[/] listening on [bold]{self.children.endpoint}[/] "
            f"(written to {path}: providers and twin check/service/viewer/foxglove find it there)"
        )

    def _run_twin(self, bus: Bus, stop: StopFlag) -> str | None:
        """Start the children, wait for them, drive the clock; None if it reached the end,
        else why the run failed or ended early."""
        refused = self.children.check_recording_target()
        if refused is not None:
            self.console.print(f"[red]{escape(refused)}")
            return refused
        self.children.start_all()
        wanted = [f"alive/{s}" for s in self.children.clocked()]
        if self.children.recording_path is not None:  # nothing is missed: it is up at tick 0
            wanted.append("alive/recorder")
        self.console.print(
            f"twin [bold]{self.opts.twin_id}[/] on {self.children.endpoint}: waiting for "
            f"{', '.join(self.children.clocked())}"
        )
        not_started = self._wait_started(bus, wanted, stop)
        if not_started is not None:
            return f"failed to start: {not_started}"
        for view, why in self.children.wait_views(bus, stop):  # asked for: not up is a reason
            wall_s = time.monotonic() - self._started
            fault = Fault(view, 0, 0.0, wall_s, "the run went on without it", f"not up: {why}")
            self.run_record.faults.append(fault)
        if self.run_clock(bus, stop):
            return None
        if self._stop_reason is not None:
            return f"ended early: {self._stop_reason}"
        signame = signal.Signals(stop.signum).name if stop.signum else "a stop request"
        return f"ended early: interrupted by {signame}"

    def run(self) -> LaunchResult:
        """The whole launch, from router to summary."""
        stop = StopFlag()
        self._started = time.monotonic()
        bus = self.bus = self._open_bus()
        if not self.opts.connect:
            self._publish_endpoint()
        with bus, tempfile.TemporaryDirectory(prefix="tethertwin-resume-") as resume_dir:
            self._resume_dir = resume_dir
            self.children.write_scenario_files(resume_dir)
            self._subscribe(bus)
            try:
                failure = self._run_twin(bus, stop)
            finally:
                self._stopping = True
                if not self.clock.stop_sent:
                    self._put_clock(bus, self.clock.abort_tick(), True)
                codes = self.children.stop_all()
                self.children.stop_foxglove()
                self.children.stop_viewer()
                time.sleep(0.2)  # the children's last health reports
                self._take_observed()
                self._lines.flush(final=True)
                if self._endpoint_path is not None:
                    remove_endpoint(self.opts.twin_id, self.children.endpoint)
        return self._result(failure, codes)

    def _result(self, failure: str | None, codes: dict[str, int | None]) -> LaunchResult:
        """The summary, the outcome and the exit code of the run."""
        for r in self.restarts.queue:
            r.fault.action = "restart not done by the end of the run"
        summary = report(self.run_record)
        summary.update(
            scenario=self.sc.name,
            seed=self.sc.run.seed,
            mode=self.sc.run.clock,
            clock_completed=failure is None,
            exit_codes=codes,
            supervisor_cpu_time_s=time.process_time(),
            wall_time_s=time.monotonic() - self._started,
            clock_wall_s=self.clock_wall_s,
            real_time_factor=self.run_record.ticks * self.sc.run.dt_s / self.clock_wall_s
            if self.clock_wall_s
            else None,
            stopped_by=self._stop_reason,
        )
        check = None
        if self.children.recording_path is not None and "recorder" in self.children.procs:
            check = summary["recording"] = recording.audit(
                self.children.recording_path, summary["services"]
            )
        result = outcome(failure=failure, faults=self.run_record.faults, recording=check)
        summary["outcome"] = result
        summary["completed"] = result["status"] == "complete"
        return LaunchResult(
            summary=summary,
            completed=summary["completed"],
            exit_codes=codes,
            exit_code=int(result["exit_code"]),
        )
