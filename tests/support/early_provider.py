"""A ``disturbance`` device that reports its health from its start, before any clock: what
a device written from docs/interfaces.md with plain publishers may do (the kit's provider
waits for the first clock). examples/provider_disturbance.py as it is, on a kit provider
that does so; run by tests/test_early_device.py as ``python -m tests.support.early_provider``
with the repository, examples/ and the kit (kit/src) on ``PYTHONPATH``."""

from __future__ import annotations

import sys
import time

import provider_disturbance as template
from tethertwin_msgs import provider
from tethertwin_msgs.lifecycle import StopFlag

EARLY_HEALTH_S = 1.0
"""Its health before the first clock, from the moment it joined (s)."""


class EarlyHealth(provider.Provider):
    """The kit's provider, but its health goes out at once and every EARLY_HEALTH_S until
    the first clock."""

    def _loop(self, stop: StopFlag) -> None:
        due = time.monotonic()
        while self.clock is None and not stop.is_set():
            if time.monotonic() >= due:
                self._health()
                due += EARLY_HEALTH_S
            self._drain(timeout_s=0.005)
        super()._loop(stop)


if __name__ == "__main__":
    provider.Provider = EarlyHealth  # what the template's provider.serve runs
    provider.RETRY_S = 0.05  # it joins as soon as the router listens, well before the recorder
    sys.exit(template.main())
