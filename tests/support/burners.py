"""CPU burners: a busy machine on demand, for the tests' busy tier (the ``busy_machine``
fixture) and bench/bench_load.py.

A burner is a plain busy loop at normal priority in its own process, so the twin competes
for the CPU as it would beside a compiler. Each exits when stopped, when its parent dies, or
after ``max_s`` of wall time, so none outlives what started it.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from collections.abc import Iterator

#: Burners per core for :func:`busy_machine`: 1 keeps every core busy beside the twin (a load
#: average of about the cores plus the twin); bench/bench_load.py measures 2 and 4 per core.
BURNERS_PER_CORE = int(os.environ.get("TETHERTWIN_BURNERS_PER_CORE", "1"))
#: pytest-xdist workers running tests side by side (1 without xdist): they share the burners,
#: so the machine carries BURNERS_PER_CORE per core however many workers there are.
WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
#: A burner exits by itself after this long (wall s), should its fixture never stop it.
BURNER_MAX_S = 900.0

_BURNER = """
import os, sys, time
parent, end = os.getppid(), time.monotonic() + float(sys.argv[1])
while time.monotonic() < end and os.getppid() == parent:
    for _ in range(200_000):
        pass
"""


@contextlib.contextmanager
def burners(per_core: float, max_s: float = 900.0) -> Iterator[int]:
    """Keep every core busy with ``per_core`` burners per core (at least one burner when it
    is above 0: a fraction serves processes that share the cores); yields their number."""
    n = max(1, round(per_core * (os.cpu_count() or 1))) if per_core > 0 else 0
    procs = [
        subprocess.Popen([sys.executable, "-c", _BURNER, repr(max_s)], stdin=subprocess.DEVNULL)
        for _ in range(n)
    ]
    try:
        yield n
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


@contextlib.contextmanager
def busy_machine() -> Iterator[int]:
    """The tests' busy tier: BURNERS_PER_CORE burners per core (TETHERTWIN_BURNERS_PER_CORE,
    0 turns them off) shared by the xdist workers, each running its share, at least one
    burner; yields their number."""
    with burners(BURNERS_PER_CORE / WORKERS, BURNER_MAX_S) as n:
        yield n
