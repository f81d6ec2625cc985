"""Shared fixtures: real Zenoh on loopback (random free ports, multicast off, no mocks)."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import _shared
import pytest
from _shared import free_router, new_twin_id

from twin.runtime.bus import Bus, BusConfig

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
    return new_twin_id()


@pytest.fixture
def router(twin_id: str) -> Iterator[tuple[Bus, str]]:
    """An embedded router on a free loopback port: yields (router bus, its endpoint)."""
    with free_router(twin_id) as router:
        yield router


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


@pytest.fixture
def busy_machine() -> Iterator[int]:
    """Keep every core busy while the test runs: yields the number of CPU burners
    (:func:`_shared.busy_machine`)."""
    with _shared.busy_machine() as n:
        yield n
