"""A device that starts before the recorder (issue 25): its health from its start went out
before anything recorded it, and that is no loss.

A real provider process (tests/support/early_provider.py: the disturbance template, reporting
health at once and every second, on plain publishers: no cache to recover them from) waits for
the router of a real ``twin launch --external disturbance`` and joins it within 0.05 s, while
the launcher's recorder is still starting. The run completes (exit 0), the recording says which
sequences went out before it began, and nothing is missing.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.support.cli import run_twin
from tests.support.paths import ROOT
from twin import recording
from twin.bus.endpoints import loopback_endpoint

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]

PROVIDER = [sys.executable, "-m", "tests.support.early_provider"]
#: Where it finds itself, its template (examples/) and the kit, run outside the repository.
PROVIDER_PATH = os.pathsep.join(str(p) for p in (ROOT, ROOT / "examples", ROOT / "kit" / "src"))


def test_health_sent_before_the_recorder_subscribed_is_no_loss(tmp_path: Path, twin_id) -> None:
    endpoint = loopback_endpoint()
    device = subprocess.Popen(
        [*PROVIDER, "--connect", endpoint, "--twin-id", twin_id],
        cwd="/",
        env=dict(os.environ, PYTHONPATH=PROVIDER_PATH),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert "waiting for the twin" in device.stderr.readline()  # up before the launch
        out, summary = tmp_path / "run.mcap", tmp_path / "summary.json"
        launch = run_twin(
            "launch",
            "--external",
            "disturbance",
            "--listen",
            endpoint,
            "--twin-id",
            twin_id,
            "--clock",
            "realtime",  # a device's cadence is in wall time: lockstep ran 8 s in ~2 s,
            "--duration",  # with 2 reports after its schedule restarted at the first clock
            "8",  # its cadence is taken from its next reports: enough of them
            "--no-progress",
            "--record",
            str(out),
            "--summary-json",
            str(summary),
        )
        assert device.wait(timeout=30) == 0  # the clock's stop ended it
    finally:
        if device.poll() is None:
            device.kill()
        device.wait()
    s = json.loads(summary.read_text())
    rec = s["recording"]
    assert s["outcome"]["status"] == "complete", (s["outcome"], launch.stdout[-3000:])
    assert rec["complete"] and rec["missing"] == 0 and rec["gaps"] == 0
    # It did go out before: the device's first recorded health is not its seq 0.
    rs = recording.scan_recording(out)
    (source,) = (src for topic, src in rs.seqs if topic == "health/disturbance")
    first = rs.seqs[("health/disturbance", source)].ranges[0][0]
    assert first > 0
    assert rs.before_recording() == {"health/disturbance": {source: [(0, first - 1)]}}
    assert any("went out before the recording began" in n for n in rec["notes"])
    info = run_twin("info", str(out))  # exit 0: nothing missing
    assert "went out before the recording began" in " ".join(info.stdout.split())
