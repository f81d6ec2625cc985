from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class ClockMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    CLOCK_MODE_UNSPECIFIED: _ClassVar[ClockMode]
    CLOCK_MODE_LOCKSTEP: _ClassVar[ClockMode]
    CLOCK_MODE_REALTIME: _ClassVar[ClockMode]

class WinchMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    WINCH_MODE_UNSPECIFIED: _ClassVar[WinchMode]
    WINCH_MODE_TRACK: _ClassVar[WinchMode]
    WINCH_MODE_HOLD: _ClassVar[WinchMode]
    WINCH_MODE_REEL_IN: _ClassVar[WinchMode]

class TetherRegime(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TETHER_REGIME_UNSPECIFIED: _ClassVar[TetherRegime]
    TETHER_REGIME_SLACK: _ClassVar[TetherRegime]
    TETHER_REGIME_SEMI_SLACK: _ClassVar[TetherRegime]
    TETHER_REGIME_TAUT: _ClassVar[TetherRegime]
    TETHER_REGIME_FOULED: _ClassVar[TetherRegime]

class LengthMethod(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    LENGTH_METHOD_UNSPECIFIED: _ClassVar[LengthMethod]
    LENGTH_METHOD_ROBUST: _ClassVar[LengthMethod]
    LENGTH_METHOD_SLACK: _ClassVar[LengthMethod]
    LENGTH_METHOD_MIN_TENSION: _ClassVar[LengthMethod]
    LENGTH_METHOD_FIXED: _ClassVar[LengthMethod]

class Severity(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    SEVERITY_UNSPECIFIED: _ClassVar[Severity]
    SEVERITY_INFO: _ClassVar[Severity]
    SEVERITY_WARNING: _ClassVar[Severity]
    SEVERITY_ERROR: _ClassVar[Severity]
CLOCK_MODE_UNSPECIFIED: ClockMode
CLOCK_MODE_LOCKSTEP: ClockMode
CLOCK_MODE_REALTIME: ClockMode
WINCH_MODE_UNSPECIFIED: WinchMode
WINCH_MODE_TRACK: WinchMode
WINCH_MODE_HOLD: WinchMode
WINCH_MODE_REEL_IN: WinchMode
TETHER_REGIME_UNSPECIFIED: TetherRegime
TETHER_REGIME_SLACK: TetherRegime
TETHER_REGIME_SEMI_SLACK: TetherRegime
TETHER_REGIME_TAUT: TetherRegime
TETHER_REGIME_FOULED: TetherRegime
LENGTH_METHOD_UNSPECIFIED: LengthMethod
LENGTH_METHOD_ROBUST: LengthMethod
LENGTH_METHOD_SLACK: LengthMethod
LENGTH_METHOD_MIN_TENSION: LengthMethod
LENGTH_METHOD_FIXED: LengthMethod
SEVERITY_UNSPECIFIED: Severity
SEVERITY_INFO: Severity
SEVERITY_WARNING: Severity
SEVERITY_ERROR: Severity

class Header(_message.Message):
    __slots__ = ("seq", "tick", "sim_time_s", "source")
    SEQ_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    SOURCE_FIELD_NUMBER: _ClassVar[int]
    seq: int
    tick: int
    sim_time_s: float
    source: str
    def __init__(self, seq: _Optional[int] = ..., tick: _Optional[int] = ..., sim_time_s: _Optional[float] = ..., source: _Optional[str] = ...) -> None: ...

class Vector3(_message.Message):
    __slots__ = ("x", "y", "z")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    Z_FIELD_NUMBER: _ClassVar[int]
    x: float
    y: float
    z: float
    def __init__(self, x: _Optional[float] = ..., y: _Optional[float] = ..., z: _Optional[float] = ...) -> None: ...

class Clock(_message.Message):
    __slots__ = ("header", "tick", "sim_time_s", "dt_s", "mode", "stop")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    SIM_TIME_S_FIELD_NUMBER: _ClassVar[int]
    DT_S_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    STOP_FIELD_NUMBER: _ClassVar[int]
    header: Header
    tick: int
    sim_time_s: float
    dt_s: float
    mode: ClockMode
    stop: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., tick: _Optional[int] = ..., sim_time_s: _Optional[float] = ..., dt_s: _Optional[float] = ..., mode: _Optional[_Union[ClockMode, str]] = ..., stop: _Optional[bool] = ...) -> None: ...

class Ack(_message.Message):
    __slots__ = ("header", "tick", "service")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    header: Header
    tick: int
    service: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., tick: _Optional[int] = ..., service: _Optional[str] = ...) -> None: ...

class UsvState(_message.Message):
    __slots__ = ("header", "winch_point", "winch_velocity", "heave_m", "sea_surface_z_m", "hs_m", "tp_s")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    WINCH_POINT_FIELD_NUMBER: _ClassVar[int]
    WINCH_VELOCITY_FIELD_NUMBER: _ClassVar[int]
    HEAVE_M_FIELD_NUMBER: _ClassVar[int]
    SEA_SURFACE_Z_M_FIELD_NUMBER: _ClassVar[int]
    HS_M_FIELD_NUMBER: _ClassVar[int]
    TP_S_FIELD_NUMBER: _ClassVar[int]
    header: Header
    winch_point: Vector3
    winch_velocity: Vector3
    heave_m: float
    sea_surface_z_m: float
    hs_m: float
    tp_s: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., winch_point: _Optional[_Union[Vector3, _Mapping]] = ..., winch_velocity: _Optional[_Union[Vector3, _Mapping]] = ..., heave_m: _Optional[float] = ..., sea_surface_z_m: _Optional[float] = ..., hs_m: _Optional[float] = ..., tp_s: _Optional[float] = ...) -> None: ...

class WindState(_message.Message):
    __slots__ = ("header", "velocity", "mean_speed", "height_m", "gust")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    MEAN_SPEED_FIELD_NUMBER: _ClassVar[int]
    HEIGHT_M_FIELD_NUMBER: _ClassVar[int]
    GUST_FIELD_NUMBER: _ClassVar[int]
    header: Header
    velocity: Vector3
    mean_speed: float
    height_m: float
    gust: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., velocity: _Optional[_Union[Vector3, _Mapping]] = ..., mean_speed: _Optional[float] = ..., height_m: _Optional[float] = ..., gust: _Optional[bool] = ...) -> None: ...

class WinchCommand(_message.Message):
    __slots__ = ("header", "mode", "length_ref_m", "rate_ff_mps")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    LENGTH_REF_M_FIELD_NUMBER: _ClassVar[int]
    RATE_FF_MPS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    mode: WinchMode
    length_ref_m: float
    rate_ff_mps: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., mode: _Optional[_Union[WinchMode, str]] = ..., length_ref_m: _Optional[float] = ..., rate_ff_mps: _Optional[float] = ...) -> None: ...

class WinchState(_message.Message):
    __slots__ = ("header", "length_m", "rate_mps", "accel_mps2", "motor_torque_nm", "motor_power_w", "tension_n", "length_ref_m", "mode", "saturated")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    LENGTH_M_FIELD_NUMBER: _ClassVar[int]
    RATE_MPS_FIELD_NUMBER: _ClassVar[int]
    ACCEL_MPS2_FIELD_NUMBER: _ClassVar[int]
    MOTOR_TORQUE_NM_FIELD_NUMBER: _ClassVar[int]
    MOTOR_POWER_W_FIELD_NUMBER: _ClassVar[int]
    TENSION_N_FIELD_NUMBER: _ClassVar[int]
    LENGTH_REF_M_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    SATURATED_FIELD_NUMBER: _ClassVar[int]
    header: Header
    length_m: float
    rate_mps: float
    accel_mps2: float
    motor_torque_nm: float
    motor_power_w: float
    tension_n: float
    length_ref_m: float
    mode: WinchMode
    saturated: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., length_m: _Optional[float] = ..., rate_mps: _Optional[float] = ..., accel_mps2: _Optional[float] = ..., motor_torque_nm: _Optional[float] = ..., motor_power_w: _Optional[float] = ..., tension_n: _Optional[float] = ..., length_ref_m: _Optional[float] = ..., mode: _Optional[_Union[WinchMode, str]] = ..., saturated: _Optional[bool] = ...) -> None: ...

class TetherState(_message.Message):
    __slots__ = ("header", "dx_m", "dy_m", "length_m", "a_m", "tension_a_n", "tension_b_n", "alpha_rad", "beta_rad", "clearance_m", "regime", "force_on_uav", "shape", "lowest_point", "stretch_m", "min_segment_tension_n", "slack")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    DX_M_FIELD_NUMBER: _ClassVar[int]
    DY_M_FIELD_NUMBER: _ClassVar[int]
    LENGTH_M_FIELD_NUMBER: _ClassVar[int]
    A_M_FIELD_NUMBER: _ClassVar[int]
    TENSION_A_N_FIELD_NUMBER: _ClassVar[int]
    TENSION_B_N_FIELD_NUMBER: _ClassVar[int]
    ALPHA_RAD_FIELD_NUMBER: _ClassVar[int]
    BETA_RAD_FIELD_NUMBER: _ClassVar[int]
    CLEARANCE_M_FIELD_NUMBER: _ClassVar[int]
    REGIME_FIELD_NUMBER: _ClassVar[int]
    FORCE_ON_UAV_FIELD_NUMBER: _ClassVar[int]
    SHAPE_FIELD_NUMBER: _ClassVar[int]
    LOWEST_POINT_FIELD_NUMBER: _ClassVar[int]
    STRETCH_M_FIELD_NUMBER: _ClassVar[int]
    MIN_SEGMENT_TENSION_N_FIELD_NUMBER: _ClassVar[int]
    SLACK_FIELD_NUMBER: _ClassVar[int]
    header: Header
    dx_m: float
    dy_m: float
    length_m: float
    a_m: float
    tension_a_n: float
    tension_b_n: float
    alpha_rad: float
    beta_rad: float
    clearance_m: float
    regime: TetherRegime
    force_on_uav: Vector3
    shape: _containers.RepeatedCompositeFieldContainer[Vector3]
    lowest_point: Vector3
    stretch_m: float
    min_segment_tension_n: float
    slack: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., dx_m: _Optional[float] = ..., dy_m: _Optional[float] = ..., length_m: _Optional[float] = ..., a_m: _Optional[float] = ..., tension_a_n: _Optional[float] = ..., tension_b_n: _Optional[float] = ..., alpha_rad: _Optional[float] = ..., beta_rad: _Optional[float] = ..., clearance_m: _Optional[float] = ..., regime: _Optional[_Union[TetherRegime, str]] = ..., force_on_uav: _Optional[_Union[Vector3, _Mapping]] = ..., shape: _Optional[_Iterable[_Union[Vector3, _Mapping]]] = ..., lowest_point: _Optional[_Union[Vector3, _Mapping]] = ..., stretch_m: _Optional[float] = ..., min_segment_tension_n: _Optional[float] = ..., slack: _Optional[bool] = ...) -> None: ...

class UavState(_message.Message):
    __slots__ = ("header", "position", "velocity", "attitude_rpy", "thrust_n", "electrical_power_w", "energy_j", "landed")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FIELD_NUMBER: _ClassVar[int]
    ATTITUDE_RPY_FIELD_NUMBER: _ClassVar[int]
    THRUST_N_FIELD_NUMBER: _ClassVar[int]
    ELECTRICAL_POWER_W_FIELD_NUMBER: _ClassVar[int]
    ENERGY_J_FIELD_NUMBER: _ClassVar[int]
    LANDED_FIELD_NUMBER: _ClassVar[int]
    header: Header
    position: Vector3
    velocity: Vector3
    attitude_rpy: Vector3
    thrust_n: float
    electrical_power_w: float
    energy_j: float
    landed: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., position: _Optional[_Union[Vector3, _Mapping]] = ..., velocity: _Optional[_Union[Vector3, _Mapping]] = ..., attitude_rpy: _Optional[_Union[Vector3, _Mapping]] = ..., thrust_n: _Optional[float] = ..., electrical_power_w: _Optional[float] = ..., energy_j: _Optional[float] = ..., landed: _Optional[bool] = ...) -> None: ...

class PowerState(_message.Message):
    __slots__ = ("header", "demand_w", "wanted_w", "supply_v", "v_uav_v", "current_a", "p_supply_w", "p_input_w", "p_delivered_w", "line_loss_w", "fraction", "brownout", "energised_length_m", "loop_resistance_ohm", "conductor_temp_c", "over_temperature", "supply_energy_j", "uav_energy_j", "converter_loss_j", "line_loss_j")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    DEMAND_W_FIELD_NUMBER: _ClassVar[int]
    WANTED_W_FIELD_NUMBER: _ClassVar[int]
    SUPPLY_V_FIELD_NUMBER: _ClassVar[int]
    V_UAV_V_FIELD_NUMBER: _ClassVar[int]
    CURRENT_A_FIELD_NUMBER: _ClassVar[int]
    P_SUPPLY_W_FIELD_NUMBER: _ClassVar[int]
    P_INPUT_W_FIELD_NUMBER: _ClassVar[int]
    P_DELIVERED_W_FIELD_NUMBER: _ClassVar[int]
    LINE_LOSS_W_FIELD_NUMBER: _ClassVar[int]
    FRACTION_FIELD_NUMBER: _ClassVar[int]
    BROWNOUT_FIELD_NUMBER: _ClassVar[int]
    ENERGISED_LENGTH_M_FIELD_NUMBER: _ClassVar[int]
    LOOP_RESISTANCE_OHM_FIELD_NUMBER: _ClassVar[int]
    CONDUCTOR_TEMP_C_FIELD_NUMBER: _ClassVar[int]
    OVER_TEMPERATURE_FIELD_NUMBER: _ClassVar[int]
    SUPPLY_ENERGY_J_FIELD_NUMBER: _ClassVar[int]
    UAV_ENERGY_J_FIELD_NUMBER: _ClassVar[int]
    CONVERTER_LOSS_J_FIELD_NUMBER: _ClassVar[int]
    LINE_LOSS_J_FIELD_NUMBER: _ClassVar[int]
    header: Header
    demand_w: float
    wanted_w: float
    supply_v: float
    v_uav_v: float
    current_a: float
    p_supply_w: float
    p_input_w: float
    p_delivered_w: float
    line_loss_w: float
    fraction: float
    brownout: bool
    energised_length_m: float
    loop_resistance_ohm: float
    conductor_temp_c: float
    over_temperature: bool
    supply_energy_j: float
    uav_energy_j: float
    converter_loss_j: float
    line_loss_j: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., demand_w: _Optional[float] = ..., wanted_w: _Optional[float] = ..., supply_v: _Optional[float] = ..., v_uav_v: _Optional[float] = ..., current_a: _Optional[float] = ..., p_supply_w: _Optional[float] = ..., p_input_w: _Optional[float] = ..., p_delivered_w: _Optional[float] = ..., line_loss_w: _Optional[float] = ..., fraction: _Optional[float] = ..., brownout: _Optional[bool] = ..., energised_length_m: _Optional[float] = ..., loop_resistance_ohm: _Optional[float] = ..., conductor_temp_c: _Optional[float] = ..., over_temperature: _Optional[bool] = ..., supply_energy_j: _Optional[float] = ..., uav_energy_j: _Optional[float] = ..., converter_loss_j: _Optional[float] = ..., line_loss_j: _Optional[float] = ...) -> None: ...

class UavSetpoint(_message.Message):
    __slots__ = ("header", "position", "velocity_ff", "yaw_rad")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    POSITION_FIELD_NUMBER: _ClassVar[int]
    VELOCITY_FF_FIELD_NUMBER: _ClassVar[int]
    YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    header: Header
    position: Vector3
    velocity_ff: Vector3
    yaw_rad: float
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., position: _Optional[_Union[Vector3, _Mapping]] = ..., velocity_ff: _Optional[_Union[Vector3, _Mapping]] = ..., yaw_rad: _Optional[float] = ...) -> None: ...

class PlannerReference(_message.Message):
    __slots__ = ("header", "dx_m", "dy_m", "r", "length_ref_m", "length_slack_m", "length_min_m", "length_taut_m", "tension_a_pred_n", "tension_b_pred_n", "alpha_pred_rad", "beta_pred_rad", "heave_tol_up_m", "heave_tol_down_m", "method", "tension_limit", "from_polynomial")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    DX_M_FIELD_NUMBER: _ClassVar[int]
    DY_M_FIELD_NUMBER: _ClassVar[int]
    R_FIELD_NUMBER: _ClassVar[int]
    LENGTH_REF_M_FIELD_NUMBER: _ClassVar[int]
    LENGTH_SLACK_M_FIELD_NUMBER: _ClassVar[int]
    LENGTH_MIN_M_FIELD_NUMBER: _ClassVar[int]
    LENGTH_TAUT_M_FIELD_NUMBER: _ClassVar[int]
    TENSION_A_PRED_N_FIELD_NUMBER: _ClassVar[int]
    TENSION_B_PRED_N_FIELD_NUMBER: _ClassVar[int]
    ALPHA_PRED_RAD_FIELD_NUMBER: _ClassVar[int]
    BETA_PRED_RAD_FIELD_NUMBER: _ClassVar[int]
    HEAVE_TOL_UP_M_FIELD_NUMBER: _ClassVar[int]
    HEAVE_TOL_DOWN_M_FIELD_NUMBER: _ClassVar[int]
    METHOD_FIELD_NUMBER: _ClassVar[int]
    TENSION_LIMIT_FIELD_NUMBER: _ClassVar[int]
    FROM_POLYNOMIAL_FIELD_NUMBER: _ClassVar[int]
    header: Header
    dx_m: float
    dy_m: float
    r: float
    length_ref_m: float
    length_slack_m: float
    length_min_m: float
    length_taut_m: float
    tension_a_pred_n: float
    tension_b_pred_n: float
    alpha_pred_rad: float
    beta_pred_rad: float
    heave_tol_up_m: float
    heave_tol_down_m: float
    method: LengthMethod
    tension_limit: float
    from_polynomial: bool
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., dx_m: _Optional[float] = ..., dy_m: _Optional[float] = ..., r: _Optional[float] = ..., length_ref_m: _Optional[float] = ..., length_slack_m: _Optional[float] = ..., length_min_m: _Optional[float] = ..., length_taut_m: _Optional[float] = ..., tension_a_pred_n: _Optional[float] = ..., tension_b_pred_n: _Optional[float] = ..., alpha_pred_rad: _Optional[float] = ..., beta_pred_rad: _Optional[float] = ..., heave_tol_up_m: _Optional[float] = ..., heave_tol_down_m: _Optional[float] = ..., method: _Optional[_Union[LengthMethod, str]] = ..., tension_limit: _Optional[float] = ..., from_polynomial: _Optional[bool] = ...) -> None: ...

class Health(_message.Message):
    __slots__ = ("header", "service", "received", "dropped", "rejected", "stale", "published", "loop_time_mean_ms", "loop_time_max_ms", "last_error", "cpu_time_s", "stats")
    class StatsEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    RECEIVED_FIELD_NUMBER: _ClassVar[int]
    DROPPED_FIELD_NUMBER: _ClassVar[int]
    REJECTED_FIELD_NUMBER: _ClassVar[int]
    STALE_FIELD_NUMBER: _ClassVar[int]
    PUBLISHED_FIELD_NUMBER: _ClassVar[int]
    LOOP_TIME_MEAN_MS_FIELD_NUMBER: _ClassVar[int]
    LOOP_TIME_MAX_MS_FIELD_NUMBER: _ClassVar[int]
    LAST_ERROR_FIELD_NUMBER: _ClassVar[int]
    CPU_TIME_S_FIELD_NUMBER: _ClassVar[int]
    STATS_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    received: int
    dropped: int
    rejected: int
    stale: int
    published: int
    loop_time_mean_ms: float
    loop_time_max_ms: float
    last_error: str
    cpu_time_s: float
    stats: _containers.ScalarMap[str, float]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., received: _Optional[int] = ..., dropped: _Optional[int] = ..., rejected: _Optional[int] = ..., stale: _Optional[int] = ..., published: _Optional[int] = ..., loop_time_mean_ms: _Optional[float] = ..., loop_time_max_ms: _Optional[float] = ..., last_error: _Optional[str] = ..., cpu_time_s: _Optional[float] = ..., stats: _Optional[_Mapping[str, float]] = ...) -> None: ...

class Checkpoint(_message.Message):
    __slots__ = ("header", "service", "values")
    class ValuesEntry(_message.Message):
        __slots__ = ("key", "value")
        KEY_FIELD_NUMBER: _ClassVar[int]
        VALUE_FIELD_NUMBER: _ClassVar[int]
        key: str
        value: float
        def __init__(self, key: _Optional[str] = ..., value: _Optional[float] = ...) -> None: ...
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    VALUES_FIELD_NUMBER: _ClassVar[int]
    header: Header
    service: str
    values: _containers.ScalarMap[str, float]
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., service: _Optional[str] = ..., values: _Optional[_Mapping[str, float]] = ...) -> None: ...

class Event(_message.Message):
    __slots__ = ("header", "severity", "kind", "service", "text")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    SEVERITY_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    SERVICE_FIELD_NUMBER: _ClassVar[int]
    TEXT_FIELD_NUMBER: _ClassVar[int]
    header: Header
    severity: Severity
    kind: str
    service: str
    text: str
    def __init__(self, header: _Optional[_Union[Header, _Mapping]] = ..., severity: _Optional[_Union[Severity, str]] = ..., kind: _Optional[str] = ..., service: _Optional[str] = ..., text: _Optional[str] = ...) -> None: ...
