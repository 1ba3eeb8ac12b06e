"""Hardware tests: on real servos when KEYROBOT_PORT names a serial device, else on the MuJoCo twin.

    KEYROBOT_PORT=/dev/ttyUSB0 [KEYROBOT_ROBOT=op3] [KEYROBOT_HW_MOVE=1] pytest tests/hardware

They reuse the check functions of tests/dynamixel/checks.py. By default they read and write RAM
registers only and never enable torque. The motion check (configure — EEPROM writes — then small
moves of every joint) runs only with KEYROBOT_HW_MOVE=1: the robot must hang free in a harness.

Without KEYROBOT_PORT the same tests run against ``keyrobot.twin`` (the emulated bus with MuJoCo
physics behind its servos, held by the twin's harness until every servo has torque), so CI
exercises them, the motion check included; a machine without MuJoCo skips them.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "dynamixel"))

PORT = os.environ.get("KEYROBOT_PORT")
if not PORT:
    os.environ.setdefault(
        "KEYROBOT_HW_MOVE", "1"
    )  # on the twin the motion check runs too: nothing can be hurt


def pytest_collection_modifyitems(config, items):
    if PORT:
        return
    try:
        import mujoco  # noqa: F401
    except ImportError:
        skip = pytest.mark.skip(
            reason="set KEYROBOT_PORT to a serial device (or install MuJoCo for the twin)"
        )
        for item in items:
            if "tests/hardware" in str(item.fspath).replace(os.sep, "/"):
                item.add_marker(skip)


@pytest.fixture(scope="module")
def hw_port():
    """KEYROBOT_PORT, or the pty of a twin of KEYROBOT_ROBOT (default op3) for this module's tests.

    Module scope, not session: a twin steps its physics in real time until it is closed, and one left
    running beside the other wall-clock tests on their worker fell 20 ms behind and loaded that worker."""
    if PORT:
        yield PORT
        return
    from keyrobot.dynamixel.joints import load_robot
    from keyrobot.twin import twin_bus

    with twin_bus(load_robot(os.environ.get("KEYROBOT_ROBOT", "op3"))) as emu:
        # hung 5 cm up in the harness for good, as the real robot must be for the motion check: standing on
        # the floor, the loaded hips and knees settled 13-25 mrad short of the 10 mrad the check allows, and
        # the check passed only when it read the joints before the robot had settled (twice not, in CI)
        emu.plant("hang", 0.05)
        yield emu.port


@pytest.fixture
def hw_bus(hw_port):
    """An open bus on KEYROBOT_PORT (or the twin) for KEYROBOT_ROBOT (default op3); torque off on exit."""
    from keyrobot.dynamixel.bus import DynamixelBus
    from keyrobot.dynamixel.joints import load_robot

    robot = load_robot(os.environ.get("KEYROBOT_ROBOT", "op3"))
    latency = float(os.environ["KEYROBOT_LATENCY_MS"]) if "KEYROBOT_LATENCY_MS" in os.environ else None
    with DynamixelBus(hw_port, robot, latency_ms=latency) as bus:
        yield bus
