"""What the bus returns and raises: small result records and the typed communication error."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from keyrobot.dynamixel.protocol import ERROR_MEANINGS, ErrorNumber
from keyrobot.errors import CommError


@dataclass(frozen=True)
class PingResult:
    """A servo that answered a ping."""

    servo_id: int
    model_number: int
    model_name: str  # "" when the model number is not in the tables
    firmware: int


@dataclass(frozen=True)
class ScanResult:
    """A servo found by :meth:`DynamixelBus.scan`; ``joint`` is its configured name ("" if none)."""

    baud: int
    servo_id: int
    model_number: int
    model_name: str
    firmware: int
    hardware_error: int | None  # Hardware Error Status, None when it could not be read
    joint: str = ""


@dataclass(frozen=True)
class Health:
    """Per joint, in joint order: Hardware Error Status bits, temperature [°C], input voltage [V]."""

    hardware_error: NDArray[np.int64]
    temperature_c: NDArray[np.float64]
    voltage_v: NDArray[np.float64]

    @property
    def ok(self) -> bool:
        """True when no joint has a latched hardware error."""
        return not bool(np.any(self.hardware_error))


@dataclass(frozen=True)
class JointState:
    """One sync read of the present values, in joint order (SI: rad, rad/s, A, V, °C).

    ``current`` is NaN for models without current sensing (they report load instead).
    """

    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    current: NDArray[np.float64]
    voltage: NDArray[np.float64]
    temperature: NDArray[np.float64]


@dataclass(frozen=True)
class PreparedGoals:
    """Goal positions clamped into the limits, checked and encoded, ready to send."""

    ticks: NDArray[np.int64]  # Goal Position values per joint
    clamped: NDArray[np.bool_]  # joints whose goal was clamped to a limit
    write: Any  # the bus's PreparedWrite of goal_position


@dataclass
class BusStats:
    """Counters since :meth:`DynamixelBus.open`: transactions, retries, failures, clamped goals."""

    transactions: int = 0
    retries: int = 0
    failures: int = 0
    clamped: int = 0
    retried_ids: dict[int, int] = field(default_factory=dict)


def error_byte_meaning(error: int) -> str:
    """Text for a status ERR byte, e.g. ``"error 7 (access error: ...)"`` plus the alert bit."""
    number = error & 0x7F
    parts = []
    if number:
        name = ErrorNumber(number).name if number in ErrorNumber._value2member_map_ else "unknown"
        parts.append(f"error {number} {name} ({ERROR_MEANINGS.get(number, 'unknown error number')})")
    if error & 0x80:
        parts.append("alert bit set (a hardware error is latched: read Hardware Error Status)")
    return "; ".join(parts) or "no error"


class BusCommError(CommError):
    """A failed bus transaction: which servos, which instruction, which result code or ERR byte.

    ``servo_ids`` are the servos concerned, ``instruction`` the Protocol 2.0 instruction name,
    ``result`` the SDK result code (0 when the servo answered with an error), ``error`` the ERR byte.
    """

    def __init__(
        self, message: str, *, servo_ids: tuple[int, ...] = (), instruction: str = "", result: int = 0,
        error: int = 0,
    ) -> None:  # fmt: skip
        super().__init__(message)
        self.servo_ids = servo_ids
        self.instruction = instruction
        self.result = result
        self.error = error
