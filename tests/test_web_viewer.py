"""`twin replay --web` as a person sees it: headless Chromium renders the web viewer (WebGL on
SwiftShader); the screenshot, taken over the DevTools protocol once the data has loaded, shows
the sea surface in the 3-D view and the time-series panels. And how it stops: a SIGTERM ends
the Rerun server too, which only serves (it never opens a browser on the serving host)."""

from __future__ import annotations

import base64
import io
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from _cdp import DevTools
from _net import pids_matching
from _recording import ROOT

from twin import record
from twin.bus import free_port

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = [pytest.mark.timeout(300), pytest.mark.usefixtures("busy_machine")]
needs_chromium = pytest.mark.skipif(
    CHROMIUM is None, reason="headless Chromium is not installed (apt-get install chromium)"
)


def _sea_fraction(png: bytes) -> tuple[float, int]:
    """Share of the 3-D view's pixels that are sea-blue, and the image's distinct colours."""
    from PIL import Image

    im = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = im.shape
    view = im[int(0.07 * h) : int(0.7 * h), : int(0.55 * w)]
    sea = (view[..., 2] > view[..., 0] + 40) & (view[..., 2] > 150)
    colours = len(np.unique(im.reshape(-1, 3) // 8, axis=0))
    return float(sea.mean()), colours


def _port_open(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_sigterm_stops_the_served_viewer(tmp_path: Path) -> None:
    src = tmp_path / "term.mcap"
    record.write_synthetic(src, duration_s=2.0)
    web_port, grpc_port = free_port(), free_port()
    cmd = [sys.executable, "-m", "twin.cli", "replay", str(src), "--web"]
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
    record.write_synthetic(src, duration_s=10.0)
    web_port, grpc_port, devtools_port = free_port(), free_port(), free_port()
    cmd = [sys.executable, "-m", "twin.cli", "replay", str(src), "--web"]
    web = subprocess.Popen(
        [*cmd, "--web-port", str(web_port), "--grpc-port", str(grpc_port)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        start_new_session=True,
    )
    chrome = None
    try:
        url = ""
        deadline = time.monotonic() + 60
        while "http://" not in url and time.monotonic() < deadline:
            url = web.stdout.readline()
        url = url.split(": ", 1)[1].strip()
        assert url.startswith("http://127.0.0.1:")
        chrome = subprocess.Popen(
            [
                CHROMIUM,
                "--headless=new",
                "--no-sandbox",
                "--use-angle=swiftshader",
                "--enable-unsafe-swiftshader",
                "--ignore-gpu-blocklist",
                f"--remote-debugging-port={devtools_port}",
                "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
                f"--user-data-dir={tmp_path / 'chrome'}",
                "--window-size=1600,1000",
                url,
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        dt = DevTools(devtools_port)
        dt.call(
            "Emulation.setDeviceMetricsOverride",
            width=1600,
            height=1000,
            deviceScaleFactor=1,
            mobile=False,
        )
        png = b""
        sea, colours = 0.0, 0
        deadline = time.monotonic() + 90
        while time.monotonic() < deadline:  # until the recording is on screen
            time.sleep(2.0)
            png = base64.b64decode(dt.call("Page.captureScreenshot", format="png")["data"])
            sea, colours = _sea_fraction(png)
            if sea > 0.05 and colours > 200:
                break
        dt.close()
        (tmp_path / "web.png").write_bytes(png)
        assert sea > 0.05 and colours > 200, f"nothing rendered (sea {sea:.3f}, {colours} colours)"
    finally:
        for proc, sig in ((chrome, signal.SIGTERM), (web, signal.SIGINT)):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, sig)
                try:
                    proc.wait(timeout=10)
                except subprocess.TimeoutExpired:
                    pass
            if proc is not None:
                # The whole group, whatever the leader did: a rerun viewer or Chromium child
                # left behind was once found still spinning a core 20 minutes later.
                try:
                    os.killpg(proc.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                proc.wait()
