"""The command that starts a service process (what the launcher and restarts run)."""

from __future__ import annotations

import os
import sys


def service_command(
    name: str,
    scenario_file: str,
    *,
    connect: str = "",
    twin_id: str = "default",
    without: tuple[str, ...] | list[str] = (),
    parent_pid: int | None = None,
    lease_ms: int | None = None,
    secure: str | None = None,
) -> list[str]:
    """The command line of service (or recorder) ``name`` in a fresh Python process, with
    :func:`parser`'s options: what ``twin launch``, ``twin play`` and the tests start.

    ``scenario_file`` is the resolved scenario (:func:`twin.contract.scenario.write_resolved`): the
    process takes its rate, seed and clock mode from it, never from flags of its own.
    """
    cmd = [sys.executable, "-m", f"twin.services.{name}", "--twin-id", twin_id]
    cmd += ["--scenario", scenario_file]
    if connect:
        cmd += ["--connect", connect]
    if parent_pid is not None:
        cmd += ["--parent-pid", str(parent_pid)]
    if lease_ms is not None:
        cmd += ["--lease-ms", str(lease_ms)]
    if secure:
        cmd += ["--secure", os.path.abspath(secure)]
    for absent in without:
        cmd += ["--without", absent]
    return cmd
