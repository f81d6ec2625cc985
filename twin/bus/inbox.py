"""A subscription whose samples wait in Zenoh's queue until taken (:class:`Inbox`), and
when the router took a sample in (:func:`routed_at_s`)."""

from __future__ import annotations

from collections.abc import Callable

import zenoh

from twin.bus.trust import sample_zid


def routed_at_s(sample: zenoh.Sample) -> float | None:
    """When the router took ``sample`` in (Unix s, its clock), or None if it is unstamped.

    Zenoh's routers stamp what they forward with their hybrid logical clock (NTP64 from the
    Unix epoch).
    """
    ts = sample.timestamp
    return None if ts is None else ts.get_time_as_ntp64().as_secs_f64()


class Inbox:
    """A subscription whose samples wait in Zenoh's queue (:meth:`twin.bus.session.Bus.inbox`).

    ``stamped``: :meth:`take` gives each sample's :func:`routed_at_s` as a third element.
    """

    def __init__(
        self,
        sub: zenoh.Subscriber,
        pattern_suffix: str,
        suffix_of: Callable[[str], str],
        gate: Callable,
        stamped: bool = False,
    ) -> None:
        self._sub = sub
        self.pattern_suffix = pattern_suffix
        self._suffix_of = suffix_of
        self._stamped = stamped
        self._ready: list[tuple] = []
        self._undeclared = False
        # A stamped sample goes through the filter as (payload, stamp): it holds it opaque.
        if stamped:
            self.gate = gate(lambda s, p: self._ready.append((s, *p)))
        else:
            self.gate = gate(lambda s, p: self._ready.append((s, p)))

    def offer(self, sample: zenoh.Sample) -> None:
        """Queue a sample as if the subscription had received it (filtered the same way)."""
        if sample.kind == zenoh.SampleKind.PUT:  # a delete carries no message
            suffix = self._suffix_of(str(sample.key_expr))
            data = sample.payload.to_bytes()
            if self._stamped:
                data = (data, routed_at_s(sample))
            self.gate.offer(suffix, sample_zid(sample), data)

    def undeclare(self) -> None:
        """Stop the subscription and drop what it queued (Zenoh refuses to take from an
        undeclared subscriber). Idempotent."""
        if not self._undeclared:
            self._undeclared = True
            self._sub.undeclare()

    def take(self, max_n: int = 5000) -> list[tuple]:
        """Up to ``max_n`` queued trusted (suffix, payload) pairs, oldest first; [] when empty.
        Stamped: (suffix, payload, routed_at_s) triples."""
        self.gate.flush()
        # At most max_n pulled a call, delivered or not: a flood the filter drops (a stranger's)
        # must not keep the caller in here, away from its health reports (issue 25).
        for _ in range(max(0, max_n - len(self._ready))):
            sample = self._sub.try_recv()
            if sample is None:
                break
            self.offer(sample)
        with self.gate.lock:
            out, self._ready = self._ready[:max_n], self._ready[max_n:]
        return out
