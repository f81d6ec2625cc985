"""Who is there during a launch: whose liveliness token is up, each child's process watch
(:mod:`twin.coordinator.liveness`) from its first token on, and whose token is gone.

For a child the process is the authority: a token gone while its process runs is a link
problem, told after ``LINK_GRACE_S`` and waited out up to ``RELINK_S``. A provider from
outside has only its token: lost once it is gone ``LINK_GRACE_S``.
"""

from __future__ import annotations

import queue
import subprocess
import time
from collections.abc import Callable, Iterator

from twin.coordinator.liveness import ProcessWatch

LINK_GRACE_S = 0.5
"""A child's token gone while its process runs is reported (``link-lost``) after this; an
external provider's, lost after this (a shorter flap is none)."""
RELINK_S = 10.0
"""... and, still gone this long, the child is killed and handled as lost."""


class Presence:
    """The tokens of the run's services (``names``) and the watches of the children.

    ``hung_after_s``, ``hung_cpu_s``: what a :class:`ProcessWatch` calls hung (wall s
    without progress, CPU s used meanwhile).
    """

    def __init__(self, names: set[str], hung_after_s: float, hung_cpu_s: float) -> None:
        self._names = names
        self._hung_after_s = hung_after_s
        self._hung_cpu_s = hung_cpu_s
        self._changes: queue.SimpleQueue[tuple[str, bool]] = queue.SimpleQueue()
        self.up: set[str] = set()  # whose liveliness token is alive now
        self.watches: dict[str, ProcessWatch] = {}  # children from their first token on
        self._gone: dict[str, float] = {}  # -> when its token went (monotonic s)
        self._told: set[str] = set()  # children whose link-lost was said

    def on_token(self, suffix: str, up: bool) -> None:
        """A liveliness change, from the Zenoh thread: queued for :meth:`changes`."""
        self._changes.put((suffix.split("/")[-1], up))

    def changes(self) -> Iterator[tuple[str, bool]]:
        """The queued changes of the services' tokens, (name, up), :attr:`up` kept."""
        while True:
            try:
                name, up = self._changes.get_nowait()
            except queue.Empty:
                return
            if name not in self._names:
                continue  # the supervisor's own token, or a stranger's
            (self.up.add if up else self.up.discard)(name)
            yield name, up

    def watch(self, name: str, proc: subprocess.Popen) -> None:
        """Watch a child's process from now on (its token is up)."""
        self.watches[name] = ProcessWatch(proc, self._hung_after_s, self._hung_cpu_s)

    def progress(self, name: str) -> None:
        """A watched child reported (health, an ack): it is not hung."""
        if name in self.watches:
            self.watches[name].progress()

    def link_down(self, name: str) -> None:
        """Its token went (a watched child, or an external provider in the clock set)."""
        self._gone.setdefault(name, time.monotonic())

    def link_back(self, name: str) -> float | None:
        """Its token is back: when it went, if its loss was told (else None)."""
        since = self._gone.pop(name, None)
        if since is not None and name in self._told:
            self._told.discard(name)
            return since
        return None

    def forget(self, name: str) -> None:
        """It is lost: no watch, no token loss pending."""
        self.watches.pop(name, None)
        self._gone.pop(name, None)
        self._told.discard(name)

    def exited(self) -> set[str]:
        """The watched children whose process ended."""
        return {n for n, w in self.watches.items() if w.proc.poll() is not None}

    def state_of(self, name: str, now: float) -> str:
        """A late service's state, for the ack-timeout message."""
        if name in self._gone:
            return "liveliness token gone"
        watch = self.watches.get(name)
        return watch.describe(now) if watch is not None else "external"

    def verdicts(
        self,
        now: float,
        holds_clock: Callable[[str], bool],
        link_lost: Callable[[str, str], None],
    ) -> Iterator[tuple[str, str]]:
        """Each service lost by wall time ``now`` (monotonic s), with why: a child that exited,
        stayed stopped, hung (``holds_clock(name)``: the clock waits for it) or lost its
        link; an external provider whose token is gone. ``link_lost(name, text)`` is told once
        when a child's token stays gone while its process runs."""
        for name, watch in list(self.watches.items()):
            reason = watch.verdict(now, holds_clock(name))
            if reason is None and name in self._gone:
                reason = self._link_verdict(name, watch, now, link_lost)
            if reason is not None:
                yield name, reason
        # A provider from outside has only its token; a flap shorter than the grace is none.
        for name, since in list(self._gone.items()):
            if name not in self.watches and now - since >= LINK_GRACE_S:
                yield (
                    name,
                    f"its liveliness token is gone for {now - since:.1f} s "
                    "(external: no process here to ask)",
                )

    def _link_verdict(
        self, name: str, watch: ProcessWatch, now: float, link_lost: Callable[[str, str], None]
    ) -> str | None:
        """A child whose token is gone while its process runs: waited for, then let go."""
        gone_s = now - self._gone[name]
        if gone_s >= RELINK_S:
            return f"its liveliness token stayed gone for {gone_s:.1f} s while its process ran"
        stopped = watch.sample is not None and watch.sample.stopped  # that has its own verdict
        if gone_s >= LINK_GRACE_S and name not in self._told and not stopped:
            self._told.add(name)
            link_lost(
                name,
                f"{name}: liveliness token gone, but its process {watch.proc.pid} is "
                f"{watch.describe(now)}: a link problem or a busy machine, not a death; "
                f"waiting up to {RELINK_S:.0f} s for it to come back",
            )
        return None
