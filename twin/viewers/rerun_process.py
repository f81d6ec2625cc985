"""The Rerun program the viewers start: its executable, its analytics switched off, the web
viewer served on loopback and stopped with its whole process group, and whether a native
viewer can open here (``twin replay`` and ``twin viewer``; the scene they send is
:mod:`twin.viewers.scene`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import urllib.parse
from pathlib import Path
from typing import Any


def analytics_off_env(env: dict[str, str] | None = None) -> dict[str, str]:
    """``env`` (default: this process's) with Rerun's analytics switched off.

    Rerun (SDK and viewer) reads ``$XDG_CONFIG_HOME/rerun/analytics.json``; the switch is
    ``analytics_enabled`` in that file, written by ``rerun analytics disable`` (no environment
    variable turns it off). The twin points ``XDG_CONFIG_HOME`` of what it starts at a
    directory of its own (``~/.cache/tethertwin/rerun-config``) where it has run that command,
    leaving the user's own config alone.
    """
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "tethertwin"
    conf = base / "rerun-config"
    path = conf / "rerun" / "analytics.json"
    try:
        ok = json.loads(path.read_text()).get("analytics_enabled") is False
    except (OSError, ValueError, AttributeError):
        ok = False
    out = dict(os.environ if env is None else env, XDG_CONFIG_HOME=str(conf))
    if not ok:  # Rerun's own command writes the file it reads (a partial one counts as on)
        conf.mkdir(parents=True, exist_ok=True)
        cmd = [rerun_binary(), "analytics", "disable"]
        subprocess.run(cmd, env=out, stdin=subprocess.DEVNULL, capture_output=True, check=False)
    return out


def analytics_off() -> None:
    """Switch Rerun's analytics off for this process (call before the first stream)."""
    os.environ.update(analytics_off_env())


def has_display() -> bool:
    """Whether a native viewer can open here (DISPLAY or WAYLAND_DISPLAY)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def rerun_binary() -> str:
    """The real ``rerun`` executable shipped in rerun-sdk (not the Python shim on PATH)."""
    import rerun_cli

    path = Path(rerun_cli.__file__).with_name("rerun")
    return str(path) if path.exists() else (shutil.which("rerun") or "rerun")


def web_url(web_port: int, grpc_port: int) -> str:
    """The address of a served web viewer, already pointed at its gRPC server."""
    data = f"rerun+http://127.0.0.1:{grpc_port}/proxy"
    return f"http://127.0.0.1:{web_port}/?url={urllib.parse.quote(data, safe='')}"


def start_web_server(web_port: int, grpc_port: int, rrd: Path | None = None) -> Any:
    """Rerun's web viewer and gRPC server on 127.0.0.1 only (a Popen, its own process group),
    serving ``rrd`` or, without it, what is sent to ``rerun+http://127.0.0.1:GRPC/proxy``.

    ``--serve-web`` only serves: ``--web-viewer`` would also open a browser on this host.
    """
    cmd = [rerun_binary(), "--serve-web", "--bind", "127.0.0.1", "--port", str(grpc_port)]
    cmd += ["--web-viewer-port", str(web_port), *([str(rrd)] if rrd is not None else [])]
    return subprocess.Popen(
        cmd,
        start_new_session=True,
        stdin=subprocess.DEVNULL,
        env=analytics_off_env(),
        preexec_fn=_die_with_parent,
    )


def _die_with_parent() -> None:
    """In the server's process before exec: SIGTERM when its parent dies (Linux
    PR_SET_PDEATHSIG), so a SIGKILLed viewer or replay leaves no server behind (it leads
    its own process group, which a kill of the parent's group does not reach)."""
    import ctypes

    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None).prctl(1, signal.SIGTERM)


def stop_server(proc: Any, grace_s: float = 5.0) -> None:
    """Stop a server of :func:`start_web_server`: its whole group, SIGTERM then SIGKILL, so
    no port stays bound."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGTERM)
    try:
        proc.wait(timeout=grace_s)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
