"""The servo models keyrobot knows: one :class:`ServoModel` record each (adding a model = one entry).

Facts from the ROBOTIS e-manual control-table pages (X-series layout for the X and MX(2.0)
models, the XL-320's own layout). Units: ``scale`` turns one raw step into the SI unit named.
"""

from __future__ import annotations

import math

from keyrobot.dynamixel.control_table import RPM, Area, Register, ServoModel, reg
from keyrobot.errors import InputError

POSITION_RAD = 2.0 * math.pi / 4096  # rad per tick (X-series)
VELOCITY_X = 0.229 * RPM  # rad/s per unit
ACCELERATION_X = 214.577 * 2.0 * math.pi / 3600.0  # rad/s^2 per unit (214.577 rev/min^2)
X_BAUDS = {0: 9600, 1: 57600, 2: 115200, 3: 1_000_000, 4: 2_000_000, 5: 3_000_000, 6: 4_000_000, 7: 4_500_000}
X_HW_ERRORS = {0: "input voltage", 2: "overheating", 3: "motor encoder", 4: "electrical shock", 5: "overload"}
MODES_FULL = {
    0: "current",
    1: "velocity",
    3: "position",
    4: "extended position",
    5: "current-based position",
    16: "PWM",
}
MODES_NO_CURRENT = {1: "velocity", 3: "position", 4: "extended position", 16: "PWM"}


def _x_registers(
    *,
    velocity_limit: int,
    velocity_high: int = 1023,
    current_limit: int | None,
    current_unit: float = 0.00269,
    voltage_limits: tuple[int, int, int, int] = (160, 95, 95, 160),  # max default, min default, low, high
    temperature_limit: int = 80,
) -> tuple[Register, ...]:
    """The X-series control table (Protocol 2.0), parameterised by what differs between models.

    Models without current sensing (``current_limit=None``) have Present Load (0.1 %) at 126 and no
    Current Limit / Goal Current registers.
    """
    vmax, vmin, vlow, vhigh = voltage_limits
    e: Area = "EEPROM"
    r: Area = "RAM"
    regs = [
        reg("model_number", 0, 2, "R", e),
        reg("model_information", 2, 4, "R", e),
        reg("firmware_version", 6, 1, "R", e),
        reg("id", 7, 1, "RW", e, 1, 0, 252),
        reg("baud_rate", 8, 1, "RW", e, 1, 0, 7),
        reg("return_delay_time", 9, 1, "RW", e, 250, 0, 254, "s", 2e-6),
        reg("drive_mode", 10, 1, "RW", e, 0, 0, 13),
        reg("operating_mode", 11, 1, "RW", e, 3, 0, 16),
        reg("secondary_id", 12, 1, "RW", e, 255, 0, 255),
        reg("protocol_type", 13, 1, "RW", e, 2, 1, 2),
        reg("homing_offset", 20, 4, "RW", e, 0, -1044479, 1044479, "rad", POSITION_RAD, "signed"),
        reg("moving_threshold", 24, 4, "RW", e, 10, 0, 1023, "rad/s", VELOCITY_X),
        reg("temperature_limit", 31, 1, "RW", e, temperature_limit, 0, 100, "degC"),
        reg("max_voltage_limit", 32, 2, "RW", e, vmax, vlow, vhigh, "V", 0.1),
        reg("min_voltage_limit", 34, 2, "RW", e, vmin, vlow, vhigh, "V", 0.1),
        reg("pwm_limit", 36, 2, "RW", e, 885, 0, 885, "1", 1 / 885),
    ]
    if current_limit is not None:
        regs.append(reg("current_limit", 38, 2, "RW", e, current_limit, 0, current_limit, "A", current_unit))
    regs += [
        reg("acceleration_limit", 40, 4, "RW", e, 32767, 0, 32767, "rad/s^2", ACCELERATION_X),
        reg("velocity_limit", 44, 4, "RW", e, velocity_limit, 0, velocity_high, "rad/s", VELOCITY_X),
        reg("max_position_limit", 48, 4, "RW", e, 4095, 0, 4095, "tick"),
        reg("min_position_limit", 52, 4, "RW", e, 0, 0, 4095, "tick"),
        reg("shutdown", 63, 1, "RW", e, 52, 0, 255),
        reg("torque_enable", 64, 1, "RW", r, 0, 0, 1),
        reg("led", 65, 1, "RW", r, 0, 0, 1),
        reg("status_return_level", 68, 1, "RW", r, 2, 0, 2),
        reg("registered_instruction", 69, 1, "R", r),
        reg("hardware_error_status", 70, 1, "R", r),
        reg("velocity_i_gain", 76, 2, "RW", r, 1920, 0, 16383),
        reg("velocity_p_gain", 78, 2, "RW", r, 100, 0, 16383),
        reg("position_d_gain", 80, 2, "RW", r, 0, 0, 16383),
        reg("position_i_gain", 82, 2, "RW", r, 0, 0, 16383),
        reg("position_p_gain", 84, 2, "RW", r, 800, 0, 16383),
        reg("feedforward_2nd_gain", 88, 2, "RW", r, 0, 0, 16383),
        reg("feedforward_1st_gain", 90, 2, "RW", r, 0, 0, 16383),
        reg("bus_watchdog", 98, 1, "RW", r, 0, -1, 127, "s", 0.02, "signed"),
        reg("goal_pwm", 100, 2, "RW", r, 0, -885, 885, "1", 1 / 885, "signed"),
    ]
    if current_limit is not None:
        regs.append(
            reg(
                "goal_current", 102, 2, "RW", r, 0, -current_limit, current_limit, "A", current_unit, "signed"
            )
        )
    regs += [
        reg(
            "goal_velocity", 104, 4, "RW", r, 0, -velocity_high, velocity_high, "rad/s", VELOCITY_X, "signed"
        ),
        reg("profile_acceleration", 108, 4, "RW", r, 0, 0, 32767, "rad/s^2", ACCELERATION_X),
        reg("profile_velocity", 112, 4, "RW", r, 0, 0, 32767, "rad/s", VELOCITY_X),
        reg("goal_position", 116, 4, "RW", r, 0, -1048575, 1048575, "tick", 1.0, "signed"),
        reg("realtime_tick", 120, 2, "R", r, 0, 0, 32767, "s", 0.001),
        reg("moving", 122, 1, "R", r),
        reg("moving_status", 123, 1, "R", r),
        reg("present_pwm", 124, 2, "R", r, 0, -885, 885, "1", 1 / 885, "signed"),
    ]
    if current_limit is not None:
        regs.append(reg("present_current", 126, 2, "R", r, 0, -32768, 32767, "A", current_unit, "signed"))
    else:
        regs.append(reg("present_load", 126, 2, "R", r, 0, -1000, 1000, "1", 0.001, "signed"))
    regs += [
        reg("present_velocity", 128, 4, "R", r, 0, -(2**31), 2**31 - 1, "rad/s", VELOCITY_X, "signed"),
        reg("present_position", 132, 4, "R", r, 0, -(2**31), 2**31 - 1, "tick", 1.0, "signed"),
        reg("velocity_trajectory", 136, 4, "R", r, 0, -(2**31), 2**31 - 1, "rad/s", VELOCITY_X, "signed"),
        reg("position_trajectory", 140, 4, "R", r, 0, -(2**31), 2**31 - 1, "tick", 1.0, "signed"),
        reg("present_input_voltage", 144, 2, "R", r, 0, 0, 65535, "V", 0.1),
        reg("present_temperature", 146, 1, "R", r, 0, 0, 255, "degC"),
    ]
    return tuple(regs)


def _x_model(
    name: str,
    number: int,
    *,
    no_load_rpm: float,
    fast_fw: int | None = 45,
    modes: dict[int, str] = MODES_FULL,
    bauds: dict[int, int] = X_BAUDS,
    nominal_voltage: float = 12.0,
    stall: tuple[float, float] = (0.0, 0.0),
    **table: object,
) -> ServoModel:
    return ServoModel(
        name=name,
        model_number=number,
        registers=_x_registers(**table),  # type: ignore[arg-type]
        operating_modes=dict(modes),
        baud_rates=dict(bauds),
        fast_read_firmware=fast_fw,
        no_load_speed=no_load_rpm * RPM,
        nominal_voltage=nominal_voltage,
        hardware_error_bits=dict(X_HW_ERRORS),
        stall_torque=stall[0],
        stall_current=stall[1],
    )


def _xl320() -> ServoModel:
    e: Area = "EEPROM"
    r: Area = "RAM"
    span = math.radians(300.0)
    vel = 0.111 * RPM
    regs = (
        reg("model_number", 0, 2, "R", e),
        reg("firmware_version", 2, 1, "R", e),
        reg("id", 3, 1, "RW", e, 1, 0, 252),
        reg("baud_rate", 4, 1, "RW", e, 3, 0, 3),
        reg("return_delay_time", 5, 1, "RW", e, 250, 0, 254, "s", 2e-6),
        # e-manual names: CW / CCW Angle Limit
        reg("min_position_limit", 6, 2, "RW", e, 0, 0, 1023, "tick"),
        reg("max_position_limit", 8, 2, "RW", e, 1023, 0, 1023, "tick"),
        reg("control_mode", 11, 1, "RW", e, 2, 1, 2),
        reg("temperature_limit", 12, 1, "RW", e, 65, 0, 150, "degC"),
        reg("min_voltage_limit", 13, 1, "RW", e, 60, 50, 250, "V", 0.1),
        reg("max_voltage_limit", 14, 1, "RW", e, 90, 50, 250, "V", 0.1),
        reg("max_torque", 15, 2, "RW", e, 1023, 0, 1023, "1", 1 / 1023),
        reg("status_return_level", 17, 1, "RW", e, 2, 0, 2),
        reg("shutdown", 18, 1, "RW", e, 3, 0, 7),
        reg("torque_enable", 24, 1, "RW", r, 0, 0, 1),
        reg("led", 25, 1, "RW", r, 0, 0, 7),
        reg("d_gain", 27, 1, "RW", r, 0, 0, 254),
        reg("i_gain", 28, 1, "RW", r, 0, 0, 254),
        reg("p_gain", 29, 1, "RW", r, 32, 0, 254),
        reg("goal_position", 30, 2, "RW", r, 0, 0, 1023, "tick"),
        reg("moving_speed", 32, 2, "RW", r, 0, 0, 2047, "rad/s", vel),
        reg("torque_limit", 35, 2, "RW", r, 1023, 0, 1023, "1", 1 / 1023),
        reg("present_position", 37, 2, "R", r, 0, 0, 1023, "tick"),
        reg("present_velocity", 39, 2, "R", r, 0, -1023, 1023, "rad/s", vel, "signmag10"),
        reg("present_load", 41, 2, "R", r, 0, -1023, 1023, "1", 0.001, "signmag10"),
        reg("present_input_voltage", 45, 1, "R", r, 0, 0, 255, "V", 0.1),
        reg("present_temperature", 46, 1, "R", r, 0, 0, 255, "degC"),
        reg("registered_instruction", 47, 1, "R", r),
        reg("moving", 49, 1, "R", r),
        reg("hardware_error_status", 50, 1, "R", r),
        reg("punch", 51, 2, "RW", r, 32, 0, 1023),
    )
    return ServoModel(
        name="XL-320",
        model_number=350,
        registers=regs,
        position_resolution=1024,
        position_span=span * 1024 / 1023,
        position_centre=512,
        operating_modes={1: "wheel", 2: "joint"},
        baud_rates={0: 9600, 1: 57600, 2: 115200, 3: 1_000_000},
        fast_read_firmware=None,
        default_firmware=39,
        no_load_speed=114 * RPM,
        nominal_voltage=7.4,
        hardware_error_bits={0: "overload", 1: "overheating", 2: "input voltage"},
        position_mode_register="control_mode",
        position_mode_value=2,
        overload_bit=0,
    )


MODELS: tuple[ServoModel, ...] = (
    # stall 4.1 N m at 2.3 A, 12 V (e-manual): torque constant 1.78 N m/A
    _x_model("XM430-W350", 1020, no_load_rpm=46, velocity_limit=200, current_limit=1193, stall=(4.1, 2.3)),
    _x_model("XM540-W270", 1120, no_load_rpm=30, velocity_limit=128, current_limit=2047),
    _x_model(
        "XL430-W250",
        1060,
        no_load_rpm=57,
        modes=MODES_NO_CURRENT,
        velocity_limit=265,
        current_limit=None,
        voltage_limits=(140, 60, 60, 140),
        temperature_limit=72,
        nominal_voltage=11.1,
    ),
    _x_model(
        "XC430-W150",
        1070,
        no_load_rpm=106,
        modes=MODES_NO_CURRENT,
        velocity_limit=460,
        current_limit=None,
        voltage_limits=(140, 60, 60, 140),
        temperature_limit=72,
    ),
    _x_model(
        "XL330-M288",
        1200,
        no_load_rpm=103,
        fast_fw=46,
        bauds={k: v for k, v in X_BAUDS.items() if k <= 6},
        velocity_limit=445,
        velocity_high=2047,
        current_limit=1750,
        current_unit=0.001,
        voltage_limits=(70, 35, 31, 70),
        temperature_limit=70,
        nominal_voltage=5.0,
    ),
    _x_model(
        "MX-28",
        30,
        no_load_rpm=55,
        fast_fw=None,
        modes=MODES_NO_CURRENT,
        velocity_limit=230,
        current_limit=None,
    ),
    _x_model(
        "MX-64",
        311,
        no_load_rpm=63,
        fast_fw=None,
        velocity_limit=285,
        current_limit=1941,
        current_unit=0.00336,
    ),
    _x_model(
        "MX-106",
        321,
        no_load_rpm=45,
        fast_fw=None,
        velocity_limit=210,
        current_limit=2047,
        current_unit=0.00336,
    ),
    _xl320(),
)

_ALIASES = {"MX-28(2.0)": "MX-28", "MX-64(2.0)": "MX-64", "MX-106(2.0)": "MX-106"}
_BY_NAME = {m.name.upper(): m for m in MODELS}
_BY_NUMBER = {m.model_number: m for m in MODELS}

#: The baud rates the SDK's PortHandler accepts that Dynamixel servos also use.
STANDARD_BAUDS: tuple[int, ...] = (9600, 57600, 115200, 1_000_000, 2_000_000, 3_000_000, 4_000_000)


def model_by_name(name: str) -> ServoModel:
    """The model called ``name`` (case-insensitive, "-R"/"-T" suffixes ignored); lists the known names."""
    key = name.strip().upper()
    key = _ALIASES.get(key, key)
    for suffix in ("-R", "-T"):
        if key.endswith(suffix) and key[: -len(suffix)] in _BY_NAME:
            key = key[: -len(suffix)]
    if key in _BY_NAME:
        return _BY_NAME[key]
    known = ", ".join(m.name for m in MODELS)
    raise InputError(f"unknown servo model '{name}'; known models: {known}")


def model_by_number(number: int) -> ServoModel | None:
    """The model whose Model Number register reads ``number`` (None when unknown)."""
    return _BY_NUMBER.get(number)
