"""Multirotor UAV as a 3-D point mass with a tilt- and thrust-limited thrust vector.

Pure model, SI units, frame "world" (z up). Forces on the UAV: rotor thrust, gravity,
quadratic drag on the air-relative velocity, and an external force (the tether force at
B, N, world frame). Electrical power from momentum theory.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from twin.physics._kernels import hypot, jit, remainder
from twin.physics.checks import check_range as _check
from twin.physics.constants import G
from twin.physics.snapshot import attrs_snapshot, restore_attrs

_Vec3 = tuple[float, float, float]
"""A 3-vector as plain floats, as ``Uav.step`` integrates it."""


def _vec3(owner: str, name: str, value: npt.ArrayLike) -> _Vec3:
    """value as three finite floats if it has shape (3,), else ValueError naming it."""
    a = np.asarray(value, dtype=float)
    if a.shape == (3,):
        x, y, z = a.tolist()
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            return x, y, z
    raise ValueError(f"{owner}.{name} must be a finite vector of shape (3,), got {value!r}")


@dataclass(frozen=True)
class UavParams:
    """Tethered hexacopter, ~7.5 kg, 18-inch rotors. Defaults are plausible, not a product.

    Thrust: magnitude in [min_thrust_n, max_thrust_n], tilt from vertical <= max_tilt_rad,
    reaching the command through a first-order lag thrust_time_constant_s (attitude and
    rotor speed together). Drag: 0.5 rho CdA |v_rel| v_rel with one CdA for all directions.

    Controller: cascaded P (position) -> P (velocity), i.e. a PD whose P term is velocity
    limited, with optional I and a disturbance observer:
    v_cmd = v_ff + sat(pos_gain * e, max_speed_cmd_mps),
    a_des = vel_gain * (v_cmd - v) + pos_integral_gain * integral(e dt) - d_hat.
    The integral term is capped at max_integral_accel_mps2 (off by default). d_hat is the
    external (drag + tether) acceleration as an IMU minus the known thrust would measure it,
    low-passed with observer_time_constant_s (None: off). The observer, not the integral,
    cancels steady tether and wind loads by default: an integrator would add overshoot to
    every setpoint step.

    Power: induced power of n_rotors of rotor_disk_area_m2 each,
    T^1.5 / (FM sqrt(2 rho n A)), plus avionics_power_w.
    """

    mass_kg: float = 7.5
    max_thrust_n: float = 160.0
    min_thrust_n: float = 5.0
    max_tilt_rad: float = math.radians(35.0)
    drag_area_m2: float = 0.3
    n_rotors: int = 6
    rotor_disk_area_m2: float = 0.164
    figure_of_merit: float = 0.7
    avionics_power_w: float = 40.0
    air_density_kgm3: float = 1.225
    pos_gain_per_s: float = 1.0
    vel_gain_per_s: float = 3.0
    pos_integral_gain_per_s3: float = 0.0
    max_integral_accel_mps2: float = 8.0
    observer_time_constant_s: float | None = 0.3
    max_speed_cmd_mps: float = 5.0
    thrust_time_constant_s: float = 0.1
    yaw_time_constant_s: float = 0.5
    max_substep_s: float = 0.005

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed range."""
        o = "UavParams"
        _check(o, "mass_kg", self.mass_kg, 0.05, 500.0)
        # Must be able to hover with margin, or the controller has nothing to work with.
        _check(o, "max_thrust_n", self.max_thrust_n, 1.1 * self.mass_kg * G, 1e5)
        _check(o, "min_thrust_n", self.min_thrust_n, 0.0, 0.9 * self.mass_kg * G)
        _check(o, "max_tilt_rad", self.max_tilt_rad, math.radians(1.0), math.radians(80.0))
        _check(o, "drag_area_m2", self.drag_area_m2, 0.0, 20.0)
        if isinstance(self.n_rotors, bool) or not isinstance(self.n_rotors, int | np.integer):
            raise ValueError(f"UavParams.n_rotors={self.n_rotors!r} must be an integer in [1, 16]")
        _check(o, "n_rotors", self.n_rotors, 1, 16)
        _check(o, "rotor_disk_area_m2", self.rotor_disk_area_m2, 1e-4, 20.0)
        _check(o, "figure_of_merit", self.figure_of_merit, 0.3, 0.9)
        _check(o, "avionics_power_w", self.avionics_power_w, 0.0, 1e4)
        _check(o, "air_density_kgm3", self.air_density_kgm3, 0.5, 1.5)
        _check(o, "pos_gain_per_s", self.pos_gain_per_s, 0.0, 50.0)
        _check(o, "vel_gain_per_s", self.vel_gain_per_s, 0.01, 100.0)
        _check(o, "pos_integral_gain_per_s3", self.pos_integral_gain_per_s3, 0.0, 100.0)
        _check(o, "max_integral_accel_mps2", self.max_integral_accel_mps2, 0.0, 50.0)
        if self.observer_time_constant_s is not None:
            _check(o, "observer_time_constant_s", self.observer_time_constant_s, 0.01, 100.0)
        _check(o, "max_speed_cmd_mps", self.max_speed_cmd_mps, 0.1, 50.0)
        _check(o, "thrust_time_constant_s", self.thrust_time_constant_s, 0.0, 5.0)
        _check(o, "yaw_time_constant_s", self.yaw_time_constant_s, 0.0, 100.0)
        _check(o, "max_substep_s", self.max_substep_s, 1e-5, 0.5 / self.vel_gain_per_s)


def induced_power_w(thrust_n: float, params: UavParams) -> float:
    """Momentum-theory power (W) to produce thrust_n, shared by n rotors, plus avionics."""
    a = _Airframe.of(params)
    return _power_w(thrust_n, a.power_div, a.avionics_w)


@dataclass(frozen=True)
class UavState:
    """UAV state after a step: position (m) and velocity (m/s) in world; Euler angles (rad,
    ZYX: yaw about z, then pitch, then roll) of the thrust axis; thrust magnitude (N) and
    vector (N, world); electrical power (W) at the end of the step; energy used since start
    (J)."""

    time_s: float
    position: np.ndarray
    velocity: np.ndarray
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    thrust_n: float
    thrust_vector_n: np.ndarray
    electrical_power_w: float
    energy_j: float

    @property
    def tilt_rad(self) -> float:
        """Angle between the thrust axis and world z (rad)."""
        t = self.thrust_vector_n
        return math.atan2(math.hypot(t[0], t[1]), t[2])


class _Airframe(NamedTuple):
    """The parameters a substep uses, as plain floats (SI; see :class:`UavParams`)."""

    m: float
    kp: float
    v_cmd_max: float  # max_speed_cmd_mps
    kv: float
    ki: float
    i_max: float  # max_integral_accel_mps2
    f_min: float
    f_max: float
    tan_tilt: float  # tan(max_tilt_rad)
    drag: float  # 0.5 rho CdA, N s^2/m^2
    power_div: float  # FM sqrt(2 rho n A): induced power is T^1.5 over this
    avionics_w: float
    observer: bool  # observer_time_constant_s is not None
    two: float = 2.0
    """The exponent of the squares in the tilt limit, an argument: CPython's x**2 is libm's
    pow(x, 2.0), not always x * x, and LLVM would fold a literal 2.0 into x * x."""

    @classmethod
    def of(cls, p: UavParams) -> _Airframe:
        """The substep's parameters from ``p``."""
        disk = p.n_rotors * p.rotor_disk_area_m2
        return cls(
            p.mass_kg,
            p.pos_gain_per_s,
            p.max_speed_cmd_mps,
            p.vel_gain_per_s,
            p.pos_integral_gain_per_s3,
            p.max_integral_accel_mps2,
            p.min_thrust_n,
            p.max_thrust_n,
            math.tan(p.max_tilt_rad),
            0.5 * p.air_density_kgm3 * p.drag_area_m2,
            p.figure_of_merit * math.sqrt(2.0 * p.air_density_kgm3 * disk),
            p.avionics_power_w,
            p.observer_time_constant_s is not None,
        )


@jit
def _power_w(thrust_n, power_div, avionics_w):
    """Momentum-theory power (W) to produce thrust_n (N): T^1.5 / power_div, plus avionics_w
    (W); see :class:`_Airframe`."""
    return max(thrust_n, 0.0) ** 1.5 / power_div + avionics_w


@jit
def _limit_thrust(c, fx, fy, fz_des):
    """Project a desired thrust vector (N) into the feasible set (vertical first): the
    thrust (N) and whether it was limited.

    The set {f_z >= min_thrust, |f_h| <= f_z tan(max_tilt), |f| <= max_thrust} is
    convex, so the first-order lag (a convex blend) never leaves it either.
    """
    fz = min(max(fz_des, c.f_min), c.f_max)
    h_max = min(fz * c.tan_tilt, math.sqrt(max(c.f_max**c.two - fz**c.two, 0.0)))
    h = hypot(fx, fy)
    limited = fz != fz_des
    if h > h_max:
        scale = h_max / h
        fx, fy = fx * scale, fy * scale
        limited = True
    return (fx, fy, fz), limited


@jit
def _drag_per_mps(c, rx, ry, rz):
    """The quadratic drag's force per m/s of the air-relative velocity (rx, ry, rz) (N s/m):
    the drag is this times that velocity."""
    return c.drag * hypot(rx, ry, rz)


@jit
def _substep(c, h, lags, s, sp_pos, sp_vel, wind, f_ext, yaw_sp):
    """The motion ``s`` (:data:`_MOTION`) after h (s) of semi-implicit Euler, component by
    component; lags: the thrust's, the observer's and the yaw's blend over h."""
    m = c.m
    px, py, pz, vx, vy, vz, tx, ty, tz, ix, iy, iz, dx, dy, dz, yaw, energy, time = s
    ex, ey, ez = sp_pos[0] - px, sp_pos[1] - py, sp_pos[2] - pz
    vpx, vpy, vpz = c.kp * ex, c.kp * ey, c.kp * ez
    n = hypot(vpx, vpy, vpz)
    if n > c.v_cmd_max:
        scale = c.v_cmd_max / n
        vpx, vpy, vpz = vpx * scale, vpy * scale, vpz * scale
    vcx, vcy, vcz = sp_vel[0] + vpx, sp_vel[1] + vpy, sp_vel[2] + vpz
    ax = c.kv * (vcx - vx) + c.ki * ix - dx
    ay = c.kv * (vcy - vy) + c.ki * iy - dy
    az = c.kv * (vcz - vz) + c.ki * iz - dz
    (fx, fy, fz), limited = _limit_thrust(c, m * ax, m * ay, m * (az + G))
    # Conditional integration with a cap: no wind-up while the thrust is limited.
    if not limited:
        nix, niy, niz = ix + ex * h, iy + ey * h, iz + ez * h
        if c.ki * hypot(nix, niy, niz) <= c.i_max:
            ix, iy, iz = nix, niy, niz
    blend, ob, yb = lags
    tx, ty, tz = tx + blend * (fx - tx), ty + blend * (fy - ty), tz + blend * (fz - tz)
    rx, ry, rz = wind[0] - vx, wind[1] - vy, wind[2] - vz
    drag = _drag_per_mps(c, rx, ry, rz)
    aex = (drag * rx + f_ext[0]) / m
    aey = (drag * ry + f_ext[1]) / m
    aez = (drag * rz + f_ext[2]) / m
    if c.observer:
        # What an IMU minus the known thrust would show: the external acceleration.
        dx, dy, dz = dx + ob * (aex - dx), dy + ob * (aey - dy), dz + ob * (aez - dz)
    vx, vy, vz = vx + (tx / m + aex) * h, vy + (ty / m + aey) * h, vz + (tz / m + aez - G) * h
    # Shortest way round to the yaw setpoint.
    dyaw = remainder(yaw_sp - yaw, 2 * math.pi)
    return (
        *(px + vx * h, py + vy * h, pz + vz * h),
        *(vx, vy, vz),
        *(tx, ty, tz),
        *(ix, iy, iz),
        *(dx, dy, dz),
        remainder(yaw + yb * dyaw, 2 * math.pi),
        energy + _power_w(hypot(tx, ty, tz), c.power_div, c.avionics_w) * h,
        time + h,
    )


@jit
def _substeps(airframe, n, h, lags, s, sp_pos, sp_vel, wind, f_ext, yaw_sp):
    """The motion ``s`` after n substeps of h (s): one step's whole integration; airframe:
    an :class:`_Airframe`'s values as a plain tuple, which numba takes in ~1.4 us less."""
    c = _Airframe(*airframe)
    for _ in range(n):
        s = _substep(c, h, lags, s, sp_pos, sp_vel, wind, f_ext, yaw_sp)
    return s


def _lag(h: float, tau: float | None) -> float:
    """The share of the way a first-order lag of time constant tau (s) goes in h (s); all
    of it for tau 0 (no lag)."""
    return 1.0 if not tau else -math.expm1(-h / tau)


_MOTION = (
    "position",
    "velocity",
    "thrust_vector_n",
    "_integral_ms",
    "_dist_hat_mps2",
    "yaw_rad",
    "energy_j",
    "time_s",
)
"""What a substep integrates, as 18 floats in this order: world-frame vectors (m, m/s, N,
m s, m/s^2), yaw (rad), energy (J), time (s)."""


class Uav:
    """Point-mass multirotor with a position controller; ``step`` sub-steps at
    <= max_substep_s (semi-implicit Euler).

    The vectors are (3,) arrays between steps; ``step`` integrates them as plain floats in
    one compiled call (``_substeps``), as numpy's per-call overhead on 3-vectors is ~10x
    the arithmetic of a substep.
    """

    def __init__(
        self,
        params: UavParams | None = None,
        position: npt.ArrayLike = (0.0, 0.0, 50.0),
        velocity: npt.ArrayLike = (0.0, 0.0, 0.0),
        yaw_rad: float = 0.0,
    ) -> None:
        self.params = params or UavParams()
        self.params.validate()
        p = self.params
        self.time_s = 0.0
        self.position = np.array(_vec3("Uav", "position", position))
        self.velocity = np.array(_vec3("Uav", "velocity", velocity))
        _check("Uav", "yaw_rad", yaw_rad, -4 * math.pi, 4 * math.pi)
        self.yaw_rad = float(yaw_rad)
        self._yaw_sp = self.yaw_rad
        # Start trimmed for hover without external load.
        self.thrust_vector_n = np.array([0.0, 0.0, p.mass_kg * G])
        self._integral_ms = np.zeros(3)  # integral of position error, m s
        self._dist_hat_mps2 = np.zeros(3)  # observer estimate of external acceleration
        self.energy_j = 0.0
        self._airframe = _Airframe.of(p)

    def _motion(self) -> tuple[float, ...]:
        """The state attributes as the 18 floats of :data:`_MOTION`, for ``step``."""
        vectors = (np.asarray(getattr(self, name), dtype=float).tolist() for name in _MOTION[:5])
        scalars = (float(getattr(self, name)) for name in _MOTION[5:])
        return (*itertools.chain.from_iterable(vectors), *scalars)

    def _set_motion(self, s: tuple[float, ...]) -> None:
        """Put an integrated state back into the attributes (vectors as new arrays)."""
        for k, name in enumerate(_MOTION[:5]):
            setattr(self, name, np.array(s[3 * k : 3 * k + 3]))
        self.yaw_rad, self.energy_j, self.time_s = s[15:]

    def step(
        self,
        dt: float,
        setpoint_pos: npt.ArrayLike,
        setpoint_vel_ff: npt.ArrayLike,
        wind_velocity: npt.ArrayLike,
        tether_force: npt.ArrayLike,
        yaw_sp_rad: float | None = None,
        max_thrust_n: float | None = None,
    ) -> UavState:
        """Advance dt (s). setpoint_pos (m), setpoint_vel_ff (m/s), wind_velocity (m/s) and
        tether_force (N, on the UAV at B) are world-frame (3,) vectors; yaw_sp_rad None
        keeps the previous yaw setpoint; max_thrust_n (N) lowers the thrust limit for this
        step (a power line's brownout), None keeps the airframe's."""
        _check("Uav.step", "dt", dt, 1e-6, 10.0)
        sp_pos = _vec3("Uav.step", "setpoint_pos", setpoint_pos)
        sp_vel = _vec3("Uav.step", "setpoint_vel_ff", setpoint_vel_ff)
        wind = _vec3("Uav.step", "wind_velocity", wind_velocity)
        f_ext = _vec3("Uav.step", "tether_force", tether_force)
        if yaw_sp_rad is not None:
            _check("Uav.step", "yaw_sp_rad", yaw_sp_rad, -4 * math.pi, 4 * math.pi)
            self._yaw_sp = float(yaw_sp_rad)
        p = self.params
        n = max(1, math.ceil(dt / p.max_substep_s - 1e-9))
        h = dt / n
        # The observer's lag is unused without it (its time constant None).
        lags = tuple(
            _lag(h, tau)
            for tau in (p.thrust_time_constant_s, p.observer_time_constant_s, p.yaw_time_constant_s)
        )
        airframe = self._airframe
        if max_thrust_n is not None:
            _check("Uav.step", "max_thrust_n", max_thrust_n, 0.0, 1e9)
            cap = max(max_thrust_n, 1e-3)
            airframe = airframe._replace(f_max=min(airframe.f_max, cap))
            # The power is not there: the thrust drops to the limit at once, not through the
            # lag of a command (every substep then draws at most the limit's power).
            norm = float(np.linalg.norm(self.thrust_vector_n))
            if norm > cap:
                self.thrust_vector_n = np.asarray(self.thrust_vector_n, dtype=float) * (cap / norm)
        s = _substeps(
            tuple(airframe),
            n,
            h,
            lags,
            self._motion(),
            sp_pos,
            sp_vel,
            wind,
            f_ext,
            self._yaw_sp,
        )
        self._set_motion(s)
        return self.state()

    _STATE = (
        "time_s",
        "position",
        "velocity",
        "yaw_rad",
        "_yaw_sp",
        "thrust_vector_n",
        "_integral_ms",
        "_dist_hat_mps2",
        "energy_j",
    )

    def snapshot(self) -> dict:
        """The integrator's whole state (SI, world), for a checkpoint."""
        return attrs_snapshot(self, self._STATE)

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        restore_attrs(self, self._STATE, snap)

    def trim(
        self, external_force_n: npt.ArrayLike, wind_mps: npt.ArrayLike = (0.0, 0.0, 0.0)
    ) -> None:
        """Start in equilibrium, at rest, under a steady external force (N, world; e.g. the
        tether's) and a steady wind (m/s, world) whose drag adds to it: thrust balances
        weight and both, and the disturbance observer already knows them."""
        fx, fy, fz = _vec3("Uav.trim", "external_force_n", external_force_n)
        wx, wy, wz = _vec3("Uav.trim", "wind_mps", wind_mps)
        drag = _drag_per_mps(self._airframe, wx, wy, wz)
        fx, fy, fz = fx + drag * wx, fy + drag * wy, fz + drag * wz
        p = self.params
        m = p.mass_kg
        thrust, _ = _limit_thrust(self._airframe, -fx, -fy, m * G - fz)
        self.thrust_vector_n = np.array(thrust)
        if p.observer_time_constant_s is not None:
            self._dist_hat_mps2 = np.array([fx / m, fy / m, fz / m])

    def state(self) -> UavState:
        """The present state (arrays are copies)."""
        tx, ty, tz = np.asarray(self.thrust_vector_n, dtype=float).tolist()
        thrust = math.hypot(tx, ty, tz)
        b3x, b3y, b3z = tx / thrust, ty / thrust, tz / thrust
        # Thrust axis b3 = Rz(yaw) Ry(pitch) Rx(roll) e_z; undo yaw, then read pitch, roll.
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        bx = c * b3x + s * b3y
        by = -s * b3x + c * b3y
        roll = math.atan2(-by, math.hypot(bx, b3z))
        pitch = math.atan2(bx, b3z)
        a = self._airframe
        return UavState(
            time_s=self.time_s,
            position=np.array(self.position, dtype=float),
            velocity=np.array(self.velocity, dtype=float),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=self.yaw_rad,
            thrust_n=thrust,
            thrust_vector_n=np.array(self.thrust_vector_n, dtype=float),
            electrical_power_w=_power_w(thrust, a.power_div, a.avionics_w),
            energy_j=self.energy_j,
        )
