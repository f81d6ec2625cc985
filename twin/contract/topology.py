"""The twin's topology, stated once: every key, its message, who publishes it, who reads it.

Pure data and small functions, importing nothing: the provider kit carries this very file
(``kit/src/tethertwin_msgs/topology.py``, copied by ``scripts/gen_msgs.py``, a test keeps them
equal). Everything else derives from it: each service's ``inputs`` and ``outputs`` (from
:data:`PROVIDES` and :data:`READS`), the ACL of :mod:`twin.commands.secure`, the kit's
``PROVIDES`` and ``READS``; a test checks the README's key table against :data:`ROUTES`.

A key is a suffix under ``tethertwin/<twin-id>/``; ``<service>`` stands for one key chunk,
a service's name. Besides the named services, a route's publisher or readers may be a group
(:data:`EVERY_SERVICE`, :data:`EACH_SERVICE`, :data:`EACH_SIMULATED`, :data:`ANY`). The
recorder reads every key and is named nowhere.
"""

from __future__ import annotations

from typing import NamedTuple

SERVICES = ("disturbance", "winch", "uav", "planner")
"""The simulated services, in the order they are started."""
SUPERVISOR = "supervisor"
EVERY_SERVICE = "every service"
EACH_SERVICE = "each service"
EACH_SIMULATED = "each simulated service"
ANY = "any"


class Route(NamedTuple):
    """One key: its message type's name, its publisher, its readers (the recorder aside)."""

    key: str
    message: str
    publisher: str
    readers: tuple[str, ...]


ROUTES: tuple[Route, ...] = (
    Route("clock", "Clock", SUPERVISOR, (EVERY_SERVICE,)),
    Route("ack/<service>", "Ack", EACH_SERVICE, (SUPERVISOR,)),
    Route("usv/state", "UsvState", "disturbance", ("winch", "planner")),
    Route("env/wind", "WindState", "disturbance", ("uav", "winch")),
    Route("winch/state", "WinchState", "winch", ()),
    Route("tether/state", "TetherState", "winch", ("uav",)),
    Route("uav/state", "UavState", "uav", ("winch", "planner")),
    Route("power/state", "PowerState", "uav", ()),
    Route("planner/reference", "PlannerReference", "planner", ()),
    Route("winch/command", "WinchCommand", "planner", ("winch",)),
    Route("uav/setpoint", "UavSetpoint", "planner", ("uav",)),
    Route("health/<service>", "Health", EACH_SERVICE, (SUPERVISOR,)),
    Route("state/<service>", "Checkpoint", EACH_SIMULATED, (SUPERVISOR,)),
    Route("events", "Event", ANY, (SUPERVISOR,)),
)
"""Every key of a twin (liveliness tokens ``alive/<service>``, held by each service and
watched by the supervisor, are no key: they carry no message)."""
OPTIONAL: dict[str, str] = {"power/state": "only with the scenario's [tether.power] on"}
"""Data keys a service publishes only when a scenario option asks for them: a device that
never does is no less conformant (``twin check``)."""


def provides(service: str) -> tuple[str, ...]:
    """The data keys ``service`` publishes (besides health, events, acks and checkpoints)."""
    return tuple(r.key for r in ROUTES if r.publisher == service)


def reads(service: str) -> tuple[str, ...]:
    """The data keys ``service`` reads (a lockstep step k waits for them stamped k - 1)."""
    return tuple(r.key for r in ROUTES if service in r.readers and r.publisher in SERVICES)


def key_pattern(key: str) -> str:
    """A route's key as a Zenoh key expression: ``<service>`` becomes ``*``."""
    return key.replace("<service>", "*")


PROVIDES: dict[str, tuple[str, ...]] = {s: provides(s) for s in SERVICES}
"""The data keys each simulated service publishes."""
READS: dict[str, tuple[str, ...]] = {s: reads(s) for s in SERVICES}
"""The data keys each simulated service reads."""
MESSAGES: dict[str, str] = {key_pattern(r.key): r.message for r in ROUTES}
"""Key pattern (``*`` for a service's name) -> the name of its message type."""
VIEWS: dict[str, str] = {"foxglove": "alive/foxglove", "viewer": "alive/viewer"}
"""The views a launch may start (they only read): name -> the liveliness token each declares
once it serves."""
