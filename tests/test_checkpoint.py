"""Checkpoint encoding: nested state <-> flat named doubles, and generator states, exactly."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from twin.contract.checkpoint import bytes_words, flatten, unflatten, words_bytes
from twin.physics.snapshot import rng_state, set_rng_state
from twin.service.stats import RunningStats

_NAMES = st.text("abcxyz_", min_size=1, max_size=6).filter(lambda s: s != "n")
_FLOATS = st.floats(allow_nan=False, allow_infinity=False)
_TREES = st.recursive(
    st.one_of(_FLOATS, st.lists(_FLOATS, max_size=4)),
    lambda children: st.dictionaries(_NAMES, children, min_size=1, max_size=4),
    max_leaves=12,
).filter(lambda t: isinstance(t, dict))


@given(_TREES)
def test_flatten_round_trips(tree) -> None:
    flat = flatten(tree)
    assert all(isinstance(v, float) for v in flat.values())
    assert unflatten(flat) == tree


def test_bad_names_and_inexact_integers_are_refused() -> None:
    with pytest.raises(ValueError, match=r"'a\.b'"):
        flatten({"a.b": 1.0})
    with pytest.raises(ValueError, match="exactly"):
        flatten({"big": 2**60})


@pytest.mark.parametrize("draws", [0, 1, 7])
def test_a_generator_continues_exactly(draws: int) -> None:
    rng = np.random.default_rng(12345)
    rng.standard_normal(draws)
    rng.integers(0, 2**32, 3, dtype=np.uint32) if draws % 2 else None  # half-used word
    words = flatten({"rng": rng_state(rng)})
    other = np.random.default_rng(1)
    set_rng_state(other, unflatten(words)["rng"])
    assert np.array_equal(rng.standard_normal(50), other.standard_normal(50))


def test_mean_resumes() -> None:
    a, b = RunningStats(), RunningStats()
    for v in (1.0, 5.0, 2.0):
        a.add(v)
    b.restore(unflatten(flatten({"m": a.snapshot()}))["m"])
    a.add(9.0)
    b.add(9.0)
    assert (a.mean, a.rms, a.max, a.n) == (b.mean, b.rms, b.max, b.n)


def _run(services, ticks, latest, first=0):
    """Step services in-process like the lockstep runner: inputs stamped k - 1."""
    dt = 0.02
    out_log = []
    for k in range(first, first + ticks):
        new = {}
        for s in services:
            ins = {} if k == s.first_tick else {i: latest[i] for i in s.inputs if i in latest}
            for key, m in s.step(k, k * dt, dt, ins).items():
                m.header.tick, m.header.sim_time_s = k, k * dt
                new[key] = m
        latest.update(new)
        out_log.append({key: m.SerializeToString() for key, m in new.items()})
    return out_log


@pytest.mark.parametrize(
    ("victim", "sets"),
    [
        ("disturbance", ()),
        ("winch", ()),
        ("winch", ("tether.model=dynamic",)),  # MoorDyn's own state, as checkpoint words
        ("uav", ()),
        ("planner", ()),
    ],
)
def test_a_restored_service_continues_exactly(victim: str, sets: tuple[str, ...]) -> None:
    """Checkpoint a service, restore it into a fresh instance: from then on it publishes
    exactly what the original would have, given the same inputs (a restart at tick c + 1
    whose initial step republishes the state at c)."""
    from twin.contract import msgs, scenario
    from twin.services.disturbance import Disturbance
    from twin.services.planner import Planner
    from twin.services.uav import Uav
    from twin.services.winch import Winch

    classes = {"disturbance": Disturbance, "winch": Winch, "uav": Uav, "planner": Planner}
    # Gusts, taut and fouled spells: every state matters.
    sc = scenario.load("slow-winch").with_overrides(sets)
    services = [cls(sc) for cls in classes.values()]
    latest: dict = {}
    _run(services, 300, latest)
    original = next(s for s in services if s.name == victim)
    values = flatten(unflatten(original.checkpoint()))  # what the supervisor would pass on
    assert all(isinstance(v, float) for v in values.values())
    cp = msgs.Checkpoint(service=victim, values=values)  # and it fits the message
    fresh = classes[victim](sc)
    fresh.restore(msgs.Checkpoint.FromString(cp.SerializeToString()).values)
    # Two twins from here: the original, and one where the victim was replaced.
    twin_b = [fresh if s is original else copy.deepcopy(s) for s in services]
    latest_b = copy.deepcopy(latest)
    a = _run(services, 200, latest, first=300)
    b = _run(twin_b, 200, latest_b, first=300)
    assert a == b
    assert original.stats() == fresh.stats()


@pytest.mark.parametrize("name", ["disturbance", "winch", "uav", "planner"])
def test_a_restart_without_a_usable_checkpoint_starts_fresh(name: str) -> None:
    """Lost before its first checkpoint (or with a broken one): the initial state, an event."""
    import importlib

    from twin.contract import scenario
    from twin.service.resume import Resume
    from twin.service.runner import resumed

    cls = getattr(importlib.import_module(f"twin.services.{name}"), name.capitalize())
    sc = scenario.load("sea-state-4")
    fresh = cls(sc)
    for values in ({}, {"model.x": 1.0}):
        svc = resumed(cls(sc), Resume(tick=40, incarnation=1, values=values))
        assert svc.first_tick == 40
        (event,) = svc.take_events()
        assert event.kind == "restart-fresh" and "initial state" in event.text
        assert svc.checkpoint() == fresh.checkpoint()


@given(st.binary(max_size=200))
def test_bytes_travel_as_exact_words(data: bytes) -> None:
    words = bytes_words(data)
    assert all(w == int(w) and 0 <= w < 2**48 for w in words)
    assert words_bytes(unflatten(flatten({"b": words}))["b"]) == data


def test_words_that_are_no_bytes_encoding_are_refused() -> None:
    good = bytes_words(b"tether")
    for bad in ([], [7.0, *good[1:]], [6.0, 0.5], [6.0, 2.0**48], [-1.0]):
        with pytest.raises(ValueError):
            words_bytes(bad)
