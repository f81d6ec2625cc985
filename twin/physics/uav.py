"""Multirotor UAV as a 3-D point mass with a tilt- and thrust-limited thrust vector.

Pure model, SI units, frame "world" (z up). Forces on the UAV: rotor thrust, gravity,
quadratic drag on the air-relative velocity, and an external force (the tether force at
B, N, world frame). Electrical power from momentum theory.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from twin.physics.checks import check_range as _check

G = 9.81  # m/s^2, the project's g (ARCHITECTURE.md)
_E_Z = np.array([0.0, 0.0, 1.0])


def _vec3(owner: str, name: str, value: npt.ArrayLike) -> np.ndarray:
    """value as a finite float array of shape (3,), else ValueError naming it."""
    a = np.asarray(value, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{owner}.{name} must be a finite vector of shape (3,), got {value!r}")
    return a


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


class Uav:
    """Point-mass multirotor with a position controller; ``step`` sub-steps at
    <= max_substep_s (semi-implicit Euler)."""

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
        self.position = _vec3("Uav", "position", position).copy()
        self.velocity = _vec3("Uav", "velocity", velocity).copy()
        _check("Uav", "yaw_rad", yaw_rad, -4 * math.pi, 4 * math.pi)
        self.yaw_rad = float(yaw_rad)
        self._yaw_sp = self.yaw_rad
        # Start trimmed for hover without external load.
        self.thrust_vector_n = p.mass_kg * G * _E_Z
        self._integral_ms = np.zeros(3)  # integral of position error, m s
        self._dist_hat_mps2 = np.zeros(3)  # observer estimate of external acceleration
        self.energy_j = 0.0

    def _limit_thrust(self, f_des: np.ndarray) -> tuple[np.ndarray, bool]:
        """Project a desired thrust vector into the feasible set (vertical first).

        The set {f_z >= min_thrust, |f_h| <= f_z tan(max_tilt), |f| <= max_thrust} is
        convex, so the first-order lag (a convex blend) never leaves it either.
        """
        p = self.params
        fz = min(max(f_des[2], p.min_thrust_n), p.max_thrust_n)
        h_max = min(fz * math.tan(p.max_tilt_rad), math.sqrt(max(p.max_thrust_n**2 - fz**2, 0.0)))
        fh = f_des[:2]
        h = math.hypot(fh[0], fh[1])
        limited = fz != f_des[2]
        if h > h_max:
            fh = fh * (h_max / h)
            limited = True
        return np.array([fh[0], fh[1], fz]), limited

    def _substep(
        self,
        h: float,
        sp_pos: np.ndarray,
        sp_vel: np.ndarray,
        wind: np.ndarray,
        f_ext: np.ndarray,
    ) -> None:
        p = self.params
        e = sp_pos - self.position
        v_p = p.pos_gain_per_s * e
        n = float(np.linalg.norm(v_p))
        if n > p.max_speed_cmd_mps:
            v_p *= p.max_speed_cmd_mps / n
        v_cmd = sp_vel + v_p
        a_int = p.pos_integral_gain_per_s3 * self._integral_ms
        a_des = p.vel_gain_per_s * (v_cmd - self.velocity) + a_int - self._dist_hat_mps2
        f_cmd, limited = self._limit_thrust(p.mass_kg * (a_des + G * _E_Z))
        # Conditional integration with a cap: no wind-up while the thrust is limited.
        if not limited:
            new_int = self._integral_ms + e * h
            a_new = p.pos_integral_gain_per_s3 * float(np.linalg.norm(new_int))
            if a_new <= p.max_integral_accel_mps2:
                self._integral_ms = new_int
        tau = p.thrust_time_constant_s
        blend = 1.0 if tau == 0.0 else -math.expm1(-h / tau)
        self.thrust_vector_n = self.thrust_vector_n + blend * (f_cmd - self.thrust_vector_n)
        v_rel = wind - self.velocity
        f_drag = 0.5 * p.air_density_kgm3 * p.drag_area_m2 * float(np.linalg.norm(v_rel)) * v_rel
        a_ext = (f_drag + f_ext) / p.mass_kg
        acc = self.thrust_vector_n / p.mass_kg + a_ext - G * _E_Z
        if p.observer_time_constant_s is not None:
            # What an IMU minus the known thrust would show: the external acceleration.
            ob = -math.expm1(-h / p.observer_time_constant_s)
            self._dist_hat_mps2 = self._dist_hat_mps2 + ob * (a_ext - self._dist_hat_mps2)
        self.velocity = self.velocity + acc * h
        self.position = self.position + self.velocity * h
        ty = p.yaw_time_constant_s
        yb = 1.0 if ty == 0.0 else -math.expm1(-h / ty)
        # Shortest way round to the yaw setpoint.
        dyaw = math.remainder(self._yaw_sp - self.yaw_rad, 2 * math.pi)
        self.yaw_rad = math.remainder(self.yaw_rad + yb * dyaw, 2 * math.pi)
        self.energy_j += induced_power_w(float(np.linalg.norm(self.thrust_vector_n)), p) * h
        self.time_s += h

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
        n = max(1, math.ceil(dt / self.params.max_substep_s - 1e-9))
        for _ in range(n):
            self._substep(dt / n, sp_pos, sp_vel, wind, f_ext)
        return self.state()

    def trim(self, external_force_n: npt.ArrayLike) -> None:
        """Start in equilibrium under a steady external force (N, world), e.g. the tether's:
        thrust balances weight and force, and the disturbance observer already knows it."""
        f = _vec3("Uav.trim", "external_force_n", external_force_n)
        p = self.params
        self.thrust_vector_n, _ = self._limit_thrust(p.mass_kg * G * _E_Z - f)
        if p.observer_time_constant_s is not None:
            self._dist_hat_mps2 = f / p.mass_kg

    def state(self) -> UavState:
        """The present state (arrays are copies)."""
        t = self.thrust_vector_n
        thrust = float(np.linalg.norm(t))
        b3 = t / thrust
        # Thrust axis b3 = Rz(yaw) Ry(pitch) Rx(roll) e_z; undo yaw, then read pitch, roll.
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        bx = c * b3[0] + s * b3[1]
        by = -s * b3[0] + c * b3[1]
        roll = math.atan2(-by, math.hypot(bx, b3[2]))
        pitch = math.atan2(bx, b3[2])
        return UavState(
            time_s=self.time_s,
            position=self.position.copy(),
            velocity=self.velocity.copy(),
            roll_rad=roll,
            pitch_rad=pitch,
            yaw_rad=self.yaw_rad,
            thrust_n=thrust,
            thrust_vector_n=t.copy(),
            electrical_power_w=induced_power_w(thrust, self.params),
            energy_j=self.energy_j,
        )
