"""The in-process runner: the twin's services stepping in one process, without a bus.

Each service runs in its own :class:`twin.service.runner.ServiceRunner`, exactly as in a process of
the distributed twin, on a :class:`LocalBus` instead of Zenoh: a put serialises the message
and hands the bytes to every subscriber of its key, whose runner decodes, validates and
sequence-checks them as it would off the network. Lockstep order is the same: each service
steps tick k on the inputs stamped k - 1. So every data payload (every key but ``clock``,
``ack/*``, ``health/*`` and ``events``) is the same, byte for byte, as a distributed lockstep
run with the same scenario and seed; what differs is only what a bus adds (no clock or acks,
health once at the end, no liveliness).

By default (``encode=False``) a put hands the message object itself to the subscribers, which
check it as they would a decoded one (``validate.checked``, once for all its readers; the
sequence per reader). Protobuf's doubles, strings and repeated fields round-trip exactly, so
the readers see the same values and every payload stays the same (``bench/payload_digests.py``,
``tests/test_inproc.py``), without ~40-90 us a tick of serialising and parsing. A tap still
gets the serialised bytes. ``encode=True`` serialises and decodes every message, as the
distributed twin does.

It is the engine of campaigns (``twin campaign``) and of fast deterministic tests.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from google.protobuf.message import Message

from twin.bus.publisher import serialise
from twin.contract import msgs, scenario, topology
from twin.contract.msgs import message_type_for
from twin.contract.validate import Handed
from twin.coordinator.summary import RunRecord, report
from twin.service.runner import ServiceRunner, checkpoint_ticks
from twin.services.disturbance import Disturbance
from twin.services.planner import Planner
from twin.services.uav import Uav
from twin.services.winch import Winch

SERVICE_CLASSES = {cls.name: cls for cls in (Disturbance, Winch, Uav, Planner)}
"""The simulated services by name (the order of ``topology.SERVICES``)."""
Tap = Callable[[str, bytes], None]
"""Called with (key suffix, payload) of every message put, in the order put."""


class _NoTrust:
    """One process has no strangers: nothing is ever dropped as foreign."""

    foreign_total = 0
    last_foreign = ""


class _LocalPublisher:
    def __init__(self, bus: LocalBus, suffix: str) -> None:
        self._bus, self.suffix = bus, suffix

    def put(self, msg: Message | bytes) -> None:
        """Deliver to the key's subscribers: serialised as the Zenoh publisher does, or (the
        bus's ``encode`` off) the message itself, its type checked as a serialisation would."""
        bus = self._bus
        if bus.encode or not isinstance(msg, Message):
            bus.deliver(self.suffix, serialise(self.suffix, msg))
            return
        expected = message_type_for(self.suffix)
        if expected is not None and not isinstance(msg, expected):
            serialise(self.suffix, msg)  # raises its TypeError, naming both types
        bus.hand_over(self.suffix, msg)


class LocalBus:
    """The part of :class:`twin.bus.session.Bus` a :class:`ServiceRunner` uses, in one process.

    Subscriptions are by exact key suffix. Liveliness and impostors do not exist here:
    every provider is in this process for the whole run.
    """

    trust = _NoTrust()

    def __init__(self, tap: Tap | None = None, encode: bool = True) -> None:
        self._subscribers: dict[str, list[Callable[[str, bytes], None]]] = {}
        self._tap = tap
        self.encode = encode
        """Whether subscribers get bytes (as off a network) or the message objects put."""

    def publisher(self, suffix: str, *, express: bool = False) -> _LocalPublisher:
        """A publisher on ``suffix`` (``express`` means nothing without a network)."""
        return _LocalPublisher(self, suffix)

    def subscribe(self, suffix: str, callback: Callable[[str, bytes], None]) -> None:
        """Deliver every payload put on ``suffix`` to ``callback(suffix, payload)``."""
        self._subscribers.setdefault(suffix, []).append(callback)

    def deliver(self, suffix: str, payload: bytes) -> None:
        """One message put on ``suffix``: to the tap, then to each subscriber."""
        if self._tap is not None:
            self._tap(suffix, payload)
        for callback in self._subscribers.get(suffix, ()):
            callback(suffix, payload)

    def hand_over(self, suffix: str, msg: Message) -> None:
        """One message put on ``suffix``, unserialised: to the tap as bytes, then to each
        subscriber as one :class:`Handed` (checked once for all of them; none may change the
        message: they share it)."""
        if self._tap is not None:
            self._tap(suffix, serialise(suffix, msg))
        handed = Handed(msg)
        for callback in self._subscribers.get(suffix, ()):
            callback(suffix, handed)

    def watch_liveliness(self, pattern: str, callback: Callable[[str, bool], None]) -> None:
        """No tokens come or go in one process."""

    def watch_impostors(self, callback: Callable[[str, str | None], None]) -> None:
        """No second session can hold a token here."""

    def declare_token(self, suffix: str) -> None:
        """Nobody is there to see a token."""


@dataclass
class InprocResult:
    """An in-process run: the summary (``twin.coordinator.summary.report``, plus the launch's run
    fields), and its wall time (s)."""

    summary: dict[str, object]
    wall_s: float


def _as(cls: type[Message], payload: bytes | Handed) -> Message:
    """``payload`` as a ``cls``: parsed from bytes, or the message handed over."""
    return cls.FromString(payload) if isinstance(payload, bytes) else payload.msg


class StepStuck(RuntimeError):
    """A service could not step a tick: its inputs never came (a model that failed)."""


def run(sc: scenario.Scenario, tap: Tap | None = None, encode: bool = False) -> InprocResult:
    """Run ``sc`` in lockstep in this process, ticks 0..N; ``tap`` sees every payload.

    ``encode``: every message serialised and decoded between the services, as on the bus
    (else handed over as objects: the same payloads). The scenario's clock mode is ignored:
    one process has no wall clock to follow.
    """
    started = time.perf_counter()
    record = RunRecord(dt_s=sc.run.dt_s)

    def observe(suffix: str, payload: bytes | Handed) -> None:
        if suffix == "events":
            record.add_event(_as(msgs.Event, payload).kind)
        elif suffix.startswith("health/"):
            record.health[suffix.removeprefix("health/")] = _as(msgs.Health, payload)

    bus = LocalBus(tap, encode=encode)
    for suffix in ("events", *(f"health/{name}" for name in topology.SERVICES)):
        bus.subscribe(suffix, observe)
    run_params = sc.with_run(clock="lockstep").run
    every = checkpoint_ticks(sc)
    runners = [
        ServiceRunner(SERVICE_CLASSES[name](sc), bus, run_params, checkpoint_every=every)
        for name in topology.SERVICES
    ]
    n = run_params.ticks
    for tick in range(n + 1):
        for runner in runners:
            if not runner.step_ready(tick):
                # Name the step that failed upstream, not only who starved on it.
                failed = [
                    f"{r.service.name} {r.counters.last_error}"
                    for r in runners
                    if r.counters.last_error
                ]
                cause = f" ({'; '.join(failed)})" if failed else ""
                raise StepStuck(f"{runner.service.name}: inputs of tick {tick} missing{cause}")
    for runner in runners:
        runner.publish_health(n, n * run_params.dt_s)
    record.ticks = n
    wall_s = time.perf_counter() - started
    summary = report(record)
    summary.update(
        scenario=sc.name,
        seed=sc.run.seed,
        mode="inproc",
        wall_time_s=wall_s,
        real_time_factor=n * run_params.dt_s / wall_s if wall_s > 0 else None,
    )
    return InprocResult(summary=summary, wall_s=wall_s)
