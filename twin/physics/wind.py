"""The wind: the Beaufort scale, the power-law profile over height (:func:`mean_profile`, the
mean wind the tether and the UAV fly in), Dryden turbulence and gusts (:class:`WindModel`).
World frame, m/s."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from twin.physics._kernels import jit
from twin.physics.checks import check_int as _check_int
from twin.physics.checks import check_range as _check
from twin.physics.sea import Seed, _rng
from twin.physics.snapshot import attrs_snapshot, restore_attrs, rng_state, set_rng_state
from twin.physics.tether_drag import WindProfile

# WMO Beaufort scale, mean wind speed at 10 m (m/s), (low, high) of each force.
BEAUFORT_RANGES_MPS: tuple[tuple[float, float], ...] = (
    (0.0, 0.2),
    (0.3, 1.5),
    (1.6, 3.3),
    (3.4, 5.4),
    (5.5, 7.9),
    (8.0, 10.7),
    (10.8, 13.8),
    (13.9, 17.1),
    (17.2, 20.7),
    (20.8, 24.4),
    (24.5, 28.4),
    (28.5, 32.6),
    (32.7, math.inf),
)


def beaufort_range(b: int) -> tuple[float, float]:
    """(low, high) mean speed at 10 m (m/s) of Beaufort force b (0..12; 12 has high=inf)."""
    _check_int("beaufort_range", "b", b, 0, 12)
    return BEAUFORT_RANGES_MPS[int(b)]


def beaufort_mean_speed(b: int) -> float:
    """Mid-range mean wind speed at 10 m (m/s) of Beaufort force b (WMO table).

    Force 12 has no upper bound: its lower bound 32.7 m/s is returned.
    """
    lo, hi = beaufort_range(b)
    return lo if math.isinf(hi) else 0.5 * (lo + hi)


def power_law_speed(
    u_ref: float,
    height_m: npt.ArrayLike,
    reference_height_m: float = 10.0,
    exponent: float = 0.12,
    min_height_m: float = 1.0,
) -> np.ndarray:
    """Mean speed (m/s) at height_m from u_ref at reference_height_m: U = U_ref (z/z_ref)^a.

    Heights below min_height_m use min_height_m: the law is singular at the surface and
    nothing we model flies lower. a ~ 0.12 over open sea with waves (DNV-RP-C205).
    """
    z = np.maximum(np.asarray(height_m, dtype=float), min_height_m)
    return u_ref * (z / reference_height_m) ** exponent


def dryden_length_scales_m(height_m: float) -> tuple[float, float, float]:
    """MIL-F-8785C low-altitude Dryden length scales (L_u, L_v, L_w) in m at height_m.

    L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2 with h in feet, h clamped to the
    spec's 10–1000 ft.
    """
    h_ft = min(max(height_m / 0.3048, 10.0), 1000.0)
    lu_ft = h_ft / (0.177 + 0.000823 * h_ft) ** 1.2
    return lu_ft * 0.3048, lu_ft * 0.3048, h_ft * 0.3048


def dryden_sigma_ratios(height_m: float) -> tuple[float, float, float]:
    """MIL-F-8785C low altitude (sigma_u, sigma_v, sigma_w) / sigma_u at height_m."""
    h_ft = min(max(height_m / 0.3048, 10.0), 1000.0)
    return 1.0, 1.0, (0.177 + 0.000823 * h_ft) ** 0.4


@dataclass(frozen=True)
class WindParams:
    """Wind at the UAV. Defaults: Beaufort 5 (upper end of the mission's 4–5).

    mean_speed_10m_mps: None = ``beaufort_mean_speed(beaufort)``. direction_rad: direction
    the wind blows toward, from +x toward +y (0: from the boat toward the UAV).
    turbulence_intensity: sigma_u / U(z). Gusts: 1-cos pulses of gust_amplitude_mps and
    gust_duration_s along the mean wind, starting at Poisson times (gust_rate_per_s) after
    the previous gust has ended.
    """

    beaufort: int = 5
    mean_speed_10m_mps: float | None = None
    reference_height_m: float = 10.0
    shear_exponent: float = 0.12
    direction_rad: float = 0.0
    turbulence_intensity: float = 0.10
    gust_rate_per_s: float = 1.0 / 120.0
    gust_amplitude_mps: float = 3.0
    gust_duration_s: float = 8.0

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed range."""
        o = "WindParams"
        _check_int(o, "beaufort", self.beaufort, 0, 12)
        if self.mean_speed_10m_mps is not None:
            _check(o, "mean_speed_10m_mps", self.mean_speed_10m_mps, 0.0, 60.0)
        _check(o, "reference_height_m", self.reference_height_m, 1.0, 200.0)
        _check(o, "shear_exponent", self.shear_exponent, 0.0, 0.5)
        _check(o, "direction_rad", self.direction_rad, -2 * math.pi, 2 * math.pi)
        _check(o, "turbulence_intensity", self.turbulence_intensity, 0.0, 0.5)
        _check(o, "gust_rate_per_s", self.gust_rate_per_s, 0.0, 1.0)
        _check(o, "gust_amplitude_mps", self.gust_amplitude_mps, 0.0, 30.0)
        _check(o, "gust_duration_s", self.gust_duration_s, 0.5, 120.0)

    @property
    def speed_10m_mps(self) -> float:
        """Mean wind speed at the reference height (m/s)."""
        if self.mean_speed_10m_mps is not None:
            return float(self.mean_speed_10m_mps)
        return beaufort_mean_speed(self.beaufort)


_Vec3 = tuple[float, float, float]


@jit
def _turbulence_step(phis, gains, n, z):
    """The unit-variance turbulence states after the exact step n_i <- phi_i n_i +
    sqrt(1 - phi_i^2) z_i, z three unit normals."""
    return (
        phis[0] * n[0] + gains[0] * z[0],
        phis[1] * n[1] + gains[1] * z[1],
        phis[2] * n[2] + gains[2] * z[2],
    )


@jit
def _wind_velocity(u_mean, gust, sigmas, n, axes):
    """Wind velocity (m/s, world): mean u_mean (m/s) and gust (m/s) along the wind, and
    turbulence sigma_i n_i (m/s) along the (u, v, w) axes, each a world unit 3-vector."""
    e_u, e_v, e_w = axes
    tu, tv, tw = sigmas[0] * n[0], sigmas[1] * n[1], sigmas[2] * n[2]
    a = u_mean + tu + gust
    return (
        a * e_u[0] + tv * e_v[0] + tw * e_w[0],
        a * e_u[1] + tv * e_v[1] + tw * e_w[1],
        a * e_u[2] + tv * e_v[2] + tw * e_w[2],
    )


class WindModel:
    """Wind velocity (world, m/s) at the UAV: sheared mean + Dryden turbulence + gusts.

    Turbulence: each component (u along the mean wind, v lateral, w vertical) is the
    first-order Dryden form, a Gauss–Markov process with time constant L_i(h)/U(h) and std
    sigma_i = ratio_i * I * U(h) (MIL-F-8785C low-altitude scales and ratios). The lateral
    and vertical components use the first-order form too (the spec's are second order):
    same variance and integral scale, simpler. Stepped exactly for any dt on unit-variance
    states, so a change of height rescales the std at once.
    """

    _MIN_SPEED_FOR_TAU = 0.5  # m/s: keeps L/U finite in calm air (sigma -> 0 there anyway)

    def __init__(self, params: WindParams | None = None, seed: Seed = 0) -> None:
        self.params = params or WindParams()
        self.params.validate()
        p = self.params
        # Separate streams: enabling gusts must not change the turbulence realisation.
        ss = np.random.SeedSequence(seed) if not isinstance(seed, np.random.Generator) else None
        if ss is None:
            self._rng_turb = self._rng_gust = _rng(seed)
        else:
            a, b = ss.spawn(2)
            self._rng_turb, self._rng_gust = np.random.default_rng(a), np.random.default_rng(b)
        self.time_s = 0.0
        self._n = self._rng_turb.standard_normal(3)  # stationary start, unit variance
        c, s = math.cos(p.direction_rad), math.sin(p.direction_rad)
        self._e_u = (c, s, 0.0)
        self._e_v = (-s, c, 0.0)
        self._e_w = (0.0, 0.0, 1.0)
        self._gust_start = self._next_gust_start(0.0)
        self._step_key: tuple[float, float] | None = None
        zero = (0.0, 0.0, 0.0)
        self._step_coefs: tuple[float, _Vec3, _Vec3, _Vec3] = (0.0, zero, zero, zero)

    _STATE = ("time_s", "_n")

    def snapshot(self) -> dict:
        """Turbulence states, gust schedule and random streams, for a checkpoint."""
        # No gusts at all is an infinite start; checkpoints carry finite numbers: -1 then.
        start = self._gust_start if math.isfinite(self._gust_start) else -1.0
        return attrs_snapshot(self, self._STATE) | {
            "gust_start_s": start,
            "rng_turb": rng_state(self._rng_turb),
            "rng_gust": rng_state(self._rng_gust),
        }

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        restore_attrs(self, self._STATE, snap)
        start = float(snap["gust_start_s"])
        self._gust_start = start if start >= 0.0 else math.inf
        set_rng_state(self._rng_turb, snap["rng_turb"])
        set_rng_state(self._rng_gust, snap["rng_gust"])

    def _next_gust_start(self, after_s: float) -> float:
        rate = self.params.gust_rate_per_s
        if rate <= 0.0 or self.params.gust_amplitude_mps <= 0.0:
            return math.inf
        return after_s + float(self._rng_gust.exponential(1.0 / rate))

    def mean_speed(self, height_m: float) -> float:
        """Mean (sheared) wind speed at height_m (m/s)."""
        p = self.params
        return float(
            power_law_speed(p.speed_10m_mps, height_m, p.reference_height_m, p.shear_exponent)
        )

    def _gust(self, t: float) -> tuple[float, bool]:
        p = self.params
        # Past gusts are finished: draw the next start after each one ends.
        while t > self._gust_start + p.gust_duration_s:
            self._gust_start = self._next_gust_start(self._gust_start + p.gust_duration_s)
        if t < self._gust_start:
            return 0.0, False
        phase = (t - self._gust_start) / p.gust_duration_s
        return 0.5 * p.gust_amplitude_mps * (1.0 - math.cos(2.0 * math.pi * phase)), True

    def _coefficients(self, dt: float, height_m: float) -> tuple[float, _Vec3, _Vec3, _Vec3]:
        """(mean speed U (m/s), [phi_i], [sqrt(1 - phi_i^2)], [sigma_i] (m/s)) of the exact
        step x_i <- phi_i x_i + sqrt(1 - phi_i^2) z_i of each unit-variance component, over
        dt (s) at height_m (m); turbulence component i is sigma_i x_i."""
        p = self.params
        u_mean = self.mean_speed(height_m)
        lengths = dryden_length_scales_m(height_m)
        ratios = dryden_sigma_ratios(height_m)
        v_tau = max(u_mean, self._MIN_SPEED_FOR_TAU)
        phis = tuple(math.exp(-dt * v_tau / length) for length in lengths)
        gains = tuple(math.sqrt(1.0 - phi * phi) for phi in phis)
        sigmas = tuple(ratio * p.turbulence_intensity * u_mean for ratio in ratios)
        return u_mean, phis, gains, sigmas

    def step(self, dt: float, height_m: float) -> tuple[np.ndarray, float, bool]:
        """Advance dt (s); return (wind velocity (3,) m/s world, mean speed m/s, gust active).

        The velocity is at the new time and at height_m (m above the mean sea surface).
        """
        _check("WindModel.step", "dt", dt, 1e-6, 3600.0)
        _check("WindModel.step", "height_m", height_m, -100.0, 1000.0)
        self.time_s += dt
        # The coefficients depend on (dt, height) only, which rarely change: computed once.
        if (dt, height_m) != self._step_key:
            self._step_coefs = self._coefficients(dt, height_m)
            self._step_key = (dt, height_m)
        u_mean, phis, gains, sigmas = self._step_coefs
        z = self._rng_turb.standard_normal(3)
        n = _turbulence_step(phis, gains, np.asarray(self._n, dtype=float), z)
        self._n = np.array(n)
        gust, active = self._gust(self.time_s)
        vel = _wind_velocity(u_mean, gust, sigmas, n, (self._e_u, self._e_v, self._e_w))
        return np.array(vel), u_mean, active


def mean_profile(params: WindParams, height_m: float) -> WindProfile:
    """The mean wind at ``height_m`` (world, m/s; sheared over height by the power law): the
    tether's and the UAV's wind before any ``env/wind``."""
    speed = float(
        power_law_speed(
            params.speed_10m_mps, height_m, params.reference_height_m, params.shear_exponent
        )
    )
    velocity = (speed * math.cos(params.direction_rad), speed * math.sin(params.direction_rad), 0.0)
    return WindProfile(velocity, height_m, params.shear_exponent)
