"""The supervisor behind ``twin launch``: the run from start-up to outcome, the clock loop.

It hosts an embedded Zenoh router on a free loopback port (or joins ``--connect``), starts
the children and waits for their liveliness tokens (:mod:`twin.coordinator.startup`), drives
the clock, and on the end or Ctrl-C stops every child: clock ``stop`` first, SIGTERM after a
grace period, SIGKILL last. What becomes of a lost service is :mod:`twin.coordinator.restarts`;
the drills it does to its own twin, :mod:`twin.coordinator.drills`.

Liveness (:mod:`twin.coordinator.presence`): for a child it started, the process is the
authority (:mod:`twin.coordinator.liveness`): an exit is seen at once, a stop or a hang within
seconds, and a vanished token of a process that runs on is a link problem, waited out rather
than killed. A provider from outside has only its token: lost when it goes, taken back into
the clock set when it returns.
"""

from __future__ import annotations

import queue
import signal
import tempfile
import time
from pathlib import Path

from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from twin import recording
from twin.bus.endpoints import remove_endpoint
from twin.bus.lifecycle import StopFlag
from twin.bus.session import Bus
from twin.bus.trust import provider_of
from twin.contract import msgs, scenario, topology
from twin.contract.validate import InvalidMessage, decode
from twin.coordinator.children import Children
from twin.coordinator.clock import Grants
from twin.coordinator.console import EventLines, first_line
from twin.coordinator.drills import Drills
from twin.coordinator.liveness import HUNG_AFTER_S, HUNG_CPU_S, exit_reason
from twin.coordinator.options import LaunchOptions, LaunchResult
from twin.coordinator.presence import Presence
from twin.coordinator.restarts import Restart, Restarts
from twin.coordinator.startup import open_bus, publish_endpoint, start_children
from twin.coordinator.summary import Fault, RunRecord, outcome, report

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
        self.checkpoints: dict[str, msgs.Checkpoint] = {}
        self._drills = Drills(sc.faults.drills)
        self._names = {*topology.SERVICES, "recorder"}
        self.presence = Presence(
            self._names,
            hung_after_s=max(HUNG_AFTER_S, 2.0 * sc.run.health_period_s),
            # What a service's own watchdog lets a step use is no hang here either.
            hung_cpu_s=max(HUNG_CPU_S, sc.supervision.hang_timeout_s),
        )
        self._away: dict[str, Fault] = {}  # external providers lost, until they are back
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
        bus.watch_liveliness("alive/*", self.presence.on_token)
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
                self.presence.progress(name)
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
        for name, up in self.presence.changes():
            (self._token_up if up else self._token_down)(name)
        now = time.monotonic()
        self._check_children(now)
        self._drills.continue_stopped(now)
        self._lines.flush()

    def _drill(self, bus: Bus) -> None:
        """Inject the scenario's faults (``[faults]``, ``--inject``) due by the granted time."""
        t_s = self.clock.granted_s
        for d, what in self._drills.inject(t_s, bus, self.children.procs):
            self.run_record.injected.append({"at_s": d.at_s, "kind": d.kind, "target": d.target})
            self.console.print(f"[magenta]drill at t={t_s:.2f} s: {what}")
            self._put_event("fault-injected", d.target, f"drill: {what}", msgs.SEVERITY_WARNING)

    # -- liveness ------------------------------------------------------------------------

    def _token_up(self, name: str) -> None:
        """A token appeared: a child is watched from now on, a lost link or provider is back."""
        if name in self.restarts.names():
            return  # the restart takes it up (_advance_restarts)
        now = time.monotonic()
        proc = self.children.procs.get(name)
        if proc is not None and name not in self.presence.watches and proc.poll() is None:
            self.presence.watch(name, proc)
        since = self.presence.link_back(name)
        if since is not None:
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

    def _token_down(self, name: str) -> None:
        """A token vanished: an external provider is lost; a child's process is asked first."""
        if self._stopping or name in self.restarts.names():
            return
        external = name not in self.children.procs and name in self.clock.clocked
        if name in self.presence.watches or external:
            self.presence.link_down(name)  # _check_children decides

    def _check_children(self, now: float) -> None:
        """Declare lost each child that exited, stayed stopped, hung, or lost its link."""
        if self._stopping:  # children leave at the end: take them out of the wait only
            self.clock.clocked -= self.presence.exited()
            return
        for name, reason in self.presence.verdicts(now, self._holds_clock, self._link_lost):
            self._lost(name, reason)

    def _holds_clock(self, name: str) -> bool:
        """Lockstep: the clock waits for its ack of a granted tick."""
        return self.lockstep and self.clock.sent > 0 and name in self.clock.late(self.clock.granted)

    def _link_lost(self, name: str, text: str) -> None:
        self.console.print(f"[yellow]{text}")
        self._put_event("link-lost", name, text, msgs.SEVERITY_WARNING)

    def _lost(self, name: str, reason: str) -> None:
        """A service is lost: out of the clock set, killed if it still runs, then the policy
        (``supervision.on_loss``; the recorder is always restarted at once)."""
        self.clock.clocked.discard(name)
        self.presence.forget(name)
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
            if name in self.presence.up:
                self.restarts.queue.remove(r)
                self.presence.watch(name, proc)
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
        self.presence.up.discard(name)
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
        else:
            self.presence.progress(name)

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
                states = ", ".join(f"{s} ({self.presence.state_of(s, now)})" for s in late)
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

    def _run_twin(self, bus: Bus, stop: StopFlag) -> str | None:
        """Start the children, wait for them, drive the clock; None if it reached the end,
        else why the run failed or ended early."""
        failure = start_children(bus, self.sc, self.opts, self.children, self.console, stop)
        if failure is not None:
            return failure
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
        bus = self.bus = open_bus(self.opts, self.children, self.console)
        if not self.opts.connect:
            self._endpoint_path = publish_endpoint(self.opts, self.children.endpoint, self.console)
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
