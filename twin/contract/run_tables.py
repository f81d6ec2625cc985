"""A scenario's own tables for the run (the models' tables are theirs, in ``twin/physics``):
``[run]`` how it is clocked, ``[services]`` which are provided from outside, ``[supervision]``
what a lost service costs, ``[faults]`` the drills. Each table's ``validate`` raises ValueError
naming the first bad field; :mod:`twin.contract.scenario` reads them from the file.
"""

from __future__ import annotations

from dataclasses import dataclass

from twin.contract.defaults import RATE_HZ
from twin.contract.topology import PROVIDES, SERVICES

CLOCKS = ("lockstep", "realtime")
"""The clocks of a run (``run.clock``, ``--clock``)."""
PROVIDES_KEYS = tuple(k for keys in PROVIDES.values() for k in keys)
"""Every service's data keys, in the order of :data:`~twin.contract.topology.PROVIDES`."""


@dataclass(frozen=True)
class RunParams:
    """How a run is clocked.

    rate_hz: exchange rate (ticks per simulated second); duration_s: simulated length;
    clock: "lockstep" (reproducible, as fast as the services go) or "realtime" (wall clock,
    times ``speed``; ``mode`` before issue 24, still read); input_timeout_s: wall time a
    lockstep service waits for an input before it raises an event and uses the last one it
    has; health_period_s: wall time between health reports; window: lockstep ticks granted
    ahead of the slowest service, grant: ticks granted per clock message (1 and 1 = strictly
    one tick at a time; the payloads are the same for any window and grant).
    """

    rate_hz: float = RATE_HZ
    duration_s: float = 600.0
    seed: int = 1
    clock: str = "lockstep"
    speed: float = 1.0
    input_timeout_s: float = 2.0
    health_period_s: float = 1.0
    window: int = 16
    grant: int = 8

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        _range("rate_hz", self.rate_hz, 1.0, 1000.0)
        _range("duration_s", self.duration_s, 0.0, 7 * 24 * 3600.0)
        _range("seed", self.seed, 0, 2**63 - 1)
        if self.clock not in CLOCKS:
            raise ValueError(f"clock={self.clock!r} must be one of {list(CLOCKS)}")
        _range("speed", self.speed, 0.01, 100.0)
        _range("input_timeout_s", self.input_timeout_s, 0.01, 600.0)
        _range("health_period_s", self.health_period_s, 0.05, 60.0)
        _range("window", self.window, 1, 1024)
        _range("grant", self.grant, 1, 1024)

    @property
    def dt_s(self) -> float:
        """Tick length (s)."""
        return 1.0 / self.rate_hz

    @property
    def ticks(self) -> int:
        """Number of ticks in the run (tick 0 is the initial state)."""
        return round(self.duration_s * self.rate_hz)


@dataclass(frozen=True)
class ServicesParams:
    """external: services provided by something else (a device, another machine)."""

    external: tuple[str, ...] = ()

    def validate(self) -> None:
        """Raise ValueError naming an unknown service."""
        for name in self.external:
            if name not in SERVICES:
                raise ValueError(f"external: unknown service {name!r} (known: {list(SERVICES)})")


LOSS_POLICIES = ("restart", "continue", "stop")


@dataclass(frozen=True)
class SupervisionParams:
    """What ``twin launch`` does when a service dies or hangs (its liveliness token goes).

    on_loss: "restart" (a fresh process resumes from the service's newest checkpoint, after
    restart_backoff_s of wall time, doubled with each restart of the same service, at most
    max_restarts times; then as "continue"), "continue" (the run goes on without it, its
    last values standing) or "stop" (the run ends there). A lost process is killed in any
    case, so a stopped one cannot come back stale. checkpoint_s: sim time between the
    checkpoints each service publishes on ``state/<name>``; a restart loses at most this much
    of the service's history. hang_timeout_s: CPU time a service's main loop may spend
    without coming round (a model that never returns) before its watchdog ends the process,
    so it is lost and handled as above (0: no watchdog). Services provided from outside are
    never restarted.
    """

    on_loss: str = "restart"
    max_restarts: int = 3
    restart_backoff_s: float = 0.5
    checkpoint_s: float = 0.5
    hang_timeout_s: float = 0.9

    def validate(self) -> None:
        """Raise ValueError naming the first bad field."""
        if self.on_loss not in LOSS_POLICIES:
            raise ValueError(f"on_loss={self.on_loss!r} must be one of {list(LOSS_POLICIES)}")
        _range("max_restarts", self.max_restarts, 0, 1000)
        _range("restart_backoff_s", self.restart_backoff_s, 0.0, 600.0)
        _range("checkpoint_s", self.checkpoint_s, 0.001, 3600.0)
        if self.hang_timeout_s != 0.0:
            _range("hang_timeout_s", self.hang_timeout_s, 0.2, 3600.0)


FAULT_KINDS = ("kill", "stop", "hang", "flood")


@dataclass(frozen=True)
class Drill:
    """One fault to inject: at sim time at_s, of kind on target; arg: the seconds a "stop"
    lasts (default 3) or the number of messages a "flood" sends (default 1000)."""

    at_s: float
    kind: str
    target: str
    arg: float

    @staticmethod
    def parse(text: str) -> Drill:
        """``"AT_S KIND TARGET [ARG]"``, e.g. ``"60 kill winch"``, ``"120 stop uav 3"``,
        ``"180 hang planner"``, ``"240 flood winch/command 5000"``; ValueError says why."""
        parts = text.split()
        if len(parts) not in (3, 4):
            raise ValueError(f"{text!r}: expected 'AT_S KIND TARGET [ARG]'")
        try:
            at_s = float(parts[0])
            arg = float(parts[3]) if len(parts) == 4 else (3.0 if parts[1] == "stop" else 1e3)
        except ValueError:
            raise ValueError(f"{text!r}: AT_S and ARG must be numbers") from None
        drill = Drill(at_s, parts[1], parts[2], arg)
        if drill.kind not in FAULT_KINDS:
            raise ValueError(f"{text!r}: kind must be one of {list(FAULT_KINDS)}")
        if drill.kind == "flood":
            if drill.target not in PROVIDES_KEYS:
                raise ValueError(f"{text!r}: flood a data key: {', '.join(PROVIDES_KEYS)}")
            _range("flood count", drill.arg, 1, 1e6)
        elif drill.target not in (*SERVICES, "recorder"):
            raise ValueError(f"{text!r}: target must be one of {[*SERVICES, 'recorder']}")
        elif drill.kind == "hang" and drill.target == "recorder":
            raise ValueError(f"{text!r}: only a service's model can hang, not the recorder")
        _range("at_s", drill.at_s, 0.0, 7 * 24 * 3600.0)
        if drill.kind == "stop":
            _range("stop seconds", drill.arg, 0.01, 3600.0)
        return drill


@dataclass(frozen=True)
class FaultsParams:
    """Fault drills: what ``twin launch`` does to its own twin, to rehearse failures.

    schedule: entries "AT_S KIND TARGET [ARG]" (sim seconds): "kill" (SIGKILL) or "stop"
    (SIGSTOP for ARG wall seconds, 3 by default) a process it started, "hang" a service's
    model (it stops returning from its step; the watchdog finds it), "flood" a data key with
    ARG malformed messages (1000). Each is a ``fault-injected`` event. Also ``--inject``.
    """

    schedule: tuple[str, ...] = ()

    def validate(self) -> None:
        """Raise ValueError naming the first bad entry."""
        for entry in self.schedule:
            Drill.parse(entry)

    @property
    def drills(self) -> list[Drill]:
        """The schedule, parsed, in time order."""
        return sorted((Drill.parse(e) for e in self.schedule), key=lambda d: d.at_s)


def _range(name: str, value: float, lo: float, hi: float) -> None:
    if not (lo <= value <= hi):  # also catches NaN
        raise ValueError(f"{name}={value!r} must be in [{lo}, {hi}]")
