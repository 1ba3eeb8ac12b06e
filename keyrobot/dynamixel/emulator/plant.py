"""The plant behind the emulated servos: what moves when a servo's firmware drives its motor.

An :class:`EmulatedServo` is the firmware (control table, access rules, protections, thermal
model, faults); a :class:`ServoPlant` is the motor, gears and load behind it, in servo units
(ticks, ticks/s, amperes). The default is :class:`IdealServo`: the present position follows the
goal through the profile's velocity and acceleration limits, whatever the load. Another plant
(the MuJoCo twin in ``keyrobot.twin``) is named by a :class:`PlantSpec` and imported only in
the emulator process, so this package knows nothing of what drives it.

A :class:`Plant` owns the servo plants of one bus: it may step on its own clock
(``next_due``/``step_to``, the emulator calls it between packets) or lazily (``next_due`` is
``math.inf``: each servo plant advances when its servo is updated).
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

from keyrobot.dynamixel.control_table import ServoModel
from keyrobot.errors import InputError


@dataclass
class Drive:
    """What one servo's firmware asks of its motor, in servo units.

    ``goal`` [ticks]; ``max_velocity`` [ticks/s] and ``max_acceleration`` [ticks/s^2] of the
    profile (``math.inf``: none); ``p_gain``/``i_gain``/``d_gain`` the raw Position P/I/D Gain
    registers (``p_default``: the model's stock P gain); ``max_current`` [A] the Current Limit.
    """

    torque_on: bool = False
    goal: float = 2048.0
    max_velocity: float = math.inf
    max_acceleration: float = math.inf
    p_gain: int = 800
    i_gain: int = 0
    d_gain: int = 0
    p_default: int = 800
    max_current: float = 1.0


class ServoPlant(Protocol):
    """The mechanics of one servo: commanded by :meth:`drive`/:meth:`set_goal`, read after :meth:`advance`.

    Attributes (as of the last advance): ``position`` [ticks], ``velocity`` [ticks/s], ``current``
    [A, signed, servo direction], ``stalled`` (fault injection: the output shaft is blocked).
    """

    position: float
    velocity: float
    current: float
    stalled: bool

    def drive(self, drive: Drive) -> None:
        """Take new commands (torque, goal, profile, gains, current limit)."""

    def set_goal(self, goal: float) -> None:
        """Take a new Goal Position [ticks] (the streaming path: nothing else changed)."""

    def advance(self, now: float, span: float) -> None:
        """Bring the state up to monotonic time ``now`` [s]; ``span`` [s] is the time since the servo's
        previous update as its firmware counts it (a lazy plant moves by that much)."""

    def place(self, position: float) -> None:
        """Put the output at ``position`` [ticks], at rest (Clear Multi-Turn); a plant may ignore it."""


class Plant(Protocol):
    """The plants of every servo on one bus."""

    def attach(self, servo_id: int, model: ServoModel, position: float | None, now: float) -> ServoPlant:
        """The plant of servo ``servo_id`` (``position``: a start position [ticks] the plant may ignore)."""

    def next_due(self) -> float:
        """Monotonic time [s] of the next step this plant wants (``math.inf``: it never steps on its own)."""

    def step_to(self, now: float) -> None:
        """Advance every servo to monotonic time ``now`` [s]."""

    def control(self, command: str, *args: Any) -> Any:
        """A plant-specific control message from the emulator's owner (``EmulatedBus.plant``)."""

    def close(self) -> None:
        """Release what the plant holds (viewer, files)."""


@dataclass(frozen=True)
class PlantSpec:
    """A plant named by its factory, ``"package.module:function"``, called with ``options`` in the
    emulator process (options must pickle: plain values and paths)."""

    factory: str
    options: dict[str, Any] = field(default_factory=dict)


def load_plant(spec: PlantSpec | None, physics: Any = None) -> Plant:
    """The plant a spec names, or the ideal servos (``spec`` None) with ``physics`` options."""
    if spec is None:
        return IdealPlant(physics)
    module_name, _, function = spec.factory.partition(":")
    try:
        factory = getattr(importlib.import_module(module_name), function)
    except (ImportError, AttributeError) as error:
        raise InputError(f"plant factory '{spec.factory}' cannot be loaded: {error}") from None
    return factory(**spec.options)


class IdealServo:
    """The ideal servo: the position follows the goal through the profile limits, whatever the load.

    Current is a fraction of the Current Limit: stall current grows with the blocked error (full at
    20 ticks), free motion draws ``free_current_fraction`` (more while moving fast).
    """

    def __init__(self, position: float, now: float, free_current_fraction: float = 0.05) -> None:
        self.position = float(position)
        self.velocity = 0.0
        self.current = 0.0
        self.stalled = False
        self.free_current_fraction = free_current_fraction
        self._drive = Drive(goal=self.position)

    def drive(self, drive: Drive) -> None:
        """Take new commands."""
        self._drive = drive

    def set_goal(self, goal: float) -> None:
        """Take a new Goal Position [ticks]."""
        self._drive.goal = goal

    def place(self, position: float) -> None:
        """Put the output at ``position`` [ticks], at rest."""
        self.position, self.velocity = float(position), 0.0

    def advance(self, now: float, span: float) -> None:
        """Move towards the goal over ``span`` [s] in steps of at most 2 ms (up to 50 steps)."""
        if span <= 0.0:
            return
        d = self._drive
        if not d.torque_on:
            self.velocity = self.current = 0.0
            return
        steps = max(1, min(50, math.ceil(span / 0.002)))
        dt = span / steps
        vmax, amax, goal = d.max_velocity, d.max_acceleration, d.goal
        limit = d.max_current
        for _ in range(steps):
            error = goal - self.position
            if self.stalled:
                self.velocity = 0.0
                self.current = math.copysign(min(1.0, abs(error) / 20.0) * limit, error)
                continue
            brake = math.sqrt(2.0 * amax * abs(error)) if amax != math.inf else math.inf
            desired = math.copysign(min(vmax, brake, abs(error) / dt), error)
            dv = desired - self.velocity
            if amax != math.inf:
                dv = max(-amax * dt, min(amax * dt, dv))
            self.velocity += dv
            self.position += self.velocity * dt
            if abs(goal - self.position) < 0.5 and abs(self.velocity) * dt < 0.5:
                self.position, self.velocity = goal, 0.0
            fraction = self.free_current_fraction * (1.0 + abs(self.velocity) / max(vmax, 1.0))
            self.current = math.copysign(fraction * limit, self.velocity or 1.0)


class IdealPlant:
    """A bus of :class:`IdealServo` s, each advanced lazily with its servo."""

    def __init__(self, physics: Any = None) -> None:
        self.free_current_fraction = float(getattr(physics, "free_current_fraction", 0.05))

    def attach(self, servo_id: int, model: ServoModel, position: float | None, now: float) -> IdealServo:
        """A fresh ideal servo at ``position`` (the model's centre when None)."""
        start = model.position_centre if position is None else position
        return IdealServo(start, now, self.free_current_fraction)

    def next_due(self) -> float:
        """Never: each servo advances when read."""
        return math.inf

    def step_to(self, now: float) -> None:
        """Nothing to do: the servos advance lazily."""

    def control(self, command: str, *args: Any) -> Any:
        """The ideal plant takes no control messages."""
        raise ValueError(f"the ideal servo plant has no command '{command}'")

    def close(self) -> None:
        """Nothing held."""
