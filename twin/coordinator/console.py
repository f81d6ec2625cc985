"""What a run prints as it goes: its events, one line each, at most a few a second."""

from __future__ import annotations

import time

from rich.console import Console

EVENT_LINES_PER_S = 10
"""Event lines printed per second at most; the rest are counted and said in one line."""
TEXT_CHARS = 500
"""Longest event line printed, cut at a word (the recording keeps the text whole)."""


def first_line(text: str) -> str:
    """An event's first line, for the console (what follows, a traceback, is for the
    recording), at most TEXT_CHARS long: cut at a word, never inside a number."""
    line = text.split("\n", 1)[0]
    if len(line) <= TEXT_CHARS:
        return line
    cut = line.rfind(" ", 0, TEXT_CHARS)
    return line[: cut if cut > 0 else TEXT_CHARS] + " ..."


class EventLines:
    """Event lines for the console, at most ``per_s`` a second: a flood of (forged) events
    must not flood the terminal. What is held back is counted and said in one line."""

    def __init__(self, console: Console, per_s: int = EVENT_LINES_PER_S) -> None:
        self.console = console
        self.per_s = per_s
        self._second = time.monotonic()
        self._shown = 0
        self._held = 0

    def show(self, line: str) -> None:
        """Print ``line`` (rich markup, already escaped) unless this second's lines are used."""
        self.flush()
        if self._shown < self.per_s:
            self._shown += 1
            self.console.print(line)
        else:
            self._held += 1

    def flush(self, final: bool = False) -> None:
        """Once the second is over (or at the end), say how many lines were held back."""
        now = time.monotonic()
        if not final and now - self._second < 1.0:
            return
        if self._held:
            self.console.print(
                f"[yellow]... {self._held} more events not shown (all are counted in the "
                "summary and kept in the recording)"
            )
        self._second, self._shown, self._held = now, 0, 0
