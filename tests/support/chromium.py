"""Headless Chromium looking at a web page (Rerun's web viewer): start it, take screenshots
over the DevTools protocol until the page shows what is wanted, and stop it and its whole
process group. Used by the web-viewer tests."""

from __future__ import annotations

import base64
import io
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from tests.support.cdp import DevTools
from twin.bus.endpoints import free_port

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
needs_chromium = pytest.mark.needs_chromium
"""A screenshot test: skipped without Chromium, failed without it in CI (tests/conftest.py)."""
WIDTH, HEIGHT = 960, 600
SHOT_WAIT_S = 30.0
"""A screenshot not back in this long (wall s) is given up and asked for again."""


def stop_group(proc: subprocess.Popen | None, sig: int = signal.SIGTERM) -> None:
    """Stop a process that leads its own group, then SIGKILL the group, whatever the leader
    did: a viewer or Chromium child left behind was once found spinning a core 20 min later."""
    if proc is None:
        return
    if proc.poll() is None:
        os.killpg(proc.pid, sig)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def sea_fraction(png: bytes) -> tuple[float, int]:
    """Share of the left 3-D view's pixels that are sea-blue, and the image's distinct colours."""
    from PIL import Image

    im = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = im.shape
    view = im[int(0.07 * h) : int(0.6 * h), : int(0.55 * w)]
    sea = (view[..., 2] > view[..., 0] + 40) & (view[..., 2] > 150)
    colours = len(np.unique(im.reshape(-1, 3) // 8, axis=0))
    return float(sea.mean()), colours


def plotted_pixels(png: bytes) -> int:
    """Saturated (coloured, not grey) pixels of the right-hand plots: the series are drawn."""
    from PIL import Image

    im = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    h, w, _ = im.shape
    plots = im[int(0.08 * h) : int(0.75 * h), int(0.58 * w) :]
    spread = plots.max(axis=-1) - plots.min(axis=-1)
    return int((spread > 80).sum())


@contextmanager
def chromium(
    url: str, profile: Path, width: int = WIDTH, height: int = HEIGHT
) -> Iterator[DevTools]:
    """Headless Chromium (WebGL on SwiftShader) showing ``url`` in a ``width`` x ``height``
    window, names resolving to nothing but 127.0.0.1 (so nothing reaches the internet);
    yields its DevTools connection. Software WebGL costs CPU per pixel: a smaller window
    is what keeps a test quick on a busy machine."""
    assert CHROMIUM is not None
    port = free_port()
    proc = subprocess.Popen(
        [
            CHROMIUM,
            "--headless=new",
            "--no-sandbox",
            "--use-angle=swiftshader",
            "--enable-unsafe-swiftshader",
            "--ignore-gpu-blocklist",
            # The viewer's 43 MB of wasm run as first compiled (Liftoff): optimising it all
            # again cost half of each test's time (78 -> 42 s for the replay viewer, idle).
            "--js-flags=--no-wasm-tier-up",
            f"--remote-debugging-port={port}",
            "--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1",
            f"--user-data-dir={profile}",
            f"--window-size={width},{height}",
            url,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    dt = None
    try:
        dt = DevTools(port, timeout_s=120.0)  # software WebGL on a busy machine is slow
        dt.setup(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        yield dt
    finally:
        if dt is not None:
            dt.close()
        stop_group(proc)


def screenshot_until(
    dt: DevTools, done: Callable[[bytes], bool], timeout_s: float = 90.0, every_s: float = 2.0
) -> bytes:
    """Screenshots every ``every_s`` until ``done(png)`` or the time is up; the last one."""
    png = b""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        time.sleep(every_s)
        dt.sock.settimeout(max(1.0, min(SHOT_WAIT_S, deadline - time.monotonic())))
        try:
            png = base64.b64decode(dt.call("Page.captureScreenshot", format="png")["data"])
        except TimeoutError:  # a page too busy to paint on a loaded machine: not yet
            dt.reconnect()
            continue
        if done(png):
            break
    return png
