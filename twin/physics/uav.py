"""Multirotor UAV as a 3-D point mass with a tilt- and thrust-limited thrust vector.

Pure model, SI units, frame "world" (z up). Forces on the UAV: rotor thrust, gravity,
quadratic drag on the air-relative velocity, and an external force (the tether force at
B, N, world frame). Electrical power from momentum theory.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from twin.physics.checks import check_range as _check
from twin.runtime.checkpoint import attrs_snapshot, restore_attrs

G = 9.81  # m/s^2, the project's g (ARCHITECTURE.md)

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
    p = params
    disk = p.n_rotors * p.rotor_disk_area_m2
    t = max(thrust_n, 0.0)
    return t**1.5 / (p.figure_of_merit * math.sqrt(2.0 * p.air_density_kgm3 * disk)) + (
        p.avionics_power_w
    )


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


class _Motion(NamedTuple):
    """What ``Uav.step`` integrates, on plain floats: world-frame vectors (m, m/s, N,
    m s, m/s^2), yaw (rad), energy (J), time (s)."""

    pos: _Vec3
    vel: _Vec3
    thrust: _Vec3
    integral: _Vec3
    dist_hat: _Vec3
    yaw: float
    energy: float
    time: float


def _floats(value: npt.ArrayLike) -> _Vec3:
    """A 3-vector attribute (an array, or any sequence it was set to) as plain floats."""
    x, y, z = np.asarray(value, dtype=float).tolist()
    return x, y, z


def _limit_thrust(p: UavParams, f_des: _Vec3) -> tuple[_Vec3, bool]:
    """Project a desired thrust vector (N) into the feasible set (vertical first).

    The set {f_z >= min_thrust, |f_h| <= f_z tan(max_tilt), |f| <= max_thrust} is
    convex, so the first-order lag (a convex blend) never leaves it either.
    """
    fx, fy, fz_des = f_des
    fz = min(max(fz_des, p.min_thrust_n), p.max_thrust_n)
    h_max = min(fz * math.tan(p.max_tilt_rad), math.sqrt(max(p.max_thrust_n**2 - fz**2, 0.0)))
    h = math.hypot(fx, fy)
    limited = fz != fz_des
    if h > h_max:
        scale = h_max / h
        fx, fy = fx * scale, fy * scale
        limited = True
    return (fx, fy, fz), limited


def _drag_per_mps(p: UavParams, rx: float, ry: float, rz: float) -> float:
    """The quadratic drag's force per m/s of the air-relative velocity (rx, ry, rz) (N s/m):
    the drag is this times that velocity."""
    return 0.5 * p.air_density_kgm3 * p.drag_area_m2 * math.hypot(rx, ry, rz)


def _substep(
    p: UavParams,
    h: float,
    s: _Motion,
    sp_pos: _Vec3,
    sp_vel: _Vec3,
    wind: _Vec3,
    f_ext: _Vec3,
    yaw_sp: float,
) -> _Motion:
    """The motion after h (s) of semi-implicit Euler, component by component on floats."""
    m = p.mass_kg
    px, py, pz = s.pos
    vx, vy, vz = s.vel
    ix, iy, iz = s.integral
    dx, dy, dz = s.dist_hat
    ex, ey, ez = sp_pos[0] - px, sp_pos[1] - py, sp_pos[2] - pz
    kp = p.pos_gain_per_s
    vpx, vpy, vpz = kp * ex, kp * ey, kp * ez
    n = math.hypot(vpx, vpy, vpz)
    if n > p.max_speed_cmd_mps:
        scale = p.max_speed_cmd_mps / n
        vpx, vpy, vpz = vpx * scale, vpy * scale, vpz * scale
    vcx, vcy, vcz = sp_vel[0] + vpx, sp_vel[1] + vpy, sp_vel[2] + vpz
    kv, ki = p.vel_gain_per_s, p.pos_integral_gain_per_s3
    ax = kv * (vcx - vx) + ki * ix - dx
    ay = kv * (vcy - vy) + ki * iy - dy
    az = kv * (vcz - vz) + ki * iz - dz
    (fx, fy, fz), limited = _limit_thrust(p, (m * ax, m * ay, m * (az + G)))
    integral = s.integral
    # Conditional integration with a cap: no wind-up while the thrust is limited.
    if not limited:
        nix, niy, niz = ix + ex * h, iy + ey * h, iz + ez * h
        if ki * math.hypot(nix, niy, niz) <= p.max_integral_accel_mps2:
            integral = (nix, niy, niz)
    tau = p.thrust_time_constant_s
    blend = 1.0 if tau == 0.0 else -math.expm1(-h / tau)
    tx, ty, tz = s.thrust
    tx, ty, tz = tx + blend * (fx - tx), ty + blend * (fy - ty), tz + blend * (fz - tz)
    rx, ry, rz = wind[0] - vx, wind[1] - vy, wind[2] - vz
    drag = _drag_per_mps(p, rx, ry, rz)
    aex = (drag * rx + f_ext[0]) / m
    aey = (drag * ry + f_ext[1]) / m
    aez = (drag * rz + f_ext[2]) / m
    dist_hat = s.dist_hat
    if p.observer_time_constant_s is not None:
        # What an IMU minus the known thrust would show: the external acceleration.
        ob = -math.expm1(-h / p.observer_time_constant_s)
        dist_hat = (dx + ob * (aex - dx), dy + ob * (aey - dy), dz + ob * (aez - dz))
    vx, vy, vz = vx + (tx / m + aex) * h, vy + (ty / m + aey) * h, vz + (tz / m + aez - G) * h
    tau_yaw = p.yaw_time_constant_s
    yb = 1.0 if tau_yaw == 0.0 else -math.expm1(-h / tau_yaw)
    # Shortest way round to the yaw setpoint.
    dyaw = math.remainder(yaw_sp - s.yaw, 2 * math.pi)
    return _Motion(
        pos=(px + vx * h, py + vy * h, pz + vz * h),
        vel=(vx, vy, vz),
        thrust=(tx, ty, tz),
        integral=integral,
        dist_hat=dist_hat,
        yaw=math.remainder(s.yaw + yb * dyaw, 2 * math.pi),
        energy=s.energy + induced_power_w(math.hypot(tx, ty, tz), p) * h,
        time=s.time + h,
    )


class Uav:
    """Point-mass multirotor with a position controller; ``step`` sub-steps at
    <= max_substep_s (semi-implicit Euler).

    The vectors are (3,) arrays between steps; ``step`` integrates them as plain floats,
    as numpy's per-call overhead on 3-vectors is ~10x the arithmetic of a substep.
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

    def _motion(self) -> _Motion:
        """The state attributes as plain floats, for ``step`` to integrate."""
        return _Motion(
            pos=_floats(self.position),
            vel=_floats(self.velocity),
            thrust=_floats(self.thrust_vector_n),
            integral=_floats(self._integral_ms),
            dist_hat=_floats(self._dist_hat_mps2),
            yaw=self.yaw_rad,
            energy=self.energy_j,
            time=self.time_s,
        )

    def _set_motion(self, s: _Motion) -> None:
        """Put an integrated state back into the attributes (vectors as new arrays)."""
        self.position, self.velocity = np.array(s.pos), np.array(s.vel)
        self.thrust_vector_n = np.array(s.thrust)
        self._integral_ms, self._dist_hat_mps2 = np.array(s.integral), np.array(s.dist_hat)
        self.yaw_rad, self.energy_j, self.time_s = s.yaw, s.energy, s.time

    def step(
        self,
        dt: float,
        setpoint_pos: npt.ArrayLike,
        setpoint_vel_ff: npt.ArrayLike,
        wind_velocity: npt.ArrayLike,
        tether_force: npt.ArrayLike,
        yaw_sp_rad: float | None = None,
    ) -> UavState:
        """Advance dt (s). setpoint_pos (m), setpoint_vel_ff (m/s), wind_velocity (m/s) and
        tether_force (N, on the UAV at B) are world-frame (3,) vectors; yaw_sp_rad None
        keeps the previous yaw setpoint."""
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
        s = self._motion()
        for _ in range(n):
            s = _substep(p, dt / n, s, sp_pos, sp_vel, wind, f_ext, self._yaw_sp)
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
        drag = _drag_per_mps(self.params, wx, wy, wz)
        fx, fy, fz = fx + drag * wx, fy + drag * wy, fz + drag * wz
        p = self.params
        m = p.mass_kg
        thrust, _ = _limit_thrust(p, (-fx, -fy, m * G - fz))
        self.thrust_vector_n = np.array(thrust)
        if p.observer_time_constant_s is not None:
            self._dist_hat_mps2 = np.array([fx / m, fy / m, fz / m])

    def state(self) -> UavState:
        """The present state (arrays are copies)."""
        tx, ty, tz = _floats(self.thrust_vector_n)
        thrust = math.hypot(tx, ty, tz)
        b3x, b3y, b3z = tx / thrust, ty / thrust, tz / thrust
        # Thrust axis b3 = Rz(yaw) Ry(pitch) Rx(roll) e_z; undo yaw, then read pitch, roll.
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        bx = c * b3x + s * b3y
        by = -s * b3x + c * b3y
        roll = math.atan2(-by, math.hypot(bx, b3z))
        pitch = math.atan2(bx, b3z)
        return UavState(
            time_s=self.time_s,
            position=np.array(self.position, dtype=float),
            velocity=np.array(self.velocity, dtype=float),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=self.yaw_rad,
            thrust_n=thrust,
            thrust_vector_n=np.array(self.thrust_vector_n, dtype=float),
            electrical_power_w=induced_power_w(thrust, self.params),
            energy_j=self.energy_j,
        )
