"""Stop checks run every cycle: communication, hardware error, tracking error, temperature.

The monitor only decides; the streamer acts on its verdict through the stop policy.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.playback.exit_codes import StopReason

DEFAULT_MAX_COMM_FAILURES = 5
DEFAULT_MAX_TRACKING_ERROR = 0.35  # rad
DEFAULT_MAX_TEMPERATURE_C = 70.0

# Hardware Error Status bits (X series).
_HW_BITS = {0: "input voltage", 2: "overheating", 3: "motor encoder", 4: "electrical shock", 5: "overload"}


def describe_hardware_error(code: int) -> str:
    """Names of the bits set in a Hardware Error Status byte, e.g. ``overload``."""
    names = [name for bit, name in _HW_BITS.items() if int(code) >> bit & 1]
    return ", ".join(names) or f"code {int(code)}"


@dataclass(frozen=True)
class MonitorLimits:
    """Thresholds: consecutive failed cycles, tracking error [rad], temperature [deg C]."""

    max_comm_failures: int = DEFAULT_MAX_COMM_FAILURES
    max_tracking_error: float = DEFAULT_MAX_TRACKING_ERROR
    max_temperature_c: float = DEFAULT_MAX_TEMPERATURE_C

    def __post_init__(self) -> None:
        if self.max_comm_failures < 1:
            raise ValueError(f"max_comm_failures must be >= 1, got {self.max_comm_failures}")
        if not self.max_tracking_error > 0:
            raise ValueError(f"max_tracking_error must be > 0 rad, got {self.max_tracking_error}")


@dataclass(frozen=True)
class Verdict:
    """A reason to stop and a human explanation."""

    reason: StopReason
    detail: str


class Monitor:
    """Checks the readings of one stream against :class:`MonitorLimits`."""

    def __init__(self, limits: MonitorLimits, joint_names: tuple[str, ...]) -> None:
        self.limits = limits
        self.joint_names = tuple(joint_names)
        self.consecutive_failures = 0

    def comm_ok(self) -> None:
        """A cycle communicated: reset the failure run."""
        self.consecutive_failures = 0

    def comm_failed(self, message: str) -> Verdict | None:
        """A cycle failed to communicate; a verdict once the run reaches the limit."""
        self.consecutive_failures += 1
        if self.consecutive_failures >= self.limits.max_comm_failures:
            return Verdict(
                StopReason.COMM_LOSS,
                f"{self.consecutive_failures} consecutive cycles failed to communicate (last: {message})",
            )
        return None

    def tracking(self, measured: np.ndarray, reference: np.ndarray) -> tuple[float, Verdict | None]:
        """Worst |measured - reference| [rad] and a verdict if it exceeds the threshold."""
        error = np.abs(measured - reference)
        worst = float(error.max())
        if worst > self.limits.max_tracking_error:
            worst_index = int(np.argmax(error))
            joint = self.joint_names[worst_index]
            return worst, Verdict(
                StopReason.TRACKING_ERROR,
                f"tracking error {worst:.3f} rad on {joint} exceeds {self.limits.max_tracking_error:g} rad "
                f"(commanded {reference[worst_index]:.3f}, measured {measured[worst_index]:.3f})",
            )
        return worst, None

    def health(self, health: Any) -> Verdict | None:
        """A verdict for a hardware error, else for an over-temperature, else None."""
        errors = np.asarray(getattr(health, "hardware_error", 0)).reshape(-1)
        if errors.size and np.any(errors != 0):
            index = int(np.flatnonzero(errors)[0])
            joint = self.joint_names[index] if errors.size == len(self.joint_names) else f"#{index}"
            return Verdict(
                StopReason.HARDWARE_ERROR,
                f"servo {joint} reports a hardware error ({describe_hardware_error(int(errors[index]))}); "
                "it needs a reboot before it takes torque again",
            )
        temperature = np.asarray(getattr(health, "temperature_c", np.nan), float).reshape(-1)
        if temperature.size and np.nanmax(temperature, initial=-np.inf) > self.limits.max_temperature_c:
            index = int(np.nanargmax(temperature))
            joint = self.joint_names[index] if temperature.size == len(self.joint_names) else f"#{index}"
            return Verdict(
                StopReason.OVER_TEMPERATURE,
                f"servo {joint} at {temperature[index]:.0f} deg C is over the {self.limits.max_temperature_c:g} "
                "deg C limit",
            )
        return None
