"""tethertwin-msgs: the twin's wire contract for a device project, without the twin.

``tethertwin_pb2`` is generated from ``schemas/tethertwin.proto`` (the same file as the twin's
``twin/msgs/tethertwin_pb2.py``; a test keeps them equal). :data:`KEYS` maps each key suffix
(under ``tethertwin/<twin-id>/``) to its message class, :data:`PROVIDES` the keys of each
service and :data:`READS` its inputs; :mod:`tethertwin_msgs.provider` is the runtime every
template in ``examples/`` uses (finding the twin, the clock protocol, coming back).
Depends on ``protobuf`` and ``eclipse-zenoh`` only.
"""

from __future__ import annotations

from tethertwin_msgs import tethertwin_pb2
from tethertwin_msgs.tethertwin_pb2 import (
    Ack,
    Checkpoint,
    Clock,
    Event,
    Header,
    Health,
    PlannerReference,
    TetherState,
    UavSetpoint,
    UavState,
    UsvState,
    Vector3,
    WinchCommand,
    WinchState,
    WindState,
)

__all__ = [
    "KEYS",
    "PROVIDES",
    "READS",
    "Ack",
    "Checkpoint",
    "Clock",
    "Event",
    "Header",
    "Health",
    "PlannerReference",
    "TetherState",
    "UavSetpoint",
    "UavState",
    "UsvState",
    "Vector3",
    "WinchCommand",
    "WinchState",
    "WindState",
    "tethertwin_pb2",
]

#: Key suffix -> message class (``*``: one chunk, the service's name).
KEYS = {
    "clock": Clock,
    "ack/*": Ack,
    "usv/state": UsvState,
    "env/wind": WindState,
    "winch/command": WinchCommand,
    "winch/state": WinchState,
    "tether/state": TetherState,
    "uav/state": UavState,
    "uav/setpoint": UavSetpoint,
    "planner/reference": PlannerReference,
    "health/*": Health,
    "state/*": Checkpoint,
    "events": Event,
}

#: The data keys each service publishes (the twin's ``twin.scenario.PROVIDES``).
PROVIDES = {
    "disturbance": ("usv/state", "env/wind"),
    "winch": ("winch/state", "tether/state"),
    "uav": ("uav/state",),
    "planner": ("planner/reference", "winch/command", "uav/setpoint"),
}

#: The data keys each service reads (a lockstep step k waits for them stamped k - 1).
READS = {
    "disturbance": (),
    "winch": ("winch/command", "uav/state", "usv/state", "env/wind"),
    "uav": ("uav/setpoint", "tether/state", "env/wind"),
    "planner": ("usv/state", "uav/state"),
}
