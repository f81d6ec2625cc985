"""Message validation: every decoder and check, fuzzed; nothing but InvalidMessage escapes."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.contract import msgs
from twin.contract.validate import InvalidMessage, SeqTracker, decode

TYPES = sorted({cls for cls in msgs.KEYS.values()}, key=lambda c: c.__name__)


def _stamped(msg):
    msg.header.seq, msg.header.source = 1, "test"
    return msg


@settings(max_examples=400, deadline=None)
@given(cls=st.sampled_from(TYPES), payload=st.binary(max_size=200))
def test_random_bytes_never_escape(cls, payload: bytes) -> None:
    try:
        decode(cls, payload)
    except InvalidMessage as err:
        assert err.kind in {"malformed", "no-header", "non-finite", "out-of-range"}


@settings(max_examples=200, deadline=None)
@given(
    value=st.floats(allow_nan=True, allow_infinity=True),
    field=st.sampled_from(["length_ref_m", "rate_ff_mps"]),
)
def test_winch_command_values(value: float, field: str) -> None:
    msg = _stamped(msgs.WinchCommand())
    setattr(msg, field, value)
    lo, hi = {"length_ref_m": (0.0, 1e4), "rate_ff_mps": (-50.0, 50.0)}[field]
    if math.isfinite(value) and lo <= value <= hi:
        assert getattr(decode(msgs.WinchCommand, msg.SerializeToString()), field) == value
    else:
        with pytest.raises(InvalidMessage):
            decode(msgs.WinchCommand, msg.SerializeToString())


def test_nested_and_repeated_non_finite() -> None:
    msg = _stamped(msgs.TetherState(shape=[msgs.Vector3(x=1.0)] * 5))
    msg.shape[3].z = math.nan
    with pytest.raises(InvalidMessage, match=r"shape\[3\]\.z"):
        decode(msgs.TetherState, msg.SerializeToString())
    health = _stamped(msgs.Health())
    health.stats["energy_j"] = math.inf
    with pytest.raises(InvalidMessage, match="stats"):
        decode(msgs.Health, health.SerializeToString())


def test_sequence_checks() -> None:
    t = SeqTracker()
    for seq in (0, 1, 2, 5):
        t.check(msgs.Header(seq=seq, sim_time_s=float(seq)))
    assert t.dropped == 2
    with pytest.raises(InvalidMessage, match="seq") as dup:
        t.check(msgs.Header(seq=5, sim_time_s=5.0))
    assert dup.value.kind == "duplicate"
    with pytest.raises(InvalidMessage) as old:
        t.check(msgs.Header(seq=3, sim_time_s=3.0))
    assert old.value.kind == "out-of-order"
    with pytest.raises(InvalidMessage) as rewind:
        t.check(msgs.Header(seq=6, sim_time_s=1.0))
    assert rewind.value.kind == "time-rewind"


def _all_floats(msg):
    """Every float of a message by protobuf reflection: an independent walk for the oracle."""
    for fd, value in msg.ListFields():
        if fd.message_type is not None and fd.message_type.GetOptions().map_entry:
            yield from (v for v in value.values() if isinstance(v, float))
        elif fd.message_type is not None:
            for item in value if fd.is_repeated else (value,):
                yield from _all_floats(item)
        elif isinstance(value, float):
            yield value


_EXTREME = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, math.inf, -math.inf, math.nan]),
)


@settings(max_examples=300, deadline=None)
@given(shape=st.lists(st.tuples(_EXTREME, _EXTREME, _EXTREME), max_size=6), a_m=_EXTREME)
def test_non_finite_check_matches_a_full_walk(shape, a_m) -> None:
    # Fields without a range: only non-finite values reject, even when the sum overflows.
    msg = _stamped(msgs.TetherState(a_m=a_m))
    for x, y, z in shape:
        msg.shape.add(x=x, y=y, z=z)
    finite = all(math.isfinite(v) for v in _all_floats(msg))
    if finite:
        decode(msgs.TetherState, msg.SerializeToString())
    else:
        with pytest.raises(InvalidMessage) as err:
            decode(msgs.TetherState, msg.SerializeToString())
        assert err.value.kind == "non-finite"


_EDGES = (0.0, -0.0, 1.0, -1.0, 30.0, 30.000000000000004, 1e5, -1e5, 1e7, 1.6, 1e308)
_EDGES += (math.inf, -math.inf, math.nan, 5e-324)


@settings(max_examples=300, deadline=None)
@given(
    cls=st.sampled_from([msgs.UsvState, msgs.TetherState, msgs.UavState, msgs.WinchCommand]),
    picks=st.lists(st.tuples(st.integers(0, 50), st.sampled_from(_EDGES)), max_size=4),
    shape=st.lists(st.sampled_from(_EDGES), max_size=3),
)
def test_checked_gives_decodes_verdict(cls, picks, shape) -> None:
    """The check of a message handed over in one process (``checked``: one pass over the
    floats) accepts and rejects exactly as ``decode`` of its bytes, with the same reason."""
    from twin.contract.validate import _Plan, checked

    msg = cls()
    msg.header.source = "x"
    paths = _Plan.of(cls.DESCRIPTOR).paths
    for i, value in picks:
        *parents, name = paths[i % len(paths)].split(".")
        target = msg
        for p in parents:
            target = getattr(target, p)
        setattr(target, name, value)
    if cls is msgs.TetherState:
        for v in shape:
            msg.shape.add(x=v)

    def verdict(check):
        try:
            check()
        except InvalidMessage as err:
            return err.kind, str(err)
        return None

    assert verdict(lambda: checked(cls, msg)) == verdict(
        lambda: decode(cls, msg.SerializeToString())
    )
