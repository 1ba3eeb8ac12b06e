"""The robot config's ``[statics]`` table: how much torque and friction a plan may use, validated.

[statics]
holding_torque_fraction = 0.6   # of stall, per joint, for a pose to count as holdable
friction_margin = 0.2           # the plan uses (1 - margin) of the contact friction
stall_torque = 4.1              # N m, per joint (default: the MJCF actuators' force range)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from keyrobot.errors import ConfigError

_RANGES = {
    "holding_torque_fraction": (0.05, 1.0),
    "friction_margin": (0.0, 0.9),
    "stall_torque": (0.01, 1000.0),
}


@dataclass(frozen=True)
class StaticsConfig:
    """holding_torque_fraction: |tau_j| <= this x stall_j; friction_margin: mu x (1 - margin) is used;
    stall_torque [N m] for every joint, None = from the MJCF actuators' force range."""

    holding_torque_fraction: float = 0.6
    friction_margin: float = 0.2
    stall_torque: float | None = None

    def stall(self, force_limit: np.ndarray) -> np.ndarray:
        """(J,) stall torque per joint [N m]: the configured one, else the actuators' ``force_limit`` (J,)."""
        limit = np.asarray(force_limit, float)
        return np.full(limit.shape, self.stall_torque) if self.stall_torque is not None else limit


def parse_statics_section(table: dict[str, Any], source: str = "robot config") -> StaticsConfig:
    """Validate a ``[statics]`` table; ``ConfigError`` names the file, the key and the allowed range."""
    unknown = sorted(set(table) - set(_RANGES))
    if unknown:
        raise ConfigError(
            f"{source}: key 'statics.{unknown[0]}': unknown key; allowed: {', '.join(sorted(_RANGES))}"
        )
    values: dict[str, float] = {}
    for key, (low, high) in _RANGES.items():
        if key not in table:
            continue
        value = table[key]
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ConfigError(
                f"{source}: key 'statics.{key}': is {value!r}, allowed: a number in [{low}, {high}]"
            )
        if not low <= value <= high:
            raise ConfigError(f"{source}: key 'statics.{key}': is {value}, allowed range [{low}, {high}]")
        values[key] = float(value)
    return StaticsConfig(**values)
