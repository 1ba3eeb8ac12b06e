"""The digital twin: the emulated servo bus driven by MuJoCo physics.

The emulated servos (``keyrobot.dynamixel.emulator``) keep their firmware: control table,
access rules, protections, faults. Behind them, instead of the ideal servo, each servo is a joint
of the robot's MJCF in the dry-run's scene, stepped at 2 ms locked to the wall clock in the
emulator's process. So ``keyrobot play --twin`` runs the real driver stack against a simulated robot::

    with twin_bus(robot_config, scene="robot_motion.npz", start="first_frame") as emu:
        bus = DynamixelBus(emu.port, robot_config)
        ...
        emu.plant("pose")    # base height, tilt, harness
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from keyrobot.dynamixel.emulator import EmulatedBus, PlantSpec, emulated_bus

FACTORY = "keyrobot.twin.plant:make_plant"
STARTS = ("stand", "first_frame", "seated")

__all__ = ["FACTORY", "STARTS", "twin_bus", "twin_plant_spec"]


def twin_plant_spec(
    robot_config: Any, scene: str | Path | None = None, start: str = "stand", view: bool = False,
    record: bool = True, harness: bool = True,
) -> PlantSpec:  # fmt: skip
    """The plant spec of the twin of ``robot_config`` (a config or its path) in the scene of a motion."""
    path = str(getattr(robot_config, "path", robot_config))
    options = {"robot": path, "scene": None if scene is None else str(scene), "start": start, "view": view,
               "record": record, "harness": harness}  # fmt: skip
    return PlantSpec(FACTORY, options)


@contextmanager
def twin_bus(
    robot_config: Any, scene: str | Path | None = None, start: str = "stand", *, view: bool = False,
    harness: bool = True, baud: int | None = None, wire_timing: bool = False, physics: Any = None,
) -> Iterator[EmulatedBus]:  # fmt: skip
    """An emulated bus for ``robot_config`` whose servos are the twin's joints (see :func:`make_plant`); always at
    normal priority: the physics' catch-up bursts at SCHED_FIFO would starve the kernel's tty worker."""
    spec = twin_plant_spec(robot_config, scene, start, view, harness=harness)
    with emulated_bus(robot_config, baud=baud, wire_timing=wire_timing, physics=physics, plant=spec) as emu:
        yield emu
