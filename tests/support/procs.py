"""A twin's processes, for tests that run twins: finding them, asking a stuck one where it is."""

from __future__ import annotations

import contextlib
import os
import time
from pathlib import Path

from twin.bus.lifecycle import STACKS_SIGNAL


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
    (:data:`twin.bus.lifecycle.STACKS_SIGNAL`) and give it ``wait_s`` to write them."""
    with contextlib.suppress(ProcessLookupError):  # it may end just now
        os.kill(pid, STACKS_SIGNAL)
    time.sleep(wait_s)
