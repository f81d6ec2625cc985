"""The processes ``twin launch`` starts: the services, the recorder, the live viewer and bridge.

Each is a fresh Python process (never forked from a process with a Zenoh session) loading the
one resolved scenario file, with PR_SET_PDEATHSIG set by the child (``--parent-pid``), so a
SIGKILLed launcher leaves no orphans. The viewer and the Foxglove bridge only read: they are
never in the clock set, never restarted, and their exit codes are never the run's; but a view
asked for that never came up is one of the run's reasons (:meth:`Children.wait_views`). With
``--secure`` they join as their read-only identities (twin.commands.secure.READ_ONLY).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

from rich.console import Console

from twin import recording
from twin.bus.lifecycle import StopFlag
from twin.bus.process import stop_processes
from twin.bus.session import Bus
from twin.contract import scenario, topology
from twin.contract.topology import VIEWS
from twin.service.command import service_command

if TYPE_CHECKING:
    from twin.coordinator.options import LaunchOptions

GRACE_S = 5.0
"""Wall time children get to exit after the clock stops, before SIGTERM (then SIGKILL)."""
VIEWER_UP_S = 30.0
"""Wall time the live viewer gets to come up before tick 0, and to finish after the run (s)."""


class Children:
    """The launch's child processes, by name (``procs``), and how each is started and stopped.

    ``endpoint`` is the router the children connect to (set once the bus is open);
    ``scenario_file`` the resolved scenario they all load, ``as_written_file`` the file as
    written (with ``--set``) that the recording attaches.
    """

    def __init__(self, sc: scenario.Scenario, opts: LaunchOptions, console: Console) -> None:
        self.sc = sc
        self.opts = opts
        self.console = console
        self.procs: dict[str, subprocess.Popen] = {}
        self.viewer: subprocess.Popen | None = None
        self.foxglove: subprocess.Popen | None = None
        self.endpoint = ""
        self.scenario_file = sc.path
        self.as_written_file = sc.path
        self.recording_path = (
            recording.resolve_output(opts.record, sc.name, opts.twin_id) if opts.record else None
        )

    def exited(self) -> list[str]:
        """Names of the children whose process has exited."""
        return [n for n, p in self.procs.items() if p.poll() is not None]

    def simulated(self) -> list[str]:
        """Services this launcher starts itself."""
        skip = set(self.opts.without) | set(self.sc.services.external)
        return [s for s in topology.SERVICES if s not in skip]

    def clocked(self) -> list[str]:
        """Services that step on the clock and acknowledge each tick."""
        return [s for s in topology.SERVICES if s not in self.opts.without]

    def command(self, name: str) -> list[str]:
        return service_command(
            name,
            self.scenario_file,
            connect=self.endpoint,
            twin_id=self.opts.twin_id,
            without=self.opts.without,
            parent_pid=os.getpid(),
            lease_ms=self.opts.lease_ms,
            secure=self.opts.secure,
        )

    def recorder_args(self, continued: bool) -> list[str]:
        """The recorder's own options; a restarted one writes the next segment of the file."""
        args = ["--record", str(self.recording_path), "--attach", self.as_written_file]
        if self.opts.rotate_s:
            args += ["--rotate-s", repr(self.opts.rotate_s)]
        args += ["--duration-s", repr(self.sc.run.duration_s)]
        if self.opts.overwrite:
            args += ["--overwrite"]
        if continued:
            args += ["--continue-recording"]
        return args

    def start(self, name: str, *extra: str) -> None:
        """Start (or restart) one child as a fresh Python process."""
        self.procs[name] = subprocess.Popen(
            [*self.command(name), *extra],
            env=dict(os.environ, PYTHONUNBUFFERED="1"),
            stdin=subprocess.DEVNULL,
        )

    def start_all(self) -> None:
        """Start each simulated service as a fresh Python process."""
        if self.opts.foxglove_port is not None:  # early, to be up when the clock starts
            self._start_foxglove(self.opts.foxglove_port)
        if self.recording_path is not None:  # first: up before anything is published
            self.start("recorder", *self.recorder_args(continued=False))
        for name in self.simulated():
            self.start(name)
        self._start_viewer()

    # -- the live viewer and bridge: children outside the clock set -----------------------

    def _view_command(self, module: str, *args: str) -> list[str]:
        """A view's command: the twin, the router, TLS with --secure, the launcher's pid."""
        cmd = [sys.executable, "-m", module, *args, "--twin-id", self.opts.twin_id]
        cmd += ["--connect", self.endpoint, "--parent-pid", str(os.getpid())]
        return cmd + (["--secure", self.opts.secure] if self.opts.secure else [])

    def _start_viewer(self) -> None:
        """``twin viewer`` for ``--viewer``, not in :attr:`children` (not supervised)."""
        choice = self.opts.viewer
        if choice is None:
            return
        cmd = self._view_command("twin.commands.main", "viewer", "--exit-at-stop")
        if choice.endswith(".rrd"):
            cmd += ["--save", choice]
        elif choice != "auto":
            cmd += ["--show", choice]
        self.viewer = subprocess.Popen(
            cmd, env=dict(os.environ, PYTHONUNBUFFERED="1"), stdin=subprocess.DEVNULL
        )

    def wait_views(self, bus: Bus, stop: StopFlag) -> list[tuple[str, str]]:
        """Wait for the views asked for to come up (the bridge for --start-timeout, the
        viewer for :data:`VIEWER_UP_S`), so they see the run from its first tick; (view,
        why) of each that did not. The run goes on without them."""
        missing = []
        for name, proc, token, timeout_s in self._views():
            why = _view_down(proc, bus, token, timeout_s, stop)
            if why is not None:
                self.console.print(f"[yellow]{name}: not up ({why}); the run goes on without it")
                missing.append((name, why))
        return missing

    def _views(self) -> list[tuple[str, subprocess.Popen, str, float]]:
        """(name, process, token, wait) of each view started."""
        views = []
        if self.foxglove is not None:
            views.append(("foxglove", self.foxglove, VIEWS["foxglove"], self.opts.start_timeout_s))
        if self.viewer is not None:
            views.append(("viewer", self.viewer, VIEWS["viewer"], VIEWER_UP_S))
        return views

    def stop_viewer(self) -> None:
        """Let the viewer send the end of the run, then stop it; its exit code is not ours."""
        if self.viewer is not None:
            stop_processes({"viewer": self.viewer}, VIEWER_UP_S)

    def _start_foxglove(self, port: int) -> None:
        """The live Foxglove bridge as a child; it only reads, so the run never waits for it
        (but for it to serve, :meth:`wait_views`)."""
        cmd = self._view_command("twin.commands.foxglove", "--port", str(port))
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.foxglove = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL)

    def stop_foxglove(self) -> None:
        """SIGTERM the bridge (at the end of the run), SIGKILL after GRACE_S; say so if it
        had failed."""
        proc = self.foxglove
        if proc is None:
            return
        proc.terminate()
        try:
            code = proc.wait(timeout=GRACE_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            code = proc.wait()
        if code != 0:
            self.console.print(f"[yellow]the live Foxglove bridge ended with exit code {code}")

    def stop_all(self) -> dict[str, int | None]:
        """Wait GRACE_S for the children to exit, then SIGTERM, then SIGKILL."""
        return stop_processes(self.procs, GRACE_S)

    def check_recording_target(self) -> str | None:
        """Why the recording target is unusable (checked before anything starts), or None."""
        if self.recording_path is None:
            return None
        try:
            recording.check_target(self.recording_path, self.opts.overwrite)
        except recording.RecordingTargetError as exc:
            return f"cannot record: {exc}"
        return None

    def write_scenario_files(self, directory: str) -> None:
        """Into ``directory``: the resolved scenario every child loads (every key, command
        line included, written once: no child re-applies --rate or --seed), and for the
        recording's attachment the file as written, with ``--set`` overrides if any."""
        self.scenario_file = scenario.write_resolved(self.sc, Path(directory) / "resolved.toml")
        if self.sc.overrides:
            path = Path(directory) / f"{self.sc.name}.toml"
            path.write_text(self.sc.text)


def _view_down(
    proc: subprocess.Popen, bus: Bus, token: str, timeout_s: float, stop: StopFlag
) -> str | None:
    """Why a view is not up (its token not seen in ``timeout_s``), or None: up, or stopped."""
    deadline = time.monotonic() + timeout_s
    while not stop:
        if proc.poll() is not None:
            return f"exited with code {proc.returncode}"
        if bus.wait_alive([token], timeout_s=0.5):
            return None
        if time.monotonic() >= deadline:
            return f"not up after {timeout_s:.0f} s"
    return None
