"""CPU burners: a busy machine on demand, for the tests' busy tier and bench/bench_load.py.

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
