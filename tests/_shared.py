"""What module-scoped fixtures need to share one launched twin between several tests: a busy
machine, a router on a free port and a twin id of their own (the conftest fixtures of the
same names are per test)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh
from conftest import BURNER_MAX_S, BURNERS_PER_CORE, WORKERS

from twin.burners import burners
from twin.bus import Bus, loopback_endpoint, start_router


def new_twin_id(prefix: str = "test") -> str:
    """A twin id no other test (or xdist worker) uses."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


@contextmanager
def busy_machine() -> Iterator[int]:
    """The conftest ``busy_machine`` for a module fixture: yields the number of burners."""
    with burners(BURNERS_PER_CORE / WORKERS, BURNER_MAX_S) as n:
        yield n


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
