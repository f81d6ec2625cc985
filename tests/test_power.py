"""Power over the tether (twin.physics.power) against hand calculations, published AWG tables,
energy conservation, the brownout thresholds' algebra and the heat equation's solution.

Truths used: AWG 36 = 0.005 in and 4/0 = 0.46 in by definition (ASTM B258); published copper
AWG tables (20 C: AWG 10 3.277 mohm/m and 2.588 mm, AWG 20 33.31 mohm/m; AWG 10 about
46.8 g/m); 61 % IACS aluminium's resistance 100/61 of copper's; Ohm's law on hand-picked
numbers; P_in = V (V_s - V) / R for the thresholds; the exponential solution of the
first-order heat balance.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twin.physics import power

# --------------------------------------------------------------------------------------
# Conductors
# --------------------------------------------------------------------------------------


def test_awg_diameters_are_the_definitions_anchors() -> None:
    assert float(power.awg_diameter_m(36)) == pytest.approx(0.005 * 0.0254, rel=1e-12)
    assert float(power.awg_diameter_m(-3)) == pytest.approx(0.46 * 0.0254, rel=1e-12)
    # Every 6 gauges halve the diameter's square... nearly: 92^(6/39) = 2.0050.
    ratio = power.awg_diameter_m(10) / power.awg_diameter_m(16)
    assert float(ratio) == pytest.approx(2.0050, abs=1e-4)
    assert float(power.awg_diameter_m(10)) == pytest.approx(2.588e-3, rel=5e-4)
    np.testing.assert_allclose(
        power.awg_diameter_m([10, 20]),
        [float(power.awg_diameter_m(10)), float(power.awg_diameter_m(20))],
    )
    for bad in (-4, 57, math.nan):
        with pytest.raises(ValueError, match="AWG"):
            power.awg_diameter_m(bad)


def test_copper_resistance_and_mass_match_published_tables() -> None:
    for gauge, mohm_per_m in ((10, 3.277), (14, 8.286), (20, 33.31)):
        c = power.conductor(gauge, "copper", insulation_thickness_m=0.0)
        assert c.r20_ohm_per_m * 1e3 == pytest.approx(mohm_per_m, rel=2e-3)
    c10 = power.conductor(10, "copper", insulation_thickness_m=0.0)
    assert c10.mass_kg_per_m == pytest.approx(0.0468, rel=5e-3)
    assert c10.outer_diameter_m == c10.diameter_m


def test_aluminium_is_61_percent_iacs() -> None:
    cu, al = power.conductor(12, "copper"), power.conductor(12, "aluminium")
    assert al.r20_ohm_per_m / cu.r20_ohm_per_m == pytest.approx(100.0 / 61.0, rel=1e-3)
    assert al.diameter_m == cu.diameter_m
    # Aluminium's metal is 2705/8890 of copper's per metre; the insulation is the same.
    ins = cu.mass_kg_per_m - 8890.0 * cu.area_m2
    assert al.mass_kg_per_m == pytest.approx(2705.0 * al.area_m2 + ins, rel=1e-12)
    with pytest.raises(ValueError, match="material"):
        power.conductor(12, "silver")


def test_insulation_allowance_is_an_annulus() -> None:
    t, rho = 0.3e-3, 1700.0
    c = power.conductor(16, "copper", insulation_thickness_m=t, insulation_density_kg_m3=rho)
    d = c.diameter_m
    hand = 8890.0 * math.pi * d**2 / 4 + rho * math.pi * ((d + 2 * t) ** 2 - d**2) / 4
    assert c.mass_kg_per_m == pytest.approx(hand, rel=1e-12)
    assert c.outer_diameter_m == pytest.approx(d + 2 * t, rel=1e-12)


def test_resistance_follows_the_temperature_coefficient() -> None:
    # Copper from 20 C to 70 C: +50 K x 0.00393 = +19.65 %.
    assert float(power.resistance_at(1.0, 0.00393, 70.0)) == pytest.approx(1.1965, rel=1e-12)
    assert float(power.resistance_at(2.0, 0.00393, 20.0)) == 2.0


# --------------------------------------------------------------------------------------
# The line: hand calculations
# --------------------------------------------------------------------------------------


def test_hand_calculation_with_round_numbers() -> None:
    """V_s 100 V, 250 m of 0.02 ohm/m loop (R = 5 ohm), I = 2 A: V_uav = 100 - 2 x 5 = 90 V,
    P_in = 180 W, eta 0.9: P = 162 W; the loss 2^2 x 5 = 20 W, the supply 200 W."""
    s = power.solve_line(162.0, 250.0, 100.0, 0.02, 0.9, 50.0)
    assert float(s.current_a) == pytest.approx(2.0, rel=1e-12)
    assert float(s.v_uav_v) == pytest.approx(90.0, rel=1e-12)
    assert float(s.loss_w) == pytest.approx(20.0, rel=1e-12)
    assert float(s.p_supply_w) == pytest.approx(200.0, rel=1e-12)
    assert float(s.p_input_w) == pytest.approx(180.0, rel=1e-12)
    assert float(s.p_delivered_w) == pytest.approx(162.0, rel=1e-12)
    assert float(s.fraction) == pytest.approx(1.0, rel=1e-12) and not bool(s.brownout)


def test_textbook_root_and_the_paper_scale_case() -> None:
    """A 1.2 kW UAV at 100 m on 2 x AWG 16 copper from 400 V: the plain quadratic formula
    (the form the module avoids) agrees, and the drop is I R."""
    c = power.conductor(16)
    r_loop = 2.0 * c.r20_ohm_per_m
    p, eta, v_s, length = 1200.0, 0.92, 400.0, 100.0
    s = power.solve_line(p, length, v_s, r_loop, eta, 200.0)
    r = r_loop * length
    i = (v_s - math.sqrt(v_s**2 - 4 * r * p / eta)) / (2 * r)
    assert float(s.current_a) == pytest.approx(i, rel=1e-9)
    assert float(s.v_uav_v) == pytest.approx(v_s - i * r, rel=1e-12)
    assert float(s.loss_w) == pytest.approx(i * i * r, rel=1e-9)
    # About 3.3 A, a 9 V drop, 30 W lost: the numbers a designer would check on paper.
    assert 3.2 < float(s.current_a) < 3.4 and 20.0 < float(s.loss_w) < 40.0


def test_zero_length_and_zero_demand() -> None:
    s = power.solve_line([0.0, 500.0], 0.0, 48.0, 0.05, 0.8, 40.0)
    np.testing.assert_allclose(s.current_a, [0.0, 500.0 / 0.8 / 48.0], rtol=1e-12)
    np.testing.assert_array_equal(s.v_uav_v, [48.0, 48.0])
    np.testing.assert_array_equal(s.loss_w, [0.0, 0.0])
    np.testing.assert_array_equal(s.fraction, [1.0, 1.0])
    assert not s.brownout.any()


def test_broadcasts_over_ticks_and_lengths() -> None:
    demand = np.array([[100.0], [800.0]])
    length = np.array([50.0, 100.0, 200.0])
    s = power.solve_line(demand, length, 300.0, 0.03, 0.9, 150.0)
    assert s.current_a.shape == (2, 3)
    for i in range(2):
        for j in range(3):
            one = power.solve_line(demand[i, 0], length[j], 300.0, 0.03, 0.9, 150.0)
            assert s.current_a[i, j] == float(one.current_a)
    assert np.all(np.diff(s.current_a, axis=1) > 0.0)  # a longer line draws more current


def test_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="demand_w"):
        power.solve_line(-1.0, 10.0, 100.0, 0.01, 0.9, 50.0)
    with pytest.raises(ValueError, match="energised_length_m"):
        power.solve_line(1.0, math.nan, 100.0, 0.01, 0.9, 50.0)
    with pytest.raises(ValueError, match="efficiency"):
        power.solve_line(1.0, 10.0, 100.0, 0.01, 0.0, 50.0)


# --------------------------------------------------------------------------------------
# Brownout: exactly at the thresholds
# --------------------------------------------------------------------------------------

EPS = 1e-12


def test_brownout_at_v_min() -> None:
    """V_min 300 V > V_s / 2 = 200 V: the limit is the input power at V_min,
    300 x (400 - 300) / R; just below it is met, just above it is a brownout held at V_min."""
    v_s, v_min, eta, r_per_m, length = 400.0, 300.0, 0.9, 0.1, 100.0
    r = r_per_m * length
    p_crit_in = v_min * (v_s - v_min) / r
    below, above = eta * p_crit_in * (1 - EPS), eta * p_crit_in * (1 + EPS)
    s = power.solve_line([below, above, 2.0 * above], length, v_s, r_per_m, eta, v_min)
    np.testing.assert_array_equal(s.brownout, [False, True, True])
    np.testing.assert_allclose(s.v_uav_v, v_min, rtol=1e-9)
    np.testing.assert_allclose(s.p_input_w, p_crit_in, rtol=1e-9)
    np.testing.assert_allclose(s.fraction, [1.0, 1.0, 0.5], rtol=1e-9)
    assert np.all(s.v_uav_v[0] >= v_min * (1 - 1e-9))
    # The limited UAV gets what the line gives at V_min, and the loss is (V_s - V_min)^2 / R.
    np.testing.assert_allclose(s.p_delivered_w[1:], eta * p_crit_in, rtol=1e-9)
    np.testing.assert_allclose(s.loss_w[1:], (v_s - v_min) ** 2 / r, rtol=1e-9)


def test_brownout_at_the_discriminant() -> None:
    """V_min 100 V < V_s / 2: the limit is the discriminant's zero, P_in = V_s^2 / 4R at
    V = V_s / 2 (the line's maximum power transfer); just below it the low root is taken."""
    v_s, v_min, eta, r_per_m, length = 400.0, 100.0, 0.95, 0.2, 100.0
    r = r_per_m * length
    p_crit_in = v_s**2 / (4.0 * r)
    below, above = eta * p_crit_in * (1 - EPS), eta * p_crit_in * (1 + EPS)
    s = power.solve_line([below, above], length, v_s, r_per_m, eta, v_min)
    np.testing.assert_array_equal(s.brownout, [False, True])
    np.testing.assert_allclose(s.v_uav_v, v_s / 2.0, rtol=1e-5)  # sqrt of an O(EPS) margin
    np.testing.assert_allclose(s.current_a, v_s / (2.0 * r), rtol=1e-5)
    assert float(s.v_uav_v[0]) >= v_s / 2.0
    assert float(power.available_input_power_w(v_s, r, v_min)) == pytest.approx(p_crit_in)


def test_supply_below_v_min_delivers_nothing() -> None:
    s = power.solve_line([0.0, 10.0], 10.0, 40.0, 0.01, 0.9, 42.0)
    np.testing.assert_array_equal(s.brownout, [False, True])
    np.testing.assert_array_equal(s.current_a, [0.0, 0.0])
    np.testing.assert_array_equal(s.fraction, [1.0, 0.0])
    assert float(power.available_input_power_w(40.0, 0.0, 42.0)) == 0.0
    assert math.isinf(float(power.available_input_power_w(40.0, 0.0, 30.0)))


# --------------------------------------------------------------------------------------
# Energy conservation over a run
# --------------------------------------------------------------------------------------


def test_energy_is_conserved_over_a_run() -> None:
    """20 000 ticks of a varying demand and length, about a fifth of them in brownout: the supply's
    energy is the UAV's + the converter's loss + the line's loss to 1e-9, and every met
    demand is drawn at P / eta exactly."""
    rng = np.random.default_rng(26)
    n = 20_000
    dt = rng.uniform(0.005, 0.03, n)
    length = 60.0 + 40.0 * np.sin(np.linspace(0.0, 20.0, n)) + 30.0  # deployed + 30 m reel
    demand = rng.uniform(0.0, 2500.0, n)
    eta, v_s, v_min = 0.9, 400.0, 340.0
    r_per_m = 2.0 * power.conductor(22).r20_ohm_per_m
    s = power.solve_line(demand, length, v_s, r_per_m, eta, v_min)
    assert 0.05 < s.brownout.mean() < 0.6
    e_supply = np.sum(s.p_supply_w * dt)
    converter_loss = s.p_input_w - s.p_delivered_w
    e_out = np.sum((s.p_delivered_w + converter_loss + s.loss_w) * dt)
    assert e_out == pytest.approx(e_supply, rel=1e-9)
    met = ~s.brownout
    np.testing.assert_allclose(s.v_uav_v[met] * s.current_a[met], demand[met] / eta, rtol=1e-9)
    np.testing.assert_allclose(
        s.p_supply_w, s.current_a**2 * r_per_m * length + s.p_input_w, rtol=1e-9
    )


@settings(max_examples=300, deadline=None)
@given(
    p=st.floats(0.0, 1e5),
    length=st.floats(0.0, 2000.0),
    v_s=st.floats(1.0, 1000.0),
    v_min_share=st.floats(0.0, 1.2),
    r_per_m=st.floats(1e-5, 1.0),
    eta=st.floats(0.05, 1.0),
)
def test_line_invariants(
    p: float, length: float, v_s: float, v_min_share: float, r_per_m: float, eta: float
) -> None:
    """Never more than demanded, never below V_min or V_s / 2 while drawing, and a met
    demand is met at P / eta."""
    v_min = v_min_share * v_s
    s = power.solve_line(p, length, v_s, r_per_m, eta, v_min)
    i, v = float(s.current_a), float(s.v_uav_v)
    assert 0.0 <= float(s.fraction) <= 1.0
    assert float(s.p_delivered_w) <= p * (1 + 1e-9) + 1e-9
    if i > 0.0:
        assert v >= max(v_min, v_s / 2.0) * (1 - 1e-6)
    if not bool(s.brownout):
        assert float(s.p_input_w) == pytest.approx(p / eta, rel=1e-6, abs=1e-9)
    else:
        assert float(s.p_delivered_w) < p
    more = power.solve_line(p * 1.5 + 1.0, length, v_s, r_per_m, eta, v_min)
    assert float(more.current_a) >= i * (1 - 1e-12)


# --------------------------------------------------------------------------------------
# Conductor heating
# --------------------------------------------------------------------------------------


def test_steady_rise_by_hand() -> None:
    """10 A in 0.02 ohm/m: 2 W/m, through pi x 6 mm x 15 W/(m^2 K) = 0.2827 W/(m K): 7.07 K."""
    rise = float(power.steady_rise_k(10.0, 0.02, 6e-3, 15.0))
    assert rise == pytest.approx(2.0 / (math.pi * 6e-3 * 15.0), rel=1e-12)
    assert rise == pytest.approx(7.074, abs=1e-3)
    # Four times the heat for twice the current.
    assert float(power.steady_rise_k(20.0, 0.02, 6e-3)) == pytest.approx(4 * rise, rel=1e-12)


def test_rise_steps_follow_the_exponential() -> None:
    tau = power.thermal_time_constant_s(30.0, 6e-3, 15.0)
    assert tau == pytest.approx(30.0 / (15.0 * math.pi * 6e-3), rel=1e-12)
    # One time constant from cold: 1 - 1/e of the way.
    assert float(power.step_rise_k(0.0, 10.0, tau, tau)) == pytest.approx(10 * (1 - math.exp(-1)))
    # 1000 small steps are one big one (the exact solution composes).
    rise = 0.0
    for _ in range(1000):
        rise = float(power.step_rise_k(rise, 10.0, tau / 500.0, tau))
    assert rise == pytest.approx(float(power.step_rise_k(0.0, 10.0, 2.0 * tau, tau)), rel=1e-12)
    # A huge step lands on the steady rise, never beyond it (unconditionally stable).
    assert float(power.step_rise_k(3.0, 10.0, 1e6 * tau, tau)) == pytest.approx(10.0)
    # Cooling back toward 0 with the current off.
    assert 0.0 < float(power.step_rise_k(10.0, 0.0, tau, tau)) < 10.0


def test_rise_against_the_explicit_euler_solution_of_the_heat_balance() -> None:
    """C' dθ/dt = I^2 R' - h pi D θ, integrated by tiny Euler steps, matches the stepper."""
    c_heat, d, h, i, r = 40.0, 5e-3, 15.0, 6.0, 0.03
    tau = power.thermal_time_constant_s(c_heat, d, h)
    ss = float(power.steady_rise_k(i, r, d, h))
    theta, dt = 0.0, tau / 20000.0
    for _ in range(20000):
        theta += dt * (i * i * r - h * math.pi * d * theta) / c_heat
    assert float(power.step_rise_k(0.0, ss, tau, tau)) == pytest.approx(theta, rel=1e-4)


def test_over_temperature_against_the_rating() -> None:
    temp, over = power.over_temperature([10.0, 60.0, 80.0], 30.0, 90.0)
    np.testing.assert_array_equal(temp, [40.0, 90.0, 110.0])
    np.testing.assert_array_equal(over, [False, False, True])


# --------------------------------------------------------------------------------------
# The line's build: lambda from the design
# --------------------------------------------------------------------------------------


def test_line_mass_is_the_sum_of_its_parts() -> None:
    wire = power.conductor(18, "copper")
    area_sm, rho_sm, t_j, rho_j = 3.0e-6, 1440.0, 0.5e-3, 1200.0
    b = power.line_build(wire, area_sm, rho_sm, t_j, rho_j)
    core = (2 * math.pi * wire.outer_diameter_m**2 / 4 + area_sm) / power.FILL_FACTOR
    d = math.sqrt(4 * core / math.pi) + 2 * t_j
    jacket = rho_j * math.pi * (d**2 - (d - 2 * t_j) ** 2) / 4
    assert b.outer_diameter_m == pytest.approx(d, rel=1e-12)
    assert b.mass_kg_per_m == pytest.approx(2 * wire.mass_kg_per_m + rho_sm * area_sm + jacket)
    assert b.loop_r20_ohm_per_m == pytest.approx(2 * wire.r20_ohm_per_m, rel=1e-12)
    # The paper's 0.042 kg/m is a line of about this build: a few tens of grams per metre.
    assert 0.02 < b.mass_kg_per_m < 0.06


def test_line_build_four_conductors_and_a_datasheet_diameter() -> None:
    wire = power.conductor(22)
    b = power.line_build(wire, 0.0, 0.0, 0.4e-3, 1200.0, n_conductors=4, outer_diameter_m=6e-3)
    # Two in parallel each way: the loop is R' (2 R'/2 + 2 R'/2... = 4 R'/4).
    assert b.loop_r20_ohm_per_m == pytest.approx(wire.r20_ohm_per_m, rel=1e-12)
    assert b.outer_diameter_m == 6e-3
    assert b.heat_capacity_j_per_m_k == pytest.approx(4 * wire.heat_capacity_j_per_m_k)
    heavier = power.line_build(power.conductor(16), 0.0, 0.0, 0.4e-3, 1200.0, outer_diameter_m=6e-3)
    lighter = power.line_build(power.conductor(22), 0.0, 0.0, 0.4e-3, 1200.0, outer_diameter_m=6e-3)
    assert heavier.mass_kg_per_m > lighter.mass_kg_per_m
    for bad in (1, 3):
        with pytest.raises(ValueError, match="n_conductors"):
            power.line_build(wire, 0.0, 0.0, 0.0, 0.0, n_conductors=bad)
