"""The UAV's coupling low-pass (``twin.physics.coupling``): its response against the analog
Butterworth's through the bilinear transform, its settled start, its checkpoint, bad input;
and the UAV service using it only with the dynamic tether."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.contract import msgs, scenario
from twin.contract.checkpoint import flatten, unflatten
from twin.physics.coupling import ForceLowPass
from twin.service.messages import xyz
from twin.services.uav import Uav

DT = 0.02


def _gain(cutoff_hz: float, f_hz: float, ticks: int = 6000) -> float:
    """Measured amplitude ratio of a sine on each axis after the transient."""
    lp = ForceLowPass(cutoff_hz, DT)
    t = np.arange(ticks) * DT
    x = np.sin(2 * math.pi * f_hz * t)
    y = np.array([lp((10.0 * v, -3.0 * v, v))[2] for v in x])
    steady = slice(ticks // 2, None)
    return float(np.ptp(y[steady]) / np.ptp(x[steady]))


@pytest.mark.parametrize("f_hz", [0.05, 0.2, 1.0, 2.0, 4.0, 7.0, 12.0])
def test_gain_is_the_prewarped_analog_butterworth(f_hz: float) -> None:
    """The bilinear transform maps f to the analog tan(pi f T) / (pi T): the second-order
    Butterworth's |H| = 1 / sqrt(1 + (tan(pi f T) / tan(pi fc T))^4), to 1 %."""
    fc = 2.0
    ratio = math.tan(math.pi * f_hz * DT) / math.tan(math.pi * fc * DT)
    expected = 1.0 / math.sqrt(1.0 + ratio**4)
    assert _gain(fc, f_hz) == pytest.approx(expected, rel=0.01, abs=1e-4)


def test_the_line_modes_are_cut_and_the_waves_pass() -> None:
    """What the twin needs of the default 2 Hz: the sea's band (0.05-0.3 Hz) through within
    1 %, the line's 6-7 Hz loop down to under a tenth."""
    assert _gain(2.0, 0.2) > 0.99
    assert _gain(2.0, 6.5) < 0.1


def test_a_steady_pull_passes_exactly_from_the_first_tick() -> None:
    lp = ForceLowPass(2.0, DT)
    pull = (3.5, -1.25, -41.0)
    for _ in range(200):
        assert lp(pull) == pytest.approx(pull, abs=1e-12)


def test_a_restored_filter_continues_exactly() -> None:
    rng = np.random.default_rng(3)
    forces = rng.normal(0.0, 5.0, (80, 3))
    a = ForceLowPass(2.0, DT)
    for f in forces[:40]:
        a(f)
    b = ForceLowPass(2.0, DT)
    b.restore(unflatten(flatten(a.snapshot())))
    assert [a(f) for f in forces[40:]] == [b(f) for f in forces[40:]]
    fresh = ForceLowPass(2.0, DT)
    fresh.restore(ForceLowPass(2.0, DT).snapshot())  # before its first force: unstarted
    assert fresh((1.0, 2.0, 3.0)) == pytest.approx((1.0, 2.0, 3.0))


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="cutoff_hz"):
        ForceLowPass(23.0, DT)  # 0.9 x Nyquist is 22.5 Hz at 50 Hz
    with pytest.raises(ValueError, match="cutoff_hz"):
        ForceLowPass(0.0, DT)
    with pytest.raises(ValueError, match="dt_s"):
        ForceLowPass(2.0, float("nan"))
    lp = ForceLowPass(2.0, DT)
    with pytest.raises(ValueError, match="force_n"):
        lp((1.0, float("inf"), 0.0))
    with pytest.raises(ValueError, match="force_n"):
        lp((1.0, 2.0))
    with pytest.raises(ValueError, match="snapshot"):
        lp.restore({})
    with pytest.raises(ValueError, match="state"):
        lp.restore({"state": [1.0, 2.0]})
    assert lp((1.0, 2.0, 3.0)) == pytest.approx((1.0, 2.0, 3.0))  # still unstarted, usable


def test_the_scenario_keeps_the_cutoff_below_the_tick_rate() -> None:
    sc = scenario.load("sea-state-4")
    with pytest.raises(scenario.ScenarioError, match="coupling_cutoff_hz"):
        sc.with_overrides(["tether.model=dynamic", "run.rate_hz=4"])
    sc.with_overrides(["tether.model=dynamic", "tether.coupling_cutoff_hz=0", "run.rate_hz=4"])
    sc.with_overrides(["run.rate_hz=4"])  # the quasi-static line has no filter to bound


def _tether_state(k: int) -> msgs.TetherState:
    pull = (-3.0 + 2.0 * math.sin(k / 3.0), 0.5, -40.0 + 6.0 * math.sin(1.7 * k))
    return msgs.TetherState(force_on_uav=msgs.Vector3(x=pull[0], y=pull[1], z=pull[2]))


def _steps(uav: Uav, first: int, ticks: int) -> list[bytes]:
    out = []
    for k in range(first, first + ticks):
        inputs = {} if k == uav.first_tick else {"tether/state": _tether_state(k - 1)}
        out.append(uav.step(k, k * DT, DT, inputs)["uav/state"].SerializeToString())
    return out


def test_the_uav_filters_only_the_dynamic_lines_pull_and_restores_it() -> None:
    """With the dynamic tether the UAV integrates the low-passed pull (its flight differs
    from one fed the raw pull), and a UAV restored from its checkpoint flies on exactly."""
    dynamic = scenario.load("sea-state-4").with_overrides(["tether.model=dynamic"])
    raw = dynamic.with_overrides(["tether.coupling_cutoff_hz=0"])
    assert Uav(scenario.load("sea-state-4")).coupling is None
    assert Uav(raw).coupling is None
    filtered = Uav(dynamic)
    assert filtered.coupling is not None
    assert _steps(filtered, 0, 60) != _steps(Uav(raw), 0, 60)
    fresh = Uav(dynamic)
    fresh.restore(unflatten(flatten(unflatten(filtered.checkpoint()))))
    assert _steps(filtered, 60, 40) == _steps(fresh, 60, 40)


def test_the_uav_filter_starts_on_the_first_real_pull() -> None:
    """Steps without a ``tether/state`` yet (real time: the line's first sample not there)
    feel no pull and leave the filter unstarted: it settles on the first real pull instead of
    on zero, which would pass the line's whole 40 N in as a step."""
    uav = Uav(scenario.load("sea-state-4").with_overrides(["tether.model=dynamic"]))
    for k in range(1, 4):
        uav.step(k, k * DT, DT, {})
    assert uav.coupling.snapshot() == {"state": []}
    uav.step(4, 4 * DT, DT, {"tether/state": _tether_state(0)})
    settled = ForceLowPass(uav.scenario.tether.coupling_cutoff_hz, DT)
    settled(xyz(_tether_state(0).force_on_uav))
    assert uav.coupling.snapshot() == settled.snapshot()
