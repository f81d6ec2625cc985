"""The twin as a command: ``twin ARGS`` run with this interpreter from this checkout, and a
short ``twin launch`` recorded to a tmp dir."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

from tests.support.paths import ROOT


def twin_cmd(*args: str) -> list[str]:
    """``twin ARGS`` run with this interpreter from this checkout."""
    return [sys.executable, "-m", "twin.commands.main", *args]


def run_twin(
    *args: str, timeout: float = 300, cwd: Path | None = None, check_rc: int | None = 0
) -> subprocess.CompletedProcess:
    """Run ``twin ARGS``; asserts it exits ``check_rc`` (None: any code, but no traceback)
    and returns the completed process."""
    proc = subprocess.run(
        twin_cmd(*args),
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd or ROOT,
        env=dict(os.environ, COLUMNS="200"),
    )
    assert check_rc is None or proc.returncode == check_rc, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    return proc


def launch_recorded(
    twin_id: str, out: Path, *extra: str, duration: float = 5.0, scenario: str = "calm"
) -> dict:
    """``twin launch`` a short run recorded to ``out``; returns its JSON summary."""
    summary = out.with_suffix(f".summary-{time.monotonic_ns()}.json")
    run_twin(
        "launch",
        "--scenario",
        scenario,
        "--duration",
        str(duration),
        "--twin-id",
        twin_id,
        "--no-progress",
        "--record",
        str(out),
        "--summary-json",
        str(summary),
        *extra,
    )
    return json.loads(summary.read_text())
