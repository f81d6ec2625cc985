"""Helpers for tests that run twins: joining a launcher's router, finding its processes."""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

import zenoh

from twin.bus.config import BusConfig
from twin.bus.process import STACKS_SIGNAL
from twin.bus.session import Bus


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


def pids_matching(*needles: str) -> list[int]:
    """PIDs whose command line contains every needle."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if all(any(n.encode() in part for part in cmdline) for n in needles):
            found.append(int(entry.name))
    return found


def ask_for_stacks(pid: int, wait_s: float = 2.0) -> None:
    """Have a twin process that does not stop print its threads' stacks to its stderr
    (:data:`twin.bus.process.STACKS_SIGNAL`) and give it ``wait_s`` to write them."""
    with contextlib.suppress(ProcessLookupError):  # it may end just now
        os.kill(pid, STACKS_SIGNAL)
    time.sleep(wait_s)
