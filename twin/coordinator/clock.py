"""The clock the supervisor drives: who steps on it, what was granted, what was acknowledged.

A ``Clock`` message grants every tick up to its own; a service steps each granted tick and
acknowledges it on ``ack/<name>``. Lockstep keeps the grant at most ``run.window`` ticks ahead
of the slowest acknowledgement; real time grants one tick per dt of wall time. This module
keeps the books of that exchange and makes the messages; the supervisor's loop
(:meth:`twin.coordinator.supervisor.Supervisor.run_clock`) decides when to grant.
"""

from __future__ import annotations

from twin.contract import msgs
from twin.contract.run_tables import RunParams


class Grants:
    """The clock set (services that step and acknowledge), the newest tick granted to it,
    each member's newest acknowledged tick, and the clock messages sent."""

    def __init__(self, run: RunParams) -> None:
        self.run = run
        self.clocked: set[str] = set()
        self.acked: dict[str, int] = {}
        self.granted = 0
        self.sent = 0  # clock messages, also the next one's seq
        self.stop_sent = False

    @property
    def granted_s(self) -> float:
        """Sim time of the newest granted tick (s)."""
        return self.granted * self.run.dt_s

    def start(self, names: list[str]) -> None:
        """The clock set at tick 0: nobody has acknowledged anything yet."""
        self.clocked = set(names)
        self.acked = {s: -1 for s in self.clocked}

    def admit(self, name: str) -> None:
        """A service (back) in the clock set, from the newest granted tick on."""
        self.clocked.add(name)
        self.acked[name] = self.granted

    def late(self, until_tick: int) -> list[str]:
        """Members that have not acknowledged ``until_tick`` yet, by name."""
        return sorted(s for s in self.clocked if self.acked[s] < until_tick)

    def done(self, tick: int) -> int:
        """The tick every member has acknowledged (``tick`` for an empty set)."""
        return min((self.acked[s] for s in self.clocked), default=tick)

    def take(self, name: str, tick: int) -> str | None:
        """Count ``name``'s acknowledgement of ``tick``; why it is refused, or None."""
        if name not in self.acked:
            return "ack from a service not clocked"
        if tick > self.granted:
            return "ack beyond the grant"
        self.acked[name] = max(self.acked[name], tick)
        return None

    def message(self, tick: int, stop: bool) -> msgs.Clock:
        """The next clock message, granting up to ``tick`` (``stop``: the last)."""
        run = self.run
        t = tick * run.dt_s
        mode = msgs.CLOCK_MODE_LOCKSTEP if run.clock == "lockstep" else msgs.CLOCK_MODE_REALTIME
        clock = msgs.Clock(tick=tick, sim_time_s=t, dt_s=run.dt_s, mode=mode, stop=stop)
        h = clock.header
        h.seq, h.tick, h.sim_time_s, h.source = self.sent, tick, t, "supervisor"
        self.sent += 1
        self.stop_sent |= stop
        return clock

    def abort_tick(self) -> int:
        """Where the stop clock of a run that ends before its last tick goes.

        A service finishes on the first stop grant it steps, so the stop goes one tick past
        the grant (tick 0 before any): each steps it on the inputs of the granted ticks, which
        are all there, instead of stepping on to tick N on input timeouts.
        """
        return min(self.granted + 1, self.run.ticks) if self.sent else 0
