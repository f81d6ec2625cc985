"""The sea: wave spectra, the wave field and the boat's heave, the boat's drift (the wind is
in :mod:`twin.physics.wind`).

Pure models: numpy in, numpy out, SI units, no I/O. Frame "world": z up, origin on the
mean sea surface below the boat's mean position, x from the boat toward the UAV station.
Every random model takes a seed (int or ``numpy.random.Generator``) and is deterministic
given it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import numpy.typing as npt

from twin.physics._kernels import jit
from twin.physics.checks import check_int as _check_int
from twin.physics.checks import check_range as _check
from twin.physics.constants import G
from twin.physics.snapshot import attrs_snapshot, restore_attrs, rng_state, set_rng_state

KNOT_MPS = 1852.0 / 3600.0  # m/s per knot

Seed = int | np.random.Generator


def _rng(seed: Seed) -> np.random.Generator:
    """A Generator from an int seed, or the Generator itself (shared, not copied)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


# --------------------------------------------------------------------------------------
# Wave spectra (one-sided, S(omega) in m^2 s / rad, omega in rad/s)
# --------------------------------------------------------------------------------------

JONSWAP_SIGMA_LOW = 0.07  # peak width for omega <= omega_p
JONSWAP_SIGMA_HIGH = 0.09  # peak width for omega > omega_p


def _check_spectrum_args(hs: float, tp: float) -> None:
    _check("spectrum", "hs", hs, 0.0, 30.0)
    _check("spectrum", "tp", tp, 0.5, 40.0)


def _pm_shape(nu: np.ndarray) -> np.ndarray:
    """5 nu^-5 exp(-5/4 nu^-4), nu = omega/omega_p: the PM shape with unit integral."""
    out = np.zeros_like(nu)
    # Below nu = 1/20 the exponential is exactly 0.0 in float64; skipping it avoids inf*0.
    m = nu > 0.05
    x = 1.0 / nu[m]
    out[m] = 5.0 * x**5 * np.exp(-1.25 * x**4)
    return out


def _peak_enhancement(nu: np.ndarray, gamma: float) -> np.ndarray:
    sigma = np.where(nu <= 1.0, JONSWAP_SIGMA_LOW, JONSWAP_SIGMA_HIGH)
    return gamma ** np.exp(-((nu - 1.0) ** 2) / (2.0 * sigma**2))


def pierson_moskowitz(omega: npt.ArrayLike, hs: float, tp: float) -> np.ndarray:
    """Pierson–Moskowitz (Bretschneider, ITTC two-parameter) spectrum, m^2 s/rad.

    S(w) = 5/16 Hs^2 wp^4 w^-5 exp(-5/4 (wp/w)^4), wp = 2 pi / Tp. Its zeroth moment is
    Hs^2/16 analytically and its peak is at wp. S = 0 for w <= 0.
    """
    _check_spectrum_args(hs, tp)
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / tp
    nu = np.where(w > 0.0, w, 0.0) / wp
    # S(w) dw = Hs^2/16 * shape(nu) dnu, so S(w) = Hs^2/16 * shape(nu) / wp.
    return hs**2 / 16.0 * _pm_shape(nu) / wp


@lru_cache(maxsize=64)
def jonswap_normalisation(gamma: float) -> float:
    """C(gamma) such that C * PM * gamma^r has zeroth moment exactly Hs^2/16.

    Computed once per gamma by adaptive quadrature (scipy ``quad``, split at the peak where
    sigma changes) of the nondimensional shape, so it is exact to ~1e-10, unlike the usual
    approximation 1 - 0.287 ln(gamma) (about 1 % off at gamma = 3.3).
    """
    _check("jonswap", "gamma", gamma, 1.0, 20.0)
    from scipy import integrate  # here: only the disturbance service pays for importing scipy

    def f(nu: float) -> float:
        a = np.array([nu])
        return float((_pm_shape(a) * _peak_enhancement(a, gamma))[0])

    lo, _ = integrate.quad(f, 0.05, 1.0, epsabs=1e-13, epsrel=1e-12, limit=200)
    hi, _ = integrate.quad(f, 1.0, np.inf, epsabs=1e-13, epsrel=1e-12, limit=200)
    return 1.0 / (lo + hi)


def jonswap(omega: npt.ArrayLike, hs: float, tp: float, gamma: float = 3.3) -> np.ndarray:
    """JONSWAP spectrum, m^2 s/rad: C(gamma) * PM(w) * gamma^exp(-(w-wp)^2 / (2 s^2 wp^2)).

    sigma = 0.07 below the peak, 0.09 above. C(gamma) = ``jonswap_normalisation(gamma)``
    makes m0 = Hs^2/16 exactly for the given Hs; gamma = 1 is Pierson–Moskowitz.
    """
    _check_spectrum_args(hs, tp)
    w = np.asarray(omega, dtype=float)
    wp = 2.0 * math.pi / tp
    nu = np.where(w > 0.0, w, 0.0) / wp
    shape = _pm_shape(nu) * _peak_enhancement(nu, gamma) * jonswap_normalisation(float(gamma))
    return hs**2 / 16.0 * shape / wp


# --------------------------------------------------------------------------------------
# Wave field and boat heave
# --------------------------------------------------------------------------------------


HS_RANGE_M = (0.0, 20.0)
"""Significant wave heights the sea model takes (m): a scenario's and a message's."""
TP_RANGE_S = (1.0, 30.0)
"""Peak periods the sea model takes (s): a scenario's and a message's."""


@dataclass(frozen=True)
class SeaParams:
    """Long-crested random sea. Defaults: Douglas sea state 4 (Hs 1.25–2.5 m).

    hs_m, tp_s: significant wave height (m) and peak period (s); gamma: JONSWAP peak
    enhancement (1 = Pierson–Moskowitz). Components are spread over
    [omega_min_factor, omega_max_factor] * omega_p. heading_rad: direction the waves travel
    toward, from +x toward +y. heave_natural_period_s: None = the boat follows the surface;
    otherwise its heave is the surface through a 2nd-order low-pass (natural period, damping).
    build_up_s: the sea grows from calm over this long (s, sin^2; 0: it is there at t = 0,
    the boat already heaving and moving at up to ~1.5 m/s while the winch, the line and the
    UAV start at rest), as sea-keeping codes ramp their waves in (:func:`build_up`).
    """

    hs_m: float = 1.875
    tp_s: float = 8.0
    gamma: float = 3.3
    n_components: int = 200
    heading_rad: float = 0.0
    omega_min_factor: float = 0.5
    omega_max_factor: float = 5.0
    heave_natural_period_s: float | None = None
    heave_damping_ratio: float = 0.5
    build_up_s: float = 0.0

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed range."""
        o = "SeaParams"
        _check(o, "hs_m", self.hs_m, *HS_RANGE_M)
        _check(o, "tp_s", self.tp_s, *TP_RANGE_S)
        _check(o, "gamma", self.gamma, 1.0, 10.0)
        _check_int(o, "n_components", self.n_components, 10, 5000)
        _check(o, "heading_rad", self.heading_rad, -2 * math.pi, 2 * math.pi)
        _check(o, "omega_min_factor", self.omega_min_factor, 0.2, 0.9)
        _check(o, "omega_max_factor", self.omega_max_factor, 2.0, 10.0)
        if self.heave_natural_period_s is not None:
            _check(o, "heave_natural_period_s", self.heave_natural_period_s, 0.1, 30.0)
        _check(o, "heave_damping_ratio", self.heave_damping_ratio, 0.05, 2.0)
        _check(o, "build_up_s", self.build_up_s, 0.0, 3600.0)


def build_up(t_s: npt.ArrayLike, build_up_s: float) -> tuple[np.ndarray, np.ndarray]:
    """The factor a sea building up over ``build_up_s`` (s) multiplies its waves by at time
    ``t_s`` (s), and its rate (1/s): sin^2(pi t / (2 T)) for 0 <= t < T, 1 after, 0 before.

    Smooth at both ends (its rate is zero there), so a heave r(t) h(t) starts at rest:
    d/dt (r h) = r' h + r h'. ``build_up_s`` 0: 1 everywhere.
    """
    t = np.asarray(t_s, dtype=float)
    if build_up_s <= 0.0:
        return np.ones_like(t), np.zeros_like(t)
    x = np.clip(t / build_up_s, 0.0, 1.0)
    factor = np.sin(0.5 * math.pi * x) ** 2
    inside = (t > 0.0) & (t < build_up_s)
    rate = np.where(inside, 0.5 * math.pi / build_up_s * np.sin(math.pi * x), 0.0)
    return factor, rate


def _derivative_terms(
    amp: np.ndarray, omega: np.ndarray
) -> tuple[tuple[np.ndarray, np.ufunc], ...]:
    """(coef, fn) of sum coef_i fn(w_i t + c_i) for d^n/dt^n of sum amp_i cos(w_i t + c_i),
    n = 0, 1, 2: d/dt cos(wt + c) = -w sin(wt + c); d2/dt2 = -w^2 cos(wt + c)."""
    return ((amp, np.cos), (-amp * omega, np.sin), (-amp * omega**2, np.cos))


@jit
def _point_terms(t, d, omega, wavenumber, phase, sine, out):
    """out_i = fn(w_i t - k_i d + phase_i), fn sin if ``sine`` else cos, at one time t (s)
    and distance d (m) along the heading."""
    for i in range(omega.size):
        a = t * omega[i] - d * wavenumber[i] + phase[i]
        out[i] = math.sin(a) if sine else math.cos(a)


class WaveField:
    """Sea surface elevation as a sum of random-phase components of a JONSWAP spectrum.

    eta(t, x, y) = sum_i a_i cos(w_i t - k_i (x cos h + y sin h) + phi_i), deep water
    k_i = w_i^2 / g. One frequency per equal-width bin, drawn uniformly inside its bin so
    the record does not repeat with period 2 pi / dw. a_i = sqrt(2 S(w_i) dw), then all a_i
    are scaled so sum a_i^2 / 2 = Hs^2/16 exactly: the cut tails (~0.2 %) and the
    quadrature error would otherwise bias the generated Hs.
    """

    _CHUNK = 4096  # rows per evaluation chunk: bounds the (rows x components) temporary

    def __init__(self, params: SeaParams | None = None, seed: Seed = 0) -> None:
        self.params = params or SeaParams()
        self.params.validate()
        p = self.params
        rng = _rng(seed)
        wp = 2.0 * math.pi / p.tp_s
        edges = np.linspace(p.omega_min_factor * wp, p.omega_max_factor * wp, p.n_components + 1)
        dw = np.diff(edges)
        self.omega = edges[:-1] + rng.uniform(0.0, 1.0, p.n_components) * dw  # rad/s
        s = jonswap(self.omega, p.hs_m, p.tp_s, p.gamma)
        amp = np.sqrt(2.0 * s * dw)
        target_var = p.hs_m**2 / 16.0
        var = 0.5 * float(np.sum(amp**2))
        self.amplitude = amp * math.sqrt(target_var / var) if var > 0 else amp  # m
        self.phase = rng.uniform(0.0, 2.0 * math.pi, p.n_components)  # rad
        self.wavenumber = self.omega**2 / G  # rad/m, deep water
        self._cos_h = math.cos(p.heading_rad)
        self._sin_h = math.sin(p.heading_rad)
        self._terms = _derivative_terms(self.amplitude, self.omega)
        self._scratch = np.empty(p.n_components)  # the one-point sum's terms, reused

    @property
    def variance(self) -> float:
        """Variance of the generated elevation (m^2); equals Hs^2/16 by construction."""
        return 0.5 * float(np.sum(self.amplitude**2))

    def _sum(
        self,
        t: npt.ArrayLike,
        x: npt.ArrayLike,
        y: npt.ArrayLike,
        term: tuple[np.ndarray, np.ufunc],
        phase: np.ndarray,
    ) -> np.ndarray:
        """sum_i coef_i * fn(w_i t - k_i d + phase_i) for term = (coef, fn), broadcast over
        t, x, y; d = x cos h + y sin h is the distance along the heading."""
        coef, fn = term
        if isinstance(t, float | int) and isinstance(x, float | int) and isinstance(y, float | int):
            # One point (the per-tick case): the terms compiled, without numpy's per-call
            # overhead (~5x their arithmetic), summed by numpy's dot as before, the same bits.
            d = float(x * self._cos_h + y * self._sin_h)
            out = self._scratch
            _point_terms(float(t), d, self.omega, self.wavenumber, phase, fn is np.sin, out)
            return np.asarray(out @ coef)
        tb, xb, yb = np.broadcast_arrays(
            np.asarray(t, dtype=float), np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        )
        shape = tb.shape
        tf, df = tb.ravel(), (xb * self._cos_h + yb * self._sin_h).ravel()
        out = np.empty(tf.size)
        for i in range(0, tf.size, self._CHUNK):
            rows = slice(i, i + self._CHUNK)
            out[rows] = fn(self._phase(tf[rows, None], df[rows, None], phase)) @ coef
        return out.reshape(shape)

    def _phase(self, t: float | np.ndarray, d: float | np.ndarray, phase: np.ndarray) -> np.ndarray:
        """w_i t - k_i d + phase_i (rad): t (s) and d (m) scalars, or columns for a
        (rows x components) result."""
        return t * self.omega - d * self.wavenumber + phase

    def elevation(
        self, t: npt.ArrayLike, x: npt.ArrayLike = 0.0, y: npt.ArrayLike = 0.0
    ) -> np.ndarray:
        """Surface elevation eta (m, world z) at times t (s) and points (x, y) (m)."""
        return self._sum(t, x, y, self._terms[0], self.phase)

    def elevation_rate(
        self, t: npt.ArrayLike, x: npt.ArrayLike = 0.0, y: npt.ArrayLike = 0.0
    ) -> np.ndarray:
        """d eta / dt (m/s) at times t (s) and points (x, y) (m)."""
        return self._sum(t, x, y, self._terms[1], self.phase)

    def elevation_accel(
        self, t: npt.ArrayLike, x: npt.ArrayLike = 0.0, y: npt.ArrayLike = 0.0
    ) -> np.ndarray:
        """d^2 eta / dt^2 (m/s^2) at times t (s) and points (x, y) (m)."""
        return self._sum(t, x, y, self._terms[2], self.phase)


class BoatHeave:
    """Heave (world z, m) of a small boat in a ``WaveField``.

    With ``heave_natural_period_s=None`` the boat follows the surface (a few-metre USV has
    a heave natural period of ~1–2 s, well below the 5–15 s waves). Otherwise each component
    passes through H(w) = wn^2 / (wn^2 - w^2 + 2j zeta wn w): the steady-state response of a
    mass-spring-damper hull, applied in the frequency domain so it stays exact and
    vectorised (no start-up transient).
    """

    def __init__(self, waves: WaveField) -> None:
        self.waves = waves
        p = waves.params
        if p.heave_natural_period_s is None:
            self.amplitude, self.phase = waves.amplitude, waves.phase
        else:
            wn = 2.0 * math.pi / p.heave_natural_period_s
            w = waves.omega
            h = wn**2 / (wn**2 - w**2 + 2j * p.heave_damping_ratio * wn * w)
            self.amplitude = waves.amplitude * np.abs(h)
            self.phase = waves.phase + np.angle(h)
        self._terms = _derivative_terms(self.amplitude, waves.omega)

    def heave(self, t: npt.ArrayLike, x: npt.ArrayLike = 0.0, y: npt.ArrayLike = 0.0) -> np.ndarray:
        """Boat heave z (m) at times t (s), boat at (x, y) (m)."""
        return self.waves._sum(t, x, y, self._terms[0], self.phase)

    def heave_rate(
        self, t: npt.ArrayLike, x: npt.ArrayLike = 0.0, y: npt.ArrayLike = 0.0
    ) -> np.ndarray:
        """Boat heave rate dz/dt (m/s) at times t (s), boat at (x, y) (m)."""
        return self.waves._sum(t, x, y, self._terms[1], self.phase)


# --------------------------------------------------------------------------------------
# Slow horizontal drift of the boat
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DriftParams:
    """Station-keeping drift of the boat about its mean position, per horizontal axis.

    amplitude_m: stationary standard deviation of x and of y; time_constant_s: 1/omega_0 of
    the process; damping_ratio: its zeta; max_offset_m: hard bound on |x| and |y|.
    """

    amplitude_m: float = 2.0
    time_constant_s: float = 60.0
    damping_ratio: float = 1.0
    max_offset_m: float = 6.0

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed range."""
        o = "DriftParams"
        _check(o, "amplitude_m", self.amplitude_m, 0.0, 100.0)
        _check(o, "time_constant_s", self.time_constant_s, 1.0, 1.0e5)
        _check(o, "damping_ratio", self.damping_ratio, 0.1, 5.0)
        _check(o, "max_offset_m", self.max_offset_m, 0.0, 1000.0)


class BoatDrift:
    """Bounded second-order Gauss–Markov drift of the boat in x and y (world, m).

    Each axis: dx = v dt, dv = -(w0^2 x + 2 zeta w0 v) dt + sqrt(q) dW, with q set so the
    stationary std of x is ``amplitude_m``. Second order rather than a first-order OU
    process because the winch point needs a finite, smooth velocity; an OU position has
    none (its finite differences grow as 1/sqrt(dt)). Discretised exactly for any dt (Van
    Loan), then clipped to +-max_offset_m (the outward velocity is zeroed at the bound).
    Starts at rest at the origin.
    """

    def __init__(self, params: DriftParams | None = None, seed: Seed = 0) -> None:
        self.params = params or DriftParams()
        self.params.validate()
        self._rng = _rng(seed)
        self.position = np.zeros(2)  # m, world x, y
        self.velocity = np.zeros(2)  # m/s
        self._dt_cached: float | None = None
        self._f = np.eye(2)
        self._l = np.zeros((2, 2))

    _STATE = ("position", "velocity")

    def snapshot(self) -> dict:
        """Position, velocity and the random stream, for a checkpoint."""
        return attrs_snapshot(self, self._STATE) | {"rng": rng_state(self._rng)}

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        restore_attrs(self, self._STATE, snap)
        set_rng_state(self._rng, snap["rng"])

    def _discretise(self, dt: float) -> None:
        p = self.params
        w0 = 1.0 / p.time_constant_s
        z = p.damping_ratio
        a = np.array([[0.0, 1.0], [-(w0**2), -2.0 * z * w0]])
        q = 4.0 * z * w0**3 * p.amplitude_m**2
        qc = np.array([[0.0, 0.0], [0.0, q]])
        from scipy import linalg  # here: only the disturbance service pays for importing scipy

        # Van Loan: expm([[-A, Qc], [0, A^T]] dt) = [[., F^-1 Qd], [0, F^T]].
        m = linalg.expm(np.block([[-a, qc], [np.zeros((2, 2)), a.T]]) * dt)
        f = m[2:, 2:].T
        qd = f @ m[:2, 2:]
        qd = 0.5 * (qd + qd.T)
        lam, vec = np.linalg.eigh(qd)
        self._f = f
        self._l = vec * np.sqrt(np.clip(lam, 0.0, None))
        self._dt_cached = dt

    def step(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Advance dt (s); return (position (2,) m, velocity (2,) m/s), world x, y."""
        _check("BoatDrift.step", "dt", dt, 1e-6, 3600.0)
        if dt != self._dt_cached:
            self._discretise(dt)
        # Compiled: numpy's per-call overhead on these 2x2 products is ~10x the arithmetic.
        x0, x1, v0, v1 = _drift_step(
            self._f,
            self._l,
            self.params.max_offset_m,
            np.asarray(self.position, dtype=float),
            np.asarray(self.velocity, dtype=float),
            self._rng.standard_normal((2, 2)),  # two unit normals per axis
        )
        self.position, self.velocity = np.array([x0, x1]), np.array([v0, v1])
        return self.position.copy(), self.velocity.copy()


@jit
def _transition(x, v, z, f, l):
    """F (x, v) + L z: one axis's exact step from (x (m), v (m/s)), z two unit normals."""
    return (
        x * f[0, 0] + v * f[0, 1] + (z[0] * l[0, 0] + z[1] * l[0, 1]),
        x * f[1, 0] + v * f[1, 1] + (z[0] * l[1, 0] + z[1] * l[1, 1]),
    )


@jit
def _bounded(x, v, bound):
    """(x, v) clipped to |x| <= bound (m), the outward velocity (m/s) zeroed at the bound;
    the clip as Python's min(max(x, -bound), bound), signed zeros too."""
    if abs(x) > bound and x * v > 0.0:
        v = 0.0
    x = -bound if -bound > x else x
    return bound if bound < x else x, v


@jit
def _drift_step(f, l, bound, position, velocity, z):
    """Both axes' bounded exact step: (x, y (m), v_x, v_y (m/s)); f, l the 2x2 transition
    and noise gain, z (2, 2) unit normals, a row per axis."""
    x0, v0 = _bounded(*_transition(position[0], velocity[0], z[0], f, l), bound)
    x1, v1 = _bounded(*_transition(position[1], velocity[1], z[1], f, l), bound)
    return x0, x1, v0, v1
