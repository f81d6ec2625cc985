"""What becomes of a lost service: the loss policy, and the restarts on their way.

The policy is the scenario's ``[supervision]`` (``on_loss``: restart, continue or stop;
``max_restarts`` with a back-off doubling from ``restart_backoff_s``). The recorder is always
restarted at once, up to :data:`RECORDER_MAX_RESTARTS` times, and writes the next segment of
the file. A restarted service resumes after the granted ticks from its newest checkpoint
(``--resume FILE``). The supervisor carries the restarts out; this module decides them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from twin.contract import msgs
from twin.contract.run_tables import SupervisionParams
from twin.coordinator.summary import Fault
from twin.service.resume import Resume

RECORDER_MAX_RESTARTS = 10
"""The recorder is restarted at once, every time, up to this many times (no endless loop)."""


@dataclass
class Restart:
    """A lost service on its way back: due (monotonic s) to start, then its new process."""

    fault: Fault
    due: float
    spawned: bool = False
    resume: Resume | None = None
    deadline: float = 0.0


class Restarts:
    """The loss policy and the queue of restarts of one run."""

    def __init__(self, supervision: SupervisionParams) -> None:
        self.supervision = supervision
        self.queue: list[Restart] = []
        self._count: dict[str, int] = {}

    def names(self) -> set[str]:
        """The services being restarted now."""
        return {r.fault.service for r in self.queue}

    def count(self, name: str) -> int:
        """Restarts of ``name`` so far."""
        return self._count.get(name, 0)

    def decide(self, fault: Fault) -> tuple[str, bool]:
        """What to do about a lost child: (the fault's action, whether the run stops).
        A restart is queued here, due after its back-off."""
        name, sup = fault.service, self.supervision
        if name == "recorder":
            limit, backoff_s = RECORDER_MAX_RESTARTS, 0.0
        elif sup.on_loss == "stop":
            return "stopped the run", True
        elif sup.on_loss == "continue":
            return "continued without it", False
        else:
            limit, backoff_s = sup.max_restarts, sup.restart_backoff_s * 2**fault.restarts
        if fault.restarts >= limit:
            return f"continued without it ({limit} restarts used up)", False
        fault.restarts = self._count[name] = fault.restarts + 1
        self.queue.append(Restart(fault, due=time.monotonic() + backoff_s))
        return "restarting", False

    def resume_args(
        self, r: Restart, granted: int, checkpoint: msgs.Checkpoint | None, resume_dir: str
    ) -> list[str]:
        """The new process's extra arguments: resume at the tick after ``granted`` from the
        lost one's newest checkpoint (none: afresh), written to a file in ``resume_dir``."""
        cp = checkpoint
        r.resume = Resume(
            tick=granted + 1,
            incarnation=r.fault.restarts,
            checkpoint_tick=cp.header.tick if cp is not None else -1,
            values=dict(cp.values) if cp is not None else {},
        )
        path = Path(resume_dir) / f"{r.fault.service}-{r.fault.restarts}.json"
        r.resume.save(path)
        r.fault.resumed_tick, r.fault.checkpoint_tick = r.resume.tick, r.resume.checkpoint_tick
        return ["--resume", str(path)]
