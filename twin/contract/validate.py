"""Checks every received message must pass before a service uses it.

A message is rejected (never used, counted in health) when its payload does not decode as the
key's type, when any number in it is NaN or infinite, or when a field is outside its physical
range. Sequence and time checks need per-key state and live in :class:`SeqTracker`.
"""

from __future__ import annotations

import math
import operator
import sys
from collections.abc import Callable
from dataclasses import dataclass

from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError, Message

from twin.contract import msgs
from twin.physics.sea import HS_RANGE_M, TP_RANGE_S


class InvalidMessage(ValueError):
    """A received message that must not be used; ``kind`` is a short machine-readable reason."""

    def __init__(self, kind: str, text: str) -> None:
        super().__init__(text)
        self.kind = kind


_FLOAT_TYPES = (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT)
_BIG_M = 1e5  # positions beyond 100 km from the origin are not this twin's world

# (field, lo, hi) per message type; dotted names reach into Vector3 fields (all components).
RANGES: dict[type[Message], tuple[tuple[str, float, float], ...]] = {
    msgs.Clock: (("sim_time_s", 0.0, 1e9), ("dt_s", 1e-6, 10.0)),
    msgs.UsvState: (
        ("winch_point", -_BIG_M, _BIG_M),
        ("winch_velocity", -50.0, 50.0),
        ("heave_m", -30.0, 30.0),
        ("sea_surface_z_m", -30.0, 30.0),
        ("hs_m", *HS_RANGE_M),
        ("tp_s", *TP_RANGE_S),
    ),
    msgs.WindState: (("velocity", -100.0, 100.0), ("mean_speed", 0.0, 100.0)),
    msgs.WinchCommand: (("length_ref_m", 0.0, 1e4), ("rate_ff_mps", -50.0, 50.0)),
    msgs.WinchState: (
        ("length_m", 0.0, 1e4),
        ("rate_mps", -50.0, 50.0),
        ("tension_n", 0.0, 1e6),
    ),
    msgs.TetherState: (
        ("length_m", 0.0, 1e4),
        ("tension_a_n", 0.0, 1e7),
        ("tension_b_n", 0.0, 1e7),
        ("min_segment_tension_n", 0.0, 1e7),
        ("alpha_rad", -math.pi / 2, math.pi / 2),
        ("beta_rad", -math.pi / 2, math.pi / 2),
        ("force_on_uav", -1e7, 1e7),
    ),
    msgs.UavState: (
        ("position", -_BIG_M, _BIG_M),
        ("velocity", -100.0, 100.0),
        ("thrust_n", 0.0, 1e5),
        ("electrical_power_w", -1e6, 1e6),
    ),
    msgs.PowerState: (
        ("demand_w", 0.0, 1e6),
        ("wanted_w", 0.0, 1e6),
        ("supply_v", 0.0, 1e5),
        ("v_uav_v", 0.0, 1e5),
        ("current_a", 0.0, 1e4),
        ("p_supply_w", 0.0, 1e7),
        ("p_delivered_w", 0.0, 1e7),
        ("line_loss_w", 0.0, 1e7),
        ("fraction", 0.0, 1.0),
        ("energised_length_m", 0.0, 1e4),
        ("loop_resistance_ohm", 0.0, 1e6),
        ("conductor_temp_c", -100.0, 2000.0),
        ("supply_energy_j", 0.0, 1e12),
        ("uav_energy_j", 0.0, 1e12),
        ("line_loss_j", 0.0, 1e12),
    ),
    msgs.UavSetpoint: (("position", -_BIG_M, _BIG_M), ("velocity_ff", -50.0, 50.0)),
    msgs.PlannerReference: (("length_ref_m", 0.0, 1e4), ("tension_limit", 0.0, 10.0)),
}


def _is_map(fd: FieldDescriptor) -> bool:
    return fd.type == FieldDescriptor.TYPE_MESSAGE and fd.message_type.GetOptions().map_entry


@dataclass(frozen=True)
class _Plan:
    """Where the floats of one message type are: precomputed so a check is a few C calls.

    ``flat`` gets every float outside repeated fields and maps (dotted paths into nested
    messages) in one ``attrgetter`` call.
    """

    paths: tuple[str, ...]
    flat: Callable[[Message], tuple[float, ...]]
    repeated: tuple[tuple[str, _Plan], ...]
    maps: tuple[str, ...]

    @staticmethod
    def of(descriptor) -> _Plan:
        plan = _PLANS.get(descriptor)
        if plan is None:
            paths = tuple(_flat_paths(descriptor))
            plan = _PLANS[descriptor] = _Plan(
                paths=paths,
                flat=_getter(paths),
                repeated=tuple(
                    (f.name, _Plan.of(f.message_type))
                    for f in descriptor.fields
                    if f.type == FieldDescriptor.TYPE_MESSAGE and f.is_repeated and not _is_map(f)
                ),
                maps=tuple(f.name for f in descriptor.fields if _is_map(f)),
            )
        return plan

    def values(self, msg: Message):
        """Every float in ``msg`` with its path, lazily (the slow, error-reporting path)."""
        yield from zip(self.paths, self.flat(msg), strict=True)
        for name, sub in self.repeated:
            for i, item in enumerate(getattr(msg, name)):
                for path, v in sub.values(item):
                    yield f"{name}[{i}].{path}", v
        for name in self.maps:
            for k, v in getattr(msg, name).items():
                if isinstance(v, float):
                    yield f"{name}[{k}]", v

    def total(self, msg: Message) -> float:
        """The sum of every float: finite if every float is (NaN and inf propagate)."""
        s = sum(self.flat(msg))
        for name, sub in self.repeated:
            s += sum(map(sub.total, getattr(msg, name)))
        for name in self.maps:
            s += sum(v for v in getattr(msg, name).values() if isinstance(v, float))
        return s


def _getter(paths: tuple[str, ...]) -> Callable[[Message], tuple[float, ...]]:
    """A function returning the values at dotted ``paths`` as a tuple, in one C call."""
    if len(paths) > 1:
        return operator.attrgetter(*paths)
    one = operator.attrgetter(*paths) if paths else None  # of one path: the bare value

    def get(msg: Message) -> tuple[float, ...]:
        return (one(msg),) if one else ()

    return get


def _flat_paths(descriptor, prefix: str = ""):
    """Dotted paths of the float fields of ``descriptor``, through singular sub-messages."""
    for f in descriptor.fields:
        if f.type in _FLOAT_TYPES and not f.is_repeated:
            yield prefix + f.name
        elif f.type == FieldDescriptor.TYPE_MESSAGE and not f.is_repeated:
            yield from _flat_paths(f.message_type, f"{prefix}{f.name}.")


_PLANS: dict[object, _Plan] = {}


def _check_finite(msg: Message) -> None:
    """Every float in ``msg`` (nested, repeated and map values included) is finite."""
    plan = _Plan.of(msg.DESCRIPTOR)
    if not math.isfinite(plan.total(msg)):
        # The sum can also overflow with every term finite: only a non-finite term rejects.
        bad = next(((p, v) for p, v in plan.values(msg) if not math.isfinite(v)), None)
        if bad is not None:
            raise InvalidMessage("non-finite", f"{bad[0]} is {bad[1]}")


@dataclass(frozen=True)
class _Range:
    """One RANGES entry compiled: ``values`` gets the field (all components of a Vector3)."""

    name: str
    lo: float
    hi: float
    values: Callable[[Message], tuple[float, ...]]


def _compile_ranges(cls: type[Message]) -> tuple[_Range, ...]:
    compiled = []
    for name, lo, hi in RANGES.get(cls, ()):
        vector = cls.DESCRIPTOR.fields_by_name[name].type == FieldDescriptor.TYPE_MESSAGE
        paths = tuple(f"{name}.{c}" for c in "xyz") if vector else (name,)
        compiled.append(_Range(name, lo, hi, _getter(paths)))
    return tuple(compiled)


_RANGES = {cls: _compile_ranges(cls) for cls in RANGES}


def _check_ranges(msg: Message) -> None:
    for r in _RANGES.get(type(msg), ()):
        values = r.values(msg)
        if min(values) < r.lo or max(values) > r.hi:
            v = next(v for v in values if not (r.lo <= v <= r.hi))
            raise InvalidMessage(
                "out-of-range", f"{type(msg).__name__}.{r.name}={v!r} outside [{r.lo}, {r.hi}]"
            )


def decode(cls: type[Message], payload: bytes) -> Message:
    """Parse and check one payload; raises :class:`InvalidMessage` with the reason."""
    msg = cls()
    try:
        msg.ParseFromString(payload)
    except (DecodeError, RuntimeWarning, ValueError) as exc:
        raise InvalidMessage("malformed", f"not a {cls.DESCRIPTOR.full_name}: {exc}") from None
    return checked(cls, msg)


def checked(cls: type[Message], msg: Message) -> Message:
    """``msg`` (a ``cls``, decoded or handed over in one process) if it passes every check
    of :func:`decode` after the parse; raises :class:`InvalidMessage` with the reason."""
    if type(msg) is not cls:
        raise InvalidMessage("malformed", f"not a {cls.DESCRIPTOR.full_name}: {type(msg)}")
    if not msg.HasField("header"):
        raise InvalidMessage("no-header", f"{cls.DESCRIPTOR.full_name} without a header")
    plan = _Plan.of(msg.DESCRIPTOR)
    lo, hi = _bounds(cls, plan)
    flat = plan.flat(msg)
    # One pass in C over the flat floats, finite and in range at once (NaN fails both
    # comparisons, an infinity its bound); only a message that fails it, or whose repeated
    # and map floats do not sum to a finite value, takes the checks that name the reason.
    if all(map(operator.le, lo, flat)) and all(map(operator.le, flat, hi)):
        if not (plan.repeated or plan.maps) or math.isfinite(plan.total(msg)):
            return msg
    _check_finite(msg)
    _check_ranges(msg)
    return msg


class Handed:
    """A message handed over in one process to each of its readers (``twin.coordinator.inproc``):
    checked (:func:`checked`) at the first reader's ask, the verdict kept for the others."""

    __slots__ = ("_cls", "_error", "msg")

    def __init__(self, msg: Message) -> None:
        self.msg = msg
        self._cls: type[Message] | None = None
        self._error: InvalidMessage | None = None

    def checked(self, cls: type[Message]) -> Message:
        """:func:`checked` of the message as a ``cls``, computed once per ``cls``."""
        if cls is not self._cls:
            try:
                checked(cls, self.msg)
                self._error = None
            except InvalidMessage as err:
                self._error = err
            self._cls = cls
        if self._error is not None:
            raise self._error
        return self.msg


_BOUNDS: dict[type[Message], tuple[tuple[float, ...], tuple[float, ...]]] = {}


def _bounds(cls: type[Message], plan: _Plan) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Per flat float of ``cls`` (``plan.paths``), its RANGES bounds, else +-the largest
    double (finite): the limits of :func:`checked`'s one pass."""
    bounds = _BOUNDS.get(cls)
    if bounds is None:
        big = sys.float_info.max
        lo, hi = dict.fromkeys(plan.paths, -big), dict.fromkeys(plan.paths, big)
        for name, r_lo, r_hi in RANGES.get(cls, ()):
            for path in (p for p in plan.paths if p == name or p.startswith(name + ".")):
                lo[path], hi[path] = max(lo[path], r_lo), min(hi[path], r_hi)
        bounds = _BOUNDS[cls] = (tuple(lo.values()), tuple(hi.values()))
    return bounds


@dataclass
class SeqTracker:
    """Per-key sequence and time checks: gaps count as dropped, repeats and rewinds reject."""

    last_seq: int | None = None
    last_time_s: float = -math.inf
    dropped: int = 0

    def check(self, header: msgs.Header) -> None:
        """Raise InvalidMessage for a duplicate or out-of-order message; count gaps."""
        seq, t = header.seq, header.sim_time_s
        if self.last_seq is not None:
            if seq <= self.last_seq:
                raise InvalidMessage(
                    "duplicate" if seq == self.last_seq else "out-of-order",
                    f"seq {seq} after {self.last_seq}",
                )
            if t < self.last_time_s:
                raise InvalidMessage("time-rewind", f"sim time {t} after {self.last_time_s}")
            self.dropped += seq - self.last_seq - 1
        self.last_seq, self.last_time_s = seq, t
