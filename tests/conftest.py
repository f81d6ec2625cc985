"""Shared fixtures: real Zenoh on loopback (random free ports, multicast off, no mocks)."""

from __future__ import annotations

import os
import time
import uuid
from collections.abc import Callable, Iterator

import pytest
import zenoh

from twin.burners import burners
from twin.bus import Bus, BusConfig, loopback_endpoint, start_router

WaitUntil = Callable[..., bool]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """For pytest-xdist's ``--dist loadgroup``: a module's tests that read a module-scoped
    fixture (one launched twin, read by several tests) go to one worker, so that run is made
    once; every other test goes to whichever worker is free."""
    for item in items:
        info = getattr(item, "_fixtureinfo", None)
        defs = info.name2fixturedefs.values() if info is not None else ()
        if any(d and d[-1].scope == "module" for d in defs):
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))


@pytest.fixture
def twin_id() -> str:
    """A twin id unique to the test, so tests never see each other's keys."""
    return f"test-{uuid.uuid4().hex[:8]}"


@pytest.fixture
def router(twin_id: str) -> Iterator[tuple[Bus, str]]:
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


@pytest.fixture
def client(router: tuple[Bus, str], twin_id: str) -> Iterator[Callable[[], Bus]]:
    """Factory of client buses connected to ``router``; all are closed at teardown."""
    _, endpoint = router
    opened: list[Bus] = []

    def make() -> Bus:
        bus = Bus(BusConfig(twin_id=twin_id, mode="client", connect=[endpoint]))
        opened.append(bus)
        return bus

    try:
        yield make
    finally:
        for bus in reversed(opened):
            bus.close()


def _wait_until(cond: Callable[[], bool], timeout_s: float = 2.0, poll_s: float = 0.005) -> bool:
    deadline = time.monotonic() + timeout_s
    while not cond():
        if time.monotonic() >= deadline:
            return cond()
        time.sleep(poll_s)
    return True


@pytest.fixture
def wait_until() -> WaitUntil:
    """``wait_until(cond, timeout_s=2.0, poll_s=0.005) -> bool``: poll ``cond`` until true."""
    return _wait_until


# -- a busy machine --------------------------------------------------------------------------

#: Burners per core for :func:`busy_machine`: 1 keeps every core busy beside the twin (a load
#: average of about the cores plus the twin); bench/bench_load.py measures 2 and 4 per core.
BURNERS_PER_CORE = int(os.environ.get("TETHERTWIN_BURNERS_PER_CORE", "1"))
#: pytest-xdist workers running tests side by side (1 without xdist): they share the burners,
#: so the machine carries BURNERS_PER_CORE per core however many workers there are.
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
#: A burner exits by itself after this long (wall s), should its fixture never stop it.
BURNER_MAX_S = 900.0


@pytest.fixture
def busy_machine() -> Iterator[int]:
    """Keep every core busy while the test runs: yields the number of CPU burners.

    Burners are plain busy loops at normal priority, so the twin competes for the CPU as it
    would beside a compiler. Each exits when the fixture stops it, when pytest dies, or after
    BURNER_MAX_S. TETHERTWIN_BURNERS_PER_CORE=0 turns them off. Under pytest-xdist each
    worker runs its share, at least one burner.
    """
    with burners(BURNERS_PER_CORE / WORKERS, BURNER_MAX_S) as n:
        yield n
