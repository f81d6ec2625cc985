"""What one run is asked to do (:class:`LaunchOptions`) and what it did (:class:`LaunchResult`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from twin.bus.config import BusConfig


@dataclass
class LaunchOptions:
    """What ``twin launch`` was asked for, beyond the scenario."""

    twin_id: str = "default"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    without: list[str] = field(default_factory=list)
    summary_json: str | None = None
    start_timeout_s: float = 60.0
    progress: bool = True
    #: ``--record PATH``: a .mcap file or a directory for a new one; None (--no-record): off.
    record: str | None = "recordings"
    #: ``--overwrite``: an explicit ``--record FILE.mcap`` that exists may be replaced.
    overwrite: bool = False
    rotate_s: float | None = None
    #: ``--secure DIR``: mutual TLS and the ACL made by ``twin secure init DIR``.
    secure: str | None = None
    #: ``--lease-ms``: Zenoh link lease of the router, the supervisor and the children.
    lease_ms: int = BusConfig.lease_ms
    #: ``--foxglove PORT``: the live Foxglove bridge (twin/viewers/foxglove_live.py) on this port.
    foxglove_port: int | None = None
    #: ``--viewer``: "auto", "spawn", "web", a viewer's URL or a FILE.rrd; None: no viewer.
    viewer: str | None = None


@dataclass
class LaunchResult:
    """How a launch ended: the summary, whether it was complete, and the exit code.

    exit_code: 0 complete, 1 failed to start or ended early, 3 degraded (a service or the
    recorder lost and not recovered), 4 recording incomplete (``summary["outcome"]``).
    """

    summary: dict[str, object]
    completed: bool
    exit_codes: dict[str, int | None]
    exit_code: int
