"""Tests of twin.physics.airframe: controller response, limits, momentum-theory power, frames.

Truths used: momentum theory written out here (not the model's helper), static force
balance in hover and in steady wind, rotation matrices built here from the Euler angles.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from twin.physics.airframe import Uav, UavParams, UavState

ZERO = np.zeros(3)
HOME = np.array([0.0, 0.0, 50.0])


def _momentum_theory_w(thrust_n: float, p: UavParams) -> float:
    """Ideal induced power / FM of n rotors sharing thrust_n, plus avionics."""
    per_rotor = thrust_n / p.n_rotors
    v_induced = math.sqrt(per_rotor / (2.0 * p.air_density_kgm3 * p.rotor_disk_area_m2))
    return p.n_rotors * per_rotor * v_induced / p.figure_of_merit + p.avionics_power_w


def _hover(
    u: Uav, seconds: float, wind: np.ndarray = ZERO, tether: np.ndarray = ZERO
) -> list[UavState]:
    dt = 0.02
    return [u.step(dt, HOME, ZERO, wind, tether) for _ in range(int(seconds / dt))]


def test_step_response_overshoot_and_settling() -> None:
    # Bounds: 5 m horizontal step, overshoot < 2 %, 2 % settling < 4 s, 90 % rise > 1 s
    # (a 5 m move cannot be done much faster at a 35 deg tilt limit).
    u = Uav(position=HOME)
    dt = 0.02
    target = HOME + np.array([5.0, 0.0, 0.0])
    out = [u.step(dt, target, ZERO, ZERO, ZERO) for _ in range(int(12 / dt))]
    x = np.array([s.position[0] for s in out])
    t = dt * np.arange(1, len(out) + 1)
    outside = np.nonzero(np.abs(x - 5.0) > 0.1)[0]
    assert (x.max() - 5.0) / 5.0 < 0.02
    assert t[outside[-1] + 1] < 4.0
    assert t[np.argmax(x > 4.5)] > 1.0
    assert abs(x[-1] - 5.0) < 1e-3
    z = np.array([s.position[2] for s in out])
    assert np.max(np.abs(z - 50.0)) < 0.05  # altitude held while translating


def test_large_step_respects_the_speed_command_limit() -> None:
    p = UavParams()
    u = Uav(p, position=HOME)
    out = [u.step(0.02, HOME + np.array([40.0, 0.0, 0.0]), ZERO, ZERO, ZERO) for _ in range(1000)]
    speed = max(float(np.linalg.norm(s.velocity)) for s in out)
    assert p.max_speed_cmd_mps * 0.95 < speed < p.max_speed_cmd_mps * 1.05
    assert out[-1].position[0] == pytest.approx(40.0, abs=0.01)


def test_hover_power_is_the_momentum_theory_closed_form() -> None:
    p = UavParams()
    u = Uav(p, position=HOME)
    s = _hover(u, 5.0)[-1]
    weight = p.mass_kg * 9.81
    assert s.thrust_n == pytest.approx(weight, rel=1e-9)
    assert s.electrical_power_w == pytest.approx(_momentum_theory_w(weight, p), rel=1e-9)
    # Same closed form as T^1.5 / (FM sqrt(2 rho A_total)) + avionics.
    a_total = p.n_rotors * p.rotor_disk_area_m2
    closed = weight**1.5 / (p.figure_of_merit * math.sqrt(2 * p.air_density_kgm3 * a_total))
    assert s.electrical_power_w == pytest.approx(closed + p.avionics_power_w, rel=1e-9)
    # Energy is power integrated over time: constant power for 5 s.
    assert s.energy_j == pytest.approx(5.0 * s.electrical_power_w, rel=1e-6)


def test_power_rises_with_downward_tether_force() -> None:
    p = UavParams()
    powers = []
    for pull in (0.0, 10.0, 20.0, 40.0):
        u = Uav(p, position=HOME)
        s = _hover(u, 8.0, tether=np.array([0.0, 0.0, -pull]))[-1]
        # Static balance: thrust carries weight + tether pull, position held.
        assert s.thrust_n == pytest.approx(p.mass_kg * 9.81 + pull, rel=1e-4)
        assert np.linalg.norm(s.position - HOME) < 1e-3
        assert s.electrical_power_w == pytest.approx(
            _momentum_theory_w(p.mass_kg * 9.81 + pull, p), rel=1e-4
        )
        powers.append(s.electrical_power_w)
    assert all(np.diff(powers) > 0)


def test_steady_wind_is_balanced_by_tilting_into_it() -> None:
    p = UavParams()
    u = Uav(p, position=HOME)
    wind = np.array([8.0, 0.0, 0.0])
    s = _hover(u, 10.0, wind=wind)[-1]
    drag = 0.5 * p.air_density_kgm3 * p.drag_area_m2 * 8.0**2
    assert s.thrust_vector_n[0] == pytest.approx(-drag, rel=1e-3)
    assert s.thrust_vector_n[2] == pytest.approx(p.mass_kg * 9.81, rel=1e-3)
    assert s.pitch_rad == pytest.approx(-math.atan2(drag, p.mass_kg * 9.81), abs=1e-3)
    assert np.linalg.norm(s.position - HOME) < 0.01


def test_tilt_and_thrust_never_exceed_their_limits() -> None:
    p = UavParams()
    u = Uav(p, position=HOME)
    rng = np.random.default_rng(1)
    max_tilt = max_thrust = 0.0
    for k in range(3000):
        if k % 300 == 0:
            sp = HOME + rng.uniform(-60.0, 60.0, 3)
            wind = rng.uniform(-15.0, 15.0, 3) * [1.0, 1.0, 0.2]
            tether = rng.uniform(-60.0, 60.0, 3) - [0.0, 0.0, 40.0]
        s = u.step(0.01, sp, rng.uniform(-3.0, 3.0, 3), wind, tether)
        assert s.tilt_rad <= p.max_tilt_rad + 1e-9
        assert s.thrust_n <= p.max_thrust_n + 1e-9
        assert s.thrust_n >= p.min_thrust_n - 1e-9
        max_tilt, max_thrust = max(max_tilt, s.tilt_rad), max(max_thrust, s.thrust_n)
    # Not vacuous: the scenario drives both limits.
    assert max_tilt > p.max_tilt_rad - math.radians(0.5)
    assert max_thrust > 0.99 * p.max_thrust_n


def test_velocity_feed_forward_removes_tracking_lag() -> None:
    def track(ff: bool) -> float:
        u = Uav(position=HOME)
        dt, v = 0.02, np.array([2.0, 1.0, 0.0])
        err = 0.0
        for k in range(1000):
            sp = HOME + v * (k + 1) * dt
            s = u.step(dt, sp, v if ff else ZERO, ZERO, ZERO)
            if k > 500:
                err = max(err, float(np.linalg.norm(s.position - sp)))
        return err

    with_ff, without = track(True), track(False)
    # With it only a zero-order-hold artefact is left: the setpoint jumps once per step.
    assert with_ff < 0.05
    # Without feed-forward a P-P cascade lags by |v| / pos_gain = 2.24 m.
    assert without == pytest.approx(math.hypot(2.0, 1.0) / UavParams().pos_gain_per_s, rel=0.05)


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0, math.pi])
def test_euler_angles_rebuild_the_thrust_axis(yaw: float) -> None:
    u = Uav(position=HOME, yaw_rad=yaw)
    s = u.step(0.3, HOME + np.array([3.0, -4.0, 1.0]), ZERO, [2.0, 5.0, 0.0], [1.0, -2.0, -10.0])
    cr, sr = math.cos(s.roll_rad), math.sin(s.roll_rad)
    cp, sp = math.cos(s.pitch_rad), math.sin(s.pitch_rad)
    cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    b3 = rz @ ry @ rx @ [0.0, 0.0, 1.0]
    np.testing.assert_allclose(b3, s.thrust_vector_n / s.thrust_n, atol=1e-12)
    assert s.yaw_rad == pytest.approx(math.remainder(yaw, 2 * math.pi))


def test_yaw_follows_its_setpoint_the_short_way() -> None:
    u = Uav(position=HOME, yaw_rad=math.radians(170.0))
    out = [
        u.step(0.05, HOME, ZERO, ZERO, ZERO, yaw_sp_rad=math.radians(-170.0)) for _ in range(100)
    ]
    yaws = np.degrees([s.yaw_rad for s in out])
    assert np.all(np.abs(yaws) >= 169.999)  # never swung through 0
    assert yaws[-1] == pytest.approx(-170.0, abs=0.1)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"mass_kg": 0.0}, "mass_kg"),
        ({"max_thrust_n": 50.0}, "max_thrust_n"),  # below the 73.6 N weight
        ({"max_tilt_rad": 2.0}, "max_tilt_rad"),
        ({"figure_of_merit": 1.2}, "figure_of_merit"),
        ({"n_rotors": 0}, "n_rotors"),
        ({"n_rotors": 4.0}, "n_rotors"),
        ({"rotor_disk_area_m2": -0.1}, "rotor_disk_area_m2"),
        ({"drag_area_m2": float("nan")}, "drag_area_m2"),
        ({"thrust_time_constant_s": -0.1}, "thrust_time_constant_s"),
        ({"observer_time_constant_s": 0.0}, "observer_time_constant_s"),
    ],
)
def test_bad_parameters_name_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=rf"UavParams\.{field}="):
        UavParams(**kwargs).validate()
    with pytest.raises(ValueError, match=field):
        Uav(UavParams(**kwargs))


def test_bad_step_inputs_are_rejected() -> None:
    u = Uav()
    with pytest.raises(ValueError, match="tether_force"):
        u.step(0.01, HOME, ZERO, ZERO, [0.0, 1.0])
    with pytest.raises(ValueError, match="wind_velocity"):
        u.step(0.01, HOME, ZERO, [np.nan, 0.0, 0.0], ZERO)
    with pytest.raises(ValueError, match="dt"):
        u.step(-0.01, HOME, ZERO, ZERO, ZERO)


def test_trim_starts_in_equilibrium_under_a_steady_load() -> None:
    from twin.physics.airframe import Uav

    force = np.array([-3.8, 0.0, -24.1])  # the tether's pull at the nominal station
    uav = Uav(position=(23.0, 0.0, 50.8))
    uav.trim(force)
    for _ in range(100):
        state = uav.step(0.02, (23.0, 0.0, 50.8), (0, 0, 0), (0, 0, 0), force)
    assert np.allclose(state.position, (23.0, 0.0, 50.8), atol=1e-6)
    assert state.thrust_n == pytest.approx(
        float(np.linalg.norm(7.5 * 9.81 * np.array([0, 0, 1]) - force))
    )
    untrimmed = Uav(position=(23.0, 0.0, 50.8))
    for _ in range(10):
        moved = untrimmed.step(0.02, (23.0, 0.0, 50.8), (0, 0, 0), (0, 0, 0), force)
    assert np.linalg.norm(moved.position - (23.0, 0.0, 50.8)) > 1e-3


def _drag_n(p: UavParams, v_rel: np.ndarray) -> np.ndarray:
    return 0.5 * p.air_density_kgm3 * p.drag_area_m2 * float(np.linalg.norm(v_rel)) * v_rel


def test_trim_in_a_steady_wind_balances_its_drag_too() -> None:
    """Trimmed for the pull alone, a UAV in Beaufort 5 is pushed off station by the drag
    (as the twin's UAV sagged 0.45 m in its first seconds); trimmed for both, it stays."""
    from twin.physics.airframe import Uav

    force, wind, home = np.array([-3.8, 0.0, -38.0]), np.array([11.4, -0.8, 0.0]), (23, 0, 50.8)
    p = UavParams()
    trimmed, pull_only = Uav(position=home), Uav(position=home)
    trimmed.trim(force, wind)
    pull_only.trim(force)
    for _ in range(100):
        state = trimmed.step(0.02, home, (0, 0, 0), wind, force)
        pushed = pull_only.step(0.02, home, (0, 0, 0), wind, force)
    assert np.allclose(state.position, home, atol=1e-6)
    expected = np.linalg.norm(7.5 * 9.81 * np.array([0, 0, 1]) - force - _drag_n(p, wind))
    assert state.thrust_n == pytest.approx(float(expected))
    assert np.linalg.norm(pushed.position - home) > 1e-2


def test_the_controller_keeps_its_limits_and_comes_to_rest_in_force_balance() -> None:
    """Against truths the controller does not compute: thrust stays in the set the limits
    allow (a convex set, so the thrust lag cannot leave it), the integral stays capped, and
    held on a station in steady wind and tether pull the UAV comes to rest there with
    thrust = m g e_z - drag - tether force (Newton at rest)."""
    p = UavParams(pos_integral_gain_per_s3=0.5, max_integral_accel_mps2=2.0)
    rng = np.random.default_rng(7)
    model = Uav(p, position=HOME)
    max_tilt = max_thrust = max_integral = 0.0
    for k in range(600):
        if k % 60 == 0:
            sp = HOME + rng.uniform(-30.0, 30.0, 3)
            wind = rng.uniform(-12.0, 12.0, 3) * [1.0, 1.0, 0.2]
            tether = rng.uniform(-40.0, 40.0, 3) - [0.0, 0.0, 30.0]
        s = model.step(0.02, sp, rng.uniform(-2.0, 2.0, 3), wind, tether)
        assert s.tilt_rad <= p.max_tilt_rad + 1e-12 and s.thrust_n <= p.max_thrust_n + 1e-9
        a_int = p.pos_integral_gain_per_s3 * float(np.linalg.norm(model._integral_ms))
        assert a_int <= p.max_integral_accel_mps2 + 1e-12
        max_tilt, max_thrust = max(max_tilt, s.tilt_rad), max(max_thrust, s.thrust_n)
        max_integral = max(max_integral, a_int)
    # Not vacuous: the tilt, thrust and integral limits were all reached.
    assert max_tilt > 0.99 * p.max_tilt_rad and max_thrust > 0.99 * p.max_thrust_n
    assert max_integral > 0.99 * p.max_integral_accel_mps2
    station = HOME + np.array([5.0, -3.0, 2.0])
    wind, tether = np.array([8.0, 3.0, 0.0]), np.array([-10.0, 2.0, -25.0])
    for _ in range(6000):  # 120 s
        s = model.step(0.02, station, (0, 0, 0), wind, tether)
    np.testing.assert_allclose(s.position, station, atol=1e-6)
    np.testing.assert_allclose(s.velocity, 0.0, atol=1e-6)
    balance = p.mass_kg * 9.81 * np.array([0.0, 0.0, 1.0]) - _drag_n(p, wind) - tether
    np.testing.assert_allclose(s.thrust_vector_n, balance, atol=1e-5)


def test_one_step_is_its_substeps_taken_one_at_a_time() -> None:
    p = UavParams(pos_integral_gain_per_s3=0.5)
    one, many = Uav(p, position=HOME, yaw_rad=0.3), Uav(p, position=HOME, yaw_rad=0.3)
    args = (
        HOME + np.array([4.0, -3.0, 2.0]),
        [0.5, 0.0, 0.1],
        [7.0, 2.0, 0.0],
        [-3.0, 0.0, -20.0],
        -1.0,
    )
    for _ in range(50):
        a = one.step(0.02, *args)
        for _ in range(4):
            b = many.step(0.005, *args)
    # Bit for bit: the state goes back to the attributes exactly after every step.
    for field in ("position", "velocity", "thrust_vector_n"):
        assert np.array_equal(getattr(a, field), getattr(b, field))
    assert (a.yaw_rad, a.energy_j, a.time_s) == (b.yaw_rad, b.energy_j, b.time_s)
    assert np.array_equal(one._integral_ms, many._integral_ms)
    assert np.array_equal(one._dist_hat_mps2, many._dist_hat_mps2)


def test_state_vectors_are_arrays_the_model_reads_back() -> None:
    u = Uav(position=HOME)
    s = u.step(0.02, HOME, ZERO, ZERO, ZERO)
    s.position[0] = 1e6  # a copy: the model is not moved
    assert u.position[0] == pytest.approx(0.0, abs=1e-9)
    # Setting an attribute (as a checkpoint restore would) is what the next step starts from.
    u.position = [10.0, 0.0, 50.0]
    assert u.step(0.02, HOME, ZERO, ZERO, ZERO).position[0] == pytest.approx(10.0, abs=1e-3)
    assert isinstance(u.position, np.ndarray) and u.position.shape == (3,)


# The model's state after _compiled_run, as the Python model before it was compiled
# computed it (commit fb662ff), in float.hex: the compiled substeps give the same bits.
_BEFORE_COMPILED = (
    "0x1.961a70b91c2a1p+4",
    "-0x1.a70ab89483b7ap+4",
    "0x1.0b498ad228d0fp+5",
    "-0x1.511bbd7ebf447p+0",
    "-0x1.65e50ae0389d5p+1",
    "-0x1.1d0498f5c9bd1p+1",
    "-0x1.fcef3a921d644p+5",
    "0x1.f71f55d3cb43ap+3",
    "0x1.d60448d1b19dap+6",
    "-0x1.80178b83630d8p+1",
    "0x1.aa74e105fbb3ap+12",
    "0x1.70f6246e960fdp+10",
    "0x1.a0208a7ad6bcep-1",
    "-0x1.c8b6abcfb62f0p+3",
    "0x1.87bc7c4e5a467p+0",
    "0x1.79279b7cd92b7p-1",
    "0x1.fd0b3709b7c87p-2",
    "-0x1.85fe354ef3362p+2",
)


def _compiled_run() -> list[float]:
    """300 steps through the speed and tilt limits, a wrapping yaw and a growing pull."""
    u = Uav(UavParams(pos_integral_gain_per_s3=0.5), position=(0.0, 0.0, 30.0), yaw_rad=0.3)
    u.trim((-5.0, 1.0, -20.0), (6.0, 0.0, 0.0))
    for k in range(300):
        sp = (40.0 * math.sin(0.01 * k), -25.0, 30.0 + 10.0 * math.cos(0.03 * k))
        wind = (7.0, 2.0 * math.sin(0.1 * k), 0.3)
        yaw = 3.0 if k < 150 else -3.0
        s = u.step(0.02, sp, (0.5, 0.0, 0.1), wind, (-3.0, 0.0, -20.0 - k / 10), yaw)
    vectors = (s.position, s.velocity, s.thrust_vector_n)
    tail = (s.yaw_rad, s.energy_j, s.electrical_power_w, *u._integral_ms, *u._dist_hat_mps2)
    return [*np.concatenate(vectors).tolist(), *tail]


def test_compiled_step_gives_the_python_models_bits() -> None:
    assert [v.hex() for v in _compiled_run()] == list(_BEFORE_COMPILED)
