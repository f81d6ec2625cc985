"""The supervisor's own judgement of what reaches it (issue 10, defect 3).

Pinning (twin/runtime/bus.py) keeps strangers out; these are messages from a service's own session
(its certificate, its token) that still lie in their payload. They go through the same
``Supervisor`` code as in a run, fed from its queue without a bus.
"""

from __future__ import annotations

import io

from rich.console import Console

from twin import msgs
from twin.runtime import scenario
from twin.runtime.supervisor import LaunchOptions, Supervisor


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
