"""Vectorised unit conversions between joint SI values and servo register values.

Positions: ``ticks = centre + offset_ticks + sign * q * ticks_per_radian`` (X-series: centre 2048,
4096 ticks per 2π; XL-320: centre 512, 1023 ticks over 300°). Velocities in rad/s, currents in A,
temperatures in °C, voltages in V. All arrays are in joint order, shape (J,).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from keyrobot.dynamixel.joints import ServoJoint


def _scale(joints: Sequence[ServoJoint], register: str) -> NDArray[np.float64]:
    return np.array(
        [j.model.register(register).scale if j.model.has(register) else np.nan for j in joints], dtype=float
    )


class JointUnits:
    """Per-joint conversion constants, built once from the validated joints."""

    def __init__(self, joints: Sequence[ServoJoint]) -> None:
        self.centre = np.array([j.model.position_centre + j.offset_ticks for j in joints], dtype=float)
        self.sign = np.array([j.sign for j in joints], dtype=float)
        self.ticks_per_radian = np.array([j.model.ticks_per_radian for j in joints], dtype=float)
        self.tick_low = np.array([j.tick_low for j in joints], dtype=np.int64)
        self.tick_high = np.array([j.tick_high for j in joints], dtype=np.int64)
        self._radians_per_tick = self.sign / self.ticks_per_radian  # direction included
        self._tick_low_f, self._tick_high_f = self.tick_low.astype(float), self.tick_high.astype(float)
        self.velocity_unit = _scale(joints, "present_velocity")  # rad/s per raw unit
        self.current_unit = _scale(joints, "present_current")  # A per raw unit (NaN: no sensor)
        self.voltage_unit = _scale(joints, "present_input_voltage")  # V per raw unit
        self.acceleration_unit = np.array(
            [
                j.model.register("profile_acceleration").scale
                if j.model.has("profile_acceleration")
                else np.nan
                for j in joints
            ]
        )

    def position_to_ticks(self, q: ArrayLike) -> NDArray[np.float64]:
        """Unrounded ticks of joint positions ``q`` [rad], shape (J,) (±inf for absurd inputs)."""
        with np.errstate(over="ignore", invalid="ignore"):
            return self.centre + self.sign * np.asarray(q, dtype=float) * self.ticks_per_radian

    def ticks_to_position(self, ticks: ArrayLike) -> NDArray[np.float64]:
        """Joint positions [rad] of Goal/Present Position values [ticks]."""
        return (np.asarray(ticks, dtype=float) - self.centre) * self._radians_per_tick

    def clamp_ticks(self, ticks: ArrayLike) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Round to integer ticks and clamp into the configured limits; returns (ticks, clamped mask).

        NaN is not clampable: callers must reject it before (the bus raises ``InputError``).
        """
        rounded = np.rint(np.asarray(ticks, dtype=float))
        inside = np.minimum(np.maximum(rounded, self._tick_low_f), self._tick_high_f)
        return inside.astype(np.int64), inside != rounded

    def velocity_to_si(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Present Velocity values → joint velocity [rad/s] (joint direction applied)."""
        return np.asarray(raw, dtype=float) * self.velocity_unit * self.sign

    def velocity_to_raw(self, velocity: ArrayLike) -> NDArray[np.int64]:
        """A speed magnitude [rad/s] → velocity register units (rounded, ≥ 0), e.g. Profile Velocity."""
        return np.rint(np.abs(np.asarray(velocity, dtype=float)) / self.velocity_unit).astype(np.int64)

    def acceleration_to_raw(self, acceleration: ArrayLike) -> NDArray[np.int64]:
        """An acceleration magnitude [rad/s^2] → Profile Acceleration units (214.577 rev/min^2)."""
        a = np.abs(np.asarray(acceleration, dtype=float)) / self.acceleration_unit
        return np.rint(np.nan_to_num(a, nan=0.0)).astype(np.int64)

    def current_to_si(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Present Current values → joint-direction current [A]; NaN for models without a sensor."""
        return np.asarray(raw, dtype=float) * self.current_unit * self.sign

    def voltage_to_si(self, raw: ArrayLike) -> NDArray[np.float64]:
        """Present Input Voltage values → volts."""
        return np.asarray(raw, dtype=float) * self.voltage_unit

    @staticmethod
    def temperature_to_si(raw: ArrayLike) -> NDArray[np.float64]:
        """Present Temperature values → °C (the register is in whole degrees)."""
        return np.asarray(raw, dtype=float)
