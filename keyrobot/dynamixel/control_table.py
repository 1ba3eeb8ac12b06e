"""Control-table records: one :class:`Register` per address, one :class:`ServoModel` per model.

Every fact about a register (address, size, access, EEPROM/RAM, unit, range, signedness) lives in
its record, so the bus, the units layer and the emulator read the same data and adding a model is
one edit in :mod:`keyrobot.dynamixel.models`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from keyrobot.errors import InputError

Access = Literal["R", "RW"]
Area = Literal["EEPROM", "RAM"]
Encoding = Literal["unsigned", "signed", "signmag10"]


@dataclass(frozen=True)
class Register:
    """One control-table entry.

    ``scale`` converts one raw unit to the SI ``unit`` (e.g. 0.1 for a voltage in 0.1 V steps);
    ``low``/``high`` are the raw values the servo accepts (data range error 4 outside);
    ``encoding`` says how the raw bytes map to an integer: two's complement (``signed``), or the
    XL-320's bit-10 direction flag (``signmag10``).
    """

    name: str
    address: int
    size: int
    access: Access
    area: Area
    default: int = 0
    low: int = 0
    high: int | None = None
    unit: str = ""
    scale: float = 1.0
    encoding: Encoding = "unsigned"

    @property
    def writable(self) -> bool:
        """True when the register accepts writes (``RW``)."""
        return self.access == "RW"

    @property
    def max_raw(self) -> int:
        """Largest raw value: ``high`` if given, else what ``size`` bytes hold."""
        if self.high is not None:
            return self.high
        bits = 8 * self.size
        return (1 << (bits - 1)) - 1 if self.encoding == "signed" else (1 << bits) - 1

    def in_range(self, value: int) -> bool:
        """True when ``value`` (a decoded integer) is inside the accepted raw range."""
        return self.low <= value <= self.max_raw

    def encode(self, value: int) -> bytes:
        """Little-endian bytes of a decoded integer (no range check beyond the byte width)."""
        if self.encoding == "signmag10":
            value = (abs(value) & 0x3FF) | (0x400 if value < 0 else 0)
        return int(value & ((1 << (8 * self.size)) - 1)).to_bytes(self.size, "little")

    def decode(self, data: bytes | bytearray | int) -> int:
        """Decoded integer of the raw bytes (or of an unsigned int as the SDK returns)."""
        raw = int.from_bytes(bytes(data[: self.size]), "little") if not isinstance(data, int) else data
        if self.encoding == "signed" and raw >= 1 << (8 * self.size - 1):
            return raw - (1 << (8 * self.size))
        if self.encoding == "signmag10":
            return -(raw & 0x3FF) if raw & 0x400 else raw & 0x3FF
        return raw


def reg(
    name: str,
    address: int,
    size: int,
    access: Access,
    area: Area,
    default: int = 0,
    low: int = 0,
    high: int | None = None,
    unit: str = "",
    scale: float = 1.0,
    encoding: Encoding = "unsigned",
) -> Register:
    """Shorthand constructor used by the model tables."""
    return Register(name, address, size, access, area, default, low, high, unit, scale, encoding)


RPM = 2.0 * math.pi / 60.0  # rad/s per rpm


@dataclass(frozen=True)
class ServoModel:
    """Everything the driver knows about one servo model.

    Position: ``position_resolution`` ticks span ``position_span`` radians; joint zero sits at
    ``position_centre`` ticks. ``baud_rates`` maps the Baud Rate register value to bit/s.
    ``fast_read_firmware`` is the first firmware version with Fast Sync/Bulk Read (None: never).
    ``hardware_error_bits`` names the Hardware Error Status bits the model latches;
    ``overload_bit`` is the one an overload sets. Position control is selected by writing
    ``position_mode_value`` into ``position_mode_register``. ``stall_torque`` [N m] and
    ``stall_current`` [A] at ``nominal_voltage`` give the torque constant (0: not recorded).
    """

    name: str
    model_number: int
    registers: tuple[Register, ...]
    position_resolution: int = 4096
    position_span: float = 2.0 * math.pi
    position_centre: int = 2048
    operating_modes: dict[int, str] = field(default_factory=dict)
    baud_rates: dict[int, int] = field(default_factory=dict)
    fast_read_firmware: int | None = None
    default_firmware: int = 46
    no_load_speed: float = 4.8  # rad/s, for the emulator's motion model
    nominal_voltage: float = 12.0  # V, what the emulator reports as input voltage
    hardware_error_bits: dict[int, str] = field(default_factory=dict)
    position_mode_register: str = "operating_mode"
    position_mode_value: int = 3
    overload_bit: int = 5
    stall_torque: float = 0.0
    stall_current: float = 0.0
    _by_name: dict[str, Register] = field(init=False, repr=False, compare=False, hash=False)

    def __post_init__(self) -> None:
        by_name = {r.name: r for r in self.registers}
        if len(by_name) != len(self.registers):
            raise ValueError(f"{self.name}: duplicate register names")
        object.__setattr__(self, "_by_name", by_name)

    @property
    def ticks_per_radian(self) -> float:
        """Position ticks per radian (4096 / 2π for X-series, 1024 / 300° for XL-320)."""
        return self.position_resolution / self.position_span

    @property
    def torque_constant(self) -> float | None:
        """Output torque per motor current [N m/A], stall torque over stall current (None: not recorded)."""
        if self.stall_torque > 0 and self.stall_current > 0:
            return self.stall_torque / self.stall_current
        return None

    @property
    def position_range(self) -> tuple[int, int]:
        """Lowest and highest Goal Position in Position Control Mode [ticks]."""
        r = self.register("max_position_limit")
        return 0, r.max_raw

    def has(self, name: str) -> bool:
        """True when the model has a register called ``name``."""
        return name in self._by_name

    def register(self, name: str) -> Register:
        """The register record called ``name``; ``InputError`` lists the names that exist."""
        try:
            return self._by_name[name]
        except KeyError:
            names = ", ".join(sorted(self._by_name))
            raise InputError(f"{self.name} has no register '{name}'; it has: {names}") from None

    def at(self, address: int) -> Register | None:
        """The register that starts at ``address`` (None when none does)."""
        for r in self.registers:
            if r.address == address:
                return r
        return None

    def baud_value(self, baud: int) -> int:
        """The Baud Rate register value for ``baud`` bit/s; ``InputError`` lists valid rates."""
        for value, rate in self.baud_rates.items():
            if rate == baud:
                return value
        rates = ", ".join(str(r) for r in self.baud_rates.values())
        raise InputError(f"{self.name} does not support {baud} bit/s; supported: {rates}")
