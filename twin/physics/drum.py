"""Tether winch: drum + motor dynamics under a cascaded length/speed controller.

Pure model, SI units. Sign convention: paid-out length L (m) grows when line leaves the
drum; line speed v = dL/dt = r * omega (m/s) and motor torque tau (N m, at the drum, gear
ratio folded in) are positive in the pay-out direction. Tether tension T >= 0 (N) pulls line
off the drum, i.e. acts as a pay-out torque T * r.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import NamedTuple

from twin.physics._kernels import jit
from twin.physics.checks import check_range as _check
from twin.physics.snapshot import attrs_snapshot, restore_attrs

_FRICTION_SMOOTH_RADPS = 0.5  # tanh width of Coulomb friction: no stick-slip chatter


@jit
def _clamp(x, lo, hi):
    """x limited to [lo, hi] (lo <= hi), as min(max(x, lo), hi)."""
    return lo if x < lo else hi if x > hi else x


class _Drum(NamedTuple):
    """The parameters a substep uses, as plain floats (SI, at the drum)."""

    r: float
    j: float
    a_dec: float  # the position loop's deceleration, half the acceleration limit (m/s^2)
    v_max: float
    a_max: float
    tau_max: float
    kp_pos: float
    kp: float
    ki: float
    l_min: float
    l_cap: float
    eff: float
    k_cu: float
    visc: float
    coul: float


@jit
def _friction_nm(d, omega):
    """Friction torque opposing drum rotation (N m, sign of omega (rad/s))."""
    return d.visc * omega + d.coul * math.tanh(omega / _FRICTION_SMOOTH_RADPS)


@jit
def _substeps(drum, n, h, l_ref, v_ff, tau_tension, length, rate, a, tau, integral):
    """n substeps of h (s) toward l_ref (m) with feed-forward v_ff (m/s) against the
    tension's pay-out torque tau_tension (N m), from (length m, rate m/s, a m/s^2, tau N m,
    integral m/s^2): (length, rate, a, tau, integral, energy J, saturated, overloaded). drum:
    a :class:`_Drum`'s values as a plain tuple, which numba takes in ~1.4 us less."""
    d = _Drum(*drum)
    saturated = overloaded = False
    energy = 0.0
    for _ in range(n):
        # Position loop: P near the target, sqrt (constant-deceleration) law far away.
        e = l_ref - length
        v_pos = math.copysign(min(d.kp_pos * abs(e), math.sqrt(2 * d.a_dec * abs(e))), e)
        v_ref = v_ff + v_pos
        if abs(v_ref) > d.v_max:
            v_ref = math.copysign(d.v_max, v_ref)
            saturated = True
        # Speed loop: PI -> acceleration, kept inside the accel limit and so that the
        # next speed stays inside the speed limit.
        v = rate
        ev = v_ref - v
        a_des = d.kp * ev + integral
        a_hi = _clamp((d.v_max - v) / h, -d.a_max, d.a_max)
        a_lo = _clamp((-d.v_max - v) / h, -d.a_max, d.a_max)
        a_cmd = _clamp(a_des, a_lo, a_hi)
        # Inverse drum model: torque that gives a_cmd against tension and friction.
        omega = v / d.r
        tau_load = tau_tension - _friction_nm(d, omega)
        tau_cmd = d.j * a_cmd / d.r - tau_load
        tau = _clamp(tau_cmd, -d.tau_max, d.tau_max)
        clipped = a_cmd != a_des or tau != tau_cmd
        saturated |= clipped
        if not clipped:  # conditional integration: no wind-up while limited
            integral += d.ki * ev * h
        a = (tau + tau_load) * d.r / d.j
        v_new = v + a * h
        overloaded |= tau_load > d.tau_max or abs(v_new) > d.v_max * (1.0 + 1e-9)
        l_new = length + 0.5 * (v + v_new) * h
        # End stops: the line cannot go below the minimum nor past the drum capacity.
        if l_new < d.l_min or l_new > d.l_cap:
            l_new = _clamp(l_new, d.l_min, d.l_cap)
            v_new = 0.0
            a = (v_new - v) / h
            saturated = True
        # Electrical power: drive efficiency on mechanical power, plus copper loss.
        p_mech = tau * omega
        p_el = p_mech / d.eff if p_mech >= 0 else p_mech * d.eff
        p_el += d.k_cu * tau * tau
        energy += p_el * h
        length, rate = l_new, v_new
    return length, rate, a, tau, integral, energy, saturated, overloaded


class WinchMode(StrEnum):
    """track: follow length_ref_m + rate_ff_mps; hold: keep the length present on entry;
    reel_in: haul in at the speed limit down to min_length_m."""

    TRACK = "track"
    HOLD = "hold"
    REEL_IN = "reel_in"


@dataclass(frozen=True)
class WinchParams:
    """Winch parameters. Defaults: a fast winch for a ~50 m, 0.042 kg/m tether that can
    follow sea-state-4 heave (needs >= ~1.5 m/s line speed and ~2 m/s^2).

    Torque, inertia and friction are referred to the drum (gearbox folded in). inertia
    includes the reflected rotor and the wound tether (~2 kg at r = 0.05 m -> 5e-3 kg m^2).
    Position loop: v_ref = rate_ff + min(pos_gain * e, sqrt(2 * 0.5 * max_accel * |e|)) so
    the approach decelerates within half the acceleration limit. Speed loop: PI on the
    speed error producing an acceleration, turned into torque through the drum model
    (inertia, measured tension, friction). efficiency: drive/gear efficiency applied to
    mechanical power (divided when motoring, multiplied when regenerating);
    copper_loss_w_per_nm2: I^2 R loss as k * tau^2 (holding a load costs power).
    Friction: viscous + Coulomb smoothed by tanh(omega / 0.5 rad/s).
    """

    drum_radius_m: float = 0.05
    inertia_kgm2: float = 0.012
    max_torque_nm: float = 8.0
    max_speed_mps: float = 2.0
    max_accel_mps2: float = 4.0
    pos_gain_per_s: float = 4.0
    speed_kp_per_s: float = 40.0
    speed_ki_per_s2: float = 100.0
    efficiency: float = 0.85
    copper_loss_w_per_nm2: float = 2.0
    viscous_friction_nms: float = 0.002
    coulomb_friction_nm: float = 0.05
    min_length_m: float = 0.5
    capacity_m: float = 80.0
    max_substep_s: float = 0.002

    @classmethod
    def slow(cls) -> WinchParams:
        """A slow winch (0.3 m/s, 0.5 m/s^2, 3 N m): too slow to follow sea-state-4 heave
        (a 1.25 m, 0.1 Hz heave already needs 0.79 m/s)."""
        return replace(cls(), max_speed_mps=0.3, max_accel_mps2=0.5, max_torque_nm=3.0)

    def validate(self) -> None:
        """Raise ValueError naming the first field outside its allowed range."""
        o = "WinchParams"
        _check(o, "drum_radius_m", self.drum_radius_m, 0.005, 1.0)
        _check(o, "inertia_kgm2", self.inertia_kgm2, 1e-5, 100.0)
        _check(o, "max_torque_nm", self.max_torque_nm, 0.01, 1e4)
        _check(o, "max_speed_mps", self.max_speed_mps, 0.01, 20.0)
        _check(o, "max_accel_mps2", self.max_accel_mps2, 0.01, 100.0)
        _check(o, "pos_gain_per_s", self.pos_gain_per_s, 0.01, 100.0)
        _check(o, "speed_kp_per_s", self.speed_kp_per_s, 0.1, 1000.0)
        _check(o, "speed_ki_per_s2", self.speed_ki_per_s2, 0.0, 1e5)
        _check(o, "efficiency", self.efficiency, 0.05, 1.0)
        _check(o, "copper_loss_w_per_nm2", self.copper_loss_w_per_nm2, 0.0, 1e4)
        _check(o, "viscous_friction_nms", self.viscous_friction_nms, 0.0, 100.0)
        _check(o, "coulomb_friction_nm", self.coulomb_friction_nm, 0.0, 100.0)
        _check(o, "min_length_m", self.min_length_m, 0.0, 100.0)
        _check(o, "capacity_m", self.capacity_m, self.min_length_m + 1.0, 10000.0)
        # The explicit speed loop needs kp * h well below 2 for stability.
        _check(o, "max_substep_s", self.max_substep_s, 1e-5, 1.0 / self.speed_kp_per_s)


@dataclass(frozen=True)
class WinchStep:
    """Winch output after a step. Values are at the end of the step, except
    electrical_power_w: the mean over the step (energy / dt), W, negative when
    regenerating. saturated: a torque, acceleration or speed limit, or an end stop, was
    active during the step. overloaded: the line back-drove the drum during the step: its
    pull, less friction, was beyond the motor's torque (it pays out whatever the motor
    does), or the line ran faster than max_speed_mps (only a load can make it: the
    controller never asks for more)."""

    length_m: float
    rate_mps: float
    accel_mps2: float
    motor_torque_nm: float
    electrical_power_w: float
    saturated: bool
    length_ref_m: float
    mode: WinchMode
    overloaded: bool = False


class Winch:
    """Drum + motor + controller. ``step`` sub-steps at <= max_substep_s for stability,
    compiled (``_substeps``)."""

    def __init__(self, params: WinchParams | None = None, initial_length_m: float = 50.0):
        self.params = params or WinchParams()
        self.params.validate()
        p = self.params
        _check("Winch", "initial_length_m", initial_length_m, p.min_length_m, p.capacity_m)
        self.length_m = float(initial_length_m)
        self.rate_mps = 0.0
        self.accel_mps2 = 0.0
        self.motor_torque_nm = 0.0
        self.energy_j = 0.0  # electrical energy drawn (net of regeneration), J
        self._integral_mps2 = 0.0  # speed-loop integrator state (acceleration)
        self._mode = WinchMode.TRACK
        self._hold_length_m = self.length_m
        self._drum = _Drum(
            p.drum_radius_m,
            p.inertia_kgm2,
            0.5 * p.max_accel_mps2,
            p.max_speed_mps,
            p.max_accel_mps2,
            p.max_torque_nm,
            p.pos_gain_per_s,
            p.speed_kp_per_s,
            p.speed_ki_per_s2,
            p.min_length_m,
            p.capacity_m,
            p.efficiency,
            p.copper_loss_w_per_nm2,
            p.viscous_friction_nms,
            p.coulomb_friction_nm,
        )

    _STATE = (
        "length_m",
        "rate_mps",
        "accel_mps2",
        "motor_torque_nm",
        "energy_j",
        "_integral_mps2",
        "_hold_length_m",
    )

    def snapshot(self) -> dict:
        """Drum, motor and controller state (SI), for a checkpoint."""
        return attrs_snapshot(self, self._STATE) | {"mode": list(WinchMode).index(self._mode)}

    def restore(self, snap: Mapping) -> None:
        """Carry on from a :meth:`snapshot`."""
        restore_attrs(self, self._STATE, snap)
        self._mode = list(WinchMode)[int(snap["mode"])]

    def step(
        self,
        dt: float,
        length_ref_m: float,
        rate_ff_mps: float,
        tension_n: float,
        mode: WinchMode | str = WinchMode.TRACK,
    ) -> WinchStep:
        """Advance dt (s) toward length_ref_m (m) with rate feed-forward rate_ff_mps (m/s),
        the tether pulling with tension_n (N, >= 0) at the drum; return the new state."""
        p = self.params
        _check("Winch.step", "dt", dt, 1e-6, 10.0)
        _check("Winch.step", "length_ref_m", length_ref_m, -1e4, 1e4)
        _check("Winch.step", "rate_ff_mps", rate_ff_mps, -100.0, 100.0)
        _check("Winch.step", "tension_n", tension_n, 0.0, 1e6)
        try:
            mode = WinchMode(mode)
        except ValueError:
            raise ValueError(
                f"Winch.step.mode={mode!r} must be one of {[m.value for m in WinchMode]}"
            ) from None
        if mode is WinchMode.HOLD and self._mode is not WinchMode.HOLD:
            self._hold_length_m = self.length_m
        self._mode = mode
        if mode is WinchMode.HOLD:
            l_ref, v_ff = self._hold_length_m, 0.0
        elif mode is WinchMode.REEL_IN:
            l_ref, v_ff = p.min_length_m, 0.0
        else:
            l_ref, v_ff = float(length_ref_m), float(rate_ff_mps)
        l_ref = min(max(l_ref, p.min_length_m), p.capacity_m)

        n = max(1, math.ceil(dt / p.max_substep_s - 1e-9))
        length, rate, a, tau, integral, energy, saturated, overloaded = _substeps(
            tuple(self._drum),
            n,
            dt / n,
            l_ref,
            v_ff,
            tension_n * p.drum_radius_m,  # the tension's pay-out torque, constant over the step
            self.length_m,
            self.rate_mps,
            self.accel_mps2,
            self.motor_torque_nm,
            self._integral_mps2,
        )
        self.length_m, self.rate_mps, self.accel_mps2 = length, rate, a
        self.motor_torque_nm = tau
        self._integral_mps2 = integral
        self.energy_j += energy
        return WinchStep(
            length_m=self.length_m,
            rate_mps=self.rate_mps,
            accel_mps2=self.accel_mps2,
            motor_torque_nm=self.motor_torque_nm,
            electrical_power_w=energy / dt,
            saturated=saturated,
            length_ref_m=l_ref,
            mode=mode,
            overloaded=overloaded,
        )
