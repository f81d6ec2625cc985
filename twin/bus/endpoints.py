"""Finding the twin: free loopback ports, the default endpoint, and the endpoint file a
launcher writes (``$TETHERTWIN_RUNTIME_DIR/<twin-id>.endpoint``) for providers and tools."""

from __future__ import annotations

import os
import socket
import tempfile
from pathlib import Path

from twin.bus.keys import ROOT, check_twin_id


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def loopback_endpoint(port: int | None = None) -> str:
    """``tcp/127.0.0.1:<port>``, on a free port when ``port`` is None."""
    return f"tcp/127.0.0.1:{free_port() if port is None else port}"


# -- finding the twin: the default endpoint and the endpoint file ---------------------------

DEFAULT_PORT = 7447
"""Zenoh's usual port: the launcher's router listens on it when it is free."""
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
ENDPOINT_DIR_ENV = "TETHERTWIN_RUNTIME_DIR"
"""Overrides where endpoint files live (tests, several users sharing a directory)."""


def endpoint_dir() -> Path:
    """Where a launcher writes the endpoint of each twin it hosts.

    ``$TETHERTWIN_RUNTIME_DIR``, else ``$XDG_RUNTIME_DIR/tethertwin``, else
    ``<tmp>/tethertwin-<uid>`` (per user). The same rule is in the provider kit
    (``kit/src/tethertwin_msgs/provider.py``), which must not import the twin.
    """
    if os.environ.get(ENDPOINT_DIR_ENV):
        return Path(os.environ[ENDPOINT_DIR_ENV])
    if os.environ.get("XDG_RUNTIME_DIR"):
        return Path(os.environ["XDG_RUNTIME_DIR"]) / ROOT
    return Path(tempfile.gettempdir()) / f"{ROOT}-{os.getuid()}"


def endpoint_file(twin_id: str) -> Path:
    """The file holding the router endpoint of twin ``twin_id`` (one line)."""
    return endpoint_dir() / f"{check_twin_id(twin_id)}.endpoint"


def write_endpoint(twin_id: str, endpoint: str) -> Path:
    """Publish ``endpoint`` as twin ``twin_id``'s (atomically: readers never see half)."""
    path = endpoint_file(twin_id)
    path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}")
    tmp.write_text(endpoint + "\n")
    tmp.replace(path)
    return path


def remove_endpoint(twin_id: str, endpoint: str) -> None:
    """Remove the endpoint file if it still names ``endpoint`` (not a newer launcher's)."""
    if read_endpoint(twin_id) == endpoint:
        endpoint_file(twin_id).unlink(missing_ok=True)


def read_endpoint(twin_id: str) -> str | None:
    """The endpoint a launcher wrote for ``twin_id``, or None when there is no file."""
    try:
        text = endpoint_file(twin_id).read_text().strip()
    except OSError:
        return None
    return text or None


def default_connect(twin_id: str) -> list[str]:
    """Where to find twin ``twin_id`` when no ``--connect`` is given: its endpoint file,
    else :data:`DEFAULT_ENDPOINT`."""
    return [read_endpoint(twin_id) or DEFAULT_ENDPOINT]
