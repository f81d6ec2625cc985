"""argparse types shared by the ``twin`` commands."""

from __future__ import annotations

import argparse
from collections.abc import Callable


def bounded_int(lo: int, hi: int | None = None, what: str = "an integer") -> Callable[[str], int]:
    """An argparse ``type``: an integer in [lo, hi] (no upper bound for None); ``what`` names
    it in the error ("a port", "ms"), which argparse prints after the option's name."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {what}: {text!r}") from None
        if value < lo or (hi is not None and value > hi):
            span = f"at least {lo}" if hi is None else f"{lo} to {hi}"
            raise argparse.ArgumentTypeError(f"must be {span}, got {value}")
        return value

    return parse
