"""Endpoints on this machine: free loopback ports, and the endpoint file a launcher writes
(``<twin-id>.endpoint``) for providers and tools. Where that file is and how it is read is
:mod:`twin.bus.lifecycle`, which the provider kit shares."""

from __future__ import annotations

import os
import socket
from pathlib import Path

from twin.bus.keys import check_twin_id
from twin.bus.lifecycle import endpoint_file, read_endpoint


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    """``tcp/127.0.0.1:<port>``, on a free port when ``port`` is None."""
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


def write_endpoint(twin_id: str, endpoint: str) -> Path:
    """Publish ``endpoint`` as twin ``twin_id``'s (atomically: readers never see half)."""
    path = endpoint_file(check_twin_id(twin_id))
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(endpoint + "\n")
    tmp.replace(path)
    return path


def remove_endpoint(twin_id: str, endpoint: str) -> None:
    """Remove the endpoint file if it still names ``endpoint`` (not a newer launcher's)."""
    if read_endpoint(check_twin_id(twin_id)) == endpoint:
        endpoint_file(twin_id).unlink(missing_ok=True)
