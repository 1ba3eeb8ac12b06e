"""One emulated servo's firmware: its control table with access rules, protections and thermal model.

What moves behind it is its plant (:mod:`.plant`): the ideal servo by default, another one (the
MuJoCo twin) when the emulator is given one. Pure Python (no numpy) so the emulator process starts
fast. Times are seconds on the ``time.monotonic`` clock, positions are ticks, velocities ticks/s.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from keyrobot.dynamixel.control_table import Register, ServoModel
from keyrobot.dynamixel.emulator.plant import Drive, IdealServo, ServoPlant
from keyrobot.dynamixel.protocol import ALERT_BIT, ErrorNumber

AMBIENT_C = 25.0
GOAL_REGISTERS = ("goal_position", "goal_velocity", "goal_current", "goal_pwm", "moving_speed")
# the registers the physical model writes, in the order _publish computes them
PUBLISHED = ("present_position", "present_velocity", "present_current", "present_load", "position_trajectory",
             "present_input_voltage", "present_temperature", "moving", "realtime_tick")  # fmt: skip
_FORMATS = {1: "B", 2: "H", 4: "I"}


def _publish_runs(model: ServoModel) -> list[tuple[int, int, Any, tuple[tuple[int, int], ...]]]:
    """The model's published registers as runs of adjacent registers, one struct write per run:
    (start address, end address, pack_into, ((index in PUBLISHED, mask), ...))."""
    regs = sorted((r for r in model.registers if r.name in PUBLISHED), key=lambda r: r.address)
    runs: list[list[Register]] = []
    for r in regs:
        if runs and runs[-1][-1].address + runs[-1][-1].size == r.address:
            runs[-1].append(r)
        else:
            runs.append([r])
    return [
        (run[0].address, run[-1].address + run[-1].size,
         struct.Struct("<" + "".join(_FORMATS[r.size] for r in run)).pack_into,
         tuple((PUBLISHED.index(r.name), (1 << (8 * r.size)) - 1) for r in run))
        for run in runs
    ]  # fmt: skip


@dataclass
class PhysicsOptions:
    """Knobs of the thermal model and the protections (seconds, °C), and of the ideal plant.

    "Rated current" is the model's stall current (its maximum output), else its Current Limit.
    """

    overload_after_s: float = 1.0  # sustained load above 90 % of the rated current before the overload trip
    stall_heating_c_per_s: float = 2.0  # temperature rise per second at the rated current
    cooling_time_constant_s: float = 300.0
    free_current_fraction: float = 0.05  # ideal plant: of the current limit when moving freely


class EmulatedServo:
    """The register memory of one servo plus its motion, thermal and fault state."""

    def __init__(
        self, servo_id: int, model: ServoModel, *, baud_value: int | None = None, firmware: int | None = None,
        physics: PhysicsOptions | None = None, position: int | None = None, now: float = 0.0,
        plant: ServoPlant | None = None,
    ) -> None:  # fmt: skip
        self.model = model
        self.physics = physics or PhysicsOptions()
        self.size = max(r.address + r.size for r in model.registers)
        self._starts = {r.address: r for r in model.registers}
        self._whole = {(r.address, r.size): r for r in model.registers}  # writes of exactly one register
        self._regs = {r.name: r for r in model.registers}
        self.memory = bytearray(self.size)
        self.firmware = model.default_firmware if firmware is None else firmware
        self.sid = servo_id  # mirror of the ID register, kept in step by set()
        self.present = True  # False: removed from the bus, answers nothing
        self.stall_time = 0.0
        self.temperature = AMBIENT_C + 5.0
        start = float(model.position_centre if position is None else position)
        self.plant: ServoPlant = (
            plant if plant is not None else IdealServo(start, now, self.physics.free_current_fraction)
        )
        self.plant.advance(now, 0.0)
        self.registered: tuple[int, bytes] | None = None
        self.goal_record: list[tuple[float, int]] = []
        self.last_update = now
        self.last_instruction = now
        self.boot = now
        self._dirty = True
        self._unpublished = 0  # bit i: run i of the present registers is behind the physical state
        self._published = _publish_runs(model)
        self._all_runs = (1 << len(self._published)) - 1
        self._velocity_unit = model.register("present_velocity").scale * model.ticks_per_radian
        self._current_unit = model.register("present_current").scale if model.has("present_current") else 1.0
        self._voltage_raw = round(model.nominal_voltage / model.register("present_input_voltage").scale)
        self._factory_defaults()
        self.set("id", servo_id)
        if baud_value is not None:
            self.set("baud_rate", baud_value)
        self._reset_ram()
        self._publish(now)

    # -- the plant's state ----------------------------------------------------------------------
    @property
    def position(self) -> float:
        """Present position [ticks] (the plant's)."""
        return self.plant.position

    @position.setter
    def position(self, ticks: float) -> None:
        self.plant.place(ticks)

    @property
    def velocity(self) -> float:
        """Present velocity [ticks/s] (the plant's)."""
        return self.plant.velocity

    @velocity.setter
    def velocity(self, value: float) -> None:
        self.plant.velocity = value

    @property
    def current(self) -> float:
        """Motor current [A], signed in the servo's direction (the plant's)."""
        return self.plant.current

    @property
    def effort(self) -> float:
        """The load: motor current as a fraction of the rated current (stall current, else Current Limit)."""
        return abs(self.plant.current) / self._rated_current

    @effort.setter
    def effort(self, fraction: float) -> None:
        self.plant.current = fraction * self._rated_current

    @property
    def stalled(self) -> bool:
        """Fault injection: the output shaft is blocked."""
        return self.plant.stalled

    @stalled.setter
    def stalled(self, on: bool) -> None:
        self.plant.stalled = bool(on)

    # -- memory -------------------------------------------------------------------------------
    def get(self, name: str) -> int:
        """Decoded value of a register."""
        r = self._regs.get(name) or self.model.register(name)
        if self._unpublished:
            self._publish(self.last_update, r.address, r.size)
        return r.decode(self.memory[r.address : r.address + r.size])

    def set(self, name: str, value: int) -> None:
        """Store a register value with no access checks (the servo's own firmware writing)."""
        r = self._regs.get(name) or self.model.register(name)
        self.memory[r.address : r.address + r.size] = r.encode(int(value))
        self._dirty = True
        if name == "id":
            self.sid = int(value)

    def _factory_defaults(self, keep: tuple[str, ...] = ()) -> None:
        kept = {n: self.get(n) for n in keep}
        for r in self.model.registers:
            if r.area == "EEPROM":
                self.memory[r.address : r.address + r.size] = r.encode(r.default)
        self.set("model_number", self.model.model_number)
        self.set("firmware_version", self.firmware)
        for n, v in kept.items():
            self.set(n, v)

    def _reset_ram(self) -> None:
        for r in self.model.registers:
            if r.area == "RAM":
                self.memory[r.address : r.address + r.size] = r.encode(r.default)
        self.set("goal_position", round(self.position))
        self.registered = None

    @property
    def servo_id(self) -> int:
        """Current ID register value."""
        return self.sid

    @property
    def torque_on(self) -> bool:
        """Torque Enable is 1."""
        if self._dirty:
            self._refresh()
        return self._torque

    @property
    def hardware_error(self) -> int:
        """Hardware Error Status register."""
        if self._dirty:
            self._refresh()
        return self._hardware_error

    @property
    def status_level(self) -> int:
        """Status Return Level register: 0 answers pings only, 1 reads too, 2 every instruction."""
        if self._dirty:
            self._refresh()
        return self._status_level

    @property
    def baud_value(self) -> int:
        """Baud Rate register (the model's code for the rate it listens at)."""
        if self._dirty:
            self._refresh()
        return self._baud_value

    def status_error(self, number: int = 0) -> int:
        """The ERR byte of a status packet: error number plus the alert bit while a hardware error is latched."""
        return number | (ALERT_BIT if self.hardware_error else 0)

    # -- instructions -------------------------------------------------------------------------
    def read(self, address: int, length: int, now: float) -> tuple[int, bytes]:
        """Read ``length`` bytes from ``address``: (error number, data)."""
        self.update(now)
        if self._unpublished:
            self._publish(self.last_update, address, length)
        if length < 1 or address < 0 or address + length > self.size:
            return ErrorNumber.ACCESS, b""
        return 0, bytes(self.memory[address : address + length])

    def check_write(self, address: int, data: bytes) -> tuple[int, list[tuple[Register, int]]]:
        """Validate a write of ``data`` at ``address``: (error number, [(register, value)])."""
        if self._dirty:
            self._refresh()
        end = address + len(data)
        if not data or address < 0 or end > self.size:
            return ErrorNumber.ACCESS, []
        single = self._whole.get((address, len(data)))
        if single is not None:  # the streaming case (one Goal Position): no overlap scan needed
            error, value = self._check_register(single, data)
            return (error, []) if error else (0, [(single, value)])
        writes: list[tuple[Register, int]] = []
        for a in range(max(0, address - 3), address):  # a register that starts before and overlaps
            before = self._starts.get(a)
            if before is not None and a + before.size > address:
                return ErrorNumber.DATA_LENGTH, []
        starts = self._starts
        for a in range(address, end):
            r = starts.get(a)
            if r is None:
                continue
            if r.address + r.size > end:
                return ErrorNumber.DATA_LENGTH, []  # a register only partly covered
            error, value = self._check_register(r, data[r.address - address : r.address - address + r.size])
            if error:
                return error, []
            writes.append((r, value))
        return 0, writes

    def _check_register(self, r: Register, raw: bytes) -> tuple[int, int]:
        """(error number, decoded value) of writing ``raw`` into register ``r``."""
        if not r.writable:
            return ErrorNumber.ACCESS, 0
        if r.area == "EEPROM" and self.torque_on:
            return ErrorNumber.ACCESS, 0
        value = r.decode(raw)
        if not r.in_range(value) or (r.name == "bus_watchdog" and value < 0):
            return ErrorNumber.DATA_RANGE, 0
        if r.name in GOAL_REGISTERS and self._watchdog < 0:
            return ErrorNumber.DATA_RANGE, 0  # watchdog tripped: goals refused until cleared
        if r.name == "goal_position" and not self._goal_in_limits(value):
            return ErrorNumber.DATA_RANGE, 0
        if r.name == "torque_enable" and value == 1 and self.hardware_error:
            return ErrorNumber.RESULT_FAIL, 0
        return 0, value

    def get_or(self, name: str, default: int) -> int:
        """Register value, or ``default`` when the model lacks the register."""
        return self.get(name) if self.model.has(name) else default

    def _goal_in_limits(self, value: int) -> bool:
        return not self._position_mode or self._min_limit <= value <= self._max_limit

    def write(self, address: int, data: bytes, now: float) -> int:
        """Validate and apply a write; returns the error number (0 = done)."""
        self.update(now)
        error, writes = self.check_write(address, data)
        if error:
            return error
        for r, value in writes:
            if r.name == "torque_enable" and value == 1 and not self.torque_on:
                self.set("goal_position", round(self.position))  # hold where it is
            self.memory[r.address : r.address + r.size] = r.encode(value)
            if r.name == "goal_position":
                self.goal_record.append((now, value))
                self._goal = float(value)
                self.plant.set_goal(self._goal)
            else:
                self._dirty = True
            if r.name == "bus_watchdog":
                self.last_instruction = now
            if r.name == "id":
                self.sid = value
        return 0

    def reg_write(self, address: int, data: bytes, now: float) -> int:
        """Store a write for a later Action (checked now and again when applied)."""
        error, _ = self.check_write(address, data)
        if error:
            return error
        self.registered = (address, bytes(data))
        self.set("registered_instruction", 1)
        return 0

    def action(self, now: float) -> int:
        """Apply the registered write; instruction error when there is none."""
        if self.registered is None:
            return ErrorNumber.INSTRUCTION
        address, data = self.registered
        self.registered = None
        self.set("registered_instruction", 0)
        return self.write(address, data, now)

    def reboot(self, now: float) -> None:
        """Restart the firmware: RAM to defaults, hardware error cleared, torque off."""
        self.update(now)
        self._reset_ram()
        self.stall_time = 0.0
        self.boot = now
        self.last_instruction = now
        self._publish(now)

    def factory_reset(self, option: int, now: float) -> int:
        """0xFF: everything; 0x01: all but ID; 0x02: all but ID and baud. Torque must be off."""
        if self.torque_on:
            return ErrorNumber.ACCESS
        keep = {0xFF: (), 0x01: ("id",), 0x02: ("id", "baud_rate")}.get(option)
        if keep is None:
            return ErrorNumber.DATA_RANGE
        self._factory_defaults(keep)
        self.reboot(now)
        return 0

    def clear_multiturn(self, now: float) -> int:
        """Clear instruction: fold the present position back into one revolution (while stopped)."""
        self.update(now)
        if abs(self.velocity) > 1.0:
            return ErrorNumber.RESULT_FAIL
        self.plant.place(self.position % self.model.position_resolution)
        self._publish(now)
        return 0

    # -- faults -------------------------------------------------------------------------------
    def trip(self, bit: int, now: float) -> None:
        """Latch a Hardware Error Status bit and switch torque off (only a reboot clears it)."""
        self.update(now)
        self._latch(bit)

    def trip_watchdog(self, now: float) -> None:
        """Trip the Bus Watchdog now, as a silence longer than it does (the servo stops where it is)."""
        self.update(now)
        self.set("bus_watchdog", -1)
        self.set("goal_position", round(self.position))
        self._refresh()

    # -- physics ------------------------------------------------------------------------------
    def sync_plant(self) -> None:
        """Hand registers set without a write (``set``) to the plant now."""
        if self._dirty:
            self._refresh()

    def _refresh(self) -> None:
        """Recompute the cached control parameters from the registers (after any write)."""
        m = self.model
        tpr = m.ticks_per_radian
        vmax = m.no_load_speed * tpr
        for name in ("profile_velocity", "velocity_limit", "moving_speed"):
            if m.has(name) and self.get(name) > 0:
                vmax = min(vmax, self.get(name) * m.register(name).scale * tpr)
                break
        amax = math.inf
        if m.has("profile_acceleration") and self.get("profile_acceleration") > 0:
            amax = self.get("profile_acceleration") * m.register("profile_acceleration").scale * tpr
        self._vmax, self._amax = vmax, amax
        self._torque = self.get("torque_enable") == 1
        self._goal = float(self.get("goal_position"))
        self._shutdown = self.get("shutdown")
        self._temperature_limit = self.get("temperature_limit")
        self._watchdog = self.get_or("bus_watchdog", 0)
        if m.has("current_limit"):
            self._max_current = self.get("current_limit") * m.register("current_limit").scale
        else:
            self._max_current = m.stall_current or 1.0
        self._rated_current = m.stall_current or self._max_current or 1.0
        self._position_mode = self.get(m.position_mode_register) == m.position_mode_value
        self._min_limit = self.get("min_position_limit")
        self._max_limit = self.get("max_position_limit")
        self._hardware_error = self.get("hardware_error_status")
        self._baud_value = self.get("baud_rate")
        self._status_level = self.get("status_return_level")
        self._dirty = False
        p_name = "position_p_gain" if m.has("position_p_gain") else "p_gain"
        p_default = m.register(p_name).default if m.has(p_name) else 800
        self.plant.drive(Drive(
            torque_on=self._torque, goal=self._goal, max_velocity=vmax, max_acceleration=amax,
            p_gain=self.get_or(p_name, p_default),
            i_gain=self.get_or("position_i_gain", self.get_or("i_gain", 0)),
            d_gain=self.get_or("position_d_gain", self.get_or("d_gain", 0)),
            p_default=p_default, max_current=self._max_current,
        ))  # fmt: skip

    def update(self, now: float) -> None:
        """Advance the plant to ``now``, then the thermal model and the protections in steps of at
        most 2 ms (1 ms resolution); the present-value registers follow when the memory is next read."""
        dt_total = now - self.last_update
        if dt_total < 0.001:
            return
        if self._dirty:
            self._refresh()
        self._check_watchdog(now)
        self.plant.advance(now, dt_total)
        steps = max(1, min(50, math.ceil(dt_total / 0.002)))
        dt = dt_total / steps
        load = abs(self.plant.current) / self._rated_current
        for _ in range(steps):
            self._step(dt, load)
        self.last_update = now
        self._unpublished = self._all_runs

    def _check_watchdog(self, now: float) -> None:
        w = self._watchdog
        if w > 0 and self._torque and now - self.last_instruction > w * 0.02:
            self.set("bus_watchdog", -1)
            self.set("goal_position", round(self.position))
            self._refresh()

    def _latch(self, bit: int) -> None:
        self.set("hardware_error_status", self.hardware_error | (1 << bit))
        self.set("torque_enable", 0)
        self._refresh()

    def _step(self, dt: float, load: float) -> None:
        """Heat by the load (fraction of the rated current), cool towards ambient, trip the protections."""
        p = self.physics
        heat = p.stall_heating_c_per_s * load * load
        self.temperature += dt * (heat - (self.temperature - AMBIENT_C) / p.cooling_time_constant_s)
        if self._torque and load >= 0.9:
            self.stall_time += dt
        else:
            self.stall_time = 0.0
        bit = self.model.overload_bit
        if self.stall_time >= p.overload_after_s and self._shutdown & (1 << bit):
            self.stall_time = 0.0
            self._latch(bit)
        if self.temperature >= self._temperature_limit:
            hot = 1 if bit == 0 else 2
            if self._shutdown & (1 << hot) and not self.hardware_error & (1 << hot):
                self._latch(hot)

    def _publish(self, now: float, address: int | None = None, length: int = 0) -> None:
        """Write the physical state (as of ``now``) into the present-value registers: all of them, or
        with ``address`` the stale ones in ``address .. address + length`` (a read of Present
        Position computes only its own run of registers, not temperature or the realtime tick)."""
        mem, stale = self.memory, self._unpublished
        self._unpublished = 0  # (the refresh below reads registers through get())
        if self._dirty:
            self._refresh()
        if address is None:
            address, length, stale = 0, self.size, self._all_runs
        end = address + length
        for i, (start, stop, pack_into, fields) in enumerate(self._published):
            if (stale >> i) & 1 and start < end and address < stop:
                pack_into(mem, start, *[_VALUES[k](self, now) & mask for k, mask in fields])
                stale &= ~(1 << i)
        self._unpublished |= stale


_VALUES: tuple[Callable[[EmulatedServo, float], int], ...] = (  # (servo, now) -> raw value, as PUBLISHED
    lambda s, now: round(s.plant.position),
    lambda s, now: round(s.plant.velocity / s._velocity_unit),
    lambda s, now: round(s.plant.current / s._current_unit),
    lambda s, now: max(-1000, min(1000, round(1000 * s.plant.current / s._rated_current))),
    lambda s, now: round(s._goal),
    lambda s, now: s._voltage_raw,
    lambda s, now: max(0, min(255, round(s.temperature))),
    lambda s, now: int(abs(s.velocity) > 1.0),
    lambda s, now: int((now - s.boot) * 1000) % 32768,
)
