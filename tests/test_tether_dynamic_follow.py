"""The dynamic tether plant follows any pay-out (its mesh re-laid) and rests on the sea.

Truths used: the lumped chain's own static equilibrium (``chain_equilibrium``) on the new
mesh; the quasi-static plant during a long, smooth reel-in and pay-out; a line at rest on the
sea, whose weight the sea and its ends hold up. Coarse meshes where an assertion allows.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.physics import moordyn_input, tether_mesh
from twin.physics import tether_dynamic as tdy
from twin.physics.tether import PlantTether, TetherParams

A = np.array((0.0, 0.0, 0.8))
B = np.array((23.0, 0.0, 50.8))  # the scenario's station: dx 23 m, dy 50 m
L = 57.67
DT = 0.02
EA = 2e5
W = 0.042 * 9.81


def dyn(**kw) -> TetherParams:
    return TetherParams(model="dynamic", **kw)


def _chain(segments: np.ndarray) -> tuple[tether_mesh.Mesh, np.ndarray]:
    """A mesh of these segments (m) from A to B and its chain's static equilibrium (nodes)."""
    nodes, _ = tether_mesh.chain_equilibrium(23.0, 50.0, segments, EA, W)
    x = np.column_stack((nodes[:, 0], np.zeros(len(nodes)), A[2] + nodes[:, 1]))
    mesh = tether_mesh.Mesh(
        np.concatenate(([0.0], np.cumsum(segments))), 7.5, 0.0, np.full(55, 10.0)
    )
    return mesh, x


def test_remesh_carries_a_static_line_onto_the_new_meshs_equilibrium() -> None:
    """A chain at rest with a reel of 25 x 0.3 m, re-laid with 25 x 0.4 m and its main line
    2.5 m shorter: the nodes are the new chain's own equilibrium (to 1e-9 m) and at rest;
    merely interpolated along the arc they miss it by 12 mm. A moving line re-laid on its
    own mesh is unchanged."""
    old, x_old = _chain(np.concatenate((np.full(25, 0.3), np.full(30, (L - 7.5) / 30))))
    new, x_new = _chain(np.concatenate((np.full(25, 0.4), np.full(30, (L - 10.0) / 30))))
    x, v = tether_mesh.remesh(old, x_old, np.zeros_like(x_old), new, EA)
    assert np.abs(x - x_new).max() < 1e-9 and not v.any()
    assert np.abs(tether_mesh._along(new.arc_m, old.arc_m, x_old) - x_new).max() > 0.01
    moving = np.random.default_rng(1).normal(scale=0.1, size=x_old.shape)
    moving[0] = moving[-1] = 0.0
    x, v = tether_mesh.remesh(old, x_old, moving, old, EA)
    assert np.abs(x - x_old).max() < 1e-9 and np.abs(v - moving).max() < 1e-12


def test_a_failed_re_lay_leaves_the_plant_as_it_was(monkeypatch) -> None:
    """A re-lay whose state cannot be carried raises, and the plant steps on, its MoorDyn
    system and mesh the old ones, exactly as a plant that never tried."""
    params = dyn(reel_segment_m=1.0, reel_travel_m=0.5, segments=8)
    plant, twin = (tdy.DynamicTether(params, A, B, L, None) for _ in range(2))
    for p in (plant, twin):
        p.step(A, B, L + 0.45, DT, 0.0)

    def fail(*args):
        raise ArithmeticError("the re-laid line did not converge")

    monkeypatch.setattr(tdy, "remesh", fail)
    with pytest.raises(ArithmeticError, match="re-laid"):
        plant.step(A, B, L + 0.55, DT, 0.0)
    assert plant.relays == 0
    assert plant.step(A, B, L + 0.4, DT, 0.0) == twin.step(A, B, L + 0.4, DT, 0.0)
    plant.close()
    twin.close()


@pytest.mark.parametrize("length", [0.25, 0.5, 1.0, 2.4, 2.6, 5.0, 12.0, 57.67, 80.0])
def test_every_length_has_a_mesh(length: float) -> None:
    """From the plant's shortest line to the drum's 80 m, a mesh takes the length with room
    for a tick's pay-out either way; its reel's segments are 0.3-0.5 m and its main line's no
    shorter than 0.3 m, and it costs no more segment-steps per tick than the default plant
    at the station (55 segments x 122 steps)."""
    lay = moordyn_input.layout(dyn(), length)
    room = 0.06 if length < 1.0 else 0.1  # 4.3 m/s, the drum back-driven, for 20 ms
    assert lay.length_lo_m + room <= length <= lay.length_hi_m - room
    if lay.reel_segments:
        assert 0.3 - 1e-12 <= lay.reel_min_m / lay.reel_segments
        assert lay.reel_max_m / lay.reel_segments == pytest.approx(0.5)
        assert lay.main_m / lay.segments >= 0.3 and lay.main_m >= moordyn_input.MIN_MAIN_M
        assert lay.reel_initial_m + lay.main_m == pytest.approx(length)
    station = moordyn_input.layout(dyn(), L)
    assert moordyn_input.substep_s(dyn(), station) == pytest.approx(1.639e-4, rel=1e-3)

    def cost(lay: moordyn_input.Layout) -> float:
        return (lay.reel_segments + lay.segments) * DT / moordyn_input.substep_s(dyn(), lay)

    assert cost(lay) <= cost(station) * (1.0 + 1e-9)
    with pytest.raises(ValueError, match="shortest"):
        moordyn_input.layout(dyn(), 0.2)


def test_reeling_10_m_in_and_out_is_followed_through_re_lays() -> None:
    """The default plant reels in 10 m and pays them out again (cosine ramps of 12 s, up to
    1.3 m/s), the UAV descending and climbing along the station's line of sight: the plant
    takes every length (it stopped 2.5 m from the start before), re-laid every 2.5 m. T_A
    does not jump at a re-lay (its second difference there below 0.1 N, 0.05 N measured;
    with the state merely interpolated, 9.6 N: bench/bench_tether_dynamic.py --relay); T_A
    and T_B follow the quasi-static plant within 10 and 5 % at every tick (7.1 and 3.7 %),
    5 and 0.5 % 3 s after the end (3.2 and 0.14 %)."""

    plant = tdy.DynamicTether(dyn(), A, B, L, None)
    qs = PlantTether(TetherParams())
    rows, relays = [], []
    for k in range(1, round(27.0 / DT) + 1):
        t = k * DT
        span = 5.0 * (1.0 - math.cos(math.pi * min(t, 12.0) / 12.0))
        span -= 5.0 * (1.0 - math.cos(math.pi * min(max(t - 12.0, 0.0), 12.0) / 12.0))
        ell = L - span
        b = A + (B - A) * ell / L
        before = plant.relays
        s = plant.step(A, b, ell, DT, 0.0, with_shape=False)
        assert s.length_m == ell
        if plant.relays != before:
            relays.append(k - 1)
        q = qs.solve(A, b, ell, 0.0, False)
        rows.append((s.tension_a_n, s.tension_b_n, q.tension_a_n, q.tension_b_n))
    plant.close()
    x = np.array(rows)
    assert len(relays) >= 5
    jump = np.abs(x[2:, 0] - 2.0 * x[1:-1, 0] + x[:-2, 0])
    assert max(jump[max(i - 1, 0) : i + 2].max() for i in relays) < 0.1
    error = np.abs(x[:, :2] / x[:, 2:] - 1.0)
    assert error[:, 0].max() < 0.1 and error[:, 1].max() < 0.05
    assert error[-1, 0] < 0.05 and error[-1, 1] < 0.005


def test_short_lines_down_to_the_drums_least_length() -> None:
    """Reeling in from 12 m to the drum's default least length, 0.5 m (the UAV landing along
    its line of sight): the reel shrinks, then, below 2.4 m, the line of 4 segments rescales
    them; every length is taken, and at the end T_B is the quasi-static plant's within 10 %
    (4.6 % measured: 4 lumps for a continuous line)."""
    plant = tdy.DynamicTether(dyn(), A, A + (B - A) * 12.0 / L, 12.0, None)
    qs = PlantTether(TetherParams())
    for k in range(1, round(14.0 / DT) + 1):
        ell = 12.0 - 5.75 * (1.0 - math.cos(math.pi * min(k * DT, 12.0) / 12.0))
        b = A + (B - A) * 0.99 * ell / L
        s = plant.step(A, b, ell, DT, 0.0, with_shape=False)
        assert s.length_m == ell and math.isfinite(s.tension_b_n)
    assert plant.layout.reel_segments == 0 and plant.layout.segments == 4
    assert plant.relays >= 10
    assert s.tension_b_n == pytest.approx(qs.solve(A, b, ell, 0.0, False).tension_b_n, rel=0.1)
    plant.close()


def test_a_line_lowered_onto_the_sea_rests_on_it() -> None:
    """Paid out from 12 to 20 m over 10 s between A (0.8 m up) and B 10 m out and 6.8 m up,
    the line lands on the sea and stops there (its lowest point at most 1 mm under it:
    0.12 mm measured), reported fouled; at rest the sea and the ends hold up its weight
    (within 0.1 %). The sea then heaves 0.5 m at 6 s (the boat and the UAV with it): the line
    rides it, its lowest point within 1 mm under it."""
    params = dyn(reel_segment_m=1.0, segments=10)
    a, b = A, np.array((10.0, 0.0, 6.8))
    plant = tdy.DynamicTether(params, a, b, 12.0, None)
    lowest, balance = [], []
    for k in range(1, round(26.0 / DT) + 1):
        t = k * DT
        ell = 16.0 - 4.0 * math.cos(math.pi * min(t, 10.0) / 10.0)
        sea_z = 0.5 * math.sin(2.0 * math.pi * (t - 20.0) / 6.0) if t > 20.0 else 0.0
        up = np.array((0.0, 0.0, sea_z))
        s = plant.step(a + up, b + up, ell, DT, sea_z, with_shape=False)
        lowest.append(s.clearance_m)
        if 15.0 < t <= 20.0:
            # the sea's push and what A and B hold up (the line pulls A by T_A at alpha)
            up = -s.tension_a_n * math.sin(s.alpha_rad) - s.force_on_uav[2]
            balance.append(plant.sea_push_n() + up)
    plant.close()
    assert min(lowest) > -1e-3
    assert s.regime == "fouled" and s.clearance_m <= 0.0 and s.min_segment_tension_n >= 0.0
    assert np.mean(balance) == pytest.approx(W * 20.0, rel=1e-3)
    assert max(lowest[round(20.0 / DT) :]) <= 0.0


def _twin(sets: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """A 10 s in-process sea-state-4 run: per tick the drum's length, the line's length and
    T_B, and the events' kinds."""
    from twin.contract import msgs, scenario
    from twin.coordinator import inproc

    sc = scenario.load("sea-state-4").with_overrides(sets).with_run(duration_s=10.0)
    drum, line, t_b, kinds = [], [], [], []

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "winch/state":
            drum.append(msgs.WinchState.FromString(payload).length_m)
        elif suffix == "tether/state":
            state = msgs.TetherState.FromString(payload)
            line.append(state.length_m)
            t_b.append(state.tension_b_n)
        elif suffix == "events":
            kinds.append(msgs.Event.FromString(payload).kind)

    inproc.run(sc, tap)
    return np.array(drum), np.array(line), np.array(t_b), kinds


def test_the_twins_dynamic_line_follows_the_drum_past_its_reel() -> None:
    """In the twin (sea state 4, the winch compensating the heave over 1.25 m), a dynamic line
    whose reel travels only 0.5 m either way is re-laid and keeps the drum's length at every
    tick, with no reel-limit event; its mean T_B is the quasi-static plant's within 1 %."""
    drum, line, t_b, kinds = _twin(("tether.model=dynamic", "tether.reel_travel_m=0.5"))
    assert drum.max() - drum.min() > 1.0
    assert np.array_equal(drum, line) and "reel-limit" not in kinds
    quasi = _twin(())[2]
    assert t_b.mean() == pytest.approx(quasi.mean(), rel=0.01)
