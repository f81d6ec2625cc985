"""``python tests/_supervised.py launch ...``: ``twin`` whose launcher holds ``alive/supervisor``.

Clocks are pinned to the session holding that token (twin.runtime.bus). Until
twin/runtime/launch.py declares it itself, the hostile tests run the launcher through this
wrapper; afterwards it changes nothing (a second token of the same session is the same holder).
"""

from __future__ import annotations

import sys

import twin.runtime.launch
from twin import cli
from twin.runtime.bus import SUPERVISOR, Bus


def _with_token(make):
    def opened(*args, **kwargs) -> Bus:
        bus = make(*args, **kwargs)
        bus.declare_token(f"alive/{SUPERVISOR}")
        return bus

    return opened


twin.runtime.launch.Bus = _with_token(twin.runtime.launch.Bus)
twin.runtime.launch.start_router = _with_token(twin.runtime.launch.start_router)

if __name__ == "__main__":
    sys.exit(cli.main())
