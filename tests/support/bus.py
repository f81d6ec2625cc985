"""A busy machine, a router on a free port and a twin id of its own: for the conftest
fixtures of the same names (per test) and for module-scoped fixtures that share one
launched twin between several tests."""

from __future__ import annotations

import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager

import zenoh

from twin.burners import burners
from twin.bus.endpoints import loopback_endpoint
from twin.bus.session import Bus, start_router

#: Burners per core for :func:`busy_machine`: 1 keeps every core busy beside the twin (a load
#: average of about the cores plus the twin); bench/bench_load.py measures 2 and 4 per core.
BURNERS_PER_CORE = int(os.environ.get("TETHERTWIN_BURNERS_PER_CORE", "1"))
#: pytest-xdist workers running tests side by side (1 without xdist): they share the burners,
#: so the machine carries BURNERS_PER_CORE per core however many workers there are.
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
#: A burner exits by itself after this long (wall s), should its fixture never stop it.
BURNER_MAX_S = 900.0


def new_twin_id(prefix: str = "test") -> str:
    """A twin id no other test (or xdist worker) uses."""
    return f"{prefix}-{uuid.uuid4().hex[:8]}"


@contextmanager
def busy_machine() -> Iterator[int]:
    """Keep every core busy: yields the number of CPU burners.

    Burners are plain busy loops at normal priority, so the twin competes for the CPU as it
    would beside a compiler. Each exits when stopped, when pytest dies, or after
    BURNER_MAX_S. TETHERTWIN_BURNERS_PER_CORE=0 turns them off. Under pytest-xdist each
    worker runs its share, at least one burner.
    """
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
