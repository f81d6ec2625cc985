"""Old spellings kept for one release (issue 24): each one used prints one line on stderr.

The command-line options (:func:`twin.service.options.renamed`) and the scenario's keys
(``run.mode``) say it the same way, once per process and spelling, so a campaign that loads
one scenario a thousand times, or a ``--rate`` given twice, still says it once.
"""

from __future__ import annotations

import sys

SAID: set[tuple[str, str]] = set()
"""(prog, old spelling) already reported in this process (tests clear it)."""


def deprecated(old: str, new: str, prog: str = "twin") -> None:
    """Say once on stderr that ``old`` is deprecated and ``new`` is its spelling now."""
    if (prog, old) in SAID:
        return
    SAID.add((prog, old))
    print(f"{prog}: {old} is deprecated, use {new}", file=sys.stderr, flush=True)
