"""The supervisor's own judgement of what reaches it (issue 10, defect 3).

Pinning (twin/bus/session.py) keeps strangers out; these are messages from a service's own session
(its certificate, its token) that still lie in their payload. They go through the same
``Supervisor`` code as in a run, fed from its queue without a bus.
"""

from __future__ import annotations

import io

from rich.console import Console

from twin.contract import msgs, scenario
from twin.coordinator.options import LaunchOptions
from twin.coordinator.supervisor import Supervisor


def _supervisor() -> Supervisor:
    sc = scenario.load("calm")
    return Supervisor(sc, LaunchOptions(record=None), Console(file=io.StringIO()))


def _health(service: str, published: int, tension_b_max_n: float) -> bytes:
    h = msgs.Health(service=service, published=published)
    h.header.source = "uav"
    h.stats["tension_b_max_n"] = tension_b_max_n
    return h.SerializeToString()


def test_health_counts_for_the_service_of_its_key_not_the_payload() -> None:
    sup = _supervisor()
    sup._observed.put(("health/uav", _health("winch", 1, 1.0)))  # the uav posing as the winch
    sup._observed.put(("health/uav", _health("uav", 5, 0.0)))
    sup._observed.put(("health/nobody", _health("nobody", 1, 0.0)))
    sup._take_observed()
    assert set(sup.run_record.health) == {"uav"}
    assert sup.run_record.health["uav"].published == 5
    assert sup.run_record.rejected == {
        "names another service than its key": 1,
        "unknown service": 1,
    }


def test_an_event_posing_as_the_supervisor_is_refused() -> None:
    sup = _supervisor()
    fake = msgs.Event(kind="service-lost", service="winch", text="x")
    fake.header.source = "supervisor"
    sup._observed.put(("events", fake.SerializeToString()))
    sup._take_observed()
    assert sup.run_record.rejected == {"event posing as the supervisor's": 1}
    assert "service-lost" not in sup.run_record.events


def test_the_clock_books_refuse_what_was_not_granted() -> None:
    from twin.coordinator.clock import Grants

    clock = Grants(scenario.load("calm").run)
    assert clock.abort_tick() == 0  # no clock sent: the stop goes at tick 0
    clock.start(["winch", "uav"])
    first = clock.message(5, stop=False)
    clock.granted = 5
    assert (first.tick, first.header.seq, clock.sent) == (5, 0, 1)
    assert clock.take("planner", 3) == "ack from a service not clocked"
    assert clock.take("winch", 6) == "ack beyond the grant"
    assert clock.take("winch", 5) is None and clock.take("winch", 2) is None  # never back
    assert clock.late(5) == ["uav"] and clock.done(5) == -1
    clock.clocked.discard("uav")  # lost: no longer waited for
    assert clock.late(5) == [] and clock.done(5) == 5
    clock.admit("uav")  # back, from the newest grant
    assert clock.acked["uav"] == 5 and clock.abort_tick() == 6
    assert clock.message(6, stop=True).header.seq == 1 and clock.stop_sent
