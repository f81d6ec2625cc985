"""tethertwin-msgs: the twin's wire contract for a device project, without the twin.

``tethertwin_pb2`` is generated from ``schemas/tethertwin.proto`` (the same file as the twin's
``twin/contract/msgs/tethertwin_pb2.py``; a test keeps them equal). :data:`KEYS` maps each key
suffix (under ``tethertwin/<twin-id>/``) to its message class, :data:`PROVIDES` the keys of each
service and :data:`READS` its inputs, all from :mod:`tethertwin_msgs.topology` (a copy of the
twin's ``twin/contract/topology.py``, kept equal by ``scripts/gen_msgs.py`` and a test).
:mod:`tethertwin_msgs.provider` is the runtime every template in ``examples/`` uses (finding
the twin, the clock protocol, coming back), on :mod:`tethertwin_msgs.lifecycle` (the endpoint
file, stopping on a signal: a copy of the twin's ``twin/bus/lifecycle.py``, kept equal the
same way).
Depends on ``protobuf`` and ``eclipse-zenoh`` only.
"""

from __future__ import annotations

from tethertwin_msgs import tethertwin_pb2, topology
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
    "topology",
]

#: Key suffix -> message class (``*``: one chunk, the service's name).
KEYS = {key: getattr(tethertwin_pb2, name) for key, name in topology.MESSAGES.items()}

#: The data keys each service publishes (the twin's ``twin.contract.topology.PROVIDES``).
PROVIDES = topology.PROVIDES

#: The data keys each service reads (a lockstep step k waits for them stamped k - 1).
READS = topology.READS
