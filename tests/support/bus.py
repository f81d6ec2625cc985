"""The bus for tests: a twin id of its own, a router on a free port, a client of a launcher's
router; for the conftest fixtures of the same names (per test) and for module-scoped
fixtures that share one launched twin between several tests."""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from twin.bus.config import BusConfig
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import Bus, start_router


def new_twin_id(prefix: str = "test") -> str:
    """A twin id no other test (or xdist worker) uses."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


@contextmanager
def free_router(twin_id: str) -> Iterator[tuple[Bus, str]]:
    """An embedded router on a free loopback port: yields (router bus, its endpoint)."""
    for attempt in range(3):
        endpoint = loopback_endpoint()
        try:
            bus = start_router([endpoint], twin_id=twin_id)
            break
        except zenoh.ZError:  # the free port was taken between probing and binding
            if attempt == 2:
                raise
    try:
        yield bus, endpoint
    finally:
        bus.close()


def connect_when_up(endpoint: str, twin_id: str, timeout_s: float = 30.0) -> Bus:
    """A client of a router that may not be listening yet (a launcher starting up)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return Bus(BusConfig(twin_id=twin_id, connect=[endpoint]))
        except zenoh.ZError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)
