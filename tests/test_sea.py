"""Tests of twin.physics.sea against independent truths (closed forms, numerical
integration, ODE solutions, the WMO table), not against the model's own numbers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from twin.physics.sea import (
    BoatDrift,
    BoatHeave,
    DriftParams,
    SeaParams,
    WaveField,
    build_up,
    jonswap,
    jonswap_normalisation,
    pierson_moskowitz,
)
from twin.physics.wind import (
    WindModel,
    WindParams,
    beaufort_mean_speed,
    beaufort_range,
    dryden_length_scales_m,
    dryden_sigma_ratios,
    power_law_speed,
)

KNOT = 0.514444  # m/s


# ---------------------------------------------------------------- spectra


@pytest.mark.parametrize(
    ("hs", "tp", "gamma"),
    [(1.25, 5.0, 3.3), (1.875, 8.0, 3.3), (2.5, 15.0, 1.0), (2.0, 10.0, 7.0), (1.5, 6.0, 2.0)],
)
def test_jonswap_m0_is_hs2_over_16(hs: float, tp: float, gamma: float) -> None:
    w = np.linspace(1e-4, 40.0, 400_001)
    m0 = np.trapezoid(jonswap(w, hs, tp, gamma), w)
    assert m0 == pytest.approx(hs**2 / 16.0, rel=2e-5)


def test_pierson_moskowitz_m0_and_equals_jonswap_gamma_1() -> None:
    w = np.linspace(1e-4, 40.0, 400_001)
    s = pierson_moskowitz(w, 2.0, 9.0)
    assert np.trapezoid(s, w) == pytest.approx(4.0 / 16.0, rel=2e-5)
    np.testing.assert_allclose(jonswap(w, 2.0, 9.0, 1.0), s, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("gamma", [1.0, 3.3, 6.0])
@pytest.mark.parametrize("tp", [5.0, 8.0, 15.0])
def test_spectrum_peak_is_at_omega_p(tp: float, gamma: float) -> None:
    wp = 2.0 * math.pi / tp
    w = np.linspace(0.2 * wp, 3.0 * wp, 200_001)
    s = jonswap(w, 2.0, tp, gamma)
    assert w[np.argmax(s)] == pytest.approx(wp, abs=2 * (w[1] - w[0]))


def test_jonswap_normalisation_close_to_the_usual_approximation() -> None:
    # Goda / DNV: C ~ 1 - 0.287 ln(gamma), good to ~1-2 % for 1 <= gamma <= 7.
    for gamma in (1.0, 2.0, 3.3, 5.0, 7.0):
        assert jonswap_normalisation(gamma) == pytest.approx(1 - 0.287 * math.log(gamma), rel=0.02)


def test_spectrum_is_zero_at_and_below_zero_frequency() -> None:
    s = jonswap(np.array([-1.0, 0.0, 1e-9]), 2.0, 8.0)
    assert np.all(s == 0.0)
    assert np.all(np.isfinite(jonswap(np.logspace(-12, 3, 50), 2.0, 8.0)))


# ---------------------------------------------------------------- wave field


def test_heave_record_variance_is_hs2_over_16() -> None:
    p = SeaParams(hs_m=2.0, tp_s=8.0)
    t = np.arange(0.0, 3 * 3600.0, 0.25)  # 3 h: ~1350 peak periods
    for seed in (1, 2):
        eta = BoatHeave(WaveField(p, seed=seed)).heave(t)
        assert abs(eta.mean()) < 0.01
        assert eta.var() == pytest.approx(2.0**2 / 16.0, rel=0.03)
        assert 4.0 * eta.std() == pytest.approx(2.0, rel=0.015)  # Hs = 4 sqrt(m0)


def test_wave_field_is_deterministic_for_a_seed() -> None:
    t = np.linspace(0.0, 600.0, 2001)
    a = WaveField(seed=42).elevation(t, 3.0, -1.0)
    b = WaveField(seed=42).elevation(t, 3.0, -1.0)
    c = WaveField(seed=43).elevation(t, 3.0, -1.0)
    np.testing.assert_array_equal(a, b)
    assert np.max(np.abs(a - c)) > 0.1


def test_elevation_rate_is_the_time_derivative() -> None:
    wf = WaveField(seed=5)
    t = np.linspace(10.0, 500.0, 97)
    h = 1e-4
    fd = (wf.elevation(t + h, 7.0, 2.0) - wf.elevation(t - h, 7.0, 2.0)) / (2 * h)
    np.testing.assert_allclose(wf.elevation_rate(t, 7.0, 2.0), fd, atol=1e-6)
    fd2 = (wf.elevation_rate(t + h) - wf.elevation_rate(t - h)) / (2 * h)
    np.testing.assert_allclose(wf.elevation_accel(t), fd2, atol=1e-6)


def test_build_up_rises_smoothly_from_calm_to_the_full_sea() -> None:
    t = np.linspace(-2.0, 14.0, 1601)
    factor, rate = build_up(t, 10.0)
    assert factor[t <= 0.0].max() == 0.0 and factor[t >= 10.0].min() == 1.0
    assert np.all(np.diff(factor) >= 0.0) and np.all((factor >= 0.0) & (factor <= 1.0))
    np.testing.assert_allclose(factor[t == 5.0], 0.5)  # sin^2(pi/4): halfway at half time
    h = 1e-6
    fd = (build_up(t + h, 10.0)[0] - build_up(t - h, 10.0)[0]) / (2 * h)
    np.testing.assert_allclose(rate, fd, atol=1e-6)  # also zero at both ends: no kink
    assert abs(build_up(0.0, 10.0)[1]) < 1e-12 and abs(build_up(10.0, 10.0)[1]) < 1e-12
    off = build_up(t, 0.0)
    assert np.all(off[0] == 1.0) and np.all(off[1] == 0.0)


def test_deep_water_dispersion_and_heading() -> None:
    heading = math.radians(30.0)
    wf = WaveField(SeaParams(n_components=20, heading_rad=heading), seed=3)
    t = np.linspace(0.0, 100.0, 51)
    x, y = 25.0, -10.0
    # Deep-water wavelength L = g T^2 / (2 pi), written independently of the model's k.
    period = 2 * math.pi / wf.omega
    k = 2 * math.pi / (9.81 * period**2 / (2 * math.pi))
    d = x * math.cos(heading) + y * math.sin(heading)
    expected = np.cos(np.outer(t, wf.omega) - k * d + wf.phase) @ wf.amplitude
    np.testing.assert_allclose(wf.elevation(t, x, y), expected, atol=1e-9)


def test_elevation_broadcasts_over_t_and_x() -> None:
    wf = WaveField(seed=0)
    t = np.linspace(0.0, 10.0, 5)
    x = np.array([[0.0], [10.0], [20.0]])
    out = wf.elevation(t, x)
    assert out.shape == (3, 5)
    np.testing.assert_allclose(out[1], wf.elevation(t, 10.0))
    assert np.ndim(wf.elevation(1.0)) == 0


def test_boat_heave_filter_matches_the_hull_ode() -> None:
    p = SeaParams(heave_natural_period_s=2.0, heave_damping_ratio=0.4, n_components=60)
    wf = WaveField(p, seed=9)
    boat = BoatHeave(wf)
    wn, z = 2 * math.pi / 2.0, 0.4

    def rhs(t: float, s: np.ndarray) -> list[float]:
        return [s[1], wn**2 * (float(wf.elevation(t)) - s[0]) - 2 * z * wn * s[1]]

    sol = solve_ivp(rhs, (0.0, 80.0), [0.0, 0.0], rtol=1e-8, atol=1e-10, dense_output=True)
    t = np.linspace(50.0, 80.0, 301)  # after the start-up transient (decays as e^-z wn t)
    np.testing.assert_allclose(boat.heave(t), sol.sol(t)[0], atol=2e-4)
    np.testing.assert_allclose(boat.heave_rate(t), sol.sol(t)[1], atol=5e-4)


def test_boat_follows_surface_by_default() -> None:
    wf = WaveField(seed=1)
    t = np.linspace(0.0, 100.0, 11)
    np.testing.assert_array_equal(BoatHeave(wf).heave(t), wf.elevation(t))


def test_one_point_is_the_array_evaluation() -> None:
    # The per-tick path (plain floats) and the vectorised one give the same bits.
    wf = WaveField(SeaParams(heading_rad=0.4), seed=2)
    boat = BoatHeave(WaveField(SeaParams(heave_natural_period_s=2.0), seed=2))
    for t, x, y in ((0.0, 0.0, 0.0), (123.4, 3.0, -1.5), (599.98, -5.2, 4.0)):
        for f in (wf.elevation, wf.elevation_rate, wf.elevation_accel, boat.heave, boat.heave_rate):
            one = f(t, x, y)
            assert np.ndim(one) == 0
            assert one == f(np.array([t]), np.array([x]), np.array([y]))[0]


# ---------------------------------------------------------------- drift


def test_drift_stationary_std_and_bound() -> None:
    p = DriftParams(amplitude_m=2.0, time_constant_s=20.0, max_offset_m=100.0)
    d = BoatDrift(p, seed=11)
    dt = 4.0  # the discretisation is exact, so a coarse step is as good as a fine one
    out = [d.step(dt) for _ in range(20_000)]  # 80000 s = 4000 time constants
    pos = np.array([o[0] for o in out])[250:]
    vel = np.array([o[1] for o in out])[250:]
    np.testing.assert_allclose(pos.std(axis=0), 2.0, rtol=0.1)
    # Second-order Gauss-Markov: var(v) = w0^2 var(x) analytically.
    np.testing.assert_allclose(vel.std(axis=0), 2.0 / 20.0, rtol=0.1)
    # Velocity is the derivative of position: their increments agree on average.
    dx = np.diff(pos[:, 0])
    assert np.corrcoef(dx, 0.5 * (vel[1:, 0] + vel[:-1, 0]) * dt)[0, 1] > 0.9


def test_drift_is_bounded_and_deterministic() -> None:
    p = DriftParams(amplitude_m=3.0, time_constant_s=5.0, max_offset_m=2.0)
    a, b = BoatDrift(p, seed=1), BoatDrift(p, seed=1)
    for _ in range(1500):
        pa, va = a.step(0.5)
        pb, vb = b.step(0.5)
        assert np.all(np.abs(pa) <= 2.0)
        np.testing.assert_array_equal(pa, pb)
        np.testing.assert_array_equal(va, vb)


def test_drift_without_noise_is_the_damped_oscillator() -> None:
    # amplitude 0: no forcing, so the exact discretisation must follow the closed form of a
    # critically damped oscillator, x = (x0 + (v0 + w0 x0) t) exp(-w0 t), from any state.
    d = BoatDrift(DriftParams(amplitude_m=0.0, time_constant_s=20.0, max_offset_m=100.0))
    x0, v0, w0 = np.array([3.0, -1.0]), np.array([0.2, 0.4]), 1.0 / 20.0
    d.position, d.velocity = x0.copy(), v0.copy()
    for k in range(1, 101):
        pos, vel = d.step(0.7)
        t, b = 0.7 * k, v0 + w0 * x0
        np.testing.assert_allclose(pos, (x0 + b * t) * math.exp(-w0 * t), rtol=1e-12)
        np.testing.assert_allclose(vel, (v0 - w0 * b * t) * math.exp(-w0 * t), rtol=1e-11)


def test_drift_bound_clips_and_stops_the_outward_motion() -> None:
    d = BoatDrift(DriftParams(amplitude_m=0.0, max_offset_m=1.0))
    d.position, d.velocity = np.array([0.99, -0.99]), np.array([0.5, 0.5])
    pos, vel = d.step(1.0)
    assert pos[0] == 1.0 and vel[0] == 0.0  # pushed past the bound: held at it
    assert pos[1] > -0.99 and vel[1] > 0.0  # moving inward: untouched


# ---------------------------------------------------------------- wind


def test_beaufort_table_values() -> None:
    assert beaufort_mean_speed(4) == pytest.approx(6.7)
    assert beaufort_mean_speed(5) == pytest.approx(9.35)
    assert beaufort_mean_speed(0) == pytest.approx(0.1)
    assert beaufort_mean_speed(8) == pytest.approx(18.95)
    assert beaufort_mean_speed(12) == pytest.approx(32.7)
    assert beaufort_range(6) == (10.8, 13.8)
    # The mission's Beaufort 4-5 is 11-21 kn (WMO knots table), to the table's rounding.
    assert beaufort_range(4)[0] / KNOT == pytest.approx(11.0, abs=0.5)
    assert beaufort_range(5)[1] / KNOT == pytest.approx(21.0, abs=0.5)
    mids = [beaufort_mean_speed(b) for b in range(13)]
    assert all(np.diff(mids) > 0)


@pytest.mark.parametrize("bad", [-1, 13, 4.5, True, "4"])
def test_beaufort_rejects_bad_force(bad: object) -> None:
    with pytest.raises(ValueError, match="b="):
        beaufort_mean_speed(bad)  # type: ignore[arg-type]


def test_power_law_shear() -> None:
    assert power_law_speed(8.0, 50.0, 10.0, 0.12) == pytest.approx(8.0 * 5.0**0.12)
    z = np.array([2.0, 5.0, 20.0, 50.0, 120.0])
    u = power_law_speed(7.0, z, 10.0, 0.14)
    slope = np.diff(np.log(u)) / np.diff(np.log(z))
    np.testing.assert_allclose(slope, 0.14, rtol=1e-12)
    assert power_law_speed(7.0, 0.0) == power_law_speed(7.0, 1.0)  # floor at 1 m
    wm = WindModel(WindParams(beaufort=4, shear_exponent=0.1))
    assert wm.mean_speed(50.0) == pytest.approx(6.7 * 5.0**0.1)


def test_turbulence_std_is_intensity_times_mean() -> None:
    height = 50.0
    p = WindParams(beaufort=5, turbulence_intensity=0.12, gust_rate_per_s=0.0)
    wm = WindModel(p, seed=3)
    dt = 1.0
    v = np.array([wm.step(dt, height)[0] for _ in range(30_000)])
    u_mean = 9.35 * 5.0**0.12
    assert v[:, 0].mean() == pytest.approx(u_mean, rel=0.02)
    sigma_u = 0.12 * u_mean
    assert v[:, 0].std() == pytest.approx(sigma_u, rel=0.08)
    assert v[:, 1].std() == pytest.approx(sigma_u, rel=0.08)
    # MIL-F-8785C: sigma_w / sigma_u = (0.177 + 0.000823 h_ft)^0.4.
    h_ft = height / 0.3048
    assert v[:, 2].std() == pytest.approx(sigma_u * (0.177 + 0.000823 * h_ft) ** 0.4, rel=0.08)
    # First-order Dryden: autocorrelation e^-1 at a lag of L_u / U.
    lu = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2 * 0.3048
    lag = round(lu / u_mean / dt)
    x = v[:, 0] - v[:, 0].mean()
    rho = np.dot(x[:-lag], x[lag:]) / np.dot(x, x)
    assert rho == pytest.approx(math.exp(-lag * dt * u_mean / lu), abs=0.07)


def test_dryden_scales_from_the_spec() -> None:
    lu, lv, lw = dryden_length_scales_m(0.3048 * 500.0)  # 500 ft
    assert lw == pytest.approx(0.3048 * 500.0)
    assert lu == lv == pytest.approx(0.3048 * 500.0 / (0.177 + 0.000823 * 500.0) ** 1.2)
    assert dryden_sigma_ratios(0.3048 * 500.0)[2] == pytest.approx(
        (0.177 + 0.000823 * 500.0) ** 0.4
    )


def test_discrete_gusts_shape_rate_and_flag() -> None:
    p = WindParams(
        beaufort=4,
        turbulence_intensity=0.0,
        gust_rate_per_s=1.0 / 10.0,
        gust_amplitude_mps=3.0,
        gust_duration_s=4.0,
    )
    wm = WindModel(p, seed=8)
    dt = 0.25
    out = [wm.step(dt, 10.0) for _ in range(40_000)]  # 10000 s, ~700 gusts
    excess = np.array([o[0][0] - o[1] for o in out])
    active = np.array([o[2] for o in out])
    assert np.all(excess[~active] == 0.0)
    assert excess.max() == pytest.approx(3.0, abs=0.02)
    assert excess.min() >= 0.0
    # Renewal process: each 4 s gust is followed by an exponential gap of mean 10 s.
    assert active.mean() == pytest.approx(4.0 / 14.0, rel=0.1)
    n_gusts = int(np.sum(active[1:] & ~active[:-1]))
    assert n_gusts == pytest.approx(10_000 / 14.0, rel=0.1)
    # A 1-cos gust: its mean over the gust is half the amplitude.
    assert excess[active].mean() == pytest.approx(1.5, rel=0.03)


def test_wind_determinism_and_independent_gust_stream() -> None:
    calm = WindParams(gust_rate_per_s=0.0)
    gusty = WindParams(gust_rate_per_s=0.1)
    a, b, c = WindModel(calm, seed=4), WindModel(calm, seed=4), WindModel(gusty, seed=4)
    for _ in range(500):
        va, ua, _ = a.step(0.05, 40.0)
        vb, _, _ = b.step(0.05, 40.0)
        vc, uc, _ = c.step(0.05, 40.0)
        np.testing.assert_array_equal(va, vb)
        # Gusts act along the mean wind only, and do not disturb the turbulence draws.
        assert va[1] == vc[1] and va[2] == vc[2]
        assert ua == uc


def test_wind_direction() -> None:
    p = WindParams(direction_rad=math.pi / 2, turbulence_intensity=0.0, gust_rate_per_s=0.0)
    v, u, gust = WindModel(p).step(0.1, 10.0)
    np.testing.assert_allclose(v, [0.0, 9.35, 0.0], atol=1e-12)
    assert u == pytest.approx(9.35)
    assert not gust


def test_wind_follows_the_dryden_recursion_as_height_and_dt_change() -> None:
    # The first-order Dryden step written out from the spec's scales; with a Generator as
    # seed (shared by turbulence and gusts, and gusts off) its draws can be replayed.
    p = WindParams(beaufort=5, turbulence_intensity=0.15, gust_rate_per_s=0.0, shear_exponent=0.1)
    wm, rng = WindModel(p, seed=np.random.default_rng(21)), np.random.default_rng(21)
    n = rng.standard_normal(3)
    for k in range(60):
        dt, height = (0.02, 0.5)[k // 3 % 2], (50.0, 10.0, 120.0)[k // 2 % 3]
        vel, u_mean, gust = wm.step(dt, height)
        u = 9.35 * (height / 10.0) ** 0.1
        lengths, ratios = dryden_length_scales_m(height), dryden_sigma_ratios(height)
        phi = np.exp(-dt * u / np.array(lengths))
        n = phi * n + np.sqrt(1.0 - phi**2) * rng.standard_normal(3)
        turb = np.array(ratios) * 0.15 * u * n
        assert u_mean == pytest.approx(u, rel=1e-14) and not gust
        np.testing.assert_allclose(vel, [u + turb[0], turb[1], turb[2]], rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("obj", "field"),
    [
        (SeaParams(hs_m=-1.0), "hs_m"),
        (SeaParams(tp_s=0.0), "tp_s"),
        (SeaParams(gamma=0.5), "gamma"),
        (SeaParams(n_components=3), "n_components"),
        (SeaParams(n_components=200.0), "n_components"),  # type: ignore[arg-type]
        (SeaParams(heave_natural_period_s=-2.0), "heave_natural_period_s"),
        (SeaParams(hs_m=float("nan")), "hs_m"),
        (SeaParams(build_up_s=-1.0), "build_up_s"),
        (DriftParams(time_constant_s=0.0), "time_constant_s"),
        (DriftParams(amplitude_m=-1.0), "amplitude_m"),
        (WindParams(turbulence_intensity=0.9), "turbulence_intensity"),
        (WindParams(beaufort=14), "beaufort"),
        (WindParams(shear_exponent=-0.1), "shear_exponent"),
        (WindParams(gust_duration_s=0.0), "gust_duration_s"),
        (WindParams(mean_speed_10m_mps=-3.0), "mean_speed_10m_mps"),
    ],
)
def test_bad_parameters_name_the_field(obj: object, field: str) -> None:
    with pytest.raises(ValueError, match=rf"\.{field}="):
        obj.validate()  # type: ignore[attr-defined]


def test_models_validate_on_construction() -> None:
    with pytest.raises(ValueError, match="hs_m"):
        WaveField(SeaParams(hs_m=50.0))
    with pytest.raises(ValueError, match="gust_rate_per_s"):
        WindModel(WindParams(gust_rate_per_s=-1.0))
    with pytest.raises(ValueError, match="max_offset_m"):
        BoatDrift(DriftParams(max_offset_m=-1.0))
    with pytest.raises(ValueError, match="dt"):
        WindModel().step(0.0, 50.0)
    with pytest.raises(ValueError, match="tp"):
        jonswap(np.array([1.0]), 2.0, -8.0)


# ---------------------------------------------------------------- the build-up in the twin


def _start(build_up_s: float) -> tuple[np.ndarray, list[float]]:
    """(t, heave, heave rate) of every ``usv/state`` and the sim times the drum was
    saturated, in 7 s of an in-process twin in a Hs 3 m sea (seed 3: the boat at t = 0 is
    heaving fast, and without a build-up the drum chases it at its limits)."""
    from twin.contract import msgs, scenario
    from twin.coordinator import inproc

    sets = ["sea.hs_m=3.0", f"sea.build_up_s={build_up_s!r}"]
    sc = scenario.load("sea-state-4").with_overrides(sets).with_run(duration_s=7.0, seed=3)
    usv, saturated = [], []

    def tap(suffix: str, payload: bytes) -> None:
        if suffix == "usv/state":
            m = msgs.UsvState.FromString(payload)
            usv.append((m.header.sim_time_s, m.heave_m, m.winch_velocity.z))
        elif suffix == "winch/state" and (m := msgs.WinchState.FromString(payload)).saturated:
            saturated.append(m.header.sim_time_s)

    inproc.run(sc, tap)
    return np.array(usv), saturated


def test_a_sea_built_up_starts_the_twin_at_rest_and_then_is_the_same_sea() -> None:
    full, full_saturated = _start(0.0)
    grown, grown_saturated = _start(5.0)
    t, heave, rate = grown.T
    assert heave[0] == 0.0 and rate[0] == 0.0  # calm and still at t = 0
    assert abs(full[0, 1]) > 1.0  # this seed's boat starts 1.4 m below its mean
    # The published rate is the derivative of the published heave, the build-up's included.
    fd = (heave[2:] - heave[:-2]) / (t[2:] - t[:-2])
    np.testing.assert_allclose(rate[1:-1], fd, atol=0.01)
    after = t >= 5.0
    np.testing.assert_array_equal(grown[after], full[after])  # then the same sea, exactly
    assert any(s < 1.0 for s in full_saturated)  # the drum chased the sea at its limits...
    assert not grown_saturated  # ...and does not when the sea builds up


# Heave, heave rate, elevation and its acceleration at three points, as numpy's
# ``cos(phase) @ coef`` computed them before the one-point sum was compiled (commit
# fb662ff), in float.hex: the compiled sum goes through the same BLAS dot, the same bits.
_BEFORE_COMPILED = (
    "0x1.37d8d25061d9bp-3",
    "0x1.e3ab945c98233p-4",
    "0x1.2ae8b15937662p-3",
    "-0x1.4ccf78b76c8bcp+0",
    "0x1.4c9f3333a8981p-3",
    "0x1.31b892aebe69dp-1",
    "0x1.1d74b8e53a2c8p-2",
    "-0x1.1c5e0f5fa6a7ep-2",
    "-0x1.cdc5c1d9b5d92p-4",
    "0x1.1fac9ab8dd686p-4",
    "-0x1.f7b2ea18ce9aap-4",
    "-0x1.3ea4764ff1d0ep-3",
)


def test_compiled_point_sum_gives_numpys_bits() -> None:
    w = WaveField(SeaParams(heave_natural_period_s=1.5, heading_rad=0.4), 7)
    b = BoatHeave(w)
    fns = (b.heave, b.heave_rate, w.elevation, w.elevation_accel)
    points = [(12.5 + 37.1 * i, 1.5 - i, 0.25 * i) for i in range(3)]
    got = [float(f(*point)).hex() for point in points for f in fns]
    assert got == list(_BEFORE_COMPILED)


# The drift and the wind after _drift_and_wind_run, as the Python steps before they were
# compiled computed them (commit fb662ff), in float.hex: the same bits.
_DRIFT_AND_WIND_BEFORE_COMPILED = (
    "-0x1.f7cd4aa5d0275p-1",
    "-0x1.0b89821a7a6f2p+0",
    "-0x1.c1895665d1befp-2",
    "0x1.07aad96f78c08p-4",
    "0x1.5349fd38cf3e7p+3",
    "0x1.1d3e85754304cp+3",
    "-0x1.bd2ee1ebb675cp-2",
    "0x1.d0d6b5cca5561p+3",
    "0x0.0p+0",
    "-0x1.db516cdbc97e6p-2",
    "-0x1.2070428c9c170p-7",
    "-0x1.fa57f0609557cp-2",
)


def test_compiled_drift_and_wind_steps_give_the_python_steps_bits() -> None:
    d = BoatDrift(DriftParams(amplitude_m=2.0, time_constant_s=5.0, max_offset_m=1.5), 11)
    w = WindModel(WindParams(beaufort=6, direction_rad=0.7, gust_rate_per_s=0.2), 12)
    bounded = gusts = 0
    for k in range(2000):  # 40 s, the height changing halfway
        (x, y), (vx, vy) = d.step(0.02)
        vel, mean, gust = w.step(0.02, 30.0 + 10.0 * (k >= 1000))
        bounded += max(abs(x), abs(y)) == 1.5
        gusts += gust
    assert bounded and gusts  # not vacuous: the bound and a gust were reached
    got = [x, y, vx, vy, *vel.tolist(), mean, float(gust), *w._n.tolist()]
    assert [float(v).hex() for v in got] == list(_DRIFT_AND_WIND_BEFORE_COMPILED)
