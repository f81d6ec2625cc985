"""What every service shares: inputs, outputs, the clock protocol, validation, health.

A service is a :class:`Service` subclass naming its input and output keys and implementing
:meth:`Service.step`. :class:`ServiceRunner` does the rest:

* subscribes to ``clock`` and the inputs, which :mod:`twin.service.inputs` takes in and
  validates on the main thread, and follows their providers' tokens;
* lockstep: a clock message grants every tick up to its ``tick``. For each tick k it
  waits for every input stamped k-1 (tick 0 steps on the initial state), steps and
  publishes its outputs stamped k; having stepped a granted tick it acknowledges it on
  ``ack/<name>``. An input missing for ``input_timeout_s`` while its provider holds its
  token is waited for (one ``input-slow`` event); one whose provider is not there raises an
  ``input-timeout`` event and the newest older one is used (counted stale);
* real time: on each tick it steps with the newest inputs it has; one older than
  :data:`~twin.service.inputs.STALE_S` of sim time is counted stale;
* publishes ``health/<name>`` about every ``health_period_s`` and on exit, declares the
  liveliness token ``alive/<name>``, and exits on a clock ``stop`` or on SIGINT/SIGTERM.
"""

from __future__ import annotations

import logging
import os
import signal
import sys
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from typing import ClassVar

from google.protobuf.message import Message

from twin.bus.lifecycle import StopFlag
from twin.bus.process import die_with_parent
from twin.bus.session import Bus, open_when_up
from twin.contract import msgs, scenario
from twin.contract.run_tables import RunParams
from twin.physics import warm
from twin.service.inputs import Inputs
from twin.service.options import bus_config, parser
from twin.service.resume import Resume
from twin.service.watchdog import HANG_SIGNAL, Watchdog

log = logging.getLogger(__name__)

_QUEUE_POLL_S = 0.05


class Service:
    """A model behind keys. Subclasses set ``name``, ``inputs``, ``outputs``; write ``step``."""

    name: ClassVar[str]
    inputs: ClassVar[tuple[str, ...]] = ()
    outputs: ClassVar[tuple[str, ...]] = ()

    def __init__(self, sc: scenario.Scenario) -> None:
        self.scenario = sc
        #: The tick this process starts at: 0, or where a restart resumes. Its step is the
        #: initial one: publish the (restored) state, advance nothing, use no inputs.
        self.first_tick = 0
        self._events: list[msgs.Event] = []

    def step(
        self, tick: int, t_s: float, dt_s: float, inputs: Mapping[str, Message]
    ) -> dict[str, Message]:
        """Advance to sim time ``t_s`` and return one message per output key.

        ``inputs`` holds the newest valid message of each input key (stamped tick - 1 in
        lockstep); a key never received yet is absent. Headers are filled in by the runner.
        """
        raise NotImplementedError

    def stats(self) -> dict[str, float]:
        """The service's running figures, reported in ``health/<name>`` (README lists them)."""
        return {}

    def checkpoint(self) -> dict[str, float]:
        """Everything a restarted process needs to carry on: model state, running figures."""
        return {}

    def restore(self, values: Mapping[str, float]) -> None:
        """Take up a :meth:`checkpoint` of an earlier process of this service."""

    @classmethod
    def hint(cls, exc: Exception) -> str:
        """What to try when building the model or a step raised ``exc``, in a few words ("":
        nothing to say). By default the notes its raiser attached (``exc.add_note("try
        ...")``, PEP 678): the model knows best. A service overrides this for what it knows
        of its models (e.g. by the exception's type)."""
        return "; ".join(getattr(exc, "__notes__", ()))

    def event(self, kind: str, text: str, severity: int = msgs.SEVERITY_WARNING) -> None:
        """Queue an event for the bus and the recording (published after this step)."""
        self._events.append(msgs.Event(severity=severity, kind=kind, service=self.name, text=text))

    def take_events(self) -> list[msgs.Event]:
        """Events queued since the last call."""
        events, self._events = self._events, []
        return events


def failure(service_cls: type[Service], exc: Exception) -> str:
    """One line for a model that raised: the exception, and what to try if the service says."""
    line = " ".join(f"{type(exc).__name__}: {exc}".split())  # its own newlines too
    hint = service_cls.hint(exc)
    return f"{line}; {hint}" if hint else line


@dataclass
class Counters:
    """What goes into ``health/<service>`` besides the inputs' counts (:class:`Inputs`)."""

    published: int = 0
    steps: int = 0
    loop_time_sum_s: float = 0.0
    loop_time_max_s: float = 0.0
    last_error: str = ""


class ServiceRunner:
    """Runs one :class:`Service` on a bus until the clock says stop or a signal arrives."""

    def __init__(
        self,
        service: Service,
        bus: Bus,
        run: RunParams,
        absent: list[str] = (),
        checkpoint_every: int = 0,
        resume: Resume | None = None,
        hang_timeout_s: float = 0.0,
    ) -> None:
        self.service = service
        self.bus = bus
        self.run_params = run
        self.lockstep = run.clock == "lockstep"
        self.checkpoint_every = checkpoint_every
        self.watchdog = Watchdog(hang_timeout_s) if hang_timeout_s > 0 else None
        self.source = service.name
        self.hang_requested = False  # set by HANG_SIGNAL (main)
        if resume is not None:
            service = self.service = resumed(service, resume)
            self.source = f"{service.name}#{resume.incarnation}"
        self.counters = Counters()
        self._failed = False  # lockstep: a step raised, so the run ends
        self._traceback_told = False  # a failed step's traceback goes out once (events)
        self._seq: dict[str, int] = {}
        self._pubs = {
            s: bus.publisher(s) for s in (*service.outputs, "events", f"state/{service.name}")
        }
        self._health_pub = bus.publisher(f"health/{service.name}")
        self._ack_pub = bus.publisher(f"ack/{service.name}")
        self.inputs = Inputs(service.inputs, bus, run, absent, service.event, self._note_error)
        # Declared after the subscriptions: whoever sees the token can rely on them.
        bus.declare_token(f"alive/{service.name}")

    def _note_error(self, text: str) -> None:
        self.counters.last_error = text

    # -- output --------------------------------------------------------------------------

    def _stamp(self, suffix: str, msg: Message, tick: int, t_s: float) -> None:
        seq = self._seq.get(suffix, 0)
        self._seq[suffix] = seq + 1
        h = msg.header
        h.seq, h.tick, h.sim_time_s, h.source = seq, tick, t_s, self.source

    def _publish(self, suffix: str, msg: Message, tick: int, t_s: float) -> None:
        self._stamp(suffix, msg, tick, t_s)
        self._pubs[suffix].put(msg)
        self.counters.published += 1

    def _step(self, tick: int, dt_s: float, inputs: dict[str, Message], ack: bool) -> None:
        started = time.perf_counter()
        t_s = tick * dt_s
        if self.hang_requested:
            log.warning("hanging at t=%.2f s (%s)", t_s, HANG_SIGNAL)
            while True:  # a model that never returns, spinning as a stuck solver does
                pass
        try:
            outputs = self.service.step(tick, t_s, dt_s, inputs)
        except Exception as exc:  # a model bug must not take the twin down: report it
            self._step_failed(tick, exc)
            outputs = {}
        for suffix, msg in outputs.items():
            self._publish(suffix, msg, tick, t_s)
        for ev in self.service.take_events():
            self._publish("events", ev, tick, t_s)
        if self.checkpoint_every and tick % self.checkpoint_every == 0:
            cp = msgs.Checkpoint(service=self.service.name, values=self.service.checkpoint())
            self._publish(f"state/{self.service.name}", cp, tick, t_s)
        if ack:
            msg = msgs.Ack(tick=tick, service=self.service.name)
            self._stamp(f"ack/{self.service.name}", msg, tick, t_s)
            self._ack_pub.put(msg)
        elapsed = time.perf_counter() - started
        c = self.counters
        c.steps += 1
        c.loop_time_sum_s += elapsed
        c.loop_time_max_s = max(c.loop_time_max_s, elapsed)

    def _step_failed(self, tick: int, exc: Exception) -> None:
        """Report a step that raised in its ``step-failed`` event: a first line (what failed,
        what to try) that the launcher shows and health carries, then, the first time, the
        traceback, for the recording rather than the console."""
        self._failed = self.lockstep  # its tick never comes: the readers would wait for ever
        self.counters.last_error = f"step {tick}: {failure(type(self.service), exc)}"
        text = self.counters.last_error
        if not self._traceback_told:
            self._traceback_told = True
            text += "\n\n" + "".join(traceback.format_exception(exc))
        self.service.event("step-failed", text, msgs.SEVERITY_ERROR)

    def step_ready(self, tick: int) -> bool:
        """Lockstep without a clock (``twin.coordinator.inproc``): take what has arrived, then step
        ``tick`` if every input stamped tick - 1 is in. Returns whether it stepped."""
        self.inputs.drain(0.0)
        inputs = self.inputs.for_tick(tick, self.service.first_tick)
        if inputs is None:
            return False
        self._step(tick, self.run_params.dt_s, inputs, ack=False)
        self.inputs.prune(tick)
        return True

    def publish_health(self, tick: int = 0, t_s: float = 0.0) -> None:
        """Publish the counters on ``health/<name>``."""
        c = self.counters
        health = msgs.Health(
            service=self.service.name,
            received=self.inputs.received,
            dropped=self.inputs.gate.dropped,
            rejected=self.inputs.gate.rejected,
            stale=self.inputs.stale,
            published=c.published,
            loop_time_mean_ms=1e3 * c.loop_time_sum_s / max(c.steps, 1),
            loop_time_max_ms=1e3 * c.loop_time_max_s,
            last_error=c.last_error,
            cpu_time_s=time.process_time(),
            stats=self.service.stats(),
        )
        self._stamp(f"health/{self.service.name}", health, tick, t_s)
        self._health_pub.put(health)

    # -- main loop -----------------------------------------------------------------------

    def run(self, stop: StopFlag) -> None:
        """Serve until a clock ``stop`` message or ``stop`` is set.

        A clock message grants every tick up to its ``tick``; this steps them in order and
        acknowledges each granted tick once it is done (the supervisor grants a few ticks
        at a time, so clocks and acks cost a fraction of a message per tick).
        """
        grants: list[msgs.Clock] = []  # granted, not yet acknowledged, oldest first
        next_tick = self.service.first_tick
        dt_s = self.run_params.dt_s
        waiting_since: float | None = None
        slow_told = False  # the input-slow event of this wait was sent
        next_health = time.monotonic()
        finished = False
        if self.watchdog:
            self.watchdog.start()
        while not (stop or finished):
            if self.watchdog:
                self.watchdog.beat()
            grants.extend(self.inputs.drain(_QUEUE_POLL_S if not grants else 0.001))
            self.inputs.count_foreign()
            self.inputs.apply_losses()
            if self._failed:  # steps nothing more, and stays (its token held) until stopped:
                grants.clear()  # its readers wait for its tick, not step on without it
            while grants and not finished:
                grant = grants[0]
                dt_s = grant.dt_s
                if next_tick > grant.tick:  # a grant at or below what is done: only ack it
                    grants.pop(0)
                    finished = grant.stop  # e.g. an aborted start's stop at a tick done
                    continue
                if self.lockstep:
                    inputs = self.inputs.for_tick(next_tick, self.service.first_tick)
                    if inputs is None:
                        now = time.monotonic()
                        waiting_since = waiting_since or now
                        if now - waiting_since < self.run_params.input_timeout_s:
                            break
                        if self.inputs.waiting_on_live(next_tick, slow_told):
                            slow_told = True
                            break
                        inputs = self.inputs.stale_for(next_tick)
                    waiting_since, slow_told = None, False
                else:
                    # Real time: the newest inputs; a service that fell behind jumps ahead,
                    # and one just started makes its initial step at the newest grant.
                    if next_tick == self.service.first_tick:
                        self.service.first_tick = max(next_tick, grants[-1].tick)
                    next_tick = max(next_tick, grants[-1].tick)
                    grants[:] = grants[-1:]
                    grant = grants[0]
                    inputs = self.inputs.newest(next_tick * dt_s)
                done = next_tick == grant.tick
                self._step(next_tick, dt_s, inputs, ack=done and self.lockstep)
                if self.lockstep:
                    self.inputs.prune(next_tick)
                next_tick += 1
                if done:
                    grants.pop(0)
                    finished = grant.stop
            if time.monotonic() >= next_health:
                self.publish_health(max(next_tick - 1, 0), max(next_tick - 1, 0) * dt_s)
                next_health = time.monotonic() + self.run_params.health_period_s
        if self.watchdog:
            self.watchdog.stop()
        self.inputs.count_foreign()
        self.publish_health(max(next_tick - 1, 0), max(next_tick - 1, 0) * dt_s)


def resumed(service: Service, resume: Resume) -> Service:
    """``service`` taking over at ``resume.tick``: from the checkpoint, or from its initial
    state (an event says so) when there is none or it cannot be restored."""
    why = "" if resume.values else "no checkpoint (lost before its first one)"
    if resume.values:
        try:
            service.restore(resume.values)
        except (KeyError, ValueError, TypeError, IndexError) as exc:
            why = f"its checkpoint of tick {resume.checkpoint_tick} is unusable ({exc!r})"
            service = type(service)(service.scenario)  # a half-restored model is no model
    service.first_tick = resume.tick
    if why:
        service.event(
            "restart-fresh",
            f"restarted at tick {resume.tick} from its initial state: {why}",
            msgs.SEVERITY_WARNING,
        )
    return service


def checkpoint_ticks(sc: scenario.Scenario) -> int:
    """Ticks between two checkpoints of a service (``supervision.checkpoint_s``)."""
    return max(1, round(sc.supervision.checkpoint_s * sc.run.rate_hz))


def main(service_cls: type[Service], argv: list[str] | None = None) -> int:
    """Entry point of ``python -m twin.services.<name>``."""
    logging.basicConfig(level=logging.INFO, format=f"{service_cls.name}: %(message)s")
    args = parser(service_cls.name).parse_args(argv)
    try:
        sc = scenario.load(args.scenario).with_run(
            seed=args.seed, clock=args.clock, rate_hz=args.rate_hz
        )
        resume = Resume.load(args.resume) if args.resume else None
    except (scenario.ScenarioError, ValueError) as exc:
        print(f"{service_cls.name}: {exc}", file=sys.stderr)
        return 2
    stop = StopFlag()
    if args.parent_pid:
        die_with_parent(args.parent_pid)
    cfg = bus_config(args, service_cls.name)
    profile_dir = os.environ.get("TETHERTWIN_PROFILE")
    # No --connect: the launcher's endpoint file; either way wait until the router is up.
    bus = open_when_up(cfg, stop, say=log.info) if cfg.mode == "client" else Bus(cfg)
    if bus is None:
        return 0
    with bus:
        try:
            warm.warm_up()  # before the token: the supervisor's wait covers numba's loading
            service = service_cls(sc)
        except ValueError as exc:  # a model the scenario cannot build: say so in one line
            print(f"{service_cls.name}: cannot start: {failure(service_cls, exc)}", file=sys.stderr)
            return 2
        runner = ServiceRunner(
            service,
            bus,
            sc.run,
            args.without,
            checkpoint_every=checkpoint_ticks(sc),
            resume=resume,
            hang_timeout_s=sc.supervision.hang_timeout_s,
        )
        signal.signal(
            getattr(signal, HANG_SIGNAL), lambda *_: setattr(runner, "hang_requested", True)
        )
        if profile_dir:  # developer aid: cProfile stats per service, for bench/ and tuning
            import cProfile

            cProfile.runctx(
                "runner.run(stop)", globals(), locals(), f"{profile_dir}/{service_cls.name}.prof"
            )
        else:
            runner.run(stop)
    return 0
