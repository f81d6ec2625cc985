"""What every service shares: inputs, outputs, the clock protocol, validation, health.

A service is a :class:`Service` subclass naming its input and output keys and implementing
:meth:`Service.step`. :class:`ServiceRunner` does the rest:

* subscribes to ``clock`` and the inputs; Zenoh callbacks only push payloads into a queue,
  the main thread decodes and validates them (:mod:`twin.contract.validate`);
* lockstep: a clock message grants every tick up to its ``tick``. For each tick k it
  waits for every input stamped k-1 (tick 0 steps on the initial state), steps and
  publishes its outputs stamped k; having stepped a granted tick it acknowledges it on
  ``ack/<name>``. An input missing for ``input_timeout_s`` while its provider holds its
  token is waited for (one ``input-slow`` event); one whose provider is not there raises an
  ``input-timeout`` event and the newest older one is used (counted stale);
* real time: on each tick it steps with the newest inputs it has; one older than
  ``STALE_S`` of sim time is counted stale;
* publishes ``health/<name>`` about every ``health_period_s`` and on exit, declares the
  liveliness token ``alive/<name>``, and exits on a clock ``stop`` or on SIGINT/SIGTERM.
"""

from __future__ import annotations

import logging
import math
import os
import queue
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
from twin.contract.topology import SUPERVISOR
from twin.contract.validate import InvalidMessage
from twin.physics import warm
from twin.service.input_gate import InputGate
from twin.service.options import bus_config, parser
from twin.service.resume import Resume
from twin.service.watchdog import HANG_SIGNAL, Watchdog

log = logging.getLogger(__name__)

STALE_S = 0.5
"""Real time: an input older than this (sim seconds) when used is counted stale."""
_QUEUE_POLL_S = 0.05
LOSS_GRACE_S = 0.5
"""Wall time a provider's token must stay gone before its inputs are no longer waited for."""
_LIVELINESS = "@alive/"  # queue items for liveliness changes (never a key: keys have no @)
_IMPOSTOR = "@impostor/"  # queue items for a second holder of a token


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
    """What goes into ``health/<service>``."""

    received: int = 0
    stale: int = 0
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
        self._queue: queue.SimpleQueue[tuple[str, bytes]] = queue.SimpleQueue()
        types = {s: msgs.message_type_for(s) for s in ("clock", *service.inputs)}
        self.gate = InputGate(types, service.event, self._note_error)
        self._foreign_seen = 0  # of bus.trust.foreign_total, already counted as rejected
        self._impostors: set[tuple[str, str | None]] = set()
        # Newest valid message per input, and (lockstep) the one stamped with each tick.
        self._latest: dict[str, Message] = {}
        self._by_tick: dict[str, dict[int, Message]] = {s: {} for s in service.inputs}
        # Lockstep waits only for inputs whose provider takes part in this run and is alive:
        # a provider whose liveliness token vanishes is not waited for until it is back.
        self._provider = {k: name for name, keys in scenario.PROVIDES.items() for k in keys}
        gone = {key for name in absent for key in scenario.PROVIDES.get(name, ())}
        self._waited = {s for s in service.inputs if s not in gone}
        self._expected = set(self._waited)
        self._lost: set[str] = set()
        self._leaving: dict[str, float] = {}  # provider -> when its token vanished
        self._up: set[str] = set()  # providers whose token is held now
        # A provider back after a loss (restarted) is waited for from the first tick it
        # stamps again: its earlier ticks will never come.
        self._rejoining: set[str] = set()
        self._joined_at: dict[str, int] = {}
        self._finishing = False
        self._wrong_dt_said = False
        self._traceback_told = False  # a failed step's traceback goes out once (events)
        self._failed = False  # lockstep: a step raised, so the run ends
        self._seq: dict[str, int] = {}
        self._pubs = {
            s: bus.publisher(s) for s in (*service.outputs, "events", f"state/{service.name}")
        }
        self._health_pub = bus.publisher(f"health/{service.name}")
        self._ack_pub = bus.publisher(f"ack/{service.name}")
        for suffix in ("clock", *service.inputs):
            bus.subscribe(suffix, self._on_sample)
        bus.watch_liveliness("alive/*", self._on_liveliness)
        bus.watch_impostors(self._on_impostor)
        # Declared after the subscriptions: whoever sees the token can rely on them.
        bus.declare_token(f"alive/{service.name}")

    def _on_sample(self, suffix: str, payload: bytes) -> None:
        self._queue.put((suffix, payload))  # Zenoh thread: no work, no Zenoh calls here

    def _on_liveliness(self, suffix: str, alive: bool) -> None:
        self._queue.put((_LIVELINESS + suffix.split("/")[-1], b"1" if alive else b""))

    def _on_impostor(self, suffix: str, zid: str | None) -> None:
        self._queue.put((_IMPOSTOR + suffix, (zid or "").encode()))

    def _impostor(self, token: str, zid: str) -> None:
        """Report a second holder of a token, once: it is never trusted (twin.bus.session)."""
        if (token, zid) in self._impostors:
            return
        self._impostors.add((token, zid))
        self.service.event(
            "impostor",
            f"session {zid or '(no zid)'} also holds {token}: an impostor, ignored",
            msgs.SEVERITY_ERROR,
        )

    def _count_foreign(self) -> None:
        """Samples the bus dropped as foreign count as rejected, with the reason."""
        total = self.bus.trust.foreign_total
        if total == self._foreign_seen:
            return
        new, self._foreign_seen = total - self._foreign_seen, total
        for _ in range(new):  # one rejection each: events at powers of two, as for others
            self.gate.reject("", InvalidMessage("foreign", self.bus.trust.last_foreign))

    def _note_error(self, text: str) -> None:
        self.counters.last_error = text

    def _evict(self, name: str) -> None:
        """Forget a lost provider's sequence trackers: its restart starts afresh, the table
        keeps room (what they counted as dropped stays counted)."""
        keys = {k for k, p in self._provider.items() if p == name}
        if name == SUPERVISOR:
            keys.add("clock")
        self.gate.forget(keys)

    def _provider_changed(self, name: str, alive: bool) -> None:
        """Note a provider's token coming or going; a loss takes effect after a grace period.

        The grace covers a provider that finished the run and left: its token may vanish
        before this service has taken the clock's stop (they arrive on different threads).
        """
        (self._up.add if alive else self._up.discard)(name)
        if not alive:
            self._evict(name)
        if not any(self._provider.get(k) == name for k in self._expected):
            return
        if not alive:
            self._leaving.setdefault(name, time.monotonic())
            return
        self._leaving.pop(name, None)
        if name in self._lost:
            self._lost.discard(name)
            self._rejoining |= {k for k in self._expected if self._provider.get(k) == name}
            self.service.event("provider-back", f"{name} is back", msgs.SEVERITY_INFO)

    def _apply_losses(self) -> None:
        """Stop waiting for providers gone for longer than LOSS_GRACE_S (not at the end)."""
        now = time.monotonic()
        for name, since in list(self._leaving.items()):
            if self._finishing:
                self._leaving.clear()
                return
            if now - since < LOSS_GRACE_S:
                continue
            del self._leaving[name]
            keys = {k for k in self._expected if self._provider.get(k) == name}
            self._lost.add(name)
            self._waited -= keys
            self.service.event(
                "provider-lost",
                f"{name} went away: not waiting for {', '.join(sorted(keys))}; "
                "using its last values",
                msgs.SEVERITY_ERROR,
            )

    # -- input handling ------------------------------------------------------------------

    def _accept(self, suffix: str, payload: bytes) -> msgs.Clock | None:
        """Validate one received payload; returns it if it is a clock message."""
        if suffix.startswith(_LIVELINESS):
            self._provider_changed(suffix[len(_LIVELINESS) :], bool(payload))
            return None
        if suffix.startswith(_IMPOSTOR):
            self._impostor(suffix[len(_IMPOSTOR) :], payload.decode())
            return None
        msg = self.gate.accept(suffix, payload, self._check_clock if suffix == "clock" else None)
        if msg is None:
            return None
        self.counters.received += 1
        if suffix == "clock":
            # Once the last tick is granted, services leaving is the end of the run, not a fault.
            self._finishing |= msg.stop
            return msg
        self._latest[suffix] = msg
        if suffix in self._rejoining:
            self._rejoining.discard(suffix)
            self._joined_at[suffix] = msg.header.tick
            self._waited.add(suffix)
        if self.lockstep and suffix in self._by_tick:
            self._by_tick[suffix][msg.header.tick] = msg
        return None

    def _check_clock(self, clock: msgs.Clock) -> None:
        """A clock must step this service's scenario: its dt_s, within a rounding error."""
        dt_s = self.run_params.dt_s
        if math.isclose(clock.dt_s, dt_s, rel_tol=1e-9):
            return
        err = InvalidMessage(
            "wrong-dt",
            f"clock dt_s {clock.dt_s!r} is not this scenario's {dt_s!r} "
            f"({self.run_params.rate_hz} Hz): refused; give this service the twin's "
            "scenario (its steps, checkpoints and tether shape follow the scenario's rate)",
        )
        if not self._wrong_dt_said:  # on the console too: a person started it by hand
            self._wrong_dt_said = True
            log.error("%s", err)
        raise err

    def _drain(self, timeout_s: float) -> list[msgs.Clock]:
        """Handle everything queued (waiting up to timeout_s for the first); return clocks."""
        clocks = []
        try:
            item = self._queue.get(timeout=timeout_s)
        except queue.Empty:
            return clocks
        while True:
            clock = self._accept(*item)
            if clock is not None:
                clocks.append(clock)
            try:
                item = self._queue.get_nowait()
            except queue.Empty:
                return clocks

    def _inputs_for(self, tick: int) -> dict[str, Message] | None:
        """Lockstep inputs for ``tick`` (stamped tick - 1), or None while some are missing."""
        if tick == self.service.first_tick:
            return {}
        chosen = {}
        for suffix in self._waited:
            if tick - 1 < self._joined_at.get(suffix, 0):
                continue  # stamped before its provider came back: the newest value stands
            msg = self._by_tick[suffix].get(tick - 1)
            if msg is None:
                return None
            chosen[suffix] = msg
        # Inputs not waited for (absent or lost providers): their newest value, if any.
        return {**self._latest, **chosen}

    def _missing(self, tick: int) -> list[str]:
        return sorted(s for s in self._waited if tick - 1 not in self._by_tick[s])

    def _waiting_on_live(self, tick: int, told: bool) -> bool:
        """Lockstep: True while a missing input's provider holds its token (keep waiting).

        A live provider is slow, not gone: on a busy machine stepping without it would make
        the run depend on the load. Its loss (token gone, or the supervisor ending a stopped
        or hung process) is what lets the step go on, on the newest older values.
        """
        slow = [s for s in self._missing(tick) if self._provider.get(s) in self._up]
        if slow and not told:
            self.service.event(
                "input-slow",
                f"tick {tick}: waiting for {', '.join(slow)} stamped {tick - 1} for more than "
                f"{self.run_params.input_timeout_s} s; its provider is alive, so the clock waits",
            )
        return bool(slow)

    def _stale_inputs(self, tick: int) -> dict[str, Message]:
        missing = self._missing(tick)
        self.counters.stale += len(missing)
        self.service.event(
            "input-timeout",
            f"tick {tick}: no {', '.join(missing)} stamped {tick - 1} after "
            f"{self.run_params.input_timeout_s} s; using the newest older ones",
        )
        return dict(self._latest)

    def _prune(self, tick: int) -> None:
        for by_tick in self._by_tick.values():
            for old in [k for k in by_tick if k < tick - 1]:
                del by_tick[old]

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
        self._drain(0.0)
        inputs = self._inputs_for(tick)
        if inputs is None:
            return False
        self._step(tick, self.run_params.dt_s, inputs, ack=False)
        self._prune(tick)
        return True

    def publish_health(self, tick: int = 0, t_s: float = 0.0) -> None:
        """Publish the counters on ``health/<name>``."""
        c = self.counters
        health = msgs.Health(
            service=self.service.name,
            received=c.received,
            dropped=self.gate.dropped,
            rejected=self.gate.rejected,
            stale=c.stale,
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
            grants.extend(self._drain(_QUEUE_POLL_S if not grants else 0.001))
            self._count_foreign()
            if self._leaving:
                self._apply_losses()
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
                    inputs = self._inputs_for(next_tick)
                    if inputs is None:
                        now = time.monotonic()
                        waiting_since = waiting_since or now
                        if now - waiting_since < self.run_params.input_timeout_s:
                            break
                        if self._waiting_on_live(next_tick, slow_told):
                            slow_told = True
                            break
                        inputs = self._stale_inputs(next_tick)
                    waiting_since, slow_told = None, False
                else:
                    # Real time: the newest inputs; a service that fell behind jumps ahead,
                    # and one just started makes its initial step at the newest grant.
                    if next_tick == self.service.first_tick:
                        self.service.first_tick = max(next_tick, grants[-1].tick)
                    next_tick = max(next_tick, grants[-1].tick)
                    grants[:] = grants[-1:]
                    grant = grants[0]
                    inputs = dict(self._latest)
                    t_s = next_tick * dt_s
                    self.counters.stale += sum(
                        t_s - m.header.sim_time_s > STALE_S for m in inputs.values()
                    )
                done = next_tick == grant.tick
                self._step(next_tick, dt_s, inputs, ack=done and self.lockstep)
                if self.lockstep:
                    self._prune(next_tick)
                next_tick += 1
                if done:
                    grants.pop(0)
                    finished = grant.stop
            if time.monotonic() >= next_health:
                self.publish_health(max(next_tick - 1, 0), max(next_tick - 1, 0) * dt_s)
                next_health = time.monotonic() + self.run_params.health_period_s
        if self.watchdog:
            self.watchdog.stop()
        self._count_foreign()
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
