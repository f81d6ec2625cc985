"""Helpers for tests that join a launcher's router."""

from __future__ import annotations

import time

import zenoh

from twin.bus import Bus, BusConfig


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
