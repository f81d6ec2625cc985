"""Shared fixtures: real Zenoh on loopback (random free ports, multicast off, no mocks)."""

from __future__ import annotations

import compileall
import faulthandler
import os
import tempfile
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.support import burners
from tests.support.bus import free_router, new_twin_id
from tests.support.chromium import CHROMIUM
from tests.support.paths import ROOT
from twin.bus.config import BusConfig
from twin.bus.session import Bus
from twin.physics import warm

WaitUntil = Callable[..., bool]


def pytest_configure(config: pytest.Config) -> None:
    """Byte-compile the package once: the suite starts several hundred Python processes, and
    with PYTHONDONTWRITEBYTECODE set (as on CI machines) each would compile it from source
    again (~0.1 s of CPU a start). Likewise the models' numba kernels (``twin.physics.warm``):
    on a fresh clone each service process of the first twins would compile them (~3.5 s of
    CPU) at once; compiled here, in the first process, they are on disk for every other."""
    compileall.compile_dir(ROOT / "twin", quiet=1)
    warm.warm_up()
    config.addinivalue_line(
        "markers", "needs_chromium: a screenshot test (tests/support/chromium.py)"
    )


def pytest_runtest_setup(item: pytest.Item) -> None:
    """A screenshot test without Chromium is skipped, saying why; in CI (``CI`` true), where
    .ci/run installs it, that is a failure: a skip there passed silently on every submission."""
    if CHROMIUM is None and item.get_closest_marker("needs_chromium"):
        why = "headless Chromium is not installed (apt-get install chromium)"
        if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
            pytest.fail(f"{why}, in CI: .ci/run installs it", pytrace=False)
        pytest.skip(why)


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


#: A test still running this long after its pytest-timeout is stuck where that timeout's
#: signal cannot reach (a C library's endless loop holding the GIL; seen once, in MoorDyn's
#: Serialize): faulthandler's own C thread then writes every thread's stack to HANG_DIR and
#: ends the worker, so the run fails with them instead of stalling until CI gives up.
NATIVE_HANG_MARGIN_S = 60.0
HANG_DIR = Path(tempfile.gettempdir()) / "tethertwin-hangs"


def _timeout_s(item: pytest.Item) -> float:
    """The test's pytest-timeout as pytest-timeout takes it (0: none): its marker's, else
    ``--timeout``, else PYTEST_TIMEOUT, else the ini's."""
    marker = item.get_closest_marker("timeout")
    if marker and (marker.args or "timeout" in marker.kwargs):
        value = marker.args[0] if marker.args else marker.kwargs["timeout"]
    elif (option := item.config.getoption("timeout", None)) is not None:
        value = option
    else:
        value = os.environ.get("PYTEST_TIMEOUT") or item.config.getini("timeout") or 0
    return float(value or 0)


_hang_log = None


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None):
    global _hang_log
    limit = _timeout_s(item) + NATIVE_HANG_MARGIN_S
    if limit > NATIVE_HANG_MARGIN_S:
        if _hang_log is None:
            HANG_DIR.mkdir(exist_ok=True)
            _hang_log = open(HANG_DIR / f"{os.getpid()}.txt", "w")
        _hang_log.seek(0)
        _hang_log.truncate()
        _hang_log.write(f"{item.nodeid}: still running after {limit:.0f} s\n")
        _hang_log.flush()
        faulthandler.dump_traceback_later(limit, exit=True, file=_hang_log)
    try:
        yield
    finally:
        faulthandler.cancel_dump_traceback_later()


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
    (:func:`tests.support.burners.busy_machine`)."""
    with burners.busy_machine() as n:
        yield n
