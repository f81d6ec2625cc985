"""What a :class:`twin.bus.session.Bus` puts on a key: the payload's bytes and encoding, and
the declared :class:`Publisher` that sends them."""

from __future__ import annotations

import itertools

import zenoh
import zenoh.ext
from google.protobuf.message import Message

from twin.contract.msgs import message_type_for

Payload = Message | bytes | bytearray | memoryview


def encoding_for(suffix: str) -> zenoh.Encoding:
    """application/protobuf with the message's full name as schema, when the key is known."""
    cls = message_type_for(suffix)
    if cls is None:
        return zenoh.Encoding.APPLICATION_OCTET_STREAM
    return zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(cls.DESCRIPTOR.full_name)


def serialise(suffix: str, msg: Payload) -> bytes:
    """Bytes to put on ``suffix``; a message must be of the type
    :data:`twin.contract.msgs.KEYS` says."""
    if isinstance(msg, Message):
        expected = message_type_for(suffix)
        if expected is not None and not isinstance(msg, expected):
            raise TypeError(
                f"key {suffix!r} carries {expected.DESCRIPTOR.full_name}, "
                f"not {msg.DESCRIPTOR.full_name}"
            )
        return msg.SerializeToString(deterministic=True)  # map fields in key order
    if isinstance(msg, bytes | bytearray | memoryview):
        return bytes(msg)
    raise TypeError(f"payload must be a protobuf message or bytes, not {type(msg).__name__}")


class Publisher:
    """A declared publisher on one key: reliable, congestion control BLOCK, source info set.

    ``put`` blocks when the network queues towards a subscriber are full, instead of dropping.
    A subscriber declared elsewhere only receives puts made after its declaration reached the
    router; wait for the subscriber's liveliness token first
    (:meth:`~twin.bus.session.Bus.wait_alive`). Zenoh's own matching status cannot tell: a
    client's publisher reports "matched" from the start.
    """

    def __init__(self, zpub: zenoh.Publisher | zenoh.ext.AdvancedPublisher, suffix: str) -> None:
        self._pub = zpub
        self.suffix = suffix
        # An advanced publisher stamps its source info itself; a plain one is told to.
        self._id = None if isinstance(zpub, zenoh.ext.AdvancedPublisher) else zpub.id
        self._sn = itertools.count(1)

    @property
    def key_expr(self) -> str:
        """The full key this publisher puts on."""
        return str(self._pub.key_expr)

    def put(self, msg: Payload) -> None:
        """Publish a protobuf message (serialised here) or pre-serialised bytes."""
        data = serialise(self.suffix, msg)
        if self._id is None:
            self._pub.put(data)
        else:
            self._pub.put(data, source_info=zenoh.SourceInfo(self._id, next(self._sn)))

    def undeclare(self) -> None:
        """Stop publishing on this key."""
        self._pub.undeclare()
