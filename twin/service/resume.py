"""Resuming a restarted service from its last checkpoint."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Resume:
    """Where a restarted process takes over (the ``--resume`` file, written by the launcher).

    tick: the first tick it steps (its initial step, see :attr:`Service.first_tick`);
    incarnation: restarts so far (it publishes as ``<name>#<incarnation>``); values: the
    newest checkpoint of the previous process, taken at checkpoint_tick (-1: none).
    """

    tick: int
    incarnation: int
    checkpoint_tick: int = -1
    values: Mapping[str, float] = dataclasses.field(default_factory=dict)

    @staticmethod
    def load(path: str) -> Resume:
        """Read a resume file; ValueError says what is wrong with it."""
        try:
            data = json.loads(Path(path).read_text())
            resume = Resume(
                tick=int(data["tick"]),
                incarnation=int(data["incarnation"]),
                checkpoint_tick=int(data.get("checkpoint_tick", -1)),
                values={str(k): float(v) for k, v in data.get("values", {}).items()},
            )
        except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
            raise ValueError(f"resume file {path}: {type(exc).__name__}: {exc}") from None
        if resume.tick < 0 or resume.incarnation < 1:
            raise ValueError(f"resume file {path}: tick and incarnation must be positive")
        return resume

    def save(self, path: str | Path) -> None:
        """Write the resume file."""
        Path(path).write_text(json.dumps(dataclasses.asdict(self) | {"values": dict(self.values)}))
