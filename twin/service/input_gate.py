"""What every receiver does with a payload before using it: decode, check, track its sequence.

One :class:`InputGate` per receiving process (a service, the MAVLink bridge). Sequence numbers
are tracked per key and source, so a stranger's stamps cannot poison the real provider's; a
rejection is counted, handed to the receiver as its last error and reported as a
``rejected-input`` event at the 1st, 2nd, 4th, 8th, ... one, so a flood stays visible
without flooding the log itself.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping

from google.protobuf.message import Message

from twin.contract.validate import Handed, InvalidMessage, SeqTracker, decode

MAX_SOURCES = 256
"""Distinct (key, source) pairs tracked; more is a flood, not a twin. A twin has one source per
key and process of its provider (``<name>``, ``<name>#<n>`` after each restart, up to
``max_restarts``); a receiver that cannot evict lost providers (the MAVLink bridge has no
liveliness watch) must still take a restarted planner's setpoints after many restarts, which
64 did not leave room for. 256 trackers are a few tens of kB."""


class InputGate:
    """Decode and check payloads of known keys; count and report the rejected ones.

    types: key suffix -> message class; event(kind, text): report one (throttled) event;
    error(text): every rejection's reason, for the receiver's ``Health.last_error``.
    """

    def __init__(
        self,
        types: Mapping[str, type[Message]],
        event: Callable[[str, str], None],
        error: Callable[[str], None],
    ) -> None:
        self.types = dict(types)
        self._event = event
        self._error = error
        self.rejected = 0
        self._trackers: dict[tuple[str, str], SeqTracker] = {}
        self._forgotten_dropped = 0  # gaps counted by trackers since forgotten

    def accept(
        self,
        suffix: str,
        payload: bytes | Handed,
        check: Callable[[Message], None] | None = None,
    ) -> Message | None:
        """The decoded message, or None if the key is not read here or the payload is rejected.

        ``check`` raises InvalidMessage for a message that parses but must be refused; it runs
        before the sequence tracker, so a refused message takes no sequence number.
        """
        cls = self.types.get(suffix)
        if cls is None:
            return None
        try:
            # Else a message handed over in one process (twin.coordinator.inproc), unparsed.
            msg = decode(cls, payload) if isinstance(payload, bytes) else payload.checked(cls)
            if check is not None:
                check(msg)
            self._tracker(suffix, msg.header.source).check(msg.header)
        except InvalidMessage as err:
            self.reject(suffix, err)
            return None
        return msg

    def _tracker(self, suffix: str, source: str) -> SeqTracker:
        tracker = self._trackers.get((suffix, source))
        if tracker is None:
            if len(self._trackers) >= MAX_SOURCES:
                raise InvalidMessage("too-many-sources", f"source {source!r}")
            tracker = self._trackers[(suffix, source)] = SeqTracker()
        return tracker

    def reject(self, suffix: str, err: InvalidMessage) -> None:
        """Count one rejection (``suffix`` "" when no key is known) and report it if due."""
        self.rejected += 1
        text = f"{suffix}: {err.kind}: {err}" if suffix else f"{err.kind}: {err}"
        self._error(text)
        if self.rejected & (self.rejected - 1) == 0:
            self._event("rejected-input", f"{text} (rejected so far: {self.rejected})")

    def forget(self, keys: Iterable[str]) -> None:
        """Drop the trackers of these keys (a lost provider's: its restart starts afresh, the
        table keeps room); what they counted as dropped stays counted."""
        keys = set(keys)
        for tk in [tk for tk in self._trackers if tk[0] in keys]:
            self._forgotten_dropped += self._trackers.pop(tk).dropped

    @property
    def dropped(self) -> int:
        """Sequence gaps seen so far, over every source."""
        return self._forgotten_dropped + sum(t.dropped for t in self._trackers.values())
