"""`twin replay --web` as a person sees it: headless Chromium renders the web viewer (WebGL on
SwiftShader); the screenshot, taken over the DevTools protocol once the data has loaded, shows
the sea surface in the 3-D view and the series plotted in the time-series panels. And how it
stops: a SIGTERM ends the Rerun server too, which only serves (it never opens a browser on the
serving host)."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from tests.support import synthetic
from tests.support.chromium import (
    chromium,
    needs_chromium,
    plotted_pixels,
    screenshot_until,
    sea_fraction,
    stop_group,
)
from tests.support.cli import twin_cmd
from tests.support.paths import ROOT
from tests.support.procs import pids_matching
from twin.bus.endpoints import free_port

pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_sigterm_stops_the_served_viewer(tmp_path: Path) -> None:
    src = tmp_path / "term.mcap"
    synthetic.write_synthetic(src, duration_s=2.0)
    web_port, grpc_port = free_port(), free_port()
    cmd = twin_cmd("replay", str(src), "--web")
    web = subprocess.Popen(
        [*cmd, "--web-port", str(web_port), "--grpc-port", str(grpc_port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 240
        while not _port_open(web_port):
            assert web.poll() is None and time.monotonic() < deadline, web.stdout.read()
            time.sleep(0.2)
        servers = pids_matching("rerun", "--web-viewer-port", str(web_port))
        assert servers
        for pid in servers:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            assert b"--serve-web" in argv and b"--web-viewer" not in argv  # serve only
        web.send_signal(signal.SIGTERM)  # to twin replay only, as a service manager would
        out, _ = web.communicate(timeout=60)
        assert web.returncode == 0, out
        assert "Traceback" not in out
        deadline = time.monotonic() + 30
        while pids_matching("rerun", "--web-viewer-port", str(web_port)):
            assert time.monotonic() < deadline, "the Rerun server outlived twin replay"
            time.sleep(0.1)
        assert not _port_open(web_port) and not _port_open(grpc_port)
    finally:
        for pid in [web.pid, *pids_matching("rerun", "--web-viewer-port", str(web_port))]:
            try:
                os.killpg(pid, signal.SIGKILL)  # the server leads its own group
            except ProcessLookupError:
                pass
        web.wait()


@needs_chromium
def test_web_viewer_shows_the_scene(tmp_path: Path) -> None:
    src = tmp_path / "web.mcap"
    synthetic.write_synthetic(src, duration_s=10.0)
    web_port, grpc_port = free_port(), free_port()
    cmd = twin_cmd("replay", str(src), "--web")
    web = subprocess.Popen(
        [*cmd, "--web-port", str(web_port), "--grpc-port", str(grpc_port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    try:
        url = ""
        deadline = time.monotonic() + 60
        while "http://" not in url and time.monotonic() < deadline:
            url = web.stdout.readline()
        url = url.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:")
        with chromium(url, tmp_path / "chrome") as dt:

            def shown(png: bytes) -> bool:
                sea, colours = sea_fraction(png)
                return sea > 0.05 and colours > 200 and plotted_pixels(png) > 500

            png = screenshot_until(dt, shown, timeout_s=200)  # a 43 MB wasm on a busy machine
        (tmp_path / "web.png").write_bytes(png)
        sea, colours = sea_fraction(png)
        assert sea > 0.05 and colours > 200, f"nothing rendered (sea {sea:.3f}, {colours} colours)"
        assert plotted_pixels(png) > 500, "the scene, but no plotted series"
    finally:
        stop_group(web, signal.SIGINT)
