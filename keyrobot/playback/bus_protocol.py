"""The part of the servo bus API playback uses (``docs/interfaces.md``, ``DynamixelBus``).

Playback codes against this Protocol so the loop can be tested with an in-memory
double; the real :class:`keyrobot.dynamixel.bus.DynamixelBus` satisfies it. Radians,
joint order of the robot configuration; every goal passes the bus's limit clamp.

A bus may also split a cycle (``prepare_goals(q)``, ``send_goals(goals, read_positions)``,
``collect_positions()``, as ``DynamixelBus`` does); the loop then prepares the next goals while
the bus carries this cycle's packets (:class:`keyrobot.playback.streamer.BusCycle`).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ServoBus(Protocol):
    """A Dynamixel bus as seen by playback."""

    def open(self) -> object:
        """Open the port (what it returns is ignored)."""

    def close(self, torque_off: bool = True) -> None:
        """Close the port, switching torque off first unless told not to."""

    def verify(self) -> object:
        """Raise ``ServoMismatchError`` unless exactly the configured IDs and models answer."""

    def configure(self) -> None:
        """Write operating mode, return delay, position limits and profile to every servo."""

    def set_torque(self, on: bool) -> None:
        """Switch torque on or off on every configured servo."""

    def write_goal_positions(self, q: np.ndarray) -> np.ndarray:
        """Sync-write goal positions [rad] (clamped to the limits); returns the clamped mask."""

    def read_present_positions(self) -> np.ndarray:
        """Sync-read present positions [rad]; raises ``CommError`` when a servo does not answer."""

    def read_health(self) -> Any:
        """Read ``Health(hardware_error, temperature_c, voltage_v)`` (per joint)."""

    def set_watchdog(self, ms: int) -> None:
        """Arm (ms > 0, multiple of 20) or disarm (0) the bus watchdog on every servo."""
